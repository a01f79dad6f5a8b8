"""The opt-in calibration fitted on Mitsuba renders: the mismatch correction and its training renders.

:func:`fit_mitsuba_correction` renders *training* frames with the
renderer's defaults (multiple scattering on, Rayleigh sky seen through
Snell's window, 64 spp) on a grid of sun elevations (denser at low sun,
where the analytic model is worst) with random camera headings and sun
azimuths, for each water type; fits each with the analytic frame fit
(:func:`inversion.frame_fit.fit_frames`); and fits the monotone mismatch
correction of :mod:`inversion.mismatch` on the (true, fitted) pairs
(``polargeo correction fit``). The shipped correction
(``scenes.SHIPPED_CORRECTION``) was made this way.

Why the training frames are independent of every test sequence
----------------------------------------------------------------
The training frames are rendered at *sun geometries*, not at sites: the
sun elevation is a fixed grid, the sun azimuth and camera heading are drawn
from ``numpy.random.default_rng(TRAIN_SEED)``, and the sampler seeds start
at :data:`TRAIN_SEED_OFFSET`. No training frame is a frame, a re-render or
a function of any test sequence; no site's latitude, longitude, day or
times enter the training. What a training frame shares with a test
sequence is at most its *water type* (the optical properties in
``scenes/waters/``), which is why the evaluation labels a correction chosen
by the test water an oracle (docs/evaluation.md).

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from
   Time-Lapse Polarization Imagery".
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from inversion import fold_elevation, on_branch
from polargeo.correction_io import save_correction
from polargeo.report import finite_or_none, package_versions

#: Sun elevations of the training grid [°]: every 2° to 20° (the low sun,
#: where the bias is large and changes fast), then every 5° to 85°.
DEFAULT_ELEVATIONS = tuple(float(e) for e in [3, 5, 7, 9, 11, 13, 15, 17, 20, 25, 30, 35, 40, 45, 50,
                                               55, 60, 65, 70, 75, 80, 85])
#: Random geometry draws per training elevation (independent heading, azimuth, seed).
DEFAULT_REPEATS = 2
TRAIN_SEED = 20251213
#: Sampler seeds of training frames start here (site sequences use 0..n_frames−1).
TRAIN_SEED_OFFSET = 1_000_000

Progress = Callable[[str, int, int], None]


def training_geometry(waters: Sequence[str], elevations: Sequence[float], repeats: int, seed: int = TRAIN_SEED):
    """The training frames: a list of dicts (water, elevation, azimuth, heading, seed, name).

    Azimuth and heading are uniform on [0°, 360°) from ``default_rng(seed)``;
    every frame has its own sampler seed, ≥ :data:`TRAIN_SEED_OFFSET`.
    """
    rng = np.random.default_rng(int(seed))
    out = []
    k = 0
    for w in waters:
        for e in elevations:
            for r in range(int(repeats)):
                az, hd = rng.uniform(0.0, 360.0, 2)
                out.append({"water": str(w), "elevation_deg": float(e), "azimuth_deg": float(az),
                            "heading_deg": float(hd), "seed": TRAIN_SEED_OFFSET + k,
                            "name": f"{w}/e{float(e):05.1f}_r{r}.exr"})
                k += 1
    return out


def render_training_frames(folder, geometry, *, size: int = 64, spp: int = 64,
                           progress: Progress | None = None, **render_options) -> list[Path]:
    """Render (or reuse) each training frame into ``folder/<water>/…exr``; resumable.

    A frame already on disk and readable is kept (every write is atomic).
    ``render_options`` go to :func:`render.render_frame.render_frame`
    (defaults: multiple scattering, Rayleigh sky).
    """
    from formats import read_frame, write_frame
    from render.render_frame import render_frame

    folder = Path(folder)
    paths = []
    for i, g in enumerate(geometry):
        path = folder / g["name"]
        path.parent.mkdir(parents=True, exist_ok=True)
        ok = False
        if path.is_file():
            try:
                f = read_frame(path)
                ok = f.shape == (int(size), int(size)) and int(f.attrs.get("spp", -1)) == int(spp)
            except (OSError, ValueError):
                ok = False
        if not ok:
            stokes, attrs = render_frame(g["elevation_deg"], g["azimuth_deg"], heading_deg=g["heading_deg"],
                                         water=g["water"], size=int(size), spp=int(spp), seed=g["seed"],
                                         **render_options)
            write_frame(path, stokes, attrs)
        paths.append(path)
        if progress is not None:
            progress("render", i, len(geometry))
    return paths


def fit_training_frames(paths) -> dict[str, np.ndarray]:
    """Analytic frame fit of rendered frames: true/fitted elevation, water, used, sigma, DoLP contrast ([N]).

    The same fit as ``polargeo fit --train-correction``
    (:func:`polargeo.correction_training.training_pairs`).
    """
    from polargeo.correction_training import training_pairs

    return training_pairs(paths)


def fit_mitsuba_correction(out_path=None, waters: Sequence[str] | None = None, *, work_dir,
                           sites_excluded: Sequence[str] = (), waters_excluded: Sequence[str] = (),
                           elevations: Sequence[float] = DEFAULT_ELEVATIONS, repeats: int = DEFAULT_REPEATS,
                           seed: int = TRAIN_SEED, size: int = 64, spp: int = 64, degree: int = 4,
                           drop_fold: bool = True, progress: Progress | None = None, **render_options):
    """Fit the mismatch correction on Mitsuba renders of the training waters.

    Parameters
    ----------
    out_path : path, optional
        Write the correction JSON here (atomically).
    waters : sequence of str, optional
        Water types to render (default: all of ``scenes/waters``).
    work_dir : path
        Folder for the (cached, resumable) training renders.
    sites_excluded : sequence of str
        Sites whose water types are excluded from the fit (leave-one-site-out
        at the level of water type); recorded in the provenance.
    waters_excluded : sequence of str
        Water types excluded from the fit (rendered anyway, so one render set
        serves every held-out site).
    elevations : sequence of float
        True sun elevations of the grid [°], in (0, 90].
    repeats : int
        Random (heading, azimuth, seed) draws per elevation and water.
    seed : int
        Seed of the geometry draws.
    size, spp : int
        Render size [px] and samples per pixel.
    degree : int
        Bernstein degree of the curve.
    drop_fold : bool
        Fit only pairs on the monotone branch (true elevation at or above
        each water's :func:`fold_elevation`); the curve's scatter term then
        comes from those pairs only.
    render_options
        Passed to :func:`render.render_frame.render_frame` (default: its
        defaults, i.e. multiple scattering and the Rayleigh sky).

    Returns
    -------
    correction : inversion.mismatch.MismatchCorrection
    pairs : dict of arrays (true, fitted, water, used, sigma)
    """
    from inversion.mismatch import fit_mismatch_correction
    from render.render_frame import DEFAULT_MAX_DEPTH, DEFAULT_SKY_RATIO
    from scenes import list_waters, load_site

    waters = list(waters) if waters else list_waters()
    excluded = sorted({load_site(s).water for s in sites_excluded} | {str(w) for w in waters_excluded})
    geometry = training_geometry(waters, elevations, repeats, seed)
    n_cached = sum((Path(work_dir) / g["name"]).is_file() for g in geometry)
    t0 = time.perf_counter()
    paths = render_training_frames(work_dir, geometry, size=size, spp=spp, progress=progress, **render_options)
    t1 = time.perf_counter()
    pairs = fit_training_frames(paths)
    t2 = time.perf_counter()
    fold = fold_elevation(pairs["true"], pairs["fitted"], pairs["water"])
    u = on_branch(pairs, fold) if drop_fold else pairs["used"]
    settings = {"max_depth": DEFAULT_MAX_DEPTH, "sky": "rayleigh", "sky_ratio": DEFAULT_SKY_RATIO,
                "depth_m": 1.0, "fov_deg": 185.0, "ms_filter_px": "size/32", **render_options}
    prov = {"source": "polargeo.calibration_fit.fit_mitsuba_correction",
            "renderer": {"size": int(size), "spp": int(spp), **settings},
            "elevations_deg": [float(e) for e in elevations], "repeats": int(repeats),
            "geometry_seed": int(seed), "sampler_seeds": [geometry[0]["seed"], geometry[-1]["seed"]],
            "azimuth_heading": "uniform [0, 360) per frame from numpy default_rng(geometry_seed)",
            "sites_excluded": sorted(sites_excluded), "waters_rendered": waters,
            "independence": "training frames are sun-geometry renders (no site, day or time), sampler "
                            f"seeds >= {TRAIN_SEED_OFFSET}, random headings; site sequences use seeds 0..n-1, "
                            "heading 0",
            "n_frames": int(len(paths)), "n_no_signal": int((~pairs["used"]).sum()),
            "fold_deg": fold if drop_fold else None, "n_below_fold": int((pairs["used"] & ~u).sum()),
            "wall_s": {"render": round(t1 - t0, 1), "fit": round(t2 - t1, 1)}, "n_cached_frames": int(n_cached),
            "versions": package_versions(),
            "pairs": {"true_deg": [round(float(v), 3) for v in pairs["true"]],
                      "fitted_deg": [finite_or_none(v, 3) for v in pairs["fitted"]],
                      "water": [str(w) for w in pairs["water"]],
                      "contrast": [finite_or_none(v, 4) for v in pairs["contrast"]]}}
    corr = fit_mismatch_correction(pairs["true"][u], pairs["fitted"][u], pairs["water"][u], degree=degree,
                                   exclude=excluded, contrast=pairs["contrast"][u], provenance=prov)
    if out_path is not None:
        Path(out_path).parent.mkdir(parents=True, exist_ok=True)
        save_correction(corr, out_path)
    return corr, pairs


def refit_from_provenance(data: dict, degree: int = 4):
    """Re-fit a correction from the training pairs stored in its own provenance (no render).

    The pairs (true, fitted, water, DoLP contrast; fitted rounded to 1e-3°)
    and the fold of each water are part of every file :func:`fit_mitsuba_correction`
    writes, so the fit can be repeated — e.g. to store the per-water median
    contrast that ``--water auto`` needs in a file made before it was kept.
    Only pairs on the monotone branch (true elevation ≥ the stored fold) with
    a finite fit enter, as in the original fit.
    """
    from inversion.mismatch import fit_mismatch_correction

    prov = data["provenance"]
    p = prov["pairs"]
    fitted = np.array([np.nan if v is None else float(v) for v in p["fitted_deg"]])
    contrast = np.array([np.nan if v is None else float(v) for v in p["contrast"]])
    pairs = {"true": np.asarray(p["true_deg"], float), "fitted": fitted, "water": np.asarray(p["water"]),
             "used": np.isfinite(fitted)}
    u = on_branch(pairs, prov["fold_deg"]) if prov.get("fold_deg") else pairs["used"]
    keep = {k: v for k, v in prov.items() if k not in ("waters", "excluded", "n_pairs", "rms_before_deg",
                                                       "rms_after_deg", "median_contrast", "created_utc", "method")}
    return fit_mismatch_correction(pairs["true"][u], fitted[u], pairs["water"][u], degree=degree,
                                   exclude=prov.get("excluded", ()), contrast=contrast[u], provenance=keep)


__all__ = ["DEFAULT_ELEVATIONS", "DEFAULT_REPEATS", "TRAIN_SEED", "TRAIN_SEED_OFFSET", "fit_mitsuba_correction",
           "fit_training_frames", "refit_from_provenance", "render_training_frames", "training_geometry"]
