"""``polargeo demo``: the main job end to end on a shipped default."""

from __future__ import annotations

import json
from typing import Optional

import typer

from polargeo.commands._options import IMAGE_SIZE, SPP


def demo(
    out: str = typer.Option("demo_out", "--out", "-o", help="Output folder."),
    site: str = typer.Option("florida_keys", "--site", help="A site of scenes/sites.toml."),
    day: Optional[str] = typer.Option(None, "--day", help="Date YYYY-MM-DD, its local solar day (default: the site's)."),
    water: Optional[str] = typer.Option(None, "--water",
                                        help="Water to render (default: the site's); never given to an estimator."),
    frames: int = typer.Option(64, "--frames", help="Frames over the daylight span."),
    size: int = IMAGE_SIZE,
    spp: int = SPP,
    method: Optional[str] = typer.Option(None, "--method", help="Estimators (as `locate --method`; default: all)."),
    checkpoint: Optional[str] = typer.Option(None, "--checkpoint", help="Learned model (default: the shipped one)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Render a day under water at a paper site (Mitsuba, multiple scattering), then locate it with every estimator."""
    from polargeo.demo import run_demo
    from polargeo.locate import parse_methods
    from polargeo.report import rich_progress

    methods = None if method is None else tuple(parse_methods(method))
    bar, tick = rich_progress("rendering", transient=True, stderr=True)
    with bar:
        def progress(i: int, n: int, skipped: bool) -> None:
            tick("frames", i, n)

        r = run_demo(out, site=site, day=day, water=water, n_frames=frames, size=size, spp=spp,
                     methods=methods, checkpoint=checkpoint, progress=progress)
    if as_json:
        typer.echo(json.dumps(r.to_dict()))
        return
    typer.echo(f"site        {r.site} ({r.day}; rendered in {r.water} water, which no estimator is told)")
    typer.echo(f"truth       lat {r.truth_lat:.4f}  lon {r.truth_lon:.4f}")
    for m in r.methods:
        sig = "no ellipse (learned head)" if m.sigma_ns_km is None else \
            f"sigma N-S {m.sigma_ns_km:.0f} km, E-W {m.sigma_ew_km:.0f} km"
        typer.echo(f"{m.method:<14}lat {m.lat:8.4f}  lon {m.lon:9.4f}  error {m.error_km:7.1f} km  "
                   f"elevation RMSE {m.elevation_rmse_deg:5.2f}°  ({sig})")
    if r.skipped:
        typer.echo(f"not run     {', '.join(r.skipped)} (no learned checkpoint)")
    typer.echo(f"wrote       {r.sequence}/ (frames + sequence.json), {r.geojson}, {r.plot}")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
