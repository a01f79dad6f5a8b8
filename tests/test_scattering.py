"""Scattering matrices and phase functions: closed forms, normalization, physicality."""

import math

import jax
import numpy as np
import pytest

from physics.phase_functions import fournier_forand, fournier_forand_backscatter_fraction, henyey_greenstein
from physics.scattering import MAX_DEPOLARIZATION, particle_mueller, rayleigh_mueller, water_scattering_mueller
from physics.stokes import aop_deg, dolp

RNG = np.random.default_rng(1974)
UNPOLARIZED = np.array([1.0, 0.0, 0.0, 0.0])

# Gauss–Legendre nodes in μ = cos Θ for ∫ p dΩ = 2π ∫ p dμ.
_MU, _W = np.polynomial.legendre.leggauss(4000)


def _sphere_integral(p_of_mu):
    return 2.0 * math.pi * float(np.sum(_W * np.asarray(p_of_mu(_MU))))


def _wrap180(d):
    return (np.asarray(d) + 90.0) % 180.0 - 90.0


# --- Rayleigh --------------------------------------------------------------------------

def test_rayleigh_dolp_closed_form():
    # Ideal Rayleigh: DoLP of unpolarized light = sin²Θ / (1 + cos²Θ), 1 at 90°
    # (Hansen & Travis 1974, eq. 2.14; Bohren & Huffman 1983, §5.2).
    th = np.linspace(0.0, 180.0, 37)
    out = np.asarray(rayleigh_mueller(th)) @ UNPOLARIZED
    mu = np.cos(np.radians(th))
    np.testing.assert_allclose(np.asarray(dolp(out)), (1 - mu**2) / (1 + mu**2), atol=1e-12)
    at90 = np.asarray(rayleigh_mueller(90.0)) @ UNPOLARIZED
    assert float(dolp(at90)) == pytest.approx(1.0, abs=1e-12)
    # Perpendicular to the scattering plane: Q = I_∥ − I_⊥ < 0, AoP = 90° in this basis.
    assert at90[1] < 0 and float(aop_deg(at90)) == pytest.approx(90.0, abs=1e-9)


@pytest.mark.parametrize("rho", [0.0, 0.039, 0.1, 0.5])
def test_rayleigh_depolarization_at_90(rho):
    # With depolarization factor ρ: DoLP(90°) = (1 − ρ)/(1 + ρ) (Chandrasekhar 1950 §18;
    # Hansen & Travis 1974 eqs. 2.15–2.16), and ρ is I_∥/I_⊥ at 90° (its definition, H&T §2.2).
    out = np.asarray(rayleigh_mueller(90.0, rho)) @ UNPOLARIZED
    assert float(dolp(out)) == pytest.approx((1 - rho) / (1 + rho), abs=1e-12)
    i_par, i_perp = 0.5 * (out[0] + out[1]), 0.5 * (out[0] - out[1])
    assert i_par / i_perp == pytest.approx(rho, abs=1e-12)


@pytest.mark.parametrize("rho", [0.0, 0.039, 0.3, MAX_DEPOLARIZATION])
def test_rayleigh_phase_normalized(rho):
    # M[0, 0] integrates to 1 over the sphere, and is 3/(16π)(1 + cos²Θ) for ρ = 0.
    val = _sphere_integral(lambda mu: rayleigh_mueller(np.degrees(np.arccos(mu)), rho)[..., 0, 0])
    assert val == pytest.approx(1.0, abs=1e-10)
    if rho == 0.0:
        assert float(rayleigh_mueller(0.0)[0, 0]) == pytest.approx(3 / (8 * math.pi), abs=1e-14)


# --- intensity phase functions -----------------------------------------------------------

@pytest.mark.parametrize("g", [-0.5, 0.0, 0.3, 0.8, 0.95])
def test_henyey_greenstein_normalized_and_mean_cosine(g):
    # ∫ p dΩ = 1 and ⟨cos Θ⟩ = g (Henyey & Greenstein 1941).
    assert _sphere_integral(lambda mu: henyey_greenstein(mu, g)) == pytest.approx(1.0, abs=1e-9)
    mean_cos = _sphere_integral(lambda mu: mu * henyey_greenstein(mu, g))
    assert mean_cos == pytest.approx(g, abs=1e-9)
    if g == 0.0:
        assert float(henyey_greenstein(0.3, 0.0)) == pytest.approx(1 / (4 * math.pi))


def _ff_sphere_integral(n, slope, lo=1e-7, hi=math.pi, back_only=False):
    # Quadrature in ln Θ (FF diverges integrably like Θ^(μ_J − 5) at 0); the part below
    # `lo` is the power-law tail 2π∫ p Θ dΘ ≈ v(lo)/(μ_J − 3).
    lt = np.linspace(math.log(math.pi / 2 if back_only else lo), math.log(hi), 200_001)
    t = np.exp(lt)
    v = np.asarray(fournier_forand(np.cos(t), n, slope)) * 2 * math.pi * np.sin(t) * t
    total = float(np.trapezoid(v, lt))
    return total if back_only else total + v[0] / (slope - 3.0)


@pytest.mark.parametrize("n,slope", [(1.10, 3.5835), (1.05, 3.2), (1.15, 4.5)])
def test_fournier_forand_normalized(n, slope):
    # FF is normalized to 1 over the sphere (Fournier & Forand 1994; Mobley et al. 2002).
    assert _ff_sphere_integral(n, slope) == pytest.approx(1.0, abs=2e-4)
    # Its backscatter fraction has a closed form (Mobley et al. 2002); quadrature agrees.
    assert _ff_sphere_integral(n, slope, back_only=True) == pytest.approx(
        float(fournier_forand_backscatter_fraction(n, slope)), abs=1e-5)


def test_fournier_forand_petzold_backscatter():
    # n = 1.10, μ_J = 3.5835 gives b_b/b = 0.0183, Petzold's average particle phase
    # function (Mobley, Sundman & Boss 2002).
    assert float(fournier_forand_backscatter_fraction(1.10, 3.5835)) == pytest.approx(0.0183, abs=1e-4)


def test_fournier_forand_removable_singularity():
    # The FF bracket is 0/0 at δ = 1 (Θ ≈ 9.9° for n = 1.10); compare with the same
    # formula evaluated in 60-digit arithmetic (independent of our series).
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 60
    n, slope = 1.10, 3.5835

    def ff_mp(theta):
        nu = (3 - mp.mpf(slope)) / 2
        s2 = mp.sin(theta / 2) ** 2
        K = 4 / (3 * (mp.mpf(n) - 1) ** 2)
        d, d180 = K * s2, K
        main = (nu * (1 - d) - (1 - d**nu) + (d * (1 - d**nu) - nu * (1 - d)) / s2) \
            / (4 * mp.pi * (1 - d) ** 2 * d**nu)
        back = (1 - d180**nu) / (16 * mp.pi * (d180 - 1) * d180**nu) * (3 * mp.cos(theta) ** 2 - 1)
        return main + back

    K = 4 / (3 * (n - 1) ** 2)
    theta_1 = 2 * math.asin(math.sqrt(1 / K))           # δ = 1
    for dt in (-0.3, -1e-2, -1e-4, -1e-7, 1e-9, 1e-6, 1e-3, 0.05, 0.5):
        th = theta_1 + dt
        ref = float(ff_mp(mp.mpf(th))) if dt != 0 else None
        got = float(fournier_forand(math.cos(th), n, slope))
        assert got == pytest.approx(ref, rel=1e-7), dt
    g = jax.grad(lambda mu: fournier_forand(mu, n, slope))(math.cos(theta_1))
    assert np.isfinite(float(g))


# --- particles and water --------------------------------------------------------------------

@pytest.mark.parametrize("p_max", [0.0, 0.4, 1.0])
def test_particle_mueller_polarization_and_phase(p_max):
    th = np.linspace(0.0, 180.0, 19)
    mu = np.cos(np.radians(th))
    M = np.asarray(particle_mueller(th, g=0.85, p_max=p_max))
    np.testing.assert_allclose(M[:, 0, 0], np.asarray(henyey_greenstein(mu, 0.85)), rtol=1e-12)
    # DoLP of unpolarized light: p_max·sin²Θ/(1 + cos²Θ), perpendicular to the plane.
    out = M @ UNPOLARIZED
    np.testing.assert_allclose(np.asarray(dolp(out)), p_max * (1 - mu**2) / (1 + mu**2), atol=1e-12)
    assert np.all(out[:, 1] <= 1e-15)
    # Any normalized intensity phase can be used instead of HG.
    ff = np.asarray(fournier_forand(mu[1:]))
    Mff = np.asarray(particle_mueller(th[1:], p_max=p_max, phase_sr=ff))
    np.testing.assert_allclose(Mff[:, 0, 0], ff, rtol=1e-12)


def test_particle_mueller_keeps_polarization_forward_and_is_rayleigh_shaped():
    # Voss & Fry (1984), Appl. Opt. 23, 4427; Kokhanovsky (2003), JGR 108(C6) 3175: in ocean
    # water M22/M11 ≈ 1, and M33/M11 ≈ M44/M11 → 1 toward forward scattering (no depolarization
    # of light scattered straight ahead), Rayleigh-like 2μ/(1 + μ²) elsewhere.
    th = np.linspace(0.0, 180.0, 37)
    mu = np.cos(np.radians(th))
    for p_max in (0.0, 0.3, 0.8):
        M = np.asarray(particle_mueller(th, g=0.9, p_max=p_max))
        m = M / M[:, :1, :1]
        np.testing.assert_allclose(m[:, 1, 1], 1.0, rtol=1e-12)
        np.testing.assert_allclose(m[:, 2, 2], 2 * mu / (1 + mu**2), atol=1e-12)
        np.testing.assert_allclose(m[:, 3, 3], m[:, 2, 2], atol=1e-12)
        np.testing.assert_allclose(m[0], np.eye(4), atol=1e-12)          # Θ = 0: identity
        # Any polarized beam scattered straight ahead keeps its DoP and AoP.
        S = np.array([1.0, 0.3, -0.5, 0.2])
        out = M[0] @ S
        assert float(np.linalg.norm(out[1:]) / out[0]) == pytest.approx(np.linalg.norm(S[1:]), rel=1e-12)
    # p_max = 1: the reduced matrix is Rayleigh's (Adams & Kattawar 1993, Appl. Opt. 32, 4610).
    M = np.asarray(particle_mueller(th, g=0.6, p_max=1.0))
    R = np.asarray(rayleigh_mueller(th))
    np.testing.assert_allclose(M / M[:, :1, :1], R / R[:, :1, :1], atol=1e-12)


def test_water_mixture_normalized():
    for f in (0.0, 0.3, 1.0):
        val = _sphere_integral(lambda mu: water_scattering_mueller(
            np.degrees(np.arccos(mu)), particle_fraction=f, g=0.7, p_max=0.5,
            depolarization=0.039)[..., 0, 0])
        assert val == pytest.approx(1.0, abs=1e-9)


def test_mixture_keeps_the_aop_of_unpolarized_light_but_not_of_polarized_light():
    # Every matrix here is block-diagonal with M34 = 0, so unpolarized light leaves polarized
    # along or across the scattering plane (Q/I = M12/M11, U = 0) whatever the mixture: DoLP
    # changes, AoP does not. Polarized input (M22, M33 terms) sees a mixture-dependent AoP,
    # because M12 and M33 of the particles are not one multiple of Rayleigh's.
    n = 400
    th = RNG.uniform(1.0, 179.0, n)
    S = RNG.normal(size=(n, 4))
    S[:, 3] = 0.0
    S[:, 0] = np.linalg.norm(S[:, 1:], axis=-1) * RNG.uniform(1.0, 3.0, n)
    mixes = [(0.5, 0.8, 0.5, 0.0), (1.0, 0.95, 0.2, 0.039), (0.1, 0.3, 1.0, 0.2)]
    ref = np.asarray(water_scattering_mueller(th)) @ UNPOLARIZED
    for f, g, p, rho in mixes:
        out = np.asarray(water_scattering_mueller(th, f, g, p, rho)) @ UNPOLARIZED
        np.testing.assert_allclose(out[:, 2], 0.0, atol=1e-15)
        assert np.all(out[:, 1] <= 1e-15)                              # ⊥ the plane, AoP fixed
    assert np.max(np.abs(np.asarray(dolp(out)) - np.asarray(dolp(ref)))) > 0.1
    ref = (np.asarray(water_scattering_mueller(th)) @ S[..., None])[..., 0]
    keep = np.asarray(dolp(ref)) > 1e-3
    shift = []
    for f, g, p, rho in mixes:
        out = (np.asarray(water_scattering_mueller(th, f, g, p, rho)) @ S[..., None])[..., 0]
        shift.append(np.max(np.abs(_wrap180(np.asarray(aop_deg(out)) - np.asarray(aop_deg(ref))))[keep]))
    assert min(shift[:2]) > 1.0
    # p_max = 1 and the molecular ρ only rescale the polarized block (M12 : M22 : M33 fixed),
    # so pure molecules with any ρ, or particles with p_max = 1, keep the AoP of any input.
    for f, g, p, rho in [(0.0, 0.5, 0.3, 0.2), (1.0, 0.9, 1.0, 0.0)]:
        out = (np.asarray(water_scattering_mueller(th, f, g, p, rho)) @ S[..., None])[..., 0]
        diff = _wrap180(np.asarray(aop_deg(out)) - np.asarray(aop_deg(ref)))
        np.testing.assert_allclose(diff[keep], 0.0, atol=1e-8)


def _coherency_eigenvalues(M):
    """Eigenvalues of Cloude's coherency matrix H = ¼ Σ M_ij σ_i ⊗ σ_j* (Cloude 1986)."""
    sig = np.array([np.eye(2), np.diag([1.0, -1.0]), [[0, 1], [1, 0]], [[0, -1j], [1j, 0]]])
    basis = np.einsum("iab,jcd->ijacbd", sig, sig.conj()).reshape(4, 4, 4, 4)
    H = 0.25 * np.einsum("...ij,ijkl->...kl", M, basis)
    return np.linalg.eigvalsh(H)


def test_matrices_are_sums_of_pure_mueller_matrices():
    # Cloude (1986), Optik 75, 26: a Mueller matrix is physically realizable (an incoherent sum of
    # Jones-derived matrices) iff its coherency matrix is positive semidefinite — stronger than
    # the Stokes criterion. Particles: eigenvalues 0, 0, p/2·(1 ± √(1 − (1 − w²)a²)).
    n = 500
    th = RNG.uniform(0.0, 180.0, n)
    f, g, p = RNG.uniform(0, 1, n), RNG.uniform(-0.9, 0.99, n), RNG.uniform(0, 1, n)
    rho = RNG.uniform(0, MAX_DEPOLARIZATION, n)
    for M in (rayleigh_mueller(th, rho), particle_mueller(th, g, p),
              water_scattering_mueller(th, f, g, p, rho)):
        M = np.asarray(M)
        ev = _coherency_eigenvalues(M)
        assert np.all(ev >= -1e-12 * M[:, :1, 0])
    M = np.asarray(particle_mueller(th, g, p))
    mu = np.cos(np.radians(th))
    a = (mu**2 - 1) / (1 + mu**2)
    root = np.sqrt(1 - (1 - p**2) * a**2)
    expect = np.sort(np.stack([0 * mu, 0 * mu, (1 - root) / 2, (1 + root) / 2], -1), -1) * M[:, :1, 0]
    np.testing.assert_allclose(_coherency_eigenvalues(M), expect, atol=1e-12)


def test_mueller_outputs_stay_physical():
    # Stokes criterion S0 ≥ sqrt(S1² + S2² + S3²) for random angles, parameters and
    # (partially) polarized inputs, including circular.
    n = 2000
    th = RNG.uniform(0.0, 180.0, n)
    S = RNG.normal(size=(n, 4))
    S[:, 0] = np.linalg.norm(S[:, 1:], axis=-1) * RNG.uniform(1.0, 1.5, n)
    f = RNG.uniform(0, 1, n)
    g = RNG.uniform(-0.9, 0.99, n)
    p = RNG.uniform(0, 1, n)
    rho = RNG.uniform(0, MAX_DEPOLARIZATION, n)
    for M in (rayleigh_mueller(th, rho), particle_mueller(th, g, p),
              water_scattering_mueller(th, f, g, p, rho)):
        out = np.einsum("nij,nj->ni", np.asarray(M), S)
        assert np.all(out[:, 0] * (1 + 1e-12) >= np.linalg.norm(out[:, 1:], axis=-1))
        assert np.all(out[:, 0] >= 0)


@pytest.mark.parametrize("call,match", [
    (lambda: rayleigh_mueller(-1.0), "scattering_angle_deg must be >= 0"),
    (lambda: rayleigh_mueller(181.0), "scattering_angle_deg must be <= 180"),
    (lambda: rayleigh_mueller(float("nan")), "scattering_angle_deg must be finite"),
    (lambda: rayleigh_mueller(90.0, 0.9), "depolarization must be <= 0.857"),
    (lambda: henyey_greenstein(0.5, 1.0), "g must be < 1"),
    (lambda: henyey_greenstein(1.5, 0.5), "cos_theta must be <= 1"),
    (lambda: fournier_forand(0.5, 0.9), "n_particle must be > 1"),
    (lambda: fournier_forand(0.5, 1.1, 6.0), "junge_slope must be <= 5"),
    (lambda: particle_mueller(90.0, p_max=1.5), "p_max must be <= 1"),
    (lambda: water_scattering_mueller(90.0, particle_fraction=-0.1), "particle_fraction must be >= 0"),
    (lambda: rayleigh_mueller(np.zeros(3), np.zeros(2)), "shapes do not broadcast"),
])
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()
