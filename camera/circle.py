"""Estimating the fisheye's image circle from S0: a bright disc on a dark border.

Outside the lens's circle the sensor sees nothing but its own dark level.
The dark level and its noise come from the image corners; the edge is
located along rays from a coarse centre and a circle is fitted robustly.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class CircleEstimate:
    """An image circle found in S0, in the pixel coordinates of the S0 array."""

    cx: float
    cy: float
    radius_px: float
    rms_px: float  # RMS distance of the edge points from the fitted circle [px]
    n_points: int  # edge points used
    dark_level: float  # S0 of the dark border
    threshold: float  # S0 level taken as the circle's edge

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _corner_stats(img: np.ndarray, frac: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = img.shape
    ch, cw = max(2, int(h * frac)), max(2, int(w * frac))
    corners = [img[:ch, :cw], img[:ch, -cw:], img[-ch:, :cw], img[-ch:, -cw:]]
    med = np.array([np.median(c) for c in corners])
    mad = np.array([np.median(np.abs(c - m)) for c, m in zip(corners, med)])
    return med, 1.4826 * mad


def _fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Algebraic least-squares circle (Kåsa 1976): x² + y² = 2a·x + 2b·y + c."""
    A = np.stack([2 * x, 2 * y, np.ones_like(x)], axis=1)
    rhs = x * x + y * y
    (a, b, c), *_ = np.linalg.lstsq(A, rhs, rcond=None)
    r2 = c + a * a + b * b
    return float(a), float(b), float(np.sqrt(max(r2, 0.0)))


def _edge_points(lit: np.ndarray, img: np.ndarray, thr: float) -> tuple[np.ndarray, np.ndarray]:
    """First and last lit pixel of every row and column, refined to the sub-pixel crossing.

    Runs that start at the image edge are dropped: there the circle is cut
    by the sensor, not seen.
    """
    xs, ys = [], []
    for axis in (1, 0):  # along each row, then along each column
        m = lit if axis == 1 else lit.T
        v = img if axis == 1 else img.T
        n = m.shape[1]
        rows = np.nonzero(m.any(axis=1))[0]
        first = np.argmax(m[rows], axis=1)
        last = n - 1 - np.argmax(m[rows, ::-1], axis=1)
        for j, step in ((first, -1), (last, +1)):
            ok = (j > 0) & (j < n - 1)
            i, j = rows[ok], j[ok]
            a, b = v[i, j + step], v[i, j]  # dark neighbour, lit pixel
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(b == a, 0.5, np.clip((thr - a) / (b - a), 0.0, 1.0))
            pos = (j + step) - t * step
            if axis == 1:
                xs.append(pos)
                ys.append(i.astype(float))
            else:
                xs.append(i.astype(float))
                ys.append(pos)
    return np.concatenate(xs), np.concatenate(ys)


def _bin(img: np.ndarray, k: int) -> np.ndarray:
    if k == 1:
        return img
    h, w = (img.shape[0] // k) * k, (img.shape[1] // k) * k
    return img[:h, :w].reshape(h // k, k, w // k, k).mean(axis=(1, 3))


def _coarse_circle(img: np.ndarray, name: str, corner_fraction: float, min_contrast: float,
                   edge_fraction: float) -> tuple[float, float, float, float, float]:
    med, noise = _corner_stats(img, corner_fraction)
    dark = float(np.min(med))
    sigma = float(max(np.max(noise), 1e-12 * max(1.0, abs(dark))))
    bright = float(np.percentile(img, 99.0))
    if bright - dark < min_contrast * sigma:
        raise ValueError(_NO_CIRCLE.format(name=name, why="the image has no bright disc above its dark level"))
    # All four corners must be dark: a lit corner means no dark border there.
    if np.max(med) - dark > 0.25 * (bright - dark):
        raise ValueError(_NO_CIRCLE.format(name=name, why="the image corners are not dark"))
    thr = dark + max(6.0 * sigma, edge_fraction * (bright - dark))
    x, y = _edge_points(img > thr, img, thr)
    cx, cy, r = _robust_circle(x, y, name)
    return cx, cy, r, dark, thr


def _robust_circle(x: np.ndarray, y: np.ndarray, name: str, floor_px: float = 0.75):
    if x.size < 12:
        raise ValueError(_NO_CIRCLE.format(name=name, why="too few edge points"))
    keep = np.ones(x.size, bool)
    for _ in range(3):
        cx, cy, r = _fit_circle(x[keep], y[keep])
        res = np.hypot(x - cx, y - cy) - r
        mad = np.median(np.abs(res[keep] - np.median(res[keep])))
        keep = np.abs(res) <= max(3.0 * 1.4826 * mad, floor_px)
        if keep.sum() < 12 or keep.mean() < 0.5:
            raise ValueError(_NO_CIRCLE.format(name=name, why="the lit region's edge is not a circle"))
    cx, cy, r = _fit_circle(x[keep], y[keep])
    rms = float(np.sqrt(np.mean((np.hypot(x[keep] - cx, y[keep] - cy) - r) ** 2)))
    if rms > max(2.0 * floor_px, 0.02 * r):
        raise ValueError(_NO_CIRCLE.format(name=name, why=f"the lit region's edge is not a circle "
                                                          f"(rms {rms:.1f} px)"))
    return cx, cy, r


def _refine_circle(img: np.ndarray, cx: float, cy: float, r: float, half_width: float,
                   n_angles: int = 360):
    """Edge points at the steepest outward drop of S0 along radial profiles.

    The steepest point of a blurred step is its 50 % point, whatever the
    brightness on either side: unlike a fixed threshold it does not move with
    the sky's brightness or the lens's edge blur.
    """
    from scipy.ndimage import map_coordinates

    h, w = img.shape
    ang = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    step = 0.25
    s = np.arange(-half_width, half_width + step / 2, step)
    rad = r + s[None, :]
    xs = cx + rad * np.cos(ang)[:, None]
    ys = cy + rad * np.sin(ang)[:, None]
    inside = ((xs >= 0) & (xs <= w - 1) & (ys >= 0) & (ys <= h - 1)).all(axis=1)
    prof = map_coordinates(img, [ys.ravel(), xs.ravel()], order=1, mode="nearest").reshape(xs.shape)
    drop = -np.gradient(prof, step, axis=1)  # > 0 where S0 falls going outward
    k = max(1, int(round(0.5 / step)))
    c = np.cumsum(np.pad(drop, ((0, 0), (k + 1, k))), axis=1)
    drop = (c[:, 2 * k + 1:] - c[:, :-(2 * k + 1)]) / (2 * k + 1)  # running mean over 2k + 1 samples
    j = np.argmax(drop, axis=1)
    peak = drop[np.arange(n_angles), j]
    # Centroid of the peak region gives a sub-sample edge position.
    win = int(round(1.5 / step))
    idx = np.clip(j[:, None] + np.arange(-win, win + 1)[None, :], 0, s.size - 1)
    d = np.take_along_axis(drop, idx, axis=1)
    wts = np.clip(d - 0.5 * peak[:, None], 0.0, None)
    edge = (wts * s[idx]).sum(axis=1) / np.maximum(wts.sum(axis=1), 1e-300)
    q = max(2, s.size // 4)
    inner, outer = prof[:, :q], prof[:, -q:]
    contrast = inner.mean(axis=1) - outer.mean(axis=1)
    # Noise of the dark side, pooled over profiles (robust: median absolute deviation).
    noise = 1.4826 * np.median(np.abs(outer - np.median(outer, axis=1, keepdims=True))) / np.sqrt(q)
    floor = max(8.0 * noise, 0.02 * float(np.median(np.abs(inner[inside]))) if inside.any() else 0.0)
    ok = inside & (peak > 0) & (j > win) & (j < s.size - 1 - win) & (contrast > floor)
    seen = ok.sum() / max(1, inside.sum())
    rr = r + edge
    return (cx + rr * np.cos(ang))[ok], (cy + rr * np.sin(ang))[ok], float(seen)


_NO_CIRCLE = ("{name}: no visible fisheye image circle ({why}); "
              "give a calibration file (--calibration) with cx, cy, radius_px")


def estimate_circle(s0: np.ndarray, *, name: str = "image", guess: tuple[float, float, float] | None = None,
                    corner_fraction: float = 0.04, min_contrast: float = 10.0,
                    edge_fraction: float = 0.02) -> CircleEstimate:
    """Estimate the fisheye's image circle from S0 (a bright disc on a dark border).

    Steps: (1) on a copy binned to ≤ 320 px, the dark level and its noise
    come from the four corners (outside the circle of a 185° fisheye on a
    5:4 sensor); pixels brighter than
    ``dark + max(6·noise, edge_fraction·(bright − dark))`` are lit; the first
    and last lit pixel of each row and column give edge points; a
    least-squares circle through them (Kåsa 1976), refit after dropping
    points more than 3 median absolute deviations off, is the coarse circle.
    (2) At full resolution, along 360 radial profiles around it, the edge is
    where S0 drops most steeply; the circle is refit to those points twice.
    A profile counts only where the drop exceeds 8 times the dark side's
    noise and 2 % of the bright side; fewer than 30 % such profiles means no
    visible circle.

    Parameters
    ----------
    s0 : array [H, W]
        Total intensity (any units; any positive multiple of S0 works).
    name : str
        Used in error messages (the file the image came from).
    guess : (cx, cy, radius), optional
        A circle known to within ~2 % of its radius (e.g. from another frame
        of the same camera): step (1) is skipped.
    corner_fraction : float
        Size of the corner patches as a fraction of each side [unitless].
    min_contrast : float
        Least (bright − dark) / dark-noise for a visible circle [unitless].
    edge_fraction : float
        Coarse edge threshold as a fraction of the bright level above dark [unitless].

    Returns
    -------
    CircleEstimate
        In the pixel coordinates of ``s0`` (x = column, y = row; (0, 0) the
        centre of the top-left pixel) [px].

    Raises
    ------
    ValueError
        No dark border, no contrast, or no circular edge: the message names
        ``name`` and says to give a calibration file.

    Notes
    -----
    Inside the lens circle but outside Snell's window the camera sees the
    water below the horizon, which is dim; this method takes the *lens*
    circle as long as that region stays above the dark level by more than the
    threshold. In very clear, deep water it may not: then the estimate finds
    Snell's window (radius ≈ 0.53 of the lens circle for 185°) and a
    calibration file measured once (e.g. from a frame taken in air) is
    needed.

    References
    ----------
    Kåsa, I. (1976). A circle fitting procedure and its error analysis.
    *IEEE Trans. Instrum. Meas.* IM-25(1), 8–14. doi:10.1109/TIM.1976.6312298
    """
    img = np.asarray(s0, dtype=np.float64)
    if img.ndim != 2 or min(img.shape) < 16:
        raise ValueError(f"{name}: need an S0 image of at least 16x16 pixels to find the image circle "
                         f"(got shape {img.shape})")
    if not np.all(np.isfinite(img)):
        raise ValueError(f"{name}: S0 holds NaN or infinity; cannot find the image circle")
    if guess is None:
        k = max(1, int(np.ceil(max(img.shape) / 320)))
        small = _bin(img, k)
        cx, cy, r, dark, thr = _coarse_circle(small, name, corner_fraction, min_contrast, edge_fraction)
        # Binned pixel j covers full pixels k·j … k·j + k − 1 (centre k·j + (k − 1)/2).
        cx, cy, r = k * cx + (k - 1) / 2, k * cy + (k - 1) / 2, k * r
        half_width = 2.0 * k + 3.0
    else:
        cx, cy, r = (float(v) for v in guess)
        dark = thr = float("nan")
        half_width = max(4.0, 0.045 * r)  # covers 2 % of r off in the centre plus 2 % in the radius
    for _ in range(3 if guess is not None else 2):
        x, y, seen = _refine_circle(img, cx, cy, r, half_width)
        if seen < 0.3:
            raise ValueError(_NO_CIRCLE.format(name=name, why=f"a dark-border edge shows on only {100 * seen:.0f} % "
                                                              "of the circle"))
        cx, cy, r = _robust_circle(x, y, name, floor_px=0.5)
        half_width = max(3.0, half_width / 2)
    res = np.hypot(x - cx, y - cy) - r
    keep = np.abs(res) <= max(3.0 * 1.4826 * np.median(np.abs(res - np.median(res))), 0.5)
    rms = float(np.sqrt(np.mean(res[keep] ** 2)))
    h, w = img.shape
    if r < 0.05 * min(h, w) or not (0 <= cx < w and 0 <= cy < h):
        raise ValueError(_NO_CIRCLE.format(name=name, why=f"implausible circle (centre {cx:.0f},{cy:.0f}, "
                                                          f"radius {r:.0f} px)"))
    return CircleEstimate(cx=cx, cy=cy, radius_px=r, rms_px=rms, n_points=int(keep.sum()),
                          dark_level=dark, threshold=thr)
