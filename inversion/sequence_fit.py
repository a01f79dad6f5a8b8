"""Joint fit of a whole sequence: per-frame sun (elevation, heading), nuisances shared by the sequence.

The forward model is :class:`inversion.robust_model.RobustModel`: the
pure-water sun term of :mod:`inversion.frame_fit` plus particles, scattered
skylight, multiply scattered sunlight, the direct sky and the diffuse
light's polarization, with ten nuisances θ shared by the sequence under
stated priors.

Unknowns: per frame (e, h); per sequence θ = (f, p_max, r, δ, w, τ, a₁ … a₄). The fit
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

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery".
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import jax
import jax.numpy as jnp
import numpy as np

from inversion._robust import check_loss
from inversion.compiled import to_device
from inversion.frame_fit import MIN_MEDIAN_DOLP, MIN_PIXEL_FRACTION, frame_fit_result
from inversion.frame_kernel import DEFAULT_AOP_SCALE_DEG, SunModel, run_kernel
from inversion.frame_pixels import DEFAULT_FIT_SIZE, prepare_frames
from inversion.nuisance_step import NUISANCE_FRAMES, _fit_nuisances
from inversion.robust_model import (BOUNDS, NUISANCES, PRIOR_CENTRE, RobustModel, _bounded, _sky_values, _unbounded,
                                    combined_sky, sky_table)
from inversion.sequence_result import SequenceFit
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.snell import N_WATER

#: Alternation rounds (frames | nuisances) after the first frame fit.
DEFAULT_ROUNDS = 2
#: LM steps of the frame passes before the last (the start and the inner rounds): an inner step of the
#: alternation need not converge, and each chunk of frames runs until its slowest frame stops.
INNER_STEPS = 20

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
    sky = to_device(_sky_values(float(n_water), jax.config.jax_enable_x64), jnp.result_type(float))
    t0 = _unbounded([PRIOR_CENTRE[k] for k in NUISANCES])
    t = _unbounded([nuisances[k] for k in NUISANCES]) if nuisances else t0.copy()
    kw = dict(loss=loss, max_steps=max_steps, aop_scale_deg=aop_scale_deg)
    # Starts: today's pure-water frame fit (grid search, two LM starts), then
    # the full model from there: cheaper than a grid search with the full model.
    inner = dict(kw, max_steps=min(int(max_steps), INNER_STEPS))
    out = run_kernel(sb, ub, cam_b, n, model=SunModel(), margs=float(n_water), refine=False, **inner)
    history = []
    n_rounds = int(rounds) if nuisances is None else 0
    for k in range(n_rounds + 1):
        last = k == n_rounds
        out = run_kernel(sb, ub, cam_b, n, model=model, margs=(to_device(t), combined_sky(t, sky)),
                         y0=out["y"], refine=last, **(kw if last else inner))
        history.append(dict(zip(NUISANCES, map(float, np.asarray(_bounded(t))))) | {"round": k})
        if last:
            break
        keep = (out["n_pixels"] >= MIN_PIXEL_FRACTION * circle) & (out["median_dolp"] >= MIN_MEDIAN_DOLP)
        if keep.sum() < 2:
            t = t0.copy()
            continue
        t, cost, ok = _fit_nuisances(sb, ub, cam_b, model, loss, out, keep, t, sky, t0, joint)
        history[-1].update(nuisance_cost=cost, nuisance_converged=ok)
    fitted = dict(zip(NUISANCES, map(float, np.asarray(_bounded(t)))))
    return SequenceFit(frame_fit_result(out, cam_b), fitted, history, model.surface_tilt)


__all__ = ["BOUNDS", "MAX_TILT_DEG", "NUISANCES", "NUISANCE_FRAMES", "PRIOR_CENTRE", "RobustModel", "SequenceFit",
           "fit_sequence", "sky_table"]
