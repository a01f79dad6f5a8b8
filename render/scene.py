"""The underwater scene: a fisheye camera under a flat water surface, lit by the sun and sky.

World frame: +x East, +y North, +z up; the water surface is the plane z = 0
(a large ``rectangle`` whose normal points up into the air) and the water
fills the half-space below it as one ``homogeneous`` medium (no bottom).
The ``fisheye`` camera looks straight up from z = −depth.

Light:

* the sun: the ``fresnel_sun`` emitter, the already-refracted sun carrying the
  Fresnel transmission Mueller matrix, the narrower beam's irradiance
  (cos θi/cos θt per unit incident irradiance) and the analytic attenuation
  up to the surface (see that plugin for why);
* the sky (optional): a uniform-radiance dome, Rayleigh-polarized
  (``rayleigh_sky``, the default; its maximum DoLP and unpolarized cloud
  share are frame parameters) or unpolarized (``constant``), seen
  through the real dielectric surface — Snell's window, total internal
  reflection beyond it. Its radiance L is set by ``sky_ratio`` = πL/E_sun,
  the diffuse horizontal irradiance over the direct-normal irradiance
  (≈ 0.1 for a clear sky); it is reached by BSDF sampling only
  (``sampling_weight`` 0), so next-event estimation always picks the sun.

Everything that changes between frames (sun, heading, depth, water optics,
sky level) is updated in place through ``mi.traverse``, so a
:class:`WaterScene` compiles its kernel once and renders a whole sequence
with it. What needs a new kernel — image size, field of view, ``max_depth``,
whether there is a sky, the water's refractive index — is in
:class:`SceneSettings`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from physics import cox_munk_mean_square_slope
from render.mitsuba_setup import setup_mitsuba

#: Half-size of the surface rectangle [m]: "infinite" for a camera a few metres deep.
SURFACE_HALF_SIZE_M = 1.0e4
SKY_MODELS = ("rayleigh", "uniform", "none")
#: Maximum DoLP of the clear sky, 90° from the sun (Coulson 1988: 0.6–0.8 on clear days).
SKY_DOLP_MAX = 0.75


@dataclasses.dataclass(frozen=True)
class SceneSettings:
    """What fixes the compiled kernel of a scene.

    Attributes
    ----------
    size : int
        Square image size [px].
    fov_deg : float
        Full field of view of the fisheye [°].
    max_depth : int
        ``volpath`` path depth: 2 = single scattering (plus the sky seen
        directly through the window); larger adds multiple scattering.
    sky : str
        ``"rayleigh"`` (Rayleigh-polarized dome), ``"uniform"`` (unpolarized
        dome) or ``"none"``.
    n_water : float
        Refractive index of the water [unitless].
    rr_depth : int
        Depth from which Russian roulette may end paths.
    waves : bool
        A wind-roughened surface (``wavy_dielectric``, slopes set per frame
        from the wind speed) instead of the flat ``dielectric``.
    """

    size: int = 64
    fov_deg: float = 185.0
    max_depth: int = 16
    sky: str = "rayleigh"
    n_water: float = 1.333
    rr_depth: int = 5
    waves: bool = False

    def __post_init__(self):
        if int(self.size) < 2:
            raise ValueError(f"image size must be >= 2 px (got {self.size})")
        if not 0.0 < float(self.fov_deg) < 360.0:
            raise ValueError(f"fov_deg must be in (0, 360) (got {self.fov_deg})")
        if int(self.max_depth) < 2:
            raise ValueError(f"max_depth must be >= 2 (2 = single scattering; got {self.max_depth})")
        if self.sky not in SKY_MODELS:
            raise ValueError(f"unknown sky model {self.sky!r}; known: {', '.join(SKY_MODELS)}")
        if not float(self.n_water) > 1.0:
            raise ValueError(f"n_water must be > 1 (got {self.n_water})")


def scene_dict(settings: SceneSettings) -> dict:
    """The Mitsuba scene dictionary (neutral parameters; :class:`WaterScene` sets the real ones)."""
    import mitsuba as mi

    size = int(settings.size)
    d = {
        "type": "scene",
        "integrator": {"type": "image_stokes",
                       "inner": {"type": "volpath", "max_depth": int(settings.max_depth),
                                 "rr_depth": int(settings.rr_depth)}},
        "water": {"type": "homogeneous", "sigma_t": 1.0, "albedo": 0.5,
                  "phase": {"type": "particle_pol"}},
        "camera": {"type": "fisheye", "fov": float(settings.fov_deg), "heading": 0.0, "depth": 1.0,
                   "medium": {"type": "ref", "id": "water"},
                   "film": {"type": "hdrfilm", "width": size, "height": size,
                            "rfilter": {"type": "box"}, "pixel_format": "luminance"},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "sun": {"type": "fresnel_sun"},
        "surface": {"type": "rectangle",
                    "to_world": mi.ScalarTransform4f().scale(SURFACE_HALF_SIZE_M),
                    "bsdf": {"type": "dielectric", "int_ior": float(settings.n_water), "ext_ior": 1.0},
                    "interior": {"type": "ref", "id": "water"}},
    }
    if settings.waves:
        import render.plugins.wavy_surface  # noqa: F401  (registers wavy_dielectric)

        d["surface"]["bsdf"] = {"type": "wavy_dielectric", "int_ior": float(settings.n_water), "ext_ior": 1.0,
                                "mean_square_slope": 0.0}
    if settings.sky == "uniform":
        d["sky"] = {"type": "constant", "radiance": 0.0, "sampling_weight": 0.0}
    elif settings.sky == "rayleigh":
        d["sky"] = {"type": "rayleigh_sky", "radiance": 0.0, "dolp_max": SKY_DOLP_MAX,
                    "sampling_weight": 0.0}
    return d


class WaterScene:
    """A compiled scene whose frame parameters are updated in place.

    Parameters
    ----------
    settings : SceneSettings
    """

    def __init__(self, settings: SceneSettings = SceneSettings()):
        setup_mitsuba()
        import mitsuba as mi

        self.settings = settings
        self.scene = mi.load_dict(scene_dict(settings))
        self.params = mi.traverse(self.scene)
        self.frame: dict = {}

    def set_frame(self, *, sun_elevation_deg: float, sun_azimuth_deg: float, water,
                  heading_deg: float = 0.0, depth_m: float = 1.0, sky_ratio: float = 0.1,
                  surface_tilt_deg: float = 0.0, surface_tilt_azimuth_deg: float = 0.0,
                  sky_dolp_max: float = SKY_DOLP_MAX, overcast_fraction: float = 0.0,
                  sun_dimming: float = 1.0, wind_speed_m_s: float = 0.0) -> dict:
        """Update the sun, camera, water and sky for the next render.

        Parameters
        ----------
        sun_elevation_deg, sun_azimuth_deg : float
            Solar elevation (0, 90] and azimuth from North toward East [°].
        water : WaterType
            Optical properties (``scenes.load_water``); its ``n_water`` must
            match ``settings.n_water``.
        heading_deg : float
            Camera heading: azimuth shown as image-up [°].
        depth_m : float
            Camera depth below the surface [m], > 0.
        sky_ratio : float
            πL_sky/E_sun [unitless], ≥ 0 (ignored without a sky), relative to
            the undimmed direct sun.
        sky_dolp_max : float
            The Rayleigh sky's maximum DoLP, 90° from the sun, in [0, 1].
        overcast_fraction : float
            Unpolarized (cloud) share of the sky radiance, in [0, 1]: the
            sky's DoLP is scaled by 1 − f at the same radiance.
        sun_dimming : float
            Fraction of the direct sun's irradiance that reaches the surface
            (cloud over the sun), in [0, 1]; the sky keeps its radiance, so a
            dimmed sun leaves a larger diffuse share.
        wind_speed_m_s : float
            Wind speed [m/s] of the wave slopes (Cox–Munk); > 0 needs a scene
            built with ``SceneSettings(waves=True)``. The waves shape what the
            camera sees of the sky; the sun is refracted by the mean surface.
        surface_tilt_deg, surface_tilt_azimuth_deg : float
            A nuisance: the flat surface tilted by this angle [°, < 45] toward
            this azimuth [°] (a long swell seen over a small patch); the
            surface plane still passes through the origin above the camera.

        Returns
        -------
        dict
            The refracted-sun geometry (:func:`physics.refracted_sun`).
        """
        import mitsuba as mi

        from physics import refracted_sun, surface_normal

        if abs(float(water.n_water) - float(self.settings.n_water)) > 1e-9:
            raise ValueError(f"water n_water {water.n_water} differs from the scene's {self.settings.n_water}; "
                             "build the scene with SceneSettings(n_water=...)")
        if not (math.isfinite(depth_m) and depth_m > 0):
            raise ValueError(f"camera depth must be > 0 m (got {depth_m})")
        if not (math.isfinite(heading_deg)):
            raise ValueError(f"heading must be finite (got {heading_deg})")
        if not (math.isfinite(sky_ratio) and sky_ratio >= 0):
            raise ValueError(f"sky_ratio must be >= 0 (got {sky_ratio})")
        for name, v in (("sky_dolp_max", sky_dolp_max), ("overcast_fraction", overcast_fraction),
                        ("sun_dimming", sun_dimming)):
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be in [0, 1] (got {v})")
        mss = cox_munk_mean_square_slope(wind_speed_m_s)
        if mss > 0 and not self.settings.waves:
            raise ValueError("wind_speed_m_s > 0 needs a scene built with SceneSettings(waves=True)")
        normal = surface_normal(surface_tilt_deg, surface_tilt_azimuth_deg)
        sun = refracted_sun(sun_elevation_deg, sun_azimuth_deg, self.settings.n_water, normal)
        p = self.params
        p["sun.normal"] = mi.Vector3f([float(x) for x in normal])
        p["surface.to_world"] = (mi.Transform4f().to_frame(mi.Frame3f(mi.Vector3f([float(x) for x in normal])))
                                 @ mi.Transform4f().scale(SURFACE_HALF_SIZE_M))
        p["sun.direction"] = mi.Vector3f([float(x) for x in sun["direction"]])
        p["sun.irradiance"] = float(sun["beam_factor"]) * float(sun_dimming)  # E_sun = 1 (undimmed)
        if self.settings.waves:
            p["surface.bsdf.mean_square_slope"] = mss
        p["sun.t_avg"] = sun["t_avg"]
        p["sun.t_diff"] = sun["t_diff"]
        p["sun.t_cross"] = sun["t_cross"]
        p["sun.sigma_t"] = float(water.sigma_t_per_m)
        p["camera.heading"] = float(heading_deg)
        p["camera.depth"] = float(depth_m)
        p["water.sigma_t.value.value"] = float(water.sigma_t_per_m)
        p["water.albedo.value.value"] = float(water.albedo)
        p["water.phase_function.particle_fraction"] = float(water.particle_fraction)
        p["water.phase_function.g"] = float(water.g)
        p["water.phase_function.p_max"] = float(water.p_max)
        p["water.phase_function.depolarization"] = float(water.depolarization)
        if self.settings.sky == "uniform":
            p["sky.radiance.value"] = float(sky_ratio) / math.pi  # E_sun = 1
        elif self.settings.sky == "rayleigh":
            p["sky.radiance"] = float(sky_ratio) / math.pi
            p["sky.sun"] = mi.Vector3f([float(x) for x in sun["to_sun_air"]])
            p["sky.dolp_max"] = float(sky_dolp_max)
            p["sky.overcast"] = float(overcast_fraction)
        p.update()
        self.frame = dict(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg),
                          heading_deg=float(heading_deg), depth_m=float(depth_m), water=water.name,
                          surface_tilt_deg=float(surface_tilt_deg),
                          surface_tilt_azimuth_deg=float(surface_tilt_azimuth_deg),
                          sky_ratio=float(sky_ratio) if self.settings.sky != "none" else 0.0,
                          sky_dolp_max=float(sky_dolp_max), overcast_fraction=float(overcast_fraction),
                          sun_dimming=float(sun_dimming), wind_speed_m_s=float(wind_speed_m_s))
        return sun

    def render(self, spp: int = 64, seed: int = 0) -> np.ndarray:
        """Render the current frame: Stokes (S0, S1, S2, S3) in the image frame, float32 [H, W, 4]."""
        import mitsuba as mi

        from render.plugins.image_stokes import stokes_from_film

        if not self.frame:
            raise ValueError("call set_frame(...) before render()")
        if int(spp) < 1:
            raise ValueError(f"spp must be >= 1 (got {spp})")
        img = mi.render(self.scene, spp=int(spp), seed=int(seed))
        return stokes_from_film(img)
