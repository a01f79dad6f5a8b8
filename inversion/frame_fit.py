"""Per-frame fit of the analytic single-scattering model: sun elevation and heading from one frame.

The angle of polarization seen through Snell's window is shaped mainly by
the sun's elevation; the sun's heading relative to the camera only rotates
it (paper §2). Each frame is fitted with the analytic model of
:mod:`physics.single_scattering` — unknowns the solar elevation e and the
sun's heading relative to the camera h (sun azimuth − camera heading) — by
robust least squares on the π-periodic AoP:

    rₚ = wₚ · ½ (u(θₚᵐᵒᵈᵉˡ) − u(θₚᵒᵇˢ)),   u(θ) = (cos 2θ, sin 2θ),

so ‖rₚ‖ ≈ wₚ·|Δθₚ| [rad] for small errors, with wₚ the observed DoLP
(normalised by its median): the AoP shot noise is σ_θ ∝ 1/DoLP
(:mod:`physics.noise`), so this weighting whitens it. The fit uses the
pure-water model (molecular scattering, water index only). The model's AoP
does not depend on attenuation (σ_t, albedo, depth), but it does depend on
particle content at low sun, because the refracted sun is Fresnel-polarized
(about 5° RMS at 20° elevation for particle-dominated water, 0 at the zenith;
see :mod:`physics.single_scattering`). That part of the model mismatch, with
multiple scattering and skylight, is what :mod:`inversion.mismatch` absorbs.
A Cauchy loss on ‖rₚ‖ limits occluded or glinting pixels.

Steps, one function each (step 1 in :mod:`inversion.frame_pixels`, steps 2–5,
the jitted kernel, in :mod:`inversion.frame_kernel`; this module keeps the
public names and turns the kernel's outputs into a :class:`FrameFit`):

1. :func:`usable_pixels` and :func:`bin_frames` — mask saturated, occluded,
   dark and out-of-circle pixels, then bin the Stokes images (Stokes
   parameters are additive, so binning a smooth pattern loses almost no
   information and cuts the cost by the binning factor squared).
2. :func:`_observed` — observed AoP unit vectors, DoLP weights.
3. The cost on a grid of (elevation, heading) (:func:`_grid_starts`:
   model images computed once per call, shared by all frames); the best
   node and the best node at least 90° of heading away from it become
   the two starts (multi-start over heading, so the fit cannot settle on a
   wrong branch of the pattern's near-symmetry).
4. Levenberg–Marquardt (optimistix, ``throw=False``, result inspected) from
   both starts with e = 90°·sigmoid(u) (keeps 0° < e < 90°); the lower
   cost wins and is refined once more with the loss scale re-estimated
   from its residuals (robust location-and-scale, Huber 1981 §7.7).
5. :func:`_frame_uncertainty` — covariance ``s²(JᵀJ)⁻¹`` from the Jacobian
   of the weighted residuals, scaled by their variance s² (no pixel noise
   level is assumed); quality: DoLP-weighted RMS AoP residual and the
   agreement ``Σ w cos 2Δθ / Σ w`` (1 perfect, 0 random); the DoLP contrast
   k = observed / modelled DoLP (a multiple-scattering indicator, solved in
   closed form); a no-signal flag.

The whole chain is ``jit``-compiled and ``vmap``-ped over frames.

Notes
-----
The Jacobian uncertainty assumes independent pixel errors. Model mismatch
(multiple scattering, skylight) makes them correlated, so it understates
the real error; :func:`inversion.geolocate.geolocate` rescales the sigmas
from the residual scatter of the whole curve, and :mod:`inversion.mismatch`
corrects the bias.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery", §2.
.. [2] G. Horváth, D. Varjú, "Polarized Light in Animal Vision", Springer
   (2004), ch. 14 (underwater polarization through Snell's window).
.. [3] J. S. Tyo et al., Applied Optics 45(22), 5453 (2006) (AoP noise ∝ 1/DoLP).
"""

from __future__ import annotations

import dataclasses
import math
from numbers import Integral, Real
from typing import Any

import numpy as np

from inversion._robust import check_loss
from inversion.frame_kernel import (DEFAULT_AOP_SCALE_DEG, MIN_AOP_SCALE_DEG, MIN_PIXEL_DOLP, SunModel,
                                    central_difference_jvp, run_kernel)
from inversion.frame_pixels import DEFAULT_FIT_SIZE, bin_frames, prepare_frames, usable_pixels
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.snell import N_WATER
from physics.validate import require_positive, require_range

#: A frame needs this share of its image circle usable...
MIN_PIXEL_FRACTION = 0.1
#: ...a median DoLP at least this (a clear sky through Snell's window gives ~0.1–0.6)...
MIN_MEDIAN_DOLP = 0.01
#: ...and a fit agreement Σw·cos 2Δθ/Σw at least this (0.5 ≈ 30° RMS AoP error; random AoP gives 0).
MIN_AGREEMENT = 0.5


@dataclasses.dataclass(frozen=True)
class FrameFit:
    """Per-frame results of :func:`fit_frames` (arrays of length N = frames).

    Attributes
    ----------
    elevation_deg : numpy.ndarray [N]
        Fitted solar elevation [°]; NaN where ``no_signal``.
    heading_deg : numpy.ndarray [N]
        Sun azimuth − camera heading [°] in [0, 360); NaN where ``no_signal``.
    sigma_elevation_deg, sigma_heading_deg : numpy.ndarray [N]
        1-σ from the Jacobian, scaled by the residual variance [°].
    cov_deg2 : numpy.ndarray [N, 2, 2]
        Covariance of (elevation, heading) [°²].
    contrast : numpy.ndarray [N]
        Observed DoLP / modelled single-scattering DoLP (least squares over
        usable pixels) [unitless]; < 1 with multiple scattering or skylight.
    rms_aop_deg : numpy.ndarray [N]
        DoLP-weighted RMS AoP residual [°].
    agreement : numpy.ndarray [N]
        Σ w cos 2Δθ / Σ w [unitless]: 1 for a perfect fit, ≈ 0 for noise.
    n_pixels : numpy.ndarray [N]
        Usable (binned) pixels.
    median_dolp : numpy.ndarray [N]
        Median observed DoLP of usable pixels [unitless].
    converged : numpy.ndarray [N] of bool
        optimistix reported success.
    no_signal : numpy.ndarray [N] of bool
        The frame carries no usable polarization signal (night, overcast,
        occluded): see ``reasons``.
    reasons : tuple of str [N]
        Why a frame is rejected ("" when it is not).
    flags : tuple of str [N]
        Why a kept frame counts less ("" when it does not): a solve that did
        not converge keeps its estimate with its sigma inflated 3x.
    """

    elevation_deg: np.ndarray
    heading_deg: np.ndarray
    sigma_elevation_deg: np.ndarray
    sigma_heading_deg: np.ndarray
    cov_deg2: np.ndarray
    contrast: np.ndarray
    rms_aop_deg: np.ndarray
    agreement: np.ndarray
    n_pixels: np.ndarray
    median_dolp: np.ndarray
    converged: np.ndarray
    no_signal: np.ndarray
    reasons: tuple[str, ...]
    flags: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.elevation_deg.size)

    def rows(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per frame."""
        def f(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return [{"elevation_deg": f(self.elevation_deg[i]), "heading_deg": f(self.heading_deg[i]),
                 "sigma_elevation_deg": f(self.sigma_elevation_deg[i]),
                 "sigma_heading_deg": f(self.sigma_heading_deg[i]), "contrast": f(self.contrast[i]),
                 "rms_aop_deg": f(self.rms_aop_deg[i]), "agreement": f(self.agreement[i]),
                 "n_pixels": int(self.n_pixels[i]), "median_dolp": f(self.median_dolp[i]),
                 "converged": bool(self.converged[i]), "no_signal": bool(self.no_signal[i]),
                 "reason": self.reasons[i],
                 "flag": self.flags[i] if self.flags else ""} for i in range(len(self))]



def fit_frames(stokes, camera: FisheyeCamera, masks=None, *, n_water: Real = N_WATER,
               fit_size: Integral | None = DEFAULT_FIT_SIZE, loss: str = "cauchy",
               aop_scale_deg: Real = DEFAULT_AOP_SCALE_DEG, max_steps: Integral = 60) -> FrameFit:
    """Fit solar elevation and relative sun heading to each frame.

    Parameters
    ----------
    stokes : array [N, H, W, C] or [H, W, C]
        Stokes frames (S0, S1, S2[, S3]) in the image frame of docs/design.md.
    camera : FisheyeCamera
        The camera that took them (size must match the frames).
    masks : bool array [N, H, W] or [H, W], optional
        False marks saturated or occluded pixels.
    n_water : float
        Refractive index of the water [unitless].
    fit_size : int or None
        Frames are binned to about this width [px] before fitting (None: no binning).
    loss : {'cauchy', 'huber', 'l2'}
        Robust loss on each pixel's weighted AoP error.
    aop_scale_deg : float
        Scale of the robust loss, as an AoP error at median DoLP [°], for the
        search; the final refinement re-scales it to 2.385·(1.4826·MAD) of the
        residuals, between 1° and this value.
    max_steps : int
        Levenberg–Marquardt step limit.

    Returns
    -------
    FrameFit

    Raises
    ------
    ValueError
        Frames whose size does not match the camera, fewer than 3 Stokes
        channels, a bad option.
    """
    loss = check_loss(loss)
    require_positive("aop_scale_deg", aop_scale_deg)
    require_range("n_water", n_water, 1.0, None)
    sb, ub, cam_b, n = prepare_frames(stokes, camera, masks, fit_size)
    out = run_kernel(sb, ub, cam_b, n, loss=loss, max_steps=max_steps, model=SunModel(),
                     margs=float(n_water), aop_scale_deg=aop_scale_deg)
    return frame_fit_result(out, cam_b)



#: Sigma inflation of a frame whose Levenberg–Marquardt solve did not report success.
UNCONVERGED_SIGMA_FACTOR = 3.0


def frame_fit_result(out: dict, cam_b: FisheyeCamera) -> "FrameFit":
    """The :class:`FrameFit` of a kernel's outputs (quality flags, NaN for rejected frames)."""
    return _frame_fit(out, int(np.asarray(pixel_polar(cam_b)[2]).sum()))


def _frame_fit(o: dict, circle_pixels: Integral) -> FrameFit:
    n_pix = o["n_pixels"].astype(int)
    reasons = []
    for i in range(n_pix.size):
        if n_pix[i] < MIN_PIXEL_FRACTION * circle_pixels:
            reasons.append(f"only {n_pix[i]} of {circle_pixels} pixels usable (dark, masked or unpolarized)")
        elif not (o["median_dolp"][i] >= MIN_MEDIAN_DOLP):
            reasons.append(f"median DoLP {o['median_dolp'][i]:.4f} < {MIN_MEDIAN_DOLP} (no polarization signal)")
        elif not (o["agreement"][i] >= MIN_AGREEMENT):
            reasons.append(f"AoP pattern does not match the model (agreement {o['agreement'][i]:.2f} "
                           f"< {MIN_AGREEMENT})")
        else:
            reasons.append("")
    bad = np.array([bool(r) for r in reasons])
    # A frame whose last LM solve hit its step limit or stalled keeps its
    # estimate but counts less: its covariance is inflated (sigma x 3).
    ok = o["ok"].astype(bool)
    flags = tuple("" if (ok[i] or bad[i]) else
                  f"not converged: sigma x {UNCONVERGED_SIGMA_FACTOR:g}" for i in range(n_pix.size))
    inflate = np.where(ok, 1.0, UNCONVERGED_SIGMA_FACTOR ** 2)[:, None, None]
    cov = np.where(bad[:, None, None], np.nan, o["cov"] * inflate)
    nan_if_bad = lambda x: np.where(bad, np.nan, x)  # noqa: E731
    return FrameFit(
        elevation_deg=nan_if_bad(o["elevation"]), heading_deg=nan_if_bad(o["heading"]),
        sigma_elevation_deg=np.sqrt(cov[:, 0, 0]), sigma_heading_deg=np.sqrt(cov[:, 1, 1]),
        cov_deg2=cov, contrast=nan_if_bad(o["contrast"]), rms_aop_deg=o["rms"], agreement=o["agreement"],
        n_pixels=n_pix, median_dolp=o["median_dolp"], converged=ok, no_signal=bad,
        reasons=tuple(reasons), flags=flags)



__all__ = ["DEFAULT_AOP_SCALE_DEG", "DEFAULT_FIT_SIZE", "MIN_AGREEMENT", "MIN_AOP_SCALE_DEG", "MIN_MEDIAN_DOLP",
           "MIN_PIXEL_DOLP", "MIN_PIXEL_FRACTION", "UNCONVERGED_SIGMA_FACTOR", "FrameFit", "SunModel", "bin_frames",
           "central_difference_jvp", "fit_frames", "frame_fit_result", "prepare_frames", "run_kernel",
           "usable_pixels"]
