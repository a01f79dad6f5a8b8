"""The analytic single-scattering model: geometry, conventions, invariances, gradients."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from physics.fisheye import FisheyeCamera, azimuth_from_image_phi, pixel_polar
from physics.fresnel import fresnel_transmittance
from physics.scattering import rayleigh_mueller
from physics.single_scattering import (image_circle_mask, incident_stokes, path_weight,
                                       refracted_sun_direction, single_scattering_aop_dolp,
                                       single_scattering_stokes, single_scattering_stokes_at)
from physics.stokes import aop_deg, dolp

N = 1.333
CAM = FisheyeCamera.square(32)
RNG = np.random.default_rng(42)


def _wrap180(d):
    """Angle difference folded into [−90°, 90°)."""
    return (np.asarray(d) + 90.0) % 180.0 - 90.0


def _enu(zenith_deg, azimuth_deg):
    """Unit vector (east, north, up) toward zenith angle θ, azimuth α (from north toward east)."""
    th, az = np.radians(zenith_deg), np.radians(azimuth_deg)
    return np.stack([np.sin(th) * np.sin(az), np.sin(th) * np.cos(az), np.cos(th)], -1)


def _dipole_reference(elev, sun_az, heading, zenith_deg, phi_deg):
    """Independent model: E-fields and the dipole law in world (ENU) coordinates.

    No Stokes rotations and no scattering-plane bases: the refracted beam is the
    incoherent sum of an s field (power T_s/2) and a p field (T_p/2); a dipole
    re-radiates E − (E·k)k along k = −view (Jackson, Classical Electrodynamics §9.2);
    the field at the pixel is projected on e_θ, e_α and rotated by φ into image axes
    (docs/design.md: e_θ → radial, e_α → counter-clockwise tangential).
    """
    th_t = math.asin(math.cos(math.radians(elev)) / N)
    k_in = -_enu(math.degrees(th_t), sun_az)                       # propagation in water
    up = np.array([0.0, 0.0, 1.0])
    e_s = np.cross(up, k_in)
    e_s /= np.linalg.norm(e_s)
    e_p = np.cross(k_in, e_s)
    t_s, t_p = (float(x) for x in fresnel_transmittance(90.0 - elev, 1.0, N))
    compress = math.sin(math.radians(elev)) / math.cos(th_t)       # beam cross-section change
    alpha = np.asarray(azimuth_from_image_phi(phi_deg, heading))
    view = _enu(zenith_deg, alpha)
    th, az = np.radians(zenith_deg)[..., None], np.radians(alpha)[..., None]
    e_th = np.concatenate([np.cos(th) * np.sin(az), np.cos(th) * np.cos(az), -np.sin(th)], -1)
    e_al = np.concatenate([np.cos(az), -np.sin(az), np.zeros_like(az)], -1)
    ph = np.radians(phi_deg)
    S = 0.0
    for e_in, power in ((e_s, t_s / 2), (e_p, t_p / 2)):
        e_out = e_in - (view @ e_in)[..., None] * view             # ⊥ part w.r.t. ±view
        a = np.sum(e_out * e_th, -1)
        b = np.sum(e_out * e_al, -1)
        ex = a * np.cos(ph) - b * np.sin(ph)
        ey = a * np.sin(ph) + b * np.cos(ph)
        # 3/(8π): dipole |E_out|² normalization that makes the phase 3/(16π)(1 + cos²Θ).
        w = power * compress * 3 / (8 * math.pi)
        S = S + w * np.stack([ex**2 + ey**2, ex**2 - ey**2, 2 * ex * ey, 0 * ex], -1)
    return S


def test_model_matches_independent_dipole_reference():
    # Rayleigh, no attenuation: the model's Stokes vectors (with all their basis
    # rotations) equal the E-field computation above, in absolute value and sign.
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(CAM))
    for elev, sun_az, heading in [(15.0, 120.0, 30.0), (47.0, 300.0, 200.0), (80.0, 10.0, 0.0)]:
        S = np.asarray(single_scattering_stokes(elev, sun_az - heading, CAM))
        ref = _dipole_reference(elev, sun_az, heading, zen, phi)
        np.testing.assert_allclose(S[inside], ref[inside], atol=1e-12, rtol=1e-10)
        np.testing.assert_array_equal(S[~inside], 0.0)


def test_sun_at_zenith_pattern_is_tangential():
    # Sun at zenith: the scattering plane through every pixel is its meridional plane,
    # E ⟂ plane is along e_α, so AoP = φ + 90° (docs/design.md: AoP = φ + β with β = 90°).
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(CAM))
    aop, dlp = (np.asarray(a) for a in single_scattering_aop_dolp(90.0, 37.0, CAM))
    ok = inside & (zen > 1.0)
    np.testing.assert_allclose(_wrap180(aop[ok] - (phi[ok] + 90.0)), 0.0, atol=1e-9)
    # Rayleigh DoLP at Θ = θ for unpolarized (normal-incidence) light: sin²/(1 + cos²).
    mu = np.cos(np.radians(zen[ok]))
    np.testing.assert_allclose(dlp[ok], (1 - mu**2) / (1 + mu**2), atol=1e-12)


def _perpendicular_directions(s, n=24):
    """Upward viewing directions at exactly 90° from the refracted-sun direction s."""
    a = np.cross(s, [0.0, 0.0, 1.0]) if abs(s[2]) < 1 else np.array([1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(s, a)
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    v = np.cos(t)[:, None] * a + np.sin(t)[:, None] * b
    return v[v[:, 2] > 0.05]


@pytest.mark.parametrize("elev,heading", [(20.0, 0.0), (55.0, 130.0), (75.0, -60.0)])
def test_aop_perpendicular_to_scattering_plane_at_90_degrees(elev, heading):
    # At Θ = 90° Rayleigh scattering is a perfect polarizer ⟂ the scattering plane
    # (Hansen & Travis 1974 eq. 2.14: M ∝ [[1, −1], [−1, 1]] ⊕ 0), whatever the
    # incident (Fresnel) polarization: E ∥ s × v, DoLP = 1.
    s = np.asarray(refracted_sun_direction(elev, heading, N))
    v = _perpendicular_directions(s)
    zen = np.degrees(np.arccos(v[:, 2]))
    alpha = np.degrees(np.arctan2(v[:, 0], v[:, 1]))            # camera-relative azimuth
    phi = 90.0 + alpha
    S = np.asarray(single_scattering_stokes_at(elev, heading, zen, phi))
    e = np.cross(s, v)
    th, az = np.radians(zen), np.radians(alpha)
    e_th = np.stack([np.cos(th) * np.sin(az), np.cos(th) * np.cos(az), -np.sin(th)], -1)
    e_al = np.stack([np.cos(az), -np.sin(az), 0 * az], -1)
    beta = np.degrees(np.arctan2(np.sum(e * e_al, -1), np.sum(e * e_th, -1)))
    np.testing.assert_allclose(_wrap180(np.asarray(aop_deg(S)) - (phi + beta)), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(dolp(S)), 1.0, atol=1e-12)
    # Closed-form case: sun straight ahead (heading 0), looking back over the camera at
    # zenith 90° − θt toward azimuth 180°: the plane is vertical, E horizontal: AoP = 0.
    th_t = math.degrees(math.asin(math.cos(math.radians(elev)) / N))
    S0 = single_scattering_stokes_at(elev, 0.0, 90.0 - th_t, -90.0)
    assert float(_wrap180(aop_deg(S0))) == pytest.approx(0.0, abs=1e-9)


def test_refracted_sun_lands_where_the_fisheye_puts_it():
    # Zenith angle asin(cos e / n) (Snell), image polar angle φ = 90° + heading (docs/design.md).
    for elev, heading in [(10.0, 0.0), (45.0, 90.0), (70.0, -135.0)]:
        s = np.asarray(refracted_sun_direction(elev, heading, N))
        assert np.degrees(np.arccos(s[2])) == pytest.approx(
            math.degrees(math.asin(math.cos(math.radians(elev)) / N)), abs=1e-10)
        assert math.degrees(math.atan2(s[0], s[1])) == pytest.approx(heading, abs=1e-10)
        S_fwd = single_scattering_stokes_at(elev, heading, np.degrees(np.arccos(s[2])),
                                            90.0 + heading)
        S_off = single_scattering_stokes_at(elev, heading, np.degrees(np.arccos(s[2])),
                                            90.0 + heading + 5.0)
        # Rayleigh forward scattering (Θ = 0) keeps the Fresnel state: DoLP = (Tp−Ts)/(Tp+Ts).
        t_s, t_p = (float(x) for x in fresnel_transmittance(90.0 - elev, 1.0, N))
        assert float(dolp(S_fwd)) == pytest.approx((t_p - t_s) / (t_p + t_s), abs=1e-10)
        assert float(S_fwd[0]) > float(S_off[0])


def test_incident_stokes_is_fresnel_polarized():
    # Refracted sunlight is partly p-polarized (S1 = ½(Ts − Tp) < 0 in the s/p basis),
    # unpolarized at normal incidence (Born & Wolf §1.5.3).
    for elev in (5.0, 30.0, 60.0):
        S = np.asarray(incident_stokes(elev, N))
        assert S[1] < 0 and S[2] == 0 and S[3] == 0
    assert float(incident_stokes(90.0, N)[1]) == pytest.approx(0.0, abs=1e-15)
    # At normal incidence the irradiance is T(0) = 1 − ((n−1)/(n+1))² (no beam compression).
    assert float(incident_stokes(90.0, N)[0]) == pytest.approx(1 - ((N - 1) / (N + 1)) ** 2)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_heading_rotates_the_image_rigidly(k):
    # Heading +90°·k rotates the image by 90°·k counter-clockwise as displayed (np.rot90
    # on [row, col]) and every AoP value by the same angle (paper §2, "solar heading
    # contributes only a rigid in-plane rotation"). Square, centred camera: exact grid map.
    base = 23.0
    S_a = np.asarray(single_scattering_stokes(38.0, base, CAM))
    S_b = np.asarray(single_scattering_stokes(38.0, base + 90.0 * k, CAM))
    rot = np.rot90(S_a, k=k, axes=(0, 1))
    np.testing.assert_allclose(S_b[..., 0], rot[..., 0], rtol=1e-10, atol=1e-14)
    lit = S_b[..., 0] > 0
    d = _wrap180(np.asarray(aop_deg(S_b)) - (np.asarray(aop_deg(rot)) + 90.0 * k))
    np.testing.assert_allclose(d[lit], 0.0, atol=1e-8)


def test_heading_rotation_at_arbitrary_angles():
    # Off the 90° steps, sample the model at rotated directions instead of pixels.
    zen = RNG.uniform(0.0, 92.0, 300)
    phi = RNG.uniform(-180.0, 180.0, 300)
    for delta in (-37.3, 12.5, 141.0):
        a = single_scattering_stokes_at(50.0, 10.0, zen, phi)
        b = single_scattering_stokes_at(50.0, 10.0 + delta, zen, phi + delta)
        np.testing.assert_allclose(np.asarray(b[..., 0]), np.asarray(a[..., 0]), rtol=1e-10)
        d = _wrap180(np.asarray(aop_deg(b)) - np.asarray(aop_deg(a)) - delta)
        np.testing.assert_allclose(d, 0.0, atol=1e-8)


def test_aop_independent_of_attenuation_dolp_depends_on_particles():
    # Attenuation (σ_t, albedo, depth) is one positive Beer–Lambert factor per pixel (Mobley
    # 1994), so it leaves the AoP exactly unchanged, for pure and for particle-laden water alike.
    for particles in (dict(), dict(particle_fraction=0.9, particle_g=0.9, particle_p_max=0.3)):
        aop0, dolp0 = (np.asarray(a) for a in single_scattering_aop_dolp(35.0, 70.0, CAM, **particles))
        lit = np.asarray(image_circle_mask(CAM)) & (dolp0 > 1e-6)
        for att in (dict(sigma_t_per_m=0.5, albedo=0.8, depth_m=3.0),
                    dict(sigma_t_per_m=4.0, albedo=0.3, depth_m=0.2),
                    dict(sigma_t_per_m=0.05, albedo=1.0, depth_m=10.0)):
            aop, dlp = (np.asarray(a) for a in single_scattering_aop_dolp(35.0, 70.0, CAM,
                                                                          **particles, **att))
            np.testing.assert_allclose(_wrap180(aop - aop0)[lit], 0.0, atol=1e-9)
            np.testing.assert_allclose(dlp[lit], dolp0[lit], atol=1e-12)
    # Pure molecular water: ρ only rescales Rayleigh's polarized block, so the AoP is kept.
    aop0, dolp0 = (np.asarray(a) for a in single_scattering_aop_dolp(35.0, 70.0, CAM))
    lit = np.asarray(image_circle_mask(CAM)) & (dolp0 > 1e-6)
    aop_rho = np.asarray(single_scattering_aop_dolp(35.0, 70.0, CAM, depolarization=0.039)[0])
    np.testing.assert_allclose(_wrap180(aop_rho - aop0)[lit], 0.0, atol=1e-9)
    # Particles (p_max < 1) lower the DoLP (Voss & Fry 1984: turbid water depolarizes).
    _, dlp_turbid = single_scattering_aop_dolp(35.0, 70.0, CAM, particle_fraction=0.8,
                                               particle_p_max=0.5)
    assert np.max(dolp0[lit] - np.asarray(dlp_turbid)[lit]) > 0.2


# RMS ΔAoP [°] (weighted by polarized radiance, pixels with DoLP > 0.05) between pure water and
# particles f = 1, g = 0.924, p_max = 0.4 (scenes' turbid water), sun heading 70°, 32x32:
# measured 5.37, 5.43, 4.29, 2.36, 0.32, 0 at 10, 20, 35, 45, 70, 90° (regression snapshot,
# physics/scattering.py particle matrix of this version); bounds = measured + ~15%.
_AOP_SHIFT_BOUND = {10.0: 6.2, 20.0: 6.2, 35.0: 4.9, 45.0: 2.7, 70.0: 0.37}


def test_aop_shift_with_particles_is_bounded_and_grows_toward_low_sun():
    # The refracted sun is Fresnel-polarized (DoP 0 at the zenith, rising toward low sun);
    # M22, M33 pass that polarization on while M12 creates Rayleigh-like polarization, in
    # proportions that differ between particles (M12 scaled by p_max) and molecules, so the
    # particle content moves the AoP, most at low sun (physics/single_scattering.py docstring).
    elev = np.array([10.0, 20.0, 35.0, 45.0, 70.0, 90.0])
    S0 = np.asarray(single_scattering_stokes(elev, 70.0, CAM))
    inside = np.asarray(image_circle_mask(CAM))
    rms = {}
    for f in (0.3, 1.0):
        S = np.asarray(single_scattering_stokes(elev, 70.0, CAM, particle_fraction=f,
                                                particle_g=0.924, particle_p_max=0.4))
        err = _wrap180(np.asarray(aop_deg(S)) - np.asarray(aop_deg(S0)))
        m = inside & (np.asarray(dolp(S)) > 0.05)
        w = np.hypot(S[..., 1], S[..., 2]) * m
        rms[f] = np.sqrt(np.sum(w * err**2, (1, 2)) / np.sum(w, (1, 2)))
        # Zenith sun: unpolarized refracted beam, the AoP is the same for any water.
        assert np.max(np.abs(err[-1][m[-1] & (np.asarray(dolp(S0))[-1] > 1e-6)])) < 1e-9
    for e, r in zip(elev, rms[1.0]):
        if e in _AOP_SHIFT_BOUND:
            assert r <= _AOP_SHIFT_BOUND[e], (e, r)
    assert rms[1.0][1] > 4.0                                   # not invariant: real, degrees
    assert np.all(np.diff(rms[1.0][1:]) < 0)                   # shrinks from 20° toward zenith
    assert np.all(rms[0.3][:-1] < rms[1.0][:-1])               # and with fewer particles


def test_dolp_lowest_near_the_refracted_sun():
    # Sanity: DoLP is smallest near forward scattering (the refracted sun), close to 1
    # where Θ = 90°; the sun's half of the image is the less polarized one.
    elev, heading = 40.0, 0.0                                    # sun at the image top
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(CAM))
    dlp = np.asarray(single_scattering_aop_dolp(elev, heading, CAM)[1])
    s = np.asarray(refracted_sun_direction(elev, heading, N))
    alpha = np.radians(phi - 90.0)
    v = np.stack([np.sin(np.radians(zen)) * np.sin(alpha), np.sin(np.radians(zen)) * np.cos(alpha),
                  np.cos(np.radians(zen))], -1)
    theta_sc = np.degrees(np.arccos(np.clip(v @ s, -1, 1)))
    i_min = np.unravel_index(np.argmin(np.where(inside, dlp, np.inf)), dlp.shape)
    assert theta_sc[i_min] < 20.0
    assert dlp[inside & (theta_sc < 10)].max() < 0.3
    assert dlp[inside & (np.abs(theta_sc - 90) < 3)].min() > 0.95
    rows = np.arange(CAM.height)[:, None] * np.ones((1, CAM.width))
    top, bottom = inside & (rows < CAM.cy), inside & (rows > CAM.cy)
    assert dlp[top].mean() < dlp[bottom].mean()


def test_path_weight_matches_quadrature():
    # Beer–Lambert single scattering: b ∫ exp(−c((d − tμv)/μs + t)) dt to the surface
    # (μv > 0) or to infinity (μv ≤ 0), by numerical quadrature.
    c, d, ms, albedo = 0.7, 2.5, math.cos(math.radians(35.0)), 0.9
    for mv in (1.0, 0.6, ms, 0.1, 0.0, -0.04):
        upper = d / mv if mv > 0 else np.inf
        ref = albedo * c * quad(lambda t: math.exp(-c * ((d - t * mv) / ms + t)), 0, upper)[0]
        assert float(path_weight(mv, ms, d, c, albedo)) == pytest.approx(ref, rel=1e-9)
    # Continuous through μv = μs (the closed form's 0/0) and through the horizon.
    w = [float(path_weight(ms + e, ms, d, c)) for e in (-1e-9, 0.0, 1e-9)]
    assert w[0] == pytest.approx(w[1], rel=1e-7) and w[2] == pytest.approx(w[1], rel=1e-7)
    assert float(path_weight(1e-7, ms, d, c)) == pytest.approx(float(path_weight(0.0, ms, d, c)),
                                                               rel=1e-5)
    # No overflow or NaN for very turbid/deep water.
    assert np.isfinite(float(path_weight(0.99, 0.66, 500.0, 5.0)))


def test_attenuated_intensity_scale():
    # S0 = b·p(Θ)·E_w·∫… with E_w the refracted irradiance (incident_stokes) and p the
    # Rayleigh phase: at the zenith pixel for the sun at zenith, Θ = 0.
    S = single_scattering_stokes_at(90.0, 0.0, 0.0, 0.0, sigma_t_per_m=0.4, depth_m=2.0, albedo=0.5)
    e_w = float(incident_stokes(90.0, N)[0])
    expected = e_w * float(rayleigh_mueller(0.0)[0, 0]) * float(path_weight(1.0, 1.0, 2.0, 0.4, 0.5))
    assert float(S[0]) == pytest.approx(expected, rel=1e-12)
    # Thin-water limit: c·d ≪ 1 looking up gives b·d/μv.
    assert float(path_weight(0.5, 0.8, 1.0, 1e-6, 1.0)) == pytest.approx(1e-6 * 2.0, rel=1e-5)


def test_batch_shapes_and_mask():
    elev = np.array([20.0, 40.0, 60.0])
    heading = np.array([[0.0], [90.0]])
    S = np.asarray(single_scattering_stokes(elev, heading, CAM, particle_fraction=0.2))
    assert S.shape == (2, 3, 32, 32, 4)
    one = np.asarray(single_scattering_stokes(40.0, 90.0, CAM, particle_fraction=0.2))
    np.testing.assert_allclose(S[1, 1], one, rtol=1e-12, atol=1e-15)
    mask = np.asarray(image_circle_mask(CAM))
    np.testing.assert_array_equal(mask, np.asarray(pixel_polar(CAM)[2]))
    assert np.all(S[..., ~mask, :] == 0) and np.all(S[..., mask, 0] > 0)
    aop, dlp = single_scattering_aop_dolp(elev, heading, CAM)
    assert aop.shape == dlp.shape == (2, 3, 32, 32)
    # Water parameters may vary per frame too.
    S2 = np.asarray(single_scattering_stokes(elev, 0.0, CAM, particle_fraction=np.array([0.0, 0.5, 1.0])))
    np.testing.assert_allclose(S2[2], np.asarray(single_scattering_stokes(60.0, 0.0, CAM,
                                                                          particle_fraction=1.0)))


def test_jit_vmap_and_gradients_match_finite_differences():
    # The inversion fits elevation and heading per frame inside optimistix: the model must
    # trace, vmap over (elevation, heading) pairs and give correct gradients.
    cam = FisheyeCamera.square(16)
    target = np.asarray(single_scattering_stokes(33.0, 50.0, cam))

    def loss(elev, heading):
        S = single_scattering_stokes(elev, heading, cam, particle_fraction=0.3,
                                     sigma_t_per_m=0.5)
        return jnp.sum((S[..., 1:3] / (S[..., :1] + 1e-12) - target[..., 1:3]
                        / (target[..., :1] + 1e-12)) ** 2)

    # The last pair is the edge of the valid range (sun at zenith): finite gradient only.
    pairs = np.array([[30.0, 45.0], [60.0, -120.0], [89.0, 10.0], [5.0, 200.0], [90.0, 0.0]])
    grad_fn = jax.jit(jax.vmap(jax.grad(loss, argnums=(0, 1))))
    ge, gh = (np.asarray(x) for x in grad_fn(pairs[:, 0], pairs[:, 1]))
    assert np.all(np.isfinite(ge)) and np.all(np.isfinite(gh))
    # Central differences of the loss, all probes in one vmapped batch.
    h = 1e-5
    steps = np.array([[h, 0], [-h, 0], [0, h], [0, -h], [0, 0]])
    inner = pairs[:-1]
    probe = (inner[:, None, :] + steps[None]).reshape(-1, 2)
    lv = np.asarray(jax.jit(jax.vmap(loss))(probe[:, 0], probe[:, 1])).reshape(len(inner), 5)
    assert lv[0, 4] == pytest.approx(float(loss(*inner[0])), rel=1e-10)  # vmap = plain call
    for i in range(len(inner)):
        fd_e = (lv[i, 0] - lv[i, 1]) / (2 * h)
        fd_h = (lv[i, 2] - lv[i, 3]) / (2 * h)
        assert ge[i] == pytest.approx(fd_e, rel=1e-5, abs=1e-7)
        assert gh[i] == pytest.approx(fd_h, rel=1e-5, abs=1e-7)
    assert abs(ge[0]) > 1e-3 and abs(gh[0]) > 1e-3     # the loss does depend on both


def test_float32_runs_without_nans():
    # Default JAX (no x64) computes in float32: the model must stay finite there.
    with jax.enable_x64(False):
        S = single_scattering_stokes(jnp.float32(37.0), jnp.float32(15.0), CAM,
                                     sigma_t_per_m=1.0, particle_fraction=0.4)
        assert S.dtype == jnp.float32
        S = np.asarray(S)
    ref = np.asarray(single_scattering_stokes(37.0, 15.0, CAM, sigma_t_per_m=1.0,
                                              particle_fraction=0.4))
    assert np.all(np.isfinite(S))
    lit = ref[..., 0] > 0
    d = _wrap180(np.asarray(aop_deg(S)) - np.asarray(aop_deg(ref)))
    assert np.max(np.abs(d[lit & (np.asarray(dolp(ref)) > 0.01)])) < 1e-2


@pytest.mark.parametrize("kwargs,match", [
    (dict(sun_elevation_deg=0.0), "sun_elevation_deg must be > 0"),
    (dict(sun_elevation_deg=-10.0), "sun_elevation_deg must be > 0"),
    (dict(sun_elevation_deg=90.5), "sun_elevation_deg must be <= 90"),
    (dict(sun_elevation_deg=float("nan")), "sun_elevation_deg must be finite"),
    (dict(sun_heading_deg=float("nan")), "sun_heading_deg must be finite"),
    (dict(n_water=0.0), "n_water must be >= 1"),
    (dict(n_water=-1.333), "n_water must be >= 1"),
    (dict(sun_elevation_deg=np.ones(3) * 30, sun_heading_deg=np.zeros(4)), "shapes do not broadcast"),
    (dict(particle_fraction=1.5), "particle_fraction must be <= 1"),
    (dict(sigma_t_per_m=0.0), "sigma_t_per_m must be > 0"),
    (dict(depth_m=-1.0), "depth_m must be >= 0"),
    (dict(camera="fisheye"), "camera must be a FisheyeCamera"),
])
def test_bad_input_raises(kwargs, match):
    args = dict(sun_elevation_deg=30.0, sun_heading_deg=0.0, camera=CAM)
    args.update(kwargs)
    e, h, cam = args.pop("sun_elevation_deg"), args.pop("sun_heading_deg"), args.pop("camera")
    with pytest.raises(ValueError, match=match):
        single_scattering_stokes(e, h, cam, **args)
