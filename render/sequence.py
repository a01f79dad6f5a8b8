"""Day-long time-lapse sequences rendered with the Mitsuba water scene, resumably.

:func:`render_sequence` renders a folder (``frames/NNNN.exr`` +
``sequence.json``, the format of :mod:`formats`) for a site and day: the
frame times are the paper's evenly spaced daylight samples
(:func:`physics.trajectory.sun_trajectory`). Frames already on disk are kept
only when their header says they were rendered for this request; every
write is atomic and ``sequence.json`` is written last, so a killed run
resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Callable

import numpy as np

from render.render_frame import (DEFAULT_MAX_DEPTH, DEFAULT_SKY_RATIO, check_writable, make_request, render_frame,
                                 request_key)
from render.scene import SKY_DOLP_MAX

__all__ = ["SUN_CLEARANCE_DEG", "render_sequence", "render_site_sequence", "sequence_times"]

#: How far above a tilted surface's plane the sun must be to be rendered [°] (a sun lower than the
#: tilt is behind the surface: :func:`physics.refracted_sun` refuses it).
SUN_CLEARANCE_DEG = 1.0


def sequence_times(lat: float, lon: float, day: str, n_frames: int = 64,
                   min_elevation_deg: float = 1.0, surface_tilt_deg: float = 0.0):
    """UTC times and sun positions of a day's frames.

    Uses :func:`physics.trajectory.sun_trajectory` (the paper's evenly spaced
    daylight samples) between the moments the sun crosses
    ``min_elevation_deg`` (a grazing sun cannot be rendered), raised to
    ``surface_tilt_deg`` + :data:`SUN_CLEARANCE_DEG` for a tilted surface.

    Returns
    -------
    times : numpy.ndarray of datetime64[ns] [N]
    elevation_deg, azimuth_deg : numpy.ndarray [N]
    """
    from physics.trajectory import sun_trajectory

    min_elevation_deg = max(float(min_elevation_deg), float(surface_tilt_deg) + SUN_CLEARANCE_DEG)
    traj = sun_trajectory(float(lat), float(lon), str(day), n_samples=int(n_frames),
                          threshold_deg=float(min_elevation_deg))
    if str(np.asarray(traj.kind)) == "polar_night":
        raise ValueError(f"the sun stays below {min_elevation_deg}° all day on {day} at ({lat}, {lon}): "
                         "nothing to render")
    times = np.asarray(traj.times).reshape(-1)
    el = np.asarray(traj.elevation_deg, dtype=float).reshape(-1)
    az = np.asarray(traj.azimuth_deg, dtype=float).reshape(-1)
    keep = el > 0.0
    return times[keep], el[keep], az[keep]


def _frame_matches(frame, *, utc, lat, lon, key: str, size: int) -> bool:
    """True when a frame on disk was rendered for this request (resume keeps only those).

    ``key`` is :func:`render.render_frame.request_key` of the request that
    would render the frame: it covers every setting that changes a pixel
    (sun, heading, water optics, sky card, depth, tilt, size, spp, depth,
    filter, seed, renderer version), so a changed setting re-renders.
    """
    from physics.utc import format_utc

    a = frame.attrs
    if str(a.get("utc")) != format_utc(utc) or str(a.get("render_key")) != key:
        return False
    if frame.shape != (int(size), int(size)):
        return False
    # header floats may be stored in single precision
    return all(k in a and abs(float(a[k]) - float(v)) < 1e-4 for k, v in (("lat", lat), ("lon", lon)))


def render_sequence(folder: str | os.PathLike, *, lat: float, lon: float, day: str, water="clear",
                    n_frames: int = 64, heading_deg: float = 0.0, size: int = 64, spp: int = 64,
                    max_depth: int = DEFAULT_MAX_DEPTH, sky: str = "rayleigh",
                    sky_ratio: float = DEFAULT_SKY_RATIO, depth_m: float = 1.0, fov_deg: float = 185.0,
                    ms_filter_px: float | None = None, seed: int = 0, resume: bool = True,
                    progress: Callable[[int, int, bool], None] | None = None,
                    surface_tilt_deg: float = 0.0, surface_tilt_azimuth_deg: float = 0.0,
                    sky_dolp_max: float = SKY_DOLP_MAX, overcast_fraction: float = 0.0,
                    sun_dimming: float = 1.0, wind_speed_m_s: float = 0.0, **scene_fields) -> Path:
    """Render a day's time-lapse into ``folder`` (``frames/NNNN.exr`` + ``sequence.json``).

    Resumable: frames already on disk (complete files: every write is
    atomic) are kept unless ``resume`` is False, and only when their header
    says they were rendered for this request (time, site and the render key:
    every setting that changes a pixel); anything else is re-rendered. ``sequence.json`` is written
    last, so a folder without it is an unfinished sequence.

    Parameters
    ----------
    folder : path-like
        Output folder (created).
    lat, lon : float
        Site [°]; written as the sequence's ``truth``.
    day : str
        Date ``YYYY-MM-DD``: the local solar day (24 h centred on local solar noon) of that date,
        as :func:`physics.trajectory.sun_trajectory` defines it.
    n_frames : int
        Frames over the daylight span (the paper's 64).
    progress : callable, optional
        ``progress(i, n, skipped)`` after each frame.
    Other parameters, and ``**scene_fields`` (occluders, patchy cloud,
    ``spectral``), are those of :func:`render_frame` (``seed`` is offset by
    the frame index).

    Returns
    -------
    Path
        The ``sequence.json`` written.
    """
    from physics.fisheye import FisheyeCamera
    from formats import SEQUENCE_FILE, frame_filename, read_frame, write_frame, write_sequence_json

    folder = Path(folder)
    times, el, az = sequence_times(lat, lon, day, n_frames, surface_tilt_deg=surface_tilt_deg)
    # Folders this call creates are removed again if it fails before any frame is on disk
    # (rmdir removes only empty folders, so rendered frames stay for a resume).
    created = [p for p in (folder, folder / "frames") if not p.exists()]
    try:
        (folder / "frames").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{folder}: cannot create the sequence folder ({exc.strerror})") from None
    try:
        check_writable(folder / "frames" / "probe.exr")
        files = []
        settings = dict(heading_deg=heading_deg, water=water, size=size, spp=spp, max_depth=max_depth, sky=sky,
                        sky_ratio=sky_ratio, depth_m=depth_m, fov_deg=fov_deg, ms_filter_px=ms_filter_px,
                        surface_tilt_deg=surface_tilt_deg, surface_tilt_azimuth_deg=surface_tilt_azimuth_deg,
                        sky_dolp_max=sky_dolp_max, overcast_fraction=overcast_fraction, sun_dimming=sun_dimming,
                        wind_speed_m_s=wind_speed_m_s, **scene_fields)
        for i, (t, e, a) in enumerate(zip(times, el, az)):
            name = frame_filename(i)
            path = folder / name
            skipped = False
            if resume and path.is_file():
                try:
                    key = request_key(make_request(float(e), float(a), seed=seed + i, **settings))
                    skipped = _frame_matches(read_frame(path), utc=t, lat=lat, lon=lon, key=key, size=size)
                except (OSError, ValueError):
                    skipped = False
            if not skipped:
                # The folder's old sequence.json would describe a mix of old and new frames if this is killed.
                (folder / SEQUENCE_FILE).unlink(missing_ok=True)
                stokes, attrs = render_frame(float(e), float(a), seed=seed + i, **settings)
                attrs.update(utc=t, lat=float(lat), lon=float(lon))
                write_frame(path, stokes, attrs)
            files.append(name)
            if progress is not None:
                progress(i, len(times), skipped)
    except BaseException:
        for p in reversed(created):
            with contextlib.suppress(OSError):
                p.rmdir()
        raise
    camera = FisheyeCamera.square(int(size), float(fov_deg))
    return write_sequence_json(folder, files, times, camera, truth={"lat": float(lat), "lon": float(lon)})


def render_site_sequence(folder: str | os.PathLike, site: str, day: str | None = None, water=None,
                         **kwargs) -> Path:
    """:func:`render_sequence` at one of the paper's sites (``scenes/sites.toml``).

    ``day`` defaults to the site's representative capture day and ``water``
    to its water type.
    """
    from scenes import load_site

    s = load_site(site)
    return render_sequence(folder, lat=s.lat, lon=s.lon, day=day or s.day, water=water or s.water, **kwargs)
