"""Spectra of the spectral renders: sun, sky, water and the sensor, as colour-science distributions.

A spectral frame (``llvm_ad_spectral_polarized``) is still one monochrome
Stokes image: the sensor's QE-weighted mean over wavelength,

    S = ∫ w(λ) S(λ) dλ / ∫ w(λ) dλ,    w(λ) = QE(λ) · λ/λ₀,

the λ/λ₀ factor turning energy into photon counts (λ₀ = 550 nm). Mitsuba
samples each path's wavelengths in proportion to w (the fisheye sensor's
``srf``), so the per-sample mean over its wavelengths estimates S directly
(:mod:`render.plugins.image_stokes`). Every spectrum is tabulated on
:data:`GRID` (400–800 nm, 10 nm), as ``colour.SpectralDistribution`` objects,
and handed to Mitsuba as ``regular`` spectra.

* Sensor: the Sony IMX250MZR's relative QE, an approximate digitised curve
  (``scenes/spectra/imx250mzr_qe.csv``, its source in its header).
* Sun: a 5778 K blackbody (``colour.sd_blackbody``; colour-science ships
  no measured solar spectrum, its CIE daylights mix sun and sky) through a
  Rayleigh atmosphere, E(λ) = E₀(λ)·exp(−τ_R(λ)·m), with
  τ_R = 0.008569 λ⁻⁴ (1 + 0.0113 λ⁻² + 0.00013 λ⁻⁴) (λ in µm; Hansen &
  Travis 1974) and the air mass m of Kasten & Young (1989). Scaled so the
  QE-weighted mean is 1, as the monochrome renders' E_sun = 1.
* Sky: the light scattered out of the beam, E₀(λ)·(1 − exp(−τ_R·m)),
  scaled so its QE-weighted πL equals ``sky_ratio`` (aerosols and ozone are
  not modelled).
* Water: the water type's c, ω and b_w are its values at λ₀ = 550 nm. Pure
  water absorbs a_w(λ) (``scenes/spectra/pure_water_absorption.csv``: Pope &
  Fry 1997, Smith & Baker 1981); what the type absorbs beyond pure water at
  λ₀ (dissolved and particulate matter) falls off as exp(−0.014 (λ − λ₀))
  (Bricaud et al. 1981); molecular scattering goes as λ⁻⁴·³² (Morel 1974) and
  particle scattering as λ⁻¹. The phase function's particle share f keeps
  its λ₀ value.

References
----------
Pope, R. M. & Fry, E. S. (1997). *Appl. Opt.* 36(33), 8710–8723. Smith, R. C.
& Baker, K. S. (1981). *Appl. Opt.* 20(2), 177–184. Bricaud, A., Morel, A. &
Prieur, L. (1981). *Limnol. Oceanogr.* 26(1), 43–53. Morel, A. (1974).
Optical properties of pure water and pure sea water. In *Optical Aspects of
Oceanography*, Academic Press. Hansen, J. E. & Travis, L. D. (1974). *Space
Sci. Rev.* 16, 527–610. Kasten, F. & Young, A. T. (1989). *Appl. Opt.*
28(22), 4735–4738.
"""

from __future__ import annotations

import functools
import math
from importlib.resources import files as _files

import numpy as np

#: The shipped spectral tables (package data of ``scenes``, so a non-editable install finds them).
SPECTRA_DIR = _files("scenes").joinpath("spectra")
#: Wavelength grid [nm] of every spectrum handed to Mitsuba.
GRID = np.arange(400.0, 801.0, 10.0)
#: Reference wavelength [nm] of the water types' optical properties.
REFERENCE_NM = 550.0
#: Spectral slope of absorption by dissolved and particulate matter [1/nm] (Bricaud et al. 1981).
CDOM_SLOPE_PER_NM = 0.014
#: Exponents of molecular (Morel 1974) and particle scattering with wavelength.
MOLECULAR_EXPONENT, PARTICLE_EXPONENT = 4.32, 1.0
#: Effective temperature of the solar photosphere [K].
SUN_TEMPERATURE_K = 5778.0


def _colour():
    try:
        import colour
    except ImportError:
        raise OSError("the spectral renderer needs colour-science; install it with "
                      "`pip install colour-science==0.4.7` (a core dependency of polargeo)") from None
    return colour


def check_available() -> None:
    """Raise ``OSError`` with the fix when colour-science is missing."""
    _colour()


def _shape():
    colour = _colour()
    return colour.SpectralShape(float(GRID[0]), float(GRID[-1]), float(GRID[1] - GRID[0]))


@functools.lru_cache(maxsize=None)
def _table(name: str) -> tuple[np.ndarray, np.ndarray]:
    lines = (SPECTRA_DIR / name).read_text().splitlines()
    rows = np.asarray([[float(x) for x in ln.split(",")] for ln in lines
                       if ln.strip() and not ln.startswith("#") and not ln.startswith("wavelength")])
    return rows[:, 0], rows[:, 1]


def _sd(name: str, table: str):
    colour = _colour()
    wl, v = _table(table)
    sd = colour.SpectralDistribution(dict(zip(wl, v)), name=name)
    return sd.copy().align(_shape())


def sensor_qe():
    """The IMX250MZR's relative QE (approximate, see its table) as a SpectralDistribution."""
    return _sd("IMX250MZR relative QE (approximate)", "imx250mzr_qe.csv")


def pure_water_absorption():
    """a_w(λ) [1/m] of pure water (Pope & Fry 1997; Smith & Baker 1981) as a SpectralDistribution."""
    return _sd("pure water absorption", "pure_water_absorption.csv")


def sensor_weight() -> np.ndarray:
    """w(λ) = QE(λ)·λ/λ₀ on :data:`GRID` (photon-counting weight)."""
    return sensor_qe().values * GRID / REFERENCE_NM


def weighted_mean(values) -> np.ndarray:
    """The QE-weighted mean over :data:`GRID` of ``values [..., len(GRID)]``."""
    w = sensor_weight()
    return np.tensordot(np.asarray(values, dtype=np.float64), w, axes=([-1], [0])) / w.sum()


def air_mass(elevation_deg: float) -> float:
    """Relative optical air mass (Kasten & Young 1989) at a solar elevation [°]."""
    e = max(float(elevation_deg), 0.0)
    return 1.0 / (math.sin(math.radians(e)) + 0.50572 * (e + 6.07995) ** -1.6364)


def rayleigh_optical_depth(wavelength_nm) -> np.ndarray:
    """τ_R(λ) of the whole atmosphere (Hansen & Travis 1974), λ [nm]."""
    um = np.asarray(wavelength_nm, dtype=np.float64) / 1000.0
    return 0.008569 * um ** -4 * (1.0 + 0.0113 * um ** -2 + 0.00013 * um ** -4)


def sun_and_sky(elevation_deg: float, sky_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(E_sun(λ), πL_sky(λ)) on :data:`GRID`, QE-weighted means 1 and ``sky_ratio``."""
    colour = _colour()
    e0 = colour.sd_blackbody(SUN_TEMPERATURE_K, _shape()).values
    t = np.exp(-rayleigh_optical_depth(GRID) * air_mass(elevation_deg))
    sun, sky = e0 * t, e0 * (1.0 - t)
    return sun / weighted_mean(sun), float(sky_ratio) * sky / weighted_mean(sky)


def water_spectra(water) -> tuple[np.ndarray, np.ndarray]:
    """(c(λ) [1/m], ω(λ)) on :data:`GRID` for a :class:`scenes.WaterType` (module docstring)."""
    c0 = float(water.sigma_t_per_m)
    b0 = float(water.albedo) * c0
    bw0 = min(float(water.molecular_scattering_per_m), b0)
    aw = pure_water_absorption().values
    aw0 = float(np.interp(REFERENCE_NM, GRID, aw))
    excess = max(c0 - b0 - aw0, 0.0)
    a = aw + excess * np.exp(-CDOM_SLOPE_PER_NM * (GRID - REFERENCE_NM))
    ratio = REFERENCE_NM / GRID
    b = bw0 * ratio ** MOLECULAR_EXPONENT + (b0 - bw0) * ratio ** PARTICLE_EXPONENT
    c = a + b
    return c, np.where(c > 0, b / np.maximum(c, 1e-12), 0.0)


def regular_spectrum(values) -> dict:
    """A Mitsuba ``regular`` spectrum on :data:`GRID`."""
    return {"type": "regular", "wavelength_min": float(GRID[0]), "wavelength_max": float(GRID[-1]),
            "values": ", ".join(f"{float(v):.9g}" for v in values)}


def spectral_variant(variant: str) -> str:
    """The spectral polarized variant of the same backend (``llvm_ad_mono_polarized`` → ``llvm_ad_spectral_polarized``)."""
    return variant.replace("_mono_", "_spectral_").replace("_rgb_", "_spectral_")


__all__ = ["GRID", "check_available", "sensor_qe", "pure_water_absorption", "sensor_weight", "weighted_mean", "sun_and_sky",
           "water_spectra", "regular_spectrum", "spectral_variant", "air_mass", "rayleigh_optical_depth"]
