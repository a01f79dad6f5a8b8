"""``polargeo report``: figures, report.md and the README's results tables from results/*/report.json."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer


def report(
    paths: Optional[List[str]] = typer.Argument(None, help="Results folders or report.json files "
                                                           "(default: every results/*/report.json)."),
    readme: str = typer.Option("README.md", "--readme", help="README whose <!-- results:FOLDER --> blocks to "
                                                            "regenerate ('' for none)."),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Draw the maps, error and curve figures."),
) -> None:
    """Regenerate each results folder's figures and report.md, and the README tables, from report.json."""
    from formats import InputError
    from polargeo.results_md import build_reports

    if not paths:
        paths = [str(p.parent) for p in sorted(Path("results").glob("*/report.json"))]
        if not paths:
            raise InputError("results/", "no */report.json here", "run `polargeo evaluate` first, or name a folder")
    out = build_reports(paths, readme or None, figures=figures)
    for f in out["written"]:
        typer.echo(f"wrote {f}")
    if out["readme"]:
        typer.echo(f"updated {readme}: {', '.join(out['readme'])}")
    for name in out["skipped"]:
        typer.echo(f"{readme} has no <!-- results:{name} --> block; table not placed", err=True)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
