"""The shared geolocation solver: a solar-elevation curve + UTC → latitude, longitude.

Every estimator of solar elevation (the per-frame analytic fit, the learned
model) ends here. Given times tᵢ, elevations eᵢ and their sigmas σᵢ, the
solver minimises the robust weighted least-squares objective

    C(φ, λ) = Σᵢ ρ((eᵢ − e(φ, λ, tᵢ)) / σᵢ)

where e(φ, λ, t) is the fast ephemeris (:mod:`physics.ephemeris`,
differentiable in latitude and longitude) and ρ a robust loss (Cauchy by
default). The steps, one function each (in :mod:`inversion.solver_steps`;
the model is :mod:`inversion.solver_model`, grid and input handling
:mod:`inversion.solver_input`, the result :mod:`inversion.geolocation_result`):

1. :func:`_grid_costs` — the objective on a global grid (2° by default),
   vectorised over grid points and samples. Near the truth the model moves
   by at most about 1° of elevation per degree of position, so a 2° grid
   puts a node within ~1.4° of elevation of every basin's floor; the grid
   objective uses a widened scale (``√(σ² + floor²)``) so a basin narrower
   than the grid spacing still shows.
2. :func:`_grid_minima` — the grid's local minima (8-neighbourhood), the
   ``n_starts`` lowest taken as starts.
3. :func:`_refine` — Levenberg–Marquardt (optimistix) from every start,
   first with the widened scale and then with the true one (two steps of
   graduated non-convexity, Blake & Zisserman 1987). Then the residual
   scale s = 1.4826·MAD(z) is measured at the best start and, if the
   sigmas understate the scatter (s > 1), every start is refined once more
   with σ·s — otherwise a robust loss would reject good samples.
4. :func:`_distinct_modes` — refined solutions sorted by cost and merged
   when no barrier separates them (the cost along the great circle between
   two never rises above the worse endpoint by more than Δχ² = 1): what is
   left are distinct basins. The best and second best are reported.
5. :func:`_uncertainty` — the Jacobian J = ∂e/∂(φ, λ) at the solution gives
   the Fisher information ``F = Σ JᵢJᵢᵀ/σᵢ²``; its inverse is the
   Cramér–Rao bound for the given times and sigmas (Kay 1993, ch. 3). The
   reported covariance is the inverse of the robustly weighted information
   ``Σ wᵢJᵢJᵢᵀ/σᵢ²`` (IRLS weights wᵢ: a rejected sample carries no
   information) scaled by the given sigmas and inflated by the Birge ratio
   ``max(1, s²)`` when the residuals are larger than the sigmas claim
   (``covariance_scaling='auto'``; ``'sigma'`` and ``'residuals'`` select the
   pure forms). Ellipses in km come from :func:`physics.geodesy.ellipse_km`.

Optionally (``bias_model='cot'``) the solver absorbs an elevation bias of
the estimator, e_obs = e(φ, λ, t) + β·cot(max(e, 5°)), fitting β as a third
unknown once the position is in its basin (see :mod:`inversion.mismatch`
for why this shape, and for the alternative of a correction fitted on
renders); the reported covariance and bound are then the (lat, lon)
marginals.

The whole chain is one jitted function of fixed-shape arrays (samples are
padded to a multiple of 64 and masked), compiled once per padded length.

References
----------
.. [1] S. M. Kay, "Fundamentals of Statistical Signal Processing: Estimation
   Theory", Prentice Hall (1993), ch. 3 (Cramér–Rao bound).
.. [2] A. Blake, A. Zisserman, "Visual Reconstruction", MIT Press (1987)
   (graduated non-convexity).
.. [3] K. Levenberg (1944), D. W. Marquardt (1963); optimistix
   ``LevenbergMarquardt``: https://docs.kidger.site/optimistix/
.. [4] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery" (the method).
"""

from __future__ import annotations

from numbers import Integral, Real

import functools

import jax
import jax.numpy as jnp
import numpy as np

from inversion._robust import DEFAULT_SCALE, check_loss
from inversion.compiled import cached_call
from inversion.geolocation_result import Ellipse, Geolocation, Mode, _inv2, _result
from inversion.solver_input import DEFAULT_GRID_FLOOR_DEG, DEFAULT_GRID_STEP_DEG, _box, _check_region, _grid, _prepare
from inversion.solver_model import _predict, _split, bias_shape_cot
from inversion.solver_steps import _solve_one
from physics import ephemeris
from physics.utc import parse_utc
from physics.validate import require_positive, require_range



def geolocate(utc, elevation_deg, sigma_deg=1.0, *, mask=None, region=None, loss: str = "cauchy",
              loss_scale: Real | None = None, grid_step_deg: Real = DEFAULT_GRID_STEP_DEG,
              grid_floor_deg: Real = DEFAULT_GRID_FLOOR_DEG, n_starts: Integral = 8,
              covariance_scaling: str = "auto", bias_model: str | None = None,
              max_steps: Integral = 40) -> Geolocation:
    """Position from a solar-elevation curve: robust least squares against the ephemeris.

    Parameters
    ----------
    utc : sequence of ISO 8601 str (with zone) or datetime64, [N]
        Sample times (UTC), strictly increasing.
    elevation_deg : array_like [N]
        Observed solar elevation [°]; NaN marks a missing sample.
    sigma_deg : float or array_like [N]
        1-σ uncertainty of each elevation [°] (default 1°).
    mask : bool array [N], optional
        False drops a sample (e.g. a frame flagged "no signal").
    region : (lat_min, lat_max, lon_min, lon_max), optional
        Prior region [°]; the search is confined to it (lon_min > lon_max
        crosses the antimeridian). Modes outside it rank last and flag the
        result ill-posed.
    loss : {'cauchy', 'huber', 'l2'}
        Robust loss on the standardised residuals.
    loss_scale : float, optional
        Loss scale in sigmas (default: 95 % Gaussian efficiency, see
        :mod:`inversion._robust`).
    grid_step_deg : float
        Global-search grid spacing [°].
    grid_floor_deg : float
        Scale floor of the grid stage [°].
    n_starts : int
        Grid minima refined by Levenberg–Marquardt.
    bias_model : {None, 'cot'}
        ``'cot'`` fits an elevation bias β·cot(max(e, 5°)) jointly with the
        position (a third unknown, reported as ``bias_deg``): absorbs a
        model-mismatch bias of that shape at the price of a larger bound.
    covariance_scaling : {'auto', 'sigma', 'residuals'}
        ``'sigma'``: the given sigmas (the robustly weighted inverse Fisher
        information); ``'residuals'``: that times s² (``chi2_reduced``); ``'auto'`` (default):
        that times max(1, s²) — never smaller than the sigmas imply.
    max_steps : int
        Levenberg–Marquardt step limit per stage (a start from the true
        basin converges in 5–20; starts stuck on a plateau are cut short).

    Returns
    -------
    Geolocation

    Raises
    ------
    ValueError
        Fewer than 3 usable samples, zone-less or unordered timestamps,
        non-positive sigmas, elevations outside [−90°, 90°], a bad region.
    """
    return geolocate_batch([utc], [elevation_deg], [sigma_deg], masks=None if mask is None else [mask],
                           region=region, loss=loss, loss_scale=loss_scale, grid_step_deg=grid_step_deg,
                           grid_floor_deg=grid_floor_deg, n_starts=n_starts,
                           covariance_scaling=covariance_scaling, bias_model=bias_model, max_steps=max_steps)[0]


def geolocate_batch(utc, elevation_deg, sigma_deg=1.0, *, masks=None, region=None, loss: str = "cauchy",
                    loss_scale: Real | None = None, grid_step_deg: Real = DEFAULT_GRID_STEP_DEG,
                    grid_floor_deg: Real = DEFAULT_GRID_FLOOR_DEG, n_starts: Integral = 8,
                    covariance_scaling: str = "auto", bias_model: str | None = None,
                    max_steps: Integral = 40) -> list[Geolocation]:
    """:func:`geolocate` for M sequences (same options for all).

    ``utc[i]``, ``elevation_deg[i]`` and (if given) ``masks[i]`` describe
    sequence i; ``sigma_deg`` is a float, one array for all, or one per
    sequence. Every sequence is validated before any is solved.

    Notes
    -----
    One compiled call per sequence: on CPU, mapping the kernel over
    sequences (``lax.map`` or ``vmap``) measured 4x slower per sequence than
    this loop, the vectorised while-loops running every start to the
    slowest one.
    """
    loss = check_loss(loss)
    if covariance_scaling not in ("auto", "sigma", "residuals"):
        raise ValueError(f"covariance_scaling must be 'auto', 'sigma' or 'residuals' (got {covariance_scaling!r})")
    require_positive("grid_step_deg", grid_step_deg)
    require_positive("grid_floor_deg", grid_floor_deg)
    if int(n_starts) < 1:
        raise ValueError(f"n_starts must be >= 1 (got {n_starts})")
    scale = DEFAULT_SCALE[loss] if loss_scale is None else float(loss_scale)
    require_positive("loss_scale", scale)
    if bias_model not in (None, "cot"):
        raise ValueError(f"bias_model must be None or 'cot' (got {bias_model!r})")
    region = _check_region(region)
    m = len(elevation_deg)
    if len(utc) != m or (masks is not None and len(masks) != m):
        raise ValueError(f"{len(utc)} time series for {m} elevation series: give one per sequence")
    per_sequence = isinstance(sigma_deg, (list, tuple)) or np.ndim(sigma_deg) == 2
    sig = list(sigma_deg) if per_sequence else [sigma_deg] * m
    if len(sig) != m:
        raise ValueError(f"{len(sig)} sigma series for {m} sequences")
    prepared = [_prepare(utc[i], elevation_deg[i], sig[i], None if masks is None else masks[i])
                for i in range(m)]
    glat, glon, shape, periodic = _grid(float(grid_step_deg), region)
    kernel = functools.partial(_solve_one, loss=loss, shape=shape, periodic=periodic,
                               n_starts=min(int(n_starts), glat.size), max_steps=int(max_steps),
                               bias_model=bias_model)
    box = _box(region)
    out = []
    for i, (t_ns, e, s, u, n, span_h, sub) in enumerate(prepared):
        terms = ephemeris.sun_time_terms(t_ns)
        o = jax.tree.map(np.asarray, cached_call("solve_one", sorted(kernel.keywords.items()), kernel,
                                                 terms, e, s, u, sub, glat, glon, box, scale,
                                                 float(grid_floor_deg)))
        out.append(_result(o, prepared[i], np.size(elevation_deg[i]), covariance_scaling, loss, region))
    return out




def crlb_latlon(utc, lat_deg: Real, lon_deg: Real, sigma_deg=1.0, *, bias_model: str | None = None,
                bias_deg: Real = 0.0) -> np.ndarray:
    """Cramér–Rao bound on (lat, lon) [°²] for elevations observed at ``utc`` with Gaussian sigmas.

    ``(Σᵢ JᵢJᵢᵀ/σᵢ²)⁻¹`` with ``Jᵢ = ∂e(φ, λ, tᵢ)/∂(φ, λ)`` at the given
    position (Kay 1993, eq. 3.31): the smallest covariance any unbiased
    estimator can reach from these samples. With ``bias_model='cot'`` the
    Jacobian gains the column ∂/∂β of β·cot(e) and the (lat, lon) block of
    the 3x3 inverse is returned (the bound when β is unknown too).
    """
    require_range("lat_deg", lat_deg, -90.0, 90.0, unit="°")
    if bias_model not in (None, "cot"):
        raise ValueError(f"bias_model must be None or 'cot' (got {bias_model!r})")
    t = parse_utc(utc).reshape(-1)
    terms = ephemeris.sun_time_terms(t)
    s = jnp.broadcast_to(jnp.asarray(sigma_deg, dtype=float), (t.size,))
    y = jnp.asarray([lat_deg, lon_deg] + ([bias_deg] if bias_model else []), dtype=float)
    jac = jax.jacfwd(lambda yy: _predict(terms, *_split(yy, bias_model), bias_model))(y) / s[:, None]
    return _inv2(np.asarray(jac.T @ jac))[:2, :2]


__all__ = ["DEFAULT_GRID_FLOOR_DEG", "DEFAULT_GRID_STEP_DEG", "Ellipse", "Geolocation", "Mode", "bias_shape_cot",
           "crlb_latlon", "geolocate", "geolocate_batch"]
