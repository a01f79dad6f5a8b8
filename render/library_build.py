"""Build site libraries from Mitsuba renders: dawn-to-dusk clips over a distribution of worlds.

A site's library is a set of *clips*. Days are drawn from the site's
capture months (``scenes/sites.toml``); each day's daylight is covered by
frames ``frame_step_min`` apart (from a random phase after sunrise, sun
above ``min_elevation_deg``), cut into clips of ``clip_frames`` consecutive
frames. Every clip has one random heading and one world drawn from the
site's prior (:mod:`scenes.worlds`), both from a generator seeded by (seed,
site, clip), so a clip is the same whatever the sharding or the order of
the build. Every frame stores the world it was rendered in; world fields
the renderer cannot render yet are stored at their neutral values (what
was rendered), never at the drawn ones.

Resumable and shardable: each clip is written as its own small library
file (atomic) in ``<out>.parts/``; a finished part whose recorded build key
matches is skipped; shard ``i/N`` builds the clips whose ordinal is ``i``
mod ``N``; :func:`merge_parts` concatenates the parts into ``out`` (atomic).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from formats import InputError
from formats.library import META_FIELDS, Library, LibraryChunk, LibraryError, merge_libraries, write_library
from render.settings import FrameConfig
from scenes import load_site
from scenes.worlds import WORLD_FIELDS, OccludersAndClouds, World, clip_rng, load_prior, world_defaults

__all__ = ["BuildConfig", "ClipSpec", "plan_clips", "build_library", "merge_parts", "parts_dir",
           "parse_shard", "render_clip", "render_world_frame", "unrendered_world_fields",
           "world_render_kwargs"]

#: World field -> RenderRequest field. Fields whose request field does not exist are not rendered.
_RENDER_FIELDS = {"sky_ratio": "sky_ratio", "depth_m": "depth_m", "tilt_deg": "surface_tilt_deg",
                  "tilt_azimuth_deg": "surface_tilt_azimuth_deg", "sky_dolp_max": "sky_dolp_max",
                  "overcast_fraction": "overcast_fraction", "sun_dimming": "sun_dimming",
                  "wind_speed_m_s": "wind_speed_m_s",
                  **{f.name: f.name for f in dataclasses.fields(OccludersAndClouds)}}


def _request_fields() -> set[str]:
    from render.render_frame import RenderRequest

    return {f.name for f in dataclasses.fields(RenderRequest)}


@dataclasses.dataclass(frozen=True)
class BuildConfig(FrameConfig):
    """How frames are rendered (:class:`render.settings.FrameConfig`) and clips cut (recorded in every part)."""

    frame_step_min: float = 10.0
    clip_frames: int = 6
    min_elevation_deg: float = 2.0
    dtype: str = "float16"


@dataclasses.dataclass(frozen=True)
class ClipSpec:
    """One clip: its frames' UTC times, its heading and its world."""

    site: str
    clip_id: int
    date: str
    utc_s: tuple[float, ...]
    heading_deg: float
    world: World

    def key(self, config: BuildConfig) -> str:
        cfg = dataclasses.asdict(config)
        if not cfg["spectral"]:        # off, it leaves the keys of older builds as they were
            del cfg["spectral"]
        return json.dumps({"config": cfg, "site": self.site, "clip": self.clip_id,
                           "utc_s": [round(t, 3) for t in self.utc_s], "heading": round(self.heading_deg, 9),
                           "world": self.world.key()}, sort_keys=True)


def parse_shard(text: str | None) -> tuple[int, int]:
    """``"i/N"`` → (i, N) with 0 <= i < N; None → (0, 1)."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise InputError("--shard", f"{text!r} is not i/N", "give e.g. --shard 0/4") from None
    if not (n >= 1 and 0 <= i < n):
        raise InputError("--shard", f"{text!r}: need 0 <= i < N", "give e.g. --shard 0/4")
    return i, n


def _day_dates(site, n_days: int, seed: int) -> list[str]:
    year = int(site.day[:4])
    out = []
    for d in range(int(n_days)):
        rng = np.random.default_rng([int(seed), zlib.crc32(site.name.encode()), d, 0x0DA7])
        month = int(rng.choice(site.months))
        first = np.datetime64(f"{year:04d}-{month:02d}-01")
        nxt = np.datetime64(f"{year + (month == 12):04d}-{month % 12 + 1:02d}-01")
        n = int((nxt - first) / np.timedelta64(1, "D"))
        out.append(str(first + np.timedelta64(int(rng.integers(0, n)), "D")))
    return out


def _elevations(utc_s: np.ndarray, lat: float, lon: float) -> np.ndarray:
    import jax

    from physics.ephemeris import sun_position

    t = (np.asarray(utc_s) * 1e9).astype("int64").astype("datetime64[ns]")
    with jax.enable_x64(True):
        el, _ = sun_position(t, float(lat), float(lon))
        return np.asarray(el, dtype=np.float64)


def plan_clips(site_name: str, days: int, config: BuildConfig = BuildConfig()) -> list[ClipSpec]:
    """Every clip of ``days`` days at a site (deterministic in ``config.seed``)."""
    from physics.trajectory import daylight
    from render.sequence import SUN_CLEARANCE_DEG

    try:
        site = load_site(site_name)
    except ValueError as exc:
        raise InputError("--site", str(exc)) from None
    if int(days) < 1:
        raise InputError("--days", f"must be >= 1 (got {days})")
    prior = load_prior(site.name)
    step = float(config.frame_step_min) * 60.0
    clips: list[ClipSpec] = []
    for d, date in enumerate(_day_dates(site, days, config.seed)):
        day = daylight(site.lat, site.lon, date)
        if str(day.kind) == "polar_night":
            continue
        t0 = float((day.start - np.datetime64("1970-01-01T00:00:00", "ns")) / np.timedelta64(1, "s"))
        t1 = float((day.end - np.datetime64("1970-01-01T00:00:00", "ns")) / np.timedelta64(1, "s"))
        phase = np.random.default_rng([int(config.seed), zlib.crc32(site.name.encode()), d, 0xFA5E]).uniform(0, step)
        times = np.arange(t0 + phase, t1, step)
        el = _elevations(times, site.lat, site.lon)
        keep = el >= config.min_elevation_deg
        times, el = times[keep], el[keep]
        for k in range(0, len(times), int(config.clip_frames)):
            clip_id = d * 1000 + k // int(config.clip_frames)
            rng = clip_rng(config.seed, site.name, clip_id)
            heading = float(rng.uniform(0.0, 360.0))
            world = prior.sample(rng)
            # a tilted surface hides a sun lower than the tilt: keep the sun clear of it
            sel = slice(k, k + int(config.clip_frames))
            ok = el[sel] >= world.tilt_deg + SUN_CLEARANCE_DEG
            if not ok.any():
                continue
            clips.append(ClipSpec(site=site.name, clip_id=clip_id, date=date,
                                  utc_s=tuple(float(x) for x in times[sel][ok]),
                                  heading_deg=heading, world=world))
    return clips


def world_render_kwargs(world: World) -> dict[str, float]:
    """The :func:`render.render_frame.render_frame` keywords of the world fields the renderer applies."""
    have = _request_fields()
    return {r: float(getattr(world, k)) for k, r in _RENDER_FIELDS.items() if r in have}


def unrendered_world_fields(world: World) -> list[str]:
    """World fields that differ from the default world but that the renderer cannot apply."""
    have = _request_fields()
    base = World()
    return [k for k, r in _RENDER_FIELDS.items() if r not in have and getattr(world, k) != getattr(base, k)]


def _rendered_world(world: World) -> World:
    """The world with the fields the renderer cannot apply set to their neutral (rendered) values."""
    have = _request_fields()
    neutral = World()
    repl = {k: getattr(neutral, k) for k, r in _RENDER_FIELDS.items() if r not in have}
    return dataclasses.replace(world, **repl)


def render_world_frame(world: World, config: BuildConfig, seed: int, *, heading_deg: float,
                       sun_elevation_deg: float | None = None, sun_azimuth_deg: float | None = None,
                       utc: str | None = None, lat: float | None = None, lon: float | None = None):
    """Render one frame of ``world`` (Mitsuba, then the sensor model) as aop3 [3, H, W].

    The sun comes from (elevation, azimuth) or from (utc, lat, lon).
    Returns (aop3, header attributes of :func:`render.render_frame.render_frame`).
    """
    from render.render_frame import render_frame
    from render.sensor import apply_sensor
    from synth.aop3 import aop3_from_stokes, image_circle

    world = _rendered_world(world)
    extra = world_render_kwargs(world)
    sun = (dict(utc=utc, lat=lat, lon=lon) if utc is not None else
           dict(sun_elevation_deg=float(sun_elevation_deg), sun_azimuth_deg=float(sun_azimuth_deg)))
    stokes, attrs = render_frame(**sun, heading_deg=float(heading_deg), water=world.water("world"),
                                 size=config.size, spp=config.spp, max_depth=config.max_depth, sky=config.sky,
                                 fov_deg=config.fov_deg, seed=int(seed), spectral=config.spectral, **extra)
    inside = image_circle(config.size, config.size, config.fov_deg)
    usable = inside
    if config.sensor:
        stokes, usable = apply_sensor(stokes, exposure=world.exposure, full_well_e=world.full_well_e,
                                      read_noise_e=world.read_noise_e, bit_depth=world.bit_depth,
                                      rng=np.random.default_rng(int(seed)), inside=inside)
    return aop3_from_stokes(stokes, usable), attrs


def render_clip(spec: ClipSpec, config: BuildConfig) -> LibraryChunk:
    """Render one clip's frames (Mitsuba) into an in-memory library chunk."""
    site = load_site(spec.site)
    world = _rendered_world(spec.world)
    if not config.sensor:
        world = dataclasses.replace(world, exposure=0.0, bit_depth=0.0, read_noise_e=0.0)
    frames, meta = [], {k: [] for k in META_FIELDS}
    for j, t in enumerate(spec.utc_s):
        utc = str((np.float64(t) * 1e3).round().astype("int64").astype("datetime64[ms]")) + "Z"
        seed = (int(config.seed) * 1_000_003 + zlib.crc32(spec.site.encode()) + spec.clip_id * 97 + j) % (2 ** 31)
        aop3, attrs = render_world_frame(world, config, seed, heading_deg=spec.heading_deg, utc=utc,
                                         lat=site.lat, lon=site.lon)
        frames.append(aop3)
        for k, v in (("site_index", 0), ("utc_s", t), ("lat", site.lat), ("lon", site.lon),
                     ("sun_elevation_deg", attrs["sun_elevation_deg"]),
                     ("sun_azimuth_deg", attrs["sun_azimuth_deg"]), ("heading_deg", spec.heading_deg),
                     ("world_id", 0), ("clip_id", spec.clip_id)):
            meta[k].append(v)
    return LibraryChunk(frames=np.stack(frames), meta={k: np.asarray(v) for k, v in meta.items()},
                        sites=[spec.site], worlds=world.to_vector()[None], world_fields=list(WORLD_FIELDS))


def parts_dir(out: str | os.PathLike) -> Path:
    """Where the parts of ``out`` are kept while building."""
    return Path(str(out) + ".parts")


def _part_done(path: Path, key: str) -> bool:
    if not path.is_file():
        return False
    try:
        return Library(path).attrs.get("build_key") == key
    except (LibraryError, InputError, OSError):
        return False


def build_library(sites: list[str], days: int, out: str | os.PathLike, config: BuildConfig = BuildConfig(),
                  shard: tuple[int, int] = (0, 1), merge: bool | None = None,
                  progress: Callable[[str, int, int, bool], None] | None = None) -> dict:
    """Render the clips of ``sites`` (this shard's), resumably; merge into ``out`` when complete.

    Returns
    -------
    dict
        ``clips`` (this shard's), ``rendered``, ``skipped``, ``merged`` (path or None), ``parts``.
    """
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError("--out", f"{folder}: folder does not exist", "create it first")
    pdir = parts_dir(out)
    pdir.mkdir(exist_ok=True)
    all_clips = [c for s in sites for c in plan_clips(s, days, config)]
    i, n = shard
    mine = [c for j, c in enumerate(all_clips) if j % n == i]
    rendered = skipped = 0
    ready = set()                                # this shard's parts, checked or just written
    for j, spec in enumerate(mine):
        path = pdir / f"{spec.site}_{spec.clip_id:06d}.h5"
        key = spec.key(config)
        done = _part_done(path, key)
        if not done:
            chunk = render_clip(spec, config)
            write_library(path, chunk, attrs={"build_key": key, "builder": "polargeo library build"},
                          dtype=config.dtype, fov_deg=config.fov_deg)
            rendered += 1
        else:
            skipped += 1
        ready.add(path)
        if progress is not None:
            progress(spec.site, j + 1, len(mine), done)
    parts = [pdir / f"{c.site}_{c.clip_id:06d}.h5" for c in all_clips]
    complete = all(p in ready or _part_done(p, c.key(config)) for p, c in zip(parts, all_clips))
    merged = None
    if (merge if merge is not None else n == 1) and complete:
        merged = merge_parts(parts, out, config)
    return {"clips": len(mine), "rendered": rendered, "skipped": skipped,
            "merged": str(merged) if merged else None, "parts": str(pdir), "complete": complete}


def merge_parts(parts, out: str | os.PathLike, config: BuildConfig | None = None,
                progress: Callable[[int, int], None] | None = None) -> Path:
    """Merge part files (or the ``.h5`` files of folders) into the library ``out`` (atomic)."""
    files: list[Path] = []
    for p in parts:
        p = Path(p)
        if p.is_dir():
            files += sorted(p.glob("*.h5"))
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(p, "no such library or parts folder", "check the path")
    if not files:
        raise InputError(", ".join(map(str, parts)) or "merge", "no library parts found",
                         "build some with polargeo library build")
    attrs = {"builder": "polargeo library build"}
    if config is not None:
        attrs["build_config"] = json.dumps(dataclasses.asdict(config))
    attrs["created_utc"] = str(np.datetime64("now", "s")) + "Z"
    return merge_libraries(files, out, attrs=attrs, progress=progress, fill=world_defaults())
