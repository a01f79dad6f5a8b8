"""Raw polarization mosaics → Stokes frames → sequence folders (camera/).

No real camera data ships: every mosaic here is synthesised from a known
polarization field (Malus' law per pixel analyzer) or from the analytic
single-scattering model, then sent through the same path a real frame takes.
"""

import json
import os

import numpy as np
import pytest

from physics.fisheye import FisheyeCamera
from physics.stokes import IMX250MZR_LAYOUT, analyzers_from_stokes, aop_deg, dolp
from formats import read_frame, read_sequence
from camera import FisheyeCalibration
from camera import (IngestOptions, RawFrame, analyzers_bilinear, box_integrals, downsample_stokes,
                    find_raw_frames, frame_timestamps, ingest, ingest_frame, parse_utc_offset, read_image,
                    sensor_bit_depth, timestamp_from_name, timestamps_from_csv)
from physics.stokes import split_mosaic


# ---------------------------------------------------------------------------
# synthetic sensors


def mosaic_from_stokes(S, layout=IMX250MZR_LAYOUT):
    """Raw mosaic in which pixel (r, c) reads its own analyzer of the Stokes image S [H, W, ≥3]."""
    chans = dict(zip((0, 45, 90, 135), (np.asarray(x, dtype=np.float64) for x in analyzers_from_stokes(S))))
    out = np.empty(S.shape[:2])
    for r in range(2):
        for c in range(2):
            out[r::2, c::2] = chans[layout[r][c]][r::2, c::2]
    return out


def disc_stokes(h, w, cx, cy, radius, aop, dolp_=0.4, s0=1.0):
    """A uniformly polarized disc (AoP ``aop`` [°]) on a black border, [H, W, 3]."""
    yy, xx = np.mgrid[0:h, 0:w]
    inside = np.hypot(xx - cx, yy - cy) <= radius
    a = np.radians(aop)
    S = np.zeros((h, w, 3))
    S[inside] = s0 * np.array([1.0, dolp_ * np.cos(2 * a), dolp_ * np.sin(2 * a)])
    return S


def to_counts(x, full_scale=3000.0, dark=40.0, bits=12, rng=None):
    """Intensity (0..1) → integer DN with a dark offset, optional Poisson noise, clipped to the bit depth."""
    dn = x * full_scale + dark
    if rng is not None:
        dn = rng.poisson(dn)
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.clip(np.round(dn), 0, (1 << bits) - 1).astype(dtype)


def save(path, a):
    if str(path).endswith((".tif", ".tiff")):
        import tifffile

        tifffile.imwrite(path, a)
    else:
        from PIL import Image

        Image.fromarray(a).save(path)
    return path


def interior(size, ring=1.5):
    """Output pixels whose centre is more than ``ring`` px inside the image circle (radius size/2)."""
    c = (size - 1) / 2
    yy, xx = np.mgrid[0:size, 0:size]
    return np.hypot(xx - c, yy - c) <= size / 2 - ring


def circ_diff(a, b):
    """Difference of π-periodic angles [°], in (−90, 90]."""
    return (np.asarray(a) - np.asarray(b) + 90.0) % 180.0 - 90.0


CAL = FisheyeCalibration(cx=80.3, cy=63.6, radius_px=56.0, width=160, height=128)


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


# ---------------------------------------------------------------------------
# timestamps


def test_timestamps_from_csv_name_and_exif(tmp_path):
    from PIL import Image

    a = np.zeros((8, 8), np.uint16)
    for name in ("cam_20251220_140300.png", "cam_20251220_141300.tif"):
        save(tmp_path / name, a)
    frames = find_raw_frames(tmp_path)
    csv = tmp_path / "t.csv"
    csv.write_text("file,utc\ncam_20251220_141300.tif,2025-12-20T15:13:00+01:00\n"
                   "cam_20251220_140300.png,2025-12-20T14:03:00Z\n")
    t = timestamps_from_csv(csv, frames)
    assert [str(x) for x in t.astype("datetime64[s]")] == ["2025-12-20T14:03:00", "2025-12-20T14:13:00"]
    t2 = frame_timestamps(frames, name_pattern="%Y%m%d_%H%M%S", utc_offset="+02:00")
    assert str(t2[0].astype("datetime64[s]")) == "2025-12-20T12:03:00"
    assert str(timestamp_from_name("x_20251220T140300+0530.png", "%Y%m%dT%H%M%S%z").astype("datetime64[s]")) \
        == "2025-12-20T08:33:00"
    # EXIF DateTimeOriginal (PNG) and TIFF DateTime, local camera time + explicit offset.
    ex = Image.Exif()
    ex.get_ifd(0x8769)[36867] = "2025:12:20 09:03:00"
    Image.fromarray(a).save(tmp_path / "e.png", exif=ex.tobytes())
    import tifffile

    tifffile.imwrite(tmp_path / "e.tif", a, datetime="2025:12:20 09:13:30")
    ef = [RawFrame("e.png", (tmp_path / "e.png",)), RawFrame("e.tif", (tmp_path / "e.tif",))]
    te = frame_timestamps(ef, utc_offset="-05:00")
    assert [str(x) for x in te.astype("datetime64[s]")] == ["2025-12-20T14:03:00", "2025-12-20T14:13:30"]


def test_bad_timestamps_are_one_line_errors_naming_the_file(tmp_path):
    save(tmp_path / "a.png", np.zeros((8, 8), np.uint16))
    save(tmp_path / "b.png", np.zeros((8, 8), np.uint16))
    frames = find_raw_frames(tmp_path)
    csv = tmp_path / "t.csv"
    csv.write_text("a.png,2025-12-20T14:03:00\nb.png,2025-12-20T14:13:00Z\n")
    with pytest.raises(ValueError, match=r"line 1 \(a.png\): timestamp .* has no time zone"):
        timestamps_from_csv(csv, frames)
    csv.write_text("a.png,2025-12-20T14:03:00Z\n")
    with pytest.raises(ValueError, match="b.png: no timestamp in"):
        timestamps_from_csv(csv, frames)
    csv.write_text("a.png,2025-12-20T14:03:00Z\nb.png,2025-12-20T14:13:00Z\nc.png,2025-12-20T14:23:00Z\n")
    with pytest.raises(ValueError, match="line 3: 'c.png' is not one of the raw frames"):
        timestamps_from_csv(csv, frames)
    with pytest.raises(ValueError, match="a.png: no EXIF/TIFF DateTime"):
        frame_timestamps(frames, utc_offset="Z")
    with pytest.raises(ValueError, match="a.png: file name does not match"):
        frame_timestamps(frames, name_pattern="%Y%m%d")
    with pytest.raises(ValueError, match="has no zone; pass --utc-offset"):
        timestamp_from_name("x_20251220_140300.png", "%Y%m%d_%H%M%S")
    with pytest.raises(ValueError, match="no timestamps"):
        frame_timestamps(frames)
    with pytest.raises(ValueError, match="not understood"):
        parse_utc_offset("CET")
    assert parse_utc_offset("-0530").utcoffset(None).total_seconds() == -5.5 * 3600


# ---------------------------------------------------------------------------
# whole folders


def _write_day(folder, n=3, theta0=10.0, cal=CAL):
    folder.mkdir()
    lines = ["file,utc"]
    for i in range(n):
        S = disc_stokes(cal.height, cal.width, cal.cx, cal.cy, cal.radius_px, aop=theta0 + 10 * i)
        save(folder / f"f{i}.png", to_counts(mosaic_from_stokes(S)))
        lines.append(f"f{i}.png,2025-12-20T{10 + 2 * (n - i)}:00:00+01:00")  # listed out of order
    (folder / "times.csv").write_text("\n".join(lines) + "\n")


def test_ingest_writes_a_sequence_that_read_sequence_accepts(tmp_path):
    _write_day(tmp_path / "raw")
    out = tmp_path / "seq"
    rep = ingest(tmp_path / "raw", out, timestamps_csv=tmp_path / "raw" / "times.csv",
                 options=IngestOptions(size=32), save_calibration=tmp_path / "cal.toml")
    seq = read_sequence(out)
    assert len(seq) == 3 and seq.camera == FisheyeCamera.square(32)
    # Sorted by time: the last file was taken first.
    assert [str(t.astype("datetime64[s]")) for t in seq.utc] == \
        ["2025-12-20T11:00:00", "2025-12-20T13:00:00", "2025-12-20T15:00:00"]
    stokes, masks = seq.load()
    # The drawn disc ends at the circle: the rim pixels straddle that sharp edge, where the
    # super-pixel's four analyzers see different parts of it. Compare inside the rim.
    for k, theta in enumerate([30.0, 20.0, 10.0]):
        m = masks[k] & interior(32)
        assert np.abs(circ_diff(np.asarray(aop_deg(stokes[k]))[m], theta)).max() < 0.05
    fr = read_frame(out / seq.files[0])
    assert fr.attrs["source"] == "f2.png" and fr.mask is not None
    meta = json.loads((out / "sequence.json").read_text())
    assert meta["ingest"]["circle"]["source"] == "estimated"
    # The estimated circle of the drawn disc (centre 80.3, 63.6, radius 56 raw px).
    np.testing.assert_allclose(rep.circle_raw, (80.3, 63.6, 56.0), atol=0.3)
    from camera import read_calibration

    assert read_calibration(tmp_path / "cal.toml").radius_px == pytest.approx(rep.circle_raw[2])
    assert sorted(os.listdir(tmp_path)) == ["cal.toml", "raw", "seq"]  # no temporaries left


def test_failed_ingest_leaves_nothing_behind(tmp_path):
    _write_day(tmp_path / "raw")
    save(tmp_path / "raw" / "f1.png", np.zeros((CAL.height, CAL.width), np.uint16))  # no circle in it
    out = tmp_path / "deeper" / "seq"
    with pytest.raises(ValueError, match="f1.png: no visible fisheye image circle"):
        ingest(tmp_path / "raw", out, timestamps_csv=tmp_path / "raw" / "times.csv",
               options=IngestOptions(size=32))
    assert sorted(os.listdir(tmp_path)) == ["raw"]
    # An existing non-empty folder is refused up front, and kept.
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("x")
    with pytest.raises(OSError, match="busy: folder exists and is not empty"):
        ingest(tmp_path / "raw", tmp_path / "busy", timestamps_csv=tmp_path / "raw" / "times.csv")
    assert os.listdir(tmp_path / "busy") == ["keep.txt"]


def test_overwrite_replaces_a_sequence_whole(tmp_path):
    _write_day(tmp_path / "raw", n=2)
    kw = dict(timestamps_csv=tmp_path / "raw" / "times.csv", options=IngestOptions(size=16))
    ingest(tmp_path / "raw", tmp_path / "seq", **kw)
    ingest(tmp_path / "raw", tmp_path / "seq", overwrite=True, **kw)
    assert len(read_sequence(tmp_path / "seq")) == 2
    assert sorted(os.listdir(tmp_path)) == ["raw", "seq"]


def test_a_frame_whose_circle_moved_is_named(tmp_path):
    _write_day(tmp_path / "raw", n=3)
    moved = FisheyeCalibration(cx=CAL.cx + 3, cy=CAL.cy, radius_px=CAL.radius_px, width=CAL.width,
                               height=CAL.height)
    S = disc_stokes(CAL.height, CAL.width, moved.cx, moved.cy, moved.radius_px, aop=0.0)
    save(tmp_path / "raw" / "f1.png", to_counts(mosaic_from_stokes(S)))
    with pytest.raises(ValueError, match="f1.png: its image circle .* differs from the other frames"):
        ingest(tmp_path / "raw", tmp_path / "seq", timestamps_csv=tmp_path / "raw" / "times.csv",
               options=IngestOptions(size=16))
    assert sorted(os.listdir(tmp_path)) == ["raw"]


# ---------------------------------------------------------------------------
# round trip through the analytic model at a sensor-like resolution

# A 512x512 mosaic stands in for the 2448x2048 sensor (same pipeline, 20x fewer
# pixels so the test stays fast): the lens circle sits off-centre inside it.
SENSOR = FisheyeCamera(height=512, width=512, cx=257.3, cy=252.8, radius_px=231.5)


def sensor_frame(sun_elevation_deg, sun_heading_deg, rng, electrons_max=9000.0):
    """A raw 12-bit mosaic of the analytic model: Poisson shot noise, dark level, read noise.

    Photon budget of the IMX250MZR (Sony data sheet: ~10.5 ke⁻ full well, 12-bit ADC):
    ≈ 2.5 e⁻/DN, a 40 DN black level and 2 DN read noise.
    """
    from physics.single_scattering import single_scattering_stokes

    S = np.asarray(single_scattering_stokes(sun_elevation_deg, sun_heading_deg, SENSOR))[..., :3]
    mos = mosaic_from_stokes(S)
    electrons = rng.poisson(mos / mos.max() * electrons_max)
    dn = electrons / 2.5 + 40.0 + rng.normal(0.0, 2.0, mos.shape)
    return np.clip(np.round(dn), 0, 4095).astype(np.uint16), S


@pytest.mark.parametrize("demosaic", ["superpixel", "bilinear"])
def test_round_trip_through_a_raw_mosaic_keeps_the_aop(tmp_path, demosaic):
    rng = np.random.default_rng(7)
    raw, S = sensor_frame(35.0, 40.0, rng)
    save(tmp_path / "f.png", raw)
    # Circle estimated from the frame itself (the default path), not given.
    res = ingest_frame(RawFrame("f.png", (tmp_path / "f.png",)), IngestOptions(size=64, demosaic=demosaic,
                                                                               dark=40.0))
    np.testing.assert_allclose(res.circle_raw, (SENSOR.cx, SENSOR.cy, SENSOR.radius_px), atol=0.5)
    # The original after the same (Stokes-averaging) downsampling, with the true circle.
    ref, _ = downsample_stokes(S, SENSOR.cx, SENSOR.cy, SENSOR.radius_px, 64)
    # Rim pixels straddle the circle's sharp edge; AoP is undefined where DoLP vanishes.
    m = res.mask & interior(64) & (np.asarray(dolp(ref)) > 0.1)
    d = circ_diff(np.asarray(aop_deg(res.stokes))[m], np.asarray(aop_deg(ref))[m])
    rms = float(np.sqrt(np.mean(d ** 2)))
    # Shot noise alone: ~13 samples of ~4000 e⁻ per analyzer and pixel give σ(AoP) ≈ 0.2–0.3° at
    # DoLP 0.2–0.3 (σ(S1/S0) ≈ √(2/N_e), σ(AoP) = ½σ/DoLP). Measured: RMS 0.18°, 99th pct 0.7°.
    assert m.sum() > 2000
    assert rms < 0.35, rms
    assert np.percentile(np.abs(d), 99) < 1.5
    assert abs(float(np.mean(d))) < 0.05  # no bias (a sign or layout error would be tens of degrees)


def _cli(*args, timeout=600):
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("polargeo")
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env)


def _ingest_day(tmp_path, utc, elevations, headings, seed=11):
    """Raw PNG mosaics + times.csv for a day, ingested; and the 'original' 64x64 analytic sequence."""
    from physics.single_scattering import single_scattering_stokes
    from physics.utc import format_utc
    from formats import write_sequence

    rng = np.random.default_rng(seed)
    raw_dir = tmp_path / "raw"
    raw_dir.mkdir()
    lines = ["file,utc"]
    for i, (t, e, h) in enumerate(zip(utc, elevations, headings)):
        raw, _ = sensor_frame(e, h, rng)
        save(raw_dir / f"img{i:03d}.png", raw)
        lines.append(f"img{i:03d}.png,{format_utc(t)}")
    (raw_dir / "times.csv").write_text("\n".join(lines) + "\n")
    ingest(raw_dir, tmp_path / "ingested", timestamps_csv=raw_dir / "times.csv",
           options=IngestOptions(size=64, dark=40.0))
    cam = FisheyeCamera.square(64)
    orig = np.asarray(single_scattering_stokes(np.asarray(elevations), np.asarray(headings), cam))[..., :3]
    write_sequence(tmp_path / "original", orig, utc, cam)
    return tmp_path / "ingested", tmp_path / "original"


@pytest.mark.slow
def test_round_trip_sun_elevation_through_the_frame_fit(tmp_path):
    from inversion.frame_fit import fit_frames
    from physics.utc import parse_utc

    elev = np.array([15.0, 35.0, 55.0, 75.0])
    head = np.array([10.0, 100.0, 200.0, 300.0])
    utc = parse_utc([f"2025-12-20T{h:02d}:00:00Z" for h in (13, 14, 15, 16)])
    ingested, original = _ingest_day(tmp_path, utc, elev, head)
    got = {}
    for name, folder in (("ingested", ingested), ("original", original)):
        seq = read_sequence(folder)
        stokes, masks = seq.load()
        fit = fit_frames(stokes, seq.camera, masks)
        assert not fit.no_signal.any(), fit.reasons
        got[name] = fit.elevation_deg
    # The analytic model fitted to its own frames recovers elevation to ≤ 0.05° (tests/test_frame_fit.py);
    # through a noisy 12-bit mosaic and back (AoP RMS ≈ 0.2°, above) the fit must stay within 0.3° of the
    # truth and of the original (measured: ≤ 0.15°).
    np.testing.assert_allclose(got["original"], elev, atol=0.05)
    np.testing.assert_allclose(got["ingested"], elev, atol=0.3)
    np.testing.assert_allclose(got["ingested"], got["original"], atol=0.3)


@pytest.mark.slow
def test_ingested_day_locates_as_well_as_the_original(tmp_path):
    from physics.ephemeris import sun_position
    from physics.geodesy import geodesic_distance_km
    from physics.utc import parse_utc

    lat, lon = 24.66, -81.45  # Florida Keys (docs/design.md's example truth)
    utc = parse_utc([f"2025-12-20T{12 + i // 2:02d}:{30 * (i % 2):02d}:00Z" for i in range(16)])
    elev, az = (np.asarray(x) for x in sun_position(utc, lat, lon))
    keep = elev > 5.0
    utc, elev, az = utc[keep], elev[keep], az[keep]
    heading = 30.0  # camera heading (unknown to the estimator)
    ingested, original = _ingest_day(tmp_path, utc, elev, az - heading)
    est = {}
    for name, seq in (("ingested", ingested), ("original", original)):
        p = _cli("locate", seq, "--method", "analytic", "--json")
        assert p.returncode == 0, p.stderr
        doc = json.loads(p.stdout)
        props = doc.get("properties", doc)
        est[name] = (float(props["lat"]), float(props["lon"]))
    err = {k: float(geodesic_distance_km(v[0], v[1], lat, lon)) for k, v in est.items()}
    # Against the truth: the frame fit recovers elevation to ≤ 0.05° on the original frames and
    # ≤ 0.3° after ingest (test above); at 1° ≈ 150 km (docs/design.md) that bounds the
    # errors by ~8 km and ~45 km; with margin for the geometry of 12-odd frames: 25 km, 75 km.
    assert err["original"] < 25.0, err
    assert err["ingested"] < 75.0, err
    # And relative: the ingested day locates at most 50 km worse, the two estimates within 50 km.
    assert err["ingested"] <= err["original"] + 50.0, err
    assert float(geodesic_distance_km(*est["ingested"], *est["original"])) < 50.0, (est, err)
