"""``polargeo preview``: PNG previews of the water types (the README figure)."""

from __future__ import annotations

from pathlib import Path

import typer


def preview(
    water_types: Path = typer.Option(Path("docs/water_types.png"), "--water-types",
                                     help="Output PNG comparing the water types."),
    elevation: float = typer.Option(45.0, help="Sun elevation [°]."),
    azimuth: float = typer.Option(30.0, help="Sun azimuth from North [°] (heading 0)."),
    size: int = typer.Option(96, min=8, help="Frame size [px]."),
    spp: int = typer.Option(256, min=1, help="Samples per pixel."),
    sky: str = typer.Option("rayleigh", help="Sky model of the renders."),
) -> None:
    """Render the model and each water type at one sun: AoP on top, DoLP below."""
    from render import water_types_figure

    out = water_types_figure(water_types, elevation, azimuth, size, spp, sky)
    typer.echo(f"wrote {out}")


def register(app: typer.Typer) -> None:
    app.command("preview")(preview)
