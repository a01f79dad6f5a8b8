"""Hostile inputs: every one is refused (or accepted) with one clear line, no traceback, nothing half-written.

Each case builds its input in a fresh folder, runs ``polargeo`` in-process
(through :func:`polargeo.cli.main`, the console entry point) and asserts the
exit status, exactly one line on stderr (none for a clean success), no
traceback, the expected words in the message and the state of the file
system afterwards. The frame fit is replaced by a tripwire in every
in-process case: a bad input must be refused before any fitting starts.
The kill -9 cases run the real console script in a subprocess.

The table in docs/hostile_inputs.md is generated from :data:`CASES`
(``python tests/test_hostile_inputs.py > docs/hostile_inputs.md``) and a
test checks that it lists every case with its message.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from formats import write_frame, write_sequence
from physics.fisheye import FisheyeCamera

EXE = Path(sys.executable).with_name("polargeo")
DOCS = Path(__file__).resolve().parents[1] / "docs" / "hostile_inputs.md"
N = 24                      # frame side [px] of the valid fixtures (>= the minimum usable size)
T0 = "2025-06-01T"


# ---------------------------------------------------------------- fixtures: tiny valid inputs

def stokes_frame(n=N, dolp=0.3, aop_deg=20.0):
    """A physically valid Stokes frame [n, n, 3]: a polarized disc on a dark border."""
    yy, xx = np.mgrid[0:n, 0:n]
    inside = np.hypot(xx - (n - 1) / 2, yy - (n - 1) / 2) <= n / 2
    a = np.radians(aop_deg + 0.5 * xx)
    s = np.zeros((n, n, 3), np.float32)
    s[..., 0] = inside
    s[..., 1] = inside * dolp * np.cos(2 * a)
    s[..., 2] = inside * dolp * np.sin(2 * a)
    return s


def good_sequence(folder: Path, n_frames=4, n=N, **kw) -> Path:
    """A valid sequence folder (sequence.json + frames/NNNN.exr)."""
    utc = [f"{T0}{12 + i:02d}:00:00Z" for i in range(n_frames)]
    stack = np.stack([stokes_frame(n, **kw) for _ in range(n_frames)])
    write_sequence(folder, stack, utc, FisheyeCamera(height=n, width=n, fov_deg=185.0))
    return folder


def edit_json(folder: Path, fn: Callable[[dict], None]) -> Path:
    p = folder / "sequence.json"
    meta = json.loads(p.read_text())
    fn(meta)
    p.write_text(json.dumps(meta))
    return folder


def with_frame(folder: Path, i: int, stokes: np.ndarray) -> Path:
    write_frame(folder / f"frames/{i:04d}.exr", stokes, {"utc": f"{T0}{12 + i:02d}:00:00Z"})
    return folder


def exr_without(path: Path, drop: str) -> None:
    import OpenEXR

    s = stokes_frame()
    chans = {c: np.ascontiguousarray(s[..., k]) for k, c in enumerate(("S0", "S1", "S2")) if c != drop}
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans).write(str(path))


def raw_day(folder: Path, n_frames=3, csv_text=None, bom=False) -> Path:
    """Raw 12-bit IMX250MZR mosaics of a polarized disc + a 'file,utc' CSV."""
    from PIL import Image

    from physics.stokes import IMX250MZR_LAYOUT, analyzers_from_stokes

    folder.mkdir(parents=True, exist_ok=True)
    h, w = 96, 96
    yy, xx = np.mgrid[0:h, 0:w]
    inside = np.hypot(xx - w / 2 + 0.3, yy - h / 2 + 0.6) <= 0.42 * w
    lines = ["file,utc"]
    for i in range(n_frames):
        a = np.radians(10.0 * i)
        s = np.zeros((h, w, 3))
        s[inside] = [1.0, 0.4 * np.cos(2 * a), 0.4 * np.sin(2 * a)]
        chans = dict(zip((0, 45, 90, 135), (np.asarray(x) for x in analyzers_from_stokes(s))))
        raw = np.empty((h, w))
        for r in range(2):
            for c in range(2):
                raw[r::2, c::2] = chans[IMX250MZR_LAYOUT[r][c]][r::2, c::2]
        Image.fromarray(np.round(raw * 3000 + 40).astype(np.uint16)).save(folder / f"f{i:02d}.png")
        lines.append(f"f{i:02d}.png,{T0}{10 + i // 6:02d}:{(i % 6) * 10:02d}:00Z")
    text = csv_text if csv_text is not None else "\n".join(lines) + "\n"
    (folder / "times.csv").write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return folder


def read_only(folder: Path) -> Path:
    """A folder nobody may write in: chmod 555, or /proc where the tests run as root (root ignores modes)."""
    if os.geteuid() == 0:
        return Path("/proc")
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o555)
    return folder


def untouched(name: str) -> Callable[[Path], bool]:
    """Nothing named ``name`` (nor a temporary of it) appeared in the read-only folder."""
    def check(t: Path) -> bool:
        ro = read_only(t / "ro")
        return not (ro / name).exists() and not list(ro.glob(f".{name}*")) and not list(ro.glob(".polargeo-probe-*"))
    return check


# ---------------------------------------------------------------- the cases

@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    what: str                                    # the hostile input, for the docs table
    make: Callable[[Path], list]                 # builds the input under tmp, returns argv
    code: int = 2                                # expected exit status
    says: tuple = ()                             # words the stderr line must contain (lower case)
    after: Callable[[Path], bool] | None = None  # file-system state afterwards
    warn: bool = False                           # success with exactly one warning line


def _seq(tmp, **kw):
    return good_sequence(tmp / "seq", **kw)


def _frames(tmp, meta_fn):
    return ["locate", str(edit_json(_seq(tmp), meta_fn))]


def _truncate(p: Path, keep=0.5):
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * keep)])


def _bad_frame(tmp, fn):
    seq = _seq(tmp)
    s = stokes_frame()
    fn(s)
    return ["locate", str(with_frame(seq, 1, s))]


def _no_new(tmp, name="out"):
    return lambda t: not (t / name).exists()


def _no_new_s(t):
    return not (t / "S").exists()


CASES = [
    # --- time: zones, range, order, duplicates
    Case("sun-no-zone", "sun --utc without a zone", lambda t: ["sun", "--lat", "10", "--lon", "0", "--utc",
         "2025-06-01T12:00:00"], says=("no time zone",)),
    Case("sun-garbage-utc", "sun --utc 'yesterday'", lambda t: ["sun", "--lat", "10", "--lon", "0", "--utc",
         "yesterday"], says=("unparsable timestamp",)),
    Case("sun-year-2300", "sun --utc in 2300 (past datetime64[ns], used to wrap to 1715)",
         lambda t: ["sun", "--lat", "10", "--lon", "0", "--utc", "2300-06-01T12:00:00Z", "--json"],
         says=("outside the range", "2300")),
    Case("sun-year-1600", "sun --utc in 1600", lambda t: ["sun", "--lat", "10", "--lon", "0", "--utc",
         "1600-06-01T12:00:00Z"], says=("outside the range",)),
    Case("sun-year-2150-warns", "sun --utc in 2150 (supported, not verified)",
         lambda t: ["sun", "--lat", "10", "--lon", "0", "--utc", "2150-06-01T12:00:00Z"], code=0,
         says=("warning", "1950", "2100"), warn=True),
    Case("sun-offset-converted", "sun --utc with a +14:00 offset (a valid zone)",
         lambda t: ["sun", "--lat", "0", "--lon", "0", "--utc", "2025-06-02T02:00:00+14:00"], code=0),
    Case("sun-lat-95", "sun --lat 95", lambda t: ["sun", "--lat", "95", "--lon", "0", "--utc",
         "2025-06-01T12:00:00Z"], says=("latitude",)),
    Case("sun-lat-nan", "sun --lat nan", lambda t: ["sun", "--lat", "nan", "--lon", "0", "--utc",
         "2025-06-01T12:00:00Z"], says=("latitude",)),
    Case("sun-lat-text", "sun --lat abc (wrong type: used to print a multi-line usage box)",
         lambda t: ["sun", "--lat", "abc", "--lon", "0", "--utc", "2025-06-01T12:00:00Z"], says=("--lat", "--help")),
    Case("unknown-option", "locate --bogus", lambda t: ["locate", "--bogus", "x"], says=("--bogus",)),
    Case("sun-polar-night", "sun at the pole in polar night (a valid answer, negative elevation)",
         lambda t: ["sun", "--lat", "89.9", "--lon", "0", "--utc", "2025-12-21T12:00:00Z"], code=0),
    Case("seq-utc-no-zone", "sequence.json frame utc without a zone",
         lambda t: _frames(t, lambda m: m["frames"][1].update(utc="2025-06-01T13:00:00")),
         says=("sequence.json", "frames[1]", "no time zone")),
    Case("seq-utc-2300", "sequence.json dated 2300 (used to locate ~7,000 km off, confidently)",
         lambda t: _frames(t, lambda m: [f.update(utc=f["utc"].replace("2025", "2300")) for f in m["frames"]]),
         says=("sequence.json", "outside the range")),
    Case("seq-utc-duplicate", "two frames with the same utc",
         lambda t: _frames(t, lambda m: m["frames"][2].update(utc=m["frames"][1]["utc"])),
         says=("sequence.json", "same utc", "frames[2]")),
    Case("seq-utc-out-of-order", "frames listed out of time order",
         lambda t: _frames(t, lambda m: m["frames"][2].update(utc=f"{T0}11:30:00Z")),
         says=("sequence.json", "out of order")),
    Case("seq-utc-number", "frame utc given as a number",
         lambda t: _frames(t, lambda m: m["frames"][0].update(utc=1748779200)), says=("frames[0]", "utc")),
    # --- sequence.json structure
    Case("seq-missing-folder", "locate on a folder that does not exist",
         lambda t: ["locate", str(t / "nowhere")], says=("nowhere", "not found")),
    Case("seq-json-empty", "empty sequence.json",
         lambda t: ["locate", str(_empty_json(t))], says=("sequence.json", "invalid json")),
    Case("seq-json-truncated", "truncated sequence.json",
         lambda t: ["locate", str(_truncated_json(t))], says=("sequence.json", "invalid json")),
    Case("seq-json-list", "sequence.json holding a list", lambda t: ["locate", str(_json_list(t))],
         says=("sequence.json", "object")),
    Case("seq-json-binary", "sequence.json that is binary", lambda t: ["locate", str(_json_binary(t))],
         says=("sequence.json", "text")),
    Case("seq-no-frames", "sequence.json with an empty frame list",
         lambda t: _frames(t, lambda m: m.update(frames=[])), says=("sequence.json", "frames")),
    Case("seq-path-escapes", "frame path leaving the sequence folder (../)",
         lambda t: _frames(t, lambda m: m["frames"][0].update(file="../outside.exr")),
         says=("frames[0]", "outside the sequence folder")),
    Case("seq-path-absolute", "absolute frame path", lambda t: _frames(
        t, lambda m: m["frames"][0].update(file=str((t / "seq" / "frames" / "0000.exr").resolve()))),
        says=("frames[0]", "outside the sequence folder")),
    Case("seq-frame-missing", "frame file listed but missing",
         lambda t: _frames(t, lambda m: m["frames"][3].update(file="frames/9999.exr")),
         says=("frames[3]", "not found")),
    Case("seq-camera-missing", "no camera block", lambda t: _frames(t, lambda m: m.pop("camera")),
         says=("sequence.json", "camera")),
    Case("seq-camera-cx-text", "camera cx is not a number (used to end in a jax TypeError)",
         lambda t: _frames(t, lambda m: m["camera"].update(cx="centre")), says=("camera.cx", "number")),
    Case("seq-camera-fov-negative", "camera fov_deg negative",
         lambda t: _frames(t, lambda m: m["camera"].update(fov_deg=-10)), says=("camera", "fov")),
    Case("seq-camera-unknown-key", "camera block with an unknown key",
         lambda t: _frames(t, lambda m: m["camera"].update(focal="8mm")), says=("camera", "unknown")),
    Case("seq-truth-text", "truth lat that is text", lambda t: _frames(t, lambda m: m.update(
        truth={"lat": "north", "lon": 3})), says=("sequence.json", "truth")),
    # --- frame files
    Case("frame-empty-file", "0-byte frame file", lambda t: ["locate", str(_empty_frame(t))],
         says=("0001.exr", "openexr")),
    Case("frame-truncated", "truncated EXR (used to print two lines)", lambda t: ["locate", str(_trunc_frame(t))],
         says=("0001.exr", "openexr")),
    Case("frame-is-text", "a text file named .exr", lambda t: ["locate", str(_text_frame(t))],
         says=("0001.exr", "openexr")),
    Case("frame-missing-s1", "frame without the S1 channel (used to blame the camera block)",
         lambda t: ["locate", str(_no_s1(t))], says=("0000.exr", "s1"), after=lambda t: True),
    Case("frame-nan", "NaN pixels", lambda t: _bad_frame(t, lambda s: s.__setitem__((5, 12, 1), np.nan)),
         says=("0001.exr", "not finite")),
    Case("frame-inf", "Inf pixels", lambda t: _bad_frame(t, lambda s: s.__setitem__((12, 12, 0), np.inf)),
         says=("0001.exr", "not finite")),
    Case("frame-negative-s0", "negative intensity S0", lambda t: _bad_frame(
        t, lambda s: s.__setitem__((slice(None), slice(None), 0), -s[..., 0])), says=("0001.exr", "impossible")),
    Case("frame-dolp-above-1", "polarized intensity above S0 (DoLP > 1)", lambda t: _bad_frame(
        t, lambda s: s.__setitem__((slice(None), slice(None), 1), 3 * s[..., 0])), says=("0001.exr", "impossible")),
    Case("frame-too-small", "4x4 px frames (too small to carry a pattern)",
         lambda t: ["locate", str(good_sequence(t / "seq", n=4))], says=("0000.exr", "too small")),
    Case("frame-sizes-differ", "frames of different sizes",
         lambda t: ["locate", str(with_frame(_seq(t), 2, stokes_frame(32)))], says=("different sizes",)),
    Case("frame-no-signal", "night: no polarization in any frame", lambda t: ["locate", str(_seq(t, dolp=0.0))],
         says=("no frame", "polarization")),
    Case("fit-frame-nan", "fit on a single frame with NaN", lambda t: ["fit", str(_nan_file(t))],
         says=("f.exr", "not finite")),
    # --- argument and output checks come first
    Case("locate-out-missing-dir", "locate --out /no/dir/e.geojson (used to fail after the ~30 s fit)",
         lambda t: ["locate", str(_seq(t)), "--out", str(t / "no" / "dir" / "e.geojson")],
         says=("output folder does not exist",), after=lambda t: not (t / "no").exists()),
    Case("locate-out-read-only", "locate --out into a read-only folder",
         lambda t: ["locate", str(_seq(t)), "--out", str(read_only(t / "ro") / "e.geojson")],
         says=("cannot write",), after=untouched("e.geojson")),
    Case("locate-out-is-dir", "locate --out naming a folder",
         lambda t: ["locate", str(_seq(t)), "--out", str(_mkdir(t / "adir"))], says=("folder",)),
    Case("locate-bad-method", "locate --method magic", lambda t: ["locate", str(_seq(t)), "--method", "magic"],
         says=("--method", "magic")),
    Case("locate-bad-region", "locate --region with three numbers",
         lambda t: ["locate", str(_seq(t)), "--region", "1,2,3"], says=("--region",)),
    Case("locate-region-inverted", "locate --region with lat_min > lat_max",
         lambda t: ["locate", str(_seq(t)), "--region", "50,10,0,20"], says=("--region", "lat")),
    Case("locate-sigma-floor-negative", "locate --sigma-floor -1",
         lambda t: ["locate", str(_seq(t)), "--sigma-floor", "-1"], says=("--sigma-floor",)),
    Case("render-elevation-95", "render --elevation 95 (used to be called night)",
         lambda t: ["render", "--out", str(t / "f.exr"), "--elevation", "95"], says=("--elevation", "90"),
         after=lambda t: not (t / "f.exr").exists()),
    Case("render-elevation-negative", "render --elevation -5", lambda t: ["render", "--out", str(t / "f.exr"),
         "--elevation", "-5"], says=("--elevation", "night")),
    Case("render-utc-2300", "render --utc in 2300", lambda t: ["render", "--out", str(t / "f.exr"), "--lat", "10",
         "--lon", "0", "--utc", "2300-06-01T12:00:00Z"], says=("outside the range",),
         after=lambda t: not (t / "f.exr").exists()),
    Case("render-size-4", "render --size 4", lambda t: ["render", "--out", str(t / "f.exr"), "--elevation", "40",
         "--size", "4"], says=("--size",)),
    Case("render-spp-0", "render --spp 0", lambda t: ["render", "--out", str(t / "f.exr"), "--elevation", "40",
         "--spp", "0"], says=("--spp",)),
    Case("render-out-missing-dir", "render --out into a missing folder",
         lambda t: ["render", "--out", str(t / "no" / "f.exr"), "--elevation", "40"],
         says=("output folder does not exist",)),
    Case("render-seq-read-only", "render --sequence into a read-only folder (used to leave an empty frames/)",
         lambda t: ["render", "--sequence", "--out", str(read_only(t / "ro") / "S"), "--lat", "10", "--lon", "0",
                    "--day", "2025-06-01", "--frames", "4", "--size", "16", "--spp", "4"],
         says=("cannot write",), after=untouched("S")),
    Case("render-seq-bad-day", "render --sequence --day 2025-13-01", lambda t: ["render", "--sequence", "--out",
         str(t / "S"), "--lat", "10", "--lon", "0", "--day", "2025-13-01"], says=("--day",),
         after=_no_new_s),
    Case("render-seq-day-2300", "render --sequence --day in 2300", lambda t: ["render", "--sequence", "--out",
         str(t / "S"), "--lat", "10", "--lon", "0", "--day", "2300-06-01"], says=("outside the range",),
         after=_no_new_s),
    # --- ingest
    Case("ingest-bom-csv", "timestamp CSV saved by Excel (UTF-8 BOM): accepted",
         lambda t: ["ingest", str(raw_day(t / "raw", bom=True)), "--out", str(t / "out"), "--timestamps",
                    str(t / "raw" / "times.csv"), "--size", "24"], code=0,
         after=lambda t: (t / "out" / "sequence.json").is_file()),
    Case("ingest-csv-no-zone", "timestamp CSV without zones", lambda t: ["ingest", str(raw_day(
        t / "raw", csv_text="file,utc\nf00.png,2025-06-01T10:00:00\nf01.png,2025-06-01T10:10:00\n"
        "f02.png,2025-06-01T10:20:00\n")), "--out", str(t / "out"), "--timestamps", str(t / "raw" / "times.csv")],
        says=("times.csv", "zone"), after=_no_new(None)),
    Case("ingest-csv-duplicate", "timestamp CSV with a duplicate time", lambda t: ["ingest", str(raw_day(
        t / "raw", csv_text="file,utc\nf00.png,2025-06-01T10:00:00Z\nf01.png,2025-06-01T10:00:00Z\n"
        "f02.png,2025-06-01T10:20:00Z\n")), "--out", str(t / "out"), "--timestamps", str(t / "raw" / "times.csv")],
        says=("same timestamp",), after=_no_new(None)),
    Case("ingest-csv-2300", "timestamp CSV dated 2300", lambda t: ["ingest", str(raw_day(
        t / "raw", csv_text="file,utc\nf00.png,2300-06-01T10:00:00Z\nf01.png,2300-06-01T10:10:00Z\n"
        "f02.png,2300-06-01T10:20:00Z\n")), "--out", str(t / "out"), "--timestamps", str(t / "raw" / "times.csv")],
        says=("times.csv", "outside the range"), after=_no_new(None)),
    Case("ingest-csv-not-a-time", "timestamp CSV with text where the time goes", lambda t: ["ingest", str(raw_day(
        t / "raw", csv_text="file,utc\nf00.png,noon\nf01.png,2025-06-01T10:10:00Z\nf02.png,2025-06-01T10:20:00Z\n")),
        "--out", str(t / "out"), "--timestamps", str(t / "raw" / "times.csv")], says=("times.csv", "noon"),
        after=_no_new(None)),
    Case("ingest-empty-dir", "ingest of an empty folder", lambda t: ["ingest", str(_mkdir(t / "raw")), "--out",
         str(t / "out")], says=("raw",), after=_no_new(None)),
    Case("ingest-corrupt-png", "a corrupt PNG among the raw frames", lambda t: ["ingest", str(_corrupt_png(t)),
         "--out", str(t / "out"), "--timestamps", str(t / "raw" / "times.csv")], says=("f01.png",),
         after=_no_new(None)),
    Case("ingest-out-read-only", "ingest --out into a read-only folder", lambda t: ["ingest", str(raw_day(
        t / "raw")), "--out", str(read_only(t / "ro") / "out"), "--timestamps", str(t / "raw" / "times.csv")],
        says=("cannot write",), after=untouched("out")),
]


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p


def _empty_json(t):
    seq = _seq(t)
    (seq / "sequence.json").write_text("")
    return seq


def _truncated_json(t):
    seq = _seq(t)
    _truncate(seq / "sequence.json", 0.6)
    return seq


def _json_list(t):
    seq = _seq(t)
    (seq / "sequence.json").write_text("[1, 2]")
    return seq


def _json_binary(t):
    seq = _seq(t)
    (seq / "sequence.json").write_bytes(b"\xff\xfe\x00\x81garbage")
    return seq


def _empty_frame(t):
    seq = _seq(t)
    (seq / "frames" / "0001.exr").write_bytes(b"")
    return seq


def _trunc_frame(t):
    seq = _seq(t)
    _truncate(seq / "frames" / "0001.exr", 0.5)
    return seq


def _text_frame(t):
    seq = _seq(t)
    (seq / "frames" / "0001.exr").write_text("this is not an image\n")
    return seq


def _no_s1(t):
    seq = _seq(t)
    exr_without(seq / "frames" / "0000.exr", "S1")
    return seq


def _nan_file(t):
    s = stokes_frame()
    s[3, 12, 2] = np.nan
    return write_frame(t / "f.exr", s, {"utc": f"{T0}12:00:00Z"})


def _corrupt_png(t):
    raw = raw_day(t / "raw")
    (raw / "f01.png").write_bytes((raw / "f01.png").read_bytes()[:100])
    return raw


# ---------------------------------------------------------------- running a case in-process

def _run(argv, capsys):
    from polargeo import cli

    with pytest.raises(SystemExit) as ex:
        cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return ex.value.code, cap.out, cap.err


@pytest.fixture
def tripwire(monkeypatch):
    """No case may reach the frame fit: bad input is refused before any fitting."""
    import inversion.frame_fit as ff

    def boom(*a, **k):
        raise AssertionError("the frame fit ran: the input should have been refused before it")

    monkeypatch.setattr(ff, "fit_frames", boom)
    monkeypatch.delenv("POLARGEO_DEBUG", raising=False)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input(case, tmp_path, capsys, tripwire):
    argv = case.make(tmp_path)
    capsys.readouterr()                          # drop anything the setup printed
    try:
        code, out, err = _run(argv, capsys)
    finally:
        for p in tmp_path.rglob("*"):            # let pytest clean read-only folders
            if p.is_dir():
                p.chmod(0o755)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and "Traceback" not in out
    assert code == case.code, (code, err)
    if case.code == 0 and not case.warn:
        assert lines == [], err
    else:
        assert len(lines) == 1, err
        msg = lines[0].lower()
        assert msg.startswith("polargeo: error:" if case.code else "polargeo: warning:"), msg
        for word in case.says:
            assert word.lower() in msg, (word, msg)
    if case.after is not None:
        assert case.after(tmp_path), f"file system after {case.id}: {sorted(map(str, tmp_path.rglob('*')))}"
    assert not list(tmp_path.rglob(".*.ingest-*")) and not list(tmp_path.rglob(".polargeo-probe-*")), "left a temporary"


def test_the_battery_is_large_enough():
    assert len(CASES) >= 40 and len({c.id for c in CASES}) == len(CASES)


def test_docs_table_lists_every_case():
    text = DOCS.read_text(encoding="utf-8")
    for c in CASES:
        assert f"`{c.id}`" in text, f"docs/hostile_inputs.md misses {c.id}: regenerate it"


# ---------------------------------------------------------------- kill -9, then a rerun

def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("POLARGEO_DEBUG", None)
    return env


def _kill_when(argv, ready: Callable[[], bool], timeout=240):
    p = subprocess.Popen([str(EXE), *map(str, argv)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    t0 = time.time()
    while not ready() and p.poll() is None and time.time() - t0 < timeout:
        time.sleep(0.05)
    killed = p.poll() is None
    if killed:
        p.send_signal(signal.SIGKILL)
    p.wait()
    return killed


def _cli(argv):
    r = subprocess.run([str(EXE), *map(str, argv)], capture_output=True, text=True, env=_env(), timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    return r


def _tree(folder: Path) -> dict:
    """Everything a reader sees in a sequence folder: sequence.json and each frame's pixels and header."""
    from formats import read_frame

    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.suffix == ".exr":
            f = read_frame(p)
            out[str(p.relative_to(folder))] = (f.stokes.tobytes(), json.dumps(f.attrs, sort_keys=True, default=str))
        elif p.is_file():
            out[str(p.relative_to(folder))] = p.read_bytes()
    return out


def test_kill_9_during_ingest_then_rerun_matches(tmp_path):
    raw = raw_day(tmp_path / "raw", n_frames=36)
    args = ["ingest", raw, "--timestamps", raw / "times.csv", "--size", "24", "--workers", "1"]
    out = tmp_path / "out"
    killed = _kill_when([*args, "--out", out],
                        lambda: any(len(list(d.glob("frames/*.exr"))) >= 2 for d in tmp_path.glob(".out.ingest-*")))
    assert killed, "ingest finished before it could be killed: give it more frames"
    assert not out.exists() and list(tmp_path.glob(".out.ingest-*")), "the kill should leave its temporary"
    _cli([*args, "--out", out])
    assert not list(tmp_path.glob(".out.*")), "the rerun must clean what the killed run left"
    _cli([*args, "--out", tmp_path / "ref"])
    a, b = _tree(out), _tree(tmp_path / "ref")
    ja, jb = json.loads(a.pop("sequence.json")), json.loads(b.pop("sequence.json"))
    assert ja == jb and a == b


def test_kill_9_during_render_sequence_then_rerun_matches(tmp_path):
    args = ["render", "--sequence", "--lat", "20", "--lon", "-30", "--day", "2025-03-10", "--frames", "4",
            "--size", "16", "--spp", "4", "--max-depth", "2", "--json"]
    seq = tmp_path / "S"
    killed = _kill_when([*args, "--out", seq], lambda: len(list(seq.glob("frames/*.exr"))) >= 1)
    assert killed and not (seq / "sequence.json").exists()
    r = _cli([*args, "--out", seq])
    assert json.loads(r.stdout.strip().splitlines()[-1])["skipped"] >= 1   # the kept frames were reused
    _cli([*args, "--out", tmp_path / "ref"])
    assert not [p for p in seq.rglob(".*")], "a temporary file survived"
    assert _tree(seq) == _tree(tmp_path / "ref")


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    """atomic writes name their temporary .NAME.PID-*: the next write of NAME removes a dead PID's leftover only."""
    from formats import write_text

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()          # a PID that has exited
    stale = tmp_path / f".e.geojson.{dead}-abc.geojson"
    live = tmp_path / f".e.geojson.{os.getppid()}-def.geojson"   # a running process: another writer at work
    stale.write_text("half")
    live.write_text("busy")
    write_text(tmp_path / "e.geojson", "{}")
    assert not stale.exists() and live.exists() and (tmp_path / "e.geojson").read_text() == "{}"


def test_full_disk_during_ingest_is_one_line_and_leaves_nothing(tmp_path):
    """A write that fails midway (a 4 KiB file-size limit stands in for a full disk)."""
    import shlex

    raw = raw_day(tmp_path / "raw", n_frames=3)
    argv = [str(EXE), "ingest", str(raw), "--out", str(tmp_path / "out"), "--timestamps", str(raw / "times.csv"),
            "--size", "64"]
    # Ignore SIGXFSZ (write() then fails with EFBIG, as on a full disk) and cap files at 4 KiB; bash, not
    # preexec_fn, so that nothing forks this multithreaded test process by hand.
    r = subprocess.run(["bash", "-c", "trap '' XFSZ; ulimit -f 4; exec " + shlex.join(argv)], capture_output=True,
                       text=True, env=_env(), timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot write" in lines[0] and "0000.exr" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raw"]   # no output, no temporary


# ---------------------------------------------------------------- the docs table

def markdown_table() -> str:
    """docs/hostile_inputs.md: every case, what is fed in, the exit status and the message it gets (run in-process)."""
    import contextlib
    import io
    import tempfile

    import inversion.frame_fit as ff
    from polargeo import cli

    def boom(*a, **k):
        raise AssertionError("the frame fit ran")

    ff.fit_frames = boom
    rows = []
    for c in CASES:
        with tempfile.TemporaryDirectory() as d:
            argv = c.make(Path(d))
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    cli.main([str(a) for a in argv])
                    code = 0
                except SystemExit as ex:
                    code = ex.code
            for p in Path(d).rglob("*"):
                if p.is_dir():
                    p.chmod(0o755)
            msg = (err.getvalue().strip().splitlines() or ["(nothing on stderr)"])[-1]
            msg = msg.replace(str(Path(d).resolve()), "DIR").replace(d, "DIR").replace("|", "\\|")
        rows.append(f"| `{c.id}` | {c.what} | {code} | {msg} |")
    head = ["# Hostile inputs and what polargeo says", "",
            "Generated from `tests/test_hostile_inputs.py` (`python tests/test_hostile_inputs.py > "
            "docs/hostile_inputs.md`); the test suite checks that every case is listed. `DIR` stands for the "
            "case's folder. Exit status 2: bad input, one line on stderr; 0: accepted (a warning line at most). "
            "Where the tests run as root, the read-only folder is `/proc` (root ignores file modes).", "",
            "Also tested there: kill -9 during `ingest` and `render --sequence`, then a rerun whose outputs equal "
            "an uninterrupted run's.", "",
            "| case | hostile input | exit | message |", "|---|---|---|---|"]
    return "\n".join(head + rows) + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown_table())
