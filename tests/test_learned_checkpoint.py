"""learned.checkpoint: bit-exact round trip, optimizer state, and clear refusals."""

import json

import pytest
import torch

from learned.checkpoint import CheckpointError, load_checkpoint, load_optimizer_state, read_meta, save_checkpoint
from learned.model import PolarTransformer, PolarTransformerConfig, polar_loss

TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


def _batch(cfg, seed=0):
    g = torch.Generator().manual_seed(seed)
    T = cfg.seq_len
    return (torch.randn(2, T, 3, 16, 16, generator=g), torch.rand(2, T, generator=g), torch.rand(2, generator=g),
            torch.ones(2, T, dtype=torch.bool))


def _step(model, opt, batch):
    out = model(*batch)
    loss = polar_loss(out, torch.full(batch[1].shape, 30.0), torch.tensor([[1.0, 0, 0], [0, 0, 1.0]]), batch[3])
    opt.zero_grad()
    loss["loss"].backward()
    opt.step()


def test_weights_round_trip_bit_exactly(tmp_path):
    cfg = PolarTransformerConfig(**TINY)
    torch.manual_seed(1)
    model = PolarTransformer(cfg)
    save_checkpoint(tmp_path / "m", model)
    back, meta = load_checkpoint(tmp_path / "m.safetensors")
    assert back.cfg == cfg and meta["n_parameters"] == model.num_parameters()
    for (k, a), (k2, b) in zip(model.state_dict().items(), back.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    batch = _batch(cfg)
    assert torch.equal(model.eval()(*batch)["elevation_deg"], back.eval()(*batch)["elevation_deg"])


def test_optimizer_state_resumes_exactly(tmp_path):
    """2 steps, save, reload, 2 more steps == 4 uninterrupted steps (bit for bit)."""
    cfg = PolarTransformerConfig(**TINY)
    batches = [_batch(cfg, s) for s in range(4)]
    torch.manual_seed(2)
    ref = PolarTransformer(cfg)
    opt = torch.optim.AdamW(ref.parameters(), lr=1e-3)
    for b in batches:
        _step(ref, opt, b)
    torch.manual_seed(2)
    a = PolarTransformer(cfg)
    opt_a = torch.optim.AdamW(a.parameters(), lr=1e-3)
    for b in batches[:2]:
        _step(a, opt_a, b)
    save_checkpoint(tmp_path / "last", a, optimizer=opt_a, train_state={"step": 2})
    b_model, meta = load_checkpoint(tmp_path / "last")
    opt_b = torch.optim.AdamW(b_model.parameters(), lr=1e-3)
    load_optimizer_state(tmp_path / "last", opt_b, meta)
    for b in batches[2:]:
        _step(b_model, opt_b, b)
    for (k, x), y in zip(ref.state_dict().items(), b_model.state_dict().values()):
        assert torch.equal(x, y), k


def test_mismatched_config_is_refused_in_one_line(tmp_path):
    save_checkpoint(tmp_path / "m", PolarTransformer(PolarTransformerConfig(**TINY)))
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(tmp_path / "m", expect_config=PolarTransformerConfig(**{**TINY, "d_model": 64}))
    msg = str(e.value)
    assert "\n" not in msg and "d_model 32 in file vs 64 requested" in msg and "m.json" in msg


def test_missing_and_corrupt_checkpoints_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nothing")
    save_checkpoint(tmp_path / "m", PolarTransformer(PolarTransformerConfig(**TINY)))
    w = tmp_path / "m.safetensors"
    raw = bytearray(w.read_bytes())
    raw[-5] ^= 0xFF
    w.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="SHA-256"):
        load_checkpoint(tmp_path / "m")
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="not readable JSON"):
        read_meta(tmp_path / "m")
    (tmp_path / "m.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(CheckpointError, match="not a polargeo"):
        read_meta(tmp_path / "m")


class _Killed(BaseException):
    """Stands for kill -9: not an Exception, so no handler in the save path catches it."""


def test_a_save_killed_at_any_rename_leaves_the_old_or_the_new_checkpoint_whole(tmp_path, monkeypatch):
    """Stop a resume save at each of its file renames in turn; the next load gets one generation, whole.

    Renaming weights, optimizer state and JSON one by one is not atomic as a
    set (a kill between two renames once left new optimizer state beside an
    old JSON, and resuming refused it); the save's pending JSON makes it so.
    """
    import os

    cfg = PolarTransformerConfig(**TINY)
    models = []
    for seed in (3, 4):
        torch.manual_seed(seed)
        m = PolarTransformer(cfg)
        opt = torch.optim.AdamW(m.parameters(), lr=1e-3)
        _step(m, opt, _batch(cfg, seed))
        models.append((m, opt))
    real_replace = os.replace
    outcomes = []
    for k in range(1, 20):
        d = tmp_path / f"kill_at_{k}"
        save_checkpoint(d / "last", models[0][0], optimizer=models[0][1], train_state={"step": 1})
        calls = {"n": 0}

        def replace(a, b, _k=k):
            calls["n"] += 1
            if calls["n"] == _k:
                raise _Killed
            real_replace(a, b)

        monkeypatch.setattr(os, "replace", replace)
        try:
            save_checkpoint(d / "last", models[1][0], optimizer=models[1][1], train_state={"step": 2})
            finished = True
        except _Killed:
            finished = False
        monkeypatch.setattr(os, "replace", real_replace)
        back, meta = load_checkpoint(d / "last")
        gen = meta["train"]["step"] - 1
        for a, b in zip(models[gen][0].state_dict().values(), back.state_dict().values()):
            assert torch.equal(a, b), (k, gen)
        opt_b = torch.optim.AdamW(back.parameters(), lr=1e-3)
        load_optimizer_state(d / "last", opt_b, meta)
        want, got = models[gen][1].state_dict()["state"], opt_b.state_dict()["state"]
        assert want.keys() == got.keys()
        for pid in want:
            assert torch.equal(want[pid]["exp_avg"], got[pid]["exp_avg"]), (k, gen, pid)
        outcomes.append(gen)
        if finished:
            break
    assert finished and outcomes[0] == 0 and outcomes[-1] == 1 and len(outcomes) >= 4, outcomes


def test_two_readers_finishing_the_same_killed_save_both_succeed(tmp_path, monkeypatch):
    """DDP ranks (or a reader beside the trainer) may finish a killed save at once: a reader whose rename
    another one did first must not fail (a rank dying there would hang the others)."""
    import os

    cfg = PolarTransformerConfig(**TINY)
    torch.manual_seed(5)
    m = PolarTransformer(cfg)
    opt = torch.optim.AdamW(m.parameters(), lr=1e-3)
    _step(m, opt, _batch(cfg, 5))
    save_checkpoint(tmp_path / "last", m, optimizer=opt, train_state={"step": 1})
    real_replace = os.replace
    calls = {"n": 0}

    def killed_after_commit(a, b):          # the 3rd rename writes the pending JSON; the 4th is never done
        calls["n"] += 1
        if calls["n"] == 4:
            raise _Killed
        real_replace(a, b)

    monkeypatch.setattr(os, "replace", killed_after_commit)
    with pytest.raises(_Killed):
        save_checkpoint(tmp_path / "last", m, optimizer=opt, train_state={"step": 2})
    assert (tmp_path / "last.pending.json").is_file()

    def other_reader_first(a, b):           # before each of this reader's renames, the other reader finishes
        monkeypatch.setattr(os, "replace", real_replace)
        assert read_meta(tmp_path / "last")["train"]["step"] == 2
        real_replace(a, b)

    monkeypatch.setattr(os, "replace", other_reader_first)
    meta = read_meta(tmp_path / "last")
    assert meta["train"]["step"] == 2 and not (tmp_path / "last.pending.json").exists()
    back, meta = load_checkpoint(tmp_path / "last")
    load_optimizer_state(tmp_path / "last", torch.optim.AdamW(back.parameters(), lr=1e-3), meta)
