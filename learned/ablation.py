"""The ablation table (paper Fig. 8): one model per switch, trained alike, scored on a held-out site.

Variants (each a change to one baseline; the switches are
:class:`learned.model.PolarTransformerConfig` fields and one training
option):

==========================  ================================================
``full``                    the baseline
``no_day_of_year``          no e(d) token (``use_day_of_year=False``)
``relative_attention``      relative instead of absolute point attention
``no_trajectory_dropout``   training without trajectory dropout
``mlp_point_head``          an MLP instead of the point transformer
``no_encoder``              no ViT encoder (``use_encoder=False``)
``samples_128``             128 samples per sequence instead of 64
==========================  ================================================

Every variant is trained by :func:`learned.train.run_training` on the
site libraries with the test site excluded (same seed, steps, batch and
schedule), then scored by :func:`learned.evaluate.evaluate_sites` on
sequences spliced only from the test site's frames (frames no variant
saw): curve RMSE, the head's and the curve → solver's great-circle error.
Each run folder resumes, so a killed table continues where it stopped.
The default size (:data:`TINY_MODEL`, :data:`TINY_TRAINING`) runs in
minutes per variant on a CPU and shows that the plumbing works, not the
paper's differences; scale with ``model`` / ``steps``.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery", Fig. 8 (ablations).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Sequence

#: Variant → (model config changes, training option changes).
ABLATIONS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "full": ({}, {}),
    "no_day_of_year": ({"use_day_of_year": False}, {}),
    "relative_attention": ({"point_attention": "relative"}, {}),
    "no_trajectory_dropout": ({}, {"trajectory_dropout": 0.0}),
    "mlp_point_head": ({"point_head": "mlp"}, {}),
    "no_encoder": ({"use_encoder": False}, {}),
    "samples_128": ({"seq_len": 128}, {}),
}
TINY_MODEL = {"image_size": 32, "cnn_channels": (8, 16, 32), "feature_dim": 32, "d_model": 32, "n_layers": 1,
              "n_heads": 2, "curve_hidden": 32, "point_dim": 32, "point_layers": 1, "point_heads": 2}
TINY_TRAINING = {"steps": 60, "batch_size": 4, "lr": 1e-3, "warmup_steps": 10, "val_every": 60, "val_sequences": 8,
                 "ckpt_every": 20, "log_every": 10, "seed": 0}


def run_ablation(out: str | Path, libraries: Sequence[str | Path], *, test_site: str = "florida_keys",
                 variants: Sequence[str] | None = None, model: dict[str, Any] | None = None,
                 steps: int | None = None, n_test: int = 8, seed: int = 54_321, command: str | None = None,
                 progress: bool = False) -> dict[str, Any]:
    """Train and score every variant; write ``OUT/report.json`` and ``OUT/report.md``; return the report."""
    from formats import InputError, write_json, write_text
    from learned.evaluate import evaluate_sites
    from learned.infer import load_model
    from learned.train import run_training

    names = list(variants or ABLATIONS)
    unknown = [v for v in names if v not in ABLATIONS]
    if unknown:
        raise InputError("--variants", f"unknown ablation {unknown[0]!r}", f"one of {', '.join(ABLATIONS)}")
    out = Path(out)
    base = {**TINY_MODEL, **(model or {})}
    rows = []
    for name in names:
        mc, tc = ABLATIONS[name]
        opts = {**TINY_TRAINING, **tc, **({"steps": int(steps)} if steps is not None else {})}
        run = out / name
        t0 = time.perf_counter()
        summary = run_training(str(run), model_overrides={**base, **mc}, train_options=opts, progress=progress,
                               data={"source": "synth", "libraries": [str(p) for p in libraries],
                                     "exclude_sites": [test_site], "val_sites": []},
                               command=command or f"learned.ablation ({name})")
        m, _ = load_model(run / "final")
        res = evaluate_sites(m, libraries, [test_site], n=n_test, seed=seed)
        rows.append({"variant": name, "model_changes": mc, "training_changes": tc, "steps": summary["steps"],
                     "n_parameters": summary["n_parameters"], "train_wall_s": summary["wall_s"],
                     "val_rmse_deg": summary.get("val_rmse_deg"), "val_median_km": summary.get("val_median_km"),
                     **{k: res[k] for k in ("median_curve_rmse_deg", "median_head_km", "median_solver_km")},
                     "n_test": res["n"], "wall_s": time.perf_counter() - t0})
    report = {"schema": "polargeo.ablation/1", "command": command, "test_site": test_site, "seed": seed,
              "model": {k: list(v) if isinstance(v, tuple) else v for k, v in base.items()},
              "training": {**TINY_TRAINING, **({"steps": int(steps)} if steps is not None else {})},
              "libraries": [str(p) for p in libraries], "rows": rows}
    write_json(out / "report.json", report)
    write_text(out / "report.md", ablation_markdown(report))
    return report


def ablation_markdown(report: dict[str, Any]) -> str:
    """The table of a report (one line per variant)."""
    f = lambda x, d=1: "–" if x is None else f"{x:.{d}f}"  # noqa: E731
    lines = [f"# Ablations (test site {report['test_site']}, synthesized from its frames only)", "",
             f"Command: `{report['command']}`", "",
             "| variant | steps | parameters | val curve RMSE [°] | test curve RMSE [°] | head median [km] "
             "| curve → solver median [km] |", "|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        lines.append(f"| {r['variant']} | {r['steps']} | {r['n_parameters']} | {f(r['val_rmse_deg'], 2)} | "
                     f"{f(r['median_curve_rmse_deg'], 2)} | {f(r['median_head_km'], 0)} | {f(r['median_solver_km'], 0)} |")
    return "\n".join(lines) + "\n"


__all__ = ["ABLATIONS", "TINY_MODEL", "TINY_TRAINING", "ablation_markdown", "run_ablation"]
