"""``polargeo report``: figures, report.md and the README's results tables from results/*/report.json."""

from __future__ import annotations

import json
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
        from polargeo.results import SCHEMA

        paths = []
        for p in sorted(Path("results").glob("*/report.json")):
            try:            # other tools' report.json files in results/ are not ours to regenerate
                ours = json.loads(p.read_text(encoding="utf-8")).get("schema") == SCHEMA
            except (OSError, ValueError, AttributeError):
                ours = False
            if ours:
                paths.append(str(p.parent))
            else:
                typer.echo(f"skipping {p}: not a polargeo evaluate report", err=True)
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
