"""Joint fit of a whole sequence: per-frame sun (elevation, heading), nuisances shared by the sequence.

The forward model adds to the pure-water sun term of :mod:`inversion.frame_fit`
the light that a real water and sky add to it, each a physics term:

* particles in the sun term: the single-scattering Mueller matrix is the
  mix (1 − f)·molecules + f·particles (:func:`physics.single_scattering.single_scattering_stokes`
  with ``particle_fraction`` f and the particles' maximum DoLP p_max; the
  particles' asymmetry is held at Petzold's g = 0.924);
* scattered skylight: the Rayleigh-polarized sky of maximum DoLP δ, refracted
  and scattered once (:mod:`physics.skylight`), weighted by the sky ratio
  r = πL/E_sun (its unpolarized part stands for an overcast sky and for the
  diffuse, multiply scattered light: both send an azimuthally symmetric
  pattern);
* sunlight scattered more than once (:mod:`physics.sun_halo`): the refracted
  sun spread into a halo by k forward scatterings (HG(gᵏ) about the beam)
  and scattered once more toward the camera, the orders weighted as the
  Poisson series τᵏ/k! of the path's scattering optical depth τ;
* the sky seen directly through Snell's window (:mod:`physics.direct_skylight`),
  the same sky refracted straight to the camera, weighted by w: in clear,
  shallow water it outshines everything scattered inside the window. It is
  evaluated per pixel (its edge at the critical angle is too sharp for the
  scattered sky's table).

Modelled Stokes (S1, S2) per pixel::

    S = S_sun(e, h; f, p_max) + r·[(1 − f)(K₀ᵐ + δ K_δᵐ) + f (K₀ᵖ + δ K_δᵖ)](e, h)
        + Σₖ τᵏ/k!·[(1 − f) Hₖᵐ + f Hₖᵖ](e, h) + w·D(e, h; δ)

Unknowns: per frame (e, h); per sequence θ = (f, p_max, r, δ, w, τ). The fit
starts from today's pure-water frame fit (grid search, two starts) and
alternates (block coordinate descent, each block an optimistix
Levenberg–Marquardt with ``throw=False``): frames given θ (the vmapped,
robust frame kernel of :mod:`inversion.frame_fit`, warm-started), then θ
given the frames (up to ``NUISANCE_FRAMES`` usable frames' residuals
stacked, plus weak Gaussian priors), ``rounds`` times, and a last frame
pass with the loss-scale refinement and the uncertainties. Two rounds do
not reach the joint optimum (block descent converges slowly along the
elevation–sky-ratio valley); that under-fitting of θ is what held up on
renders with multiple scattering (see ``joint``). No water type, no
truth and no render enter: θ is fitted from the frames alone.

Priors (the physically plausible range of each nuisance, as bounds through
a logistic map and a weak pull toward a centre):

* f ∈ [0, 1], centre 0.9 — natural waters scatter mostly by particles
  (b_w ≈ 0.002 m⁻¹ against b ≈ 0.05–10 m⁻¹; Morel 1974, Mobley 1994 §3.8);
* p_max ∈ [0.1, 0.9], centre 0.5 — the maximum particle DoLP (Voss & Fry 1984);
* r ∈ [0, 2], centre 0.15 — clear skies give πL/E ≈ 0.1–0.2, overcast
  much more (Iqbal 1983); also absorbs multiply scattered light;
* δ ∈ [0, 1], centre 0.6 — clear-sky maximum DoLP 0.6–0.8 (Coulson 1988);
* w ∈ [0, 5], centre 0.5 — the direct sky against the sun term (which is
  per unit scattering coefficient and path): w ≈ r·exp(−c·d)/(b·ℓ), ℓ the
  scattering path ≈ (1 − exp(−c·d))/c; ≈ 0.55 for a clear lake 1 m deep
  (c = 0.4, b = 0.22 m⁻¹, r = 0.15), ≈ 0.002 for coastal water 2 m deep
  (c = 2.4, b = 2.0 m⁻¹). It is not tied to r: the fit drives r toward 0
  in waters whose scattered sky it cannot place, and a direct sky tied to
  r would vanish with it;
* τ ∈ [0, 5], centre 0.3 — the scattering optical depth b·ℓ of the path
  (ℓ as above): ≈ 0.2 in a clear lake 1 m deep, ≈ 0.8 in coastal water
  1 m deep, a few in turbid water (what sun-only Mitsuba renders are fitted
  with, tests/test_sun_halo.py).

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery".
.. [2] K. J. Voss, E. S. Fry, Applied Optics 23(23), 4427 (1984).
.. [3] K. L. Coulson, *Polarization and Intensity of Light in the Atmosphere* (1988).
.. [4] M. Iqbal, *An Introduction to Solar Radiation*, Academic Press (1983).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from numbers import Integral, Real

import jax
import jax.numpy as jnp
import numpy as np

from inversion._robust import check_loss
from inversion.compiled import cached_array, cached_call
from inversion.frame_fit import MIN_MEDIAN_DOLP, MIN_PIXEL_FRACTION, frame_fit_result
from inversion.frame_kernel import (DEFAULT_AOP_SCALE_DEG, SunModel, _elevation_of, _observed, _pixel_residuals,
                                    _unit_aop, central_difference_jvp, jitted_least_squares, run_kernel,
                                    with_tangent_map)
from inversion.frame_pixels import DEFAULT_FIT_SIZE, prepare_frames
from inversion.sequence_result import SequenceFit
from physics.direct_skylight import direct_skylight_stokes, direct_skylight_stokes_at
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.single_scattering import single_scattering_stokes, single_scattering_stokes_at
from physics.skylight import TABLE_PARTICLE_G, WATER_RHO, skylight_table, table_stokes, table_stokes_at
from physics.snell import N_WATER
from physics.sun_halo import HALO_ORDERS, halo_stokes, halo_table
from physics.surface_tilt import in_tilted_frame

#: Nuisance names, their bounds and prior centres (module docstring), and the prior's width in the
#: unbounded (logit) coordinate: 2.0 is weak (a ±2 logit swing spans most of the range).
NUISANCES = ("particle_fraction", "particle_p_max", "sky_ratio", "sky_dolp_max", "direct_sky", "sun_halo")
BOUNDS = {"particle_fraction": (0.0, 1.0), "particle_p_max": (0.1, 0.9), "sky_ratio": (0.0, 2.0),
          "sky_dolp_max": (0.0, 1.0), "direct_sky": (0.0, 5.0), "sun_halo": (0.0, 5.0)}
PRIOR_CENTRE = {"particle_fraction": 0.9, "particle_p_max": 0.5, "sky_ratio": 0.15, "sky_dolp_max": 0.6,
                "direct_sky": 0.5, "sun_halo": 0.3}
PRIOR_LOGIT_SIGMA = 2.0
#: Alternation rounds (frames | nuisances) after the first frame fit.
DEFAULT_ROUNDS = 2


def _bounded(t):
    lo = jnp.array([BOUNDS[k][0] for k in NUISANCES])
    hi = jnp.array([BOUNDS[k][1] for k in NUISANCES])
    return lo + (hi - lo) * jax.nn.sigmoid(t)


def _unbounded(values) -> np.ndarray:
    out = []
    for k, v in zip(NUISANCES, values):
        lo, hi = BOUNDS[k]
        x = min(max((float(v) - lo) / (hi - lo), 1e-4), 1 - 1e-4)
        out.append(math.log(x / (1.0 - x)))
    return np.array(out)


@dataclasses.dataclass(frozen=True)
class RobustModel:
    """Sun (molecules + particles), its halo and scattered skylight (tabulated), direct skylight (per pixel).

    ``margs = (t, sky)``: the nuisances' logits and :func:`sky_table` (or :func:`combined_sky`).
    """

    n_water: float = N_WATER
    #: The surface's tilt components (t_x, t_y) [°] in the camera frame (:mod:`physics.surface_tilt`),
    #: known, not fitted; (0, 0) is a surface ⟂ the optical axis.
    surface_tilt: tuple = (0.0, 0.0)

    def stokes(self, e, h, camera, margs):
        """Modelled (S0, S1, S2) [H, W, 3] at one sun (elevation [°], heading [°]) in the camera frame."""
        t, sky = margs
        f, p_max, _, delta, w, _ = (_bounded(t)[i] for i in range(len(NUISANCES)))
        water = dict(n_water=self.n_water, particle_fraction=f, particle_g=TABLE_PARTICLE_G,
                     particle_p_max=p_max, depolarization=WATER_RHO)
        if not any(self.surface_tilt):
            sun = single_scattering_stokes(e, h, camera, **water)[..., :3]
            direct = direct_skylight_stokes(e, h, camera, dolp_max=delta, n_water=self.n_water)
            return sun + _sky_term(table_stokes(sky, e, h, camera), t) + w * direct
        # The level model in the surface's frame, rotated back into the camera's image.
        def level(e_s, h_s, zen, phi):
            direct = direct_skylight_stokes_at(e_s, h_s, zen, phi, dolp_max=delta, n_water=self.n_water)
            return (single_scattering_stokes_at(e_s, h_s, zen, phi, **water)[..., :3]
                    + _sky_term(table_stokes_at(sky, e_s, h_s, zen, phi), t) + w * direct)

        return in_tilted_frame(level, e, h, camera, self.surface_tilt)

    def unit(self, e, h, camera, margs):
        if jnp.ndim(e) > 0:
            return jax.vmap(lambda a, b: self.unit(a, b, camera, margs))(e, h)
        return _unit_aop(self.stokes(e, h, camera, margs))


#: Components of :func:`sky_table`: the scattered sky's 4, then the halo's (molecules, particles) per order.
TABLE_COMPONENTS = 4 + 2 * HALO_ORDERS


def _sky_term(k, t):
    """The tabulated components [..., K, 3] weighted by θ (K = 1: already combined, :func:`combined_sky`)."""
    if k.shape[-2] == 1:
        return k[..., 0, :]
    if k.shape[-2] != TABLE_COMPONENTS:   # JAX clamps out-of-range indices: another table would pass silently
        raise ValueError(f"the sky table needs {TABLE_COMPONENTS} components (sky_table), got {k.shape[-2]}")
    f, _, r, delta, _, tau = (_bounded(t)[i] for i in range(len(NUISANCES)))
    sky = r * ((1.0 - f) * (k[..., 0, :] + delta * k[..., 1, :]) + f * (k[..., 2, :] + delta * k[..., 3, :]))
    return sky + halo_stokes(k[..., 4:, :], tau, f)


def combined_sky(t, sky):
    """The sky table's components summed with the weights of θ: [E, T, A, 1, 3] (a 6x cheaper lookup)."""
    return _sky_term(sky, jnp.asarray(t))[..., None, :]


@functools.lru_cache(maxsize=4)
def _sky_values(n_water: float, x64: bool) -> np.ndarray:
    """:func:`sky_table` [E, T, A, K, 3], kept between processes (its quadratures take a minute)."""
    return cached_array("sky_and_halo_table", (n_water, x64, HALO_ORDERS), lambda: sky_table(n_water))


def sky_table(n_water: float = N_WATER) -> np.ndarray:
    """The model's tabulated components [E, T, A, K, 3]: the scattered sky, (δ = 0, ∂/∂δ) × (molecules,
    particles), then the sun's halo, (molecules, particles) for each order k = 1 … ``HALO_ORDERS``."""
    return np.concatenate([skylight_table(n_water).values, halo_table(n_water).values], axis=-2)


#: The nuisance step uses at most this many frames, spread evenly over the usable ones (cost).
NUISANCE_FRAMES = 32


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


def _fixed_frame_residuals(camera, model, loss):
    """Stacked robust residuals of frames at fixed (e, h), as a function of θ (plus the priors)."""
    def plain(t, args):
        y, u_obs, w, scale, sky, t0 = args

        def one(yi, ui, wi, si):
            u_m, _ = model.unit(_elevation_of(yi[0]), yi[1], camera, (t, sky))
            return _pixel_residuals(u_m, ui, wi, si, loss).reshape(-1)

        r = jax.vmap(one)(y, u_obs, w, scale).reshape(-1)
        return jnp.concatenate([r, (t - t0) / PRIOR_LOGIT_SIGMA])

    return central_difference_jvp(plain)


@functools.lru_cache(maxsize=8)
def _alternate_solver(camera, model, loss, max_steps):
    """The jitted θ-only LM (frames held at their current estimates), compiled once."""
    return jitted_least_squares(_fixed_frame_residuals(camera, model, loss), max_steps)


def _fit_nuisances(sb, ub, cam_b, model, loss, out, keep, t, sky, t0, joint=False, max_steps=40):
    """θ given up to ``NUISANCE_FRAMES`` usable frames: frames held fixed (alternation) or fitted jointly."""
    idx = np.flatnonzero(keep)
    idx = idx[np.unique(np.round(np.linspace(0, idx.size - 1, min(NUISANCE_FRAMES, idx.size))).astype(int))]
    u_obs, w, _, _, _ = jax.vmap(_observed)(jnp.asarray(sb[idx]), jnp.asarray(ub[idx]))
    scale = jnp.asarray(out["scale"][idx], u_obs.dtype)
    y = jnp.asarray(out["y"][idx], u_obs.dtype)
    t0 = jnp.asarray(t0, u_obs.dtype)
    if joint:
        z = jnp.concatenate([jnp.asarray(t, u_obs.dtype), y.reshape(-1)])
        value, cost, ok = cached_call("joint_nuisances", (cam_b, model, loss, int(max_steps)),
                                      _joint_solver(cam_b, model, loss, int(max_steps)), z,
                                      (u_obs, w, scale, sky, t0))
        value = value[:len(NUISANCES)]
    else:
        value, cost, ok = cached_call("nuisances", (cam_b, model, loss, int(max_steps)),
                                      _alternate_solver(cam_b, model, loss, int(max_steps)),
                                      jnp.asarray(t, u_obs.dtype), (y, u_obs, w, scale, sky, t0))
    return np.asarray(value), float(cost), bool(ok)


#: The largest surface tilt the model takes [°] (as the renderer: a flat patch, not a wave face).
MAX_TILT_DEG = 45.0


def _check_tilt(surface_tilt) -> tuple:
    """``surface_tilt`` as a hashable (t_x, t_y) [°]; None is level."""
    if surface_tilt is None:
        return (0.0, 0.0)
    try:
        tx, ty = (float(v) for v in surface_tilt)
    except (TypeError, ValueError):
        raise ValueError(f"surface_tilt must be two numbers (t_x, t_y) in degrees (got {surface_tilt!r})") from None
    if not (math.isfinite(tx) and math.isfinite(ty)) or math.hypot(tx, ty) >= MAX_TILT_DEG:
        raise ValueError(f"surface_tilt must be finite and under {MAX_TILT_DEG:g}° (got {tx:g}, {ty:g})")
    return (tx, ty)


def fit_sequence(stokes, camera: FisheyeCamera, masks=None, *, n_water: Real = N_WATER,
                 fit_size: Integral | None = DEFAULT_FIT_SIZE, loss: str = "cauchy",
                 aop_scale_deg: Real = DEFAULT_AOP_SCALE_DEG, rounds: Integral = DEFAULT_ROUNDS,
                 max_steps: Integral = 60, nuisances: dict | None = None, joint: bool = False,
                 surface_tilt: tuple | None = None) -> SequenceFit:
    """Fit every frame's sun elevation and heading with water and sky nuisances shared by the sequence.

    Parameters
    ----------
    stokes : array [N, H, W, C]
        Stokes frames (S0, S1, S2[, S3]) of one sequence (one camera, one water, one sky).
    camera : FisheyeCamera
    masks : bool array [N, H, W], optional
        False marks saturated or occluded pixels.
    n_water : float
        Refractive index of the water [unitless].
    fit_size, loss, aop_scale_deg, max_steps
        As :func:`inversion.frame_fit.fit_frames`.
    rounds : int
        Alternations (nuisances | frames) after the first frame fit; 0 keeps the priors' centres.
    nuisances : dict, optional
        Fix the nuisances to these values (``NUISANCES`` keys) instead of fitting them.
    joint : bool
        Fit θ jointly with the frames' (e, h) in each nuisance step instead of
        holding the frames fixed. Joint steps converge in one round on data
        the model describes exactly, but on renders with multiple scattering
        (which the model leaves out) they moved the elevations further from
        the truth than the alternation (development set), so it is off.
    surface_tilt : (float, float), optional
        The water surface's tilt relative to the camera, known (an
        inclinometer on the camera, a level surface): its components
        (t_x, t_y) = τ·(sin a, cos a) [°], the normal leaning τ toward
        azimuth a from the camera heading (image up), τ < 45°. The model is
        then the level model in the surface's frame (:mod:`physics.surface_tilt`);
        the frames' (e, h) stay in the camera frame, and
        :meth:`SequenceFit.sun_above_surface` gives the sun relative to the
        surface. Not fitted: fitted from the frames alone it is not
        identified (the sun term follows the refracted beam, and the frames'
        suns are free), and on level development days the model's mismatch
        drew spurious tilts of up to 3° (docs/evaluation.md).

    Returns
    -------
    SequenceFit
    """
    loss = check_loss(loss)
    if int(rounds) < 0:
        raise ValueError(f"rounds must be >= 0 (got {rounds})")
    if nuisances is not None and set(nuisances) != set(NUISANCES):
        raise ValueError(f"nuisances must give exactly {', '.join(NUISANCES)} (got {sorted(nuisances)})")
    sb, ub, cam_b, n = prepare_frames(stokes, camera, masks, fit_size)
    circle = int(np.asarray(pixel_polar(cam_b)[2]).sum())
    model = RobustModel(float(n_water), _check_tilt(surface_tilt))
    sky = jnp.asarray(_sky_values(float(n_water), jax.config.jax_enable_x64), dtype=jnp.result_type(float))
    t0 = _unbounded([PRIOR_CENTRE[k] for k in NUISANCES])
    t = _unbounded([nuisances[k] for k in NUISANCES]) if nuisances else t0.copy()
    kw = dict(loss=loss, max_steps=max_steps, aop_scale_deg=aop_scale_deg)
    # Starts: today's pure-water frame fit (grid search, two LM starts), then
    # the full model from there: cheaper than a grid search with the full model.
    out = run_kernel(sb, ub, cam_b, n, model=SunModel(), margs=float(n_water), **kw)
    history = []
    n_rounds = int(rounds) if nuisances is None else 0
    for k in range(n_rounds + 1):
        last = k == n_rounds
        out = run_kernel(sb, ub, cam_b, n, model=model, margs=(jnp.asarray(t), combined_sky(t, sky)),
                         y0=out["y"], refine=last, **kw)
        history.append(dict(zip(NUISANCES, map(float, np.asarray(_bounded(jnp.asarray(t)))))) | {"round": k})
        if last:
            break
        keep = (out["n_pixels"] >= MIN_PIXEL_FRACTION * circle) & (out["median_dolp"] >= MIN_MEDIAN_DOLP)
        if keep.sum() < 2:
            t = t0.copy()
            continue
        t, cost, ok = _fit_nuisances(sb, ub, cam_b, model, loss, out, keep, t, sky, t0, joint)
        history[-1].update(nuisance_cost=cost, nuisance_converged=ok)
    fitted = dict(zip(NUISANCES, map(float, np.asarray(_bounded(jnp.asarray(t))))))
    return SequenceFit(frame_fit_result(out, cam_b), fitted, history, model.surface_tilt)


__all__ = ["BOUNDS", "MAX_TILT_DEG", "NUISANCES", "PRIOR_CENTRE", "RobustModel", "SequenceFit", "fit_sequence",
           "sky_table"]
