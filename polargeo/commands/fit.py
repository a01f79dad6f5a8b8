"""``polargeo fit``: the per-frame analytic fit of a sequence or of frame files — the elevation curve."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import List, Optional

import typer

from polargeo.commands._options import CORRECTION, WATER_CURVE

_COLUMNS = ("utc", "elevation_deg", "sigma_deg", "heading_deg", "used", "agreement", "contrast", "reason")


def fit(
    source: List[str] = typer.Argument(..., help="A sequence folder, or one or more frame .exr files."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of CSV."),
    out: Optional[str] = typer.Option(None, "--out", "-o", help="Also write the CSV (or JSON with --json) here."),
    correction: Optional[str] = CORRECTION,
    water: Optional[str] = WATER_CURVE,
    fov: float = typer.Option(185.0, "--fov", help="Fisheye field of view [°] for frame files."),
    sigma_floor: float = typer.Option(0.5, "--sigma-floor", help="Added in quadrature to each sigma [°]."),
    train_correction: Optional[str] = typer.Option(
        None, "--train-correction",
        help="Instead: fit a model-mismatch correction on these rendered frames (their headers give the true "
             "elevation and water) and write it here (JSON)."),
    exclude_water: List[str] = typer.Option([], "--exclude-water",
                                            help="With --train-correction: leave this water out (repeatable)."),
    degree: int = typer.Option(4, "--degree", help="With --train-correction: Bernstein degree of the curve."),
) -> None:
    """Fit sun elevation (and the sun's heading relative to the camera) to every frame.

    Prints one CSV row per frame (utc, elevation_deg, sigma_deg, heading_deg,
    used, agreement, contrast, reason); frames without signal have used=false.
    """
    from formats.atomic import check_output_file
    from polargeo.kernel_store import use_compilation_cache_folder
    from polargeo.locate import fit_frame_files, fit_sequence

    if out:
        check_output_file(out)
    if train_correction:
        check_output_file(train_correction, "--train-correction")
    paths = [Path(s) for s in source]
    use_compilation_cache_folder()      # traced kernels kept beside the JAX cache: a second call skips tracing
    if train_correction:
        _train(paths, train_correction, exclude_water, degree, fov, as_json)
        return
    if len(paths) == 1 and (paths[0].is_dir() or paths[0].suffix.lower() == ".json"):
        _, curve = fit_sequence(paths[0], sigma_floor_deg=sigma_floor, correction=correction, water=water)
    else:
        bad = [str(p) for p in paths if p.suffix.lower() != ".exr"]
        if bad:
            raise ValueError(f"{bad[0]}: give a sequence folder or .exr frame files")
        curve = fit_frame_files(paths, fov_deg=fov, sigma_floor_deg=sigma_floor, correction=correction,
                                water=water)
    rows = curve.rows()
    if as_json:
        text = json.dumps({"frames": rows}) + "\n"
    else:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=_COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                        for k in _COLUMNS})
        text = buf.getvalue()
    typer.echo(text, nl=False)
    if out:
        from formats import write_text

        write_text(out, text)


def _train(paths, out, exclude, degree, fov, as_json):
    from polargeo.locate import train_correction

    if any(p.suffix.lower() != ".exr" for p in paths):
        raise ValueError("--train-correction takes rendered .exr frame files")
    corr = train_correction(paths, exclude_waters=exclude, degree=degree, fov_deg=fov, out=out)
    prov = corr.provenance
    if as_json:
        typer.echo(json.dumps(corr.to_dict()))
    else:
        typer.echo(f"correction written to {out}: waters {', '.join(prov['waters'])} "
                   f"(excluded: {', '.join(prov['excluded']) or 'none'}); RMS elevation error "
                   f"{prov['rms_before_deg']:.2f}° -> {prov['rms_after_deg']:.2f}°")


def register(app: typer.Typer) -> None:
    app.command("fit")(fit)
