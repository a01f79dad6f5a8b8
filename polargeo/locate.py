"""The end-to-end "locate" pipeline: a sequence folder → an estimator → the shared solver → GeoJSON.

Application layer (docs/design.md): the only place that knows the frame files
(:mod:`formats`), the per-frame estimator (:mod:`inversion.frame_fit`),
the optional model-mismatch correction (:mod:`inversion.mismatch`) and the
shared solver (:mod:`inversion.geolocate`).

What an estimator sees: the Stokes pixels and masks of the frames, their UTC
times and the camera block of ``sequence.json`` — never the frames' truth
attributes (``sun_*``, ``heading_deg``, ``lat``, ``lon``: :meth:`Sequence.load`
returns pixels only) nor the sequence's ``truth`` block, which is read after
the estimate, for ``error_km`` and the elevation RMSE only.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from polargeo.report import finite_or_none

#: The estimators ``polargeo locate --method`` knows (docs/evaluation.md describes each).
#: ``robust``: the frame fit with water and sky nuisances fitted per sequence (the default);
#: ``analytic``: the single-scattering frame fit; ``learned``: the Polar Transformer's own
#: position head; ``learned_curve``: its elevation curve → the shared solver; ``fused``: the
#: learned and robust curves fused per sample → the shared solver.
METHODS = ("robust", "analytic", "learned", "learned_curve", "fused")
DEFAULT_METHOD = "robust"
#: Methods that need a learned checkpoint.
LEARNED_METHODS = ("learned", "learned_curve", "fused")
#: Added in quadrature to the frame fit's Jacobian sigma [°]: that sigma
#: assumes independent pixel errors and is far too small under model
#: mismatch; the solver rescales the whole curve from its residuals anyway.
DEFAULT_SIGMA_FLOOR_DEG = 0.5
MIN_FRAMES = 3
#: Below this largest degree of polarization in every frame there is no sky pattern to fit (night).
NO_SIGNAL_DOLP = 1e-3


@dataclasses.dataclass(frozen=True)
class ElevationCurve:
    """The per-frame elevation estimates of a sequence."""

    utc: np.ndarray                 # datetime64[ns] [N]
    elevation_deg: np.ndarray       # [N], NaN where unusable
    sigma_deg: np.ndarray           # [N]
    heading_deg: np.ndarray         # [N] sun azimuth − camera heading
    used: np.ndarray                # bool [N]
    fit: Any                        # inversion.frame_fit.FrameFit (None for a learned curve)
    water: str | None = None        # the correction curve applied (None: pooled or none)
    nuisances: dict | None = None   # the robust fit's water and sky nuisances

    def rows(self) -> list[dict[str, Any]]:
        from physics.utc import format_utc

        stamps = [None if np.isnat(t) else format_utc(t) for t in self.utc]
        f = finite_or_none
        fit = self.fit
        return [{"utc": stamps[i], "elevation_deg": f(self.elevation_deg[i]), "sigma_deg": f(self.sigma_deg[i]),
                 "heading_deg": f(self.heading_deg[i]), "used": bool(self.used[i]),
                 "agreement": None if fit is None else f(fit.agreement[i]),
                 "contrast": None if fit is None else f(fit.contrast[i]),
                 "reason": "" if fit is None else fit.reasons[i]} for i in range(self.utc.size)]


def fit_sequence(folder, *, sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, correction=None,
                 water: str | None = None, fit_options: dict[str, Any] | None = None, robust: bool = False):
    """Read a sequence folder and fit every frame: (Sequence, ElevationCurve).

    ``robust`` fits the water and sky nuisances shared by the sequence
    (:func:`inversion.sequence_fit.fit_sequence`) instead of the
    single-scattering frame fit. ``correction`` (a
    :class:`inversion.mismatch.MismatchCorrection`, a path to one, or None)
    is applied to the fitted elevations and sigmas.
    """
    from formats import read_sequence

    seq = read_sequence(folder)
    stokes, masks = seq.load(check=True)       # InputError for unusable frames or different sizes
    _require_signal(stokes, masks, seq.root)
    nuisances = None
    if robust:
        from inversion.sequence_fit import fit_sequence as fit_robust

        result = fit_robust(stokes, seq.camera, masks, **(fit_options or {}))
        fit, nuisances = result.frames, dict(result.nuisances)
    else:
        from inversion.frame_fit import fit_frames

        fit = fit_frames(stokes, seq.camera, masks, **(fit_options or {}))
    curve = _curve(seq.utc, fit, sigma_floor_deg, correction, water)
    return seq, dataclasses.replace(curve, nuisances=nuisances)


def _require_signal(stokes, masks, where) -> None:
    """Refuse, before fitting, a stack in which no frame is polarized at all (night or unlit)."""
    from formats.errors import InputError
    from formats.usable import max_polarized_fraction

    if max_polarized_fraction(stokes, masks) < NO_SIGNAL_DOLP:
        raise InputError(where, "no frame carries a polarization signal (degree of polarization ~0 everywhere: "
                         "night, overcast or occluded frames only); nothing to locate")


def fit_loaded_frames(frames, *, fov_deg: float = 185.0):
    """The analytic frame fit of frames already in memory (pixels and masks only).

    The camera is a centred equidistant fisheye of ``fov_deg`` at the frames' size.
    Returns :class:`inversion.frame_fit.FrameFit`.
    """
    from inversion.frame_fit import fit_frames
    from physics.fisheye import FisheyeCamera

    sizes = {f.shape for f in frames}
    if len(sizes) != 1:
        raise ValueError(f"frames have different sizes {sorted(sizes)}; fit them separately")
    h, w = frames[0].shape
    cam = FisheyeCamera(height=h, width=w, fov_deg=fov_deg)
    stokes = np.stack([f.stokes for f in frames])
    masks = None if all(f.mask is None for f in frames) else np.stack(
        [f.mask if f.mask is not None else np.ones((h, w), bool) for f in frames])
    return fit_frames(stokes, cam, masks)


def _frame_times(frames) -> np.ndarray:
    from physics.utc import parse_utc

    return np.array([parse_utc(f.attrs["utc"])[()] if "utc" in f.attrs else np.datetime64("NaT")
                     for f in frames], dtype="datetime64[ns]")


def fit_frame_files(paths, *, fov_deg: float = 185.0, sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG,
                    correction=None, water: str | None = None):
    """Fit single frame files (camera: centred equidistant fisheye of ``fov_deg``): ElevationCurve."""
    from formats import read_frame
    from formats.usable import check_usable_frame

    frames = [read_frame(p).without_truth() for p in paths]
    for f in frames:
        check_usable_frame(f.stokes, f.mask, f.path)
    fit = fit_loaded_frames(frames, fov_deg=fov_deg)
    return _curve(_frame_times(frames), fit, sigma_floor_deg, correction, water)


def _load_correction(correction):
    from inversion.mismatch import MismatchCorrection

    if correction is None or isinstance(correction, MismatchCorrection):
        return correction
    from polargeo.correction_io import load_correction

    return load_correction(correction)


def _curve(utc, fit, sigma_floor_deg, correction, water) -> ElevationCurve:
    used = ~fit.no_signal & np.isfinite(fit.elevation_deg)
    elev = np.where(used, fit.elevation_deg, np.nan)
    sigma = np.sqrt(np.nan_to_num(fit.sigma_elevation_deg, nan=0.0) ** 2 + float(sigma_floor_deg) ** 2)
    corr = _load_correction(correction)
    if corr is not None:
        if water == "auto":
            water = corr.nearest_water(fit.contrast[used])
        elev, sigma = corr.apply(elev, sigma, water=water)
    return ElevationCurve(utc=np.asarray(utc), elevation_deg=elev, sigma_deg=sigma,
                          heading_deg=fit.heading_deg, used=used, fit=fit, water=water)


@dataclasses.dataclass(frozen=True)
class LocateResult:
    """A position estimate for one sequence, with what evaluation needs."""

    method: str
    geolocation: Any                # inversion.geolocate.Geolocation
    curve: ElevationCurve
    error_km: float | None
    elevation_rmse_deg: float | None
    correction: dict[str, Any] | None
    source: str
    calibration: Any = None         # inversion.ellipse_calibration.CalibratedEllipse
    head: tuple[float, float] | None = None   # the learned head's (lat, lon): the position of "learned"
    notes: tuple[str, ...] = ()     # what was done to the input (subsampling, resizing)
    checkpoint: str | None = None

    @property
    def lat_deg(self) -> float:
        return self.geolocation.lat_deg if self.head is None else self.head[0]

    @property
    def lon_deg(self) -> float:
        return self.geolocation.lon_deg if self.head is None else self.head[1]

    def to_geojson(self) -> dict[str, Any]:
        """RFC 7946 Feature: Point [lon, lat] (WGS84) with the docs/design.md properties."""
        g = self.geolocation
        c = self.calibration
        e = g.ellipse if c is None else c.ellipse
        if self.head is not None:   # the learned head gives a point, no ellipse of its own
            c, e = None, dataclasses.replace(g.ellipse, sigma_ns_km=float("nan"), sigma_ew_km=float("nan"),
                                             semi_major_km=float("nan"), semi_minor_km=float("nan"),
                                             orientation_deg=float("nan"))
        props = {
            "method": self.method, "lat": self.lat_deg, "lon": self.lon_deg,
            "sigma_ns_km": finite_or_none(e.sigma_ns_km), "sigma_ew_km": finite_or_none(e.sigma_ew_km),
            "semi_major_km": finite_or_none(e.semi_major_km), "semi_minor_km": finite_or_none(e.semi_minor_km),
            "orientation_deg": finite_or_none(e.orientation_deg),
            "ellipse_inflation": None if c is None else finite_or_none(c.inflation, 3),
            "solver_sigma_ns_km": finite_or_none(g.ellipse.sigma_ns_km),
            "solver_sigma_ew_km": finite_or_none(g.ellipse.sigma_ew_km),
            "model_mismatch": None if c is None else c.model_mismatch,
            "mismatch_reasons": [] if c is None else list(c.reasons),
            "residual_lag1": None if c is None else finite_or_none(c.residual_lag1, 3),
            "crlb_sigma_ns_km": finite_or_none(g.crlb_ellipse.sigma_ns_km),
            "crlb_sigma_ew_km": finite_or_none(g.crlb_ellipse.sigma_ew_km),
            "error_km": self.error_km, "elevation_rmse_deg": self.elevation_rmse_deg,
            "chi2_reduced": finite_or_none(g.chi2_reduced),
            "second_mode": None if g.second is None else g.second.to_dict(),
            "ambiguous": g.ambiguous, "ill_posed": g.ill_posed, "reasons": list(g.reasons),
            "n_frames": int(self.curve.utc.size), "n_used": int(g.n_samples),
            "bias_deg": finite_or_none(g.bias_deg), "correction": self.correction, "source": self.source,
            "elevation_curve": self.curve.rows(),
            "nuisances": self.curve.nuisances, "notes": list(self.notes), "checkpoint": self.checkpoint,
            "curve_solver": None if self.head is None else {"lat": g.lat_deg, "lon": g.lon_deg},
        }
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [self.lon_deg, self.lat_deg]},
                "properties": props}


def parse_methods(text: str) -> list[str]:
    """``--method`` text → methods: one name, comma-separated names, ``both`` or ``all``."""
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    out: list[str] = []
    for n in names:
        expand = {"both": ["learned", "learned_curve"], "all": list(METHODS)}.get(n, [n])
        for m in expand:
            if m not in METHODS:
                raise ValueError(f"--method {n!r}: unknown method; available {', '.join(METHODS)}, both, all")
            if m not in out:
                out.append(m)
    if not out:
        raise ValueError(f"--method {text!r}: name at least one of {', '.join(METHODS)}")
    return out


def _learned_curve(est) -> ElevationCurve:
    n = len(est.utc)
    return ElevationCurve(utc=np.asarray(est.utc), elevation_deg=np.asarray(est.elevation_deg, float),
                          sigma_deg=np.asarray(est.sigma_deg, float), heading_deg=np.full(n, np.nan),
                          used=np.isfinite(np.asarray(est.elevation_deg, float)), fit=None)


def elevation_curve(folder, method: str = DEFAULT_METHOD, *, correction=None, water: str | None = None,
                    sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, checkpoint=None, region=None):
    """One method's elevation curve of a sequence folder: (Sequence, ElevationCurve, learned estimate or None).

    Estimators see pixels, masks, UTC times and the camera only; the learned
    ones also the checkpoint (default: the shipped one).
    """
    from formats import read_sequence

    if method not in METHODS:
        raise ValueError(f"--method {method!r}: unknown method; available {', '.join(METHODS)}")
    est = None
    if method in LEARNED_METHODS:
        from learned.infer import predict_sequence

        est = predict_sequence(folder, checkpoint, solve=False, region=region)
    if method in ("analytic", "robust", "fused"):
        seq, curve = fit_sequence(folder, sigma_floor_deg=sigma_floor_deg, correction=correction, water=water,
                                  robust=method != "analytic")
        if method == "fused":
            from learned.infer import fuse_with_analytic

            f = fuse_with_analytic(est, curve.utc, curve.elevation_deg, curve.sigma_deg, curve.used)
            e = np.asarray(f.elevation_deg, float)
            curve = dataclasses.replace(curve, elevation_deg=e, sigma_deg=np.asarray(f.sigma_deg, float),
                                        used=np.isfinite(e))
        return seq, curve, est
    return read_sequence(folder), _learned_curve(est), est


def locate_sequence(folder, *, method: str = DEFAULT_METHOD, correction=None, water: str | None = None,
                    bias_model: str | None = None, region=None,
                    sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, checkpoint=None) -> LocateResult:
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
        sequence's frames (measured, not told).
    bias_model : {None, 'cot'}
        Let the solver absorb a β·cot(e) elevation bias.
    region : (lat_min, lat_max, lon_min, lon_max), optional
        Prior region [°] for the solver.
    sigma_floor_deg : float
        Added in quadrature to each analytic frame's sigma [°].
    checkpoint : path, optional
        The learned model (default: the shipped checkpoint).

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

    check_locate_options(sigma_floor_deg=sigma_floor_deg, region=region)
    if method in ("learned", "learned_curve") and correction is not None:
        raise ValueError(f"--correction calibrates the analytic curves; --method {method} has none to calibrate")
    corr = _load_correction(correction)
    seq, curve, est = elevation_curve(folder, method, correction=corr, water=water,
                                      sigma_floor_deg=sigma_floor_deg, checkpoint=checkpoint, region=region)
    n_used = int(curve.used.sum())
    if n_used == 0:
        raise ValueError(f"{seq.root}: no frame carries a polarization signal (night, overcast or occluded "
                         "frames only); nothing to locate")
    if n_used < MIN_FRAMES:
        raise ValueError(f"{seq.root}: only {n_used} usable frames of {len(seq)}; at least {MIN_FRAMES} "
                         "are needed to solve for latitude and longitude")
    with jax.enable_x64(True):   # the solver is cheap; float64 keeps its covariance clean
        geo = geolocate(curve.utc, np.nan_to_num(curve.elevation_deg), curve.sigma_deg, mask=curve.used,
                        bias_model=bias_model, region=region)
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
                        calibration=calibrate_geolocation(geo), head=head,
                        notes=() if est is None else tuple(est.notes),
                        checkpoint=None if est is None else est.checkpoint)


def check_locate_options(*, sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, region=None) -> None:
    """Refuse bad locate options before any file is read (one-line :class:`formats.InputError`)."""
    import math

    from formats.errors import InputError

    if not (math.isfinite(sigma_floor_deg) and sigma_floor_deg >= 0):
        raise InputError("--sigma-floor", f"must be a finite angle >= 0 [°] (got {sigma_floor_deg})")
    if region is not None:
        lat0, lat1, lon0, lon1 = region
        if not all(math.isfinite(v) for v in region):
            raise InputError("--region", "values must be finite numbers")
        if not (-90 <= lat0 < lat1 <= 90):
            raise InputError("--region", f"need -90 <= lat_min < lat_max <= 90 (got lat {lat0}, {lat1})",
                             "give lat_min,lat_max,lon_min,lon_max")
        if not (-180 <= lon0 <= 360 and -180 <= lon1 <= 360):
            raise InputError("--region", f"longitudes must lie in [-180, 360] (got {lon0}, {lon1})")


def mismatch_pairs(paths, *, fov_deg: float = 185.0):
    """(true elevation, fitted elevation, water, renderers, contrast) of rendered frames, for training a correction.

    Training, not estimation: the true elevation and the water come from the
    frames' header attributes (``sun_elevation_deg``, ``water``), written by
    the renderer; the fit itself sees only the pixels. Frames without signal
    are dropped.
    """
    from formats import read_frame

    frames = [read_frame(p) for p in paths]
    missing = [str(f.path) for f in frames if "sun_elevation_deg" not in f.attrs or "water" not in f.attrs]
    if missing:
        raise ValueError(f"{missing[0]}: training frames need the renderer's 'sun_elevation_deg' and 'water' "
                         "header attributes")
    # Read once; the fit sees only the pixels (without_truth), the labels come from the headers.
    fit = fit_loaded_frames([f.without_truth() for f in frames], fov_deg=fov_deg)
    curve = _curve(_frame_times(frames), fit, 0.0, None, None)
    keep = curve.used
    e_true = np.array([float(f.attrs["sun_elevation_deg"]) for f in frames])[keep]
    water = np.array([str(f.attrs["water"]) for f in frames])[keep]
    renderer = sorted({str(f.attrs.get("renderer", "unknown")) for f in frames})
    return e_true, curve.elevation_deg[keep], water, renderer, curve.fit.contrast[keep]


def train_correction(paths, *, exclude_waters=(), degree: int = 4, fov_deg: float = 185.0, out=None):
    """Fit :class:`inversion.mismatch.MismatchCorrection` on rendered training frames (never the test water).

    Returns the correction; writes it atomically to ``out`` if given.
    """
    from inversion.mismatch import fit_mismatch_correction

    e_true, e_fit, water, renderer, contrast = mismatch_pairs(paths, fov_deg=fov_deg)
    corr = fit_mismatch_correction(e_true, e_fit, water, degree=degree, exclude=exclude_waters, contrast=contrast,
                                   provenance={"renderer": renderer, "n_frames": int(len(paths)),
                                               "frames_from": sorted({str(Path(p).parent) for p in paths})})
    if out is not None:
        from polargeo.correction_io import save_correction

        save_correction(corr, out)
    return corr


def write_geojson(path, result) -> Path:
    """Write an estimate (a Feature) or several (a FeatureCollection) as GeoJSON, atomically."""
    from formats import write_json

    path = Path(path)
    if isinstance(result, LocateResult):
        write_json(path, result.to_geojson())
    else:
        write_json(path, {"type": "FeatureCollection", "features": [r.to_geojson() for r in result]})
    return path


__all__ = ["ElevationCurve", "LocateResult", "check_locate_options", "fit_frame_files", "fit_loaded_frames", "fit_sequence", "locate_sequence",
           "mismatch_pairs", "train_correction", "write_geojson", "METHODS", "DEFAULT_METHOD", "LEARNED_METHODS",
           "DEFAULT_SIGMA_FLOOR_DEG", "elevation_curve", "parse_methods"]
