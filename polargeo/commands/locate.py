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
    from formats.atomic import check_output_file
    from polargeo.locate import METHODS, check_locate_options, locate_sequence, write_geojson

    # Every argument and the output path are checked before any file is read or fitted.
    if method not in METHODS:
        raise ValueError(f"--method {method!r}: unknown method; available {', '.join(METHODS)}")
    if bias_model not in ("none", "cot"):
        raise ValueError(f"--bias-model {bias_model!r}: choose none or cot")
    box = _region(region)
    check_locate_options(sigma_floor_deg=sigma_floor, region=box)
    if out:
        check_output_file(out)
    result = locate_sequence(sequence, method=method, correction=correction, water=water,
                             bias_model=None if bias_model == "none" else bias_model, region=box,
                             sigma_floor_deg=sigma_floor)
    if out:
        write_geojson(out, result)
    g = result.geolocation
    c = result.calibration
    if c is not None and c.model_mismatch:
        typer.echo(f"polargeo: warning: {result.source}: the elevation model does not fit these frames "
                   f"({'; '.join(c.reasons)}); the position may be off by more than its ellipse", err=True)
    if as_json:
        typer.echo(json.dumps(result.to_geojson()))
        return
    typer.echo(f"lat {g.lat_deg:.4f}  lon {g.lon_deg:.4f}  ({result.method})")
    e = g.ellipse if c is None else c.ellipse
    typer.echo(f"sigma_ns_km {e.sigma_ns_km:.1f}  sigma_ew_km {e.sigma_ew_km:.1f}  "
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
