"""The models an evaluation trains itself: without a cross-site test site, or on a site's first 85 % (same-site (a)).

* **cross-site, ``train_missing``** — a small model (:data:`SMALL_MODEL`,
  :data:`SMALL_TRAINING`) trained on the site libraries with the test site
  excluded from synthesis, training and validation;
* **same-site (a)** — the checkpoint fine-tuned (:data:`SAME_SITE_TRAINING`)
  on sequences spliced only from the test site's library frames recorded
  before its first test day (:func:`same_site_split_date`: the chronological
  85 % / 15 % split of the site's capture period that the same-site test
  days come from), copied into a library of their own by
  :func:`learned.site_split.write_site_subset`. The fine-tuned σ is
  re-calibrated on that library (:mod:`learned.calibration`).

Both are resumable (``polargeo train``'s run folders under the cache) and
sized for a 2-core CPU; ``steps`` scales them up.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery", §4 (cross-site and same-site protocols).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from formats import InputError, MissingFileError
from polargeo.eval_sequences import EVAL_SEED

__all__ = ["SAME_SITE_TRAINING", "SMALL_MODEL", "SMALL_TRAINING", "checkpoint_excluded_sites", "checkpoint_list",
           "checkpoint_serving", "same_site_split_date", "train_excluding", "train_same_site"]


def checkpoint_excluded_sites(checkpoint: str | Path) -> set[str]:
    """The sites no stage of a checkpoint's training saw (:func:`learned.checkpoint.excluded_sites`)."""
    from learned.checkpoint import excluded_sites, read_meta

    return excluded_sites(read_meta(checkpoint))


def checkpoint_list(checkpoint: str | Path | Sequence[str | Path] | None) -> list[Path]:
    """``--checkpoint`` as a list: one path, several (repeated option), or none (the shipped default, if any)."""
    from polargeo.estimators import default_checkpoint

    if checkpoint is None or isinstance(checkpoint, (str, Path)):
        one = Path(checkpoint) if checkpoint else default_checkpoint()
        return [] if one is None else [one]
    return [Path(c) for c in checkpoint if c] or checkpoint_list(None)


def checkpoint_serving(site: str, checkpoints: Sequence[Path]) -> Path | None:
    """The first of ``checkpoints`` whose training excluded ``site`` (the cross-site rule), or None."""
    return next((c for c in checkpoints if site in checkpoint_excluded_sites(c)), None)


def _check_libraries(libraries, why: str) -> None:
    if not libraries:
        raise MissingFileError("--library", f"{why} needs the site libraries",
                               "build them with `polargeo library build` and pass --library FILE (repeatable)")
    for lib in libraries:
        if not Path(lib).is_file():
            raise MissingFileError("--library", f"{lib} does not exist", "build it with `polargeo library build`")


#: Training inside evaluate (``train_missing``): sized for a 2-core CPU (minutes); scale with ``train_steps``.
SMALL_TRAINING = {"steps": 300, "batch_size": 8, "warmup_steps": 20, "val_every": 100, "val_sequences": 16,
                  "ckpt_every": 50, "log_every": 25}
SMALL_MODEL = {"image_size": 32, "d_model": 64, "n_layers": 2, "n_heads": 4}


def train_excluding(site: str, libraries: Sequence[str | Path], cache: str | Path, *, steps: int | None = None,
                    seed: int = EVAL_SEED, progress: bool = False) -> Path:
    """A small checkpoint trained on the site libraries with ``site`` excluded (resumable); returns its weights."""
    from learned.train import run_training

    _check_libraries(libraries, "training a model without a test site")
    out = Path(cache) / "checkpoints" / f"without_{site}"
    final = out / "final.safetensors"
    opts = dict(SMALL_TRAINING, seed=int(seed))
    if steps is not None:
        opts["steps"] = int(steps)
    _check_trained_as(out, opts)
    if final.is_file() and site in checkpoint_excluded_sites(final):
        _calibrate(final, libraries)
        return final
    run_training(str(out), model_overrides=dict(SMALL_MODEL),
                 data={"source": "synth", "libraries": [str(p) for p in libraries], "exclude_sites": [site],
                       "val_sites": []},
                 train_options=opts, command=f"polargeo evaluate --train-missing (without {site})", progress=progress)
    _calibrate(final, libraries)
    return final


def _check_trained_as(out: Path, opts: dict) -> None:
    """Refuse a cached training folder (finished or not) made with other steps or seed than ``opts``.

    Reusing it would serve (or resume into) a model this evaluation did not ask for.
    """
    from learned.checkpoint import has_checkpoint, read_meta

    stem = next((out / n for n in ("final", "last") if has_checkpoint(out / n)), None)
    if stem is None:
        return
    had = read_meta(stem).get("train", {}).get("config", {})
    diff = [f"{k} {had.get(k)!r} there vs {opts[k]!r} asked" for k in ("steps", "seed") if had.get(k) != opts[k]]
    if diff:
        raise InputError(out, f"cached training made with other settings ({', '.join(diff)})",
                         "delete that folder to retrain, or pass the settings it was made with")


def _calibrate(final: Path, libraries, n: int = 32) -> None:
    """Fit the σ calibration of a checkpoint trained here, once (on its own training sites)."""
    from learned.calibration import calibrate_checkpoint
    from learned.checkpoint import read_meta

    if n and "sigma_calibration" not in read_meta(final):
        calibrate_checkpoint(final, [str(p) for p in libraries], n=n, command="polargeo evaluate (trained here)")


#: Same-site (a) fine-tuning: a few hundred steps from the checkpoint, low peak rate; scale with ``steps``.
SAME_SITE_TRAINING = {"steps": 200, "batch_size": 8, "lr": 2e-4, "warmup_steps": 20, "val_every": 100,
                      "val_sequences": 8, "ckpt_every": 25, "log_every": 10}


def same_site_split_date(site: str, split: float = 0.85) -> str:
    """The first day of ``site``'s test part: day ⌈split·N⌉ of its N capture days (as the same-site test plan)."""
    import numpy as np

    from polargeo.eval_sequences import _capture_days, _site

    s = _site(site)
    cal = _capture_days(s, int(s.day[:4]))
    k = int(np.ceil(float(split) * len(cal)))
    if k >= len(cal):
        raise ValueError(f"{site}: no days after the {split:.0%} split")
    return str(cal[k])


def train_same_site(site: str, libraries: Sequence[str | Path], cache: str | Path, init: str | Path, *,
                    steps: int | None = None, split: float = 0.85, seed: int = EVAL_SEED,
                    calibration_sequences: int = 32, progress: bool = False) -> Path:
    """``init`` fine-tuned on ``site``'s library frames before its test days (resumable); returns its weights."""
    import hashlib

    from learned.site_split import write_site_subset
    from learned.train import run_training

    _check_libraries(libraries, "the same-site (a) model")
    before = same_site_split_date(site, split)
    w = Path(init).with_suffix(".safetensors")
    tag = hashlib.sha256(w.read_bytes()).hexdigest()[:8] if w.is_file() else "init"
    out = Path(cache) / "checkpoints" / f"same_site_{site}_{int(round(100 * split))}_{tag}"
    final = out / "final.safetensors"
    opts = dict(SAME_SITE_TRAINING, seed=int(seed), init=str(init))
    if steps is not None:
        opts["steps"] = int(steps)
    _check_trained_as(out, opts)
    if final.is_file():
        _calibrate(final, [out.parent / f"{out.name}.h5"], calibration_sequences)
        return final
    subset = out.parent / f"{out.name}.h5"
    if not subset.is_file():
        write_site_subset(libraries, site, subset, before=before)
    run_training(str(out), data={"source": "synth", "libraries": [str(subset)], "exclude_sites": [], "val_sites": []},
                 train_options=opts, progress=progress,
                 command=f"polargeo evaluate --protocol same-site --train-missing ((a) {site} before {before})")
    _calibrate(final, [subset], calibration_sequences)
    return final
