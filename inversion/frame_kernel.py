"""Steps 2–5 of the frame fit: the jitted, frame-vmapped kernel (:mod:`inversion.frame_fit` describes the model).

For each binned frame: observed AoP unit vectors and DoLP weights
(:func:`_observed`); the cost on a coarse (elevation, heading) grid, whose
best node and best node at least 90° of heading away are the two starts
(:func:`_grid_starts`); Levenberg–Marquardt from both (optimistix,
``throw=False``) with e = 90°·sigmoid(u); a last solve with the loss scale
re-estimated from the residuals (:func:`_rescaled_loss`); the covariance
s²(JᵀJ)⁻¹ (:func:`_frame_uncertainty`) and the fit's quality
(:func:`_frame_quality`). The forward model is a parameter (:class:`SunModel`
here; :mod:`inversion.sequence_fit` passes its own), and one compiled kernel
per (camera, loss, model, options) is cached in the process and, through
:mod:`inversion.compiled`, between processes.

References
----------
.. [1] P. J. Huber, *Robust Statistics*, Wiley (1981), §7.7 (location and
   scale; the re-estimated loss scale).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from numbers import Integral, Real

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from inversion._robust import robust_factor
from inversion.compiled import cached_call, to_device
from inversion.frame_pixels import _CHUNK
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes
from physics.snell import N_WATER
from physics.stokes import dolp

#: Cauchy scale on a pixel's weighted AoP error [°]: pixels much worse than this are down-weighted.
DEFAULT_AOP_SCALE_DEG = 10.0
#: The adaptive loss scale never goes below this [°].
MIN_AOP_SCALE_DEG = 1.0
#: Pixels with DoLP below this carry no usable AoP.
MIN_PIXEL_DOLP = 0.005
#: Coarse grid of the global search.
_GRID_ELEVATIONS = tuple(float(e) for e in np.arange(5.0, 90.0, 10.0))   # 5°, 15°, …, 85°
_GRID_HEADINGS = 24                                                      # every 15°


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
    def tangent(y, args, dy):
        eps = eps64 if y.dtype == jnp.float64 else eps32
        basis = jnp.eye(y.shape[0], dtype=y.dtype) * eps
        points = jnp.concatenate([y + basis, y - basis])            # [2·dim, dim]
        vals = jax.vmap(lambda yy: fn(yy, args))(points)
        jac = (vals[: y.shape[0]] - vals[y.shape[0]:]) / (2.0 * eps)  # [dim, out]
        return jnp.tensordot(dy, jac, axes=1)

    return with_tangent_map(fn, tangent)


def with_tangent_map(fn, tangent):
    """``fn(y, args)`` whose JVP in ``y`` is ``tangent(y, args, ẏ)`` (linear in ẏ); ``args`` are data.

    The one place a residual function gets a hand-written derivative
    (:func:`central_difference_jvp`, and the block-sparse joint residuals of
    :mod:`inversion.sequence_fit`).
    """
    @jax.custom_jvp
    def wrapped(y, args):
        return fn(y, args)

    @wrapped.defjvp
    def _jvp(primals, tangents):
        y, args = primals
        return fn(y, args), tangent(y, args, tangents[0])

    return wrapped


def jitted_least_squares(residuals, max_steps: Integral, tol: Real = 1e-6):
    """A jitted optimistix Levenberg–Marquardt of ``residuals`` (``throw=False``).

    ``solve(x0, args) -> (x, ½‖r(x)‖², success)``.
    """
    @jax.jit
    def solve(x, args):
        sol = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=tol, atol=tol), x, args=args,
                                 max_steps=max_steps, throw=False)
        r = residuals(sol.value, args)
        return sol.value, 0.5 * jnp.sum(r * r), sol.result == optx.RESULTS.successful

    return solve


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
    static = (cam_b, loss, int(max_steps), model, warm, bool(refine))
    parts = [cached_call("frame_kernel", static, run, to_device(sb[i: i + _CHUNK], dtype),
                         to_device(ub[i: i + _CHUNK]), scale, margs, to_device(y[i: i + _CHUNK], dtype))
             for i in range(0, sb.shape[0], _CHUNK)]
    return {k: np.concatenate([np.asarray(p[k]) for p in parts])[:n] for k in parts[0]}



__all__ = ["DEFAULT_AOP_SCALE_DEG", "MIN_AOP_SCALE_DEG", "MIN_PIXEL_DOLP", "SunModel", "central_difference_jvp",
           "jitted_least_squares", "run_kernel", "with_tangent_map"]
