"""Options shared by several commands, declared once."""

from __future__ import annotations

import typer

CORRECTION = typer.Option(None, "--correction",
                          help="Model-mismatch correction file (JSON written by polargeo fit --train-correction).")
WATER_CURVE = typer.Option(None, "--water",
                           help="Use this water's curve of the correction; auto: the training water nearest in "
                                "DoLP contrast (a correction that stores no contrast is refused).")

IMAGE_SIZE = typer.Option(64, "--size", help="Image size in pixels (square).")
SPP = typer.Option(64, "--spp", help="Samples per pixel.")

__all__ = ["CORRECTION", "IMAGE_SIZE", "SPP", "WATER_CURVE"]
