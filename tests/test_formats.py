"""Frame and sequence I/O: real OpenEXR round trips and the errors users see."""

import json
import os

import numpy as np
import pytest

from formats import (TRUTH_ATTRIBUTES, InputError, atomic_path, MissingFileError, read_frame, read_input, read_json,
                     read_sequence, write_frame, write_json, write_sequence)
from physics.fisheye import FisheyeCamera


def _stokes(h=8, w=10, c=3, seed=0):
    return np.random.default_rng(seed).normal(size=(h, w, c)).astype(np.float32)


def test_frame_round_trip_is_exact_and_keeps_attributes(tmp_path):
    s = _stokes(c=4)
    mask = np.zeros(s.shape[:2], bool)
    mask[2:5, 3:7] = True
    write_frame(tmp_path / "f.exr", s, {"utc": "2025-12-20T10:03:00+01:00", "water": "clear",
                                        "sun_elevation_deg": 35.25}, mask=mask)
    fr = read_frame(tmp_path / "f.exr")
    np.testing.assert_array_equal(fr.stokes, s)  # float32 in, float32 out: bit exact
    np.testing.assert_array_equal(fr.mask, mask)
    assert fr.attrs["utc"] == "2025-12-20T09:03:00Z"  # normalised to UTC
    assert fr.attrs["water"] == "clear"
    assert fr.attrs["sun_elevation_deg"] == pytest.approx(35.25)
    assert "sun_elevation_deg" not in fr.without_truth().attrs
    assert set(TRUTH_ATTRIBUTES).isdisjoint(fr.without_truth().attrs)
    # no temporary files left beside the frame
    assert sorted(os.listdir(tmp_path)) == ["f.exr"]


def test_analyzer_channel_frames_become_stokes(tmp_path):
    import OpenEXR

    # Malus' law for a fully polarized beam at 30°: I(a) = cos²(a − 30°).
    a = np.radians([0, 45, 90, 135])
    inten = np.cos(a - np.radians(30.0)) ** 2
    ch = {n: np.full((4, 4), v, np.float32) for n, v in zip(["I0", "I45", "I90", "I135"], inten)}
    OpenEXR.File({"type": OpenEXR.scanlineimage}, ch).write(str(tmp_path / "a.exr"))
    s = read_frame(tmp_path / "a.exr").stokes
    aop = 0.5 * np.degrees(np.arctan2(s[..., 2], s[..., 1]))
    np.testing.assert_allclose(aop, 30.0, atol=1e-4)
    np.testing.assert_allclose(s[..., 0], 1.0, atol=1e-6)


def test_write_frame_rejects_bad_shapes_and_zone_less_time(tmp_path):
    with pytest.raises(ValueError, match=r"\[H, W, 3 or 4\]"):
        write_frame(tmp_path / "f.exr", np.zeros((4, 4)), {})
    with pytest.raises(ValueError, match="no time zone"):
        write_frame(tmp_path / "f.exr", _stokes(), {"utc": "2025-12-20T10:00:00"})
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_unwritable_or_missing_paths_raise_oserror_naming_the_path(tmp_path):
    with pytest.raises(OSError, match="does not exist"):
        write_frame(tmp_path / "nope" / "f.exr", _stokes(), {})
    with pytest.raises(MissingFileError, match="missing.exr: frame file not found"):
        read_frame(tmp_path / "missing.exr")
    (tmp_path / "junk.exr").write_text("not an exr")
    with pytest.raises(InputError, match="junk.exr: not a readable OpenEXR file"):
        read_frame(tmp_path / "junk.exr")


def test_sequence_round_trip(tmp_path):
    cam = FisheyeCamera.square(8)
    stokes = np.stack([_stokes(8, 8, 3, seed=i) for i in range(3)])
    utc = ["2025-12-20T14:00:00Z", "2025-12-20T14:10:00Z", "2025-12-20T14:20:00Z"]
    write_sequence(tmp_path / "seq", stokes, utc, cam, truth={"lat": 24.66, "lon": -81.45})
    meta = json.loads((tmp_path / "seq" / "sequence.json").read_text())
    assert meta["camera"]["cx"] == 3.5 and meta["camera"]["radius_px"] == 4.0
    seq = read_sequence(tmp_path / "seq")
    assert len(seq) == 3 and seq.truth == {"lat": 24.66, "lon": -81.45}
    assert seq.camera == cam
    s, masks = seq.load()
    np.testing.assert_array_equal(s, stokes)
    assert masks is None
    assert (np.diff(seq.utc.astype("int64")) == 600 * 10**9).all()


def _write_meta(folder, frames, camera=None):
    cam = camera or FisheyeCamera.square(8).to_dict()
    (folder / "sequence.json").write_text(json.dumps({"frames": frames, "camera": cam}))


def test_sequence_errors_name_the_file_and_the_problem(tmp_path):
    seq = tmp_path / "s"
    (seq / "frames").mkdir(parents=True)
    write_frame(seq / "frames/0.exr", _stokes(8, 8), {})
    write_frame(seq / "frames/1.exr", _stokes(8, 8), {})
    with pytest.raises(OSError, match="no sequence.json"):
        read_sequence(seq)
    _write_meta(seq, [{"file": "frames/0.exr", "utc": "2025-12-20T14:00:00"}])
    with pytest.raises(ValueError, match=r"frames\[0\].*no time zone"):
        read_sequence(seq)
    _write_meta(seq, [{"file": "frames/0.exr", "utc": "2025-12-20T14:10:00Z"},
                      {"file": "frames/1.exr", "utc": "2025-12-20T14:00:00Z"}])
    with pytest.raises(ValueError, match="out of order"):
        read_sequence(seq)
    _write_meta(seq, [{"file": "frames/9.exr", "utc": "2025-12-20T14:10:00Z"}])
    with pytest.raises(OSError, match="not found"):
        read_sequence(seq)
    write_frame(seq / "frames/1.exr", _stokes(6, 6), {})
    _write_meta(seq, [{"file": "frames/0.exr", "utc": "2025-12-20T14:00:00Z"},
                      {"file": "frames/1.exr", "utc": "2025-12-20T14:10:00Z"}])
    with pytest.raises(ValueError, match="different sizes"):
        read_sequence(seq).load()
    (seq / "sequence.json").write_text("{not json")
    with pytest.raises(ValueError, match="invalid JSON"):
        read_sequence(seq)


@pytest.mark.parametrize("meta, msg", [
    ([1, 2], "JSON object"),
    ({"frames": [{"file": 3, "utc": "2025-12-20T14:00:00Z"}], "camera": {}}, "as strings"),
    ({"frames": [{"file": "frames/0.exr", "utc": 123}], "camera": {}}, "as strings"),
])
def test_sequence_json_of_the_wrong_types_is_a_clear_error(tmp_path, meta, msg):
    (tmp_path / "frames").mkdir()
    write_frame(tmp_path / "frames/0.exr", _stokes(8, 8), {})
    (tmp_path / "sequence.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=msg):
        read_sequence(tmp_path)


def test_non_numeric_truth_is_rejected(tmp_path):
    cam = FisheyeCamera.square(8)
    write_sequence(tmp_path / "s", _stokes(8, 8)[None], ["2025-12-20T14:00:00Z"], cam, truth={"lat": "north"})
    with pytest.raises(ValueError, match="truth"):
        read_sequence(tmp_path / "s")


def test_input_error_is_one_line_with_file_problem_and_fix(tmp_path):
    err = InputError(tmp_path / "a.toml", "unknown key 'x'", "remove it")
    assert str(err) == f"{tmp_path / 'a.toml'}: unknown key 'x'; remove it"
    assert isinstance(err, ValueError) and "\n" not in str(err)
    assert isinstance(MissingFileError("f", "not found"), FileNotFoundError)


def test_read_helpers_fail_clearly(tmp_path):
    with pytest.raises(MissingFileError, match="nope.json: settings not found"):
        read_input(tmp_path / "nope.json", "settings")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="bin.json: not a text file"):
        read_input(tmp_path / "bin.json")
    (tmp_path / "bad.json").write_text('{"a": 1,\n}')
    with pytest.raises(InputError, match="bad.json: invalid JSON .* at line 2"):
        read_json(tmp_path / "bad.json")


def test_atomic_write_leaves_no_temporary_and_keeps_the_old_file_on_failure(tmp_path):
    path = write_json(tmp_path / "out.json", {"x": [1, 2]})
    assert json.loads(path.read_text()) == {"x": [1, 2]}
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("half written")
            raise RuntimeError("killed mid-write")
    assert json.loads(path.read_text()) == {"x": [1, 2]}
    assert list(tmp_path.iterdir()) == [path]


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def _library(path, fields, worlds, n=4):
    from formats.library import LibraryChunk, write_library

    rng = np.random.default_rng(0)
    meta = {"site_index": np.zeros(n, int), "utc_s": 1.7e9 + np.arange(n) * 600.0, "lat": np.full(n, 19.6),
            "lon": np.full(n, -156.0), "sun_elevation_deg": rng.uniform(1, 80, n),
            "sun_azimuth_deg": rng.uniform(0, 360, n), "heading_deg": rng.uniform(0, 360, n),
            "world_id": np.arange(n) % len(worlds), "clip_id": np.arange(n)}
    chunk = LibraryChunk(frames=rng.uniform(-1, 1, (n, 3, 4, 4)).astype(np.float32), meta=meta, sites=["kona"],
                         worlds=np.asarray(worlds, float), world_fields=list(fields))
    return write_library(path, chunk)


def test_merge_fills_world_fields_an_older_library_lacks(tmp_path):
    from formats.library import Library, merge_libraries

    old = _library(tmp_path / "old.h5", ["visibility_m", "g"], [[10.0, 0.9], [5.0, 0.8]])
    new = _library(tmp_path / "new.h5", ["visibility_m", "g", "cloud_cover"], [[7.0, 0.85, 0.4]])
    filled = Library(merge_libraries([old, new], tmp_path / "m.h5", fill={"cloud_cover": 0.0}))
    assert filled.world_fields == ["visibility_m", "g", "cloud_cover"]
    np.testing.assert_array_equal(filled.worlds, [[10.0, 0.9, 0.0], [5.0, 0.8, 0.0], [7.0, 0.85, 0.4]])
    assert filled.world(int(filled.meta["world_id"][5])) == {"visibility_m": 7.0, "g": 0.85, "cloud_cover": 0.4}
    bare = Library(merge_libraries([old, new], tmp_path / "n.h5"))      # no fill given: NaN, as before
    assert np.isnan(bare.worlds[:2, 2]).all() and bare.worlds[2, 2] == 0.4
