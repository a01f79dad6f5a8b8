"""The tilted-surface frame (physics/surface_tilt.py) and the tilted forward model built on it.

Known answers are geometric: a rotation that takes the normal to +z
(Rodrigues), a sun leaning toward the tilt rising by the tilt, the camera's
axis at zenith τ in the surface frame; the tilted model at τ = 0 is the
level model, and a tilted single-scattering Mitsuba render is matched by
the tilted model, not by the level one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.skylight import skylight_table, table_stokes, table_stokes_at
from physics.surface_tilt import pixels_in_surface_frame, sun_in_surface_frame, surface_rotation

CAM = FisheyeCamera.square(16, 185.0)


def _normal(tau, a):
    t, a = np.radians(tau), np.radians(a)
    return np.array([np.sin(t) * np.sin(a), np.sin(t) * np.cos(a), np.cos(t)])


@pytest.mark.parametrize("tau,a", [(0.0, 0.0), (3.0, 60.0), (10.0, 200.0), (1e-6, 45.0)])
def test_the_rotation_is_proper_and_takes_the_normal_to_the_vertical(tau, a):
    tx, ty = tau * np.sin(np.radians(a)), tau * np.cos(np.radians(a))
    with jax.enable_x64(True):
        R = np.asarray(surface_rotation(tx, ty))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R @ _normal(tau, a), [0.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("toward,expected", [(0.0, 43.0), (180.0, 37.0)])
def test_a_sun_on_the_side_the_surface_leans_to_stands_higher_above_it(toward, expected):
    # Sun at elevation 40° and heading 30°; the normal leans 3° toward (or away from) it: the angle
    # between sun and normal is 50° ∓ 3°, so the elevation above the surface is 40° ± 3°, same heading.
    a = 30.0 + toward
    with jax.enable_x64(True):
        R = surface_rotation(3.0 * np.sin(np.radians(a)), 3.0 * np.cos(np.radians(a)))
        e, h = sun_in_surface_frame(40.0, 30.0, R)
    assert float(e) == pytest.approx(expected, abs=1e-9)
    assert float(h) == pytest.approx(30.0, abs=1e-9)


def test_a_level_surface_leaves_every_pixel_as_it_is():
    zen, phi, _ = pixel_polar(CAM)
    with jax.enable_x64(True):
        zs, ps, d = pixels_in_surface_frame(zen, phi, surface_rotation(0.0, 0.0))
    np.testing.assert_allclose(zs, zen, atol=1e-9)
    np.testing.assert_allclose((np.asarray(ps) - np.asarray(phi) + 180) % 360 - 180, 0.0, atol=1e-9)
    np.testing.assert_allclose((np.asarray(d) + 180) % 360 - 180, 0.0, atol=1e-9)


def test_the_camera_axis_sits_at_the_tilt_from_the_normal_opposite_its_lean():
    # Normal leaning τ toward relative azimuth a: the optical axis is τ from it, at azimuth a + 180°.
    with jax.enable_x64(True):
        zs, ps, _ = pixels_in_surface_frame(jnp.array(1e-9), jnp.array(90.0),
                                            surface_rotation(4.0 * np.sin(np.radians(70)), 4.0 * np.cos(np.radians(70))))
    assert float(zs) == pytest.approx(4.0, abs=1e-6)
    assert (float(ps) - 90.0) % 360.0 == pytest.approx(250.0, abs=1e-6)


def test_the_polarization_reference_turns_with_the_pixel():
    # A field along e_θ' in the surface frame, carried back into the camera frame, is at Δ from the
    # camera image's radial direction: check against explicit vectors for a tilted frame.
    zen, phi, inside = (np.asarray(x) for x in pixel_polar(CAM))
    with jax.enable_x64(True):
        R = np.asarray(surface_rotation(2.0, -5.0))
        zs, ps, d = (np.asarray(x) for x in pixels_in_surface_frame(zen, phi, jnp.asarray(R)))
    i, j = 3, 11
    th, al = np.radians(zen[i, j]), np.radians(phi[i, j] - 90.0)
    e_th = np.array([np.cos(th) * np.sin(al), np.cos(th) * np.cos(al), -np.sin(th)])
    e_al = np.array([np.cos(al), -np.sin(al), 0.0])
    t2, a2 = np.radians(zs[i, j]), np.radians(ps[i, j] - 90.0)
    e_th_s = R.T @ np.array([np.cos(t2) * np.sin(a2), np.cos(t2) * np.cos(a2), -np.sin(t2)])
    gamma = np.degrees(np.arctan2(e_th_s @ e_al, e_th_s @ e_th))
    assert (d[i, j] - (phi[i, j] - ps[i, j] + gamma) + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-9)
    # The image AoP of that field: camera φ + γ, the surface-frame image AoP φ′ plus Δ.
    assert (phi[i, j] + gamma - (ps[i, j] + d[i, j]) + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-9)


def test_table_lookup_at_the_camera_pixels_is_the_camera_lookup():
    values = jnp.asarray(skylight_table().values)
    zen, phi, inside = pixel_polar(CAM)
    a = np.asarray(table_stokes(values, 37.0, 20.0, CAM))
    b = np.asarray(table_stokes_at(values, 37.0, 20.0, zen, phi))
    np.testing.assert_allclose(np.where(np.asarray(inside)[..., None, None], b, 0.0), a, atol=1e-5)


@pytest.mark.parametrize("tilt_azimuth", [90.0, 200.0])
def test_a_tilted_single_scattering_render_is_the_level_model_in_the_surface_frame(tilt_azimuth):
    # Known answer from the renderer (issue 4's check of the level model, ≤ 0.5° RMS AoP at 64²/64 spp):
    # under a surface tilted 10°, the level model carried into the surface's frame matches the
    # render as closely, while the level model itself is degrees off.
    from physics.single_scattering import single_scattering_stokes, single_scattering_stokes_at
    from physics.stokes import aop_deg, dolp
    from physics.surface_tilt import in_tilted_frame
    from render.render_frame import render_frame
    from scenes import load_water

    cam = FisheyeCamera.square(64)
    w = load_water("clear")
    water = dict(n_water=w.n_water, particle_fraction=w.particle_fraction, particle_g=w.g,
                 particle_p_max=w.p_max, depolarization=w.depolarization)
    e, az, heading, tau = 40.0, 20.0, 35.0, 10.0
    S, _ = render_frame(e, az, heading_deg=heading, water="clear", size=64, spp=64, max_depth=2, sky="none",
                        seed=5, surface_tilt_deg=tau, surface_tilt_azimuth_deg=tilt_azimuth)
    a = np.radians(tilt_azimuth - heading)
    tilted = np.asarray(in_tilted_frame(lambda es, hs, z, p: single_scattering_stokes_at(es, hs, z, p, **water),
                                        e, az - heading, cam, (tau * np.sin(a), tau * np.cos(a))))
    level = np.asarray(single_scattering_stokes(e, az - heading, cam, **water))
    m = (np.asarray(dolp(tilted)) > 0.05) & (tilted[..., 0] > 0) & np.asarray(pixel_polar(cam)[2])

    def rms(M):
        d = (np.asarray(aop_deg(S)) - np.asarray(aop_deg(M)) + 90.0) % 180.0 - 90.0
        return float(np.sqrt(np.mean(d[m] ** 2)))

    print(f"tilt toward {tilt_azimuth:g}°: tilted model {rms(tilted):.2f}°, level model {rms(level):.2f}° RMS AoP")
    assert m.sum() > 0.5 * 64 * 64
    assert rms(tilted) <= 0.6
    assert rms(level) > 3.0 * rms(tilted)
