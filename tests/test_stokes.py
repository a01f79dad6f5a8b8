"""Stokes utilities: frame rotation, AoP/DoLP, analyzers, the IMX250MZR mosaic, sign conventions."""

import jax
import numpy as np
import polanalyser as pa
import pytest

from physics.stokes import (IMX250MZR_LAYOUT, analyzers_from_stokes, aop_deg, apply_mueller, dolp,
                            mosaic_from_analyzers, rotate_stokes, split_mosaic,
                            stokes_from_analyzers)

RNG = np.random.default_rng(7)


def _wrap180(d):
    """Angle difference folded into [−90°, 90°)."""
    return (np.asarray(d) + 90.0) % 180.0 - 90.0


def _polarized(aop, dop=1.0, s0=1.0):
    a = np.radians(2 * np.asarray(aop, dtype=float))
    return np.stack(np.broadcast_arrays(s0, s0 * dop * np.cos(a), s0 * dop * np.sin(a)), -1)


def test_aop_range_and_values():
    # AoP = ½ atan2(S2, S1) in (−90°, 90°] (docs/design.md conventions).
    S = np.array([[1, 1, 0], [1, 0, 1], [1, -1, 0], [1, 0, -1], [1, -1, -1e-300]])
    np.testing.assert_allclose(np.asarray(aop_deg(S)), [0, 45, 90, -45, -90], atol=1e-9)
    a = RNG.uniform(-89.99, 90, size=1000)
    out = np.asarray(aop_deg(_polarized(a, 0.3)))
    np.testing.assert_allclose(out, a, atol=1e-9)
    assert out.min() > -90 and out.max() <= 90
    # Independent oracle: polanalyser's cvtStokesToAoLP (radians in [0, π)), same formula.
    S4 = RNG.normal(size=(50, 3))
    ref = np.degrees(pa.cvtStokesToAoLP(S4))
    np.testing.assert_allclose(_wrap180(np.asarray(aop_deg(S4)) - ref), 0, atol=1e-9)


def test_dolp_and_safe_gradients_at_zero():
    S = _polarized(RNG.uniform(-90, 90, 20), RNG.uniform(0, 1, 20), RNG.uniform(0.1, 5, 20))
    np.testing.assert_allclose(np.asarray(dolp(S)), np.hypot(S[:, 1], S[:, 2]) / S[:, 0], rtol=1e-12)
    zero = np.zeros(4)
    assert float(dolp(zero)) == 0.0 and float(aop_deg(zero)) == 0.0
    # Masked-out (all-zero) pixels must not turn a fit's gradient into NaN.
    for f in (dolp, aop_deg):
        g = np.asarray(jax.grad(lambda s: f(s))(jax.numpy.zeros(4)))
        assert np.all(np.isfinite(g))


def test_rotate_stokes_frame_convention():
    # A frame rotated by ψ sees AoP − ψ (Chandrasekhar 1950 §15); S0 and S3 unchanged.
    S = np.concatenate([_polarized(30.0, 0.6, 2.0), [0.4]])
    for psi in (-100.0, -20.0, 10.0, 75.0):
        R = np.asarray(rotate_stokes(S, psi))
        assert float(aop_deg(R)) == pytest.approx(_wrap180(30.0 - psi), abs=1e-9)
        assert R[0] == pytest.approx(2.0) and R[3] == pytest.approx(0.4)
        assert float(dolp(R)) == pytest.approx(0.6)
        np.testing.assert_allclose(np.asarray(rotate_stokes(R, -psi)), S, atol=1e-12)
    np.testing.assert_allclose(np.asarray(rotate_stokes(S, 180.0)), S, atol=1e-12)
    # Independent oracle: polanalyser.rotator(θ) is the same frame rotation.
    for psi in (-35.0, 12.0, 60.0):
        ref = pa.rotator(np.radians(psi)) @ S
        np.testing.assert_allclose(np.asarray(rotate_stokes(S, psi)), ref, atol=1e-12)
        np.testing.assert_allclose(np.asarray(apply_mueller(pa.rotator(np.radians(psi)), S)), ref,
                                   atol=1e-12)
    # Broadcasting: 3-component Stokes images and an angle image.
    img = RNG.normal(size=(5, 6, 3))
    ang = RNG.uniform(-90, 90, size=(5, 6))
    out = np.asarray(rotate_stokes(img, ang))
    assert out.shape == (5, 6, 3)
    np.testing.assert_allclose(out[2, 3], np.asarray(rotate_stokes(img[2, 3], ang[2, 3])), atol=1e-12)


def test_malus_law_polarizer_gives_its_angle():
    # A linear polarizer at ψ behind ideal analyzers at a: I(a) = cos²(a − ψ) (Malus' law);
    # stokes_from_analyzers must return AoP = ψ, DoLP = 1, S0 = 1.
    for psi in (-80.0, -45.0, 0.0, 30.0, 89.5):
        i0, i45, i90, i135 = (np.cos(np.radians(a - psi)) ** 2 for a in (0, 45, 90, 135))
        S = np.asarray(stokes_from_analyzers(i0, i45, i90, i135))
        assert float(aop_deg(S)) == pytest.approx(psi, abs=1e-9)
        assert float(dolp(S)) == pytest.approx(1.0, abs=1e-12)
        assert S[0] == pytest.approx(1.0, abs=1e-12)
        # analyzers_from_stokes is Malus' law again; polanalyser's ideal polarizer agrees.
        back = [float(x) for x in analyzers_from_stokes(S)]
        np.testing.assert_allclose(back, [i0, i45, i90, i135], atol=1e-12)
        S4 = np.append(S, 0.0)
        ref = [(pa.polarizer(np.radians(a)) @ S4)[0] for a in (0, 45, 90, 135)]
        np.testing.assert_allclose(back, ref, atol=1e-12)


def _analyzer_axis_pixels(a_deg):
    """Analyzer transmission axis as a (d_col, d_row) pixel displacement: image y = −row."""
    a = np.radians(a_deg)
    return np.array([np.cos(a), -np.sin(a)])


def test_polarizer_sign_end_to_end_through_the_mosaic():
    # A polarizer whose E-field points toward the upper right of the displayed image
    # (one pixel right, one pixel up = row − 1) must read AoP = +45°, counter-clockwise
    # from +x as displayed (docs/design.md). Intensities follow Malus' law |E·A|² with each
    # analyzer axis drawn in pixel coordinates, tiled as the IMX250MZR super-pixel
    # [[90, 45], [135, 0]] (Sony IMX250MZR data sheet; polanalyser assumes the same).
    for e_pix, expected in [((1.0, -1.0), 45.0), ((1.0, 1.0), -45.0), ((0.0, -1.0), 90.0),
                            ((1.0, 0.0), 0.0), ((np.cos(np.radians(30)), -np.sin(np.radians(30))),
                                                30.0)]:
        e = np.asarray(e_pix) / np.linalg.norm(e_pix)
        raw = np.zeros((8, 10))
        for r in range(2):
            for c in range(2):
                raw[r::2, c::2] = 1000.0 * (e @ _analyzer_axis_pixels(IMX250MZR_LAYOUT[r][c])) ** 2
        S = np.asarray(stokes_from_analyzers(*split_mosaic(raw)))
        assert S.shape == (4, 5, 3)
        np.testing.assert_allclose(_wrap180(np.asarray(aop_deg(S)) - expected), 0, atol=1e-9)
        # polanalyser's demosaicing (its own IMX250MZR layout) gives the same channels.
        ref = pa.demosaicing(np.round(raw).astype(np.uint16), pa.COLOR_PolarMono)
        ours = split_mosaic(np.round(raw).astype(np.uint16))
        for got, want in zip(ours, ref):  # interior: away from its interpolation border
            np.testing.assert_allclose(np.asarray(got, float).mean(),
                                       np.asarray(want, float)[2:-2, 2:-2].mean(), atol=1.0)


def test_mosaic_round_trip_and_layout():
    chans = [RNG.uniform(0, 1, size=(2, 3, 4)) for _ in range(4)]
    raw = np.asarray(mosaic_from_analyzers(*chans))
    assert raw.shape == (2, 6, 8)
    # (0, 0) top-left is the 90° analyzer, (0, 1) 45°, (1, 0) 135°, (1, 1) 0°.
    assert raw[0, 0, 0] == chans[2][0, 0, 0] and raw[0, 0, 1] == chans[1][0, 0, 0]
    assert raw[0, 1, 0] == chans[3][0, 0, 0] and raw[0, 1, 1] == chans[0][0, 0, 0]
    for got, want in zip(split_mosaic(raw), chans):
        np.testing.assert_array_equal(np.asarray(got), want)
    other = ((0, 45), (135, 90))
    for got, want in zip(split_mosaic(np.asarray(mosaic_from_analyzers(*chans, layout=other)),
                                      layout=other), chans):
        np.testing.assert_array_equal(np.asarray(got), want)
    # NumPy in, NumPy out, dtype kept (raw sensor counts).
    counts = np.arange(16, dtype=np.uint16).reshape(4, 4)
    parts = split_mosaic(counts)
    assert all(isinstance(p, np.ndarray) and p.dtype == np.uint16 for p in parts)


def test_integer_counts_do_not_wrap():
    # uint16 analyzer counts: I0 − I90 must be negative, not wrap around at 65536.
    S = np.asarray(stokes_from_analyzers(np.uint16(100), np.uint16(300), np.uint16(500),
                                         np.uint16(300)))
    np.testing.assert_allclose(S, [600.0, -400.0, 0.0])


@pytest.mark.parametrize("call,match", [
    (lambda: split_mosaic(np.zeros((5, 4))), "even"),
    (lambda: split_mosaic(np.zeros((4, 4)), layout=((0, 45), (90, 90))), "each of 0, 45, 90, 135"),
    (lambda: split_mosaic(np.zeros((4, 4)), layout=(0, 45)), "2x2"),
    (lambda: aop_deg(np.zeros((3, 2))), "3 or 4 Stokes components"),
    (lambda: rotate_stokes(np.zeros(3), float("nan")), "angle_deg must be finite"),
    (lambda: rotate_stokes(np.zeros((4, 3)), np.zeros(5)), "shapes do not broadcast"),
    (lambda: stokes_from_analyzers(np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(3)),
     "shapes do not broadcast"),
    (lambda: stokes_from_analyzers(np.nan, 0, 0, 0), "i0 must be finite"),
    (lambda: apply_mueller(np.eye(3), np.zeros(4)), r"M \[..., 4, 4\]"),
])
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()
