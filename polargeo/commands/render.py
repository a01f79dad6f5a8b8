"""``polargeo render``: reference Stokes frames and time-lapse sequences from the Mitsuba scene."""

from __future__ import annotations

import json
from typing import Optional

import typer

from polargeo.commands._options import IMAGE_SIZE, SPP


def render(
    out: str = typer.Option(..., "--out", "-o",
                            help="Output .exr (one frame) or folder (with --sequence)."),
    elevation: Optional[float] = typer.Option(None, "--elevation", help="Sun elevation [°], (0, 90]."),
    azimuth: float = typer.Option(0.0, "--azimuth", help="Sun azimuth from North toward East [°]."),
    lat: Optional[float] = typer.Option(None, "--lat", help="Latitude [°] (with --utc, or --sequence)."),
    lon: Optional[float] = typer.Option(None, "--lon", help="Longitude [°] (with --utc, or --sequence)."),
    utc: Optional[str] = typer.Option(None, "--utc", help="UTC time with a zone, e.g. 2025-12-20T15:00:00Z."),
    site: Optional[str] = typer.Option(None, "--site",
                                       help="One of scenes/sites.toml (gives lat, lon, day and water)."),
    sequence: bool = typer.Option(False, "--sequence", help="Render a day's time-lapse folder."),
    day: Optional[str] = typer.Option(None, "--day", help="Date YYYY-MM-DD for --sequence (its local solar day)."),
    frames: int = typer.Option(64, "--frames", help="Frames over the daylight span (--sequence)."),
    heading: float = typer.Option(0.0, "--heading", help="Camera heading: azimuth of image-up [°]."),
    water: Optional[str] = typer.Option(None, "--water",
                                        help="clear, coastal, turbid or a water .toml (default: the "
                                             "site's water, else clear)."),
    size: int = IMAGE_SIZE,
    spp: int = SPP,
    max_depth: int = typer.Option(64, "--max-depth", help="Path depth; 2 = single scattering."),
    sky: str = typer.Option("rayleigh", "--sky", help="rayleigh, uniform or none."),
    sky_ratio: float = typer.Option(0.1, "--sky-ratio",
                                    help="Diffuse horizontal / direct normal irradiance."),
    depth: float = typer.Option(1.0, "--depth", help="Camera depth below the surface [m]."),
    fov: float = typer.Option(185.0, "--fov", help="Fisheye field of view [°]."),
    ms_filter: Optional[float] = typer.Option(None, "--ms-filter",
                                              help="Multiple-scattering filter width in pixels (default size/32; 0 off)."),
    seed: int = typer.Option(0, "--seed", help="Sampler seed."),
    tilt: float = typer.Option(0.0, "--tilt", help="Nuisance: surface tilt [°, < 45]."),
    tilt_azimuth: float = typer.Option(0.0, "--tilt-azimuth", help="Azimuth the surface tilts toward [°]."),
    occluders: int = typer.Option(0, "--occluders",
                                  help="Dark objects (fish) in the field of view, 0-8 (their layout follows --seed)."),
    cloud_cover: float = typer.Option(0.0, "--cloud-cover",
                                      help="Share of the sky under patchy, unpolarized cloud [0, 1] (rayleigh sky)."),
    spectral: bool = typer.Option(False, "--spectral",
                                  help="Render spectrally (sun, sky, water absorption, the IMX250MZR's QE) "
                                       "into the same QE-weighted monochrome Stokes frame."),
    preview: Optional[str] = typer.Option(None, "--preview", help="Also write an AoP/DoLP PNG."),
    resume: bool = typer.Option(True, "--resume/--no-resume",
                                help="--sequence: keep frames already rendered."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Render a polarization frame (OpenEXR S0..S3) or a day's sequence with Mitsuba.

    The sun comes from --elevation/--azimuth, or from --lat/--lon/--utc
    (or --site/--utc) through the ephemeris.
    """
    from formats.atomic import check_output_file, check_output_folder
    from render.render_frame import render_frame_to_file
    from scenes import load_site

    # Arguments and the output first: nothing is rendered, created or imported for a bad request.
    _check_numbers(elevation, size, spp, frames, sequence)
    if day is not None:
        _check_day(day)
    if utc is not None:
        from physics.utc import parse_utc

        parse_utc(utc)
    if sequence:
        check_output_folder(out)
    else:
        check_output_file(out)
    if preview:
        check_output_file(preview, "--preview")
    s = load_site(site) if site else None
    if s is not None:
        if lat is not None or lon is not None:
            raise ValueError("give either --site or --lat/--lon, not both")
        lat, lon = s.lat, s.lon
        day = day or s.day
    water_name = water or (s.water if s is not None else "clear")
    common = dict(heading_deg=heading, water=water_name, size=size, spp=spp, max_depth=max_depth, sky=sky,
                  sky_ratio=sky_ratio, depth_m=depth, fov_deg=fov, ms_filter_px=ms_filter, seed=seed,
                  surface_tilt_deg=tilt, surface_tilt_azimuth_deg=tilt_azimuth)
    if not 0 <= occluders <= 8:
        raise ValueError(f"--occluders {occluders}: give 0 to 8 occluders")
    if not 0.0 <= cloud_cover <= 1.0 or (cloud_cover > 0 and sky != "rayleigh"):
        raise ValueError(f"--cloud-cover {cloud_cover}: give a share in [0, 1], with --sky rayleigh")
    if occluders:
        common.update(occluder_count=occluders, occluder_seed=seed)
    if cloud_cover:
        common.update(cloud_cover=cloud_cover, cloud_seed=seed)
    if spectral:
        from render.spectral import check_available

        check_available()
        common["spectral"] = True
    if sequence:
        if elevation is not None or utc is not None:
            raise ValueError("--sequence takes a place and a day (--site, or --lat/--lon with --day), "
                             "not --elevation or --utc")
        if lat is None or lon is None or day is None:
            raise ValueError("--sequence needs --site, or --lat, --lon and --day")
        _render_sequence(out, lat, lon, day, frames, resume, as_json, common)
        return
    if elevation is not None:
        if utc is not None or lat is not None or lon is not None:
            raise ValueError("give either --elevation/--azimuth or --lat/--lon/--utc, not both")
        path, attrs = render_frame_to_file(out, sun_elevation_deg=elevation, sun_azimuth_deg=azimuth, **common)
    elif utc is not None:
        if lat is None or lon is None:
            raise ValueError("--utc needs --lat and --lon (or --site)")
        path, attrs = render_frame_to_file(out, utc=utc, lat=lat, lon=lon, **common)
    else:
        raise ValueError("say where the sun is: --elevation (and --azimuth), or --lat --lon --utc")
    if preview:
        from formats import read_frame
        from render.preview import save_preview

        save_preview(preview, read_frame(path).stokes,
                     title=f"elevation {attrs['sun_elevation_deg']:.1f}°, water {attrs['water']}")
    if as_json:
        typer.echo(json.dumps({"out": str(path), **{k: (v if isinstance(v, (int, float, str)) else str(v))
                                                  for k, v in attrs.items()}}))
    else:
        typer.echo(f"wrote {path} (sun elevation {attrs['sun_elevation_deg']:.2f}°, "
                   f"azimuth {attrs['sun_azimuth_deg']:.2f}°, water {attrs['water']})")


def _check_numbers(elevation, size, spp, frames, sequence) -> None:
    import math

    from formats.usable import MIN_FRAME_PX

    if elevation is not None:
        if not math.isfinite(elevation) or elevation > 90.0:
            raise ValueError(f"--elevation {elevation}: a sun elevation is at most 90° (the zenith)")
        if elevation <= 0.0:
            raise ValueError(f"--elevation {elevation}: the sun is at or below the horizon (night); "
                             "give an elevation in (0, 90]")
    if size < MIN_FRAME_PX:
        raise ValueError(f"--size {size}: frames need at least {MIN_FRAME_PX} px a side to carry a sky pattern")
    if spp < 1:
        raise ValueError(f"--spp {spp}: give at least 1 sample per pixel")
    if sequence and frames < 3:
        raise ValueError(f"--frames {frames}: a sequence needs at least 3 frames")


def _check_day(day: str) -> None:
    import datetime as dt

    from physics.utc import parse_utc

    try:
        dt.date.fromisoformat(day)
    except ValueError:
        raise ValueError(f"--day {day!r}: not a date; give YYYY-MM-DD") from None
    parse_utc(f"{day}T12:00:00Z")      # the ephemeris range


def _render_sequence(out, lat, lon, day, frames, resume, as_json, common) -> None:
    from polargeo.report import rich_progress
    from render import render_sequence

    stats = {"rendered": 0, "skipped": 0}
    bar, tick = rich_progress("rendering", transient=as_json, disable=as_json)
    with bar:
        def progress(i, n, skipped):
            stats["skipped" if skipped else "rendered"] += 1
            tick("frames", i, n)

        path = render_sequence(out, lat=lat, lon=lon, day=day, n_frames=frames, resume=resume,
                               progress=progress, **common)
    if as_json:
        typer.echo(json.dumps({"sequence": str(path), "lat": lat, "lon": lon, "day": day, **stats}))
    else:
        typer.echo(f"wrote {path} ({stats['rendered']} frames rendered, {stats['skipped']} kept)")


def register(app: typer.Typer) -> None:
    app.command("render")(render)
