"""The model the geolocation solver fits, and its small geometry helpers (jax).

The predicted elevation e(φ, λ, t) from the fast ephemeris, an optional
bias shape β·cot(e), the robust cost over the used samples, and the folding
of any (lat, lon) onto the usual ranges (the elevation model is invariant
under going over a pole).
"""

from __future__ import annotations



import jax.numpy as jnp

from inversion._robust import robust_rho
from physics import ephemeris


def _elevation(terms, lat_deg, lon_deg):
    """Modelled solar elevation [°] (the fast ephemeris; azimuth is dead code under jit)."""
    return ephemeris.sun_elevation_azimuth(terms, lat_deg, lon_deg)[0]


def bias_shape_cot(elevation_deg):
    """Shape g(e) = cot(max(e, 5°)) of the elevation bias the solver can absorb [unitless].

    Larger at low sun, where multiple scattering biases the analytic fit
    most (docs/design.md); clamped at 5° so it stays finite near the horizon.
    """
    e = jnp.radians(jnp.maximum(elevation_deg, 5.0))
    return jnp.cos(e) / jnp.sin(e)


def _predict(terms, lat, lon, beta, bias_model):
    """Elevation the observer should measure [°]: the ephemeris, plus β·g(e) with a bias model."""
    e = _elevation(terms, lat, lon)
    if bias_model is None:
        return e
    return e + beta * bias_shape_cot(e)


def _split(y, bias_model):
    """(lat, lon, β) from a parameter vector [..., 2 or 3]."""
    beta = y[..., 2] if bias_model is not None else jnp.zeros_like(y[..., 0])
    return y[..., 0], y[..., 1], beta


def _normalise_latlon(lat, lon):
    """Fold any (lat, lon) [°] onto lat ∈ [−90, 90], lon ∈ [−180, 180).

    Going over a pole is (φ, λ) → (180° − φ, λ + 180°); the elevation model
    is invariant under it, so the solver may wander freely.
    """
    lat = jnp.mod(lat + 90.0, 360.0) - 90.0
    flip = lat > 90.0
    lat = jnp.where(flip, 180.0 - lat, lat)
    lon = jnp.where(flip, lon + 180.0, lon)
    lon = jnp.mod(lon + 180.0, 360.0) - 180.0
    return lat, lon


def _normalise(y):
    lat, lon = _normalise_latlon(y[..., 0], y[..., 1])
    return jnp.concatenate([lat[..., None], lon[..., None], y[..., 2:]], axis=-1)


def _cost(terms, elev, sigma, used, lat, lon, scale, loss, beta=0.0, bias_model=None):
    """Σ ρ over used samples at one or many positions (lat/lon/β broadcast against [..., 1])."""
    beta = jnp.broadcast_to(beta, jnp.shape(lat))
    z = (elev - _predict(terms, lat[..., None], lon[..., None], beta[..., None], bias_model)) / sigma
    return jnp.sum(jnp.where(used, robust_rho(z, scale, loss), 0.0), axis=-1)
