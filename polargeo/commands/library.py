"""``polargeo library``: build, merge, ingest and inspect site libraries (frames + worlds)."""

from __future__ import annotations

import json
from typing import List, Optional

import typer

library_app = typer.Typer(help="Site libraries: aop3 frames with their sun, site and world (HDF5).",
                          no_args_is_help=True)


def _progress(label: str):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn(label + " {task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), transient=False)


def _sites(site: str) -> list[str]:
    from scenes import list_sites

    return list_sites() if site.strip().lower() == "all" else [s.strip() for s in site.split(",") if s.strip()]


@library_app.command("build")
def build(
    site: str = typer.Option(..., "--site", help="A site of scenes/sites.toml, a comma list, or 'all'."),
    days: int = typer.Option(2, "--days", help="Days per site (drawn from the site's capture months)."),
    out: Optional[str] = typer.Option(None, "--out", "-o", help="Library file (default libraries/<site>.h5)."),
    shard: Optional[str] = typer.Option(None, "--shard", help="i/N: build only clips i, i+N, ... (array jobs)."),
    size: int = typer.Option(64, "--size", help="Stored frame size [px]."),
    spp: int = typer.Option(32, "--spp", help="Samples per pixel."),
    max_depth: int = typer.Option(64, "--max-depth", help="Path depth (2 = single scattering)."),
    step: float = typer.Option(10.0, "--step-min", help="Minutes between frames."),
    clip_frames: int = typer.Option(6, "--clip-frames", help="Frames per clip (one heading and world each)."),
    seed: int = typer.Option(0, "--seed", help="Seed of days, headings, worlds and render noise."),
    sensor: bool = typer.Option(True, "--sensor/--no-sensor", help="Apply the world's sensor model."),
    spectral: bool = typer.Option(False, "--spectral", help="Render the frames spectrally (QE-weighted)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Render a site's dawn-to-dusk clips over worlds drawn from its prior (resumable)."""
    from pathlib import Path

    from render.library_build import BuildConfig, build_library, parse_shard

    names = _sites(site)
    shard_t = parse_shard(shard)
    out_path = Path(out) if out else Path("libraries") / f"{'all' if len(names) > 1 else names[0]}.h5"
    if out is None:
        out_path.parent.mkdir(exist_ok=True)
    cfg = BuildConfig(size=size, spp=spp, max_depth=max_depth, frame_step_min=step, clip_frames=clip_frames,
                      seed=seed, sensor=sensor, spectral=spectral)
    with _progress("clips") as bar:
        task = bar.add_task("", total=None)

        def progress(name, i, n, skipped):
            bar.update(task, total=n, completed=i, description=f"{name}{' (kept)' if skipped else ''}")

        res = build_library(names, days, out_path, cfg, shard=shard_t, progress=progress)
    if as_json:
        typer.echo(json.dumps(res))
    else:
        typer.echo(f"clips {res['clips']} (rendered {res['rendered']}, kept {res['skipped']}); parts in {res['parts']}")
        typer.echo(f"wrote {res['merged']}" if res["merged"] else
                   "not merged yet: when every shard is done run  polargeo library merge "
                   f"{res['parts']} --out {out_path}")


@library_app.command("merge")
def merge(
    inputs: List[str] = typer.Argument(..., help="Library files or parts folders."),
    out: str = typer.Option(..., "--out", "-o", help="Merged library file."),
) -> None:
    """Merge libraries or build parts into one library file (atomic)."""
    from render.library_build import merge_parts

    with _progress("merge") as bar:
        task = bar.add_task("", total=None)
        path = merge_parts(inputs, out, progress=lambda i, n: bar.update(task, total=n, completed=i))
    typer.echo(f"wrote {path}")


@library_app.command("ingest")
def ingest(
    seq: str = typer.Argument(..., help="A sequence folder (e.g. from polargeo ingest)."),
    site: str = typer.Option(..., "--site", help="Site name (scenes/sites.toml, or any name with --lat/--lon)."),
    library: str = typer.Option(..., "--library", "-l", help="Library file to create or extend."),
    lat: Optional[float] = typer.Option(None, "--lat", help="Latitude [°] for a site not in sites.toml."),
    lon: Optional[float] = typer.Option(None, "--lon", help="Longitude [°] for a site not in sites.toml."),
) -> None:
    """Add a real sequence's frames to a library (sun from the ephemeris; world and heading unknown)."""
    from render.library_ingest import ingest_sequence

    res = ingest_sequence(seq, library, site, lat=lat, lon=lon)
    typer.echo(f"added {res['added']} frames of {res['site']} to {res['library']} ({res['n_frames']} frames)")


@library_app.command("info")
def info(
    path: str = typer.Argument(..., help="Library file."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Frames per site, elevation range, worlds and size of a library."""
    from formats.library import library_info

    d = library_info(path)
    if as_json:
        typer.echo(json.dumps(d))
        return
    typer.echo(f"{d['path']}: {d['n_frames']} frames {d['size'][0]}x{d['size'][1]} {d['dtype']}, "
               f"{d['n_worlds']} worlds, {d['n_clips']} clips, {d['bytes'] / 1e6:.1f} MB")
    if d["elevation_deg"]:
        typer.echo(f"sun elevation {d['elevation_deg'][0]:.1f}°–{d['elevation_deg'][1]:.1f}°")
    for s, n in d["frames_per_site"].items():
        typer.echo(f"  {s:14s} {n}")


def register(app: typer.Typer) -> None:
    app.add_typer(library_app, name="library")
