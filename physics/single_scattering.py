"""Analytic single-scattering model of the underwater polarization pattern.

A camera at ``depth_m`` under a flat surface looks straight up through an
equidistant fisheye (:class:`physics.fisheye.FisheyeCamera`). Sunlight
refracts at the surface (Snell), leaves it partly polarized (Fresnel
transmission), is scattered once toward the camera by water molecules and
particles (:func:`physics.scattering.water_scattering_mueller`) and is attenuated
along the way (Beer–Lambert). The model returns, per pixel, the Stokes
vector of that light in the image-frame convention of docs/design.md.

Frame used inside ("camera frame", heading h = 0): x toward relative azimuth
90°, y toward relative azimuth 0° (image up at the centre), z up. A pixel at
image polar angle φ sees light arriving from relative azimuth α = φ − 90°
(docs/design.md: φ = 90° + (α − h)); the sun sits at relative azimuth
``sun_heading_deg`` = sun azimuth − camera heading.

Steps, one function each (in :mod:`physics.single_scattering_steps`):

1. :func:`refracted_sun_direction` — Snell, vector form.
2. :func:`incident_stokes` — Fresnel transmission of unpolarized sunlight,
   in the refracted beam's s/p basis.
3. :func:`scattering_geometry` — scattering angle and scattering-plane normal.
4. :func:`frame_rotation` — cos 2ψ, sin 2ψ between two Stokes bases
   (s/p → scattering plane → (e_θ, e_α) → image axes).
5. :func:`path_weight` — Beer–Lambert integral along the line of sight.

:func:`single_scattering_stokes_at` composes them for arbitrary viewing
directions; :func:`single_scattering_stokes` for every pixel of a camera
(pixel geometry computed once per camera and cached).

Why the AoP ignores attenuation, and what it does depend on: the
Beer–Lambert path weight (:func:`path_weight`) is one positive scalar per
pixel, so ``sigma_t_per_m``, ``albedo`` and ``depth_m`` scale S of a pixel
by one positive factor: the AoP is exactly independent of them, the DoLP
too (their effect on DoLP in renders comes from multiple scattering).
The *scattering* parameters (``particle_fraction``, ``particle_g``,
``particle_p_max``, and ``depolarization`` when particles are present)
change the DoLP and also the AoP (by degrees at low sun): the refracted sun is partly
polarized (Fresnel, DoP 0.22 at 5° elevation, 0.10 at 20°, 0.03 at 45°,
0 at 90°), the water matrix passes that polarization on through M22, M33
(which → M11 forward, Voss & Fry 1984) while creating its own through
M12, and the particles' M12 : M22 : M33 differ from Rayleigh's
(:func:`physics.scattering.particle_mueller`), so the mix of transmitted
and created polarization, hence the AoP, depends on them. The effect
vanishes for a sun at the zenith (unpolarized refracted sun) and for pure
molecular water (any ρ), and grows toward low sun and near the refracted
sun, where forward-peaked particles pass the Fresnel polarization on.
At a low sun the difference between the scene waters and pure water
reaches several degrees RMS (tens of degrees near the refracted sun), and
falls to a fraction of a degree at a high sun, so a fit with the pure-water
model sees a water-dependent bias at low sun; tests/test_single_scattering.py
bounds the effect per elevation.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike
from jaxtyping import Array, Bool, Float

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.scattering import check_water_parameters, water_mueller_elements
from physics.single_scattering_steps import (Vec3, _components, _cross, _dot, frame_rotation,  # noqa: F401
                                             incident_stokes, path_weight, refracted_sun_direction,
                                             refraction_basis, scattering_geometry)
from physics.snell import N_WATER
from physics.stokes import aop_deg, dolp, rotate_linear_components
from physics.validate import require_broadcastable, require_finite, require_range


# --- composition ------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class _ViewGeometry:
    view: Vec3       # unit viewing direction
    e_theta: Vec3    # unit vector of increasing zenith angle
    cos_2phi: object
    sin_2phi: object


def _view_geometry(zenith_deg, phi_deg, xp=jnp) -> _ViewGeometry:
    """Viewing direction and its e_θ in the camera frame, from (θ, φ).

    α = φ − 90°, so sin α = −cos φ, cos α = sin φ (image x = −camera x: the
    upward image is the mirror of a map); e_α = (cos α, −sin α, 0) is implied.
    """
    th = xp.radians(zenith_deg)
    ph = xp.radians(phi_deg)
    st, ct = xp.sin(th), xp.cos(th)
    sa, ca = -xp.cos(ph), xp.sin(ph)
    return _ViewGeometry((st * sa, st * ca, ct), (ct * sa, ct * ca, -st),
                         xp.cos(2 * ph), xp.sin(2 * ph))


def _stokes_kernel(sun_elevation_deg, sun_heading_deg, geom: _ViewGeometry, water: dict,
                   attenuate: bool):
    """The model for broadcast-compatible per-frame values [...] and per-pixel geometry."""
    n_water = water["n_water"]
    s = _components(refracted_sun_direction(sun_elevation_deg, sun_heading_deg, n_water))
    i_in, q_in, u_in, v_in = _components(incident_stokes(sun_elevation_deg, n_water))
    e_s, e_p = refraction_basis(sun_heading_deg, s)
    cos_theta, e_perp = scattering_geometry(s, geom.view, e_s)
    # s/p basis → scattering-plane basis (e_∥in, e_⊥) of the incident beam.
    e_par_in = _cross(s, e_perp)                            # e_⊥ × k_in, k_in = −s
    q, u = rotate_linear_components(q_in, u_in, *frame_rotation(e_s, e_p, e_par_in))
    m11, m12, m22, m33, m44 = water_mueller_elements(
        cos_theta, water["particle_fraction"], water["particle_g"], water["particle_p_max"],
        water["depolarization"])
    # The scattering matrix is block-diagonal (physics.scattering).
    i_out, q, u, v_out = m11 * i_in + m12 * q, m12 * i_in + m22 * q, m33 * u, m44 * v_in
    # Scattered beam: (e_∥out, e_⊥) → (e_θ, e_α) → image axes (rotation by −φ).
    e_par_out = _cross(geom.view, e_perp)                   # e_⊥ × k_out, k_out = −view
    q, u = rotate_linear_components(q, u, *frame_rotation(e_par_out, e_perp, geom.e_theta))
    q, u = rotate_linear_components(q, u, geom.cos_2phi, -geom.sin_2phi)
    stokes = (i_out, q, u, v_out)
    if attenuate:
        w = path_weight(geom.view[2], s[2], water["depth_m"], water["sigma_t_per_m"],
                        water["albedo"])
        stokes = tuple(w * x for x in stokes)
    return jnp.stack(jnp.broadcast_arrays(*stokes), -1)


def _water(n_water, particle_fraction, particle_g, particle_p_max, depolarization, depth_m,
           sigma_t_per_m, albedo):
    """The water parameters as one pytree for the jitted kernels (and whether to attenuate)."""
    attenuate = sigma_t_per_m is not None
    return dict(n_water=n_water, particle_fraction=particle_fraction, particle_g=particle_g,
                particle_p_max=particle_p_max, depolarization=depolarization, depth_m=depth_m,
                sigma_t_per_m=sigma_t_per_m if attenuate else 1.0, albedo=albedo), attenuate


@functools.partial(jax.jit, static_argnames=("attenuate",))
def _stokes_at_jit(sun_elevation_deg, sun_heading_deg, zenith_deg, phi_deg, water, attenuate):
    geom = _view_geometry(jnp.asarray(zenith_deg), jnp.asarray(phi_deg))
    return _stokes_kernel(sun_elevation_deg, sun_heading_deg, geom, water, attenuate)


@functools.partial(jax.jit, static_argnames=("camera", "attenuate"))
def _camera_stokes_jit(sun_elevation_deg, sun_heading_deg, water, camera, attenuate):
    geom, inside = _camera_geometry(camera, bool(jax.config.jax_enable_x64))
    per_frame = [sun_elevation_deg, sun_heading_deg, *jax.tree_util.tree_leaves(water)]
    batch = jnp.broadcast_shapes(*(jnp.shape(x) for x in per_frame))

    def frame(x):  # [*B] → [*B, 1, 1] against the [H, W] pixel grid
        return jnp.broadcast_to(jnp.asarray(x), batch)[..., None, None]

    S = _stokes_kernel(frame(sun_elevation_deg), frame(sun_heading_deg), geom,
                       jax.tree_util.tree_map(frame, water), attenuate)
    return jnp.where(inside[..., None], S, 0.0)


def _check_inputs(sun_elevation_deg, sun_heading_deg, n_water, particle_fraction, particle_g,
                  particle_p_max, depolarization, depth_m, sigma_t_per_m, albedo, **more):
    require_range("sun_elevation_deg", sun_elevation_deg, 0.0, 90.0, lo_open=True, unit="°")
    require_finite("sun_heading_deg", sun_heading_deg)
    require_range("n_water", n_water, 1.0, None)
    check_water_parameters(particle_fraction=particle_fraction, g=particle_g,
                           p_max=particle_p_max, depolarization=depolarization)
    require_range("depth_m", depth_m, 0.0, None, unit=" m")
    require_range("albedo", albedo, 0.0, 1.0)
    arrays = dict(sun_elevation_deg=sun_elevation_deg, sun_heading_deg=sun_heading_deg,
                  n_water=n_water, particle_fraction=particle_fraction, particle_g=particle_g,
                  particle_p_max=particle_p_max, depolarization=depolarization,
                  depth_m=depth_m, albedo=albedo, **more)
    if sigma_t_per_m is not None:
        require_range("sigma_t_per_m", sigma_t_per_m, 0.0, None, lo_open=True, unit=" m⁻¹")
        arrays["sigma_t_per_m"] = sigma_t_per_m
    return require_broadcastable(**arrays)


_WATER_DOC = """
    n_water : array
        Refractive index of water [unitless], ≥ 1 (default 1.333).
    particle_fraction : array
        Particles' share of the scattering coefficient b_p/b [unitless], 0..1
        (default 0: pure-water Rayleigh scattering).
    particle_g : array
        Henyey–Greenstein asymmetry of the particles [unitless] (default 0.8).
    particle_p_max : array
        Particles' maximum DoLP for unpolarized light [unitless] (default 0.5).
    depolarization : array
        Molecular depolarization factor ρ [unitless] (default 0; pure water ≈ 0.039).
    depth_m : array
        Camera depth below the flat surface [m] (default 1).
    sigma_t_per_m : array or None
        Beam attenuation coefficient c [m⁻¹]. None (default): no attenuation,
        S per unit scattering coefficient and unit path length [sr⁻¹].
    albedo : array
        Single-scattering albedo b/c [unitless] (used with ``sigma_t_per_m``).
"""


def single_scattering_stokes_at(sun_elevation_deg: ArrayLike, sun_heading_deg: ArrayLike,
                                zenith_deg: ArrayLike, phi_deg: ArrayLike, *,
                                n_water: ArrayLike = N_WATER, particle_fraction: ArrayLike = 0.0,
                                particle_g: ArrayLike = 0.8, particle_p_max: ArrayLike = 0.5,
                                depolarization: ArrayLike = 0.0, depth_m: ArrayLike = 1.0,
                                sigma_t_per_m: ArrayLike | None = None,
                                albedo: ArrayLike = 1.0) -> Float[Array, "*batch 4"]:
    """Single-scattered sunlight seen along arbitrary in-water directions (all inputs broadcast).

    Parameters
    ----------
    sun_elevation_deg : array
        Solar elevation in air [°], (0, 90].
    sun_heading_deg : array
        Sun azimuth minus camera heading [°].
    zenith_deg : array
        In-water zenith angle θ of the viewing direction [°].
    phi_deg : array
        Image polar angle φ of that direction, from image +x toward +y [°]
        (its relative azimuth is φ − 90°).
    """ + _WATER_DOC + """
    Returns
    -------
    Array [..., 4]
        (S0, S1, S2, S3) in the image frame at that direction: AoP = φ + β for
        an E-field cos β·e_θ + sin β·e_α (docs/design.md). Per unit solar
        irradiance normal to the beam in air [sr⁻¹, or W m⁻² sr⁻¹ per W m⁻²
        with attenuation].
    """
    require_range("zenith_deg", zenith_deg, 0.0, 180.0, unit="°")
    require_finite("phi_deg", phi_deg)
    _check_inputs(sun_elevation_deg, sun_heading_deg, n_water, particle_fraction, particle_g,
                  particle_p_max, depolarization, depth_m, sigma_t_per_m, albedo,
                  zenith_deg=zenith_deg, phi_deg=phi_deg)
    water, attenuate = _water(n_water, particle_fraction, particle_g, particle_p_max,
                              depolarization, depth_m, sigma_t_per_m, albedo)
    return _stokes_at_jit(sun_elevation_deg, sun_heading_deg, zenith_deg, phi_deg, water,
                          attenuate)


@functools.lru_cache(maxsize=16)
def _camera_geometry(camera: FisheyeCamera, x64: bool):
    """Per-pixel geometry of a camera as read-only NumPy constants (once per camera and dtype)."""
    with jax.ensure_compile_time_eval():
        zenith, phi, inside = (np.asarray(a) for a in pixel_polar(camera))
    dtype = np.float64 if x64 else np.float32
    g = _view_geometry(zenith.astype(np.float64), phi.astype(np.float64), xp=np)

    def const(a):
        a = np.ascontiguousarray(a, dtype=dtype)
        a.setflags(write=False)
        return a

    geom = _ViewGeometry(tuple(map(const, g.view)), tuple(map(const, g.e_theta)),
                         const(g.cos_2phi), const(g.sin_2phi))
    inside = np.array(inside, dtype=bool)
    inside.setflags(write=False)
    return geom, inside


def image_circle_mask(camera) -> Bool[Array, "h w"]:
    """True for pixels inside the camera's image circle (θ ≤ fov/2); the model is 0 outside."""
    if not isinstance(camera, FisheyeCamera):
        raise ValueError(f"camera must be a FisheyeCamera (got {type(camera).__name__})")
    return jnp.asarray(_camera_geometry(camera, bool(jax.config.jax_enable_x64))[1])


def single_scattering_stokes(sun_elevation_deg: ArrayLike, sun_heading_deg: ArrayLike,
                             camera, *, n_water: ArrayLike = N_WATER,
                             particle_fraction: ArrayLike = 0.0, particle_g: ArrayLike = 0.8,
                             particle_p_max: ArrayLike = 0.5, depolarization: ArrayLike = 0.0,
                             depth_m: ArrayLike = 1.0, sigma_t_per_m: ArrayLike | None = None,
                             albedo: ArrayLike = 1.0) -> Float[Array, "*batch h w 4"]:
    """Per-pixel Stokes image of refracted, Fresnel-polarized sunlight scattered once.

    Vectorized over frames: the per-frame inputs broadcast to a batch shape
    B and the result is ``[*B, H, W, 4]``. Differentiable in
    ``sun_elevation_deg`` and ``sun_heading_deg`` (and the water
    parameters) and usable under ``jax.jit``/``vmap``/``grad`` (input checks
    are skipped on tracers). Pixels outside the image circle are 0.

    Parameters
    ----------
    sun_elevation_deg : array [*B]
        Solar elevation in air [°], (0, 90].
    sun_heading_deg : array [*B]
        Sun azimuth minus camera heading [°]; 0 puts the sun at image top.
    camera : FisheyeCamera
        The upward-looking equidistant fisheye (a static, hashable object).
    """ + _WATER_DOC + """
    Returns
    -------
    Array [*B, H, W, 4]
        (S0, S1, S2, S3) per pixel in the image frame (docs/design.md
        conventions), per unit solar irradiance normal to the beam in air.

    Notes
    -----
    Single scattering of the direct sun only: no skylight, no multiple
    scattering, no surface waves, no reflection from the surface's
    underside. Lines of sight below the horizontal see an unbounded water
    body. These are the model's known departures from a full render
    (docs/design.md, "Model mismatch is real").

    References
    ----------
    Horváth, G. & Varjú, D. (2004). *Polarized Light in Animal Vision*, ch. 14.
    Hansen & Travis (1974) for the scattering matrix; Born & Wolf (1999) for
    Fresnel; the method is that of S. Aghajanzadeh et al., "Global Underwater
    Geolocation from Time-Lapse Polarization Imagery" (§2).
    """
    if not isinstance(camera, FisheyeCamera):
        raise ValueError(f"camera must be a FisheyeCamera (got {type(camera).__name__})")
    _check_inputs(sun_elevation_deg, sun_heading_deg, n_water, particle_fraction, particle_g,
                  particle_p_max, depolarization, depth_m, sigma_t_per_m, albedo)
    water, attenuate = _water(n_water, particle_fraction, particle_g, particle_p_max,
                              depolarization, depth_m, sigma_t_per_m, albedo)
    return _camera_stokes_jit(sun_elevation_deg, sun_heading_deg, water, camera, attenuate)


def single_scattering_aop_dolp(sun_elevation_deg: ArrayLike, sun_heading_deg: ArrayLike,
                               camera, **water):
    """AoP [°] in (−90°, 90°] and DoLP [unitless] images of :func:`single_scattering_stokes`.

    Returns
    -------
    aop_deg : Array [*B, H, W]
        0 outside the image circle (see :func:`image_circle_mask`).
    dolp : Array [*B, H, W]
        0 outside the image circle.
    """
    S = single_scattering_stokes(sun_elevation_deg, sun_heading_deg, camera, **water)
    return aop_deg(S), dolp(S)


__all__ = ["refracted_sun_direction", "incident_stokes", "refraction_basis",
           "scattering_geometry", "frame_rotation", "path_weight",
           "single_scattering_stokes", "single_scattering_stokes_at",
           "single_scattering_aop_dolp", "image_circle_mask"]
