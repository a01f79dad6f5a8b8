"""Position from the sun's azimuth track and elevation curve together: (φ, λ, η) by robust least squares.

The frame fit measures two things per frame: the sun's elevation eᵢ, which
depends on the forward model (multiple scattering, skylight and particles
bias it by degrees where the model is not the world), and the sun's azimuth
relative to the camera hᵢ, which does not: for a flat surface over
horizontally homogeneous water, whatever the scattering, the radiance and
polarization fields under water are mirror-symmetric about the sun's
vertical plane, so the pattern's symmetry axis *is* the sun's azimuth. For a
camera that does not turn (image-up azimuth η, unknown), the model is

    eᵢ = e(φ, λ, tᵢ) + εᵢ,        hᵢ = α(φ, λ, tᵢ) − η + νᵢ,

with e, α the fast ephemeris (:mod:`physics.ephemeris`). The track alone
fixes latitude (how fast and which way the sun turns) and longitude (when
it crosses the meridian); the elevations add the rest.

The fit (:func:`fit_track`) minimises ``Σ ρ(εᵢ/sₑ) + Σ ρ(wrap(νᵢ)/sₐ)``
(Cauchy ρ, Levenberg–Marquardt in optimistix) from a start in the right
basin (:mod:`inversion.sun_track`), with the two scales ``sₑ`` and ``sₐ``
re-estimated from the residuals at the current solution (1.4826·MAD, a few
rounds; Helmert's variance-component estimation, Koch 1999 §3.6) — so a
curve whose elevations scatter or bend away from the ephemeris weighs less
than a clean track, and vice versa, with no water or world told.
The covariance of (φ, λ) is the (φ, λ) block of ``(JᵀJ)⁻¹`` of the scaled,
robustly weighted residuals at the solution.

References
----------
.. [1] K.-R. Koch, "Parameter Estimation and Hypothesis Testing in Linear
   Models", 2nd ed., Springer (1999), §3.6 (variance components).
.. [2] optimistix ``LevenbergMarquardt``: https://docs.kidger.site/optimistix/
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from inversion._robust import DEFAULT_SCALE, robust_residual, robust_weight
from inversion.compiled import cached_call
from inversion.solver_model import _normalise_latlon
from physics import ephemeris

#: Rounds of (scales from residuals → robust least squares).
ROUNDS = 4
#: Smallest residual scales [°]: the frame fit's own precision at its best.
MIN_SCALE_DEG = 0.2
#: Elevation-scale floor [°] (see :func:`fit_track`): the size of the smooth elevation bias a
#: forward model that is not the world leaves, which no residual shows (degrees at low sun, more
#: under an overcast sky). Chosen among 0, 0.5, 1, 2, 5, 10° and azimuth-only on 64 development
#: days only (bench/coverage.py's two development worlds): 5° and more tie with azimuth-only
#: (median 5 km, 80th percentile 13 km), smaller floors have heavier tails; 5° keeps a weak hold
#: of the elevations on short or high-sun tracks, where the azimuths alone determine little.
ELEVATION_FLOOR_DEG = 5.0
#: Samples are padded to a multiple of this, so one compiled program serves many lengths.
PAD = 64


@dataclasses.dataclass(frozen=True)
class TrackFit:
    """The joint fit: position, camera azimuth, residual scales and covariance."""

    lat_deg: float
    lon_deg: float
    camera_azimuth_deg: float          # η [°] in [0, 360): where the camera's image-up points
    elevation_scale_deg: float         # sₑ at the solution [°]
    azimuth_scale_deg: float           # sₐ at the solution [°]
    cov_deg2: np.ndarray               # [2, 2] (lat, lon) [°²]
    converged: bool

    def to_dict(self) -> dict:
        return {"lat": self.lat_deg, "lon": self.lon_deg, "camera_azimuth_deg": round(self.camera_azimuth_deg, 3),
                "elevation_scale_deg": round(self.elevation_scale_deg, 4),
                "azimuth_scale_deg": round(self.azimuth_scale_deg, 4), "converged": self.converged}


def _wrap(a):
    return jnp.mod(a + 180.0, 360.0) - 180.0


def _model(terms, y):
    lat, lon = _normalise_latlon(y[0], y[1])
    return ephemeris.sun_elevation_azimuth(terms, lat, lon)


def _scaled(y, args):
    """Standardised residuals [2N]: elevations, then wrapped azimuths (zero where unused)."""
    terms, e_obs, h_obs, use_e, use_a, s_e, s_a = args
    el, az = _model(terms, y)
    return (jnp.where(use_e, (e_obs - el) / s_e, 0.0), jnp.where(use_a, _wrap(az - h_obs - y[2]) / s_a, 0.0))


def _lm_residuals(y, args):
    z_e, z_a = _scaled(y, args)
    c = DEFAULT_SCALE["cauchy"]
    return jnp.concatenate([robust_residual(z_e, c, "cauchy"), robust_residual(z_a, c, "cauchy")])


def _mad(x, mask):
    x = jnp.where(mask, x, jnp.nan)
    return 1.4826 * jnp.nanmedian(jnp.abs(x - jnp.nanmedian(x)))


@functools.partial(jax.jit, static_argnames=("rounds",))
def _fit(terms, e_obs, h_obs, use_e, use_a, y0, floor_e, *, rounds):
    y, ok = y0, jnp.asarray(True)
    s_e = s_a = jnp.asarray(1.0, e_obs.dtype)
    for _ in range(rounds):
        el, az = _model(terms, y)
        # (a scale of 1 where a kind has no sample: its residuals are all zero anyway)
        s_e = jnp.where(use_e.any(), jnp.hypot(jnp.maximum(_mad(e_obs - el, use_e), MIN_SCALE_DEG), floor_e), 1.0)
        s_a = jnp.where(use_a.any(), jnp.maximum(_mad(_wrap(az - h_obs - y[2]), use_a), MIN_SCALE_DEG), 1.0)
        args = (terms, e_obs, h_obs, use_e, use_a, s_e, s_a)
        sol = optx.least_squares(_lm_residuals, optx.LevenbergMarquardt(rtol=1e-9, atol=1e-9), y, args=args,
                                 max_steps=60, throw=False)
        y, ok = sol.value, sol.result == optx.RESULTS.successful
    args = (terms, e_obs, h_obs, use_e, use_a, s_e, s_a)
    # Covariance: Gauss-Newton information of the IRLS-weighted standardised residuals.
    z_e, z_a = _scaled(y, args)
    c = DEFAULT_SCALE["cauchy"]
    w = jnp.concatenate([robust_weight(z_e, c, "cauchy"), robust_weight(z_a, c, "cauchy")])
    jac = jax.jacfwd(lambda yy: jnp.concatenate(_scaled(yy, args)))(y)
    info = (jac * w[:, None]).T @ jac
    lat, lon = _normalise_latlon(y[0], y[1])
    return {"lat": lat, "lon": lon, "eta": jnp.mod(y[2], 360.0), "s_e": s_e, "s_a": s_a, "info": info, "ok": ok}


def fit_track(utc, elevation_deg, used, heading_deg, track_used, lat0_deg: float, lon0_deg: float,
              camera_azimuth0_deg: float, *, elevation_floor_deg: float = ELEVATION_FLOOR_DEG) -> TrackFit:
    """Joint robust fit of (latitude, longitude, camera azimuth) to a sequence's elevations and azimuth track.

    Parameters
    ----------
    utc : datetime64 array [N]
        Frame times (UTC).
    elevation_deg : array_like [N]
        Observed sun elevations [°] (NaN where unused).
    used : bool array [N]
        Frames whose elevation enters the fit.
    heading_deg : array_like [N]
        Observed sun azimuth relative to the camera, hᵢ [°].
    track_used : bool array [N]
        Frames whose azimuth enters the fit (:func:`inversion.sun_track.track_frames`).
    lat0_deg, lon0_deg, camera_azimuth0_deg : float
        Start [°], in the basin the track agrees with.
    elevation_floor_deg : float
        Added in quadrature to the elevations' residual scale [°]: the
        part of their error a position shift absorbs (a smooth model
        bias) and the residuals therefore never show.

    Returns
    -------
    TrackFit
    """
    t = np.asarray(utc, "datetime64[ns]")
    n = t.size
    m = -(-n // PAD) * PAD
    pad = lambda a, fill: np.concatenate([np.asarray(a), np.full(m - n, fill, np.asarray(a).dtype)])  # noqa: E731
    t_p = pad(t, t[-1])
    e = pad(np.nan_to_num(np.asarray(elevation_deg, float)), 0.0)
    h = pad(np.nan_to_num(np.asarray(heading_deg, float)), 0.0)
    use_e = pad(np.asarray(used, bool) & np.isfinite(np.asarray(elevation_deg, float)), False)
    use_a = pad(np.asarray(track_used, bool), False)
    y0 = np.array([lat0_deg, lon0_deg, camera_azimuth0_deg], float)
    with jax.enable_x64(True):
        terms = ephemeris.sun_time_terms(t_p)
        o = jax.tree.map(np.asarray, cached_call("track_fit", (("rounds", ROUNDS),), functools.partial(
            _fit, rounds=ROUNDS), terms, e, h, use_e, use_a, y0, np.float64(elevation_floor_deg)))
    info = np.asarray(o["info"], float)
    try:
        cov = np.linalg.inv(info)[:2, :2] if np.all(np.isfinite(info)) else np.full((2, 2), np.nan)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.nan)
    return TrackFit(lat_deg=float(o["lat"]), lon_deg=float(o["lon"]), camera_azimuth_deg=float(o["eta"]),
                    elevation_scale_deg=float(o["s_e"]), azimuth_scale_deg=float(o["s_a"]),
                    cov_deg2=0.5 * (cov + cov.T), converged=bool(o["ok"]))


__all__ = ["ROUNDS", "TrackFit", "fit_track"]
