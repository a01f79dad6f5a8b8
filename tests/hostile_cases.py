"""The hostile-input battery: tiny valid fixtures and the cases built from them.

Each :class:`Case` builds its input in a fresh folder and returns the
``polargeo`` arguments; ``test_hostile_inputs.py`` runs every case and
generates docs/hostile_inputs.md from :data:`CASES`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

from formats import write_frame, write_sequence
from physics.fisheye import FisheyeCamera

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

    from raw_mosaics import mosaic             # the same 12-bit disc mosaic the ingest CLI tests use

    folder.mkdir(parents=True, exist_ok=True)
    lines = ["file,utc"]
    for i in range(n_frames):
        Image.fromarray(mosaic(96, 96, aop=10.0 * i)).save(folder / f"f{i:02d}.png")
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


def _spoil(rel: str, damage: Callable[[Path], object]) -> Callable[[Path], list]:
    """A case maker: a good sequence whose file ``rel`` is then damaged by ``damage(path)``; locates it."""
    def make(t: Path) -> list:
        seq = _seq(t)
        damage(seq / rel)
        return ["locate", str(seq)]
    return make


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
         _spoil("sequence.json", lambda p: p.write_text("")), says=("sequence.json", "invalid json")),
    Case("seq-json-truncated", "truncated sequence.json",
         _spoil("sequence.json", lambda p: _truncate(p, 0.6)), says=("sequence.json", "invalid json")),
    Case("seq-json-list", "sequence.json holding a list",
         _spoil("sequence.json", lambda p: p.write_text("[1, 2]")),
         says=("sequence.json", "object")),
    Case("seq-json-binary", "sequence.json that is binary",
         _spoil("sequence.json", lambda p: p.write_bytes(b"\xff\xfe\x00\x81garbage")),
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
    Case("frame-empty-file", "0-byte frame file", _spoil("frames/0001.exr", lambda p: p.write_bytes(b"")),
         says=("0001.exr", "openexr")),
    Case("frame-truncated", "truncated EXR (used to print two lines)",
         _spoil("frames/0001.exr", lambda p: _truncate(p, 0.5)),
         says=("0001.exr", "openexr")),
    Case("frame-is-text", "a text file named .exr",
         _spoil("frames/0001.exr", lambda p: p.write_text("this is not an image\n")),
         says=("0001.exr", "openexr")),
    Case("frame-missing-s1", "frame without the S1 channel (used to blame the camera block)",
         _spoil("frames/0000.exr", lambda p: exr_without(p, "S1")), says=("0000.exr", "s1"), after=lambda t: True),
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
    Case("locate-camera-tilt-range", "locate --camera-tilt beyond the model's 45°",
         lambda t: ["locate", str(_seq(t)), "--camera-tilt", "60"], says=("--camera-tilt",)),
    Case("locate-camera-tilt-analytic", "locate --camera-tilt with --method analytic (which cannot use it)",
         lambda t: ["locate", str(_seq(t)), "--method", "analytic", "--camera-tilt", "3"],
         says=("--camera-tilt", "robust")),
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










def _nan_file(t):
    s = stokes_frame()
    s[3, 12, 2] = np.nan
    return write_frame(t / "f.exr", s, {"utc": f"{T0}12:00:00Z"})


def _corrupt_png(t):
    raw = raw_day(t / "raw")
    (raw / "f01.png").write_bytes((raw / "f01.png").read_bytes()[:100])
    return raw
