"""The sky seen directly through Snell's window (physics/direct_skylight.py): known answers and Mitsuba.

The render check isolates the term as tests/test_skylight.py does for the
scattered sky: sun irradiance 0, a Rayleigh sky of radiance 1/π (sky ratio
1, δ = 0.75), a nearly clear water (σt 0.02 m⁻¹, so what is scattered is
~1 % of what comes straight through), and the pixels inside the window
away from its edge (a pixel spans ~6°) for the polarization; the edge's
pixels for the intensity they record, the term's mean over their footprint.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics.direct_skylight import direct_skylight_local, direct_skylight_stokes, direct_skylight_stokes_at
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.fresnel import transmission_mueller
from physics.single_scattering import single_scattering_stokes_at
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
    d = np.asarray(direct_skylight_stokes_at(e, 110.0, zen, phi, dolp_max=delta))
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


@pytest.mark.parametrize("e, h, delta", [(37.0, 130.0, 0.75), (4.0, -20.0, 0.3), (82.0, 250.0, 1.0)])
def test_the_camera_image_is_the_term_at_each_pixel_or_its_footprint_mean_at_the_windows_edge(e, h, delta):
    """direct_skylight_stokes (per-camera constants) against direct_skylight_stokes_at, which evaluates
    direct_skylight_local from scratch: at each pixel's centre where its footprint lies on one side of θc,
    and as the mean over a 6x6 grid of footprint points where θc crosses it (a pixel records the mean
    radiance over its footprint). Exactly 0 where the whole footprint is outside the window."""
    cam = FisheyeCamera.square(48, 185.0)
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(cam))
    M = np.asarray(jax.jit(lambda a, b, d: direct_skylight_stokes(a, b, cam, dolp_max=d))(e, h, delta))  # as fitted
    pts = [(np.asarray(z), np.asarray(p)) for z, p, _ in
           (pixel_polar(cam, ((i + 0.5) / 6 - 0.5, (j + 0.5) / 6 - 0.5)) for i in range(6) for j in range(6))]
    seen = np.stack([z < THETA_C for z, _ in pts])
    edge = inside & seen.any(0) & ~seen.all(0)
    whole = inside & seen.all(0)
    assert edge.sum() > 20 and whole.sum() > 100                           # the edge runs through this image
    S = np.asarray(direct_skylight_stokes_at(e, h, zen, phi, dolp_max=delta))
    np.testing.assert_allclose(M[whole], S[whole], rtol=1e-4, atol=2e-6)
    F = np.mean([np.asarray(direct_skylight_stokes_at(e, h, z, p, dolp_max=delta)) for z, p in pts], axis=0)
    np.testing.assert_allclose(M[edge], F[edge], rtol=1e-4, atol=2e-6)
    assert (M[whole][:, 0] > 0).all() and (M[edge][:, 0] > 0).all() and (M[~(whole | edge)] == 0).all()
    assert M[edge][:, 0].max() < 0.8 * M[whole & (zen < 10.0)][:, 0].min()   # Fresnel fall, footprint part outside


@pytest.mark.parametrize("e, az, hd", [(30.0, 100.0, 10.0), (8.0, 20.0, 90.0)])
def test_direct_skylight_matches_the_sky_only_mitsuba_render(e, az, hd):
    """Inside the window the sky-only render is the direct sky: AoP within 0.5° RMS of the model beyond
    the render's noise, DoLP within 2 %, intensity within 3 % (attenuation exp(−0.02 m⁻¹ · 1 m / cos θ)
    and the ~1 % scattered light are left out of the model). Measured 2026-12-21 (per-pixel term): 0.04° and 0.00° RMS,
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
    M = np.asarray(direct_skylight_stokes(e, az - hd, CAM, dolp_max=0.75))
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
    # The window's edge: pixels whose footprint θc crosses record its mean. Mean intensity per band
    # within 5 % (measured 2026-12-21 at 32 px, 1024 spp: 1.7 % and 1.3 %; a table of the term on the
    # 2° zenith grid, sampled at pixel centres, was 33 % high and 23 % low).
    for lo, hi in ((47.5, THETA_C), (THETA_C, 50.0)):
        band = inside & (zen >= lo) & (zen < hi)
        assert band.sum() >= 8
        assert abs(R[band][:, 0].mean() / M[band][:, 0].mean() - 1.0) < 0.05, (lo, hi)
