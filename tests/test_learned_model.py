"""learned.model / learned.data: shapes, masking, time encoding, dropout, ablation switches, overfitting."""

import numpy as np
import pytest
import torch

from learned.analytic_stream import AnalyticSequenceStream, AnalyticStreamConfig
from learned.data import collate, encode_time, fit_length, to_sample, trajectory_dropout
from learned.model import PolarTransformer, PolarTransformerConfig, polar_loss

TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


def _inputs(cfg, B=3, size=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    T = cfg.seq_len
    mask = torch.ones(B, T, dtype=torch.bool)
    mask[0, T // 2:] = False
    mask[1, :3] = False
    return (torch.randn(B, T, 3, size, size, generator=g), torch.rand(B, T, generator=g),
            torch.rand(B, generator=g), mask)


@pytest.mark.parametrize("switch", [{}, {"point_attention": "relative"}, {"point_head": "mlp"},
                                    {"use_encoder": False}, {"use_day_of_year": False}, {"seq_len": 32}])
def test_shapes_for_every_ablation(switch):
    cfg = PolarTransformerConfig(**{**TINY, **switch})
    torch.manual_seed(0)
    out = PolarTransformer(cfg)(*_inputs(cfg))
    B, T = 3, cfg.seq_len
    assert out["elevation_deg"].shape == (B, T) and out["sigma_deg"].shape == (B, T)
    assert out["vector"].shape == (B, 3)
    torch.testing.assert_close(out["vector"].norm(dim=-1), torch.ones(B))
    assert bool((out["sigma_deg"] >= cfg.sigma_min_deg).all())


@pytest.mark.parametrize("switch", [{}, {"point_attention": "relative"}, {"point_head": "mlp"},
                                    {"use_encoder": False}])
def test_absent_frames_do_not_change_the_output(switch):
    cfg = PolarTransformerConfig(**{**TINY, **switch})
    torch.manual_seed(0)
    model = PolarTransformer(cfg).eval()
    frames, t, d, mask = _inputs(cfg)
    a = model(frames, t, d, mask)
    frames2, t2 = frames.clone(), t.clone()
    frames2[~mask] = 5.0 * torch.randn_like(frames2[~mask])
    t2[~mask] = 0.37
    b = model(frames2, t2, d, mask)
    torch.testing.assert_close(a["elevation_deg"][mask], b["elevation_deg"][mask])
    torch.testing.assert_close(a["vector"], b["vector"])
    # ...whereas a present frame does change it (the test can fail).
    frames2[0, 0] += 1.0
    assert not torch.allclose(model(frames2, t2, d, mask)["elevation_deg"][0, 0], a["elevation_deg"][0, 0])


def test_day_of_year_switch_removes_its_influence():
    cfg = PolarTransformerConfig(**TINY, use_day_of_year=False)
    torch.manual_seed(0)
    model = PolarTransformer(cfg).eval()
    frames, t, d, mask = _inputs(cfg)
    torch.testing.assert_close(model(frames, t, d, mask)["vector"], model(frames, t, d + 0.3, mask)["vector"])


def test_more_samples_than_slots_is_refused():
    cfg = PolarTransformerConfig(**TINY)
    frames, t, d, mask = _inputs(PolarTransformerConfig(**{**TINY, "seq_len": 32}))
    with pytest.raises(ValueError, match="subsample"):
        PolarTransformer(cfg)(frames, t, d, mask)


def test_encode_time_is_continuous_across_utc_midnight():
    # 2025-03-01T20:00Z + 0..8 h: crosses 00:00 UTC; t̃ keeps increasing past 1.
    t0 = np.datetime64("2025-03-01T20:00:00").astype("datetime64[s]").astype(np.int64)
    utc = t0 + np.arange(9) * 3600.0
    t, d = encode_time(utc, np.ones(9, bool))
    np.testing.assert_allclose(t, (20 + np.arange(9)) / 24.0, rtol=1e-6)
    assert d == pytest.approx(59 / 365)  # 1 March 2025 is day index 59 of a 365-day year
    # Only present frames define the reference midnight.
    m = np.ones(9, bool)
    m[:5] = False
    t2, d2 = encode_time(utc, m)
    assert t2[5] == pytest.approx(1 / 24.0) and d2 == pytest.approx(60 / 365) and t2[0] == 0


def test_trajectory_dropout_removes_one_contiguous_span():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = trajectory_dropout(np.ones(64, bool), rng, p=1.0)
        gone = np.nonzero(~m)[0]
        assert 6 <= gone.size <= 39 and m.sum() >= 8
        assert np.all(np.diff(gone) == 1)
    assert trajectory_dropout(np.ones(64, bool), rng, p=0.0).all()


def test_fit_length_subsamples_and_pads():
    seq = {"frames": np.arange(100, dtype=np.float32)[:, None, None, None] * np.ones((1, 3, 2, 2), np.float32),
           "utc_s": np.arange(100.0), "mask": np.ones(100, bool), "elevation_deg": np.zeros(100, np.float32)}
    short = fit_length(seq, 64)
    assert short["frames"].shape[0] == 64 and short["utc_s"][0] == 0 and short["utc_s"][-1] == 99
    assert np.all(np.diff(short["utc_s"]) > 0)
    long = fit_length({k: v[:10] for k, v in seq.items()}, 64)
    assert long["mask"].sum() == 10 and long["frames"].shape[0] == 64 and not long["mask"][10:].any()


def test_tiny_model_overfits_a_handful_of_sequences():
    """The paper's loss (λ·MSE + λ·(1 − ⟨ĉ, c⟩)) falls at least 10× on 4 memorised sequences."""
    stream = AnalyticSequenceStream(AnalyticStreamConfig(n_frames=16, image_size=32), seed=11)
    it = stream.iter_stream()
    batch = collate([to_sample(next(it), 16) for _ in range(4)])
    cfg = PolarTransformerConfig(**TINY)
    torch.manual_seed(0)
    model = PolarTransformer(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)

    def paper_loss():
        p = polar_loss(model(batch["frames"], batch["t_day"], batch["doy"], batch["mask"]),
                       batch["elevation_deg"], batch["vector"], batch["mask"])
        return p, float(p["elev_mse"] + p["geo"])

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a tiny model on shared cores runs fastest on one thread
    first = paper_loss()[1]
    for _ in range(120):
        p, _ = paper_loss()
        opt.zero_grad()
        p["loss"].backward()
        opt.step()
    last = paper_loss()[1]
    torch.set_num_threads(threads)
    assert last < first / 10, (first, last)
