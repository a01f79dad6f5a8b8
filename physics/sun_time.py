"""The time-only part of the solar position: the NREL SPA in float64 NumPy.

:func:`sun_time_terms` evaluates the Solar Position Algorithm once per time
and returns the apparent sun's direction in the Earth-fixed frame of date
(:class:`SunTimeTerms`); :class:`SunTermsGrid` interpolates those terms
between nodes for long runs of times. The observer's part, elevation and
azimuth at any number of places, is :func:`physics.ephemeris.sun_elevation_azimuth`.

References
----------
.. [1] I. Reda and A. Andreas, "Solar position algorithm for solar radiation
   applications", Solar Energy 76 (2004) 577–589.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from physics import spa_tables
from physics.time_scales import TT_MINUS_TAI_S, split_utc, tai_minus_utc_s, ut1_minus_utc_from_split
from physics.utc import J2000_UTC, parse_utc
from physics.validate import require_range

__all__ = ["SunTermsGrid", "SunTimeTerms", "solar_declination_deg", "sun_time_terms"]


class SunTimeTerms(NamedTuple):
    """The time-only part of the solar position, one entry per time.

    A NamedTuple of arrays, hence a JAX pytree: it passes through ``jit`` and
    ``vmap``. All fields have the shape of the times.

    Attributes
    ----------
    x, y, z : array
        Unit vector toward the apparent (geocentric) sun in the Earth-fixed
        frame of date: x toward the Greenwich meridian on the true equator,
        y toward 90° E, z toward the true pole [1].
    distance_au : array
        Earth–sun distance [AU].
    declination_deg : array
        Apparent geocentric declination δ [°].
    greenwich_hour_angle_deg : array
        Apparent Greenwich hour angle, apparent sidereal time − α, in [0, 360) [°].
    ut1_minus_utc_s : array
        UT1 − UTC used for the sidereal time [s].
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    distance_au: np.ndarray
    declination_deg: np.ndarray
    greenwich_hour_angle_deg: np.ndarray
    ut1_minus_utc_s: np.ndarray


# --------------------------------------------------------------------------
# Fast path, time part: NREL SPA in float64 NumPy
# --------------------------------------------------------------------------

def _periodic_sum(table, jme):
    """Σ A·cos(B + C·JME) over the rows of an SPA table (Reda & Andreas eq. 9)."""
    return np.cos(table[:, 1] + table[:, 2] * jme[..., None]) @ table[:, 0]


def _series(tables, jme):
    """(X0 + X1·JME + X2·JME² + …)/1e8 (eq. 10–11) [rad or AU]."""
    out = np.zeros_like(jme)
    for table in reversed(tables):
        out = out * jme + _periodic_sum(table, jme)
    return out / 1e8


def _heliocentric_lbr(jme):
    """Heliocentric longitude, latitude [rad] and radius [AU] of the Earth (SPA 3.2)."""
    return (_series((spa_tables.L0, spa_tables.L1, spa_tables.L2, spa_tables.L3, spa_tables.L4, spa_tables.L5), jme),
            _series((spa_tables.B0, spa_tables.B1), jme),
            _series((spa_tables.R0, spa_tables.R1, spa_tables.R2, spa_tables.R3, spa_tables.R4), jme))


def _nutation_deg(jce):
    """Nutation in longitude Δψ and obliquity Δε [°] (SPA 3.4, 63-term IAU 1980 series)."""
    c = jce[..., None]
    x = np.stack([
        297.85036 + 445267.111480 * jce - 0.0019142 * jce**2 + jce**3 / 189474.0,  # D
        357.52772 + 35999.050340 * jce - 0.0001603 * jce**2 - jce**3 / 300000.0,   # M
        134.96298 + 477198.867398 * jce + 0.0086972 * jce**2 + jce**3 / 56250.0,   # M'
        93.27191 + 483202.017538 * jce - 0.0036825 * jce**2 + jce**3 / 327270.0,   # F
        125.04452 - 1934.136261 * jce + 0.0020708 * jce**2 + jce**3 / 450000.0,    # Ω
    ], axis=-1)
    arg = np.radians(x @ spa_tables.NUTATION[:, :5].T)
    a, b, cc, d = (spa_tables.NUTATION[:, k] for k in range(5, 9))
    dpsi = ((a + b * c) * np.sin(arg)).sum(-1) / 36e6
    deps = ((cc + d * c) * np.cos(arg)).sum(-1) / 36e6
    return dpsi, deps


def _mean_obliquity_arcsec(jme):
    """Mean obliquity of the ecliptic ε0 [″] (SPA eq. 24, Laskar 1986)."""
    u = jme / 10.0
    coef = (84381.448, -4680.93, -1.55, 1999.25, -51.38, -249.67, -39.05, 7.12, 27.87, 5.79, 2.45)
    out = np.zeros_like(u)
    for c in reversed(coef):
        out = out * u + c
    return out


def _mean_sidereal_time_deg(days, frac_ut1):
    """Greenwich mean sidereal time ν0 [°] (SPA eq. 12) from UT1 days since J2000.

    The whole-day part is reduced first (360° per day vanishes modulo 360°) so
    the float64 sum keeps ~1e-9° resolution for any date in 1900–2200.
    """
    jc = (days + frac_ut1) / 36525.0
    whole = np.mod(0.98564736629 * days, 360.0)
    return np.mod(280.46061837 + whole + 360.98564736629 * frac_ut1
                  + 0.000387933 * jc**2 - jc**3 / 38710000.0, 360.0)


def sun_time_terms(utc, *, dut1_s=None, grid_step_s: float | None = None) -> SunTimeTerms:
    """Time-only part of the apparent solar position (NREL SPA), once per time.

    Parameters
    ----------
    utc : str, datetime64 or array of these
        UTC times (ISO strings must carry a zone).
    dut1_s : array_like or None
        UT1 − UTC [s]. ``None`` (default) takes it from the bundled IERS table
        (:func:`ut1_minus_utc_s`), as the Astropy reference does.
    grid_step_s : float or None
        If given [s], evaluate the SPA only at the nodes of a grid of this
        step that bracket the times, and interpolate linearly (declination,
        hour angle, distance); ``dut1_s`` must then be a scalar or None.
        Error 5e-8° at 600 s (see :meth:`SunTermsGrid.covering`). For times
        dense over a span, :class:`SunTermsGrid` avoids the sort this needs.

    Returns
    -------
    SunTimeTerms
        float64 NumPy arrays with the shape of ``utc``.

    Notes
    -----
    Written in NumPy rather than ``jax.numpy`` on purpose: this part needs
    float64 whatever ``jax_enable_x64`` says, runs once per time, and is
    never differentiated (times are data). TT = UTC + (TAI−UTC) + 32.184 s;
    the SPA's ΔT is then TT − UT1. Together with the location part this
    agrees with Astropy to 2.4e-4° max over 1950–2100 (bench/ephemeris.py);
    the remaining differences are the SPA's own model (truncated VSOP87,
    IAU 1980 nutation, constant aberration) and what it leaves out (polar
    motion, diurnal aberration, both < 1.5e-4°).

    References
    ----------
    .. [1] I. Reda and A. Andreas, "Solar position algorithm for solar
       radiation applications", Solar Energy 76(5), 577–589 (2004);
       NREL/TP-560-34302 (rev. 2008). doi:10.1016/j.solener.2003.12.003
    """
    t = parse_utc(utc)
    days, frac = split_utc(t)
    if grid_step_s is not None:
        return _interpolated_terms(days, frac, float(grid_step_s), dut1_s)
    if dut1_s is None:
        dut1 = ut1_minus_utc_from_split(days, frac)
    else:
        dut1 = np.broadcast_to(np.asarray(dut1_s, dtype=float), t.shape)
        require_range("dut1_s", dut1, -2.0, 2.0, unit=" s")
    return _terms_from_split(days, frac, dut1, tai_minus_utc_s(t))


def _terms_from_split(days, frac, dut1, tai_utc) -> SunTimeTerms:
    days = np.asarray(days, dtype=np.int64)
    frac = np.asarray(frac, dtype=float)
    frac_tt = frac + (tai_utc + TT_MINUS_TAI_S) / 86400.0
    jce = (days + frac_tt) / 36525.0
    jme = jce / 10.0
    lon_h, lat_h, r = _heliocentric_lbr(jme)
    theta = np.degrees(lon_h) + 180.0               # geocentric longitude Θ (eq. 13)
    beta = -np.degrees(lat_h)                        # geocentric latitude β (eq. 14)
    dpsi, deps = _nutation_deg(jce)
    eps = np.radians(_mean_obliquity_arcsec(jme) / 3600.0 + deps)   # true obliquity (eq. 25)
    lam = np.radians(theta + dpsi - 20.4898 / (3600.0 * r))         # apparent longitude (eq. 26-27)
    beta = np.radians(beta)
    nu = _mean_sidereal_time_deg(days, frac + dut1 / 86400.0) + dpsi * np.cos(eps)   # eq. 13-14
    alpha = np.degrees(np.arctan2(np.sin(lam) * np.cos(eps) - np.tan(beta) * np.sin(eps),
                                  np.cos(lam)))                      # eq. 28
    delta = np.arcsin(np.sin(beta) * np.cos(eps)
                      + np.cos(beta) * np.sin(eps) * np.sin(lam))    # eq. 29
    gha = np.mod(nu - alpha, 360.0)
    return _terms_from_angles(np.degrees(delta), gha, r, dut1)


def _terms_from_angles(dec_deg, gha_deg, r_au, dut1_s) -> SunTimeTerms:
    d, g = np.radians(dec_deg), np.radians(gha_deg)
    cd = np.cos(d)
    # The sub-solar point lies at longitude −GHA: x = cos δ cos GHA, y = −cos δ sin GHA.
    return SunTimeTerms(x=cd * np.cos(g), y=-cd * np.sin(g), z=np.sin(d),
                        distance_au=np.asarray(r_au, dtype=float),
                        declination_deg=np.asarray(dec_deg, dtype=float),
                        greenwich_hour_angle_deg=np.asarray(gha_deg, dtype=float),
                        ut1_minus_utc_s=np.asarray(dut1_s, dtype=float) + np.zeros(np.shape(d)))


def _node_terms(nodes, step_s, dut1_s) -> SunTimeTerms:
    """Exact terms at grid nodes ``nodes·step_s`` seconds after J2000 (UTC)."""
    node_s = nodes * step_s
    nd = np.floor_divide(node_s, 86400.0).astype(np.int64)
    nf = (node_s - nd * 86400.0) / 86400.0
    node_utc = J2000_UTC + np.round(node_s * 1e9).astype(
        "timedelta64[ns]")
    if dut1_s is None:
        dut1 = ut1_minus_utc_from_split(nd, nf)
    else:
        if np.ndim(dut1_s):
            raise ValueError("dut1_s must be a scalar when the terms are interpolated")
        require_range("dut1_s", dut1_s, -2.0, 2.0, unit=" s")
        dut1 = np.full(nodes.shape, float(dut1_s))
    return _terms_from_split(nd, nf, dut1, tai_minus_utc_s(node_utc))


#: Earth's sidereal rotation per second of UT1 [°/s] (SPA eq. 12).
_SIDEREAL_DEG_PER_S = 360.98564736629 / 86400.0


def _interpolate(nodes: SunTimeTerms, i0, w, dut1) -> SunTimeTerms:
    """Linear interpolation between nodes i0 and i0+1 (weight w of the second).

    The hour angle is interpolated with UT1−UTC taken out and put back at
    the time itself: UT1−UTC jumps by 1 s at a leap second, and a jump
    between two nodes would otherwise spread a 0.004° error over the step.
    """
    dec, r = nodes.declination_deg, nodes.distance_au
    smooth = nodes.greenwich_hour_angle_deg - _SIDEREAL_DEG_PER_S * nodes.ut1_minus_utc_s
    g0 = smooth[i0]
    dg = np.mod(smooth[i0 + 1] - g0, 360.0)  # unwrap: the hour angle only grows
    gha = np.mod(g0 + w * dg + _SIDEREAL_DEG_PER_S * dut1, 360.0)
    return _terms_from_angles(dec[i0] + w * (dec[i0 + 1] - dec[i0]), gha,
                              r[i0] + w * (r[i0 + 1] - r[i0]), dut1)


def _dut1_at(days, frac, dut1_s):
    if dut1_s is None:
        return ut1_minus_utc_from_split(days, frac)
    return np.full(np.shape(days), float(dut1_s))


def _check_step(step_s) -> float:
    step_s = float(step_s)
    if not (np.isfinite(step_s) and 0.0 < step_s <= 21600.0):
        raise ValueError(f"grid step must be in (0, 21600] s (got {step_s:g})")
    return step_s


def _interpolated_terms(days, frac, step_s, dut1_s) -> SunTimeTerms:
    step_s = _check_step(step_s)
    if days.size == 0:
        z = np.zeros(days.shape)
        return _terms_from_split(days, frac, z, z)
    steps_per_day = 86400.0 / step_s
    pos = days * steps_per_day + frac * steps_per_day
    k = np.floor(pos).astype(np.int64)
    # Only the grid nodes that bracket some time: sparse times stay cheap. The
    # node list holds k and k+1 for each time, so node i0+1 follows node i0.
    nodes, inverse = np.unique(np.concatenate([k, k + 1]), return_inverse=True)
    grid = _node_terms(nodes, step_s, dut1_s)
    return _interpolate(grid, inverse[:k.size].reshape(k.shape), pos - k,
                        _dut1_at(days, frac, dut1_s))


@dataclasses.dataclass(frozen=True)
class SunTermsGrid:
    """SPA time terms tabulated on a regular grid, for O(1) interpolation at any time.

    For many times spread densely over a span (the trajectory code, a
    synthesizer): the SPA runs once per node, then each time costs a few
    multiply-adds. Build with :meth:`covering`.

    Attributes
    ----------
    first_node : int
        Index of node 0; node k lies ``k·step_s`` seconds after J2000 (UTC).
    step_s : float
        Node spacing [s].
    nodes : SunTimeTerms
        Exact terms at the nodes.
    dut1_s : float or None
        A fixed UT1 − UTC [s], or None for the bundled IERS table (which is
        then evaluated at each interpolated time, so leap seconds are exact).
    """

    first_node: int
    step_s: float
    nodes: SunTimeTerms
    dut1_s: float | None = None

    @classmethod
    def covering(cls, start_utc, stop_utc, step_s: float = 600.0,
                 dut1_s: float | None = None) -> "SunTermsGrid":
        """Grid of step ``step_s`` [s] covering ``[start_utc, stop_utc]``.

        Linear interpolation error in elevation, measured over 1950–2100:
        5e-8° at 600 s, 5e-7° at 1800 s, 6e-6° at 3600 s; within one step
        of a leap second add up to 1.3e-5° (TT − UTC jumps by 1 s there).
        """
        step_s = _check_step(step_s)
        a = float(np.min(_seconds_since_j2000(parse_utc(start_utc))))
        b = float(np.max(_seconds_since_j2000(parse_utc(stop_utc))))
        if not b >= a:
            raise ValueError("stop_utc must not be before start_utc")
        k0, k1 = int(np.floor(a / step_s)), int(np.floor(b / step_s)) + 1
        if k1 - k0 > 20_000_000:
            raise ValueError(f"grid of {k1 - k0} nodes is too large: use a larger step_s")
        return cls(k0, step_s, _node_terms(np.arange(k0, k1 + 1), step_s, dut1_s), dut1_s)

    def terms(self, utc) -> SunTimeTerms:
        """Interpolated terms at UTC times inside the grid."""
        return self.terms_at_seconds(_seconds_since_j2000(parse_utc(utc)))

    def terms_at_seconds(self, seconds) -> SunTimeTerms:
        """Interpolated terms at times given as seconds since J2000 (UTC) [s]."""
        sec = np.asarray(seconds, dtype=float)
        pos = sec / self.step_s - self.first_node
        n = self.nodes.declination_deg.size
        if pos.size and (np.min(pos) < 0.0 or np.max(pos) > n - 1):
            raise ValueError("time outside the SunTermsGrid span: build it with covering()")
        i0 = np.clip(np.floor(pos).astype(np.int64), 0, n - 2)
        days = np.floor(sec / 86400.0)
        dut1 = _dut1_at(days.astype(np.int64), sec / 86400.0 - days, self.dut1_s)
        return _interpolate(self.nodes, i0, pos - i0, dut1)


def _seconds_since_j2000(t):
    days, frac = split_utc(t)
    return days * 86400.0 + frac * 86400.0


def solar_declination_deg(utc) -> np.ndarray:
    """Apparent geocentric solar declination δ [°] (NREL SPA eq. 29).

    Parameters
    ----------
    utc : str, datetime64 or array of these
        UTC times.

    Returns
    -------
    numpy.ndarray
        δ [°], the shape of ``utc``.

    References
    ----------
    .. [1] Reda and Andreas (2004), see :func:`sun_time_terms`.
    """
    return sun_time_terms(utc).declination_deg
