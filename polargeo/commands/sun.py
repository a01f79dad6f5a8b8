"""``polargeo sun``: apparent solar elevation and azimuth at a place and UTC time."""

from __future__ import annotations

import json

import typer


def sun(
    lat: float = typer.Option(..., "--lat", help="Geodetic latitude [°], north positive."),
    lon: float = typer.Option(..., "--lon", help="Longitude [°], east positive."),
    utc: str = typer.Option(..., "--utc",
                            help="ISO 8601 time with a zone, e.g. 2025-12-20T15:00:00Z."),
    height_m: float = typer.Option(0.0, "--height-m",
                                   help="Height above the WGS84 ellipsoid, in metres."),
    astropy: bool = typer.Option(False, "--astropy", help="Use the Astropy reference (slow)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Print the sun's topocentric elevation and azimuth [°].

    No refraction; azimuth from north toward east. The fast SPA path by
    default, the Astropy reference with --astropy.
    """
    import jax
    import numpy as np

    from physics import ephemeris
    from physics.utc import format_utc, parse_utc

    t = parse_utc(utc)   # ValueError (exit 2) for a stamp without a zone
    if astropy:
        from physics import sun_position_astropy

        el, az = sun_position_astropy(t, lat, lon, height_m)
        method = "astropy"
    else:
        with jax.enable_x64(True):   # one evaluation: float64 costs nothing
            el, az = ephemeris.sun_position(t, lat, lon, height_m)
            el, az = np.asarray(el), np.asarray(az)
        method = "spa-fast"
    out = {"utc": format_utc(t), "lat": lat, "lon": lon, "height_m": height_m,
           "elevation_deg": float(np.asarray(el)), "azimuth_deg": float(np.asarray(az)),
           "method": method}
    if as_json:
        typer.echo(json.dumps(out))
    else:
        typer.echo(f"elevation_deg {out['elevation_deg']:.4f}")
        typer.echo(f"azimuth_deg   {out['azimuth_deg']:.4f}")


def register(app: typer.Typer) -> None:
    app.command("sun")(sun)
