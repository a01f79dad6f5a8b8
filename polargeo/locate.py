"""The end-to-end "locate" pipeline: a sequence folder → an estimator → the shared solver → GeoJSON.

Application layer (docs/design.md): the only place that knows the frame files
(:mod:`formats`), the per-frame estimators, the optional model-mismatch
correction (:mod:`inversion.mismatch`) and the shared solver
(:mod:`inversion.geolocate`). Its steps, one module each: the elevation curve
(:mod:`polargeo.elevation_curve`), the solve and the result
(:mod:`polargeo.locate_result`, here), and the training of a correction
(:mod:`polargeo.correction_training`); this module keeps their public names.

What an estimator sees: the Stokes pixels and masks of the frames, their UTC
times and the camera block of ``sequence.json`` — never the frames' truth
attributes (``sun_*``, ``heading_deg``, ``lat``, ``lon``: :meth:`Sequence.load`
returns pixels only) nor the sequence's ``truth`` block, which is read after
the estimate, for ``error_km`` and the elevation RMSE only.
"""

from __future__ import annotations

import numpy as np

from polargeo.correction_training import mismatch_pairs, train_correction
from polargeo.elevation_curve import (DEFAULT_METHOD, DEFAULT_SIGMA_FLOOR_DEG, LEARNED_METHODS, METHODS,
                                      NO_SIGNAL_DOLP, ElevationCurve, _load_correction, elevation_curve,
                                      fit_frame_files, fit_loaded_frames, fit_sequence, parse_methods)
from polargeo.locate_result import LocateResult, write_geojson

MIN_FRAMES = 3


def locate_sequence(folder, *, method: str = DEFAULT_METHOD, correction=None, water: str | None = None,
                    bias_model: str | None = None, region=None,
                    sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, checkpoint=None,
                    sun_track: str = "auto", camera_tilt: tuple[float, float] | None = None,
                    surface_tilt: tuple[float, float] | None = None) -> LocateResult:
    """Estimate where a sequence was recorded.

    Parameters
    ----------
    folder : path
        A sequence folder (``sequence.json`` + frames, docs/design.md).
    method : str
        One of :data:`METHODS` (default :data:`DEFAULT_METHOD`).
    correction : MismatchCorrection, path or None
        Opt-in calibration of the analytic curves (fitted on calibration
        frames of your own water), applied to the fitted elevations.
    water : str, optional
        Use that water's curve of the correction (default: the pooled curve);
        ``'auto'``: the training water nearest in DoLP contrast to this
        sequence's frames (measured, not told); a correction that stores
        no contrast per water is refused (:class:`formats.InputError`), never
        replaced by the pooled curve.
    bias_model : {None, 'cot'}
        Let the solver absorb a β·cot(e) elevation bias.
    region : (lat_min, lat_max, lon_min, lon_max), optional
        Prior region [°] for the solver.
    sigma_floor_deg : float
        Added in quadrature to each analytic frame's sigma [°].
    checkpoint : path, optional
        The learned model (default: the shipped checkpoint).
    sun_track : {'auto', 'off'}
        ``'auto'``: check the solver's position against the track of the
        sun's azimuth the frames measured (a camera that does not turn
        during the sequence) and, when the track contradicts it, re-solve
        in the basin the track and the elevations agree on
        (:func:`inversion.sun_track.apply_sun_track`; a turning camera's
        track agrees with no basin and changes nothing). With ``region``
        given it only checks. ``'off'``: elevations alone.
    camera_tilt : (float, float), optional
        The camera's lean from the vertical τ and its azimuth b from the
        camera heading (clockwise seen from above) [°], measured by an
        inclinometer, under a level surface (``robust`` and ``fused`` only;
        :func:`polargeo.elevation_curve.fit_sequence`). Without it the
        camera is taken to look straight up.
    surface_tilt : (float, float), optional
        A camera along the vertical under a surface of known tilt
        (t_x, t_y) [°] in the camera's frame (``robust`` and ``fused`` only;
        what the renderer's tilted worlds are: ``bench/tilt.py``).

    Raises
    ------
    ValueError
        An unknown method, no frame with signal (night), fewer than 3 usable
        frames, a missing or corrupt checkpoint, and everything
        :func:`formats.read_sequence` rejects.
    """
    import jax

    from inversion.ellipse_calibration import calibrate_geolocation
    from inversion.geolocate import geolocate
    from physics.geodesy import geodesic_distance_km

    check_locate_options(sigma_floor_deg=sigma_floor_deg, region=region, sun_track=sun_track)
    if method in ("learned", "learned_curve") and correction is not None:
        raise ValueError(f"--correction calibrates the analytic curves; --method {method} has none to calibrate")
    corr = _load_correction(correction, water)
    seq, curve, est = elevation_curve(folder, method, correction=corr, water=water,
                                      sigma_floor_deg=sigma_floor_deg, checkpoint=checkpoint, region=region,
                                      camera_tilt=camera_tilt, surface_tilt=surface_tilt)
    n_used = int(curve.used.sum())
    if n_used == 0:
        raise ValueError(f"{seq.root}: no frame carries a polarization signal (night, overcast or occluded "
                         "frames only); nothing to locate")
    if n_used < MIN_FRAMES:
        raise ValueError(f"{seq.root}: only {n_used} usable frames of {len(seq)}; at least {MIN_FRAMES} "
                         "are needed to solve for latitude and longitude")
    def solve(reg):
        with jax.enable_x64(True):   # the solver is cheap; float64 keeps its covariance clean
            return geolocate(curve.utc, np.nan_to_num(curve.elevation_deg), curve.sigma_deg, mask=curve.used,
                             bias_model=bias_model, region=reg)

    geo, track = solve(region), None
    if sun_track == "auto" and method != "learned":
        from inversion.sun_track import apply_sun_track

        with jax.enable_x64(True):
            geo, track = apply_sun_track(geo, curve.utc, curve.elevation_deg, curve.sigma_deg, curve.used,
                                         curve.heading_deg, solve=solve if region is None else None)
    head = (float(est.head_lat_deg), float(est.head_lon_deg)) if method == "learned" else None
    lat, lon = head if head is not None else (geo.lat_deg, geo.lon_deg)
    error_km = rmse = None
    truth = seq.truth or {}
    if "lat" in truth and "lon" in truth:
        # Evaluation only, after the estimate: WGS84 geodesic (Karney 2013).
        error_km = float(geodesic_distance_km(truth["lat"], truth["lon"], lat, lon))
        with jax.enable_x64(True):
            from physics.ephemeris import sun_position

            true_elev = np.asarray(sun_position(curve.utc, float(truth["lat"]), float(truth["lon"]))[0])
        d = (curve.elevation_deg - true_elev)[curve.used]
        rmse = float(np.sqrt(np.mean(d**2)))
    prov = None if corr is None else {"water_requested": water, "water_curve": curve.water or "pooled",
                                      **corr.provenance}
    return LocateResult(method=method, geolocation=geo, curve=curve, error_km=error_km,
                        elevation_rmse_deg=rmse, correction=prov, source=str(seq.root),
                        calibration=calibrate_geolocation(geo, method=method), head=head,
                        notes=() if est is None else tuple(est.notes),
                        checkpoint=None if est is None else est.checkpoint, sun_track=track,
                        camera_tilt=None if camera_tilt is None else tuple(map(float, camera_tilt)))


def check_locate_options(*, sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, region=None,
                         sun_track: str = "auto") -> None:
    """Refuse bad locate options before any file is read (one-line :class:`formats.InputError`)."""
    import math

    from formats.errors import InputError

    if not (math.isfinite(sigma_floor_deg) and sigma_floor_deg >= 0):
        raise InputError("--sigma-floor", f"must be a finite angle >= 0 [°] (got {sigma_floor_deg})")
    if sun_track not in ("auto", "off"):
        raise InputError("--sun-track", f"{sun_track!r} is not a choice", "choose auto or off")
    if region is not None:
        lat0, lat1, lon0, lon1 = region
        if not all(math.isfinite(v) for v in region):
            raise InputError("--region", "values must be finite numbers")
        if not (-90 <= lat0 < lat1 <= 90):
            raise InputError("--region", f"need -90 <= lat_min < lat_max <= 90 (got lat {lat0}, {lat1})",
                             "give lat_min,lat_max,lon_min,lon_max")
        if not (-180 <= lon0 <= 360 and -180 <= lon1 <= 360):
            raise InputError("--region", f"longitudes must lie in [-180, 360] (got {lon0}, {lon1})")


__all__ = ["ElevationCurve", "LocateResult", "check_locate_options", "fit_frame_files", "fit_loaded_frames",
           "fit_sequence", "locate_sequence", "mismatch_pairs", "train_correction", "write_geojson", "METHODS",
           "DEFAULT_METHOD", "LEARNED_METHODS", "DEFAULT_SIGMA_FLOOR_DEG", "MIN_FRAMES", "NO_SIGNAL_DOLP",
           "elevation_curve", "parse_methods"]
