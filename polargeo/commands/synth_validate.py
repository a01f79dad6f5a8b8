"""``polargeo synth-validate``: Mitsuba references against the splice synthesizer's frames."""

from __future__ import annotations

import sys
from typing import Optional

import typer


def synth_validate(
    library: str = typer.Option(..., "--library", "-l", help="Library file (its build settings are reused)."),
    out: str = typer.Option("results/synth_validation", "--out", "-o", help="Folder for report.json."),
    figure: Optional[str] = typer.Option("docs/synth_validation.png", "--figure", help="Figure (PNG)."),
    n: int = typer.Option(24, "--n", help="Target (elevation, heading, world) triples (>= 20)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the triples."),
) -> None:
    """Reference renders vs spliced frames, ±2°/±5° neighbours, rotation error, elevation gaps."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from polargeo.synth_validation import validate_synth

    with Progress(TextColumn("triples"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()) as bar:
        task = bar.add_task("", total=n)
        rep = validate_synth(library, out, figure, n, seed, command="polargeo " + " ".join(sys.argv[1:]),
                             progress=lambda i, k: bar.update(task, completed=i))
    s = rep["summary"]
    for k, v in s.items():
        if v:
            typer.echo(f"{k:24s} median {v['median']:.2f}°  mean {v['mean']:.2f}°  (n={v['n']})")
    g = rep["elevation_gap"][0]
    typer.echo(f"|chosen − target| median {g['median_deg']:.3f}°, p99 {g['p99_deg']:.3f}° "
               f"({g['frames_per_degree']:.1f} frames/°); report {out}/report.json")


def register(app: typer.Typer) -> None:
    app.command("synth-validate")(synth_validate)
