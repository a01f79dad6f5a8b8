"""kill -9 at a random moment, then a rerun: `render --sequence`, `ingest`, `library build` and `train`.

Each test starts the real console script in a subprocess, waits until it
has started writing (a progress count drawn from a seeded generator), waits
a further seeded random delay and sends SIGKILL. The rerun of the same
command must complete and leave what an uninterrupted run leaves: the same
files with the same bytes where the step is deterministic (frames, the
library's datasets and metadata, the trained weights: ``train`` draws each
checkpoint segment's data from a stream seeded by the segment's first step,
so a resumed run sees the batches an uninterrupted one does).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

EXE = Path(sys.executable).with_name("polargeo")
ROOT = Path(__file__).resolve().parents[1]


#: test -> (command, when it is killed, what the rerun must give); listed in docs/hostile_inputs.md.
KILL_CASES = {
    "test_kill_9_during_render_sequence_then_rerun_matches": (
        "render --sequence", "after 1-2 frames, then 0-0.3 s",
        "the rerun reuses the kept frames; sequence.json and every frame's pixels and header equal an "
        "uninterrupted run's; no temporary left"),
    "test_kill_9_during_ingest_then_rerun_matches": (
        "ingest", "after 2-12 frames in its temporary folder, then 0-0.2 s",
        "the rerun removes the killed run's temporary folder; the sequence equals an uninterrupted run's"),
    "test_kill_9_during_library_build_then_rerun_matches": (
        "library build", "after 1-4 clip parts, then 0-0.5 s",
        "no library under the final name until complete; the rerun keeps the finished parts and renders the "
        "rest; every part and the merged HDF5 store (datasets, metadata, attributes but its creation time) "
        "are bit-identical to an uninterrupted build's; no temporary left"),
    "test_kill_9_during_train_then_rerun_matches": (
        "train", "after checkpoint 2-4 (steps 8-16), then 0-0.2 s",
        "the kill leaves a complete checkpoint at a checkpoint step; the rerun resumes from it; its log.csv "
        "(every step once) and its final weights are bit-identical to an uninterrupted run's"),
}


def test_every_kill_case_is_a_test_here():
    assert all(callable(globals().get(name)) for name in KILL_CASES)


def _env() -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")]))
    env.pop("POLARGEO_DEBUG", None)
    return env


def start(argv) -> subprocess.Popen:
    return subprocess.Popen([str(EXE), *map(str, argv)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=_env(), cwd=ROOT)


def kill_at_random(proc: subprocess.Popen, progress: Callable[[], int], rng: np.random.Generator, *,
                   at_least: tuple[int, int], max_delay_s: float, timeout: float = 240.0) -> int:
    """SIGKILL ``proc`` once ``progress()`` reaches a seeded count in ``at_least`` plus a seeded delay.

    Returns the count drawn. Fails the test when the process ends first (the
    draw came too late for this machine: give the command more work).
    """
    target = int(rng.integers(at_least[0], at_least[1] + 1))
    delay = float(rng.uniform(0.0, max_delay_s))
    t0 = time.time()
    while progress() < target and proc.poll() is None and time.time() - t0 < timeout:
        time.sleep(0.02)
    time.sleep(delay)
    if proc.poll() is not None:
        pytest.fail(f"the process ended before the kill (target {target}, delay {delay:.2f} s): "
                    f"{proc.stderr.read().decode()[-400:]}")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return target


def run_ok(argv) -> subprocess.CompletedProcess:
    r = subprocess.run([str(EXE), *map(str, argv)], capture_output=True, text=True, env=_env(), cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-600:]
    return r


def wait_ok(proc: subprocess.Popen) -> None:
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()[-600:]


def temporaries(folder: Path) -> list[Path]:
    """Atomic-write leftovers (``.NAME.PID-*``) anywhere under ``folder``."""
    return [p for p in folder.rglob(".*") if p.is_file()]


# ---------------------------------------------------------------- sequences: render and ingest

def sequence_tree(folder: Path) -> dict:
    """Everything a reader sees in a sequence folder: sequence.json and each frame's pixels and header."""
    from formats import read_frame

    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.suffix == ".exr":
            f = read_frame(p)
            out[str(p.relative_to(folder))] = (f.stokes.tobytes(), json.dumps(f.attrs, sort_keys=True, default=str))
        elif p.is_file() and p.name == "sequence.json":
            out[p.name] = json.loads(p.read_text())
        elif p.is_file():
            out[str(p.relative_to(folder))] = p.read_bytes()
    return out


@pytest.mark.slow
def test_kill_9_during_ingest_then_rerun_matches(tmp_path):
    from hostile_cases import raw_day

    rng = np.random.default_rng(11)
    raw = raw_day(tmp_path / "raw", n_frames=36)
    args = ["ingest", raw, "--timestamps", raw / "times.csv", "--size", "24", "--workers", "1"]
    out = tmp_path / "out"
    ref = start([*args, "--out", tmp_path / "ref"])          # the uninterrupted run, alongside
    proc = start([*args, "--out", out])
    kill_at_random(proc, lambda: max([len(list(d.glob("frames/*.exr"))) for d in tmp_path.glob(".out.ingest-*")]
                                     or [0]), rng, at_least=(2, 12), max_delay_s=0.2)
    assert not out.exists() and list(tmp_path.glob(".out.ingest-*")), "the kill should leave its temporary"
    run_ok([*args, "--out", out])
    wait_ok(ref)
    assert not list(tmp_path.glob(".out.*")), "the rerun must clean what the killed run left"
    assert sequence_tree(out) == sequence_tree(tmp_path / "ref")


@pytest.mark.slow
def test_kill_9_during_render_sequence_then_rerun_matches(tmp_path):
    rng = np.random.default_rng(12)
    args = ["render", "--sequence", "--lat", "20", "--lon", "-30", "--day", "2025-03-10", "--frames", "24",
            "--size", "16", "--spp", "4", "--max-depth", "2", "--json"]
    seq = tmp_path / "S"   # 24 frames: on a free machine 4 finished inside the kill's delay window
    ref = start([*args, "--out", tmp_path / "ref"])
    proc = start([*args, "--out", seq])
    kept = kill_at_random(proc, lambda: len(list(seq.glob("frames/*.exr"))), rng, at_least=(1, 2), max_delay_s=0.3)
    assert not (seq / "sequence.json").exists()
    r = run_ok([*args, "--out", seq])
    assert json.loads(r.stdout.strip().splitlines()[-1])["skipped"] >= kept   # the kept frames were reused
    wait_ok(ref)
    assert not temporaries(seq), "a temporary file survived"
    assert sequence_tree(seq) == sequence_tree(tmp_path / "ref")


# ---------------------------------------------------------------- library build

def h5_tree(path: Path, skip_attrs=("created_utc",)) -> dict:
    """Every dataset's dtype, shape and bytes and every attribute of an HDF5 file (``skip_attrs`` left out)."""
    import h5py

    out = {}

    def attrs(name, obj):
        return {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in obj.attrs.items()
                if k not in skip_attrs}

    with h5py.File(path, "r") as f:
        out["/"] = attrs("/", f)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = (str(obj.dtype), obj.shape, np.asarray(obj[()]).tobytes(), attrs(name, obj))
            else:
                out[name] = attrs(name, obj)

        f.visititems(visit)
    return out


# One site, 16 px, 2 spp: ~24 clips of 2 frames (the first clip pays Mitsuba's start-up, later ones ~1 s each
# or less: with fewer, a free machine finished the build inside the kill's delay window).
LIBRARY_ARGS = ["library", "build", "--site", "kona", "--days", "4", "--size", "16", "--spp", "2", "--max-depth",
                "2", "--step-min", "60", "--clip-frames", "2", "--seed", "3", "--json"]


@pytest.mark.slow
def test_kill_9_during_library_build_then_rerun_matches(tmp_path):
    rng = np.random.default_rng(13)
    out = tmp_path / "k.h5"
    parts = Path(str(out) + ".parts")
    ref = start([*LIBRARY_ARGS, "--out", tmp_path / "ref.h5"])
    proc = start([*LIBRARY_ARGS, "--out", out])
    kill_at_random(proc, lambda: len(list(parts.glob("[!.]*.h5"))), rng, at_least=(1, 4), max_delay_s=0.5)
    assert not out.exists(), "nothing may appear under the final name before the build is complete"
    done = len(list(parts.glob("[!.]*.h5")))
    res = json.loads(run_ok([*LIBRARY_ARGS, "--out", out]).stdout.strip().splitlines()[-1])
    assert res["complete"] and res["merged"] and res["skipped"] == done and res["rendered"] == res["clips"] - done
    wait_ok(ref)
    assert not temporaries(tmp_path), "a temporary file survived the rerun"
    ref_parts = Path(str(tmp_path / "ref.h5") + ".parts")
    assert sorted(p.name for p in parts.iterdir()) == sorted(p.name for p in ref_parts.iterdir())
    for p in sorted(ref_parts.iterdir()):                     # every clip's part, bit for bit
        assert h5_tree(parts / p.name) == h5_tree(p), p.name
    a, b = h5_tree(out), h5_tree(tmp_path / "ref.h5")
    assert a.keys() == b.keys() and a == b


# ---------------------------------------------------------------- train

TRAIN_ARGS = ["train", "--batch-size", "2", "--ckpt-every", "4", "--log-every", "1", "--val-sequences", "0",
              "--warmup", "5", "--no-progress", "--data-factory", "test_learned_train:tagged_streams",
              "--seq-len", "16", "--image-size", "16", "--cnn-channels", "8,16", "--d-model", "32",
              "--layers", "1", "--heads", "2", "--steps", "60"]
_LOSS_COLUMNS = ("step", "lr", "loss", "elev_mse", "nll", "geo")


def _step(last_json: Path) -> int:
    try:
        return int(json.loads(last_json.read_text())["train"]["step"])
    except (OSError, ValueError, KeyError):
        return 0


def _losses(run: Path) -> dict[int, tuple]:
    """log.csv as {step: (lr, loss, ...)}, complete rows only (a kill may cut the last one)."""
    out = {}
    with open(run / "log.csv", newline="") as f:
        for row in csv.DictReader(f):
            if all(row.get(k) for k in _LOSS_COLUMNS):
                out.setdefault(int(row["step"]), tuple(row[k] for k in _LOSS_COLUMNS))
    return out


def _weights(path: Path) -> dict[str, bytes]:
    from safetensors.numpy import load_file

    return {k: v.tobytes() for k, v in load_file(str(path)).items()}


@pytest.mark.slow
def test_kill_9_during_train_then_rerun_matches(tmp_path):
    from learned.checkpoint import load_checkpoint, read_meta

    rng = np.random.default_rng(14)
    run, ref = tmp_path / "run", tmp_path / "ref"
    ref_proc = start([*TRAIN_ARGS, "--out", ref])              # the uninterrupted run, alongside
    proc = start([*TRAIN_ARGS, "--out", run])
    # Killed after its 2nd to 4th checkpoint (steps 8-16), a random fraction of a second later.
    target = kill_at_random(proc, lambda: _step(run / "last.json") // 4, rng, at_least=(2, 4), max_delay_s=0.2)
    meta = read_meta(run / "last")                           # what the kill left is complete and consistent
    k = meta["train"]["step"]                                # (a save killed after its commit point is finished)
    assert k >= 4 * target and k % 4 == 0 and k < 60 and _step(run / "last.json") == k
    load_checkpoint(run / "last")
    assert not (run / "final.safetensors").exists() and not (run / "summary.json").exists()
    killed_log = _losses(run)
    run_ok([*TRAIN_ARGS, "--out", run])
    wait_ok(ref_proc)
    s = json.loads((run / "summary.json").read_text())
    assert s["steps"] == 60 and s["resumed_from"] == k and not temporaries(run)
    ref_log, log = _losses(ref), _losses(run)
    # Before the kill the losses were the uninterrupted run's step for step; after the rerun the whole
    # log is, with every step once (the killed run's rows past its checkpoint are replaced).
    assert killed_log and max(killed_log) >= k and all(ref_log[t] == v for t, v in killed_log.items())
    assert log == ref_log and len(ref_log) == 60
    with open(run / "log.csv", newline="") as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == list(range(1, 61))
    # The final weights, bit for bit.
    assert _weights(run / "final.safetensors") == _weights(ref / "final.safetensors")
    assert s["weights_digest"] == json.loads((ref / "summary.json").read_text())["weights_digest"]
