"""The sky seen directly through Snell's window (physics/direct_skylight.py): known answers and Mitsuba.

The render check isolates the term as tests/test_skylight.py does for the
scattered sky: sun irradiance 0, a Rayleigh sky of radiance 1/π (sky ratio
1, δ = 0.75), a nearly clear water (σt 0.02 m⁻¹, so what is scattered is
~1 % of what comes straight through), and now the pixels inside the window,
away from its edge (a pixel spans ~6°).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics.direct_skylight import direct_skylight_local, direct_skylight_table
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.fresnel import transmission_mueller
from physics.single_scattering import single_scattering_stokes_at
from physics.skylight import table_stokes, table_stokes_at
from physics.snell import N_WATER, critical_angle_deg

CAM = FisheyeCamera.square(32, 185.0)
THETA_C = float(critical_angle_deg())


def aop(S):
    return 0.5 * np.degrees(np.arctan2(np.asarray(S)[..., 2], np.asarray(S)[..., 1]))


def daop(a, b):
    return (a - b + 90.0) % 180.0 - 90.0


@pytest.mark.parametrize("e", [5.0, 30.0, 70.0])
def test_straight_up_the_sky_keeps_its_rayleigh_dolp_and_the_scattered_suns_aop(e):
    """At the zenith view (normal incidence, Ts = Tp: no change of polarization) the DoLP is the Rayleigh
    sky's at 90° − e from the sun, δ cos²e / (1 + sin²e) (Coulson 1988); I = n² T(0)/π with
    T(0) = 1 − ((n − 1)/(n + 1))² (Born & Wolf §1.5.3); the E-vector is ⟂ the sun's vertical plane, as
    for molecular scattering of the refracted sun toward the zenith."""
    delta = 0.75
    i, q, u = (float(x) for x in direct_skylight_local(e, 0.0, 0.0, dolp_max=delta))
    c, s = np.cos(np.radians(e)), np.sin(np.radians(e))
    np.testing.assert_allclose(np.hypot(q, u) / i, delta * c * c / (1 + s * s), rtol=1e-5)
    t0 = 1.0 - ((N_WATER - 1) / (N_WATER + 1)) ** 2
    np.testing.assert_allclose(i, N_WATER**2 * t0 / np.pi, rtol=1e-5)
    np.testing.assert_allclose(float(transmission_mueller(0.0)[0, 0]), t0, rtol=1e-6)
    zen, phi = np.array([0.3]), np.array([40.0])
    d = np.asarray(table_stokes_at(jnp.asarray(direct_skylight_table().values), e, 110.0, zen, phi))
    d = d[..., 0, :] + delta * d[..., 1, :]
    sun = np.asarray(single_scattering_stokes_at(e, 110.0, zen, phi))[..., :3]
    assert abs(daop(aop(d), aop(sun))[0]) < 0.5


def test_zero_outside_the_window_and_fading_to_zero_at_its_edge():
    """Beyond θc no sky is seen directly; toward θc the Fresnel transmittance (grazing incidence in air)
    goes to 0, so the term is continuous there."""
    zen = np.array([0.0, THETA_C - 1.0, THETA_C - 0.01, THETA_C - 1e-4, THETA_C + 0.01, 70.0, 95.0])
    with jax.enable_x64(True):
        i, q, u = (np.asarray(x) for x in direct_skylight_local(40.0, zen, np.full(zen.size, 60.0)))
    assert (i[:4] > 0).all() and (i[4:] == 0).all() and (q[4:] == 0).all() and (u[4:] == 0).all()
    assert i[0] > i[1] > i[2] > i[3] and i[3] < 0.03 * i[0]


def test_table_matches_the_direct_evaluation():
    """table_stokes (trilinear on the response grid) vs direct_skylight_local at each pixel's direction."""
    tab = direct_skylight_table()
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(CAM))
    e, h, delta = 37.0, 130.0, 0.75
    comp = np.asarray(table_stokes(jnp.asarray(tab.values), e, h, CAM))
    M = comp[..., 0, :] + delta * comp[..., 1, :]
    S = np.asarray(table_stokes_at(jnp.asarray(tab.values), e, h, zen, phi))
    S = S[..., 0, :] + delta * S[..., 1, :]
    i, _, _ = direct_skylight_local(e, zen, np.mod(phi - h, 360.0), dolp_max=delta)
    m = inside & (zen < THETA_C - 3.0)
    np.testing.assert_allclose(M[m], S[m], rtol=1e-5, atol=1e-7)       # the two table paths agree
    np.testing.assert_allclose(M[..., 0][m], np.asarray(i)[m], rtol=0.02)
    assert np.allclose(M[~inside], 0.0)


@pytest.mark.parametrize("e, az, hd", [(30.0, 100.0, 10.0), (8.0, 20.0, 90.0)])
def test_direct_skylight_matches_the_sky_only_mitsuba_render(e, az, hd):
    """Inside the window the sky-only render is the direct sky: AoP within 0.5° RMS of the model beyond
    the render's noise, DoLP within 2 %, intensity within 3 % (attenuation exp(−0.02 m⁻¹ · 1 m / cos θ)
    and the ~1 % scattered light are left out of the model). Measured 2026-12-21: 0.08° and 0.07° RMS,
    DoLP to 0.2 %, intensity ratio 0.988."""
    from render.mitsuba_setup import setup_mitsuba
    from render.scene import SceneSettings, WaterScene
    from scenes import load_water

    setup_mitsuba()
    w = dataclasses.replace(load_water("clear"), sigma_t_per_m=0.02)
    sc = WaterScene(SceneSettings(size=32, max_depth=3, sky="rayleigh"))
    sc.set_frame(sun_elevation_deg=e, sun_azimuth_deg=az, water=w, heading_deg=hd, sky_ratio=1.0)
    sc.params["sun.irradiance"] = 0.0
    sc.params.update()
    R1, R2 = sc.render(spp=512, seed=21), sc.render(spp=512, seed=22)
    D = np.asarray(table_stokes(jnp.asarray(direct_skylight_table().values), e, az - hd, CAM))
    M = D[..., 0, :] + 0.75 * D[..., 1, :]
    zen, _, inside = (np.asarray(a) for a in pixel_polar(CAM))
    m = inside & (zen < THETA_C - 7.0)
    R = 0.5 * (R1 + R2)
    pw = np.hypot(R[..., 1], R[..., 2])[m]

    def rms(d):
        return float(np.sqrt(np.sum(pw * d[m] ** 2) / pw.sum()))

    noise = rms(daop(aop(R1), aop(R2))) / 2.0                # of the mean of two renders
    excess = np.sqrt(max(rms(daop(aop(M), aop(R))) ** 2 - noise**2, 0.0))
    print(f"e={e}: AoP excess {excess:.2f}° (noise {noise:.2f}°)")
    assert excess < 0.5
    Rm, Mm = R[m], M[m]
    p_r = np.median(np.hypot(Rm[:, 1], Rm[:, 2]) / Rm[:, 0])
    p_m = np.median(np.hypot(Mm[:, 1], Mm[:, 2]) / Mm[:, 0])
    assert abs(p_m / p_r - 1.0) < 0.02
    assert abs(np.median(Rm[:, 0] / Mm[:, 0]) - 1.0) < 0.03
