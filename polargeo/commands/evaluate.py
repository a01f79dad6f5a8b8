"""``polargeo evaluate`` (the protocols, docs/evaluation.md) and ``polargeo correction fit``."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import List, Optional

import typer

correction_app = typer.Typer(help="The model-mismatch correction fitted on Mitsuba renders.",
                             no_args_is_help=True)


def _names(values: Optional[List[str]]) -> list[str]:
    """Repeatable and comma-separated: --sites a,b --sites c → [a, b, c]."""
    return [v.strip() for x in values or () for v in x.split(",") if v.strip()]


def evaluate(
    protocol: str = typer.Option(..., "--protocol", help="cross-site, same-site, worlds, or development (the sites' priors at mirror places: what a model change is chosen on)."),
    sites: Optional[List[str]] = typer.Option(None, "--sites", help="Test sites (comma-separated or repeated; "
                                                                   "default: all six)."),
    out: Optional[str] = typer.Option(None, "--out", "-o", help="Report folder (default results/PROTOCOL)."),
    days: int = typer.Option(3, "--days", help="Test days per site."),
    frames: int = typer.Option(32, "--frames", help="Frames per full day (the paper: 64)."),
    size: int = typer.Option(64, "--size", help="Image size in pixels (square)."),
    spp: int = typer.Option(32, "--spp", help="Samples per pixel."),
    estimators: Optional[List[str]] = typer.Option(None, "--estimators",
                                                   help="Subset of analytic, analytic_cal, robust, learned, "
                                                        "learned_curve, fused (default: every present one)."),
    checkpoint: Optional[List[str]] = typer.Option(None, "--checkpoint",
                                                   help="Learned model (repeatable; default: the shipped one). "
                                                        "Cross-site: each site uses the first that excluded it."),
    variants: Optional[List[str]] = typer.Option(None, "--variants", help="World variants (worlds protocol)."),
    cache: str = typer.Option("eval_cache", "--cache", help="Rendered test sequences and estimates (resumable)."),
    train_missing: bool = typer.Option(False, "--train-missing",
                                       help="Cross-site: train a small model without each site no checkpoint excludes."),
    library: Optional[List[str]] = typer.Option(None, "--library", help="Site libraries for --train-missing."),
    train_steps: Optional[int] = typer.Option(None, "--train-steps", help="Steps of each --train-missing model."),
    no_sensor: bool = typer.Option(False, "--no-sensor", help="Skip the sensor model (noise, bits, saturation)."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Draw the maps and curves."),
) -> None:
    """Render the protocol's test sequences, run every estimator, write report.json, report.md and figures."""
    from polargeo.eval_sequences import RenderConfig
    from polargeo.evaluate import evaluate as run
    from polargeo.report import rich_progress
    from polargeo.results import read_report

    config = RenderConfig(size=size, spp=spp, frames=frames, sensor=not no_sensor)
    command = shlex.join(["polargeo", *sys.argv[1:]]) if sys.argv and "evaluate" in sys.argv else \
        f"polargeo evaluate --protocol {protocol}"
    bar, cb = rich_progress(protocol, stderr=True)
    with bar:
        path = run(protocol, sites=_names(sites) or None, out=out, days=days, config=config,
                   estimators=_names(estimators) or None, checkpoint=list(checkpoint or ()) or None,
                   variants=_names(variants) or None,
                   cache=cache, train_missing=train_missing, libraries=_names(library), train_steps=train_steps,
                   command=command, figures=figures, progress=cb)
    rep = read_report(path)
    typer.echo(f"wrote {path} ({len(rep['rows'])} rows)")
    for name, s in rep["aggregates"]["overall"].items():
        med = "–" if s["median_km"] is None else f"{s['median_km']:.0f} km"
        rmse = "–" if s["median_rmse_deg"] is None else f"{s['median_rmse_deg']:.2f}°"
        typer.echo(f"  {name:14s} median {med:>9s}  RMSE {rmse:>6s}  n={s['n']} (failed {s['n_failed']})")
    for x in rep["not_run"]:
        typer.echo(f"  not run: {x['estimator']} at {x['site']}: {x['reason']}")
    bugs = [r for r in rep["rows"] if r["status"].startswith("internal error")]
    for r in bugs:
        typer.echo(f"warning: {r['estimator']} on {r['sequence_id']}: {r['status']}; please report it", err=True)


def fit(
    out: str = typer.Option(..., "--out", "-o", help="Correction JSON to write."),
    work: Optional[str] = typer.Option(None, "--work", help="Folder for the cached training renders."),
    waters: Optional[List[str]] = typer.Option(None, "--water", help="Water type(s) (default: all)."),
    exclude_site: Optional[List[str]] = typer.Option(None, "--exclude-site",
                                                     help="Leave out this site's water type (repeatable)."),
    repeats: int = typer.Option(2, "--repeats", help="Random geometries per elevation and water."),
    size: int = typer.Option(64, "--size", help="Image size in pixels (square)."),
    spp: int = typer.Option(64, "--spp", help="Samples per pixel."),
    degree: int = typer.Option(4, "--degree", help="Bernstein degree of the curve."),
    as_json: bool = typer.Option(False, "--json", help="Print the provenance as JSON."),
) -> None:
    """Render training frames (multiple scattering + sky) and fit the mismatch correction."""
    import tempfile

    from polargeo.calibration_fit import fit_mitsuba_correction
    from polargeo.report import rich_progress
    from render.render_frame import check_writable

    check_writable(out)
    folder = Path(work) if work else Path(tempfile.gettempdir()) / "polargeo-eval" / "training"
    folder.mkdir(parents=True, exist_ok=True)
    bar, cb = rich_progress("training")
    with bar:
        corr, _ = fit_mitsuba_correction(out, waters or None, work_dir=folder,
                                         sites_excluded=exclude_site or (), repeats=repeats, size=size,
                                         spp=spp, degree=degree, progress=cb)
    p = {k: v for k, v in corr.provenance.items() if k != "pairs"}
    if as_json:
        typer.echo(json.dumps(p))
        return
    typer.echo(f"wrote {out}: waters {', '.join(p['waters'])} (excluded {p['excluded'] or 'none'}), "
               f"RMS {p['rms_before_deg']:.2f}° -> {p['rms_after_deg']:.2f}°")


def register(app: typer.Typer) -> None:
    app.command("evaluate")(evaluate)
    correction_app.command("fit")(fit)
    app.add_typer(correction_app, name="correction")
