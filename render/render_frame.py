"""Render reference frames and day-long sequences with the Mitsuba water scene.

:func:`render_frame` renders one frame (Stokes S0..S3 in the image frame of
docs/design.md plus its header attributes) from a sun elevation/azimuth or
from (lat, lon, UTC) through :func:`physics.ephemeris.sun_position`; day-long
sequences are :mod:`render.sequence`.

Variance reduction of multiple scattering:
with ``ms_filter_px > 0`` a frame is the sum of

* a single-scattering render (``max_depth`` 2: the sun scattered once, plus
  the sky seen directly through Snell's window) — sharp, and at 64 spp
  already ~0.2° RMS in AoP; and
* the multiply-scattered remainder, estimated as (full render − single
  render) with *common random numbers* (the same seed and spp, so the
  single-scattering part cancels sample by sample and the difference is
  exactly the depth ≥ 2 contribution), then low-pass filtered: a Gaussian
  of ``ms_filter_px`` pixels, normalized separately inside and outside
  Snell's window (and within the image circle) so the window's edge stays
  sharp.

The multiply-scattered field is smooth (it is an average over many
directions), so filtering trades a small blur of it for a large cut in
noise (σ = 2 px: the variance of that part drops ≈ 4πσ² ≈ 50-fold). With
``ms_filter_px = 0`` the frame is the plain, unbiased full render.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from render.clouds import request_clouds
from render.ms_filter import filter_multiple_scattering
from render.occluders import request_occluders
from render.scene import SKY_DOLP_MAX, SKY_MODELS, SceneSettings, WaterScene
from scenes.worlds import OccludersAndClouds

#: Default volpath depth: enough for turbid water (S0 within ~1% of depth 128 there; clear
#: water converges by 8). Russian roulette from depth 5 keeps the mean path much shorter.
DEFAULT_MAX_DEPTH = 64
DEFAULT_SKY_RATIO = 0.1

_scenes: dict[SceneSettings, WaterScene] = {}


def get_scene(settings: SceneSettings) -> WaterScene:
    """A cached :class:`WaterScene` for these settings (one compiled kernel each)."""
    if settings not in _scenes:
        _scenes[settings] = WaterScene(settings)
    return _scenes[settings]


def sun_from_time(utc, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """Solar (elevation, azimuth) [°] at a UTC time and place (fast ephemeris)."""
    from physics.ephemeris import sun_position

    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise ValueError(f"lat must be in [-90, 90]° (got {lat_deg})")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 360.0):
        raise ValueError(f"lon must be in [-180, 180]° (got {lon_deg})")
    import jax

    with jax.enable_x64(True):  # one evaluation: float64 costs nothing
        el, az = sun_position(utc, float(lat_deg), float(lon_deg))
        return float(np.asarray(el)), float(np.asarray(az)) % 360.0


@dataclasses.dataclass(frozen=True)
class RenderRequest(OccludersAndClouds):
    """Everything that determines a rendered frame (validated); the occluder and cloud fields are
    those of :class:`scenes.worlds.OccludersAndClouds`."""

    sun_elevation_deg: float
    sun_azimuth_deg: float
    heading_deg: float = 0.0
    water: Any = "clear"
    size: int = 64
    spp: int = 64
    max_depth: int = DEFAULT_MAX_DEPTH
    sky: str = "rayleigh"
    sky_ratio: float = DEFAULT_SKY_RATIO
    depth_m: float = 1.0
    fov_deg: float = 185.0
    ms_filter_px: float | None = None
    seed: int = 0
    surface_tilt_deg: float = 0.0
    surface_tilt_azimuth_deg: float = 0.0
    sky_dolp_max: float = SKY_DOLP_MAX
    overcast_fraction: float = 0.0
    sun_dimming: float = 1.0
    wind_speed_m_s: float = 0.0
    spectral: bool = False

    def filter_px(self) -> float:
        """The multiple-scattering filter width [px] (default size/32; 0 = off; none for max_depth 2)."""
        if self.max_depth <= 2:
            return 0.0
        if self.ms_filter_px is None:
            return self.size / 32.0
        return float(self.ms_filter_px)


def _validate(req: RenderRequest):
    from scenes import load_water

    water = load_water(req.water)
    if not (math.isfinite(req.sun_elevation_deg) and 0.0 < req.sun_elevation_deg <= 90.0):
        raise ValueError(f"sun elevation {req.sun_elevation_deg}° is not in (0, 90]: the sun is below "
                         "the horizon (night); pick a daylight time or a positive elevation")
    for name in ("sun_azimuth_deg", "heading_deg"):
        if not math.isfinite(getattr(req, name)):
            raise ValueError(f"{name} must be finite (got {getattr(req, name)})")
    if int(req.size) < 2 or int(req.size) > 4096:
        raise ValueError(f"size must be in [2, 4096] px (got {req.size})")
    if int(req.spp) < 1:
        raise ValueError(f"spp must be >= 1 (got {req.spp})")
    if req.sky not in SKY_MODELS:
        raise ValueError(f"unknown sky {req.sky!r}; known: {', '.join(SKY_MODELS)}")
    if req.filter_px() < 0:
        raise ValueError(f"ms_filter_px must be >= 0 (got {req.ms_filter_px})")
    for name in ("sky_dolp_max", "overcast_fraction", "sun_dimming"):
        v = getattr(req, name)
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"{name} must be in [0, 1] (got {v})")
    if not (math.isfinite(req.wind_speed_m_s) and req.wind_speed_m_s >= 0):
        raise ValueError(f"wind_speed_m_s must be >= 0 (got {req.wind_speed_m_s})")
    if req.cloud_cover > 0 and req.sky != "rayleigh":
        raise ValueError(f"cloud_cover > 0 needs sky='rayleigh' (got sky={req.sky!r})")
    return water


def make_request(sun_elevation_deg: float, sun_azimuth_deg: float, **settings) -> RenderRequest:
    """The :class:`RenderRequest` that :func:`render_frame` renders for a sun position and settings.

    One place converts the arguments, so a caller that predicts a frame's
    :func:`request_key` (the sequence resume) gets exactly the renderer's.
    """
    types = {f.name: f.type for f in dataclasses.fields(RenderRequest)}
    unknown = sorted(set(settings) - set(types))
    if unknown:
        raise TypeError(f"unknown render setting(s) {', '.join(unknown)}")
    conv = {"size": int, "spp": int, "max_depth": int, "seed": int}
    kw = {}
    for k, v in settings.items():
        if k in conv:
            kw[k] = conv[k](v)
        elif k in ("water", "sky") or (k == "ms_filter_px" and v is None):
            kw[k] = v
        elif k == "spectral":
            kw[k] = bool(v)
        else:
            kw[k] = float(v)
    return RenderRequest(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg), **kw)


#: RenderRequest fields added after the first key layout (left out of the key at their defaults).
_LATER_FIELDS = tuple(f.name for f in dataclasses.fields(OccludersAndClouds)) + ("spectral",)


def request_key(req: RenderRequest) -> str:
    """A digest of everything that changes a pixel of ``req``'s frame (the render resume key).

    Every field of :class:`RenderRequest` (the water as its full optical
    properties, not its name), the resolved multiple-scattering filter and
    the Mitsuba version and variant; a frame on disk is reused only when its
    ``render_key`` attribute equals this.
    """
    import hashlib
    import json

    from render.mitsuba_setup import setup_mitsuba
    from scenes import load_water

    setup_mitsuba()
    import mitsuba as mi

    d = dataclasses.asdict(req)
    base = RenderRequest(req.sun_elevation_deg, req.sun_azimuth_deg)
    for name in _LATER_FIELDS:        # at their defaults, later fields leave older keys unchanged
        if getattr(req, name) == getattr(base, name):
            del d[name]
    d["water"] = load_water(req.water).to_dict()
    d["ms_filter_px"] = req.filter_px()
    d["mitsuba"] = [mi.__version__, mi.variant()]
    text = json.dumps(d, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def render_stokes(req: RenderRequest) -> np.ndarray:
    """Render one frame: float32 [H, W, 4] Stokes (S0..S3) in the image frame."""
    water = _validate(req)
    occluders, clouds = request_occluders(req, req.seed), request_clouds(req)
    common = dict(size=int(req.size), fov_deg=float(req.fov_deg), sky=req.sky, n_water=water.n_water,
                  waves=req.wind_speed_m_s > 0)
    if occluders:
        common["occluders"] = True
    if clouds is not None:
        common["clouds"] = True
    if req.spectral:
        common["spectral"] = True
    frame = dict(sun_elevation_deg=req.sun_elevation_deg, sun_azimuth_deg=req.sun_azimuth_deg,
                 water=water, heading_deg=req.heading_deg, depth_m=req.depth_m, sky_ratio=req.sky_ratio,
                 surface_tilt_deg=req.surface_tilt_deg, surface_tilt_azimuth_deg=req.surface_tilt_azimuth_deg,
                 sky_dolp_max=req.sky_dolp_max, overcast_fraction=req.overcast_fraction,
                 sun_dimming=req.sun_dimming, wind_speed_m_s=req.wind_speed_m_s)
    if occluders:
        frame.update(occluders=occluders, occluder_reflectance=req.occluder_reflectance)
    if clouds is not None:
        frame["clouds"] = clouds
    full_scene = get_scene(SceneSettings(max_depth=int(req.max_depth), **common))
    full_scene.set_frame(**frame)
    full = full_scene.render(req.spp, req.seed)
    sigma = req.filter_px()
    if sigma <= 0:
        return full
    single_scene = get_scene(SceneSettings(max_depth=2, **common))
    single_scene.set_frame(**frame)
    single = single_scene.render(req.spp, req.seed)   # same seed: common random numbers
    ms = filter_multiple_scattering(full - single, int(req.size), req.fov_deg, water.n_water, sigma,
                                    req.surface_tilt_deg, req.surface_tilt_azimuth_deg - req.heading_deg)
    return (single + ms).astype(np.float32)


def renderer_description(req: RenderRequest) -> str:
    """The ``renderer`` header attribute: what made the frame."""
    import mitsuba as mi

    variant = mi.variant()
    if req.spectral:
        from render.spectral import spectral_variant

        variant = f"{spectral_variant(variant)} (QE-weighted)"
    return (f"polargeo/mitsuba {mi.__version__} {variant} volpath max_depth={req.max_depth} "
            f"spp={req.spp} sky={req.sky} ms_filter_px={req.filter_px():g} seed={req.seed}")


def render_frame(sun_elevation_deg: float | None = None, sun_azimuth_deg: float | None = None, *,
                 utc=None, lat: float | None = None, lon: float | None = None,
                 heading_deg: float = 0.0, water="clear", size: int = 64, spp: int = 64,
                 max_depth: int = DEFAULT_MAX_DEPTH, sky: str = "rayleigh",
                 sky_ratio: float = DEFAULT_SKY_RATIO, depth_m: float = 1.0, fov_deg: float = 185.0,
                 ms_filter_px: float | None = None, seed: int = 0, surface_tilt_deg: float = 0.0,
                 surface_tilt_azimuth_deg: float = 0.0, sky_dolp_max: float = SKY_DOLP_MAX,
                 overcast_fraction: float = 0.0, sun_dimming: float = 1.0,
                 wind_speed_m_s: float = 0.0, **scene_fields) -> tuple[np.ndarray, dict[str, Any]]:
    """Render one frame from a sun position, or from (lat, lon, UTC).

    Parameters
    ----------
    sun_elevation_deg, sun_azimuth_deg : float, optional
        Solar elevation (0, 90] and azimuth from North toward East [°]. Give
        these, or ``utc`` with ``lat`` and ``lon``.
    utc : str or datetime64, optional
        UTC time (zoned ISO string); the sun comes from
        :func:`physics.ephemeris.sun_position` at (``lat``, ``lon``) [°].
    heading_deg : float
        Camera heading: azimuth shown as image-up [°].
    water : str or WaterType
        ``clear``, ``coastal``, ``turbid`` or a water TOML path.
    size : int
        Square image size [px].
    spp : int
        Samples per pixel.
    max_depth : int
        volpath depth; 2 = single scattering.
    sky : str
        ``rayleigh`` (Rayleigh-polarized dome seen through Snell's window),
        ``uniform`` (unpolarized dome) or ``none``.
    sky_ratio : float
        Diffuse horizontal over direct-normal irradiance πL/E [unitless].
    depth_m : float
        Camera depth [m].
    fov_deg : float
        Fisheye field of view [°].
    ms_filter_px : float or None
        Gaussian filter of the multiply-scattered part [px] (module
        docstring); None: size/32, 0: off.
    seed : int
        Sampler seed.
    surface_tilt_deg, surface_tilt_azimuth_deg : float
        Nuisance: tilt of the flat surface [°, < 45] toward an azimuth [°].
    sky_dolp_max : float
        The sky's maximum DoLP, 90° from the sun [unitless, 0..1] (``rayleigh`` sky).
    overcast_fraction : float
        Unpolarized (cloud) share of the sky radiance [0..1].
    sun_dimming : float
        Fraction of the direct sun reaching the surface [0..1] (cloud over the sun).
    wind_speed_m_s : float
        Wind speed [m/s]: Cox–Munk wave slopes on the surface (0 = flat).
    **scene_fields
        The occluder (``occluder_count``, ``occluder_radius_min_deg``,
        ``occluder_radius_max_deg``, ``occluder_distance_m``,
        ``occluder_reflectance``, ``occluder_seed``) and patchy-cloud
        (``cloud_cover``, ``cloud_scale_deg``, ``cloud_brightness``,
        ``cloud_sun_transmittance``, ``cloud_seed``) fields of
        :class:`RenderRequest` (:mod:`render.occluders`, :mod:`render.clouds`);
        all off by default.

    Returns
    -------
    stokes : numpy.ndarray, float32 [size, size, 4]
    attrs : dict
        Header attributes of docs/design.md (``utc``, ``sun_elevation_deg``,
        ``sun_azimuth_deg``, ``heading_deg``, ``lat``, ``lon``, ``water``,
        ``renderer``) plus ``spp``, ``max_depth``, ``depth_m``, ``sky``,
        ``sky_ratio``, ``fov_deg``.
    """
    from render.mitsuba_setup import setup_mitsuba

    by_time = utc is not None or lat is not None or lon is not None
    if by_time:
        if sun_elevation_deg is not None:
            raise ValueError("give either the sun elevation/azimuth or utc with lat and lon, not both")
        if utc is None or lat is None or lon is None:
            raise ValueError("rendering from a time needs all of utc, lat and lon")
        from physics.utc import format_utc, parse_utc

        utc = format_utc(parse_utc(utc))
        sun_elevation_deg, sun_azimuth_deg = sun_from_time(utc, lat, lon)
        if sun_elevation_deg <= 0:
            raise ValueError(f"the sun is below the horizon at {utc} at ({lat}, {lon}) "
                             f"(elevation {sun_elevation_deg:.2f}°); pick a daylight time")
    elif sun_elevation_deg is None:
        raise ValueError("give the sun elevation (and azimuth), or utc with lat and lon")
    sun_azimuth_deg = 0.0 if sun_azimuth_deg is None else float(sun_azimuth_deg)
    setup_mitsuba()
    req = make_request(sun_elevation_deg, sun_azimuth_deg, heading_deg=heading_deg, water=water, size=size,
                       spp=spp, max_depth=max_depth, sky=sky, sky_ratio=sky_ratio, depth_m=depth_m,
                       fov_deg=fov_deg, ms_filter_px=ms_filter_px, seed=seed,
                       surface_tilt_deg=surface_tilt_deg, surface_tilt_azimuth_deg=surface_tilt_azimuth_deg,
                       sky_dolp_max=sky_dolp_max, overcast_fraction=overcast_fraction, sun_dimming=sun_dimming,
                       wind_speed_m_s=wind_speed_m_s, **scene_fields)
    stokes = render_stokes(req)
    from scenes import load_water

    attrs: dict[str, Any] = {
        "sun_elevation_deg": req.sun_elevation_deg,
        "sun_azimuth_deg": req.sun_azimuth_deg % 360.0,
        "heading_deg": req.heading_deg,
        "water": load_water(water).name,
        "renderer": renderer_description(req),
        "spp": req.spp, "max_depth": req.max_depth, "depth_m": req.depth_m, "sky": req.sky,
        "sky_ratio": req.sky_ratio, "fov_deg": req.fov_deg, "sky_dolp_max": req.sky_dolp_max,
        "overcast_fraction": req.overcast_fraction, "sun_dimming": req.sun_dimming,
        "wind_speed_m_s": req.wind_speed_m_s,
        "render_key": request_key(req),
    }
    if req.surface_tilt_deg:
        attrs.update(surface_tilt_deg=req.surface_tilt_deg, surface_tilt_azimuth_deg=req.surface_tilt_azimuth_deg)
    base = RenderRequest(req.sun_elevation_deg, req.sun_azimuth_deg)
    attrs.update({k: getattr(req, k) for k in _LATER_FIELDS if getattr(req, k) != getattr(base, k)})
    if by_time:
        attrs.update(utc=utc, lat=float(lat), lon=float(lon))
    return stokes, attrs


def check_writable(path: str | os.PathLike) -> Path:
    """Raise ``OSError`` now (before a long render) if ``path`` cannot be written."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OSError(f"{folder}: output folder does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OSError(f"{folder}: output folder is not writable; choose another output path")
    if path.is_dir():
        raise OSError(f"{path}: is a folder; give a file name such as frame.exr")
    return path


def render_frame_to_file(path: str | os.PathLike, **kwargs) -> tuple[Path, dict[str, Any]]:
    """Render a frame (:func:`render_frame` arguments) and write it as OpenEXR; returns (path, attrs)."""
    from formats import write_frame

    path = check_writable(path)
    stokes, attrs = render_frame(**kwargs)
    write_frame(path, stokes, attrs)
    return path, attrs


__all__ = ["RenderRequest", "make_request", "request_key", "render_stokes", "render_frame", "render_frame_to_file",
           "sun_from_time", "filter_multiple_scattering", "get_scene", "check_writable", "DEFAULT_MAX_DEPTH",
           "DEFAULT_SKY_RATIO"]
