"""Skylight scattered once in the water, and the response tables that make it fast.

The sky in air is a parametric dome: uniform radiance L (πL per unit solar
irradiance = the sky ratio r), polarized as single Rayleigh scattering
predicts — E-vector perpendicular to the plane through the sun, the view
direction and the observer, degree

    p(γ) = δ · sin²γ / (1 + cos²γ),

γ the angle from the sun, δ the sky's maximum DoLP (Coulson 1988) — plus,
through δ < 1 and the fitted weights, an unpolarized (overcast) part. The
sky is refracted into the water through Snell's window (directions in air
at zenith angle θa arrive at θw = asin(sin θa / n)), with the Fresnel
transmission Mueller matrix and the n² radiance gain (L_w = n²·M_T·L_a),
and scattered once toward the camera by the water's Mueller matrix
(molecules and particles, :func:`physics.scattering.water_mueller_elements`):

    S(v) = ∫_window M(ω·v) · n² M_T(θa(ω)) · S_sky(ω) dΩ_w(ω),

per unit scattering coefficient and unit path, like
:func:`physics.single_scattering.single_scattering_stokes` per unit solar
irradiance, so the two add with the sky ratio as the weight. The integral
is a Gauss–Legendre × uniform-azimuth quadrature over the window
(:func:`window_quadrature`), the composition of the single-scattering
steps of :mod:`physics.single_scattering` for each source direction
(:func:`scattered_from_sources`). Attenuation is left out: every source
direction is weighted alike along the line of sight (it changes only the
overall level, absorbed by the fitted weight, and, in turbid water, the
mix across directions slightly).

The response is rotation invariant about the vertical: in the local basis
(e_θ first) of a view direction it depends on the sun's elevation, the
view's zenith angle θ and its azimuth from the sun only. :func:`response_table`
tabulates it once on an (elevation, θ, Δφ) grid; :func:`table_stokes`
evaluates it for every pixel of a camera at any (elevation, heading) by
trilinear interpolation and one rotation into the image frame, cheaply
enough to sit inside a per-frame least-squares fit.

References
----------
.. [1] K. L. Coulson, *Polarization and Intensity of Light in the
   Atmosphere*, A. Deepak (1988) (Rayleigh sky polarization).
.. [2] G. Horváth, D. Varjú, *Polarized Light in Animal Vision*, Springer
   (2004), ch. 2 and 14 (refracted skylight under water).
.. [3] C. D. Mobley, *Light and Water*, Academic Press (1994), §4.1 (n²
   radiance law at a refracting surface).
.. [4] M. Born, E. Wolf, *Principles of Optics*, 7th ed. (1999), §1.5.3.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.scattering import water_mueller_elements
from physics.single_scattering import _view_geometry
from physics.single_scattering_steps import _cross, frame_rotation, scattering_geometry
from physics.sky_dome import horizontal_basis, rayleigh_sky_stokes, transmitted_sky_stokes  # noqa: F401 (public here too)
from physics.snell import N_WATER, critical_angle_deg
from physics.stokes import rotate_linear_components

#: Prior particle phase of the tables: Henyey–Greenstein g of Petzold's average
#: particle phase function (Mobley 1994, §3.8) and a maximum particle DoLP p_max.
TABLE_PARTICLE_G = 0.924
TABLE_PARTICLE_P_MAX = 0.5
#: Molecular depolarization factor of pure water (Farinato & Rowell 1976).
WATER_RHO = 0.039
#: Response-table grid: sun elevation [°], view zenith angle θ [°], view azimuth from the sun Δφ [°].
TABLE_ELEVATIONS = tuple(float(x) for x in np.arange(0.0, 90.01, 2.0))
TABLE_ZENITHS = tuple(float(x) for x in np.arange(0.0, 96.01, 2.0))
TABLE_AZIMUTHS = tuple(float(x) for x in np.arange(0.0, 360.01, 5.0))


def scattered_from_sources(to_source, e_s, e_p, stokes_in, weights, view, e_theta,
                           particle_fraction, g, p_max, rho):
    """Σ over sources of the once-scattered Stokes toward the camera, in the view's (e_θ, ·) basis.

    Sources and views broadcast: sources on the last axis, views before it
    (the sum runs over the last axis). Each source j sends a beam of Stokes
    ``stokes_in[j]`` = (I, Q, U) in its basis (e_s, e_p) along −to_source;
    the steps are those of :mod:`physics.single_scattering` (scattering
    plane, rotation in, block-diagonal scattering matrix, rotation out).

    Returns
    -------
    (I, Q, U) : tuple of Array
        In the Stokes basis of the scattered beam with first axis e_θ [same
        units as ``stokes_in`` × sr⁻¹ × weights].
    """
    i_in, q_in, u_in = stokes_in
    cos_t, e_perp = scattering_geometry(to_source, view, e_s)
    e_par_in = _cross(to_source, e_perp)
    q, u = rotate_linear_components(q_in, u_in, *frame_rotation(e_s, e_p, e_par_in))
    m11, m12, m22, m33, _ = water_mueller_elements(cos_t, particle_fraction, g, p_max, rho)
    i_out, q, u = m11 * i_in + m12 * q, m12 * i_in + m22 * q, m33 * u
    e_par_out = _cross(view, e_perp)
    q, u = rotate_linear_components(q, u, *frame_rotation(e_par_out, e_perp, e_theta))
    return tuple(jnp.sum(weights * x, axis=-1) for x in (i_out, q, u))


def window_quadrature(n_water: float = N_WATER, n_zenith: int = 16, n_azimuth: int = 36):
    """Directions toward the sky inside Snell's window and their solid angles.

    Gauss–Legendre in the in-water zenith angle θw ∈ (0, θc), uniform in
    azimuth; weights sin θw dθw dα [sr] (they sum to 2π(1 − cos θc)).

    Returns
    -------
    to_source_water, to_source_air : numpy.ndarray [Q, 3]
    weights : numpy.ndarray [Q]
    theta_air_deg : numpy.ndarray [Q]
    """
    tc = np.radians(float(critical_angle_deg(n_water)))
    x, w = np.polynomial.legendre.leggauss(int(n_zenith))
    th = 0.5 * tc * (x + 1.0)
    wt = 0.5 * tc * w * np.sin(th)
    az = (np.arange(int(n_azimuth)) + 0.5) * (2.0 * np.pi / int(n_azimuth))
    th, az = np.meshgrid(th, az, indexing="ij")
    wt = np.broadcast_to(wt[:, None] * (2.0 * np.pi / int(n_azimuth)), th.shape)
    sa = np.clip(float(n_water) * np.sin(th), 0.0, 1.0)
    ta = np.arcsin(sa)
    d_w = np.stack([np.sin(th) * np.sin(az), np.sin(th) * np.cos(az), np.cos(th)], -1)
    d_a = np.stack([sa * np.sin(az), sa * np.cos(az), np.cos(ta)], -1)
    return d_w.reshape(-1, 3), d_a.reshape(-1, 3), wt.reshape(-1), np.degrees(ta).reshape(-1)


def skylight_sources(sun_elevation_deg, dolp_max, n_water: float = N_WATER, sun_heading_deg=0.0,
                     quadrature=None):
    """The window's sky beams in the water: directions, bases, Stokes (n² M_T S_sky) and solid angles.

    Per unit sky ratio r = πL/E_sun (radiance L = 1/π in air).
    """
    d_w, d_a, wt, ta = quadrature if quadrature is not None else window_quadrature(n_water)
    sw = tuple(jnp.asarray(d_w[:, i]) for i in range(3))
    sa = tuple(jnp.asarray(d_a[:, i]) for i in range(3))
    e_s, e_p_w, s_w = transmitted_sky_stokes(sw, sa, ta, sun_elevation_deg, sun_heading_deg, dolp_max, n_water)
    return sw, e_s, e_p_w, s_w, jnp.asarray(wt)


def scattered_skylight_local(sun_elevation_deg, zenith_deg, dphi_deg, *, dolp_max=0.75,
                             particle_fraction=0.0, g=TABLE_PARTICLE_G, p_max=TABLE_PARTICLE_P_MAX,
                             rho=WATER_RHO, n_water: float = N_WATER, quadrature=None):
    """Once-scattered skylight (per unit sky ratio) toward views at (θ, Δφ), sun at heading 0.

    Parameters
    ----------
    sun_elevation_deg : float
        Solar elevation in air [°].
    zenith_deg, dphi_deg : array
        View zenith angle θ in water [°] and image polar angle φ − h [°].
    dolp_max : float
        δ [unitless]. The result is affine in δ.
    particle_fraction, g, p_max, rho : float
        The water's scattering matrix (:func:`physics.scattering.water_mueller_elements`).

    Returns
    -------
    (I, Q, U) : tuple of Array [...]
        In the basis (e_θ, ·) of each view [sr⁻¹ per unit scattering
        coefficient and path, per unit solar irradiance].
    """
    sw, e_s, e_p, s_in, wt = skylight_sources(sun_elevation_deg, dolp_max, n_water, 0.0, quadrature)
    geom = _view_geometry(jnp.asarray(zenith_deg)[..., None], jnp.asarray(dphi_deg)[..., None])
    return scattered_from_sources(sw, e_s, e_p, s_in, wt, geom.view, geom.e_theta,
                                  particle_fraction, g, p_max, rho)


# --- response tables -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ResponseTable:
    """A rotation-invariant Stokes response on the (elevation, θ, Δφ) grid.

    Attributes
    ----------
    values : numpy.ndarray [E, T, A, K, 3]
        (I, Q, U) in each view's (e_θ, ·) basis for K components.
    components : tuple of str [K]
    """

    values: np.ndarray
    components: tuple

    def index(self, name: str) -> int:
        return self.components.index(name)


def tabulate(fn, components) -> ResponseTable:
    """Tabulate ``fn(elevation, θ[T, A], Δφ[T, A]) -> [K, 3, T, A]`` on the table grid (one jit)."""
    th, ph = np.meshgrid(np.array(TABLE_ZENITHS), np.array(TABLE_AZIMUTHS), indexing="ij")
    th, ph = jnp.asarray(th), jnp.asarray(ph)
    run = jax.jit(lambda e: fn(e, th, ph))
    vals = np.stack([np.asarray(run(jnp.asarray(max(e, 0.05)))) for e in TABLE_ELEVATIONS])
    return ResponseTable(np.ascontiguousarray(np.moveaxis(vals, (1, 2), (3, 4))), tuple(components))


@functools.lru_cache(maxsize=4)
def skylight_table(n_water: float = N_WATER) -> ResponseTable:
    """Scattered skylight per unit sky ratio: components (δ = 0, ∂/∂δ) × (molecules, particles)."""
    q = window_quadrature(n_water)

    def fn(e, th, ph):
        out = []
        for f in (0.0, 1.0):
            s0 = scattered_skylight_local(e, th, ph, dolp_max=0.0, particle_fraction=f,
                                          n_water=n_water, quadrature=q)
            s1 = scattered_skylight_local(e, th, ph, dolp_max=1.0, particle_fraction=f,
                                          n_water=n_water, quadrature=q)
            out += [jnp.stack(s0), jnp.stack([a - b for a, b in zip(s1, s0)])]
        return jnp.stack(out)

    return tabulate(fn, ("sky0_mol", "skyd_mol", "sky0_par", "skyd_par"))


@functools.lru_cache(maxsize=16)
def _pixel_lookup(camera: FisheyeCamera):
    """Per-pixel constants of a camera for :func:`table_stokes` (NumPy, once per camera).

    The zenith-angle interpolation is static (a pixel's θ never changes), so
    its two grid rows and weight are precomputed; cos 2φ, sin 2φ rotate the
    local basis into the image frame.
    """
    with jax.ensure_compile_time_eval():
        zen, phi, inside = (np.asarray(a, dtype=np.float64) for a in pixel_polar(camera))
    it, wt = _zenith_weights(zen, np)
    return (it, wt, phi, np.cos(2 * np.radians(phi)), np.sin(2 * np.radians(phi)),
            inside.astype(bool))


def _zenith_weights(zenith_deg, xp):
    """Grid row and weight of each view zenith angle in the table's θ axis."""
    g = TABLE_ZENITHS
    u = xp.clip((zenith_deg - g[0]) / (g[1] - g[0]), 0.0, len(g) - 1.000001)
    it = xp.floor(u).astype(xp.int32)
    return it, u - it


def _interpolate(values, sun_elevation_deg, sun_heading_deg, it, wt, phi):
    """Trilinear table lookup [..., K, 3] in the views' local (e_θ, ·) basis."""
    n_e, n_t, n_a = len(TABLE_ELEVATIONS), len(TABLE_ZENITHS), len(TABLE_AZIMUTHS)
    flat = values.reshape((n_e * n_t * n_a,) + values.shape[3:])     # one flat gather is fastest on CPU
    step_e, step_a = TABLE_ELEVATIONS[1] - TABLE_ELEVATIONS[0], TABLE_AZIMUTHS[1] - TABLE_AZIMUTHS[0]
    ue = jnp.clip((jnp.asarray(sun_elevation_deg) - TABLE_ELEVATIONS[0]) / step_e, 0.0, n_e - 1.000001)
    ie = jnp.floor(ue).astype(jnp.int32)
    fe = ue - ie
    ua = jnp.clip(jnp.mod(jnp.asarray(phi) - sun_heading_deg, 360.0) / step_a, 0.0, n_a - 1.000001)
    ia = jnp.floor(ua).astype(jnp.int32)
    fa = (ua - ia)[..., None, None]
    w = wt[..., None, None]
    base = (ie * n_t + it) * n_a + ia
    v = 0.0
    for de, we in ((0, 1.0 - fe), (n_t * n_a, fe)):
        for dt, wz in ((0, 1.0 - w), (n_a, w)):
            for da, wa in ((0, 1.0 - fa), (1, fa)):
                v = v + we * wz * wa * flat[base + de + dt + da]
    return v


def table_stokes(values, sun_elevation_deg, sun_heading_deg, camera: FisheyeCamera):
    """Per-pixel Stokes images of tabulated components at one (elevation, heading).

    Trilinear interpolation in (elevation, θ, Δφ) per pixel (θ's weights
    are static per camera), then the rotation from each view's (e_θ, ·) basis to
    the image frame (as :mod:`physics.single_scattering`).

    Parameters
    ----------
    values : Array [E, T, A, K, 3]
        :attr:`ResponseTable.values` (or its components already summed, K = 1).
    sun_elevation_deg, sun_heading_deg : scalar
        Solar elevation [°] and sun azimuth − camera heading [°].
    camera : FisheyeCamera

    Returns
    -------
    Array [H, W, K, 3]
        (S0, S1, S2) per component in the image frame; 0 outside the image circle.
    """
    it, wt, phi, c2, s2, inside = _pixel_lookup(camera)
    v = _interpolate(values, sun_elevation_deg, sun_heading_deg, it, wt, phi)
    return jnp.where(inside[..., None, None], _in_image_frame(v, c2, s2), 0.0)


def table_stokes_at(values, sun_elevation_deg, sun_heading_deg, zenith_deg, phi_deg):
    """:func:`table_stokes` at arbitrary view directions (θ [°], image polar angle φ [°], any shape [...]).

    Returns
    -------
    Array [..., K, 3]
        (S0, S1, S2) per component in the image frame of those directions (AoP = φ + β).
    """
    it, wt = _zenith_weights(jnp.asarray(zenith_deg), jnp)
    v = _interpolate(values, sun_elevation_deg, sun_heading_deg, it, wt, phi_deg)
    return _in_image_frame(v, jnp.cos(2 * jnp.radians(phi_deg)), jnp.sin(2 * jnp.radians(phi_deg)))


def _in_image_frame(v, c2, s2):
    """Looked-up components [..., K, 3] from each view's (e_θ, ·) basis into the image frame (rotation by −φ)."""
    q, u = rotate_linear_components(v[..., 1], v[..., 2], c2[..., None], -s2[..., None])
    return jnp.stack([v[..., 0], q, u], -1)


__all__ = ["ResponseTable", "horizontal_basis", "rayleigh_sky_stokes", "scattered_from_sources",
           "scattered_skylight_local", "skylight_sources", "skylight_table", "table_stokes", "table_stokes_at", "tabulate",
           "window_quadrature", "TABLE_PARTICLE_G", "TABLE_PARTICLE_P_MAX", "WATER_RHO"]
