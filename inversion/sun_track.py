"""The sun's azimuth track: which basin of the elevation solver a fixed camera is in.

A solar-elevation curve alone leaves mirror ambiguities: near an equinox the
curve at latitude φ equals the one at −φ, and at other dates a latitude on
the far side of the subsolar point fits nearly as well. The frame fit also
measures, in every frame, the sun's azimuth relative to the camera,
``hᵢ = αᵢ − η`` (:class:`inversion.frame_fit.FrameFit` ``heading_deg``).
For a camera that does not turn during the sequence (η constant, unknown)
the track ``αᵢ = hᵢ + η`` must follow the ephemeris: the sun turns
clockwise seen from above (azimuth increasing) where it passes south of the
zenith, anticlockwise where it passes north — exactly what tells a mirror
basin from the true one.

Model: for a candidate position (φ, λ) with predicted azimuths α(φ, λ, tᵢ),
the camera azimuth is profiled out as the circular mean

    η̂ = arg Σᵢ exp(i(αᵢ − hᵢ)),

and the track's misfit is the median absolute wrapped residual
``med |wrap(αᵢ − hᵢ − η̂)|`` [°] over frames whose sun is below
:data:`MAX_TRACK_ELEVATION_DEG` (near the zenith the azimuth is ill-defined
in the frame and races in the ephemeris). One function per step:

1. :func:`track_residuals` — the wrapped residuals and η̂ at a position;
2. :func:`track_misfit` — their robust size: the consistency test;
3. :func:`track_grid_best` — on a global grid, the position minimising the
   elevation and azimuth misfits together (Cauchy on each, the elevation
   scale widened as the solver's grid stage does), the start of a
   re-solve of the elevation curve confined around it
   (:func:`track_region`).

No threshold here was chosen on an evaluation sequence: the frame fit's
azimuth scatter on correct positions is 1–3° (Mitsuba renders, all three
waters), a mirror basin's tens of degrees; :data:`CONSISTENT_DEG` sits in
between with margin on both sides.

References
----------
.. [1] I. Reda, A. Andreas, "Solar position algorithm for solar radiation
   applications", Solar Energy 76 (2004) 577–589 (the ephemeris).
.. [2] N. I. Fisher, "Statistical Analysis of Circular Data", Cambridge
   University Press (1993), §2.2 (the circular mean).
"""

from __future__ import annotations

import numpy as np

from physics import ephemeris

#: Frames whose sun is higher than this [°] carry no usable azimuth.
MAX_TRACK_ELEVATION_DEG = 78.0
#: A track whose median absolute residual is at most this [°] is consistent with a fixed camera.
CONSISTENT_DEG = 10.0
#: Fewest frames with an azimuth for the track to say anything.
MIN_TRACK_FRAMES = 5
#: Cauchy scales of the grid search [°]: azimuth residual; floor added in quadrature to the elevation sigma.
GRID_AZIMUTH_SCALE_DEG = 5.0
GRID_ELEVATION_FLOOR_DEG = 1.0
#: A joint fit that ends farther than this [km] from its start left the basin it started in.
MAX_REFINE_MOVE_KM = 1000.0
#: Half-size of the box around the grid's best node that confines the re-solve [° of latitude].
REGION_HALF_DEG = 8.0


def _wrap(a):
    """Angle [°] wrapped into [−180, 180)."""
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


def track_frames(heading_deg, used, elevation_deg) -> np.ndarray:
    """Bool [N]: frames used by the elevation curve with a finite azimuth and a sun low enough to show it."""
    h = np.asarray(heading_deg, float)
    e = np.asarray(elevation_deg, float)
    return np.asarray(used, bool) & np.isfinite(h) & np.isfinite(e) & (e <= MAX_TRACK_ELEVATION_DEG)


def track_residuals(utc, heading_deg, lat_deg, lon_deg, keep=None) -> tuple[np.ndarray, float]:
    """Wrapped azimuth residuals [°] of the frames and the profiled camera azimuth η̂ [°] at one position.

    Parameters
    ----------
    utc : datetime64 array [N]
        Frame times (UTC).
    heading_deg : array_like [N]
        Sun azimuth relative to the camera, hᵢ [°] (NaN: none).
    lat_deg, lon_deg : float
        Candidate position [°].
    keep : bool array [N], optional
        Frames to use (default: those with a finite hᵢ).

    Returns
    -------
    residual_deg : numpy.ndarray [N]
        ``wrap(αᵢ − hᵢ − η̂)`` [°], NaN where not kept.
    camera_azimuth_deg : float
        η̂ in [0, 360): the azimuth of the camera's image-up direction [°].
    """
    h = np.asarray(heading_deg, float)
    keep = np.isfinite(h) if keep is None else (np.asarray(keep, bool) & np.isfinite(h))
    _, az = ephemeris.sun_position(np.asarray(utc, "datetime64[ns]"), float(lat_deg), float(lon_deg))
    d = np.radians(np.asarray(az, float) - np.where(keep, h, 0.0))
    eta = float(np.degrees(np.arctan2(np.sin(d[keep]).sum(), np.cos(d[keep]).sum())) % 360.0)
    return np.where(keep, _wrap(np.degrees(d) - eta), np.nan), eta


def track_misfit(residual_deg) -> float:
    """Robust size of a track's residuals: median absolute wrapped residual [°] (NaN entries ignored)."""
    r = np.abs(np.asarray(residual_deg, float))
    r = r[np.isfinite(r)]
    return float(np.median(r)) if r.size else float("nan")


def track_grid_best(utc, elevation_deg, sigma_deg, heading_deg, used, keep, *,
                    step_deg: float = 2.0) -> tuple[float, float]:
    """Grid node (lat, lon) [°] minimising the elevation and azimuth misfits together.

    ``Σ log(1 + zₑ²) + Σ log(1 + zₐ²)`` over a global grid of ``step_deg``,
    with ``zₑ = (eᵢ − e(φ, λ, tᵢ)) / √(σᵢ² + floor²)`` on the curve's used
    samples and ``zₐ = wrap(α(φ, λ, tᵢ) − hᵢ − η̂(φ, λ)) / scale`` on the
    track frames, η̂ profiled per node.
    """
    t = np.asarray(utc, "datetime64[ns]")
    lat = np.arange(-90.0 + step_deg / 2, 90.0, step_deg)
    lon = np.arange(-180.0, 180.0, step_deg)
    glat, glon = (g.reshape(-1, 1) for g in np.meshgrid(lat, lon, indexing="ij"))
    el, az = (np.asarray(x, float) for x in
              ephemeris.sun_elevation_azimuth(ephemeris.sun_time_terms(t), glat, glon))   # [G, N]
    u = np.asarray(used, bool)
    s = np.sqrt(np.asarray(sigma_deg, float) ** 2 + GRID_ELEVATION_FLOOR_DEG**2)
    ze = np.where(u, (np.nan_to_num(np.asarray(elevation_deg, float)) - el) / s, 0.0)
    k = np.asarray(keep, bool)
    d = np.radians(az - np.where(k, np.asarray(heading_deg, float), 0.0))
    eta = np.arctan2(np.where(k, np.sin(d), 0.0).sum(1, keepdims=True),
                     np.where(k, np.cos(d), 0.0).sum(1, keepdims=True))
    za = np.where(k, _wrap(np.degrees(d - eta)) / GRID_AZIMUTH_SCALE_DEG, 0.0)
    cost = np.log1p(ze**2).sum(1) + np.log1p(za**2).sum(1)
    i = int(np.argmin(cost))
    return float(glat[i, 0]), float(glon[i, 0])


def track_region(lat_deg: float, lon_deg: float) -> tuple[float, float, float, float]:
    """A (lat_min, lat_max, lon_min, lon_max) box [°] of ±:data:`REGION_HALF_DEG` (ground) around a node."""
    lat0, lat1 = max(-90.0, lat_deg - REGION_HALF_DEG), min(90.0, lat_deg + REGION_HALF_DEG)
    half_lon = min(180.0, REGION_HALF_DEG / max(np.cos(np.radians(min(abs(lat_deg) + REGION_HALF_DEG, 89.0))),
                                                0.05))
    if half_lon >= 179.0:
        return lat0, lat1, -180.0, 180.0
    wrap = lambda x: float((x + 180.0) % 360.0 - 180.0)
    return lat0, lat1, wrap(lon_deg - half_lon), wrap(lon_deg + half_lon)


def apply_sun_track(geo, utc, elevation_deg, sigma_deg, used, heading_deg, solve=None, *, refine: bool = True):
    """Check the solver's position against the azimuth track; re-solve in the basin it agrees with; refine.

    Parameters
    ----------
    geo : inversion.geolocate.Geolocation
        The elevation-only solution.
    utc, elevation_deg, sigma_deg, used, heading_deg : arrays [N]
        The elevation curve and the frames' relative sun azimuths [°].
    solve : callable, optional
        ``solve(region) -> Geolocation``: the same solve confined to a
        region. ``None`` (e.g. when the user gave a region) only checks.
    refine : bool
        Where the track agrees, move to the joint fit of elevations and
        track (:func:`inversion.track_fit.fit_track`): position and
        covariance from both observables.

    Returns
    -------
    geo : Geolocation
        ``geo``; or the confined re-solve when the track contradicts ``geo``
        and agrees with the re-solve; with ``refine``, that position moved
        to the joint fit (its ``cov_deg2`` and ``ellipse`` the joint fit's;
        the elevation diagnostics — residuals, χ², modes, bound — stay the
        elevation-only solve's).
    info : dict
        ``status`` ('consistent', 'resolved', 'inconsistent', 'too_few_frames'),
        ``misfit_deg`` (at the returned position), ``camera_azimuth_deg``
        (η̂ there: where image-up points, from north toward east),
        ``n_frames``; for 'resolved' the elevation-only position and its
        misfit; with ``refine`` the joint fit (``track_fit``) or why not.
    """
    keep = track_frames(heading_deg, used, elevation_deg)
    info: dict = {"n_frames": int(keep.sum()), "consistent_deg": CONSISTENT_DEG}
    if keep.sum() < MIN_TRACK_FRAMES:
        return geo, {**info, "status": "too_few_frames", "misfit_deg": None, "camera_azimuth_deg": None}
    r0, eta0 = track_residuals(utc, heading_deg, geo.lat_deg, geo.lon_deg, keep)
    m0 = track_misfit(r0)
    out, info = geo, {**info, "status": "consistent", "misfit_deg": round(m0, 3), "camera_azimuth_deg": round(eta0, 3)}
    if m0 > CONSISTENT_DEG:
        info["status"] = "inconsistent"
        if solve is not None:
            node = track_grid_best(utc, elevation_deg, sigma_deg, heading_deg, used, keep)
            alt = solve(track_region(*node))
            r1, eta1 = track_residuals(utc, heading_deg, alt.lat_deg, alt.lon_deg, keep)
            m1 = track_misfit(r1)
            if m1 <= CONSISTENT_DEG:
                out, info = alt, {**info, "status": "resolved", "misfit_deg": round(m1, 3),
                                  "camera_azimuth_deg": round(eta1, 3),
                                  "elevation_only": {"lat": geo.lat_deg, "lon": geo.lon_deg,
                                                     "misfit_deg": round(m0, 3)}}
    if refine and info["status"] in ("consistent", "resolved"):
        out, info["track_fit"] = _refined(out, utc, elevation_deg, used, heading_deg, keep,
                                          info["camera_azimuth_deg"])
    return out, info


def _refined(geo, utc, elevation_deg, used, heading_deg, keep, eta0):
    """``geo`` moved to the joint fit of elevations and track, with that fit's report (or why not)."""
    import dataclasses

    from inversion.geolocation_result import _ellipses
    from inversion.track_fit import fit_track
    from physics.geodesy import great_circle_distance_km

    tf = fit_track(utc, elevation_deg, used, heading_deg, keep, geo.lat_deg, geo.lon_deg, eta0)
    report = tf.to_dict()
    r, _ = track_residuals(utc, heading_deg, tf.lat_deg, tf.lon_deg, keep)
    moved = float(great_circle_distance_km(geo.lat_deg, geo.lon_deg, tf.lat_deg, tf.lon_deg))
    report.update(misfit_deg=round(track_misfit(r), 3), moved_km=round(moved, 1))
    # The joint fit starts in the basin both observables agree on; one that leaves it
    # (or fails) is not trusted over the solve it started from.
    why = ("did not converge" if not tf.converged else
           "covariance not finite" if not np.all(np.isfinite(tf.cov_deg2)) else
           "track misfit above the consistency bound" if not report["misfit_deg"] <= CONSISTENT_DEG else
           f"moved {moved:.0f} km (> {MAX_REFINE_MOVE_KM:.0f} km) from its start" if moved > MAX_REFINE_MOVE_KM else "")
    if why:
        return geo, {**report, "applied": False, "why_not": why}
    (ellipse,) = _ellipses(tf.lat_deg, tf.cov_deg2)
    return (dataclasses.replace(geo, lat_deg=tf.lat_deg, lon_deg=tf.lon_deg, cov_deg2=tf.cov_deg2, ellipse=ellipse),
            {**report, "applied": True})


__all__ = ["apply_sun_track", "CONSISTENT_DEG", "MAX_TRACK_ELEVATION_DEG", "MIN_TRACK_FRAMES", "track_frames", "track_grid_best",
           "track_misfit", "track_region", "track_residuals"]
