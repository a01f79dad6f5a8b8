"""The sun's halo, multiply scattered sunlight (physics/sun_halo.py): identities and Mitsuba."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.phase_functions import henyey_greenstein
from physics.single_scattering import _view_geometry, single_scattering_stokes, single_scattering_stokes_at
from physics.single_scattering_steps import refracted_sun_direction
from physics.skylight import _in_image_frame, table_stokes, tabulate
from physics.snell import N_WATER
from physics.sun_halo import HALO_ORDERS, halo_quadrature, halo_stokes, hg_quantile, scattered_halo_local

CAM = FisheyeCamera.square(32)


def _halo_values():
    """``halo_table().values``, read from the suite's shared store: the robust model's table
    (inversion/robust_model.py ``sky_table``) is the skylight's components followed by the halo's,
    and the store keeps it for every worker (``halo_table`` alone would take a minute in each)."""
    import jax

    from inversion.robust_model import _sky_values

    return _sky_values(N_WATER, jax.config.jax_enable_x64)[..., -2 * HALO_ORDERS:, :]


@pytest.mark.parametrize("g", [0.924, 0.5, 0.0, -0.3])
def test_quadrature_reproduces_the_hg_legendre_moments(g):
    """HG's Legendre coefficients are gˡ (Henyey & Greenstein 1941): ⟨μ⟩ = g, ⟨P₂(μ)⟩ = g²."""
    mu, _, w = halo_quadrature(g)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert (w * mu).sum() == pytest.approx(g, abs=1e-6)
    assert (w * 0.5 * (3 * mu**2 - 1)).sum() == pytest.approx(g * g, abs=1e-4)


def test_hg_quantile_is_the_inverse_cdf():
    """The HG cumulative distribution from μ = −1, integrated numerically, gives back ξ."""
    g = 0.8
    mu = np.linspace(-1.0, 1.0, 200001)
    p = 2 * np.pi * np.asarray(henyey_greenstein(mu, g))                # HG density in μ (∫ dμ = 1)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(mu))])
    for xi in (0.1, 0.5, 0.9):
        assert np.interp(hg_quantile(xi, g), mu, cdf) == pytest.approx(xi, abs=1e-4)


def test_two_hg_scatterings_compose_to_hg_of_the_product():
    """Funk–Hecke: a direction scattered twice by HG(g) is distributed as HG(g²) about the beam —
    its mean cosine is g² and its ⟨P₂⟩ g⁴ (Monte Carlo, 4·10⁵ samples, 5σ bounds)."""
    rng = np.random.default_rng(3)
    g, n = 0.924, 400_000

    def scatter(d):
        mu = hg_quantile(rng.random(n), g)
        phi = rng.uniform(0.0, 2 * np.pi, n)
        a = np.cross(d, np.array([0.0, 0.0, 1.0]) + 1e-3 * rng.standard_normal((n, 3)))
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b = np.cross(d, a)
        s = np.sqrt(1 - mu**2)[:, None]
        return mu[:, None] * d + s * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)

    d0 = np.tile([0.3, -0.2, np.sqrt(1 - 0.13)], (n, 1))
    c = np.sum(scatter(scatter(d0)) * d0, axis=1)
    assert abs(c.mean() - g**2) < 5 * c.std() / math.sqrt(n)
    p2 = 0.5 * (3 * c**2 - 1)
    assert abs(p2.mean() - g**4) < 5 * p2.std() / math.sqrt(n)


def test_an_unspread_halo_is_the_sun_term():
    """g → 1: the halo collapses onto the refracted sun and must equal the single-scattering sun term
    (particles, Fresnel polarization carried): the geometry and the transported s/p basis, to 10⁻³ of
    the polarized signal; through the camera lookup (the response table's 2°/5° grid) to 8 % RMS away
    from the sun (measured 2026-12-21: 2–6 %, all of it the grid's interpolation)."""
    q = halo_quadrature(0.99999, 8, 8)
    zen, phi, inside = (np.asarray(a) for a in pixel_polar(CAM))
    th, ph = zen[inside], phi[inside]
    table = tabulate(lambda e, t, p: jnp.stack([jnp.stack(scattered_halo_local(
        e, t, p, particle_fraction=1.0, quadrature=q))]), ("halo",))
    for e, h in ((12.0, 30.0), (40.0, 200.0), (64.0, 315.0)):
        S = np.asarray(single_scattering_stokes_at(e, h, th, ph, particle_fraction=1.0, particle_g=0.924,
                                                   particle_p_max=0.5))[..., :3]
        H = np.stack([np.asarray(x) for x in scattered_halo_local(e, th, ph - h, particle_fraction=1.0,
                                                                  quadrature=q)], -1)
        H = np.asarray(_in_image_frame(jnp.asarray(H)[:, None, :], jnp.cos(2 * jnp.radians(ph)),
                                       jnp.sin(2 * jnp.radians(ph))))[:, 0]
        scale = np.sqrt(np.mean(np.sum(S[:, 1:] ** 2, axis=1)))
        assert np.sqrt(np.mean(np.sum((H[:, 1:] - S[:, 1:]) ** 2, axis=1))) < 1e-3 * scale, (e, h)
        np.testing.assert_allclose(H[:, 0], S[:, 0], rtol=1e-3)
        T = np.asarray(table_stokes(jnp.asarray(table.values), e, h, CAM))[..., 0, :][inside]
        far = _angle_from_sun(e, h, th, ph) > 10.0
        assert np.sqrt(np.mean(np.sum((T - S)[far][:, 1:] ** 2, axis=1))) < 0.08 * scale, (e, h)


def _angle_from_sun(e, h, zen, phi):
    """Angle [°] between views (zenith, image polar angle [°]) and the refracted sun (elevation e, heading h)."""
    v = np.stack([np.asarray(c) for c in _view_geometry(zen, phi, np).view], -1)
    s = np.asarray(refracted_sun_direction(e, h))
    return np.degrees(np.arccos(np.clip(v @ s, -1.0, 1.0)))


def _aop(S):
    return 0.5 * np.arctan2(S[..., 2], S[..., 1])


def test_the_halo_explains_multiple_scattering_in_a_sun_only_render():
    """A sun-only Mitsuba render of turbid water (1 m, sun at 30°, 32 px, 1024 spp, volpath depth 64)
    against the single-scattering sun term alone and with the halo at the best-fitting τ (true sun,
    the water's own f): the halo must cut the DoLP-weighted AoP RMS by a fifth and fit τ in [0.5, 3].
    Measured 2026-12-21: 11.3° → 8.0° at τ = 1.2 (coastal 3 m 9.1° → 7.1°, τ = 1.0; coastal 1 m
    4.5° → 4.0°, τ = 0.4); the single-scattering render itself is 2.7° from the sun term."""
    from scipy.optimize import minimize_scalar

    from render.render_frame import render_frame
    from scenes import load_water

    e, f = 30.0, load_water("turbid").particle_fraction
    full, _ = render_frame(e, 0.0, water="turbid", size=32, spp=1024, max_depth=64, sky="none",
                           sky_ratio=0.0, depth_m=1.0, seed=1)
    full = full.astype(np.float64)
    ss = np.asarray(single_scattering_stokes(e, 0.0, CAM, particle_fraction=f, particle_g=0.924,
                                             particle_p_max=0.5))[..., :3]
    h = np.asarray(table_stokes(jnp.asarray(_halo_values()), e, 0.0, CAM))
    _, _, inside = (np.asarray(a) for a in pixel_polar(CAM))
    dolp = np.hypot(full[..., 1], full[..., 2]) / np.maximum(full[..., 0], 1e-12)

    def rms(tau):
        model = ss + halo_stokes(h, tau, f)
        d = np.angle(np.exp(2j * (_aop(full) - _aop(model)))) / 2
        return float(np.degrees(np.sqrt(np.sum((dolp * d**2)[inside]) / np.sum(dolp[inside]))))

    best = minimize_scalar(rms, bounds=(0.0, 5.0), method="bounded")
    print(f"AoP RMS: sun term {rms(0.0):.2f}°, with the halo {best.fun:.2f}° at τ = {best.x:.2f}")
    assert best.fun < 0.8 * rms(0.0)
    assert 0.5 < best.x < 3.0


def test_validation_script_recovers_the_halo_of_a_model_frame():
    """scripts/halo_validation.py's per-frame fit on a frame made by the model itself (sun term + halo at
    τ = 0.8, coastal f): τ comes back and the full model fits to ≪ 1°; the sun term alone does not."""
    from load_script import load_script

    fit_case = load_script("scripts/halo_validation.py").fit_case
    e, f, tau = 30.0, 0.999, 0.8
    ss = np.asarray(single_scattering_stokes(e, 0.0, CAM, particle_fraction=f, particle_g=0.924,
                                             particle_p_max=0.5))[..., :3]
    h = np.asarray(table_stokes(jnp.asarray(_halo_values()), e, 0.0, CAM))
    out = fit_case(ss + halo_stokes(h, tau, f), ss, e, f)
    assert out["tau"] == pytest.approx(tau, rel=0.05)
    assert out["sun+sky0+halo"] < 0.05 and out["free orders"] < 0.05
    assert out["sun"] > 1.0 and out["single_render_vs_sun_deg"] == 0.0
