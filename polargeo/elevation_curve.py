"""The elevation curve of a sequence: frames → an estimator's per-frame sun elevations (and sigmas).

The first half of the locate pipeline (:mod:`polargeo.locate`): read a
sequence folder or frame files (:mod:`formats`), fit every frame — the
robust sequence fit (:mod:`inversion.sequence_fit`), the single-scattering
frame fit (:mod:`inversion.frame_fit`) or the learned model's curve — and
apply an opt-in mismatch correction (:mod:`inversion.mismatch`). An
estimator sees the Stokes pixels and masks, the UTC times and the camera
block only: never a truth attribute.
"""

from __future__ import annotations

import dataclasses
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
                 water: str | None = None, fit_options: dict[str, Any] | None = None, robust: bool = False,
                 camera_tilt: tuple[float, float] | None = None, surface_tilt: tuple[float, float] | None = None):
    """Read a sequence folder and fit every frame: (Sequence, ElevationCurve).

    ``robust`` fits the water and sky nuisances shared by the sequence
    (:func:`inversion.sequence_fit.fit_sequence`) instead of the
    single-scattering frame fit. ``correction`` (a
    :class:`inversion.mismatch.MismatchCorrection`, a path to one, or None)
    is applied to the fitted elevations and sigmas. ``camera_tilt`` (robust
    only): the camera's lean from the vertical (τ, azimuth b from its
    heading) [°], measured (an inclinometer) under a level surface; the
    curve is then the sun's elevation above the surface. ``surface_tilt``
    (robust only): the other case, a camera along the vertical under a
    surface of known tilt (t_x, t_y) [°] in its frame
    (:func:`inversion.sequence_fit.fit_sequence`); the curve stays the
    sun's elevation above the camera's horizon.
    """
    from formats import read_sequence

    correction = _load_correction(correction, water)   # a bad correction or water fails before any fitting
    tilt = check_camera_tilt(camera_tilt, robust)
    if surface_tilt is not None and (tilt is not None or not robust):
        raise ValueError("surface_tilt: the robust model only, and not with camera_tilt")
    seq = read_sequence(folder)
    stokes, masks = seq.load(check=True)       # InputError for unusable frames or different sizes
    _require_signal(stokes, masks, seq.root)
    nuisances = None
    if robust:
        from inversion.sequence_fit import fit_sequence as fit_robust

        options = dict(fit_options or {})
        if tilt is not None:
            from physics.surface_tilt import surface_tilt_of_camera

            options["surface_tilt"] = tuple(float(v) for v in surface_tilt_of_camera(*tilt))
        elif surface_tilt is not None:
            options["surface_tilt"] = surface_tilt       # checked by the fit
        result = fit_robust(stokes, seq.camera, masks, **options)
        fit, nuisances = result.frames, dict(result.nuisances)
        if tilt is not None:
            e, h = result.sun_above_surface()
            fit = dataclasses.replace(fit, elevation_deg=e, heading_deg=h)
    else:
        from inversion.frame_fit import fit_frames

        fit = fit_frames(stokes, seq.camera, masks, **(fit_options or {}))
    curve = _curve(seq.utc, fit, sigma_floor_deg, correction, water)
    return seq, dataclasses.replace(curve, nuisances=nuisances)


def check_camera_tilt(camera_tilt, robust: bool = True):
    """``camera_tilt`` as (τ, b) [°], or None; the methods that cannot use it refuse it (ValueError)."""
    if camera_tilt is None:
        return None
    from inversion.sequence_fit import MAX_TILT_DEG

    tau, b = (float(v) for v in camera_tilt)
    if not (np.isfinite(tau) and np.isfinite(b)) or not 0.0 <= tau < MAX_TILT_DEG:
        raise ValueError(f"--camera-tilt {tau:g}: give the camera's lean from the vertical in [0, "
                         f"{MAX_TILT_DEG:g})° and a finite --camera-tilt-azimuth")
    if not robust:
        raise ValueError("--camera-tilt is used by the robust model only: --method robust or fused")
    return (tau, b)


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

    correction = _load_correction(correction, water)
    frames = [read_frame(p).without_truth() for p in paths]
    for f in frames:
        check_usable_frame(f.stokes, f.mask, f.path)
    fit = fit_loaded_frames(frames, fov_deg=fov_deg)
    return _curve(_frame_times(frames), fit, sigma_floor_deg, correction, water)


def _load_correction(correction, water: str | None = None):
    """The correction (object, path or None), checked against ``water`` before any frame is fitted.

    ``water='auto'`` needs every per-water curve's median DoLP contrast (stored
    at training time); a correction without them is refused, never silently
    replaced by the pooled curve. A named water must have a curve.
    """
    from inversion.mismatch import MismatchCorrection

    if correction is None:
        return None
    if isinstance(correction, MismatchCorrection):
        corr, where = correction, "--correction"
    else:
        from polargeo.correction_io import load_correction

        corr, where = load_correction(correction), correction
    if water == "auto":
        from formats.errors import InputError

        missing = corr.waters_without_contrast()
        if missing or not corr.per_water:
            what = ("has no per-water curves" if not corr.per_water else
                    f"stores no DoLP contrast for water {', '.join(missing)}")
            raise InputError(where, f"{what}, so --water auto cannot choose a curve",
                             "retrain it with polargeo fit --train-correction, or pass --water NAME "
                             f"({', '.join(sorted(corr.per_water)) or 'no curves'}) or omit --water for the "
                             "pooled curve")
    elif water is not None:
        corr.curve(water)              # an unknown name fails here, before any fitting
    return corr


def _curve(utc, fit, sigma_floor_deg, correction, water) -> ElevationCurve:
    used = ~fit.no_signal & np.isfinite(fit.elevation_deg)
    elev = np.where(used, fit.elevation_deg, np.nan)
    sigma = np.sqrt(np.nan_to_num(fit.sigma_elevation_deg, nan=0.0) ** 2 + float(sigma_floor_deg) ** 2)
    corr = correction                  # loaded and checked against ``water`` by the caller
    if corr is not None:
        if water == "auto":
            water = corr.nearest_water(fit.contrast[used])
            if water is None:
                raise ValueError("--water auto: no usable frame has a finite DoLP contrast to choose a "
                                 "correction curve by; pass --water NAME")
        elev, sigma = corr.apply(elev, sigma, water=water)
    return ElevationCurve(utc=np.asarray(utc), elevation_deg=elev, sigma_deg=sigma,
                          heading_deg=fit.heading_deg, used=used, fit=fit, water=water)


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
                    sigma_floor_deg: float = DEFAULT_SIGMA_FLOOR_DEG, checkpoint=None, region=None,
                    camera_tilt: tuple[float, float] | None = None, surface_tilt: tuple[float, float] | None = None):
    """One method's elevation curve of a sequence folder: (Sequence, ElevationCurve, learned estimate or None).

    Estimators see pixels, masks, UTC times and the camera only (and, if
    measured, the camera's tilt: :func:`fit_sequence`); the learned ones
    also the checkpoint (default: the shipped one).
    """
    from formats import read_sequence

    if method not in METHODS:
        raise ValueError(f"--method {method!r}: unknown method; available {', '.join(METHODS)}")
    check_camera_tilt(camera_tilt, method in ("robust", "fused"))
    est = None
    if method in LEARNED_METHODS:
        from learned.infer import predict_sequence

        est = predict_sequence(folder, checkpoint, solve=False, region=region)
    if method in ("analytic", "robust", "fused"):
        seq, curve = fit_sequence(folder, sigma_floor_deg=sigma_floor_deg, correction=correction, water=water,
                                  robust=method != "analytic", camera_tilt=camera_tilt, surface_tilt=surface_tilt)
        if method == "fused":
            from learned.infer import fuse_with_analytic

            f = fuse_with_analytic(est, curve.utc, curve.elevation_deg, curve.sigma_deg, curve.used)
            e = np.asarray(f.elevation_deg, float)
            curve = dataclasses.replace(curve, elevation_deg=e, sigma_deg=np.asarray(f.sigma_deg, float),
                                        used=np.isfinite(e))
        return seq, curve, est
    return read_sequence(folder), _learned_curve(est), est



__all__ = ["DEFAULT_METHOD", "DEFAULT_SIGMA_FLOOR_DEG", "ElevationCurve", "LEARNED_METHODS", "METHODS",
           "NO_SIGNAL_DOLP", "check_camera_tilt", "elevation_curve", "fit_frame_files", "fit_loaded_frames", "fit_sequence",
           "parse_methods"]
