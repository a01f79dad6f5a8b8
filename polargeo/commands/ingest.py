"""``polargeo ingest``: raw polarization camera frames → a sequence folder (docs/design.md)."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def _parse_layout(text: str):
    try:
        a = [int(x) for x in text.replace(";", ",").split(",")]
    except ValueError:
        a = []
    if len(a) != 4:
        raise ValueError(f"--layout {text!r}: give four angles, top-left, top-right, bottom-left, "
                         "bottom-right, e.g. 90,45,135,0")
    return ((a[0], a[1]), (a[2], a[3]))


def _parse_floats(text: str, flag: str, n: int) -> tuple[float, ...]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != n:
        raise ValueError(f"{flag} {text!r}: give {n} comma-separated numbers")
    return v


def _parse_dark(text: str | None):
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        p = Path(text)
        if not p.is_file():
            raise OSError(f"{p}: dark frame not found (--dark takes a raw image or a level in DN)") from None
        return str(p)


def ingest(
    raw_dir: Path = typer.Argument(..., help="Folder of raw mosaics or 4-angle stacks (PNG/TIFF)."),
    out: Path = typer.Option(..., "--out", "-o", help="Sequence folder to create."),
    timestamps: Path | None = typer.Option(None, "--timestamps", help="CSV of 'file, utc' (ISO 8601 with zone)."),
    name_pattern: str | None = typer.Option(None, "--name-pattern",
                                            help="Time in the file names, strftime style, e.g. '%Y%m%d_%H%M%S'."),
    utc_offset: str | None = typer.Option(None, "--utc-offset",
                                          help="Zone of EXIF/TIFF DateTime or file-name times, e.g. +02:00 or Z. "
                                               "Alone: times come from EXIF/TIFF DateTime."),
    calibration: Path | None = typer.Option(None, "--calibration",
                                            help="Fisheye calibration TOML (centre, radius); default: estimate "
                                                 "the image circle from S0."),
    size: int = typer.Option(64, "--size", help="Output frame side [px]."),
    demosaic: str = typer.Option("superpixel", "--demosaic", help="superpixel or bilinear."),
    layout: str = typer.Option("90,45,135,0", "--layout",
                               help="Sensor 2x2 analyzer angles: top-left,top-right,bottom-left,bottom-right."),
    flip: str = typer.Option("none", "--flip",
                             help="Stored files are mirrored vs the sensor readout: none, vertical, horizontal, both."),
    bit_depth: str = typer.Option("auto", "--bit-depth", help="auto, 8, 12 or 16."),
    input_kind: str = typer.Option("auto", "--input", help="auto, mosaic or stack (4-angle images)."),
    dark: str | None = typer.Option(None, "--dark", help="Dark frame (raw image) or dark level [DN]."),
    gain: str | None = typer.Option(None, "--gain", help="Gains of the 0,45,90,135° analyzers, e.g. 1,1.02,0.99,1."),
    no_mask: bool = typer.Option(False, "--no-mask", help="Do not flag/drop saturated pixels."),
    fov: float = typer.Option(185.0, "--fov", help="Lens field of view [°] when the circle is estimated."),
    save_calibration: Path | None = typer.Option(None, "--save-calibration",
                                                 help="Write the image circle used as a calibration TOML."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a non-empty --out folder."),
    workers: int = typer.Option(2, "--workers", help="Frames processed at once."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Turn raw polarization-camera frames (Sony IMX250MZR mosaics) into a sequence folder."""
    from camera import IngestOptions, ingest as run_ingest
    from formats.atomic import check_output_file, check_output_folder

    check_output_folder(out)
    if save_calibration is not None:
        check_output_file(save_calibration, "--save-calibration")
    if size < 16:
        raise ValueError(f"--size {size}: frames need at least 16 px a side to carry a sky pattern")
    if workers < 1:
        raise ValueError(f"--workers {workers}: give at least 1")
    if bit_depth not in ("auto", "8", "12", "16"):
        raise ValueError(f"--bit-depth {bit_depth!r}: use auto, 8, 12 or 16")
    opts = IngestOptions(
        size=size, demosaic=demosaic, layout=_parse_layout(layout), flip=flip,
        bit_depth=None if bit_depth == "auto" else int(bit_depth), input_kind=input_kind,
        dark=_parse_dark(dark), gain=None if gain is None else _parse_floats(gain, "--gain", 4),
        mask_saturated=not no_mask, fov_deg=fov, workers=workers)
    rep = run_ingest(raw_dir, out, timestamps_csv=timestamps, name_pattern=name_pattern, utc_offset=utc_offset,
                     calibration=calibration, options=opts, save_calibration=save_calibration,
                     overwrite=overwrite)
    if as_json:
        typer.echo(json.dumps(rep.as_dict()))
    else:
        cx, cy, r = rep.circle_raw
        typer.echo(f"wrote {rep.n_frames} frames ({rep.first_utc} … {rep.last_utc}) to {rep.out}")
        typer.echo(f"image circle ({rep.circle_source}): centre {cx:.1f},{cy:.1f} radius {r:.1f} px; "
                   f"{rep.bit_depth}-bit")
        if rep.calibration_written:
            typer.echo(f"calibration written to {rep.calibration_written}")


def register(app: typer.Typer) -> None:
    app.command("ingest")(ingest)
