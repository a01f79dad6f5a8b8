"""Raw polarization mosaics → Stokes frames (camera/): demosaic, sign convention, sensor model.

No real camera data ships: every mosaic here is synthesised from a known
polarization field (Malus' law per pixel analyzer, tests/raw_mosaics.py), then
sent through the same path a real frame takes. Timestamps, whole folders and
round trips through the fit are tests/test_ingest_sequences.py.
"""

import numpy as np
import pytest

from camera import (FisheyeCalibration, IngestOptions, RawFrame, analyzers_bilinear, box_integrals,
                    downsample_stokes, find_raw_frames, ingest_frame, read_image, sensor_bit_depth)
from physics.stokes import IMX250MZR_LAYOUT, aop_deg, dolp, split_mosaic
from raw_mosaics import CAL, circ_diff, disc_stokes, mosaic_from_stokes, save, to_counts


# ---------------------------------------------------------------------------
# demosaic vs polanalyser (independent implementation: OpenCV Bayer interpolation)


def test_superpixel_split_names_the_layout_as_polanalyser_does():
    pa = pytest.importorskip("polanalyser", reason="polanalyser (and its OpenCV) not installed")
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 4096, (32, 40)).astype(np.uint16)
    ref = pa.demosaicing(raw, pa.COLOR_PolarMono)  # [I0, I45, I90, I135], bilinear
    ours = split_mosaic(raw, IMX250MZR_LAYOUT)
    # At an analyzer's own lattice sites, bilinear interpolation returns the raw sample itself,
    # so polanalyser's channel there must equal our super-pixel channel exactly
    # (polanalyser's IMX250MZR layout: (0,0) 90°, (0,1) 45°, (1,0) 135°, (1,1) 0°). OpenCV's
    # Bayer code treats the outermost raw row/column differently: compare inside them.
    for a, (r, c), mine, theirs in zip((0, 45, 90, 135), ((1, 1), (0, 1), (0, 0), (1, 0)), ours, ref):
        np.testing.assert_array_equal(theirs[r::2, c::2][1:-1, 1:-1], mine[1:-1, 1:-1], err_msg=f"{a}° channel")


def test_bilinear_demosaic_and_stokes_match_polanalyser():
    pa = pytest.importorskip("polanalyser", reason="polanalyser (and its OpenCV) not installed")
    rng = np.random.default_rng(1)
    raw = rng.integers(0, 4096, (48, 64)).astype(np.uint16)
    ref = [np.asarray(x, float) for x in pa.demosaicing(raw, pa.COLOR_PolarMono)]
    ours = analyzers_bilinear(raw, IMX250MZR_LAYOUT)
    inner = (slice(2, -2), slice(2, -2))  # OpenCV's border rule differs; interiors must agree
    for mine, theirs in zip(ours, ref):
        # OpenCV rounds its interpolated uint16 values; ours are exact.
        np.testing.assert_allclose(mine[inner], theirs[inner], atol=0.5 + 1e-3)
    # Stokes: polanalyser's pseudo-inverse of the four polarizer Mueller rows vs ours.
    s_ref = pa.calcStokes(ref, np.deg2rad([0, 45, 90, 135]))
    from physics.stokes import stokes_from_analyzers

    s_ours = np.asarray(stokes_from_analyzers(*ours))
    np.testing.assert_allclose(s_ours[inner], s_ref[inner], atol=1.0 + 1e-3)
    # AoLP: polanalyser's is in [0, 180°); ours in (−90°, 90°]; same angle modulo 180°.
    strong = np.asarray(dolp(s_ref))[inner] > 0.3
    d = circ_diff(np.asarray(aop_deg(s_ours))[inner], np.degrees(pa.cvtStokesToAoLP(s_ref))[inner])
    assert strong.sum() > 100 and np.abs(d[strong]).max() < 0.5


@pytest.mark.parametrize("demosaic, tol_deg", [("bilinear", 0.02), ("superpixel", 0.1)])
def test_ingested_frame_matches_the_polanalyser_pipeline(tmp_path, demosaic, tol_deg):
    """Whole path (PNG on disk → 64x64 Stokes) vs polanalyser demosaic + Stokes, same downsampling."""
    pa = pytest.importorskip("polanalyser", reason="polanalyser (and its OpenCV) not installed")
    h, w = CAL.height, CAL.width
    yy, xx = np.mgrid[0:h, 0:w]
    # A smooth field: AoP turning with position, DoLP 0.5, S0 with a gradient.
    a = np.radians(0.7 * (xx - CAL.cx) + 0.4 * (yy - CAL.cy))
    s0 = 0.6 + 0.3 * xx / w
    S = np.stack([s0, 0.5 * s0 * np.cos(2 * a), 0.5 * s0 * np.sin(2 * a)], -1)
    S[np.hypot(xx - CAL.cx, yy - CAL.cy) > CAL.radius_px + 12] = 0.0  # dark border beyond the crop
    raw = to_counts(mosaic_from_stokes(S), dark=0.0)
    save(tmp_path / "f.png", raw)
    res = ingest_frame(RawFrame("f.png", (tmp_path / "f.png",)), IngestOptions(size=16, demosaic=demosaic), CAL)
    ref = [np.asarray(x, float) for x in pa.demosaicing(raw, pa.COLOR_PolarMono)]
    s_ref = pa.calcStokes(ref, np.deg2rad([0, 45, 90, 135])) / 4095.0
    s_ref, _ = downsample_stokes(s_ref, CAL.cx, CAL.cy, CAL.radius_px, 16)
    m = res.mask
    d = circ_diff(np.asarray(aop_deg(res.stokes))[m], np.asarray(aop_deg(s_ref))[m])
    assert m.sum() > 150
    assert np.abs(d).max() < tol_deg, np.abs(d).max()
    np.testing.assert_allclose(res.stokes[..., 0][m], s_ref[..., 0][m], rtol=2e-3)


# ---------------------------------------------------------------------------
# the polarizer sign test (docs/design.md convention)


def polarizer_mosaic(theta_deg, h=128, w=160, layout=IMX250MZR_LAYOUT, unpolarized=0.2):
    """A linear polarizer at θ seen by the sensor, built from image-plane vectors.

    Directions are vectors (dcol, drow) on the displayed image, row 0 at the top.
    The polarizer's transmission axis at θ counter-clockwise from +x (right)
    toward +y (up = −row) is e = (cos θ, −sin θ). The sensor's analyzer
    labelled a° is assumed to have its axis at a° counter-clockwise as
    displayed (camera.ingest docstring): u = (cos a, −sin a). Malus' law:
    I = I_pol·(e·u)² + I_unpol/2 (Hecht, Optics, 5th ed., §8.2).
    The sheet fills the view (no edge inside the image circle).
    """
    t = np.radians(theta_deg)
    e = np.array([np.cos(t), -np.sin(t)])
    raw = np.zeros((h, w))
    for r in range(2):
        for c in range(2):
            a = np.radians(layout[r][c])
            u = np.array([np.cos(a), -np.sin(a)])
            raw[r::2, c::2] = 0.7 * (e @ u) ** 2 + unpolarized / 2
    return raw


@pytest.mark.parametrize("theta", [-60.0, -30.0, 0.0, 20.0, 45.0, 75.0, 90.0])
def test_polarizer_at_known_angle_gives_that_aop(tmp_path, theta):
    raw = to_counts(polarizer_mosaic(theta))
    save(tmp_path / "pol.png", raw)
    res = ingest_frame(RawFrame("pol.png", (tmp_path / "pol.png",)), IngestOptions(size=16, dark=40.0), CAL)
    aop = np.asarray(aop_deg(res.stokes))[res.mask]
    assert np.abs(circ_diff(aop, theta)).max() < 0.05
    # DoLP of 0.7 polarized over 0.7 + 0.2 total (the polarized part passes one axis fully).
    np.testing.assert_allclose(np.asarray(dolp(res.stokes))[res.mask], 0.7 / 0.9, atol=2e-3)


def test_polarizer_up_right_is_positive_aop_and_brightest_at_45(tmp_path):
    # Axis from lower-left to upper-right as displayed ("/"): +45° counter-clockwise.
    raw = polarizer_mosaic(45.0)
    (i0, i45, i90, i135) = (raw[1::2, 1::2], raw[0::2, 1::2], raw[0::2, 0::2], raw[1::2, 0::2])
    assert i45.max() > max(i0.max(), i90.max()) > i135.max()
    save(tmp_path / "p.png", to_counts(raw))
    res = ingest_frame(RawFrame("p.png", (tmp_path / "p.png",)), IngestOptions(size=16), CAL)
    assert np.median(np.asarray(aop_deg(res.stokes))[res.mask]) == pytest.approx(45.0, abs=0.05)


@pytest.mark.parametrize("flip", ["vertical", "horizontal", "both"])
def test_flipped_readout_is_undone(tmp_path, flip):
    theta = 30.0
    sensor = to_counts(polarizer_mosaic(theta))
    stored = {"vertical": sensor[::-1], "horizontal": sensor[:, ::-1], "both": sensor[::-1, ::-1]}[flip]
    save(tmp_path / "p.png", np.ascontiguousarray(stored))
    # The calibration describes the file as stored: mirror the centre too.
    h, w = sensor.shape
    cal = FisheyeCalibration(cx=(w - 1 - CAL.cx) if flip != "vertical" else CAL.cx,
                             cy=(h - 1 - CAL.cy) if flip != "horizontal" else CAL.cy,
                             radius_px=CAL.radius_px, width=w, height=h)
    f = RawFrame("p.png", (tmp_path / "p.png",))
    good = ingest_frame(f, IngestOptions(size=16, flip=flip), cal)
    assert np.abs(circ_diff(np.asarray(aop_deg(good.stokes))[good.mask], theta)).max() < 0.05
    # Its circle, reported in stored-file coordinates, is the calibration's.
    np.testing.assert_allclose(good.circle_raw, (cal.cx, cal.cy, cal.radius_px), atol=1e-9)
    if flip != "both":  # a 180° rotation keeps angles; a mirror without the flag does not
        bad = ingest_frame(f, IngestOptions(size=16), cal)
        assert np.abs(circ_diff(np.asarray(aop_deg(bad.stokes))[bad.mask], theta)).min() > 10.0


# ---------------------------------------------------------------------------
# downsampling, saturation, bit depth, dark and gain


def test_box_integrals_equal_the_closed_form_overlap_weights():
    # Bin k ∩ pixel i overlap length: max(0, min(i+½, e_{k+1}) − max(i−½, e_k)) (exact area weights).
    rng = np.random.default_rng(2)
    for n_in, start, width, n_out in [(50, 3.3, 5.7, 7), (50, -4.2, 8.1, 7), (20, 0.1, 0.3, 40), (30, -0.5, 7.5, 4)]:
        lo = np.arange(n_in)[:, None] - 0.5
        edges = start + width * np.arange(n_out + 1)
        W = np.clip(np.minimum(lo + 1, edges[None, 1:]) - np.maximum(lo, edges[None, :-1]), 0, None)
        x = rng.random((3, n_in))
        np.testing.assert_allclose(box_integrals(x, start, width, n_out, axis=1), x @ W, atol=1e-12)
        np.testing.assert_allclose(box_integrals(x.T, start, width, n_out, axis=0), (x @ W).T, atol=1e-12)


def test_resampling_averages_stokes_not_aop():
    # Two halves of a bin at AoP 0° and 60°, equal S0 and DoLP 1: the Stokes mean has
    # AoP 30° and DoLP cos 60° = 0.5 (vector sum of the two (cos 2θ, sin 2θ)).
    S = np.zeros((2, 4, 3))
    S[:, :2] = [1.0, 1.0, 0.0]
    S[:, 2:] = [1.0, np.cos(np.radians(120)), np.sin(np.radians(120))]
    out, cov = downsample_stokes(S, 1.5, 0.5, 2.0, 1)  # one bin over the 4x4 square around the centre
    assert np.asarray(aop_deg(out))[0, 0] == pytest.approx(30.0)
    assert np.asarray(dolp(out))[0, 0] == pytest.approx(0.5)
    assert cov[0, 0] == pytest.approx(0.5)  # half the 4x4 square lies off the 2-row image


def test_saturated_pixels_are_flagged_and_not_averaged_in(tmp_path):
    S = disc_stokes(CAL.height, CAL.width, CAL.cx, CAL.cy, CAL.radius_px + 10, aop=20.0, dolp_=0.3)
    raw = mosaic_from_stokes(S) * 3000 + 40
    # A glint covering whole 2x2 super-pixels, 3x brighter: the brighter analyzers clip at 4095.
    ys, xs = np.mgrid[0:CAL.height // 2, 0:CAL.width // 2]
    blob = np.kron(np.hypot(xs - 35, ys - 30) < 4.5, np.ones((2, 2), bool))
    raw[blob] *= 3.0
    raw = np.clip(np.round(raw), 0, 4095).astype(np.uint16)
    assert (raw[blob] == 4095).mean() > 0.4
    save(tmp_path / "s.png", raw)
    f = RawFrame("s.png", (tmp_path / "s.png",))
    res = ingest_frame(f, IngestOptions(size=16, dark=40.0), CAL)
    good = res.mask
    assert (~good).sum() > 0 and res.saturated_fraction > 0
    # Pixels left in the mask, partly covered by the glint or not, keep the true AoP.
    assert np.abs(circ_diff(np.asarray(aop_deg(res.stokes))[good], 20.0)).max() < 0.05
    # The same frame without masking averages clipped analyzers in: DoLP goes wrong there.
    res2 = ingest_frame(f, IngestOptions(size=16, dark=40.0, mask_saturated=False), CAL)
    assert res2.mask.sum() > good.sum()
    assert np.abs(np.asarray(dolp(res2.stokes))[res2.mask & ~good] - 0.3).max() > 0.05


@pytest.mark.parametrize("bits, shift", [(8, 0), (12, 0), (12, 4), (16, 0)])
def test_bit_depths_give_the_same_stokes(tmp_path, bits, shift):
    S = disc_stokes(CAL.height, CAL.width, CAL.cx, CAL.cy, CAL.radius_px + 10, aop=-35.0, dolp_=0.5, s0=0.8)
    S *= (1.0 + 0.05 * np.arange(CAL.width) / CAL.width)[None, :, None]  # varied values
    top = (1 << bits) - 1
    raw = np.round(mosaic_from_stokes(S) * 0.9 * top).astype(np.uint8 if bits == 8 else np.uint16)
    raw = raw << shift if shift else raw
    save(tmp_path / "b.tif", raw)
    assert sensor_bit_depth(read_image(tmp_path / "b.tif")) == (bits, shift)
    res = ingest_frame(RawFrame("b.tif", (tmp_path / "b.tif",)), IngestOptions(size=16), CAL)
    m = res.mask
    assert np.abs(circ_diff(np.asarray(aop_deg(res.stokes))[m], -35.0)).max() < (0.5 if bits == 8 else 0.02)
    # S0 in units of full scale (0.9 of the drawn S0) whatever the bit depth.
    ref, _ = downsample_stokes(0.9 * S, CAL.cx, CAL.cy, CAL.radius_px, 16)
    np.testing.assert_allclose(res.stokes[..., 0][m], ref[..., 0][m], rtol=1e-2 if bits == 8 else 1e-3)


def test_wrong_bit_depth_is_refused_naming_the_file(tmp_path):
    a16 = np.full((8, 8), 40000, np.uint16)
    with pytest.raises(ValueError, match="x.tif: values up to 40001 exceed 12 bit"):
        sensor_bit_depth(a16 + 1, 12, "x.tif")
    with pytest.raises(ValueError, match="y.png: 8-bit image but --bit-depth 16"):
        sensor_bit_depth(np.zeros((4, 4), np.uint8), 16, "y.png")
    with pytest.raises(ValueError, match="z.tif: unsupported pixel type float32"):
        sensor_bit_depth(np.zeros((4, 4), np.float32), None, "z.tif")


def test_dark_frame_and_gain_are_applied(tmp_path):
    rng = np.random.default_rng(3)
    S = disc_stokes(CAL.height, CAL.width, CAL.cx, CAL.cy, CAL.radius_px + 10, aop=50.0, dolp_=0.4)
    mos = mosaic_from_stokes(S)
    dark = rng.integers(30, 90, mos.shape)  # fixed-pattern dark level [DN]
    gain = {0: 1.1, 45: 0.9, 90: 1.05, 135: 0.95}  # per-analyzer responsivity
    resp = np.empty(mos.shape)
    for r in range(2):
        for c in range(2):
            resp[r::2, c::2] = gain[IMX250MZR_LAYOUT[r][c]]
    raw = np.round(mos * resp * 3000 + dark).astype(np.uint16)
    save(tmp_path / "f.tif", raw)
    save(tmp_path / "dark.tif", dark.astype(np.uint16))
    f = RawFrame("f.tif", (tmp_path / "f.tif",))
    inv = tuple(1.0 / gain[a] for a in (0, 45, 90, 135))
    res = ingest_frame(f, IngestOptions(size=16, dark=str(tmp_path / "dark.tif"), gain=inv), CAL)
    assert np.abs(circ_diff(np.asarray(aop_deg(res.stokes))[res.mask], 50.0)).max() < 0.02
    np.testing.assert_allclose(np.asarray(dolp(res.stokes))[res.mask], 0.4, atol=1e-3)
    plain = ingest_frame(f, IngestOptions(size=16), CAL)
    assert np.abs(circ_diff(np.asarray(aop_deg(plain.stokes))[plain.mask], 50.0)).max() > 1.0


def test_four_file_and_four_channel_stacks_equal_the_mosaic(tmp_path):
    S = disc_stokes(CAL.height, CAL.width, CAL.cx, CAL.cy, CAL.radius_px + 10, aop=10.0)
    raw = to_counts(mosaic_from_stokes(S))
    save(tmp_path / "m.png", raw)
    mosaic = ingest_frame(RawFrame("m.png", (tmp_path / "m.png",)), IngestOptions(size=16), CAL)
    i0, i45, i90, i135 = split_mosaic(raw)
    stack_dir = tmp_path / "stack"
    stack_dir.mkdir()
    for a, img in zip((0, 45, 90, 135), (i0, i45, i90, i135)):
        save(stack_dir / f"scene_{a}.png", np.ascontiguousarray(img))
    frames = find_raw_frames(stack_dir)
    assert [f.key for f in frames] == ["scene"] and len(frames[0].paths) == 4
    # Stacks live on the super-pixel grid: raw x = 2·x_stack + ½.
    cal_s = FisheyeCalibration(cx=(CAL.cx - 0.5) / 2, cy=(CAL.cy - 0.5) / 2, radius_px=CAL.radius_px / 2)
    four = ingest_frame(frames[0], IngestOptions(size=16), cal_s)
    save(tmp_path / "c4.tif", np.stack([i0, i45, i90, i135], -1))
    chan = ingest_frame(RawFrame("c4.tif", (tmp_path / "c4.tif",)), IngestOptions(size=16), cal_s)
    np.testing.assert_allclose(four.stokes, chan.stokes, atol=1e-7)
    m = mosaic.mask & four.mask
    assert np.abs(circ_diff(np.asarray(aop_deg(four.stokes))[m], 10.0)).max() < 0.05
    np.testing.assert_allclose(four.stokes[..., 0][m], mosaic.stokes[..., 0][m], rtol=2e-3)


def test_incomplete_four_file_frame_is_named(tmp_path):
    for a in (0, 45, 90):
        save(tmp_path / f"shot_{a}.png", np.zeros((8, 8), np.uint16))
    with pytest.raises(ValueError, match="shot_0.png: frame 'shot' lacks the file"):
        find_raw_frames(tmp_path, "stack")


def test_odd_mosaic_is_refused_naming_the_file(tmp_path):
    save(tmp_path / "odd.png", np.zeros((9, 12), np.uint16))
    with pytest.raises(ValueError, match="odd.png: raw mosaic is 12x9"):
        ingest_frame(RawFrame("odd.png", (tmp_path / "odd.png",)), IngestOptions(size=8), CAL)
