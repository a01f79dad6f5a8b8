"""The nuisance step of the robust sequence fit: θ given the frames (or jointly with them).

The alternation of :mod:`inversion.sequence_fit` holds the frames' (e, h) at
their current estimates and fits the sequence's nuisances θ to up to
:data:`NUISANCE_FRAMES` usable frames' robust residuals, stacked, plus weak
Gaussian priors (an optimistix Levenberg–Marquardt, ``throw=False``). At
fixed suns the model is a fixed mix of images (:meth:`RobustModel.basis`),
computed once per step, so each of the solver's evaluations is a
contraction instead of a model evaluation. The joint variant fits θ and the
frames together with a block-sparse Jacobian.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from inversion.compiled import cached_call, to_device
from inversion.frame_kernel import (_elevation_of, _observed, _pixel_residuals, _unit_aop, central_difference_jvp,
                                    jitted_least_squares, with_tangent_map)
from inversion.robust_model import NUISANCES, PRIOR_LOGIT_SIGMA

#: The nuisance step uses at most this many frames, spread evenly over the usable ones (cost). 16
#: instead of 32 and :data:`NUISANCE_STEPS` 15 instead of 40 were chosen together on the development
#: protocol (docs/evaluation.md): the same positions and elevations, the robust fit ~40 % faster.
NUISANCE_FRAMES = 16
#: LM steps of one nuisance step: an inner step of the alternation need not converge (it never did in 40).
NUISANCE_STEPS = 15


def _joint_residuals(camera, model, loss):
    """Residuals of the joint problem z = (θ [P], y₁ … y_N [N, 2]) with a block-sparse central-difference JVP.

    Frame i's residuals depend on y_i and θ only, so the Jacobian is computed
    per frame (2·(2 + P) model evaluations: ±ε on each coordinate) instead of
    densely over all P + 2N coordinates; under ``jax.linearize`` (what the
    optimistix solver does) it is computed once per step and the tangent map
    is a contraction.
    """
    P = len(NUISANCES)

    def frame_res(yi, t, ui, wi, si, sky):
        u_m, _ = model.unit(_elevation_of(yi[0]), yi[1], camera, (t, sky))
        return _pixel_residuals(u_m, ui, wi, si, loss).reshape(-1)

    def split(z, n):
        return z[:P], z[P:].reshape(n, 2)

    def primal(z, args):
        u_obs, w, scale, sky, t0 = args
        t, y = split(z, u_obs.shape[0])
        r = jax.vmap(frame_res, in_axes=(0, None, 0, 0, 0, None))(y, t, u_obs, w, scale, sky)
        return jnp.concatenate([r.reshape(-1), (t - t0) / PRIOR_LOGIT_SIGMA])

    def tangent(z, args, dz):
        u_obs, w, scale, sky, t0 = args
        n = u_obs.shape[0]
        t, y = split(z, n)
        dt, dy = split(dz, n)
        eps = 1e-5 if z.dtype == jnp.float64 else 3e-3
        basis = jnp.eye(2 + P, dtype=z.dtype) * eps                    # (y0, y1, t_1..t_P)

        def frame_jac(yi, ui, wi, si):
            pts = jnp.concatenate([basis, -basis])
            vals = jax.vmap(lambda d: frame_res(yi + d[:2], t + d[2:], ui, wi, si, sky))(pts)
            return (vals[:2 + P] - vals[2 + P:]) / (2.0 * eps)         # [2 + P, 2·pixels]

        jac = jax.vmap(frame_jac)(y, u_obs, w, scale)                  # [N, 2 + P, 2·pixels]
        d = jnp.concatenate([dy, jnp.broadcast_to(dt, (n, P))], axis=1)  # [N, 2 + P]
        out = jnp.einsum("nk,nkp->np", d, jac).reshape(-1)
        return jnp.concatenate([out, dt / PRIOR_LOGIT_SIGMA])

    return with_tangent_map(primal, tangent)


@functools.lru_cache(maxsize=8)
def _joint_solver(camera, model, loss, max_steps):
    """The jitted joint LM over (θ, frame subset's y) for one camera, model and loss (compiled once)."""
    return jitted_least_squares(_joint_residuals(camera, model, loss), max_steps)


@functools.lru_cache(maxsize=8)
def _basis_kernel(camera, model):
    """B [N, J, H, W, 3] of :meth:`RobustModel.basis` at each frame's (logit e, h) ``y`` [N, 2]."""
    return jax.jit(jax.vmap(lambda yi, sky: model.basis(_elevation_of(yi[0]), yi[1], camera, sky), in_axes=(0, None)))


def _fixed_frame_residuals(camera, model, loss):
    """Stacked robust residuals of frames at fixed (e, h), as a function of θ (plus the priors)."""
    def plain(t, args):
        basis, u_obs, w, scale, t0 = args
        c = model.coefficients(t)

        def one(bi, ui, wi, si):
            u_m, _ = _unit_aop(jnp.tensordot(c, bi, axes=1))
            return _pixel_residuals(u_m, ui, wi, si, loss).reshape(-1)

        r = jax.vmap(one)(basis, u_obs, w, scale).reshape(-1)
        return jnp.concatenate([r, (t - t0) / PRIOR_LOGIT_SIGMA])

    return central_difference_jvp(plain)


@functools.lru_cache(maxsize=8)
def _alternate_solver(camera, model, loss, max_steps):
    """The jitted θ-only LM (frames held at their current estimates), compiled once."""
    return jitted_least_squares(_fixed_frame_residuals(camera, model, loss), max_steps)


#: Step 2 of the frame fit over a stack of frames, one compiled program (called from host code).
_observed_frames = jax.jit(jax.vmap(_observed))


def _fit_nuisances(sb, ub, cam_b, model, loss, out, keep, t, sky, t0, joint=False, max_steps=NUISANCE_STEPS):
    """θ given up to ``NUISANCE_FRAMES`` usable frames: frames held fixed (alternation) or fitted jointly."""
    idx = np.flatnonzero(keep)
    idx = idx[np.unique(np.round(np.linspace(0, idx.size - 1, min(NUISANCE_FRAMES, idx.size))).astype(int))]
    u_obs, w, _, _, _ = _observed_frames(to_device(sb[idx]), to_device(ub[idx]))
    scale = to_device(out["scale"][idx], u_obs.dtype)
    y = to_device(out["y"][idx], u_obs.dtype)
    t0 = to_device(t0, u_obs.dtype)
    if joint:
        z = jnp.concatenate([to_device(t, u_obs.dtype), y.reshape(-1)])
        value, cost, ok = cached_call("joint_nuisances", (cam_b, model, loss, int(max_steps)),
                                      _joint_solver(cam_b, model, loss, int(max_steps)), z,
                                      (u_obs, w, scale, sky, t0))
        value = value[:len(NUISANCES)]
    else:
        basis = cached_call("nuisance_basis", (cam_b, model), _basis_kernel(cam_b, model), y, sky)
        value, cost, ok = cached_call("nuisances", (cam_b, model, loss, int(max_steps)),
                                      _alternate_solver(cam_b, model, loss, int(max_steps)),
                                      to_device(t, u_obs.dtype), (basis, u_obs, w, scale, t0))
    return np.asarray(value), float(cost), bool(ok)


__all__ = ["NUISANCE_FRAMES", "NUISANCE_STEPS"]
