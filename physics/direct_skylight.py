"""The sky seen directly through Snell's window: its refracted radiance and polarization per view.

A camera under a flat surface that looks up at an in-water zenith angle
θw below the critical angle θc = asin(1/n) sees, besides the light
scattered in the water, the sky itself: the beam that arrives along the
view left the sky at θa = asin(n sin θw) with the same azimuth, and was
Fresnel-transmitted into the water with the n² radiance gain
(:func:`physics.sky_dome.transmitted_sky_stokes`, the one formula for that
beam; its sky is the Rayleigh dome of :mod:`physics.skylight`). Per unit
sky ratio r = πL/E_sun,

    S_direct(v) = n² M_T(θa) S_sky(ω_a(v)) / π     (θw < θc),   0 outside,

attenuated along the path by exp(−c·d / cos θw). That factor is left out
here: it sets the direct term's level against the scattered terms (the
fit's weight for it absorbs its mean) and tilts it across the window by
exp(−c·d·(1/cos θw − 1)) ≥ exp(−0.51·c·d) at the edge: 0.8 for a clear
lake 1 m deep (c·d = 0.4), but 0.09 for coastal water 2 m deep (c·d =
4.8), where the direct sky is faint (the fitted weight ~0.002) and this
matters least. The transmittance falls to zero
at the window's edge (grazing incidence in air), so the term is
continuous there, though steep.

The term is evaluated per pixel, not tabulated: it is closed-form, and
its fall to zero at the window's edge goes as cos θa = √(1 − n² sin² θw)
(both Fresnel transmittances vanish at grazing incidence), a square-root
edge at θc that a table's zenith grid cannot hold (θc = 48.6° falls
between 2° nodes and moves with n; a trilinear lookup leaks the term
past θc and misplaces its fall by up to a third of its value). For a
camera, everything but the sky's dependence on the sun is fixed per pixel
(the beam's direction in air, its Stokes bases, the transmission matrix,
the rotations into the image frame) and kept once per camera
(:func:`direct_skylight_stokes`), so an evaluation costs a few dot
products per pixel. In clear, shallow water it is the brightest light
inside the window: the scattered light is of order b·d of it (b the
scattering coefficient, d the depth), so there the AoP a camera sees
inside the window is the refracted sky's, not the water's.

References
----------
.. [1] G. Horváth, D. Varjú, *Polarized Light in Animal Vision*, Springer
   (2004), ch. 14 (the sky's polarization pattern seen through Snell's window).
.. [2] C. D. Mobley, *Light and Water*, Academic Press (1994), §4.1 (n² law).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

import numpy as np

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.single_scattering import _view_geometry
from physics.single_scattering_steps import frame_rotation
from physics.sky_dome import (_sun_air, horizontal_basis, rayleigh_sky_stokes, transmitted_radiance_mueller,
                              transmitted_sky_stokes)
from physics.snell import N_WATER, critical_angle_deg
from physics.stokes import rotate_linear_components


def _beam_in_air(geom, zen, n_water: float):
    """(inside the window, ω_a, θa [°]) of the sky beam seen along each view of ``geom`` (zenith ``zen`` [°])."""
    with jax.ensure_compile_time_eval():
        theta_c = float(critical_angle_deg(n_water))
    inside = zen < theta_c
    sin_a = jnp.clip(float(n_water) * jnp.sin(jnp.radians(zen)), 0.0, 1.0)
    scale = jnp.where(inside, float(n_water), 0.0)            # horizontal part grows by sin θa / sin θw = n
    to_air = (geom.view[0] * scale, geom.view[1] * scale, jnp.sqrt(1.0 - sin_a * sin_a))
    return inside, to_air, jnp.degrees(jnp.arcsin(sin_a))


def direct_skylight_local(sun_elevation_deg, zenith_deg, dphi_deg, *, dolp_max=0.75, n_water: float = N_WATER):
    """The sky seen directly along views at (θw, Δφ), sun at heading 0, per unit sky ratio.

    Parameters
    ----------
    sun_elevation_deg : float
        Solar elevation in air [°].
    zenith_deg, dphi_deg : array
        View zenith angle θw in water [°] and image polar angle φ − h [°].
    dolp_max : float
        The sky's maximum DoLP δ [unitless]; the result is affine in δ.
    n_water : float
        Refractive index [unitless].

    Returns
    -------
    (I, Q, U) : tuple of Array [...]
        In the basis (e_θ, ·) of each view [sr⁻¹ per unit solar
        irradiance]; 0 outside the window.
    """
    zen = jnp.asarray(zenith_deg)
    geom = _view_geometry(zen, jnp.asarray(dphi_deg))
    inside, to_air, theta_a = _beam_in_air(geom, zen, n_water)
    e_s, e_p, (i, q, u) = transmitted_sky_stokes(geom.view, to_air, theta_a, sun_elevation_deg, 0.0, dolp_max,
                                                 n_water)
    q, u = rotate_linear_components(q, u, *frame_rotation(e_s, e_p, geom.e_theta))
    return tuple(jnp.where(inside, x, 0.0) for x in (i, q, u))


def direct_skylight_stokes_at(sun_elevation_deg, sun_heading_deg, zenith_deg, phi_deg, *, dolp_max=0.75,
                              n_water: float = N_WATER):
    """The direct sky along views at (θw, image polar angle φ) in the image frame, per unit sky ratio.

    Parameters
    ----------
    sun_elevation_deg, sun_heading_deg : scalar
        Solar elevation [°] and sun azimuth − camera heading [°].
    zenith_deg, phi_deg : array [...]
        View zenith angle in water θw [°] and image polar angle φ [°].
    dolp_max : scalar
        The sky's maximum DoLP δ [unitless].
    n_water : float
        Refractive index [unitless].

    Returns
    -------
    Array [..., 3]
        (S0, S1, S2) in the image frame (AoP = φ + β) [sr⁻¹ per unit solar irradiance]; 0 outside the window.
    """
    phi = jnp.asarray(phi_deg)
    i, q, u = direct_skylight_local(sun_elevation_deg, zenith_deg, phi - sun_heading_deg, dolp_max=dolp_max,
                                    n_water=n_water)
    q, u = rotate_linear_components(q, u, jnp.cos(2 * jnp.radians(phi)), -jnp.sin(2 * jnp.radians(phi)))
    return jnp.stack([i, q, u], -1)


#: Sub-samples per side of the footprint of a pixel that the window's edge crosses.
EDGE_SUBSAMPLES = 6


def _beam_constants(zenith_deg, phi_deg, n_water: float) -> np.ndarray:
    """[18, ...] per view (float64): everything of the direct term that does not move with the sun.

    The beam's direction in air ω_a and its basis (e_s, e_p in air), the
    transmission matrix with the n²/π gain (rows I, Q of columns I, Q; the
    U row's own element), and the two rotations (the water basis into e_θ,
    then e_θ into the image frame), all 0 outside the window.
    """
    with jax.ensure_compile_time_eval(), jax.enable_x64(True):
        zen = jnp.asarray(zenith_deg, dtype=jnp.float64)
        geom = _view_geometry(zen, jnp.asarray(phi_deg, dtype=jnp.float64))
        window, to_air, theta_a = _beam_in_air(geom, zen, n_water)
        window = np.asarray(window)
        fallback = (jnp.ones_like(zen), jnp.zeros_like(zen), jnp.zeros_like(zen))
        e_s, e_p_w = horizontal_basis(geom.view, fallback)
        _, e_p_a = horizontal_basis(to_air, fallback)
        m = transmitted_radiance_mueller(theta_a, n_water)
        rot = frame_rotation(e_s, e_p_w, geom.e_theta)
        cols = [*to_air, *e_s, *e_p_a, m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1], m[..., 2, 2],
                *rot, geom.cos_2phi, -geom.sin_2phi]
        return np.stack([np.where(window, np.asarray(c), 0.0) for c in cols])


@functools.lru_cache(maxsize=16)
def _camera_constants(camera: FisheyeCamera, n_water: float, x64: bool):
    """Per-pixel constants of :func:`direct_skylight_stokes` (NumPy, once per camera, index and dtype).

    A pixel records the mean radiance over its footprint. Elsewhere the
    term is smooth and its value at the centre stands for that mean; where
    the window's edge crosses the footprint it is not, so those pixels
    (``edge``, flat indices) carry EDGE_SUBSAMPLES² points of their
    footprint (``sub`` [18, n_edge, S²]) and their centre entries are 0.
    """
    s = EDGE_SUBSAMPLES
    offsets = [((i + 0.5) / s - 0.5, (j + 0.5) / s - 0.5) for j in range(s) for i in range(s)]
    with jax.ensure_compile_time_eval():
        zen, phi, inside = (np.asarray(a) for a in pixel_polar(camera))
        polar = [tuple(np.asarray(a) for a in pixel_polar(camera, o)) for o in offsets]
        theta_c = float(critical_angle_deg(n_water))
    seen = np.stack([(z < theta_c) for z, _, _ in polar])                       # [S², H, W]
    edge = inside & seen.any(0) & ~seen.all(0)
    centre = _beam_constants(zen, phi, n_water) * (inside & ~edge)
    idx = np.flatnonzero(edge)
    sub = np.stack([_beam_constants(z.reshape(-1)[idx], p.reshape(-1)[idx], n_water) for z, p, _ in polar], -1)
    dtype = np.float64 if x64 else np.float32
    out = tuple(np.ascontiguousarray(a, dtype=d) for a, d in ((centre, dtype), (sub, dtype), (idx, np.int32)))
    for a in out:
        a.setflags(write=False)
    return out


def _direct_from_constants(c, sun_elevation_deg, sun_heading_deg, dolp_max):
    """(S0, S1, S2) [..., 3] of views given their :func:`_beam_constants` c [18, ...]."""
    to_air, e_s, e_p_a = (c[0], c[1], c[2]), (c[3], c[4], c[5]), (c[6], c[7], c[8])
    m00, m01, m10, m11, m22, r_c, r_s, p_c, p_s = (c[k] for k in range(9, 18))
    i_a, q_a, u_a = rayleigh_sky_stokes(to_air, _sun_air(sun_elevation_deg, sun_heading_deg), e_s, e_p_a,
                                        dolp_max)
    q, u = rotate_linear_components(m10 * i_a + m11 * q_a, m22 * u_a, r_c, r_s)
    q, u = rotate_linear_components(q, u, p_c, p_s)
    return jnp.stack([m00 * i_a + m01 * q_a, q, u], -1)


def direct_skylight_stokes(sun_elevation_deg, sun_heading_deg, camera: FisheyeCamera, *, dolp_max=0.75,
                           n_water: float = N_WATER):
    """Per-pixel Stokes image [H, W, 3] of the direct sky in the image frame, per unit sky ratio.

    :func:`direct_skylight_stokes_at` at every pixel of ``camera``, averaged
    over the footprint of the pixels the window's edge crosses (0 outside
    the window and the image circle), from per-camera constants: only the
    sky's pattern moves with the sun. Parameters as
    :func:`direct_skylight_stokes_at`, with the camera's pixels for the views.

    Returns
    -------
    Array [H, W, 3]
        (S0, S1, S2) [sr⁻¹ per unit solar irradiance].
    """
    centre, sub, idx = _camera_constants(camera, float(n_water), bool(jax.config.jax_enable_x64))
    img = _direct_from_constants(jnp.asarray(centre), sun_elevation_deg, sun_heading_deg, dolp_max)
    if idx.size == 0:
        return img
    edge = _direct_from_constants(jnp.asarray(sub), sun_elevation_deg, sun_heading_deg, dolp_max).mean(-2)
    return img.reshape(-1, 3).at[jnp.asarray(idx)].set(edge).reshape(img.shape)


__all__ = ["direct_skylight_local", "direct_skylight_stokes", "direct_skylight_stokes_at"]
