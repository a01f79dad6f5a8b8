"""Real camera input: raw polarization mosaics and timestamps in, a sequence folder out.

A FLIR Blackfly S polarization camera (Sony IMX250MZR, 2448×2048, 2×2
on-chip analyzer mosaic ``[[90, 45], [135, 0]]`` with (0, 0) at the top left)
behind a 185° fisheye writes PNG or TIFF frames. This module turns a folder of
them into the sequence format of docs/design.md (OpenEXR S0, S1, S2 + ``mask``,
header ``utc``; ``sequence.json`` with the camera block), one step per
function:

1. :func:`find_raw_frames` — mosaics, 4-channel images, or four files per
   frame (``<stem>_0``, ``_45``, ``_90``, ``_135``).
2. :func:`frame_timestamps` — from a CSV (file, ISO 8601 with a zone), from
   EXIF/TIFF ``DateTime`` plus an explicit UTC offset, or from file names.
3. :func:`sensor_bit_depth` — 8, 12 (LSB- or MSB-aligned in 16-bit
   containers) or 16 bit.
4. :func:`unflip` — undo a mirrored readout (camera ``ReverseX/ReverseY``).
5. :func:`analyzers_superpixel` / :func:`analyzers_bilinear` — demosaic into
   I0, I45, I90, I135, with :func:`saturation_valid` flagging any super-pixel
   (or interpolation neighbourhood) that touches the sensor's maximum.
6. :func:`resample_to_circle` — area-weighted (box) resampling of the
   fisheye's image-circle square to ``size × size``: a linear average, so
   Stokes (not AoP) is what gets averaged, over valid pixels only.
7. :func:`physics.stokes.stokes_from_analyzers` on the resampled analyzers
   (linear, so averaging analyzers then forming Stokes equals averaging
   Stokes).
8. :func:`ingest` — the whole folder, written into a temporary sibling folder
   and renamed onto the destination only when complete.

Conventions and assumptions
---------------------------
* Analyzer angles are those of the sensor's data sheet, taken as measured
  counter-clockwise from the readout rows (image +x = +col) toward image
  "up" (−row) as the image is displayed with row 0 at the top — the
  docs/design.md image convention, and the one polanalyser and the camera
  vendors' AoLP outputs use. This is an assumption about the IMX250MZR, to be
  confirmed once with a linear polarizer sheet at a known angle: ingest a
  frame of it; the AoP must read that angle (counter-clockwise as displayed).
  If it reads the negative, the readout is mirrored: pass ``flip``.
* ``flip`` says how the stored file is mirrored relative to the sensor's
  natural readout; ingest flips the data back *before* demosaicing, so the
  layout is always the sensor's own and output frames have the natural
  (un-mirrored) orientation that docs/design.md's fisheye geometry assumes. A
  mirror reverses the sense of every angle; undoing it restores both the
  pixel positions and the analyzer angles.
* Calibration numbers (centre, radius) are in the pixel coordinates of the
  raw file as stored: (0, 0) the centre of the top-left pixel.
* Output S0 is in units of the sensor's full scale (DN / (2^bits − 1)),
  after dark subtraction and gain, so 8-, 12- and 16-bit inputs compare.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import glob
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from physics.fisheye import FisheyeCamera
from physics.utc import format_utc
from formats import frame_filename, write_frame, write_sequence_json
from formats.atomic import pid_alive
from camera.calibration import FisheyeCalibration, read_calibration, write_calibration
from camera.files import RawFrame, find_raw_frames
from camera.frame import FrameResult, IngestOptions, ingest_frame
from camera.timestamps import frame_timestamps


@dataclasses.dataclass
class IngestReport:
    """What :func:`ingest` wrote."""

    out: Path
    n_frames: int
    camera: FisheyeCamera
    circle_raw: tuple[float, float, float]  # median (cx, cy, radius) over the frames, raw-file px
    circle_source: str  # "calibration:<path>" or "estimated"
    max_circle_deviation_px: float
    bit_depth: int
    first_utc: str
    last_utc: str
    saturated_fraction_max: float
    calibration_written: Path | None = None

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["out"] = str(self.out)
        d["camera"] = self.camera.to_dict()
        d["calibration_written"] = None if self.calibration_written is None else str(self.calibration_written)
        return d


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OSError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OSError(f"{out}: folder exists and is not empty; choose a new --out or pass --overwrite")


def ingest(raw_dir: str | os.PathLike, out: str | os.PathLike, *, timestamps_csv: str | os.PathLike | None = None,
           name_pattern: str | None = None, utc_offset: str | None = None,
           calibration: str | os.PathLike | FisheyeCalibration | None = None,
           options: IngestOptions | None = None, save_calibration: str | os.PathLike | None = None,
           overwrite: bool = False, truth: dict[str, Any] | None = None) -> IngestReport:
    """Ingest a folder of raw polarization frames into a sequence folder.

    Parameters
    ----------
    raw_dir : path-like
        Raw mosaics or 4-angle stacks (PNG/TIFF).
    out : path-like
        Sequence folder to create (docs/design.md format). Nothing appears there
        until every frame is done: frames are written into a temporary sibling
        folder that is renamed onto ``out`` at the end, and removed on any error.
    timestamps_csv, name_pattern, utc_offset
        The timestamp source, see :func:`frame_timestamps`.
    calibration : path-like, FisheyeCalibration or None
        Centre and radius of the image circle; None estimates it per frame
        from S0 and checks the frames agree.
    options : IngestOptions
    save_calibration : path-like, optional
        Write the (median) circle used as a calibration TOML here.
    overwrite : bool
        Replace a non-empty ``out``.
    truth : dict, optional
        ``{"lat": …, "lon": …}`` for evaluation only (never read by estimators).

    Returns
    -------
    IngestReport
    """
    opts = options or IngestOptions()
    out = Path(out)
    _remove_stale_temporaries(out)
    _check_out(out, overwrite)
    frames = find_raw_frames(raw_dir, opts.input_kind)
    utc = frame_timestamps(frames, csv_path=timestamps_csv, name_pattern=name_pattern, utc_offset=utc_offset)
    order = np.argsort(utc, kind="stable")
    frames = [frames[i] for i in order]
    utc = utc[order]
    dup = np.nonzero(np.diff(utc.astype("int64")) == 0)[0]
    if dup.size:
        j = int(dup[0])
        raise ValueError(f"{frames[j + 1].name}: same timestamp {format_utc(utc[j])} as {frames[j].name}; "
                         "every frame needs its own time")
    cal: FisheyeCalibration | None
    cal_source = "estimated"
    if isinstance(calibration, FisheyeCalibration):
        cal, cal_source = calibration, "calibration"
    elif calibration is not None:
        cal, cal_source = read_calibration(calibration), f"calibration:{calibration}"
    else:
        cal = None
    if cal is not None and (opts.dark is None or opts.gain is None):
        opts = dataclasses.replace(opts, dark=opts.dark if opts.dark is not None else cal.dark,
                                   gain=opts.gain if opts.gain is not None else cal.gain)
    fov = cal.fov_deg if cal is not None else opts.fov_deg

    created_parents = []
    parent = out.parent if str(out.parent) else Path(".")
    while not parent.exists():
        created_parents.append(parent)
        parent = parent.parent
    tmp: Path | None = None
    written_cal: Path | None = None
    try:
        for p in reversed(created_parents):
            p.mkdir()
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.ingest-{os.getpid()}-",
                                    dir=out.parent if str(out.parent) else "."))
        (tmp / "frames").mkdir()
        results = _process_all(frames, utc, opts, cal, tmp)
        circles = np.array([r.circle_raw for r in results])
        median = tuple(float(v) for v in np.median(circles, axis=0))
        dev = np.max(np.abs(circles - np.asarray(median)), axis=1)
        if cal is None:
            worst = int(np.argmax(dev))
            if dev[worst] > opts.circle_tolerance * median[2]:
                c = results[worst].circle_raw
                raise ValueError(f"{frames[worst].name}: its image circle (centre {c[0]:.1f},{c[1]:.1f}, radius "
                                 f"{c[2]:.1f} px) differs from the other frames' median ({median[0]:.1f},"
                                 f"{median[1]:.1f}, {median[2]:.1f}) by {dev[worst]:.1f} px; check that frame "
                                 "or give --calibration")
        n = opts.size
        camera = FisheyeCamera(height=n, width=n, fov_deg=float(fov), cx=(n - 1) / 2.0, cy=(n - 1) / 2.0,
                               radius_px=n / 2.0)
        bits = results[0].bits
        info = {
            "source_dir": str(Path(raw_dir)),
            "sources": [[p.name for p in f.paths] for f in frames],
            "demosaic": opts.demosaic, "layout": [list(r) for r in opts.layout], "flip": opts.flip,
            "bit_depth": bits, "dark": opts.dark if not isinstance(opts.dark, Path) else str(opts.dark),
            "gain": list(opts.gain) if opts.gain else None, "mask_saturated": opts.mask_saturated,
            "units": "S0 as a fraction of the sensor's full scale after dark and gain",
            "circle": {"source": cal_source, "cx": median[0], "cy": median[1], "radius_px": median[2],
                       "coordinates": "raw file pixels, (0, 0) = centre of the top-left pixel",
                       "max_deviation_px": float(dev.max())},
        }
        files = [frame_filename(i) for i in range(len(frames))]
        write_sequence_json(tmp, files, utc, camera, truth=truth, extra={"ingest": info})
        if save_calibration is not None:
            h, w = results[0].raw_shape
            new_cal = FisheyeCalibration(cx=median[0], cy=median[1], radius_px=median[2], fov_deg=float(fov),
                                         width=w, height=h)
            written_cal = write_calibration(save_calibration, new_cal,
                                            comment=f"from polargeo ingest of {raw_dir} ({cal_source})")
        _move_into_place(tmp, out, overwrite)
        tmp = None
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if written_cal is not None:
            written_cal.unlink(missing_ok=True)
        for p in created_parents:
            try:
                p.rmdir()
            except OSError:
                pass
        raise
    return IngestReport(out=out, n_frames=len(frames), camera=camera, circle_raw=median,
                        circle_source=cal_source, max_circle_deviation_px=float(dev.max()), bit_depth=bits,
                        first_utc=format_utc(utc[0]), last_utc=format_utc(utc[-1]),
                        saturated_fraction_max=float(max(r.saturated_fraction for r in results)),
                        calibration_written=written_cal)


def _process_all(frames: list[RawFrame], utc: np.ndarray, opts: IngestOptions,
                 cal: FisheyeCalibration | None, tmp: Path) -> list[FrameResult]:
    cache: dict = {}

    guess = None

    def one(i: int) -> FrameResult:
        f = frames[i]
        try:
            res = ingest_frame(f, opts, cal, guess, cache)
        except (ValueError, OSError) as exc:
            msg = str(exc)
            if f.name not in msg and str(f.paths[0].name) not in msg:
                msg = f"{f.name}: {msg}"
            raise type(exc)(msg) from None
        write_frame(tmp / frame_filename(i), res.stokes,
                    {"utc": utc[i], "source": ",".join(p.name for p in f.paths)}, mask=res.mask)
        res.stokes = res.mask = None  # written; keep only the summary
        return res

    # The first frame fixes the bit depth (when detected) for the others to agree
    # with, and its image circle seeds the others' (the lens does not move).
    first = one(0)
    cache["bits"], cache["bits_from"] = first.bits, frames[0].name
    guess = first.circle_raw
    results = [first]
    if len(frames) > 1:
        with concurrent.futures.ThreadPoolExecutor(max_workers=int(opts.workers)) as pool:
            futures = [pool.submit(one, i) for i in range(1, len(frames))]
            try:
                for fu in futures:
                    results.append(fu.result())
            except BaseException:
                for fu in futures:
                    fu.cancel()
                raise
    return results


def _remove_stale_temporaries(out: Path) -> None:
    """Remove what a killed ingest into ``out`` left beside it (``.OUT.ingest-PID-*``, ``.OUT.old-PID-*``).

    A temporary whose process still runs is another ingest at work and is
    left alone; one without a PID in its name predates this scheme and is stale.
    """
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return
    for kind in ("ingest", "old"):
        for p in parent.glob(f".{glob.escape(out.name)}.{kind}-*"):
            pid = p.name[len(f".{out.name}.{kind}-"):].split("-", 1)[0]
            if p.is_dir() and not (pid.isdigit() and int(pid) != os.getpid() and pid_alive(int(pid))):
                if kind == "old" and (p / "seq").is_dir() and not out.exists():
                    os.replace(p / "seq", out)      # killed between the two renames: restore the old output
                shutil.rmtree(p, ignore_errors=True)


def _move_into_place(tmp: Path, out: Path, overwrite: bool) -> None:
    """Rename the finished temporary folder onto ``out`` (replacing it if allowed)."""
    if out.is_dir():
        if any(out.iterdir()):
            if not overwrite:
                raise OSError(f"{out}: folder appeared while ingesting and is not empty; nothing written")
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-{os.getpid()}-",
                                        dir=out.parent if str(out.parent) else "."))
            os.replace(out, old / "seq")
            try:
                os.replace(tmp, out)
            except BaseException:
                os.replace(old / "seq", out)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
            return
        out.rmdir()
    os.replace(tmp, out)
