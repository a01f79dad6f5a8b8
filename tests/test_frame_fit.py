"""The per-frame fit of the analytic model (inversion/frame_fit.py).

Frames are synthesized with the same analytic model (physics/single_scattering.py),
so a noise-free fit must return the truth; noise is the camera's shot noise
(physics/noise.py: Poisson analyzer counts, σ_AoP = 1/(2·DoLP·√S0)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physics import add_shot_noise, aop_shot_noise_sigma_deg
from inversion.frame_fit import bin_frames, central_difference_jvp, fit_frames, usable_pixels
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes

CAM = FisheyeCamera.square(64)


def frames(elev, head, camera=CAM):
    return np.asarray(single_scattering_stokes(np.asarray(elev, float), np.asarray(head, float), camera))


def heading_error(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


def test_noise_free_frames_give_elevation_and_heading_to_0_05_deg():
    """≤ 0.05° over elevations 10°–80° and all headings (8 x 6 frames, headings offset per row)."""
    e = np.repeat(np.linspace(10.0, 80.0, 8), 6)
    h = (np.tile(np.arange(6) * 60.0, 8) + np.repeat(np.arange(8) * 7.3, 6)) % 360.0
    fit = fit_frames(frames(e, h), CAM)
    assert np.max(np.abs(fit.elevation_deg - e)) <= 0.05
    assert np.max(heading_error(fit.heading_deg, h)) <= 0.05
    assert fit.converged.all() and not fit.no_signal.any()
    assert np.all(fit.agreement > 0.999)
    # The model fits its own frames with unit DoLP contrast (binning lowers DoLP a little).
    np.testing.assert_allclose(fit.contrast, 1.0, atol=0.01)


@pytest.mark.slow
def test_full_resolution_fit_is_exact():
    """Unbinned (its own compiled kernel, hence slow): exact to 1e-6°."""
    e, h = np.array([12.0, 47.0, 79.0]), np.array([5.0, 200.0, 301.0])
    fit = fit_frames(frames(e, h), CAM, fit_size=None)
    np.testing.assert_allclose(fit.elevation_deg, e, atol=1e-6)
    np.testing.assert_allclose(heading_error(fit.heading_deg, h), 0.0, atol=1e-6)


@pytest.mark.parametrize("electrons", [2000, 200])
def test_shot_noise_bias_and_spread(electrons):
    """Shot noise at two light levels: bias and spread of the elevation, reported and bounded.

    At 2000 e⁻ (brightest pixel) the median pixel AoP noise is ~1.3°, at 200 e⁻
    ~4° (σ = 1/(2·p·√S0), Tyo et al. 2006); with ~800 pixels per frame the
    elevation must stay well inside 0.5°, unbiased, and the reported sigma
    must describe the spread within a factor 2.5.
    """
    rng = np.random.default_rng(electrons)
    rows = []
    for e0 in (15.0, 45.0, 75.0):
        h = rng.uniform(0.0, 360.0, 16)
        e = np.full(16, e0)
        fit = fit_frames(add_shot_noise(frames(e, h), electrons, rng), CAM)
        d = fit.elevation_deg - e
        bias, spread, sig = d.mean(), d.std(ddof=1), np.mean(fit.sigma_elevation_deg)
        rows.append((e0, bias, spread, sig))
        assert spread < 0.5
        assert abs(bias) < 4 * spread / np.sqrt(16) + 0.02
        assert spread / 2.5 < sig < 2.5 * spread
        assert np.max(heading_error(fit.heading_deg, h)) < 3.0
        assert not fit.no_signal.any()
    print(f"\nshot noise {electrons} e-: " + "; ".join(
        f"e={r[0]:.0f}° bias {r[1]:+.3f}° spread {r[2]:.3f}° reported σ {r[3]:.3f}°" for r in rows))


def test_noise_model_matches_its_closed_form():
    """Poisson analyzers reproduce σ_AoP = 1/(2·p·√S0) (first-order propagation, Tyo et al. 2006)."""
    rng = np.random.default_rng(1)
    p, s0 = 0.3, 5000.0
    S = np.zeros((20000, 1, 1, 3))
    S[..., 0], S[..., 1] = s0, p * s0  # AoP 0°
    noisy = add_shot_noise(S, s0, rng)
    aop = 0.5 * np.degrees(np.arctan2(noisy[..., 2], noisy[..., 1]))
    np.testing.assert_allclose(aop.std(), aop_shot_noise_sigma_deg(p, s0), rtol=0.03)


def test_masks_and_occluders():
    """A masked half still fits; an unmasked occluder with wrong AoP is down-weighted by the Cauchy loss."""
    e, h = np.array([30.0, 60.0]), np.array([40.0, 250.0])
    S = frames(e, h)
    mask = np.ones(S.shape[:3], bool)
    mask[:, :, :32] = False
    half = fit_frames(S, CAM, mask)
    np.testing.assert_allclose(half.elevation_deg, e, atol=0.05)
    # A "fish" over 15 % of the circle: strongly polarized, AoP rotated 60°.
    rows, cols = np.mgrid[:64, :64]
    fish = (rows - 20) ** 2 + (cols - 40) ** 2 < 12**2
    occ = S.copy()
    c, s = np.cos(np.radians(120.0)), np.sin(np.radians(120.0))
    s1, s2 = occ[..., 1].copy(), occ[..., 2].copy()
    occ[..., 1] = np.where(fish, c * s1 - s * s2, s1)
    occ[..., 2] = np.where(fish, s * s1 + c * s2, s2)
    robust = fit_frames(occ, CAM)
    assert np.max(np.abs(robust.elevation_deg - e)) < 0.3
    assert np.all(robust.agreement < 0.95)       # the quality score sees the misfit


def test_frames_without_signal_are_flagged():
    rng = np.random.default_rng(4)
    good = frames([40.0], [10.0])[0]
    night = np.zeros_like(good)
    unpolarized = good.copy()
    unpolarized[..., 1:] = 0.0
    # Random AoP, like a dark frame's read noise: strong DoLP but no pattern.
    noise = good.copy()
    ang = rng.uniform(0, np.pi, good.shape[:2])
    noise[..., 1] = 0.3 * good[..., 0] * np.cos(ang)
    noise[..., 2] = 0.3 * good[..., 0] * np.sin(ang)
    occluded = np.ones(good.shape[:2], bool)
    occluded[:, 4:] = False
    stack = np.stack([good, night, unpolarized, noise, good])
    masks = np.stack([np.ones_like(occluded)] * 4 + [occluded])
    fit = fit_frames(stack, CAM, masks)
    assert fit.no_signal.tolist() == [False, True, True, True, True]
    assert fit.reasons[0] == "" and all(fit.reasons[1:])
    assert np.isnan(fit.elevation_deg[1:]).all() and abs(fit.elevation_deg[0] - 40.0) < 0.05


def test_dolp_contrast_does_not_move_the_fit():
    """Scaling S1, S2 (a depolarizing water) leaves the AoP, hence the fit, unchanged; contrast follows."""
    S = frames([25.0], [77.0])
    S = S.copy()
    S[..., 1:3] *= 0.4
    fit = fit_frames(S, CAM)
    assert abs(fit.elevation_deg[0] - 25.0) < 0.05
    np.testing.assert_allclose(fit.contrast, 0.4, atol=0.01)


def test_central_difference_jacobian_matches_autodiff():
    f = lambda y, a: jnp.stack([jnp.sin(y[0]) * y[1], jnp.exp(0.3 * y[1]), y[0] ** 3]) * a  # noqa: E731
    g = central_difference_jvp(f)
    y = jnp.array([0.7, -1.2])
    np.testing.assert_allclose(jax.jacfwd(g)(y, 2.0), jax.jacfwd(f)(y, 2.0), rtol=1e-8)


def test_binning_keeps_the_rays():
    """A binned camera's pixel centres see the rays of the original block centres (docs/design.md fisheye)."""
    from physics.fisheye import pixel_polar

    S = frames([50.0], [0.0])
    sb, ub, cb = bin_frames(S, usable_pixels(S, CAM), CAM, 4)
    assert sb.shape == (1, 16, 16, 3) and cb.radius_px == 8.0
    z, phi, _ = (np.asarray(a) for a in pixel_polar(cb))
    # Block (0, 0) centre is at pixel (col, row) = (1.5, 1.5) of the original: its zenith angle is
    # r/f (equidistant) and its image polar angle atan2(−(row − cy), col − cx) (image y = −row).
    r = np.hypot(1.5 - CAM.cx, 1.5 - CAM.cy) / CAM.focal_px_per_rad
    np.testing.assert_allclose(z[0, 0], np.degrees(r), rtol=1e-12)
    phi_expected = np.degrees(np.arctan2(-(1.5 - CAM.cy), 1.5 - CAM.cx))
    assert heading_error(phi[0, 0], phi_expected) < 1e-9
    # ... and the last block (15, 15), centre (62.5, 62.5), the opposite direction.
    assert heading_error(phi[15, 15], phi_expected + 180.0) < 1e-9


def test_unconverged_frames_are_flagged_and_count_less():
    """A step limit too small to converge keeps the estimate, flags it and inflates its sigma 3x."""
    S = frames([35.0, 60.0], [20.0, 200.0])
    full = fit_frames(S, CAM)
    short = fit_frames(S, CAM, max_steps=1)
    assert full.converged.all() and all(f == "" for f in full.flags)
    assert not short.converged.any()
    assert all(f.startswith("not converged") for f in short.flags)
    assert not short.no_signal.any()
    assert [r["flag"] for r in short.rows()] == list(short.flags)


def test_bad_input_is_a_clear_error():
    S = frames([30.0], [0.0])
    with pytest.raises(ValueError, match="camera"):
        fit_frames(S, FisheyeCamera.square(32))
    with pytest.raises(ValueError, match="stokes"):
        fit_frames(S[..., :2], CAM)
    with pytest.raises(ValueError, match="masks"):
        fit_frames(S, CAM, np.ones((1, 32, 32), bool))
    with pytest.raises(ValueError, match="loss"):
        fit_frames(S, CAM, loss="tukey")


def test_a_stored_kernel_gives_the_plain_jit_result_and_keys_follow_the_configuration():
    """inversion/compiled.py: a kernel exported to a store and read back (as a fresh process would) returns
    bit-for-bit what the plain jitted call returns; a different static configuration or shape is another key."""
    import jax.numpy as jnp

    from inversion import compiled
    from inversion.frame_kernel import jitted_least_squares

    class Store(dict):
        def get(self, key):
            return dict.get(self, key)

        def put(self, key, data):
            self[key] = data

    solve = jitted_least_squares(lambda x, a: jnp.stack([x[0] ** 2 - a, x[0] * x[1] - 1.0]), 40)
    args = (jnp.array([1.0, 1.0]), jnp.float32(2.0))
    plain = solve(*args)
    store = Store()
    try:
        compiled.set_store(store)
        first = compiled.cached_call("test_lm", ("a",), solve, *args)
        assert len(store) == 1
        compiled.set_store(store)                   # forget the loaded programs: read back from the store
        again = compiled.cached_call("test_lm", ("a",), solve, *args)
        assert len(store) == 1
    finally:
        compiled.set_store(None)
    for out in (first, again):
        for x, y in zip(out, plain):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert float(plain[0][0]) == pytest.approx(np.sqrt(2.0), rel=1e-5)
    k = compiled.kernel_key("test_lm", ("a",), args)
    assert k != compiled.kernel_key("test_lm", ("b",), args)
    assert k != compiled.kernel_key("test_lm", ("a",), (jnp.ones(3), jnp.float32(2.0)))


def test_an_array_store_keeps_constants_and_no_kernels(monkeypatch):
    """inversion/compiled.py set_array_store: cached_array reads it before the kernels' store, and
    cached_call never writes to it (the suite's workers share tables but trace their own programs)."""
    import jax.numpy as jnp

    from inversion import compiled
    from inversion.frame_kernel import jitted_least_squares

    class Store(dict):
        def get(self, key):
            return dict.get(self, key)

        def put(self, key, data):
            self[key] = data

    arrays, kernels = Store(), Store()
    monkeypatch.setitem(compiled._STORE, "arrays", None)
    try:
        compiled.set_array_store(arrays)
        compiled.set_store(kernels)
        value = compiled.cached_array("test_table", (2.0,), lambda: np.arange(6.0))
        solve = jitted_least_squares(lambda x, a: jnp.stack([x[0] ** 2 - a, x[1] - 1.0]), 20)
        compiled.cached_call("test_lm", ("c",), solve, jnp.array([1.0, 1.0]), jnp.float32(3.0))
    finally:
        compiled.set_store(None)                  # monkeypatch puts the suite's array store back
    np.testing.assert_array_equal(value, np.arange(6.0))
    assert [k.split("-")[0] for k in arrays] == ["array"] and len(kernels) == 1
    assert not any(k.startswith("array") for k in kernels)


def test_a_stored_constant_is_read_back_bit_for_bit_and_a_broken_copy_is_recomputed(monkeypatch):
    """inversion/compiled.py cached_array (the robust fit's skylight table between processes): the stored
    copy is exactly what was computed, it is computed once per key, and an unreadable copy is replaced."""
    from inversion import compiled

    monkeypatch.setitem(compiled._STORE, "arrays", None)      # the suite's shared tables (conftest) aside

    class Store(dict):
        def get(self, key):
            return dict.get(self, key)

        def put(self, key, data):
            self[key] = data

    calls = []
    value = np.random.default_rng(3).normal(size=(4, 5, 3)).astype(np.float32)

    def compute():
        calls.append(1)
        return value

    store = Store()
    try:
        compiled.set_store(store)
        first = compiled.cached_array("test_table", (1.333, False), compute)
        again = compiled.cached_array("test_table", (1.333, False), compute)
        assert len(calls) == 1 and len(store) == 1
        compiled.cached_array("test_table", (1.34, False), compute)        # another configuration: another key
        assert len(calls) == 2 and len(store) == 2
        key = next(iter(store))
        store[key] = store[key][:10]
        broken = compiled.cached_array("test_table", (1.333, False), compute)
        assert len(calls) == 3 and len(store[key]) > 10
    finally:
        compiled.set_store(None)
    for out in (first, again, broken):
        assert out.dtype == value.dtype
        np.testing.assert_array_equal(out, value)


def test_kernel_keys_do_not_depend_on_which_modules_are_loaded(monkeypatch):
    """inversion/compiled.py: the key hashes every source of inversion/ and physics/, not the modules
    imported so far (a module imported earlier than usual once re-exported every kernel)."""
    import sys

    import jax.numpy as jnp

    from inversion import compiled

    args = (jnp.ones(2),)
    key = compiled.kernel_key("k", (), args)
    monkeypatch.delitem(sys.modules, "inversion.ellipse_choice", raising=False)
    assert compiled.kernel_key("k", (), args) == key
    import inversion.ellipse_choice  # noqa: F401  (loaded now: the key must not move)
    assert compiled.kernel_key("k", (), args) == key
    names = {f"{p.parent.name}/{p.name}" for p in compiled._source_paths()}
    assert {"inversion/ellipse_choice.py", "physics/sun_halo.py", "inversion/frame_kernel.py"} <= names
