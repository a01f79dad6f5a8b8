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

Steps, one function each:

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

from numbers import Integral, Real

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from inversion._robust import check_loss, robust_factor
from physics.validate import require_positive, require_range
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.single_scattering import single_scattering_stokes
from physics.snell import N_WATER
from physics.stokes import dolp

#: Binned fitting resolution [px] (64x64 frames are binned 2x2).
DEFAULT_FIT_SIZE = 32
#: Cauchy scale on a pixel's weighted AoP error [°]: pixels much worse than this are down-weighted.
DEFAULT_AOP_SCALE_DEG = 10.0
#: The adaptive loss scale never goes below this [°].
MIN_AOP_SCALE_DEG = 1.0
#: Pixels with DoLP below this carry no usable AoP.
MIN_PIXEL_DOLP = 0.005
#: A frame needs this share of its image circle usable...
MIN_PIXEL_FRACTION = 0.1
#: ...a median DoLP at least this (a clear sky through Snell's window gives ~0.1–0.6)...
MIN_MEDIAN_DOLP = 0.01
#: ...and a fit agreement Σw·cos 2Δθ/Σw at least this (0.5 ≈ 30° RMS AoP error; random AoP gives 0).
MIN_AGREEMENT = 0.5
#: Coarse grid of the global search.
_GRID_ELEVATIONS = tuple(float(e) for e in np.arange(5.0, 90.0, 10.0))   # 5°, 15°, …, 85°
_GRID_HEADINGS = 24                                                      # every 15°
_CHUNK = 16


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


# ---------------------------------------------------------------------------
# 1. usable pixels and binning (NumPy, before tracing)


def usable_pixels(stokes, camera: FisheyeCamera, masks=None) -> np.ndarray:
    """Pixels a fit may use: inside the image circle, finite, lit (S0 > 0), and in the mask.

    Parameters
    ----------
    stokes : array [N, H, W, C]
        Stokes frames (C ≥ 3).
    camera : FisheyeCamera
    masks : bool array [N, H, W], optional
        False for saturated/occluded pixels (a frame's ``mask`` channel).

    Returns
    -------
    numpy.ndarray of bool [N, H, W]
    """
    stokes = np.asarray(stokes)
    _, _, inside = pixel_polar(camera)
    ok = np.all(np.isfinite(stokes[..., :3]), axis=-1) & (stokes[..., 0] > 0) & np.asarray(inside)[None]
    if masks is not None:
        ok &= np.asarray(masks, dtype=bool)
    return ok


def bin_frames(stokes, usable, camera: FisheyeCamera, factor: Integral):
    """Average the usable pixels' Stokes vectors over factor×factor blocks.

    Returns
    -------
    stokes_b : numpy.ndarray [N, H/f, W/f, 3]
        Mean Stokes of the usable pixels of each block.
    usable_b : numpy.ndarray of bool [N, H/f, W/f]
        Blocks with at least half their pixels usable.
    camera_b : FisheyeCamera
        The binned camera: block centres as pixel centres, cx' = (cx + ½)/f − ½,
        radius' = radius/f (the same rays as the original block centres).
    """
    f = int(factor)
    stokes, usable = np.asarray(stokes), np.asarray(usable, dtype=bool)
    n, h, w = usable.shape
    hb, wb = h // f, w // f
    s = np.where(usable[..., None], stokes[..., :3], 0.0)[:, : hb * f, : wb * f]
    cnt = usable[:, : hb * f, : wb * f].reshape(n, hb, f, wb, f).sum(axis=(2, 4))
    sb = s.reshape(n, hb, f, wb, f, 3).sum(axis=(2, 4)) / np.maximum(cnt, 1)[..., None]
    cam = camera if f == 1 else FisheyeCamera(height=hb, width=wb, fov_deg=camera.fov_deg,
                                              cx=(camera.cx + 0.5) / f - 0.5,
                                              cy=(camera.cy + 0.5) / f - 0.5,
                                              radius_px=camera.radius_px / f)
    return sb, cnt * 2 >= f * f, cam


# ---------------------------------------------------------------------------
# 2–5. the jitted kernel


def _unit_aop(S):
    """(cos 2θ, sin 2θ) of Stokes images [..., ≥3] and their DoLP; zeros where unpolarized."""
    s1, s2 = S[..., 1], S[..., 2]
    q = s1 * s1 + s2 * s2
    ok = q > 0
    norm = jnp.sqrt(jnp.where(ok, q, 1.0))
    u = jnp.stack([jnp.where(ok, s1 / norm, 0.0), jnp.where(ok, s2 / norm, 0.0)], axis=-1)
    return u, dolp(S)


def _observed(stokes_b, usable_b):
    """Step 2: observed AoP unit vectors, normalised DoLP weights, DoLP, and the usable mask."""
    u, p = _unit_aop(stokes_b)
    use = usable_b & (p >= MIN_PIXEL_DOLP)
    p_med = jnp.nanmedian(jnp.where(use, p, jnp.nan))
    w = jnp.where(use, p / jnp.where(jnp.isfinite(p_med) & (p_med > 0), p_med, 1.0), 0.0)
    return u, w, p, use, p_med


def _elevation_of(y0):
    return 90.0 * jax.nn.sigmoid(y0)


def _logit_elevation(e):
    x = jnp.asarray(e) / 90.0
    return jnp.log(x / (1.0 - x))


def _pixel_residuals(u_model, u_obs, w, scale, loss):
    """Robustified weighted AoP residual vectors [..., 2] (half squared norm = ρ(‖r‖))."""
    r = 0.5 * (u_model - u_obs) * w[..., None]
    q = jnp.sum(r * r, axis=-1)
    return r * robust_factor(q, scale, loss)[..., None]


def _model_unit(e, h, camera, n_water):
    return _unit_aop(single_scattering_stokes(e, h, camera, n_water=n_water))


def central_difference_jvp(fn, eps64: Real = 1e-5, eps32: Real = 3e-3):
    """``fn(y, args)`` whose derivative in ``y`` is by central differences, J = [f(y ± εeᵢ)]/2ε.

    Why: through XLA on CPU, the automatic JVP of the single-scattering
    model costs 10–15x its primal evaluation (measured here at 32² and 64²
    pixels), while the 2·dim(y) extra evaluations of a central difference
    batch into one call of the model. The model is smooth, so the
    truncation error O(ε²) is ~1e-10 (float64) or ~1e-5 (float32)
    relative; the fit's fixed point is set by the residuals, not by the
    Jacobian, and the covariance needs only a few digits. The JVP rule is
    linear in the tangent (J @ ẏ), as JAX requires; ``args`` are data and
    are not differentiated.
    """
    @jax.custom_jvp
    def wrapped(y, args):
        return fn(y, args)

    @wrapped.defjvp
    def _jvp(primals, tangents):
        y, args = primals
        dy = tangents[0]
        eps = eps64 if y.dtype == jnp.float64 else eps32
        basis = jnp.eye(y.shape[0], dtype=y.dtype) * eps
        points = jnp.concatenate([y + basis, y - basis])            # [2·dim, dim]
        vals = jax.vmap(lambda yy: fn(yy, args))(points)
        jac = (vals[: y.shape[0]] - vals[y.shape[0]:]) / (2.0 * eps)  # [dim, out]
        return fn(y, args), jnp.tensordot(dy, jac, axes=1)

    return wrapped


@dataclasses.dataclass(frozen=True)
class SunModel:
    """The forward model of :func:`fit_frames`: pure-water single scattering of the sun.

    A model is a hashable object with ``unit(e, h, camera, margs)`` returning
    the model's AoP unit vectors [..., H, W, 2] and DoLP [..., H, W] at solar
    elevation e [°] and sun heading h [°]; ``margs`` are its traced
    parameters (here the water's refractive index), so one compiled kernel
    serves every value of them.
    """

    def unit(self, e, h, camera, margs):
        return _model_unit(e, h, camera, margs)


def _grid_nodes():
    ge, gh = np.meshgrid(np.array(_GRID_ELEVATIONS), np.arange(_GRID_HEADINGS) * (360.0 / _GRID_HEADINGS),
                         indexing="ij")
    return jnp.asarray(ge.ravel()), jnp.asarray(gh.ravel())


def _grid_starts(u_grid, u_obs, w, scale, loss):
    """Step 3: the best grid node and the best one ≥ 90° of heading away, as LM starts [2, 2]."""
    ge, gh = _grid_nodes()
    r = _pixel_residuals(u_grid, u_obs[None], w[None], scale, loss)
    gcost = 0.5 * jnp.sum(r * r, axis=(1, 2, 3))
    i0 = jnp.argmin(gcost)
    dh = jnp.abs(jnp.mod(gh - gh[i0] + 180.0, 360.0) - 180.0)
    i1 = jnp.argmin(jnp.where(dh >= 90.0, gcost, jnp.inf))
    starts = jnp.stack([jnp.stack([_logit_elevation(ge[i]), gh[i]]) for i in (i0, i1)])
    return starts.astype(u_obs.dtype)


def _levenberg_marquardt(residuals, y, args, max_steps):
    """Step 4: one optimistix LM solve (``throw=False``); the solution and whether it succeeded."""
    tol = 1e-8 if y.dtype == jnp.float64 else 1e-5
    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(residuals, solver, y, args=args, max_steps=max_steps, throw=False)
    return sol.value, sol.result == optx.RESULTS.successful


def _rescaled_loss(u_m, u_obs, w, use, scale):
    """Loss scale 2.385·(1.4826·MAD) of the residuals seen, within [1°, scale].

    95 % Cauchy efficiency at 2.385σ (Huber 1981 §7.7): a tight scale
    rejects occluders, a loose one keeps noisy frames fair.
    """
    r_pix = jnp.linalg.norm(0.5 * (u_m - u_obs) * w[..., None], axis=-1)
    sigma_pix = 1.4826 * jnp.nanmedian(jnp.where(use, r_pix, jnp.nan))
    return jnp.clip(2.385 * sigma_pix, math.radians(MIN_AOP_SCALE_DEG), scale)


def _frame_uncertainty(residuals, y, args, n_use):
    """Step 5a: covariance of (elevation, heading) [°²] from s²(JᵀJ)⁻¹ in (u, h), mapped to e."""
    jac = jax.jacfwd(residuals)(y, args)                       # [2P, 2]
    res = residuals(y, args)
    s2 = jnp.sum(res * res) / jnp.maximum(2.0 * n_use - 2.0, 1.0)
    cov_y = s2 * jnp.linalg.pinv(jac.T @ jac)
    e = _elevation_of(y[0])
    d = jnp.stack([e * (90.0 - e) / 90.0, 1.0])
    return cov_y * d[:, None] * d[None, :]


def _frame_quality(u_m, p_m, u_obs, w, p_obs, use):
    """Step 5b: weighted RMS AoP residual [°], agreement Σw cos 2Δθ/Σw, DoLP contrast."""
    dtheta = 0.5 * jnp.arctan2(u_obs[..., 0] * u_m[..., 1] - u_obs[..., 1] * u_m[..., 0],
                               jnp.sum(u_obs * u_m, axis=-1))
    sw = jnp.maximum(jnp.sum(w), 1e-30)
    rms = jnp.degrees(jnp.sqrt(jnp.sum(w * dtheta**2) / sw))
    agreement = jnp.sum(w * jnp.cos(2.0 * dtheta)) / sw
    usef = use.astype(p_m.dtype)
    contrast = jnp.sum(usef * p_obs * p_m) / jnp.maximum(jnp.sum(usef * p_m * p_m), 1e-30)
    return rms, agreement, contrast


@functools.lru_cache(maxsize=16)
def _kernel(camera: FisheyeCamera, loss: str, max_steps: Integral, model=SunModel(), warm: bool = False,
            refine: bool = True):
    """The jitted, frame-vmapped fit for one binned camera, loss and forward model (cached).

    ``run(stokes_b, usable_b, scale, margs, y0)``: with ``warm`` the LM starts
    from ``y0`` [N, 2] (logit elevation, heading) of a previous fit, else
    from the grid search (``y0`` ignored); ``refine`` adds the solve with the
    re-estimated loss scale (intermediate passes of an alternation skip it).
    """
    def plain_residuals(y, args):
        u_obs, w, scale, margs = args
        u_m, _ = model.unit(_elevation_of(y[0]), y[1], camera, margs)
        return _pixel_residuals(u_m, u_obs, w, scale, loss).reshape(-1)

    residuals = central_difference_jvp(plain_residuals)

    def cost(y, args):
        r = residuals(y, args)
        return 0.5 * jnp.sum(r * r)

    def one_frame(stokes_b, usable_b, u_grid, scale, margs, y0):
        u_obs, w, p_obs, use, p_med = _observed(stokes_b, usable_b)
        args = (u_obs, w, scale, margs)
        if warm:
            y, ok0 = _levenberg_marquardt(residuals, y0.astype(u_obs.dtype), args, max_steps)
        else:
            starts = _grid_starts(u_grid, u_obs, w, scale, loss)
            ys, _ = jax.vmap(lambda y_: _levenberg_marquardt(residuals, y_, args, max_steps))(starts)
            y = ys[jnp.argmin(jax.vmap(lambda y_: cost(y_, args))(ys))]
        ok = ok0 if warm else jnp.array(True)
        if refine:
            u_m, _ = model.unit(_elevation_of(y[0]), y[1], camera, margs)
            args = (u_obs, w, _rescaled_loss(u_m, u_obs, w, use, scale), margs)
            y, ok = _levenberg_marquardt(residuals, y, args, max_steps)
        n_use = jnp.sum(use)
        if not refine:   # an intermediate pass: estimates only
            return dict(y=y, scale=args[2], ok=ok, n_pixels=n_use, median_dolp=p_med)
        cov = _frame_uncertainty(residuals, y, args, n_use)
        e = _elevation_of(y[0])
        u_m, p_m = model.unit(e, y[1], camera, margs)
        rms, agreement, contrast = _frame_quality(u_m, p_m, u_obs, w, p_obs, use)
        return dict(elevation=e, heading=jnp.mod(y[1], 360.0), cov=cov, ok=ok, rms=rms,
                    agreement=agreement, contrast=contrast, n_pixels=n_use, median_dolp=p_med,
                    cost=cost(y, args), y=y, scale=args[2])

    @jax.jit
    def run(stokes_b, usable_b, scale, margs, y0):
        ge, gh = _grid_nodes()
        u_grid = None if warm else model.unit(ge, gh, camera, margs)[0]
        return jax.vmap(one_frame, in_axes=(0, 0, None, None, None, 0))(stokes_b, usable_b, u_grid, scale,
                                                                      margs, y0)

    return run


# ---------------------------------------------------------------------------
# public API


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


def prepare_frames(stokes, camera: FisheyeCamera, masks=None, fit_size: Integral | None = DEFAULT_FIT_SIZE):
    """Check, mask and bin Stokes frames for a kernel: (stokes_b, usable_b, binned camera, N).

    The outputs are padded to a multiple of the kernel's chunk of frames.
    """
    S = np.asarray(stokes, dtype=np.float64)
    if S.ndim == 3:
        S = S[None]
        masks = None if masks is None else np.asarray(masks)[None]
    if S.ndim != 4 or S.shape[-1] < 3:
        raise ValueError(f"stokes must be [N, H, W, 3 or 4] (got shape {S.shape})")
    if S.shape[1:3] != (camera.height, camera.width):
        raise ValueError(f"frames are {S.shape[1]}x{S.shape[2]} px but the camera is "
                         f"{camera.height}x{camera.width}; give the camera of these frames")
    if masks is not None and np.shape(masks) != S.shape[:3]:
        raise ValueError(f"masks must be [N, H, W] = {S.shape[:3]} (got {np.shape(masks)})")
    usable = usable_pixels(S, camera, masks)
    factor = 1 if not fit_size else max(1, camera.width // int(fit_size))
    sb, ub, cam_b = bin_frames(S, usable, camera, factor)
    n = S.shape[0]
    pad = (-n) % _CHUNK
    if pad:
        sb = np.concatenate([sb, np.repeat(sb[-1:], pad, axis=0)])
        ub = np.concatenate([ub, np.repeat(ub[-1:], pad, axis=0)])
    return sb, ub, cam_b, n


def run_kernel(sb, ub, cam_b, n, *, loss="cauchy", max_steps=60, model=SunModel(), margs=N_WATER,
               aop_scale_deg=DEFAULT_AOP_SCALE_DEG, y0=None, refine=True) -> dict:
    """Run the frame kernel of ``model`` over prepared frames in chunks; per-frame NumPy outputs [N].

    ``y0`` [N, 2] (logit elevation, heading) warm-starts a single LM per
    frame instead of the grid search; ``refine=False`` skips the re-scaled
    solve and returns only ``y``, ``scale``, ``ok``, ``n_pixels``, ``median_dolp``.
    """
    warm = y0 is not None
    run = _kernel(cam_b, loss, int(max_steps), model, warm, bool(refine))
    dtype = jnp.result_type(float)
    scale = math.radians(float(aop_scale_deg))
    y = np.zeros((sb.shape[0], 2)) if y0 is None else np.concatenate(
        [np.asarray(y0, float), np.zeros((sb.shape[0] - len(y0), 2))])
    if warm and len(y0) < sb.shape[0]:
        y[len(y0):] = y[len(y0) - 1]
    parts = [run(jnp.asarray(sb[i: i + _CHUNK], dtype), jnp.asarray(ub[i: i + _CHUNK]), scale, margs,
                 jnp.asarray(y[i: i + _CHUNK], dtype)) for i in range(0, sb.shape[0], _CHUNK)]
    return {k: np.concatenate([np.asarray(p[k]) for p in parts])[:n] for k in parts[0]}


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


__all__ = ["FrameFit", "SunModel", "bin_frames", "fit_frames", "frame_fit_result", "prepare_frames",
           "run_kernel", "usable_pixels"]
