"""Load water types and sites from the TOML files beside this module.

Water types live in ``scenes/waters/<name>.toml``; sites in ``scenes/sites.toml``.
The visibility → optical-property mapping is applied here, once, so the
TOML files hold only what was chosen or measured (see ``waters/clear.toml``
for the sources):

* beam attenuation ``c = 4.8 / V`` [m⁻¹], V the horizontal black-target
  visibility [m] (Zaneveld & Pegau 2003);
* scattering ``b = ω·c`` and the particles' share ``f = 1 − b_w/b`` with the
  pure-water scattering b_w.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from formats import read_toml

_HERE = Path(__file__).resolve().parent
WATERS_DIR = _HERE / "waters"
SITES_FILE = _HERE / "sites.toml"
#: Zaneveld & Pegau (2003), Optics Express 11(23): black-target visibility y = 4.8 / c.
VISIBILITY_CONSTANT = 4.8


def attenuation_from_visibility(visibility_m: float) -> float:
    """Beam attenuation c = 4.8 / V [m⁻¹] from the horizontal black-target visibility V [m].

    References
    ----------
    Zaneveld, J. R. V. & Pegau, W. S. (2003). Robust underwater visibility
    parameter. *Optics Express* 11(23), 2997–3009. doi:10.1364/OE.11.002997
    """
    if not (math.isfinite(visibility_m) and visibility_m > 0):
        raise ValueError(f"visibility_m must be a positive number of metres (got {visibility_m})")
    return VISIBILITY_CONSTANT / visibility_m


@dataclasses.dataclass(frozen=True)
class WaterType:
    """Inherent optical properties of one water type (derived from its TOML file).

    Attributes
    ----------
    name, description : str
    visibility_m : float
        Horizontal black-target visibility [m].
    sigma_t_per_m : float
        Beam attenuation c = 4.8/V [m⁻¹] (the medium's extinction).
    albedo : float
        Single-scattering albedo ω = b/c [unitless].
    particle_fraction : float
        f = b_p/b, the particles' share of the scattering [unitless].
    g, p_max : float
        Henyey–Greenstein asymmetry and maximum DoLP of the particles.
    depolarization : float
        Molecular depolarization factor ρ.
    n_water : float
        Refractive index [unitless].
    """

    name: str
    description: str
    visibility_m: float
    sigma_t_per_m: float
    albedo: float
    particle_fraction: float
    g: float
    p_max: float
    depolarization: float
    n_water: float
    molecular_scattering_per_m: float

    @property
    def scattering_per_m(self) -> float:
        """Scattering coefficient b = ω·c [m⁻¹]."""
        return self.albedo * self.sigma_t_per_m

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Site:
    """One of the paper's capture sites.

    Attributes
    ----------
    name, label : str
    lat, lon : float
        Geodetic latitude (north +) and longitude (east +) [°].
    months : tuple of int
        Months of capture (1–12) as the paper gives them.
    day : str
        A representative capture date (ISO ``YYYY-MM-DD``, UTC day).
    water : str
        Name of the water type.
    visibility : str
        The paper's words about the visibility there.
    assumed : tuple of str
        Fields whose values are assumptions, not the paper's.
    """

    name: str
    label: str
    lat: float
    lon: float
    months: tuple[int, ...]
    day: str
    water: str
    visibility: str
    assumed: tuple[str, ...]


def list_waters() -> list[str]:
    """Names of the water types shipped in ``scenes/waters/``."""
    return sorted(p.stem for p in WATERS_DIR.glob("*.toml"))


def _water_from_table(t: dict[str, Any], source: str) -> WaterType:
    required = ("name", "visibility_m", "albedo", "g", "p_max")
    missing = [k for k in required if k not in t]
    if missing:
        raise ValueError(f"{source}: water type is missing {', '.join(missing)}")
    try:
        vis = float(t["visibility_m"])
        albedo = float(t["albedo"])
        g = float(t["g"])
        p_max = float(t["p_max"])
        rho = float(t.get("depolarization", 0.039))
        b_w = float(t.get("molecular_scattering_per_m", 0.0019))
        n = float(t.get("n_water", 1.333))
    except (TypeError, ValueError):
        raise ValueError(f"{source}: water parameters must be numbers") from None
    c = attenuation_from_visibility(vis)
    checks = [("albedo", albedo, 0.0 <= albedo <= 1.0, "in [0, 1]"),
              ("g", g, -1.0 < g < 1.0, "in (-1, 1)"),
              ("p_max", p_max, 0.0 <= p_max <= 1.0, "in [0, 1]"),
              ("depolarization", rho, 0.0 <= rho <= 6.0 / 7.0, "in [0, 6/7]"),
              ("molecular_scattering_per_m", b_w, b_w >= 0.0, ">= 0"),
              ("n_water", n, n > 1.0, "> 1")]
    for key, val, ok, rule in checks:
        if not ok:
            raise ValueError(f"{source}: {key} must be {rule} (got {val})")
    b = albedo * c
    f = 0.0 if b <= 0 else min(1.0, max(0.0, 1.0 - b_w / b))
    return WaterType(name=str(t["name"]), description=str(t.get("description", "")), visibility_m=vis,
                     sigma_t_per_m=c, albedo=albedo, particle_fraction=f, g=g, p_max=p_max,
                     depolarization=rho, n_water=n, molecular_scattering_per_m=b_w)


def load_water(name: str) -> WaterType:
    """The water type ``name`` (``clear``, ``coastal``, ``turbid``) or a path to a water TOML file.

    Raises ``ValueError`` naming the known types for an unknown name.
    """
    if isinstance(name, WaterType):
        return name
    key = str(name).strip()
    path = Path(key)
    if key.endswith(".toml"):
        if not path.is_file():
            raise ValueError(f"water file {key!r} not found")
        return _water_from_table(read_toml(path, "water type file"), key)
    known = list_waters()
    if key.lower() not in known:
        raise ValueError(f"unknown water type {key!r}; known: {', '.join(known)} (or a path to a .toml)")
    path = WATERS_DIR / f"{key.lower()}.toml"
    return _water_from_table(read_toml(path, "water type file"), str(path))


def _sites_table() -> dict[str, Any]:
    return read_toml(SITES_FILE, "sites file")


def list_sites() -> list[str]:
    """Names of the paper's sites in ``scenes/sites.toml``."""
    return list(_sites_table())


def load_site(name: str) -> Site:
    """The site ``name`` (e.g. ``lake_ohrid``, ``florida_keys``).

    Raises ``ValueError`` naming the known sites for an unknown name.
    """
    table = _sites_table()
    key = str(name).strip().lower().replace("-", "_").replace(" ", "_")
    if key not in table:
        raise ValueError(f"unknown site {name!r}; known: {', '.join(table)}")
    t = table[key]
    try:
        site = Site(name=key, label=str(t["label"]), lat=float(t["lat"]), lon=float(t["lon"]),
                    months=tuple(int(m) for m in t["months"]), day=str(t["day"]),
                    water=str(t["water"]), visibility=str(t.get("visibility", "")),
                    assumed=tuple(str(a) for a in t.get("assumed", ())))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{SITES_FILE}: site {key!r} is malformed ({exc})") from None
    if not (-90.0 <= site.lat <= 90.0 and -180.0 <= site.lon <= 180.0):
        raise ValueError(f"{SITES_FILE}: site {key!r} has coordinates out of range")
    return site


__all__ = ["WaterType", "Site", "load_water", "load_site", "list_waters", "list_sites",
           "attenuation_from_visibility", "VISIBILITY_CONSTANT"]
