"""Rendering frames and sequences to disk, the CLI, the sky dome and bad input."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from physics.stokes import aop_deg, dolp
from formats import read_frame, read_sequence
from render import (RenderRequest, render_frame, render_frame_to_file, render_sequence, render_stokes,
                    sun_from_time)

REPO = Path(__file__).resolve().parents[1]
FAST = dict(size=16, spp=4, max_depth=2, sky="none")


def test_frame_file_round_trip(tmp_path):
    path, attrs = render_frame_to_file(tmp_path / "f.exr", utc="2025-12-20T15:00:00Z", lat=24.66,
                                       lon=-81.45, water="coastal", heading_deg=20.0, **FAST)
    fr = read_frame(path)
    assert fr.stokes.shape == (16, 16, 4)
    # docs/design.md header attributes
    for key in ("utc", "sun_elevation_deg", "sun_azimuth_deg", "heading_deg", "lat", "lon", "water", "renderer"):
        assert key in fr.attrs
    assert fr.attrs["utc"] == "2025-12-20T15:00:00Z" and fr.attrs["water"] == "coastal"
    el, az = sun_from_time("2025-12-20T15:00:00Z", 24.66, -81.45)
    assert fr.attrs["sun_elevation_deg"] == pytest.approx(el) and fr.attrs["sun_azimuth_deg"] == pytest.approx(az)
    # Florida Keys, 10:00 local on the December solstice: sun low in the south-east (pvlib-checked elsewhere)
    assert 20.0 < el < 40.0 and 120.0 < az < 160.0
    assert "mitsuba" in fr.attrs["renderer"]
    np.testing.assert_array_equal(fr.stokes[..., 0] >= 0, True)


def test_common_random_numbers_isolate_multiple_scattering():
    # full − single with the same seed is the depth ≥ 2 part alone: never negative in S0
    base = dict(sun_elevation_deg=50.0, sun_azimuth_deg=10.0, water="clear", size=24, spp=8, sky="rayleigh")
    full = render_stokes(RenderRequest(max_depth=16, ms_filter_px=0.0, **base))
    single = render_stokes(RenderRequest(max_depth=2, **base))
    ms = full - single
    assert ms[..., 0].min() >= -1e-6 * full[..., 0].max()
    assert ms[..., 0].sum() > 0.05 * full[..., 0].sum()   # multiple scattering is not negligible
    filtered = render_stokes(RenderRequest(max_depth=16, ms_filter_px=1.5, **base))
    # the filter redistributes the multiply-scattered light; it neither adds nor removes much of it
    assert filtered[..., 0].sum() == pytest.approx(full[..., 0].sum(), rel=0.05)


def test_rayleigh_sky_dome_polarization():
    # Seen from the ground at the zenith, a Rayleigh sky with the sun at elevation e is polarized
    # ⊥ the sun's vertical: DoLP = δ sin²γ/(1 + cos²γ), γ = 90° − e (Coulson 1988).
    from render.mitsuba_setup import setup_mitsuba

    setup_mitsuba()
    import mitsuba as mi

    from render.plugins.image_stokes import stokes_from_film

    el, az, delta = 40.0, 30.0, 0.75
    s = [math.cos(math.radians(el)) * math.sin(math.radians(az)),
         math.cos(math.radians(el)) * math.cos(math.radians(az)), math.sin(math.radians(el))]
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "image_stokes", "inner": {"type": "volpath", "max_depth": 2}},
        "camera": {"type": "fisheye", "fov": 10.0, "heading": 0.0,
                   "film": {"type": "hdrfilm", "width": 9, "height": 9, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "sky": {"type": "rayleigh_sky", "radiance": 2.0, "sun_x": s[0], "sun_y": s[1], "sun_z": s[2],
                "dolp_max": delta}})
    c = stokes_from_film(mi.render(scene))[4, 4]
    g = math.radians(90.0 - el)
    assert float(dolp(c)) == pytest.approx(delta * math.sin(g) ** 2 / (1 + math.cos(g) ** 2), abs=2e-3)
    # E ⊥ the vertical plane through the sun (azimuth 30°): along azimuth 120°, shown at φ = 90° + 120°
    assert float((aop_deg(c) - (90.0 + 120.0) + 90.0) % 180.0 - 90.0) == pytest.approx(0.0, abs=0.5)
    assert c[0] == pytest.approx(2.0, rel=1e-4)


def test_sequence_renders_resumes_and_validates(tmp_path):
    folder = tmp_path / "seq"
    calls = []
    path = render_sequence(folder, lat=41.112, lon=20.8, day="2025-07-26", n_frames=3, water="clear",
                           progress=lambda i, n, skipped: calls.append(skipped), **FAST)
    assert calls == [False, False, False]
    seq = read_sequence(folder)
    assert len(seq) == 3 and seq.truth == {"lat": 41.112, "lon": 20.8}
    assert seq.camera.width == 16 and seq.camera.fov_deg == 185.0
    first = seq.frame(0)
    assert 0.0 < first.attrs["sun_elevation_deg"] < 5.0   # the first frame is just after sunrise
    assert seq.frame(1).attrs["sun_elevation_deg"] > 60.0  # Ohrid, late July, near noon
    # resume: a lost frame and a lost sequence.json are redone, the rest kept
    (folder / seq.files[1]).unlink()
    path.unlink()
    calls.clear()
    render_sequence(folder, lat=41.112, lon=20.8, day="2025-07-26", n_frames=3, water="clear",
                    progress=lambda i, n, skipped: calls.append(skipped), **FAST)
    assert calls == [True, False, True]
    assert len(read_sequence(folder)) == 3


def test_a_tilted_surface_sequence_starts_once_the_sun_clears_it(tmp_path):
    # A sun lower than the tilt is behind the surface (physics.refracted_sun refuses it): the
    # day's frames start at tilt + 1°, as the evaluation's do (polargeo.eval_sequences.spec_times).
    render_sequence(tmp_path / "s", lat=41.112, lon=20.8, day="2025-07-26", n_frames=3, water="clear",
                    surface_tilt_deg=3.0, surface_tilt_azimuth_deg=60.0, **FAST)
    seq = read_sequence(tmp_path / "s")
    first, last = seq.frame(0).attrs["sun_elevation_deg"], seq.frame(2).attrs["sun_elevation_deg"]
    assert 4.0 <= first < 5.0 and 4.0 <= last < 5.0


def test_polar_night_has_nothing_to_render(tmp_path):
    with pytest.raises(ValueError, match="below"):
        render_sequence(tmp_path / "s", lat=80.0, lon=0.0, day="2025-12-21", n_frames=3, **FAST)


@pytest.mark.parametrize("kwargs,match", [
    (dict(sun_elevation_deg=0.0), "below the horizon"),
    (dict(sun_elevation_deg=-10.0), "below the horizon"),
    (dict(sun_elevation_deg=30.0, water="muddy"), "unknown water type 'muddy'"),
    (dict(sun_elevation_deg=30.0, sky="cloudy"), "unknown sky"),
    (dict(sun_elevation_deg=30.0, spp=0), "spp"),
    (dict(sun_elevation_deg=30.0, utc="2025-12-20T15:00:00Z", lat=1.0, lon=2.0), "not both"),
    (dict(utc="2025-12-20T15:00:00", lat=1.0, lon=2.0), "zone|timezone|Z"),
    (dict(utc="2025-12-20T03:00:00Z", lat=24.66, lon=-81.45), "below the horizon"),
    (dict(utc="2025-12-20T15:00:00Z", lat=24.66), "utc, lat and lon"),
])
def test_bad_input_is_a_clear_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        render_frame(**{**FAST, **kwargs})


def test_unwritable_output_is_an_os_error(tmp_path):
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(OSError, match="does not exist"):
        render_frame_to_file(tmp_path / "missing" / "f.exr", sun_elevation_deg=30.0, **FAST)
    with pytest.raises(OSError, match="does not exist"):
        render_frame_to_file(tmp_path / "a_file" / "f.exr", sun_elevation_deg=30.0, **FAST)
    with pytest.raises(OSError, match="is a folder"):
        render_frame_to_file(tmp_path, sun_elevation_deg=30.0, **FAST)


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "polargeo.cli", *args], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=300)


def test_cli_renders_a_frame_and_a_sequence(tmp_path):
    from polargeo.cli import main

    out = tmp_path / "frame.exr"
    with pytest.raises(SystemExit) as ex:
        main(["render", "--elevation", "35", "--heading", "20", "--water", "turbid", "--size", "16",
              "--spp", "4", "--max-depth", "2", "--sky", "none", "--out", str(out),
              "--preview", str(tmp_path / "p.png"), "--json"])
    assert ex.value.code == 0
    fr = read_frame(out)
    assert fr.attrs["sun_elevation_deg"] == 35.0 and fr.attrs["heading_deg"] == 20.0
    assert fr.attrs["water"] == "turbid"
    assert (tmp_path / "p.png").stat().st_size > 1000
    with pytest.raises(SystemExit) as ex:
        main(["render", "--sequence", "--site", "florida_keys", "--frames", "3", "--size", "16", "--spp", "2",
              "--max-depth", "2", "--out", str(tmp_path / "seq"), "--json"])
    assert ex.value.code == 0
    seq = read_sequence(tmp_path / "seq")
    assert seq.truth == {"lat": 24.66, "lon": -81.45} and len(seq) == 3
    assert str(seq.utc[0]).startswith("2025-12-20")


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from polargeo.cli import main

    for args in (["--elevation", "-5"], ["--elevation", "30", "--water", "muddy"],
                 ["--elevation", "30", "--out", str(tmp_path / "no" / "f.exr")], []):
        argv = ["render", *args] if "--out" in args else ["render", *args, "--out", str(tmp_path / "f.exr")]
        with pytest.raises(SystemExit) as ex:
            main(argv)
        assert ex.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("polargeo: error:") and "\n" not in err


def test_missing_llvm_says_how_to_fix_it(tmp_path):
    # A run with no usable libLLVM: one line on stderr with the fix, exit 2, no traceback.
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(tmp_path / "libLLVM-missing.so"), POLARGEO_DEBUG="")
    env.pop("POLARGEO_MITSUBA_VARIANT", None)
    r = _cli("render", "--elevation", "30", "--size", "16", "--spp", "1", "--out", str(tmp_path / "f.exr"), env=env)
    assert r.returncode == 2, r.stderr
    assert "apt-get install libllvm19" in r.stderr and "DRJIT_LIBLLVM_PATH" in r.stderr
    assert "Traceback" not in r.stderr


def test_resume_keeps_only_frames_rendered_for_the_same_request(tmp_path):
    # Review finding: resume used to keep any readable frame, so a rerun with another water
    # (or site, size, spp) silently mixed old frames into the new sequence.
    from formats import read_frame, read_sequence
    from render import render_sequence

    kw = dict(lat=41.1, lon=20.8, day="2025-07-26", n_frames=3, size=16, spp=4)
    render_sequence(tmp_path / "s", water="clear", **kw)
    first = read_frame(tmp_path / "s" / "frames" / "0000.exr")
    seen = []
    render_sequence(tmp_path / "s", water="clear", progress=lambda i, n, skipped: seen.append(skipped), **kw)
    assert seen == [True, True, True]                      # same request: all reused
    seen.clear()
    render_sequence(tmp_path / "s", water="turbid", progress=lambda i, n, skipped: seen.append(skipped), **kw)
    assert seen == [False, False, False]                   # another water: all re-rendered
    again = read_frame(tmp_path / "s" / "frames" / "0000.exr")
    assert first.attrs["water"] == "clear" and again.attrs["water"] == "turbid"
    assert len(read_sequence(tmp_path / "s")) == 3


def test_a_rerender_stopped_midway_leaves_no_sequence_json(tmp_path):
    """A re-render with other settings into a finished folder, stopped after its first new frame, must
    not leave the old sequence.json: it would list a mix of new and old frames (with the old times)
    as a complete sequence. Seen by a review that killed a March folder re-rendered as June."""
    import pytest

    from formats import read_sequence
    from render import render_sequence

    kw = dict(lat=41.1, lon=20.8, n_frames=3, size=16, spp=2, water="clear")
    render_sequence(tmp_path / "s", day="2025-03-20", **kw)
    assert len(read_sequence(tmp_path / "s")) == 3

    def stop_after_first(i, n, skipped):
        if i == 0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_sequence(tmp_path / "s", day="2025-06-21", progress=stop_after_first, **kw)
    assert not (tmp_path / "s" / "sequence.json").exists()
    with pytest.raises((OSError, ValueError)):
        read_sequence(tmp_path / "s")
    render_sequence(tmp_path / "s", day="2025-06-21", **kw)               # the rerun completes it
    assert str(read_sequence(tmp_path / "s").utc[0]).startswith("2025-06")


def test_write_sequence_stopped_midway_leaves_no_sequence_json(tmp_path, monkeypatch):
    import pytest

    import formats.sequence as fs
    from formats import write_sequence
    from physics.fisheye import FisheyeCamera

    cam = FisheyeCamera.square(8)
    s = np.zeros((3, 8, 8, 4), np.float32)
    s[..., 0] = 1.0
    utc = ["2025-03-20T10:00:00Z", "2025-03-20T11:00:00Z", "2025-03-20T12:00:00Z"]
    write_sequence(tmp_path / "s", s, utc, cam)
    real, calls = fs.write_frame, []

    def fail_second(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return real(*a, **k)

    monkeypatch.setattr(fs, "write_frame", fail_second)
    with pytest.raises(OSError):
        write_sequence(tmp_path / "s", s, [u.replace("03-20", "06-21") for u in utc], cam)
    assert not (tmp_path / "s" / fs.SEQUENCE_FILE).exists()
