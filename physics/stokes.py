"""Stokes vectors: reference-frame rotation, AoP/DoLP, analyzers and the sensor mosaic.

Conventions (docs/design.md, "Conventions"): Stokes arrays carry the Stokes index
LAST, ``[..., 3]`` = (S0, S1, S2) or ``[..., 4]`` = (S0, S1, S2, S3).
In the image frame ``S1 = I0 − I90`` and ``S2 = I45 − I135``, analyzer
angles measured from image +x (+col) toward image +y (−row), and
``AoP = ½·atan2(S2, S1)`` in (−90°, 90°], counter-clockwise as displayed.
A reference frame rotated by ψ (its first axis at ψ from the old one, toward
the old second axis) sees ``AoP' = AoP − ψ``.

The Sony IMX250MZR polarization sensor (FLIR Blackfly S BFS-U3-51S5P) has a
repeating 2×2 analyzer super-pixel ``[[90, 45], [135, 0]]`` with (0, 0) at
the top left of the raw image.
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
from jax.typing import ArrayLike
from jaxtyping import Array, Float

from physics.validate import require_broadcastable, require_finite

#: Analyzer angle [°] of each position of the IMX250MZR 2×2 super-pixel
#: (row, col), (0, 0) top left (Sony IMX250MZR data sheet; FLIR "Polarization
#: camera" application note).
IMX250MZR_LAYOUT: tuple[tuple[int, int], tuple[int, int]] = ((90, 45), (135, 0))

_ANALYZERS = (0, 45, 90, 135)


def _stokes_array(S, name: str = "S") -> Array:
    S = jnp.asarray(S)
    if S.ndim < 1 or S.shape[-1] not in (3, 4):
        raise ValueError(f"{name} must have 3 or 4 Stokes components in its last axis "
                         f"(got shape {tuple(S.shape)})")
    return S


def _as_float(x) -> Array:
    """As a jax array; integer inputs (raw sensor counts) become floats so differences cannot wrap."""
    a = jnp.asarray(x)
    if not jnp.issubdtype(a.dtype, jnp.floating):
        a = a.astype(jnp.result_type(float))
    return a


def _safe_hypot(x, y):
    """hypot(x, y) with a finite gradient (zero) at the origin."""
    r2 = x * x + y * y
    nonzero = r2 > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, r2, 1.0)), 0.0)


def rotate_linear_components(s1: ArrayLike, s2: ArrayLike, cos_2psi: ArrayLike,
                             sin_2psi: ArrayLike):
    """(S1', S2') in a frame rotated by ψ, from separate S1, S2 arrays (kernel form).

    ``S1' = cos 2ψ·S1 + sin 2ψ·S2``, ``S2' = −sin 2ψ·S1 + cos 2ψ·S2``; the one
    place this formula is written (see :func:`rotate_stokes`).
    """
    return cos_2psi * s1 + sin_2psi * s2, -sin_2psi * s1 + cos_2psi * s2


def rotate_stokes_cos_sin(S: ArrayLike, cos_2psi: ArrayLike,
                          sin_2psi: ArrayLike) -> Float[Array, "*batch stokes"]:
    """Rotate the Stokes reference frame given cos 2ψ and sin 2ψ directly.

    Kernel form of :func:`rotate_stokes` for callers that have the frame
    rotation as a pair of unit-vector dot products (no atan2, smooth
    gradients everywhere).

    Parameters
    ----------
    S : array [..., 3] or [..., 4]
        Stokes vectors in the old frame.
    cos_2psi, sin_2psi : array [...]
        cos 2ψ and sin 2ψ of the frame rotation angle ψ [unitless].

    Returns
    -------
    Array [..., 3] or [..., 4]
        Stokes vectors in the new frame.
    """
    S = _stokes_array(S)
    s1, s2 = rotate_linear_components(S[..., 1], S[..., 2], cos_2psi, sin_2psi)
    s0 = jnp.broadcast_to(S[..., 0], s1.shape)
    parts = [s0, s1, s2]
    if S.shape[-1] == 4:
        parts.append(jnp.broadcast_to(S[..., 3], s1.shape))
    return jnp.stack(parts, axis=-1)


def rotate_stokes(S: ArrayLike, angle_deg: ArrayLike) -> Float[Array, "*batch stokes"]:
    """Express Stokes vectors in a reference frame rotated by ``angle_deg``.

    The new frame's first axis lies at ψ = ``angle_deg`` from the old first
    axis, toward the old second axis; the AoP seen in the new frame is the
    old one minus ψ. S0 and S3 are unchanged::

        S1' =  cos 2ψ·S1 + sin 2ψ·S2
        S2' = −sin 2ψ·S1 + cos 2ψ·S2

    Parameters
    ----------
    S : array [..., 3] or [..., 4]
        Stokes vectors, Stokes index last.
    angle_deg : array broadcastable with ``S[..., 0]``
        Frame rotation ψ [°].

    Returns
    -------
    Array [..., 3] or [..., 4]

    References
    ----------
    Chandrasekhar, S. (1950). *Radiative Transfer*, §15, eq. (I.186) (rotation
    of the Stokes parameters). Bohren, C. F. & Huffman, D. R. (1983).
    *Absorption and Scattering of Light by Small Particles*, §2.11.
    """
    S = _stokes_array(S)
    require_finite("angle_deg", angle_deg)
    require_broadcastable(S0=S[..., 0], angle_deg=angle_deg)
    two_psi = 2.0 * jnp.radians(jnp.asarray(angle_deg))
    return rotate_stokes_cos_sin(S, jnp.cos(two_psi), jnp.sin(two_psi))


def apply_mueller(M: ArrayLike, S: ArrayLike) -> Float[Array, "*batch 4"]:
    """Apply Mueller matrices ``[..., 4, 4]`` to Stokes vectors ``[..., 4]`` (broadcast)."""
    M = jnp.asarray(M)
    S = _stokes_array(S)
    if M.shape[-2:] != (4, 4) or S.shape[-1] != 4:
        raise ValueError(f"apply_mueller needs M [..., 4, 4] and S [..., 4] "
                         f"(got {tuple(M.shape)} and {tuple(S.shape)})")
    return jnp.einsum("...ij,...j->...i", M, S)


def aop_deg(S: ArrayLike) -> Float[Array, "*batch"]:
    """Angle of linear polarization AoP = ½·atan2(S2, S1) [°] in (−90°, 90°].

    Measured from the frame's first axis toward its second (in the image
    frame: from +x toward +y, counter-clockwise as displayed). Where
    S1 = S2 = 0 the AoP is undefined; 0 is returned there with a zero
    (not NaN) gradient, so masked-out pixels cannot poison a fit.

    Parameters
    ----------
    S : array [..., 3] or [..., 4]

    Returns
    -------
    Array [...]
        AoP [°].
    """
    S = _stokes_array(S)
    s1, s2 = S[..., 1], S[..., 2]
    defined = (s1 * s1 + s2 * s2) > 0
    ang = jnp.arctan2(jnp.where(defined, s2, 0.0), jnp.where(defined, s1, 1.0))
    return jnp.where(defined, 0.5 * jnp.degrees(ang), 0.0)


def dolp(S: ArrayLike) -> Float[Array, "*batch"]:
    """Degree of linear polarization sqrt(S1² + S2²)/S0 [unitless, 0..1].

    Returns 0 where S0 = 0 (e.g. outside the image circle), with a finite
    gradient.
    """
    S = _stokes_array(S)
    s0 = S[..., 0]
    lin = _safe_hypot(S[..., 1], S[..., 2])
    lit = s0 > 0
    return jnp.where(lit, lin / jnp.where(lit, s0, 1.0), 0.0)


def stokes_from_analyzers(i0: ArrayLike, i45: ArrayLike, i90: ArrayLike,
                          i135: ArrayLike) -> Float[Array, "*batch 3"]:
    """Linear Stokes vector from four ideal-analyzer intensities.

    ``S0 = (I0 + I45 + I90 + I135)/2``, ``S1 = I0 − I90``,
    ``S2 = I45 − I135`` (the least-squares estimate for the four angles).

    Parameters
    ----------
    i0, i45, i90, i135 : array, broadcastable
        Intensities behind linear analyzers at 0°, 45°, 90°, 135° from image
        +x toward +y [any intensity unit].

    Returns
    -------
    Array [..., 3]
        (S0, S1, S2) in the image frame.

    References
    ----------
    Tyo, J. S., Goldstein, D. L., Chenault, D. B. & Shaw, J. A. (2006).
    Review of passive imaging polarimetry for remote sensing applications.
    *Applied Optics* 45(22), 5453–5469. doi:10.1364/AO.45.005453
    """
    for name, x in (("i0", i0), ("i45", i45), ("i90", i90), ("i135", i135)):
        require_finite(name, x)
    require_broadcastable(i0=i0, i45=i45, i90=i90, i135=i135)
    i0, i45, i90, i135 = (_as_float(x) for x in (i0, i45, i90, i135))
    s0 = 0.5 * (i0 + i45 + i90 + i135)
    return jnp.stack(jnp.broadcast_arrays(s0, i0 - i90, i45 - i135), axis=-1)


def analyzers_from_stokes(S: ArrayLike):
    """Intensities behind ideal analyzers at 0°, 45°, 90°, 135° (Malus' law).

    ``I(a) = ½(S0 + S1·cos 2a + S2·sin 2a)``; inverse of
    :func:`stokes_from_analyzers` for a linear Stokes vector.

    Returns
    -------
    (i0, i45, i90, i135) : tuple of Array [...]
    """
    S = _stokes_array(S)
    s0, s1, s2 = S[..., 0], S[..., 1], S[..., 2]
    return 0.5 * (s0 + s1), 0.5 * (s0 + s2), 0.5 * (s0 - s1), 0.5 * (s0 - s2)


def _check_layout(layout) -> tuple[tuple[int, int], tuple[int, int]]:
    try:
        flat = [int(layout[r][c]) for r, c in itertools.product(range(2), range(2))]
    except (TypeError, IndexError, ValueError):
        raise ValueError(f"layout must be 2x2 analyzer angles like {IMX250MZR_LAYOUT} "
                         f"(got {layout!r})") from None
    if sorted(flat) != list(_ANALYZERS):
        raise ValueError(f"layout must hold each of 0, 45, 90, 135 once (got {layout!r})")
    return ((flat[0], flat[1]), (flat[2], flat[3]))


def split_mosaic(raw: ArrayLike, layout=IMX250MZR_LAYOUT):
    """Split a raw 2×2 polarization mosaic into its four analyzer images.

    No interpolation: each output pixel is one sensor pixel of its super-pixel,
    so the outputs have half the raw size and the four channels are offset by
    one raw pixel (fine for smooth sky patterns; demosaic first where it is not).

    Parameters
    ----------
    raw : array [..., 2H, 2W]
        Raw sensor image, row 0 at the top. Its dtype is kept.
    layout : 2×2 nested sequence of int
        Analyzer angle [°] at super-pixel position (row, col); default the
        IMX250MZR ``((90, 45), (135, 0))``.

    Returns
    -------
    (i0, i45, i90, i135) : tuple of arrays [..., H, W]
        Same array type as ``raw`` (NumPy in, NumPy out).

    References
    ----------
    Sony Semiconductor Solutions, IMX250MZR polarization image sensor data
    sheet (directional 2×2 wire-grid layout 90°/45°/135°/0°).
    """
    layout = _check_layout(layout)
    shape = getattr(raw, "shape", None)
    if shape is None:
        raise ValueError("raw must be an array [..., 2H, 2W]")
    if len(shape) < 2 or shape[-1] % 2 or shape[-2] % 2 or 0 in shape[-2:]:
        raise ValueError(f"raw mosaic needs an even, non-empty height and width "
                         f"(got shape {tuple(shape)})")
    out = {}
    for r in range(2):
        for c in range(2):
            out[layout[r][c]] = raw[..., r::2, c::2]
    return out[0], out[45], out[90], out[135]


def mosaic_from_analyzers(i0: ArrayLike, i45: ArrayLike, i90: ArrayLike, i135: ArrayLike,
                          layout=IMX250MZR_LAYOUT) -> Array:
    """Interleave four analyzer images ``[..., H, W]`` into a raw mosaic ``[..., 2H, 2W]``.

    Inverse of :func:`split_mosaic` (same ``layout``).
    """
    layout = _check_layout(layout)
    require_broadcastable(i0=i0, i45=i45, i90=i90, i135=i135)
    chans = dict(zip(_ANALYZERS, jnp.broadcast_arrays(*(jnp.asarray(x) for x in
                                                        (i0, i45, i90, i135)))))
    if chans[0].ndim < 2:
        raise ValueError(f"analyzer images must be at least 2-D [..., H, W] "
                         f"(got shape {tuple(chans[0].shape)})")
    rows = [jnp.stack([chans[layout[r][0]], chans[layout[r][1]]], axis=-1) for r in range(2)]
    block = jnp.stack(rows, axis=-3)  # [..., H, 2, W, 2]
    *lead, h, _, w, _ = block.shape
    return block.reshape(*lead, 2 * h, 2 * w)


__all__ = [
    "IMX250MZR_LAYOUT", "rotate_stokes", "rotate_stokes_cos_sin", "rotate_linear_components",
    "apply_mueller",
    "aop_deg", "dolp", "stokes_from_analyzers", "analyzers_from_stokes",
    "split_mosaic", "mosaic_from_analyzers",
]
