"""``polargeo demo``: the main job end to end on a shipped default."""

from __future__ import annotations

import json
from typing import Optional

import typer

from polargeo.commands._options import CORRECTION


def demo(
    out: str = typer.Option("demo_out", "--out", "-o", help="Output folder."),
    site: str = typer.Option("florida_keys", "--site", help="A site of scenes/sites.toml."),
    day: Optional[str] = typer.Option(None, "--day", help="Date YYYY-MM-DD, its local solar day (default: the site's)."),
    water: Optional[str] = typer.Option(None, "--water", help="Water type (default: the site's)."),
    frames: int = typer.Option(64, "--frames", help="Frames over the daylight span."),
    size: int = typer.Option(64, "--size", help="Image size [px]."),
    spp: int = typer.Option(64, "--spp", help="Samples per pixel."),
    correction: Optional[str] = CORRECTION,
    no_correction: bool = typer.Option(False, "--no-correction", help="Locate without a mismatch correction."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Render a day under water at a paper site (Mitsuba, multiple scattering), then locate it."""
    from polargeo.demo import run_demo
    from polargeo.report import rich_progress

    bar, tick = rich_progress("rendering", transient=True, stderr=True)
    with bar:
        def progress(i: int, n: int, skipped: bool) -> None:
            tick("frames", i, n)

        r = run_demo(out, site=site, day=day, water=water, n_frames=frames, size=size, spp=spp,
                     correction=None if no_correction else (correction or "shipped"), progress=progress)
    if as_json:
        typer.echo(json.dumps(r.to_dict()))
        return
    typer.echo(f"site        {r.site} ({r.water} water, {r.day})")
    typer.echo(f"truth       lat {r.truth_lat:.4f}  lon {r.truth_lon:.4f}")
    typer.echo(f"estimate    lat {r.lat:.4f}  lon {r.lon:.4f}  "
               f"(sigma N-S {r.sigma_ns_km:.0f} km, E-W {r.sigma_ew_km:.0f} km)")
    typer.echo(f"error       {r.error_km:.1f} km (WGS84 geodesic); elevation RMSE {r.elevation_rmse_deg:.2f}°"
               + ("" if r.correction is None else f"  [mismatch correction: {r.water} curve]"))
    if r.uncorrected_error_km is not None:
        typer.echo(f"uncorrected {r.uncorrected_error_km:.1f} km; elevation RMSE "
                   f"{r.uncorrected_elevation_rmse_deg:.2f}° (the single-scattering model's bias)")
    typer.echo(f"wrote       {r.sequence}/ (frames + sequence.json), {r.geojson}, {r.plot}")


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
