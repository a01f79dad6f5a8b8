"""``polargeo locate``: where was this sequence recorded? (GeoJSON, docs/design.md)."""

from __future__ import annotations

import json
from typing import Optional

import typer

from polargeo.commands._options import CORRECTION, WATER_CURVE


def _region(text: Optional[str]):
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != 4:
        raise ValueError(f"--region {text!r}: give lat_min,lat_max,lon_min,lon_max in degrees")
    return tuple(vals)


def locate(
    sequence: str = typer.Argument(..., help="Sequence folder (sequence.json + frames)."),
    method: str = typer.Option("analytic", "--method", help="Elevation estimator: analytic."),
    as_json: bool = typer.Option(False, "--json", help="Print the GeoJSON Feature."),
    out: Optional[str] = typer.Option(None, "--out", "-o", help="Write the GeoJSON estimate here (atomically)."),
    correction: Optional[str] = CORRECTION,
    water: Optional[str] = WATER_CURVE,
    bias_model: str = typer.Option("none", "--bias-model",
                                   help="none, or cot: the solver absorbs a β·cot(elevation) bias."),
    region: Optional[str] = typer.Option(None, "--region", help="Prior box lat_min,lat_max,lon_min,lon_max [°]."),
    sigma_floor: float = typer.Option(0.5, "--sigma-floor", help="Added in quadrature to each frame's sigma [°]."),
) -> None:
    """Estimate latitude and longitude from a day of polarization frames and their UTC times."""
    from polargeo.locate import locate_sequence, write_geojson

    if bias_model not in ("none", "cot"):
        raise ValueError(f"--bias-model {bias_model!r}: choose none or cot")
    result = locate_sequence(sequence, method=method, correction=correction, water=water,
                             bias_model=None if bias_model == "none" else bias_model, region=_region(region),
                             sigma_floor_deg=sigma_floor)
    if out:
        write_geojson(out, result)
    g = result.geolocation
    if as_json:
        typer.echo(json.dumps(result.to_geojson()))
        return
    typer.echo(f"lat {g.lat_deg:.4f}  lon {g.lon_deg:.4f}  ({result.method})")
    typer.echo(f"sigma_ns_km {g.ellipse.sigma_ns_km:.1f}  sigma_ew_km {g.ellipse.sigma_ew_km:.1f}  "
               f"(CRLB {g.crlb_ellipse.sigma_ns_km:.1f} / {g.crlb_ellipse.sigma_ew_km:.1f})")
    if g.second is not None:
        typer.echo(f"second mode lat {g.second.lat_deg:.4f} lon {g.second.lon_deg:.4f} "
                   f"(cost {g.second.cost:.1f} vs {g.cost:.1f}){'  AMBIGUOUS' if g.ambiguous else ''}")
    if g.ill_posed:
        typer.echo("ill-posed: " + "; ".join(g.reasons))
    if result.error_km is not None:
        typer.echo(f"error_km {result.error_km:.1f}  elevation_rmse_deg {result.elevation_rmse_deg:.3f}")


def register(app: typer.Typer) -> None:
    app.command("locate")(locate)
