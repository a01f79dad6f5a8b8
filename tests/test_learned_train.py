"""learned.train: schedule, distinct streams per rank/worker, 2-rank gloo DDP, resume after kill -9, fine-tuning."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from learned.checkpoint import CheckpointError, read_meta
from learned.data import SequenceDataset, collate
from learned.train import TrainConfig, lr_at, run_training
from test_learned_synth_source import library  # noqa: F401,E402  (the three-site analytic library fixture)

ROOT = Path(__file__).resolve().parents[1]
TINY = {"seq_len": 16, "image_size": 16, "cnn_channels": (8, 16), "d_model": 32, "n_layers": 1, "n_heads": 2}
TINY_ARGS = ["--seq-len", "16", "--image-size", "16", "--cnn-channels", "8,16", "--d-model", "32",
             "--layers", "1", "--heads", "2"]


def test_cosine_schedule():
    cfg = TrainConfig(steps=100, warmup_steps=10, lr=1e-3, min_lr=1e-5)
    assert lr_at(0, cfg) == pytest.approx(1e-4) and lr_at(9, cfg) == pytest.approx(1e-3)
    assert lr_at(55, cfg) == pytest.approx((1e-3 + 1e-5) / 2)   # half-way through the cosine
    assert lr_at(100, cfg) == pytest.approx(1e-5)
    lrs = [lr_at(s, cfg) for s in range(10, 101)]
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))


class _TaggedStream:
    """Sequences whose latitude encodes the worker that drew them (numpy only: safe in forked workers).

    Frames are noise, the curve a sine arc: enough to exercise the training
    mechanics, not to learn anything.
    """

    def __init__(self, seq_len=8, size=8, seed=0):
        self.seq_len, self.size, self.seed = seq_len, size, seed

    def iter_stream(self, rank=0, world_size=1, worker=0, num_workers=1):
        rng = np.random.default_rng([self.seed, rank, world_size, worker, num_workers])
        T = self.seq_len
        while True:
            yield {"frames": rng.standard_normal((T, 3, self.size, self.size)).astype(np.float32),
                   "utc_s": 1.75e9 + 600.0 * np.arange(T), "mask": np.ones(T, bool),
                   "elevation_deg": (60 * np.sin(np.linspace(0, np.pi, T))).astype(np.float32),
                   "lat": 10.0 * worker + rng.uniform(0, 1), "lon": rng.uniform(-180, 180)}


def tagged_streams(seq_len, seed, image_size):
    """A cheap training source for the mechanics tests (no JAX compilation in every process)."""
    return _TaggedStream(seq_len, image_size, seed), _TaggedStream(seq_len, image_size, seed + 1)


FACTORY = {"source": "factory", "factory": "test_learned_train:tagged_streams"}


def test_every_dataloader_worker_reads_a_distinct_stream():
    ds = SequenceDataset(_TaggedStream(), seq_len=8, dropout_p=0.0)
    loader = torch.utils.data.DataLoader(ds, batch_size=1, num_workers=2, collate_fn=collate,
                                         multiprocessing_context="spawn")  # as train.py: JAX threads forbid fork
    it = iter(loader)
    lats = [float(torch.rad2deg(torch.asin(next(it)["vector"][0, 2]))) for _ in range(6)]
    del it
    workers = {int(lat // 10) for lat in lats}
    assert workers == {0, 1}, lats


def _ddp_worker(rank, tmp):
    torch.set_num_threads(1)
    summary = run_training(os.path.join(tmp, "run"), model_overrides=TINY, progress=False, data=FACTORY,
                           dist_init=(f"file://{tmp}/rendezvous", rank, 2),
                           train_options=dict(steps=3, batch_size=2, warmup_steps=1, val_sequences=0,
                                              ckpt_every=100, log_every=1))
    first = next(iter(SequenceDataset(_TaggedStream(), 8, 0.0)))  # inside the process group: rank-aware
    Path(tmp, f"rank{rank}.json").write_text(json.dumps({"digest": summary["weights_digest"],
                                                         "first_vector": first["vector"].tolist()}))


def test_two_rank_gloo_ddp_ends_with_identical_weights(tmp_path):
    mp.spawn(_ddp_worker, args=(str(tmp_path),), nprocs=2, join=True)
    r0, r1 = (json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1))
    assert r0["digest"] == r1["digest"]
    assert r0["first_vector"] != r1["first_vector"]  # ...though each rank read its own stream
    meta = read_meta(tmp_path / "run" / "final")
    assert meta["train"]["step"] == 3


def _cli(*args):
    return [sys.executable, "-c", "import sys; from polargeo.cli import main; sys.exit(main())", *args]


def test_training_resumes_after_kill_9(tmp_path):
    out = tmp_path / "run"
    common = ["train", "--out", str(out), "--batch-size", "2", "--ckpt-every", "4", "--val-sequences", "0",
              "--no-progress", "--data-factory", FACTORY["factory"], *TINY_ARGS]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    # A run far too long to finish, killed once it has checkpointed twice.
    proc = subprocess.Popen(_cli(*common, "--steps", "100000"), cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    last = out / "last.json"
    deadline = time.time() + 120
    while time.time() < deadline and not (last.exists() and json.loads(last.read_text())["train"]["step"] >= 8):
        if proc.poll() is not None:
            pytest.fail(f"training ended early: {proc.stderr.read().decode()[-400:]}")
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # What the kill left is a complete, consistent checkpoint (read_meta finishes a save killed after its commit).
    killed_at = read_meta(out / "last")["train"]["step"]
    assert killed_at >= 8
    done = subprocess.run(_cli(*common, "--steps", str(killed_at + 6)), cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-400:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == killed_at + 6 and summary["resumed_from"] == killed_at


def test_fine_tuning_refuses_a_clashing_model_option(tmp_path):
    run_training(tmp_path / "base", model_overrides=TINY, progress=False, data=FACTORY,
                 train_options=dict(steps=1, batch_size=1, warmup_steps=1, val_sequences=0))
    init = str(tmp_path / "base" / "final")
    with pytest.raises(CheckpointError, match="d_model=32 but 64"):
        run_training(tmp_path / "ft", model_overrides={"d_model": 64}, progress=False,
                     train_options=dict(steps=1, init=init, val_sequences=0))
    s = run_training(tmp_path / "ft", model_overrides={"d_model": 32}, progress=False, data=FACTORY,
                     train_options=dict(steps=2, batch_size=1, warmup_steps=1, init=init, val_sequences=0))
    assert s["steps"] == 2 and s["resumed_from"] == 0
    assert read_meta(tmp_path / "ft" / "final")["provenance"]["init"] == init


def test_the_ablation_table_trains_and_scores_every_switch(tmp_path, library):  # noqa: F811
    from learned.ablation import ABLATIONS, run_ablation

    lib = library
    small = dict(cnn_channels=(8, 16), feature_dim=16, d_model=16, n_heads=2, curve_hidden=16, point_dim=16,
                 point_heads=2, image_size=16)
    rep = run_ablation(tmp_path / "abl", [lib], test_site="kona", variants=["full", "no_trajectory_dropout",
                                                                            "samples_128"],
                       model=small, steps=2, n_test=2, command="test")
    assert [r["variant"] for r in rep["rows"]] == ["full", "no_trajectory_dropout", "samples_128"]
    for r in rep["rows"]:
        assert r["steps"] == 2 and r["n_test"] == 2 and r["median_head_km"] >= 0 and r["median_solver_km"] >= 0
        cfg = read_meta(tmp_path / "abl" / r["variant"] / "final")
        assert cfg["model_config"]["seq_len"] == (128 if r["variant"] == "samples_128" else 64)
        assert cfg["train"]["config"]["trajectory_dropout"] == (0.0 if r["variant"] == "no_trajectory_dropout" else 0.5)
        assert cfg["train"]["config"]["data"]["exclude_sites"] == ["kona"]
    assert set(ABLATIONS) == {"full", "no_day_of_year", "relative_attention", "no_trajectory_dropout",
                              "mlp_point_head", "no_encoder", "samples_128"}
    assert "| samples_128 | 2 |" in (tmp_path / "abl" / "report.md").read_text()


def _log_steps(out: Path) -> list[int]:
    rows = (out / "log.csv").read_text().splitlines()
    assert rows[0].startswith("step,"), rows[:1]
    return [int(float(r.split(",")[0])) for r in rows[1:]]


def test_a_run_killed_before_its_first_checkpoint_logs_each_step_once(tmp_path):
    """A kill before the first checkpoint leaves log rows but no checkpoint: the rerun starts over
    and must drop them (it once appended steps 1, 2 again after the killed run's 1, 2)."""
    out = tmp_path / "run"
    out.mkdir()
    opts = dict(steps=4, batch_size=1, warmup_steps=1, val_sequences=0, log_every=1, ckpt_every=4)
    (out / "log.csv").write_text("step,lr,loss,elev_mse,nll,geo,seq_per_s,val_rmse_deg,val_median_km,wall_s\n"
                                 "1,0.1,9,9,9,9,1,,,1\n2,0.1,9,9,9,9,1,,,2\n3,0.1,9")  # the last row torn
    run_training(out, model_overrides=TINY, progress=False, data=FACTORY, train_options=opts)
    assert _log_steps(out) == [1, 2, 3, 4]
    assert "9,9,9" not in (out / "log.csv").read_text()
    (out / "log.csv").write_text("")            # a kill right after the file was created: header still written
    (out / "last.json").unlink()
    run_training(out, model_overrides=TINY, progress=False, data=FACTORY, train_options=opts)
    assert _log_steps(out) == [1, 2, 3, 4]


def test_rerunning_a_finished_run_keeps_its_metrics_and_final_checkpoint(tmp_path):
    """A finished run rerun (a killed table's rerun does this) returns its summary, validation metrics
    included, and leaves final.json (and what calibration added to it) untouched; killed between
    final and summary, the rerun restores the metrics from the last checkpoint."""
    out = tmp_path / "run"
    opts = dict(steps=2, batch_size=1, warmup_steps=1, val_sequences=2, val_every=2, ckpt_every=2)
    first = run_training(out, model_overrides=TINY, progress=False, data=FACTORY, train_options=opts)
    assert "val_rmse_deg" in first
    final = out / "final.json"
    meta = json.loads(final.read_text())
    final.write_text(json.dumps({**meta, "sigma_calibration": {"scale": 1.5}}))  # as calibrate-sigma adds
    before = final.read_bytes()
    again = run_training(out, model_overrides=TINY, progress=False, data=FACTORY, train_options=opts)
    assert again == first and final.read_bytes() == before
    (out / "summary.json").unlink()
    third = run_training(out, model_overrides=TINY, progress=False, data=FACTORY, train_options=opts)
    assert third["val_rmse_deg"] == first["val_rmse_deg"] and third["weights_digest"] == first["weights_digest"]
