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
    method: str = typer.Option("robust", "--method",
                               help="robust, analytic, learned, learned_curve, fused; comma-separated for several, "
                                    "'both' = learned,learned_curve, 'all' = every method."),
    checkpoint: Optional[str] = typer.Option(None, "--checkpoint",
                                             help="Learned model (default: the shipped checkpoint)."),
    as_json: bool = typer.Option(False, "--json", help="Print the GeoJSON Feature."),
    out: Optional[str] = typer.Option(None, "--out", "-o", help="Write the GeoJSON estimate here (atomically)."),
    correction: Optional[str] = CORRECTION,
    water: Optional[str] = WATER_CURVE,
    bias_model: str = typer.Option("none", "--bias-model",
                                   help="none, or cot: the solver absorbs a β·cot(elevation) bias."),
    region: Optional[str] = typer.Option(None, "--region", help="Prior box lat_min,lat_max,lon_min,lon_max [°]."),
    sigma_floor: float = typer.Option(0.5, "--sigma-floor", help="Added in quadrature to each frame's sigma [°]."),
    sun_track: str = typer.Option("auto", "--sun-track",
                                  help="auto: check the position against the sun's azimuth track the frames measured "
                                       "(a camera that does not turn) and re-solve in the basin it agrees with; off."),
    camera_tilt: Optional[float] = typer.Option(
        None, "--camera-tilt", help="The camera's measured lean from the vertical [°] (an inclinometer), under a "
                                    "level surface; robust and fused only. Default: the camera looks straight up."),
    camera_tilt_azimuth: float = typer.Option(
        0.0, "--camera-tilt-azimuth", help="Toward which azimuth the camera leans, from its heading (image up), "
                                           "clockwise seen from above [°]."),
) -> None:
    """Estimate latitude and longitude from a day of polarization frames and their UTC times."""
    from formats.atomic import check_output_file
    from polargeo.kernel_store import use_compilation_cache_folder
    from polargeo.elevation_curve import check_camera_tilt
    from polargeo.locate import check_locate_options, locate_sequence, parse_methods, write_geojson

    # Every argument and the output path are checked before any file is read or fitted.
    methods = parse_methods(method)
    if bias_model not in ("none", "cot"):
        raise ValueError(f"--bias-model {bias_model!r}: choose none or cot")
    box = _region(region)
    check_locate_options(sigma_floor_deg=sigma_floor, region=box, sun_track=sun_track)
    tilt = None if camera_tilt is None else (camera_tilt, camera_tilt_azimuth)
    for m in methods:
        check_camera_tilt(tilt, m in ("robust", "fused"))
    if out:
        check_output_file(out)
    use_compilation_cache_folder()      # traced kernels kept beside the JAX cache: a second call skips tracing
    results = [locate_sequence(sequence, method=m, correction=correction, water=water,
                               bias_model=None if bias_model == "none" else bias_model, region=box,
                               sigma_floor_deg=sigma_floor, checkpoint=checkpoint, sun_track=sun_track,
                               camera_tilt=tilt)
               for m in methods]
    if out:
        write_geojson(out, results if len(results) > 1 else results[0])
    for result in results:
        c = result.calibration
        if c is not None and c.model_mismatch:
            typer.echo(f"polargeo: warning: {result.source}: the elevation model does not fit these frames "
                       f"({'; '.join(c.reasons)}); the position may be off by more than its ellipse", err=True)
        for note in result.notes:
            typer.echo(f"polargeo: note: {note}", err=True)
    if as_json:
        feats = [r.to_geojson() for r in results]
        typer.echo(json.dumps(feats[0] if len(feats) == 1 else {"type": "FeatureCollection", "features": feats}))
        return
    for result in results:
        _print(result)


def _print(result) -> None:
    g = result.geolocation
    c = result.calibration
    typer.echo(f"lat {result.lat_deg:.4f}  lon {result.lon_deg:.4f}  ({result.method})")
    if result.head is not None:
        typer.echo(f"the learned head gives no ellipse; its curve through the solver: lat {g.lat_deg:.4f} "
                   f"lon {g.lon_deg:.4f}")
    else:
        e = g.ellipse if c is None else c.ellipse
        typer.echo(f"sigma_ns_km {e.sigma_ns_km:.1f}  sigma_ew_km {e.sigma_ew_km:.1f}  "
                   f"(CRLB {g.crlb_ellipse.sigma_ns_km:.1f} / {g.crlb_ellipse.sigma_ew_km:.1f})")
        if g.second is not None:
            typer.echo(f"second mode lat {g.second.lat_deg:.4f} lon {g.second.lon_deg:.4f} "
                       f"(cost {g.second.cost:.1f} vs {g.cost:.1f}){'  AMBIGUOUS' if g.ambiguous else ''}")
        if g.ill_posed:
            typer.echo("ill-posed: " + "; ".join(g.reasons))
    t = result.sun_track
    if t is not None:
        if t["misfit_deg"] is None:
            typer.echo(f"sun track: not checked ({t['n_frames']} frames with an azimuth)")
        else:
            moved = "" if t["status"] != "resolved" else (f"; moved from lat {t['elevation_only']['lat']:.4f} "
                                                          f"lon {t['elevation_only']['lon']:.4f}, whose track "
                                                          f"misfit was {t['elevation_only']['misfit_deg']:.1f}°")
            typer.echo(f"sun track: {t['status']} (misfit {t['misfit_deg']:.1f}°, camera image-up azimuth "
                       f"{t['camera_azimuth_deg']:.1f}°{moved})")
    if result.curve.nuisances:
        typer.echo("nuisances " + "  ".join(f"{k} {v:.3g}" for k, v in result.curve.nuisances.items()))
    if result.error_km is not None:
        typer.echo(f"error_km {result.error_km:.1f}  elevation_rmse_deg {result.elevation_rmse_deg:.3f}")


def register(app: typer.Typer) -> None:
    app.command("locate")(locate)
