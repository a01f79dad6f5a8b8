"""``polargeo info``: versions and platform facts a bug report needs."""

from __future__ import annotations

import json
import os
import platform

import typer


def info(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """Print versions of polargeo and its numerical stack, and the LLVM used by Mitsuba."""
    from polargeo.report import package_versions

    out = {"python": platform.python_version(), **package_versions()}
    out["DRJIT_LIBLLVM_PATH"] = os.environ.get("DRJIT_LIBLLVM_PATH")
    if as_json:
        typer.echo(json.dumps(out))
    else:
        for k, v in out.items():
            typer.echo(f"{k:20s} {v}")


def register(app: typer.Typer) -> None:
    app.command("info")(info)
