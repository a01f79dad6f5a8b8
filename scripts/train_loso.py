"""Leave-one-site-out checkpoints for the cross-site protocol: one per site the shipped checkpoint does not exclude.

``polargeo evaluate --protocol cross-site`` runs a learned estimator at a
site only with a checkpoint whose training never saw that site. The shipped
checkpoint (``learned/checkpoints/default.*``) excludes florida_keys only;
this script makes one checkpoint for each of the other five sites, with the
stages and settings recorded in ``default.json``:

1. the site library, built by :data:`LIBRARY_COMMAND` (not run here: it is
   the default checkpoint's recorded ``library_command``; build it first);
2. pre-training on the analytic single-scattering stand-in
   (:data:`PRETRAIN`, the default's ``init_provenance.command``). It sees no
   site library, so every leave-one-site-out checkpoint shares it;
3. per site: fine-tuning from the pre-trained weights on the library with
   the site excluded from synthesis, training and validation
   (:func:`finetune`: the default's fine-tune command with ``--steps``
   :data:`STEPS` and ``--warmup`` :data:`WARMUP` instead of 650 / 50, a
   compute budget that fits five runs on a 2-core CPU, chosen before any
   result was seen), then the σ calibration on the site's training sites
   (:func:`calibrate`, as the default's ``sigma_calibration.fit.command``).

``--threads 1`` keeps each run on one core (the machine is shared); every
command runs under ``nice -n 10``. Finished stages are skipped (a rerun
resumes: ``polargeo train`` continues from ``OUT/last.*``). The wall time
of every command run is appended to ``out/loso/walls.jsonl``.

Use the checkpoints with
``polargeo evaluate --protocol cross-site --checkpoint learned/checkpoints/default.safetensors
--checkpoint out/loso/SITE/without_SITE.safetensors ...`` (``--checkpoint`` repeated once per site).

Usage::

    python scripts/train_loso.py            # run what is missing
    python scripts/train_loso.py --dry-run  # print the commands only
    python scripts/train_loso.py --sites kona,tampa_bay
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = ".venv/bin/polargeo"
NICE = ["nice", "-n", "10"]
LIBRARY = "libraries/default.h5"
LIBRARY_COMMAND = ("nice -n 10 .venv/bin/polargeo library build --site all --days 2 --size 64 --spp 32 --seed 0 "
                   f"--out {LIBRARY}")
PRETRAIN_OUT = "out/pretrain_analytic"
PRETRAIN = [BIN, "train", "--out", PRETRAIN_OUT, "--steps", "1500", "--batch-size", "16", "--lr", "1e-3",
            "--warmup", "100", "--seed", "0", "--workers", "1", "--val-every", "250", "--val-sequences", "32",
            "--ckpt-every", "50", "--log-every", "10", "--no-progress", "--threads", "1"]
#: The sites the shipped checkpoint does not exclude (it excludes florida_keys).
SITES = ("champaign", "kona", "lake_ohrid", "rio_ceballos", "tampa_bay")
#: Fine-tuning budget per site [optimizer steps] and its linear warm-up [steps] (the default used 650 / 50).
STEPS, WARMUP = 200, 20
#: σ-calibration sequences (as the default's ``calibrate-sigma -n 96``; its default seed 31000031).
CAL_SEQUENCES = 96


def out_dir(site: str) -> Path:
    """The run folder of ``site``'s fine-tuning."""
    return Path("out/loso") / site


def weights(site: str) -> Path:
    """The exported leave-``site``-out checkpoint (NAME.safetensors + NAME.json)."""
    return out_dir(site) / f"without_{site}.safetensors"


def finetune(site: str, steps: int = STEPS, warmup: int = WARMUP) -> list[str]:
    """The fine-tune command for ``site`` (the default's recorded command; steps, warm-up and output changed)."""
    return [BIN, "train", "--out", str(out_dir(site)), "--init", f"{PRETRAIN_OUT}/final", "--library", LIBRARY,
            "--exclude-site", site, "--steps", str(steps), "--batch-size", "16", "--lr", "5e-4", "--warmup",
            str(warmup), "--seed", "0", "--workers", "1", "--val-every", "200", "--val-sequences", "48",
            "--ckpt-every", "50", "--log-every", "10", "--no-progress", "--threads", "1",
            "--save-as", str(weights(site).with_suffix("")), "--library-command", LIBRARY_COMMAND]


def calibrate(site: str) -> list[str]:
    """The σ-calibration command (on the checkpoint's own training sites, as recorded in its JSON)."""
    return [BIN, "calibrate-sigma", str(weights(site)), "-n", str(CAL_SEQUENCES)]


def _calibrated(path: Path) -> bool:
    meta = path.with_suffix(".json")
    return meta.is_file() and "sigma_calibration" in json.loads(meta.read_text())


def _run(cmd: list[str], dry: bool) -> None:
    """Run one command niced from the checkout; log its wall time [s]; stop on failure."""
    shown = shlex.join(NICE + cmd)
    print(f"$ {shown}", flush=True)
    if dry:
        return
    t0 = time.time()
    rc = subprocess.run(NICE + cmd, cwd=ROOT).returncode
    wall = time.time() - t0
    log = ROOT / "out/loso/walls.jsonl"
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        f.write(json.dumps({"command": shown, "rc": rc, "wall_s": round(wall, 1), "end_utc": time.strftime(
            "%Y-%m-%dT%H:%M:%SZ", time.gmtime())}) + "\n")
    if rc:
        sys.exit(f"train_loso: `{shown}` failed (exit {rc}); fix it and rerun (finished stages are skipped)")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", default=",".join(SITES), help="comma-separated sites (default: the five)")
    ap.add_argument("--steps", type=int, default=STEPS, help="fine-tuning steps per site")
    ap.add_argument("--warmup", type=int, default=WARMUP, help="fine-tuning warm-up steps")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    a = ap.parse_args(argv)
    sites = [s.strip() for s in a.sites.split(",") if s.strip()]
    if not (ROOT / LIBRARY).is_file() and not a.dry_run:
        sys.exit(f"train_loso: {LIBRARY} does not exist; build it first: {LIBRARY_COMMAND}")
    if a.dry_run or not (ROOT / PRETRAIN_OUT / "final.safetensors").is_file():
        _run(PRETRAIN, a.dry_run)
    for site in sites:
        if a.dry_run or not (ROOT / weights(site)).is_file():
            _run(finetune(site, a.steps, a.warmup), a.dry_run)
        if a.dry_run or not _calibrated(ROOT / weights(site)):
            _run(calibrate(site), a.dry_run)


if __name__ == "__main__":
    main()
