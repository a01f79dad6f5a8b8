"""The steps of the geolocation solver, one function each (see :mod:`inversion.geolocate`).

Grid costs, grid minima, Levenberg–Marquardt refinement (optimistix), the
robust noise scale, distinct modes and the uncertainty, composed by
:func:`_solve_one` (jitted, one sequence).
"""

from __future__ import annotations


import functools
import math

import jax
import jax.numpy as jnp
import optimistix as optx

from inversion._robust import robust_residual, robust_weight
from physics.geodesy import latlon_from_unit_vector, unit_vector_from_latlon
from inversion.solver_input import _BARRIER_COST, _SAME_POINT_DEG, _TILE, _inside
from inversion.solver_model import _cost, _normalise, _predict, _split


def _grid_costs(terms, elev, sigma_wide, used, grid_lat, grid_lon, scale, loss):
    """Step 1: the objective at every grid node [G] (widened sigmas, no bias term)."""
    return _cost(terms, elev, sigma_wide, used, grid_lat, grid_lon, scale, loss)


def _grid_minima(cost, shape, periodic, n_starts):
    """Step 2: indices of the ``n_starts`` lowest 8-neighbourhood local minima of the grid
    (the lowest node overall when there are none; repeated when there are fewer).

    Selection is two-stage (the lowest node per tile of one row × 15
    columns, then the lowest tiles): a full ``top_k`` over 10⁴ nodes costs
    more on CPU than the whole grid evaluation.
    """
    c = cost.reshape(shape)
    big = jnp.inf
    padded = jnp.pad(c, ((1, 1), (0, 0)), constant_values=big)
    if periodic:
        padded = jnp.concatenate([padded[:, -1:], padded, padded[:, :1]], axis=1)
    else:
        padded = jnp.pad(padded, ((0, 0), (1, 1)), constant_values=big)
    is_min = jnp.ones(shape, bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == 0 and dj == 0:
                continue
            nb = padded[1 + di: 1 + di + shape[0], 1 + dj: 1 + dj + shape[1]]
            is_min &= c <= nb
    # Minima first (by cost), then, if there are fewer minima than starts, the lowest other nodes.
    offset = jnp.max(cost) - jnp.min(cost) + 1.0
    ranked = jnp.where(is_min, c, c + offset)
    tw = min(_TILE, shape[1])
    n_tiles = -(-shape[1] // tw)
    ranked = jnp.pad(ranked, ((0, 0), (0, n_tiles * tw - shape[1])), constant_values=big)
    tiles = ranked.reshape(shape[0], n_tiles, tw)
    tile_min = jnp.min(tiles, axis=-1).ravel()
    tile_arg = jnp.argmin(tiles, axis=-1).ravel()
    k = min(n_starts, tile_min.size)
    _, best = jax.lax.top_k(-tile_min, k)
    row, tile = best // n_tiles, best % n_tiles
    idx = row * shape[1] + tile * tw + tile_arg[best]
    # Starts that are not local minima repeat the best one: a start on a
    # slope far from any basin would only make the vectorised
    # Levenberg–Marquardt loop run longer for every start.
    return jnp.where(is_min.ravel()[idx], idx, idx[0])


def _lm_residuals(y, args):
    terms, elev, sigma, used, scale, loss, bias_model = args
    lat, lon, beta = _split(y, bias_model)
    z = (elev - _predict(terms, lat, lon, beta, bias_model)) / sigma
    return jnp.where(used, robust_residual(z, scale, loss), 0.0)


def _refine(terms, elev, sigmas, used, y0, scale, loss, bias_model, max_steps, coarse_first=False):
    """Step 3: Levenberg–Marquardt from each start [K, P], once per stage of sigmas (wide to true).

    With ``coarse_first`` the first stage stops at 1e-4° (it only has to
    reach the basin); the others at 1e-8° (float64) or 1e-5° (float32).
    """
    fine = 1e-8 if elev.dtype == jnp.float64 else 1e-5
    fn = lambda y, args: _lm_residuals(y, (*args, loss, bias_model))  # noqa: E731 (static options)

    def one(y):
        steps = 0
        for i, sig in enumerate(sigmas):
            tol = 1e-4 if (coarse_first and i == 0) else fine
            solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
            sol = optx.least_squares(fn, solver, y, args=(terms, elev, sig, used, scale),
                                     max_steps=max_steps, throw=False)
            y, steps = sol.value, steps + sol.stats["num_steps"]
        return _normalise(y), sol.result == optx.RESULTS.successful, steps

    return jax.vmap(one)(y0)


def _noise_scale(terms, elev, sigma, used, y, bias_model):
    """Robust ratio of the residual scatter to the given sigmas: 1.4826·MAD(z), dof-corrected.

    Consistent for Gaussian residuals (Hampel 1974) and unmoved by a few
    outliers; ≈ 1 when the sigmas are right.
    """
    lat, lon, beta = _split(y, bias_model)
    z = (elev - _predict(terms, lat, lon, beta, bias_model)) / sigma
    n = jnp.sum(used)
    mad = jnp.nanmedian(jnp.where(used, jnp.abs(z), jnp.nan))
    return 1.4826 * mad * jnp.sqrt(n / jnp.maximum(n - y.shape[-1], 1.0))


def _distinct_modes(terms, elev, sigma, used, y, cost, scale, loss, bias_model):
    """Step 4: order refined solutions [K, P] by cost and keep one per basin.

    Two solutions share a basin when they nearly coincide or when the cost
    along the great-circle arc between them (β interpolated linearly) never
    exceeds the worse endpoint by more than ``_BARRIER_COST``. Returns the
    sorted solutions, their costs, a keep mask and the sort order.
    """
    order = jnp.argsort(cost)
    y, cost = y[order], cost[order]
    lat, lon, beta = _split(y, bias_model)
    k = lat.shape[0]
    u = unit_vector_from_latlon(lat, lon)  # [K, 3]
    t = jnp.linspace(0.0, 1.0, 10)[1:-1]
    path = (1 - t)[None, None, :, None] * u[:, None, None, :] + t[None, None, :, None] * u[None, :, None, :]
    plat, plon = latlon_from_unit_vector(path)  # [K, K, T]
    pbeta = (1 - t)[None, None, :] * beta[:, None, None] + t[None, None, :] * beta[None, :, None]
    barrier = jnp.max(_cost(terms, elev, sigma, used, plat, plon, scale, loss, pbeta, bias_model), axis=-1)
    close = jnp.clip(u @ u.T, -1.0, 1.0) > math.cos(math.radians(_SAME_POINT_DEG))
    same = close | (barrier <= jnp.maximum(cost[:, None], cost[None, :]) + _BARRIER_COST)
    keep = [jnp.asarray(True)]
    for i in range(1, k):
        dup = jnp.asarray(False)
        for j in range(i):
            dup |= keep[j] & same[i, j]
        keep.append(~dup)
    return y, cost, jnp.stack(keep), order


def _uncertainty(terms, elev, sigma, sigma_eff, used, y, scale, loss, bias_model):
    """Step 5: residuals, IRLS weights and the Fisher information (plain and weighted) with the given sigmas."""
    def model(yy):
        return _predict(terms, *_split(yy, bias_model), bias_model)

    jac = jax.jacfwd(model)(y)  # [N, P] °/°
    r = elev - model(y)
    w = jnp.where(used, robust_weight(r / sigma_eff, scale, loss), 0.0)
    js = jac / sigma[:, None]
    info = jnp.einsum("n,ni,nj->ij", used.astype(js.dtype), js, js)
    info_w = jnp.einsum("n,ni,nj->ij", w, js, js)
    return jnp.where(used, r, jnp.nan), w, info, info_w


@functools.partial(jax.jit, static_argnames=("loss", "shape", "periodic", "n_starts", "max_steps", "bias_model"))
def _solve_one(terms, elev, sigma, used, sub, grid_lat, grid_lon, box, scale, floor, *,
               loss, shape, periodic, n_starts, max_steps, bias_model):
    elev = jnp.where(used, elev, 0.0)
    sigma = jnp.where(used, sigma, 1.0)
    sigma_wide = jnp.sqrt(sigma**2 + floor**2)
    # The grid sees an evenly spaced subset of the samples (the shape of the
    # curve at a quarter of the cost) in float32 (5x faster here): its job
    # is only to find the basins.
    f32 = jnp.float32
    gcost = _grid_costs(jax.tree.map(lambda x: x[sub], terms), elev[sub].astype(f32),
                        sigma_wide[sub].astype(f32), used[sub], grid_lat.astype(f32),
                        grid_lon.astype(f32), scale, loss)
    idx = _grid_minima(gcost, shape, periodic, n_starts)
    y = jnp.stack([grid_lat[idx], grid_lon[idx]], axis=-1).astype(elev.dtype)
    y, ok_b, steps = _refine(terms, elev, (sigma_wide, sigma), used, y, scale, loss, None, max_steps,
                             coarse_first=True)
    if bias_model is not None:
        # The bias term joins once the position is in its basin (β from 0).
        y = jnp.concatenate([y, jnp.zeros_like(y[:, :1])], axis=-1)
        y, ok_b, more = _refine(terms, elev, (sigma,), used, y, scale, loss, bias_model, max_steps)
        steps = steps + more
    # Sigmas that understate the scatter would make the robust loss reject
    # good samples: re-estimate the scale at the best start and refit with
    # σ·max(1, s) (Huber's location-and-scale M-estimation, 1981 §7.7).
    lat, lon, beta = _split(y, bias_model)
    b = jnp.argmin(_cost(terms, elev, sigma, used, lat, lon, scale, loss, beta, bias_model))
    s_hat = _noise_scale(terms, elev, sigma, used, y[b], bias_model)
    sigma_eff = sigma * jnp.maximum(1.0, s_hat)
    y, ok, more = jax.lax.cond(
        s_hat > 1.0,
        lambda yy: _refine(terms, elev, (sigma_eff,), used, yy, scale, loss, bias_model, max_steps),
        lambda yy: (yy, ok_b, jnp.zeros_like(steps)), y)
    lat, lon, beta = _split(y, bias_model)
    cost = _cost(terms, elev, sigma_eff, used, lat, lon, scale, loss, beta, bias_model)
    inside = _inside(box, lat, lon)
    # Modes outside the prior region rank after every mode inside it.
    rank_cost = jnp.where(inside, cost, cost + 1e12)
    y, _, keep, order = _distinct_modes(terms, elev, sigma_eff, used, y, rank_cost, scale, loss, bias_model)
    cost, ok, inside = cost[order], ok[order], inside[order]
    res, w, info, info_w = _uncertainty(terms, elev, sigma, sigma_eff, used, y[0], scale, loss, bias_model)
    return dict(y=y, cost=cost, keep=keep, ok=ok, inside=inside, steps=steps + more,
                residuals=res, weights=w, info=info, info_w=info_w, noise_scale=s_hat,
                grid_cost=gcost)
