"""Snell refraction and Fresnel coefficients: closed forms, limits and an independent oracle."""

import importlib
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics.fresnel import (fresnel_amplitudes, fresnel_reflectance, fresnel_transmittance,
                             transmission_mueller)
from physics.snell import (critical_angle_deg, refract, refraction_angle_deg,
                           snells_window_half_angle_deg)

N = 1.333
RNG = np.random.default_rng(20251213)


# --- Snell ---------------------------------------------------------------------------

def test_critical_angle_and_snells_window():
    # Closed form asin(1/n) (Hecht, Optics §4.7); Snell's window is 48.6° for n = 1.333
    # (Horváth & Varjú 2004, ch. 14).
    assert float(critical_angle_deg(N)) == pytest.approx(math.degrees(math.asin(1 / N)), abs=1e-12)
    assert float(snells_window_half_angle_deg(N)) == pytest.approx(48.6, abs=0.01)
    # Grazing sunlight (incidence 90°) refracts exactly to the window's edge.
    assert float(refraction_angle_deg(90.0, 1.0, N)) == pytest.approx(float(critical_angle_deg(N)),
                                                                      abs=1e-10)


def test_refraction_angle_obeys_snell():
    th = np.linspace(0.0, 90.0, 31)
    tt = np.asarray(refraction_angle_deg(th, 1.0, N))
    # n1 sin θi = n2 sin θt (Snell's law).
    np.testing.assert_allclose(N * np.sin(np.radians(tt)), np.sin(np.radians(th)), atol=1e-12)
    # Water → air past the critical angle: no refracted ray.
    assert np.isnan(float(refraction_angle_deg(60.0, N, 1.0)))


@pytest.mark.parametrize("flip_normal", [False, True])
def test_refract_vector_form(flip_normal):
    # Random incident directions onto the z = 0 plane from above (air → water).
    d = RNG.normal(size=(200, 3))
    d[:, 2] = -np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    normal = np.array([0.0, 0.0, -1.0 if flip_normal else 1.0])
    t = np.asarray(refract(d, normal, 1.0, N))
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-12)
    sin_i = np.hypot(d[:, 0], d[:, 1])
    sin_t = np.hypot(t[:, 0], t[:, 1])
    np.testing.assert_allclose(sin_i, N * sin_t, atol=1e-12)       # Snell's law
    assert np.all(t[:, 2] < 0)                                     # goes on into the water
    # Coplanar with d and the normal: the horizontal parts are parallel.
    np.testing.assert_allclose(d[:, 0] * t[:, 1] - d[:, 1] * t[:, 0], 0.0, atol=1e-12)
    # Agrees with the angle form.
    th_i = np.degrees(np.arcsin(np.clip(sin_i, 0, 1)))
    np.testing.assert_allclose(np.degrees(np.arcsin(sin_t)),
                               np.asarray(refraction_angle_deg(th_i, 1.0, N)), atol=1e-9)


def test_refract_total_internal_reflection_gives_zero_vector():
    up_steep = np.array([math.sin(math.radians(40.0)), 0.0, math.cos(math.radians(40.0))])
    up_flat = np.array([math.sin(math.radians(60.0)), 0.0, math.cos(math.radians(60.0))])
    z = np.array([0.0, 0.0, 1.0])
    assert np.linalg.norm(np.asarray(refract(up_steep, z, N, 1.0))) == pytest.approx(1.0)
    # 60° > critical angle 48.6° from water into air (Hecht §4.7): totally reflected.
    np.testing.assert_array_equal(np.asarray(refract(up_flat, z, N, 1.0)), 0.0)


# --- Fresnel ---------------------------------------------------------------------------

def test_normal_incidence_transmittance():
    # T(0) = 1 − ((n−1)/(n+1))² (Hecht, Optics §4.6.2, eq. for R at normal incidence):
    # 0.979627 for n = 1.333.
    t_s, t_p = fresnel_transmittance(0.0, 1.0, N)
    for t in (t_s, t_p):
        assert float(t) == pytest.approx(1.0 - ((N - 1) / (N + 1)) ** 2, abs=1e-12)
        assert float(t) == pytest.approx(0.979627, abs=1e-6)


def test_brewster_angle_zeroes_r_p():
    # Brewster: tan θB = n2/n1, r_p = 0 (Born & Wolf §1.5.3); 53.12° for n = 1.333.
    theta_b = math.degrees(math.atan(N))
    # The zero of the code's r_p, found by scanning, is Brewster's angle.
    scan = np.linspace(50.0, 56.0, 60001)
    zero = scan[np.argmin(np.abs(np.asarray(fresnel_amplitudes(scan, 1.0, N)[1])))]
    assert zero == pytest.approx(theta_b, abs=2e-4) and zero == pytest.approx(53.12, abs=0.005)
    r_s, r_p, _, _ = fresnel_amplitudes(theta_b, 1.0, N)
    assert abs(complex(r_p)) < 1e-12
    assert abs(complex(r_s)) > 0.25
    # r_p changes sign through Brewster's angle (tan(θi − θt)/tan(θi + θt)).
    assert float(jnp.real(fresnel_amplitudes(theta_b - 1, 1.0, N)[1])) > 0
    assert float(jnp.real(fresnel_amplitudes(theta_b + 1, 1.0, N)[1])) < 0


@pytest.mark.parametrize("n1,n2", [(1.0, N), (N, 1.0), (1.0, 1.5)])
def test_energy_conservation(n1, n2):
    # R + T = 1 for each polarization (Born & Wolf §1.5.3), including past the critical angle.
    th = np.linspace(0.0, 90.0, 181)
    R_s, R_p = fresnel_reflectance(th, n1, n2)
    T_s, T_p = fresnel_transmittance(th, n1, n2)
    np.testing.assert_allclose(np.asarray(R_s + T_s), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(R_p + T_p), 1.0, atol=1e-12)


def test_total_internal_reflection_water_to_air():
    crit = float(critical_angle_deg(N))
    th = np.linspace(crit + 1e-6, 90.0, 50)
    R_s, R_p = fresnel_reflectance(th, N, 1.0)
    T_s, T_p = fresnel_transmittance(th, N, 1.0)
    np.testing.assert_allclose(np.asarray(R_s), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(R_p), 1.0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(T_s), 0.0)
    np.testing.assert_array_equal(np.asarray(T_p), 0.0)
    np.testing.assert_array_equal(np.asarray(transmission_mueller(th, N, 1.0)), 0.0)
    # Just inside the window light still gets out.
    assert float(fresnel_transmittance(crit - 1.0, N, 1.0)[0]) > 0.1


def test_transmission_mueller_basis_convention():
    # Basis (s, p), S1 = I_s − I_p. Refracted light is enriched in p (Hecht §8.6;
    # Horváth & Varjú 2004 ch. 14), so unpolarized light leaves with S1 < 0.
    th = np.array([10.0, 30.0, 60.0, 85.0])
    M = np.asarray(transmission_mueller(th, 1.0, N))
    T_s, T_p = (np.asarray(x) for x in fresnel_transmittance(th, 1.0, N))
    out = M @ np.array([1.0, 0, 0, 0])
    assert np.all(out[:, 1] < 0)
    # Pure s light (S1 = +1) transmits T_s, pure p light (S1 = −1) transmits T_p.
    np.testing.assert_allclose((M @ np.array([1.0, 1, 0, 0]))[:, 0], T_s, rtol=1e-12)
    np.testing.assert_allclose((M @ np.array([1.0, -1, 0, 0]))[:, 0], T_p, rtol=1e-12)
    # Diagonal elements from the amplitudes: (n2 cos θt / n1 cos θi)·t_s·t_p (no retardance).
    _, _, t_s, t_p = (np.asarray(x) for x in fresnel_amplitudes(th, 1.0, N))
    cos_i = np.cos(np.radians(th))
    cos_t = np.sqrt(1 - (np.sin(np.radians(th)) / N) ** 2)
    np.testing.assert_allclose(M[:, 2, 2], (N * cos_t / cos_i * t_s * t_p).real, rtol=1e-12)


def test_transmission_mueller_matches_mitsuba():
    # Independent oracle: Mitsuba 3's mueller.specular_transmission (s/p basis, same
    # convention); imported as a variant module so no global Mitsuba variant is set.
    mi = importlib.import_module("mitsuba.scalar_spectral_polarized")
    for th in (0.0, 15.0, 40.0, 60.0, 75.0, 89.0):
        ref = np.array(mi.mueller.specular_transmission(math.cos(math.radians(th)), N))
        ours = np.asarray(transmission_mueller(th, 1.0, N))
        np.testing.assert_allclose(ours, ref, atol=2e-6)  # Mitsuba scalar is float32


def test_transmission_mueller_stays_physical():
    # Stokes criterion S0 ≥ |S1, S2, S3| for random polarized inputs (Mueller realizability).
    th = RNG.uniform(0, 90, size=500)
    S = RNG.normal(size=(500, 4))
    S[:, 0] = np.linalg.norm(S[:, 1:], axis=-1) * RNG.uniform(1.0, 2.0, size=500)
    out = np.einsum("nij,nj->ni", np.asarray(transmission_mueller(th, 1.0, N)), S)
    assert np.all(out[:, 0] + 1e-12 >= np.linalg.norm(out[:, 1:], axis=-1))


def test_fresnel_is_differentiable_and_jittable():
    f = jax.jit(lambda th: fresnel_transmittance(th, 1.0, N)[1])
    g = jax.grad(lambda th: fresnel_transmittance(th, 1.0, N)[1])
    for th in (0.0, 30.0, 70.0):
        h = 1e-5
        fd = (float(f(th + h)) - float(f(th - h))) / (2 * h) if th > 0 else \
            (float(f(th + h)) - float(f(th))) / h
        assert np.isfinite(float(g(th)))
        assert float(g(th)) == pytest.approx(fd, abs=1e-6)


@pytest.mark.parametrize("call,match", [
    (lambda: fresnel_transmittance(-5.0), "theta_i_deg must be >= 0"),
    (lambda: fresnel_transmittance(95.0), "theta_i_deg must be <= 90"),
    (lambda: fresnel_transmittance(float("nan")), "theta_i_deg must be finite"),
    (lambda: fresnel_reflectance(30.0, 1.0, 0.0), "n2 must be > 0"),
    (lambda: transmission_mueller(30.0, -1.0, N), "n1 must be > 0"),
    (lambda: fresnel_transmittance(np.zeros(3), 1.0, np.ones(4)), "shapes do not broadcast"),
    (lambda: refraction_angle_deg(30.0, 1.0, -1.333), "n2 must be > 0"),
    (lambda: critical_angle_deg(0.9), "n_water > n_air"),
    (lambda: refract(np.zeros(3), np.array([0, 0, 1.0]), 1.0, N), "zero vector"),
    (lambda: refract(np.ones(2), np.array([0, 0, 1.0]), 1.0, N), r"3-vectors"),
    (lambda: refract(np.ones((4, 3)), np.ones((5, 3)), 1.0, N), "shapes do not broadcast"),
])
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()
