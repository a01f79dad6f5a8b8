"""A camera under a tilted flat surface, seen from the surface's own frame.

Under a flat surface with unit normal n, the light field in the water is
that of a level surface in the frame whose vertical is n: refraction,
Snell's window and the Fresnel plane of incidence are all fixed by n, and
the sky in air is polarized about the sun whatever the frame. So a model of
a level surface serves a tilted one if every pixel's direction, the sun and
the polarization reference are rotated into the surface frame first, and
the result is rotated back. This module does those rotations; the model
stays where it is (:mod:`physics.single_scattering`, :mod:`physics.skylight`).

Camera frame (:mod:`physics.single_scattering`): +z the optical axis (up),
+y the camera heading (image up), a direction at zenith θ and relative
azimuth α is (sin θ sin α, sin θ cos α, cos θ). The tilt is given by its
components (t_x, t_y) = τ·(sin a, cos a) [°]: the normal leans by τ toward
relative azimuth a. The rotation taking n to +z is about the horizontal
axis (cos a, −sin a, 0) by τ, i.e. the rotation vector ω = (t_y, −t_x, 0)
[rad after conversion], smooth through τ = 0 (Rodrigues' formula).

For a pixel with camera basis (e_θ, e_α) and surface-frame basis
(e_θ′, e_α′) (same handedness: the rotation is proper), an E-field
cos β′ e_θ′ + sin β′ e_α′ is cos(β′ + γ) e_θ + sin(β′ + γ) e_α with γ
the angle from e_θ to e_θ′ about the ray, so the image AoP φ + β is the
surface model's image AoP φ′ + β′ plus Δ = φ − φ′ + γ.

References
----------
.. [1] O. Rodrigues, J. Math. Pures Appl. 5, 380 (1840) (the rotation formula).
.. [2] G. Horváth, D. Varjú, *Polarized Light in Animal Vision*, Springer
   (2004), ch. 14 (Snell's window under a flat surface).
"""

from __future__ import annotations

import jax.numpy as jnp

from physics.fisheye import pixel_polar
from physics.single_scattering import _view_geometry
from physics.stokes import rotate_linear_components


def surface_rotation(tilt_x_deg, tilt_y_deg):
    """The rotation matrix [3, 3] taking the surface normal to the camera's +z (camera → surface frame).

    Parameters
    ----------
    tilt_x_deg, tilt_y_deg : scalar
        Tilt components τ·sin a, τ·cos a [°], a the tilt's azimuth relative to the camera heading.
    """
    wx, wy = jnp.radians(tilt_y_deg), -jnp.radians(tilt_x_deg)
    t2 = wx * wx + wy * wy
    t = jnp.sqrt(t2 + 1e-30)
    # sin t / t and (1 − cos t)/t², by their series below 1e-4 rad (no 0/0 at a level surface).
    small = t < 1e-4
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / jnp.where(small, 1.0, t2))
    k = jnp.array([[0.0, 0.0, wy], [0.0, 0.0, -wx], [-wy, wx, 0.0]])
    return jnp.eye(3) + a * k + b * (k @ k)


def tilt_components(tilt_deg, azimuth_deg):
    """(t_x, t_y) = τ·(sin a, cos a) [°]: a normal leaning τ toward azimuth a from the camera heading."""
    a = jnp.radians(azimuth_deg)
    return (tilt_deg * jnp.sin(a), tilt_deg * jnp.cos(a))


def surface_tilt_of_camera(camera_tilt_deg, camera_tilt_azimuth_deg):
    """The level surface's tilt (t_x, t_y) [°] in the frame of a camera that leans.

    A camera whose optical axis leans τ from the vertical toward azimuth b
    (from its heading, clockwise seen from above: 90° is toward East when
    the camera heads North) sees the vertical — a level surface's normal —
    lean τ toward b + 180°: (t_x, t_y) = −τ·(sin b, cos b).
    """
    return tilt_components(-camera_tilt_deg, camera_tilt_azimuth_deg)


def _direction(zenith_deg, azimuth_deg):
    th, al = jnp.radians(zenith_deg), jnp.radians(azimuth_deg)
    return jnp.stack([jnp.sin(th) * jnp.sin(al), jnp.sin(th) * jnp.cos(al), jnp.cos(th)], -1)


def _polar(v):
    """(zenith [°], relative azimuth [°]) of unit vectors [..., 3]."""
    return (jnp.degrees(jnp.arccos(jnp.clip(v[..., 2], -1.0, 1.0))),
            jnp.degrees(jnp.arctan2(v[..., 0], v[..., 1])))


def sun_in_surface_frame(sun_elevation_deg, sun_heading_deg, rotation):
    """The sun's elevation above the tilted surface and its heading in the surface frame [°] (arrays broadcast)."""
    s = _direction(90.0 - jnp.asarray(sun_elevation_deg), jnp.asarray(sun_heading_deg)) @ rotation.T
    zen, az = _polar(s)
    return 90.0 - zen, az


def pixels_in_surface_frame(zenith_deg, phi_deg, rotation):
    """Every pixel's direction in the surface frame and the AoP offset back to the camera image.

    Parameters
    ----------
    zenith_deg, phi_deg : array [H, W]
        The pixels' in-water zenith angle and image polar angle in the camera frame [°]
        (:func:`physics.fisheye.pixel_polar`).
    rotation : array [3, 3]
        :func:`surface_rotation`.

    Returns
    -------
    zenith_s, phi_s : array [H, W]
        The same directions' zenith angle from the surface normal and image polar angle in the
        surface frame [°].
    delta_deg : array [H, W]
        Δ = φ − φ′ + γ [°]: add it to the surface-frame image AoP to get the camera's.
    """
    g = _view_geometry(jnp.asarray(zenith_deg), jnp.asarray(phi_deg))
    v = jnp.stack(g.view, -1) @ rotation.T
    e_theta = jnp.stack(g.e_theta, -1) @ rotation.T
    # e_α = (cos α, −sin α, 0) with sin α = −cos φ, cos α = sin φ (:func:`_view_geometry`).
    ph = jnp.radians(jnp.asarray(phi_deg))
    e_alpha = jnp.stack([jnp.sin(ph), jnp.cos(ph), jnp.zeros_like(ph)], -1) @ rotation.T
    zen_s, az_s = _polar(v)
    e_theta_s = jnp.stack(_view_geometry(zen_s, az_s + 90.0).e_theta, -1)
    gamma = jnp.degrees(jnp.arctan2(jnp.sum(e_theta_s * e_alpha, -1), jnp.sum(e_theta_s * e_theta, -1)))
    phi_s = az_s + 90.0
    return zen_s, phi_s, jnp.asarray(phi_deg) - phi_s + gamma


def in_tilted_frame(level_stokes, sun_elevation_deg, sun_heading_deg, camera, tilt):
    """A level-surface model's Stokes image seen by a camera under a surface tilted by ``tilt``.

    Parameters
    ----------
    level_stokes : callable
        ``level_stokes(e, h, zenith_deg, phi_deg) -> [H, W, ≥3]``: the level model's Stokes in the
        image frame of arbitrary view directions (as
        :func:`physics.single_scattering.single_scattering_stokes_at`), sun at elevation e and heading h.
    sun_elevation_deg, sun_heading_deg : scalar
        The sun in the camera frame [°].
    camera : FisheyeCamera
    tilt : (float, float)
        The surface's tilt components (t_x, t_y) [°] in the camera frame.

    Returns
    -------
    Array [H, W, ≥3]
        (S0, S1, S2, …) in the camera's image frame; 0 outside the image circle.
    """
    rot = surface_rotation(*tilt)
    zen, phi, inside = pixel_polar(camera)
    e_s, h_s = sun_in_surface_frame(sun_elevation_deg, sun_heading_deg, rot)
    e_s = jnp.clip(e_s, 0.05, 90.0)     # a sun behind the surface: keep the model finite
    zs, ps, delta = pixels_in_surface_frame(zen, phi, rot)
    S = level_stokes(e_s, h_s, zs, ps)
    q, u = rotate_linear_components(S[..., 1], S[..., 2], jnp.cos(2 * jnp.radians(delta)),
                                    -jnp.sin(2 * jnp.radians(delta)))
    S = jnp.concatenate([S[..., :1], q[..., None], u[..., None], S[..., 3:]], -1)
    return jnp.where(inside[..., None], S, 0.0)


__all__ = ["in_tilted_frame", "pixels_in_surface_frame", "sun_in_surface_frame", "surface_rotation",
           "surface_tilt_of_camera", "tilt_components"]
