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
import functools
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from render.scene import SKY_DOLP_MAX, SKY_MODELS, SceneSettings, WaterScene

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


def _gaussian_masked(field: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    """Normalized Gaussian convolution of ``field[..., c]`` over ``mask`` (zero outside it)."""
    from scipy.ndimage import gaussian_filter

    m = mask.astype(np.float64)
    den = gaussian_filter(m, sigma, mode="constant")
    out = np.empty_like(field, dtype=np.float64)
    for c in range(field.shape[-1]):
        num = gaussian_filter(field[..., c] * m, sigma, mode="constant")
        out[..., c] = np.where(m > 0, num / np.maximum(den, 1e-12), 0.0)
    return out


@functools.lru_cache(maxsize=64)
def _filter_regions(size: int, fov_deg: float, n_water: float, tilt_deg: float = 0.0,
                    tilt_rel_azimuth_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pixels inside the image circle, inside and outside Snell's window.

    The window is the cone of half-angle θc around the surface normal
    (tilted by ``tilt_deg`` toward ``tilt_rel_azimuth_deg``, the tilt azimuth
    minus the camera heading).
    """
    from physics.fisheye import FisheyeCamera, pixel_polar
    from physics.snell import critical_angle_deg

    zen, phi, inside = (np.radians(np.asarray(a)) if i < 2 else np.asarray(a)
                        for i, a in enumerate(pixel_polar(FisheyeCamera.square(size, fov_deg))))
    alpha = phi - 0.5 * np.pi                     # azimuth relative to the heading
    t, a = np.radians(tilt_deg), np.radians(tilt_rel_azimuth_deg)
    cos_n = (np.sin(zen) * np.sin(alpha) * np.sin(t) * np.sin(a)
             + np.sin(zen) * np.cos(alpha) * np.sin(t) * np.cos(a) + np.cos(zen) * np.cos(t))
    window = cos_n > np.cos(np.radians(float(critical_angle_deg(n_water))))
    return inside & window, inside & ~window


def filter_multiple_scattering(ms: np.ndarray, size: int, fov_deg: float, n_water: float,
                               sigma_px: float, tilt_deg: float = 0.0,
                               tilt_rel_azimuth_deg: float = 0.0) -> np.ndarray:
    """Low-pass the multiply-scattered Stokes image separately inside/outside Snell's window."""
    out = np.zeros_like(ms, dtype=np.float64)
    regions = _filter_regions(int(size), float(fov_deg), float(n_water), round(float(tilt_deg), 6),
                              round(float(tilt_rel_azimuth_deg) % 360.0, 6))
    for region in regions:
        if region.any():
            out += _gaussian_masked(ms.astype(np.float64), region, sigma_px) * region[..., None]
    return out.astype(np.float32)


@dataclasses.dataclass(frozen=True)
class RenderRequest:
    """Everything that determines a rendered frame (validated)."""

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
        else:
            kw[k] = float(v)
    return RenderRequest(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg), **kw)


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
    d["water"] = load_water(req.water).to_dict()
    d["ms_filter_px"] = req.filter_px()
    d["mitsuba"] = [mi.__version__, mi.variant()]
    text = json.dumps(d, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def render_stokes(req: RenderRequest) -> np.ndarray:
    """Render one frame: float32 [H, W, 4] Stokes (S0..S3) in the image frame."""
    water = _validate(req)
    common = dict(size=int(req.size), fov_deg=float(req.fov_deg), sky=req.sky, n_water=water.n_water,
                  waves=req.wind_speed_m_s > 0)
    frame = dict(sun_elevation_deg=req.sun_elevation_deg, sun_azimuth_deg=req.sun_azimuth_deg,
                 water=water, heading_deg=req.heading_deg, depth_m=req.depth_m, sky_ratio=req.sky_ratio,
                 surface_tilt_deg=req.surface_tilt_deg, surface_tilt_azimuth_deg=req.surface_tilt_azimuth_deg,
                 sky_dolp_max=req.sky_dolp_max, overcast_fraction=req.overcast_fraction,
                 sun_dimming=req.sun_dimming, wind_speed_m_s=req.wind_speed_m_s)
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

    return (f"polargeo/mitsuba {mi.__version__} {mi.variant()} volpath max_depth={req.max_depth} "
            f"spp={req.spp} sky={req.sky} ms_filter_px={req.filter_px():g} seed={req.seed}")


def render_frame(sun_elevation_deg: float | None = None, sun_azimuth_deg: float | None = None, *,
                 utc=None, lat: float | None = None, lon: float | None = None,
                 heading_deg: float = 0.0, water="clear", size: int = 64, spp: int = 64,
                 max_depth: int = DEFAULT_MAX_DEPTH, sky: str = "rayleigh",
                 sky_ratio: float = DEFAULT_SKY_RATIO, depth_m: float = 1.0, fov_deg: float = 185.0,
                 ms_filter_px: float | None = None, seed: int = 0, surface_tilt_deg: float = 0.0,
                 surface_tilt_azimuth_deg: float = 0.0, sky_dolp_max: float = SKY_DOLP_MAX,
                 overcast_fraction: float = 0.0, sun_dimming: float = 1.0,
                 wind_speed_m_s: float = 0.0) -> tuple[np.ndarray, dict[str, Any]]:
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
                       wind_speed_m_s=wind_speed_m_s)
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
