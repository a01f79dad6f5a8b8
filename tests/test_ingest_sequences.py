"""Raw camera folders → sequence folders (camera/): timestamps, whole days, round trips.

Mosaics are synthesised from a known polarization field or from the analytic
single-scattering model (tests/raw_mosaics.py), then ingested the way a real
day is; the round trips go on through the frame fit and ``polargeo locate``.
"""

import json
import os

import numpy as np
import pytest

from camera import (FisheyeCalibration, IngestOptions, RawFrame, downsample_stokes, find_raw_frames,
                    frame_timestamps, ingest, ingest_frame, parse_utc_offset, timestamp_from_name,
                    timestamps_from_csv)
from formats import read_frame, read_sequence
from physics.fisheye import FisheyeCamera
from physics.stokes import aop_deg, dolp
from raw_mosaics import CAL, circ_diff, disc_stokes, interior, mosaic_from_stokes, save, to_counts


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
