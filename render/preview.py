"""PNG previews of Stokes frames: AoP (cyclic colormap) and DoLP, side by side.

AoP is shown on matplotlib's ``twilight`` map over (−90°, 90°]: cyclic, so
−90° and +90° (the same orientation) get the same colour. DoLP is shown on
``viridis`` over [0, 1] (or [0, max] with ``dolp_max``). Pixels outside the
image circle are drawn in grey. Images keep the frame's orientation: row 0 at
the top, AoP measured from image +x toward +y (docs/design.md).

``polargeo preview --water-types docs/water_types.png`` renders the README
figure comparing the water types.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def aop_dolp(stokes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """AoP [°], DoLP and the lit-pixel mask of a Stokes frame [H, W, 3|4]."""
    from physics.stokes import aop_deg, dolp

    s = np.asarray(stokes, dtype=np.float64)
    if s.ndim != 3 or s.shape[-1] not in (3, 4):
        raise ValueError(f"expected a Stokes frame [H, W, 3 or 4], got shape {s.shape}")
    lit = s[..., 0] > 0
    return np.asarray(aop_deg(s)), np.asarray(dolp(s)), lit


def _figure(panels, titles, suptitle=None, dolp_max=1.0, rows=1):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = len(panels) // rows
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.5 * rows + 0.4), squeeze=False,
                             constrained_layout=True)
    for ax, (kind, img, lit), title in zip(axes.ravel(), panels, titles):
        data = np.ma.masked_where(~lit, img)
        if kind == "aop":
            cmap = matplotlib.colormaps["twilight"].with_extremes(bad="0.5")
            im = ax.imshow(data, cmap=cmap, vmin=-90.0, vmax=90.0, interpolation="nearest")
            label = "AoP [°]"
        else:
            cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.5")
            im = ax.imshow(data, cmap=cmap, vmin=0.0, vmax=dolp_max, interpolation="nearest")
            label = "DoLP"
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, shrink=0.8, label=label)
    if suptitle:
        fig.suptitle(suptitle, fontsize=9)
    return fig


def _save(fig, path: str | os.PathLike) -> Path:
    from formats import atomic_path

    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def save_preview(path: str | os.PathLike, stokes: np.ndarray, title: str | None = None,
                 dolp_max: float = 1.0) -> Path:
    """Write a PNG with the frame's AoP and DoLP side by side (atomically)."""
    aop, dol, lit = aop_dolp(stokes)
    fig = _figure([("aop", aop, lit), ("dolp", dol, lit)], ["AoP", "DoLP"], suptitle=title,
                  dolp_max=dolp_max)
    return _save(fig, path)


def water_types_figure(path: str | os.PathLike, elevation_deg: float = 45.0, azimuth_deg: float = 30.0,
                       size: int = 96, spp: int = 256, sky: str = "rayleigh", seed: int = 0) -> Path:
    """The README figure: AoP (top) and DoLP (bottom) of the single-scattering model and each water type.

    The water-type columns are full renders (multiple scattering, ``sky``);
    the first column is physics/'s analytic single-scattering model for clear
    water at the same sun.
    """
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes
    from render.render_frame import render_frame
    from scenes import list_waters, load_water

    names = [n for n in ("clear", "coastal", "turbid") if n in list_waters()]
    w = load_water("clear")
    model = np.asarray(single_scattering_stokes(
        elevation_deg, azimuth_deg, FisheyeCamera.square(size), n_water=w.n_water,
        particle_fraction=w.particle_fraction, particle_g=w.g, particle_p_max=w.p_max,
        depolarization=w.depolarization, sigma_t_per_m=w.sigma_t_per_m, albedo=w.albedo))
    columns = [("single scattering (model)", model)]
    for n in names:
        s, _ = render_frame(elevation_deg, azimuth_deg, water=n, size=size, spp=spp, sky=sky, seed=seed)
        columns.append((f"{n} (V = {load_water(n).visibility_m:g} m)", s))
    top, bottom, titles_top, titles_bottom = [], [], [], []
    for title, s in columns:
        aop, dol, lit = aop_dolp(s)
        top.append(("aop", aop, lit))
        bottom.append(("dolp", dol, lit))
        titles_top.append(title)
        titles_bottom.append(f"DoLP mean {dol[lit].mean():.2f}")
    fig = _figure(top + bottom, titles_top + titles_bottom, rows=2,
                  suptitle=(f"sun elevation {elevation_deg:g}°, azimuth {azimuth_deg:g}° (heading 0: image up = "
                            f"North); camera 1 m deep; renders: multiple scattering, sky={sky}, {spp} spp"))
    return _save(fig, path)
