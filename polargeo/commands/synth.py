"""``polargeo synth``: spliced sequences from site libraries, as sequence folders."""

from __future__ import annotations

from typing import List, Optional

import typer


def synth(
    library: List[str] = typer.Option(..., "--library", "-l", help="Library file(s) (repeatable)."),
    out: str = typer.Option(..., "--out", "-o", help="Output folder (seq_NNNNN/ sequence folders)."),
    n: int = typer.Option(10, "--n", help="Number of sequences."),
    seed: int = typer.Option(0, "--seed", help="Stream seed."),
    exclude_sites: Optional[List[str]] = typer.Option(None, "--exclude-sites",
                                                      help="Held-out sites (repeatable or comma list)."),
    region: Optional[str] = typer.Option(None, "--region", help="lat_min,lat_max,lon_min,lon_max [°] (default: globe)."),
    max_gap: float = typer.Option(1.0, "--max-gap", help="Largest |library − target| elevation [°]."),
    on_gap: str = typer.Option("mask", "--on-gap", help="mask (drop the sample) or error."),
) -> None:
    """Synthesize sequences by the paper's splice procedure (resumable: finished folders are kept)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from formats import InputError
    from synth import SequenceStream, SynthConfig, synthesize_folders

    excl = tuple(s.strip() for e in (exclude_sites or []) for s in e.split(",") if s.strip())
    reg = None
    if region:
        try:
            reg = tuple(float(x) for x in region.split(","))
        except ValueError:
            raise InputError("--region", f"{region!r} is not four numbers", "give lat_min,lat_max,lon_min,lon_max") from None
    cfg = SynthConfig(exclude_sites=excl, region=reg, max_gap_deg=max_gap, on_gap=on_gap)
    stream = SequenceStream(library, cfg, seed)
    with Progress(TextColumn("sequences"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()) as bar:
        task = bar.add_task("", total=n)
        synthesize_folders(stream, out, n, progress=lambda i, k, done: bar.update(task, completed=i + 1))
    typer.echo(f"wrote {n} sequences to {out}")


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
