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

Optional, each a :class:`SceneSettings` switch that is off by default (the
default scene dictionary is unchanged): dark Lambertian spheres in the
water, occluders such as fish (:mod:`render.occluders`); patchy cloud on the
Rayleigh dome (:mod:`render.clouds`); and the spectral polarized variant
with sun, sky, water and sensor spectra (:mod:`render.spectral`), whose
output is still the QE-weighted monochrome Stokes frame.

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
from render.settings import ImageSettings

#: Half-size of the surface rectangle [m]: "infinite" for a camera a few metres deep.
SURFACE_HALF_SIZE_M = 1.0e4
SKY_MODELS = ("rayleigh", "uniform", "none")
#: Maximum DoLP of the clear sky, 90° from the sun (Coulson 1988: 0.6–0.8 on clear days).
SKY_DOLP_MAX = 0.75


@dataclasses.dataclass(frozen=True)
class SceneSettings(ImageSettings):
    """What fixes the compiled kernel of a scene: the image settings (size, fov_deg, max_depth,
    sky, spectral: :class:`render.settings.ImageSettings`) and these.

    Attributes
    ----------
    max_depth : int
        ``volpath`` path depth (default 16 here): 2 = single scattering
        (plus the sky seen directly through the window).
    n_water : float
        Refractive index of the water [unitless].
    rr_depth : int
        Depth from which Russian roulette may end paths.
    waves : bool
        A wind-roughened surface (``wavy_dielectric``, slopes set per frame
        from the wind speed) instead of the flat ``dielectric``.
    occluders : bool
        :data:`render.occluders.OCCLUDER_SLOTS` dark spheres in the water,
        placed per frame (:mod:`render.occluders`); off: none in the scene.
    clouds : bool
        Patchy cloud on the Rayleigh sky, set per frame (:mod:`render.clouds`).
    """

    max_depth: int = 16
    n_water: float = 1.333
    rr_depth: int = 5
    waves: bool = False
    occluders: bool = False
    clouds: bool = False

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
        if self.clouds and self.sky != "rayleigh":
            raise ValueError(f"patchy cloud needs the rayleigh sky (got sky={self.sky!r})")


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
        if settings.clouds:
            d["sky"]["clouds"] = True
    if settings.spectral:
        _make_spectral(d, settings)
    if settings.occluders:
        from render.occluders import OCCLUDER_SLOTS, PARKED_RADIUS_M, PARKED_Z_M

        d["occluder_bsdf"] = {"type": "diffuse", "reflectance": 0.05}
        for i in range(OCCLUDER_SLOTS):   # a dark Lambertian sphere in the water (parked until placed)
            d[f"occluder_{i}"] = {"type": "sphere", "center": [0.0, 0.0, PARKED_Z_M], "radius": PARKED_RADIUS_M,
                                  "bsdf": {"type": "ref", "id": "occluder_bsdf"},
                                  "exterior": {"type": "ref", "id": "water"}}
    return d


def _make_spectral(d: dict, settings: SceneSettings) -> None:
    """Turn the scene dictionary's scalars into spectra (neutral values; set per frame)."""
    from render.spectral import GRID, regular_spectrum, sensor_weight

    ones = np.ones(len(GRID))
    d["camera"]["srf"] = regular_spectrum(sensor_weight())   # wavelengths sampled ∝ QE·λ
    d["water"]["sigma_t"] = regular_spectrum(ones)
    d["water"]["albedo"] = regular_spectrum(0.5 * ones)
    d["sun"]["spectrum"] = regular_spectrum(ones)["values"]        # plugin spectra: values on GRID
    d["sun"]["sigma_t_spectrum"] = regular_spectrum(ones)["values"]
    if settings.sky == "uniform":
        d["sky"]["radiance"] = regular_spectrum(np.linspace(1.0, 2.0, len(GRID)))   # not constant: stays a spectrum
    elif settings.sky == "rayleigh":
        d["sky"]["spectrum"] = regular_spectrum(ones)["values"]


class WaterScene:
    """A compiled scene whose frame parameters are updated in place.

    Parameters
    ----------
    settings : SceneSettings
    """

    def __init__(self, settings: SceneSettings = SceneSettings()):
        from render.mitsuba_setup import choose_variant
        from render.spectral import spectral_variant

        self.variant = setup_mitsuba(spectral_variant(choose_variant()) if settings.spectral else None)
        import mitsuba as mi

        self.settings = settings
        self.scene = mi.load_dict(scene_dict(settings))
        self.params = mi.traverse(self.scene)
        self.frame: dict = {}

    def set_frame(self, *, sun_elevation_deg: float, sun_azimuth_deg: float, water,
                  heading_deg: float = 0.0, depth_m: float = 1.0, sky_ratio: float = 0.1,
                  surface_tilt_deg: float = 0.0, surface_tilt_azimuth_deg: float = 0.0,
                  sky_dolp_max: float = SKY_DOLP_MAX, overcast_fraction: float = 0.0,
                  sun_dimming: float = 1.0, wind_speed_m_s: float = 0.0, occluders=(),
                  occluder_reflectance: float = 0.05, clouds=None) -> dict:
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
        occluders : sequence of render.occluders.Occluder
            Dark spheres in the water (needs ``SceneSettings(occluders=True)``).
        occluder_reflectance : float
            Their diffuse reflectance [0, 1].
        clouds : render.clouds.CloudField or None
            Patchy cloud (needs ``SceneSettings(clouds=True)``); a cloud in
            front of the sun dims it by its ``sun_factor`` on top of ``sun_dimming``.

        Returns
        -------
        dict
            The refracted-sun geometry (:func:`physics.refracted_sun`).
        """
        setup_mitsuba(self.variant)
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
        if occluders and not self.settings.occluders:
            raise ValueError("occluders need a scene built with SceneSettings(occluders=True)")
        if clouds is not None and not self.settings.clouds:
            raise ValueError("patchy cloud needs a scene built with SceneSettings(clouds=True)")
        if not (math.isfinite(occluder_reflectance) and 0.0 <= occluder_reflectance <= 1.0):
            raise ValueError(f"occluder_reflectance must be in [0, 1] (got {occluder_reflectance})")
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
        cloud_factor = clouds.sun_factor(sun["to_sun_air"]) if clouds is not None else 1.0
        p["sun.irradiance"] = float(sun["beam_factor"]) * float(sun_dimming) * cloud_factor  # E_sun = 1 (undimmed)
        if self.settings.waves:
            p["surface.bsdf.mean_square_slope"] = mss
        p["sun.t_avg"] = sun["t_avg"]
        p["sun.t_diff"] = sun["t_diff"]
        p["sun.t_cross"] = sun["t_cross"]
        p["sun.sigma_t"] = float(water.sigma_t_per_m)
        p["camera.heading"] = float(heading_deg)
        p["camera.depth"] = float(depth_m)
        if not self.settings.spectral:
            p["water.sigma_t.value.value"] = float(water.sigma_t_per_m)
            p["water.albedo.value.value"] = float(water.albedo)
        p["water.phase_function.particle_fraction"] = float(water.particle_fraction)
        p["water.phase_function.g"] = float(water.g)
        p["water.phase_function.p_max"] = float(water.p_max)
        p["water.phase_function.depolarization"] = float(water.depolarization)
        if self.settings.sky == "uniform" and not self.settings.spectral:
            p["sky.radiance.value"] = float(sky_ratio) / math.pi  # E_sun = 1
        elif self.settings.sky == "rayleigh":
            p["sky.radiance"] = float(sky_ratio) / math.pi
            p["sky.sun"] = mi.Vector3f([float(x) for x in sun["to_sun_air"]])
            p["sky.dolp_max"] = float(sky_dolp_max)
            p["sky.overcast"] = float(overcast_fraction)
        if self.settings.spectral:
            self._set_spectra(water, float(sun_elevation_deg), float(sky_ratio))
        if self.settings.clouds:
            self._set_clouds(clouds)
        if self.settings.occluders:
            self._set_occluders(list(occluders), float(depth_m), float(occluder_reflectance))
        p.update()
        self.frame = dict(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg),
                          heading_deg=float(heading_deg), depth_m=float(depth_m), water=water.name,
                          surface_tilt_deg=float(surface_tilt_deg),
                          surface_tilt_azimuth_deg=float(surface_tilt_azimuth_deg),
                          sky_ratio=float(sky_ratio) if self.settings.sky != "none" else 0.0,
                          sky_dolp_max=float(sky_dolp_max), overcast_fraction=float(overcast_fraction),
                          sun_dimming=float(sun_dimming), wind_speed_m_s=float(wind_speed_m_s))
        return sun

    def _set_spectra(self, water, elevation_deg: float, sky_ratio: float) -> None:
        import mitsuba as mi

        from render.spectral import sun_and_sky, water_spectra

        p = self.params
        c, albedo = water_spectra(water)
        sun, sky = sun_and_sky(elevation_deg, 1.0)    # sky: relative, QE-weighted mean 1
        p["water.sigma_t.value.values"] = mi.Float(c.tolist())
        # a regular spectrum needs some mass: an albedo of 1e-9 scatters nothing measurable
        p["water.albedo.value.values"] = mi.Float(np.maximum(albedo, 1e-9).tolist())
        p["sun.sigma_t_spectrum"] = mi.Float(c.tolist())
        p["sun.spectrum"] = mi.Float(sun.tolist())
        if self.settings.sky == "uniform":
            p["sky.radiance.values"] = mi.Float((sky * max(sky_ratio, 1e-9) / math.pi).tolist())
        elif self.settings.sky == "rayleigh":
            p["sky.spectrum"] = mi.Float(sky.tolist())

    def _set_clouds(self, clouds) -> None:
        import mitsuba as mi

        p = self.params
        if clouds is None:
            p["sky.cloud_threshold"] = mi.Float(1.0e3)   # nowhere cloud
            return
        p["sky.cloud_omega"] = mi.Float([float(x) for x in clouds.omega.ravel()])
        p["sky.cloud_phase"] = mi.Float([float(x) for x in clouds.phase])
        p["sky.cloud_kappa"] = mi.Float(float(clouds.kappa))
        p["sky.cloud_threshold"] = mi.Float(float(clouds.threshold))
        p["sky.cloud_brightness"] = mi.Float(float(clouds.brightness))

    def _set_occluders(self, occluders, depth_m: float, reflectance: float) -> None:
        import mitsuba as mi

        from render.occluders import occluder_transforms

        for i, (centre, radius) in enumerate(occluder_transforms(occluders, depth_m)):
            self.params[f"occluder_{i}.to_world"] = (mi.Transform4f().translate([float(x) for x in centre])
                                                     @ mi.Transform4f().scale(float(radius)))
        self.params["occluder_bsdf.reflectance.value"] = float(reflectance)

    def render(self, spp: int = 64, seed: int = 0) -> np.ndarray:
        """Render the current frame: Stokes (S0, S1, S2, S3) in the image frame, float32 [H, W, 4]."""
        import mitsuba as mi

        from render.plugins.image_stokes import stokes_from_film

        if not self.frame:
            raise ValueError("call set_frame(...) before render()")
        setup_mitsuba(self.variant)
        if int(spp) < 1:
            raise ValueError(f"spp must be >= 1 (got {spp})")
        img = mi.render(self.scene, spp=int(spp), seed=int(seed))
        return stokes_from_film(img)
