"""Mitsuba references validate the splice synthesizer.

For target (sun elevation, heading, world) triples the reference is a
Mitsuba render in that world; the spliced frame is what the synthesizer
puts there: a uniform pick among the library frames nearest in elevation
(any site, any world), rotated in-plane to the target's sun-relative
heading. Their AoP RMS difference is compared with

* the same world rendered ±2° and ±5° away in elevation (how far the
  pattern moves with elevation: the scale a spliced frame must stay under);
* the rotation error alone: a reference rotated by Δ against the same world
  rendered at heading + Δ;
* the noise floor: the reference against a re-render with another seed.

Every comparison frame is an independent render (its own seed), so each
carries one noise floor; the excess over it is reported in quadrature.

It also measures |chosen elevation − target| over planned sequences for
the library and for random subsets of it (how the error shrinks with
library density).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Callable

import numpy as np

from formats import write_json
from formats.library import Library
from synth import FramePool, SynthConfig, plan_block, rotate_aop3

__all__ = ["aop_rms_deg", "validate_synth"]


def aop_rms_deg(a: np.ndarray, b: np.ndarray) -> float:
    """RMS AoP difference [°] of two aop3 frames over the pixels defined in both (θ mod 180°)."""
    m = (np.hypot(a[0], a[1]) > 0.5) & (np.hypot(b[0], b[1]) > 0.5)
    d = 0.5 * np.angle(np.exp(1j * (np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0]))))
    return float(np.degrees(np.sqrt(np.mean(d[m] ** 2)))) if m.any() else float("nan")


def _pattern(a: np.ndarray, sigma_px: float):
    """The linear-polarization field DoLP·(cos 2θ, sin 2θ), Gaussian-smoothed over the defined pixels."""
    from scipy.ndimage import gaussian_filter

    m = (np.hypot(a[0], a[1]) > 0.5).astype(np.float64)
    den = gaussian_filter(m, sigma_px, mode="constant")
    q = [np.where(m > 0, gaussian_filter(a[2] * a[k] * m, sigma_px, mode="constant") / np.maximum(den, 1e-12), 0.0)
         for k in (0, 1)]
    return q[0], q[1], m > 0


def pattern_rms_deg(a: np.ndarray, b: np.ndarray, sigma_px: float = 2.0) -> float:
    """DoLP-weighted RMS AoP difference [°] of the smoothed polarization patterns.

    Per-pixel render and sensor noise is removed by smoothing the field
    DoLP·(cos 2θ, sin 2θ) (Gaussian, ``sigma_px``); pixels weigh by the
    smaller of the two DoLPs, so nearly unpolarized pixels (AoP undefined)
    do not dominate. This is the pattern the elevation is read from.
    """
    qa1, qa2, ma = _pattern(a, sigma_px)
    qb1, qb2, mb = _pattern(b, sigma_px)
    w = np.minimum(np.hypot(qa1, qa2), np.hypot(qb1, qb2)) * (ma & mb)
    d = 0.5 * np.angle(np.exp(1j * (np.arctan2(qa2, qa1) - np.arctan2(qb2, qb1))))
    return float(np.degrees(np.sqrt(np.sum(w * d ** 2) / np.sum(w)))) if w.sum() > 0 else float("nan")


def _build_config(lib: Library):
    from render.library_build import BuildConfig

    raw = lib.attrs.get("build_config")
    return BuildConfig(**json.loads(raw)) if raw else BuildConfig(size=lib.height)


def _gap_study(pool: FramePool, rng, fractions=(1.0, 0.5, 0.25, 0.125, 0.0625), blocks: int = 2) -> list[dict]:
    cfg = SynthConfig(max_gap_deg=90.0, min_present=1, rotate=False)
    out = []
    for frac in fractions:
        sub = pool if frac == 1.0 else pool.subset(frac, rng)
        gaps = []
        for _ in range(blocks):
            plan = plan_block(sub, cfg, rng, 4)
            el = plan.elevation_deg
            chosen = sub.elevation_deg[np.where(plan.frame >= 0, plan.frame, 0)]
            ok = (el > 0) & (plan.frame >= 0)
            gaps.append(np.abs(chosen - el)[ok])
        g = np.concatenate(gaps)
        lo, hi = sub.elevation_range
        out.append({"fraction": frac, "n_frames": int(len(sub.allowed)),
                    "frames_per_degree": float(len(sub.allowed) / max(hi - lo, 1e-9)),
                    "median_deg": float(np.median(g)), "mean_deg": float(np.mean(g)),
                    "p90_deg": float(np.percentile(g, 90)), "p99_deg": float(np.percentile(g, 99)),
                    "frac_over_1deg": float(np.mean(g > 1.0)), "n_samples": int(len(g)),
                    "_gaps": g})
    return out


def validate_synth(library: str | Path, out_dir: str | Path, figure: str | Path | None = None,
                   n_triples: int = 24, seed: int = 0, command: str = "",
                   progress: Callable[[int, int], None] | None = None) -> dict:
    """Run the validation; writes ``out_dir/report.json`` (and ``figure``); returns the report."""
    from render.library_build import render_world_frame
    from scenes import list_sites
    from scenes.worlds import load_prior

    lib = Library(library)
    cfg = _build_config(lib)
    pool = FramePool([lib])
    rng = np.random.default_rng(seed)
    lo, hi = pool.elevation_range
    sites = list_sites()
    rows, examples = [], []
    for i in range(int(n_triples)):
        el = float(rng.uniform(max(lo, 6.0), min(hi, 75.0)))
        heading, az = float(rng.uniform(0, 360)), float(rng.uniform(0, 360))
        site = sites[int(rng.integers(len(sites)))]
        world = load_prior(site).sample(rng)
        s0 = int(rng.integers(1, 2 ** 30))

        def render(e, h, s):
            return render_world_frame(world, cfg, s, heading_deg=h, sun_elevation_deg=e, sun_azimuth_deg=az)[0]

        ref = render(el, heading, s0)
        idx, _ = pool.nearest(np.array([el]), rng, 5)
        j = int(idx[0])
        src = lib.read_frames([pool.local[j]])[0]
        m = lib.meta
        rel_lib = float(m["sun_azimuth_deg"][pool.local[j]] - m["heading_deg"][pool.local[j]])
        delta = rel_lib - (az - heading)            # heading change that brings the frame to the target's
        spliced = rotate_aop3(src, delta)
        row = {"elevation_deg": el, "heading_deg": heading, "sun_azimuth_deg": az, "world_site": site,
               "world": world.to_dict(), "chosen_elevation_deg": float(pool.elevation_deg[j]),
               "chosen_site": pool.sites[int(pool.site_index[j])], "rotation_deg": float(delta % 360.0),
               "spliced_rms_deg": aop_rms_deg(spliced, ref), "spliced_pattern_deg": pattern_rms_deg(spliced, ref)}
        # Every comparison is against an independent render (its own seed), so each carries the
        # same noise floor as the spliced frame does.
        for k, d in enumerate((-5.0, -2.0, 2.0, 5.0)):
            if 0.5 < el + d <= 90.0:
                other = render(el + d, heading, s0 + 1 + k)
                row[f"elev{d:+.0f}_rms_deg"] = aop_rms_deg(other, ref)
                row[f"elev{d:+.0f}_pattern_deg"] = pattern_rms_deg(other, ref)
        dr = float(rng.uniform(20.0, 340.0))
        turned = render(el, heading + dr, s0 + 5)
        row["rotation_only_rms_deg"] = aop_rms_deg(rotate_aop3(ref, dr), turned)
        row["rotation_only_pattern_deg"] = pattern_rms_deg(rotate_aop3(ref, dr), turned)
        row["rotation_only_deg"] = dr
        again = render(el, heading, s0 + 7919)
        row["noise_floor_rms_deg"] = aop_rms_deg(again, ref)
        row["noise_floor_pattern_deg"] = pattern_rms_deg(again, ref)
        rows.append(row)
        if len(examples) < 4:
            examples.append((ref, spliced, row))
        if progress is not None:
            progress(i + 1, int(n_triples))
    gaps = _gap_study(pool, rng)
    summary = {}
    for metric in ("rms", "pattern"):
        keys = [f"{k}_{metric}_deg" for k in ("spliced", "elev-2", "elev+2", "elev-5", "elev+5", "rotation_only",
                                             "noise_floor")]
        floor = {id(r): r[f"noise_floor_{metric}_deg"] for r in rows}
        for k in keys:
            v = np.array([r[k] for r in rows if k in r and np.isfinite(r[k])])
            if not len(v):
                continue
            summary[k] = {"median": float(np.median(v)), "mean": float(np.mean(v)), "n": int(len(v))}
            if not k.startswith("noise_floor"):
                ex = [np.sqrt(max(r[k] ** 2 - floor[id(r)] ** 2, 0.0)) for r in rows if k in r]
                summary[k]["median_excess_over_noise"] = float(np.median(ex))
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    except OSError:
        commit = ""
    report = {"command": command, "git_commit": commit, "library": str(library), "library_frames": lib.n_frames,
              "render": {k: getattr(cfg, k) for k in ("size", "spp", "max_depth", "sky", "sensor")},
              "n_triples": len(rows), "seed": seed, "summary": summary,
              "elevation_gap": [{k: v for k, v in g.items() if k != "_gaps"} for g in gaps],
              "paper_elevation_gap_deg": 0.01, "triples": rows}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "report.json", report)
    if figure:
        _figure(figure, examples, rows, gaps, summary)
    return report


def _figure(path, examples, rows, gaps, summary) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from formats import atomic_path

    n = len(examples)
    fig = plt.figure(figsize=(13, 2.9 * max(n, 2)))
    gs = fig.add_gridspec(max(n, 2), 4)
    for r, (ref, spl, row) in enumerate(examples):
        th = [np.degrees(0.5 * np.arctan2(x[1], x[0])) for x in (ref, spl)]
        masks = [np.hypot(x[0], x[1]) > 0.5 for x in (ref, spl)]
        diff = np.degrees(0.5 * np.angle(np.exp(1j * np.radians(2 * (th[1] - th[0])))))
        panels = [(np.where(masks[0], th[0], np.nan), "twilight", (-90, 90),
                   f"reference {row['elevation_deg']:.1f}° ({row['world_site']} world)"),
                  (np.where(masks[1], th[1], np.nan), "twilight", (-90, 90),
                   f"spliced: {row['chosen_site']} at {row['chosen_elevation_deg']:.1f}°"),
                  (np.where(masks[0] & masks[1], diff, np.nan), "RdBu_r", (-20, 20),
                   f"difference, RMS {row['spliced_rms_deg']:.1f}°")]
        for c, (img, cmap, lim, title) in enumerate(panels):
            ax = fig.add_subplot(gs[r, c])
            im = ax.imshow(img, cmap=cmap, vmin=lim[0], vmax=lim[1])
            ax.set_title(title, fontsize=8)
            ax.axis("off")
            fig.colorbar(im, ax=ax, fraction=0.046, label="AoP [°]" if c < 2 else "ΔAoP [°]")
    ax = fig.add_subplot(gs[0, 3])
    labels = ["spliced", "±2°", "±5°", "rotation", "noise"]
    data = [[r["spliced_pattern_deg"] for r in rows],
            [r[k] for r in rows for k in ("elev-2_pattern_deg", "elev+2_pattern_deg") if k in r],
            [r[k] for r in rows for k in ("elev-5_pattern_deg", "elev+5_pattern_deg") if k in r],
            [r["rotation_only_pattern_deg"] for r in rows], [r["noise_floor_pattern_deg"] for r in rows]]
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, 6), labels, fontsize=8)
    ax.set_ylabel("pattern AoP RMS vs reference [°]")
    ax.set_title(f"{len(rows)} triples (smoothed 2 px, DoLP-weighted)", fontsize=8)
    ax = fig.add_subplot(gs[1, 3])
    for g in gaps:
        x = np.sort(g["_gaps"])
        ax.plot(np.maximum(x, 1e-4), np.linspace(0, 1, len(x)), label=f"{g['frames_per_degree']:.1f} frames/°")
    ax.axvline(0.01, color="k", ls=":", lw=1)
    ax.text(0.011, 0.05, "paper 0.01°", fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("|chosen − target elevation| [°]")
    ax.set_ylabel("fraction of samples")
    ax.legend(fontsize=7)
    fig.suptitle("Splice synthesizer vs Mitsuba references (AoP maps; the sun's relative heading matched)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
