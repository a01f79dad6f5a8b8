"""learned.calibration: the σ map fitted by maximum likelihood, stored in the JSON sidecar, applied on load."""

import json

import numpy as np
import pytest
import torch

from learned.calibration import SigmaCalibration, calibrate_checkpoint, fit_sigma_calibration, z_summary
from learned.checkpoint import CheckpointError, excluded_sites, read_meta, save_checkpoint
from learned.infer import load_model, predict_arrays
from learned.model import PolarTransformer, PolarTransformerConfig
from test_learned_synth_source import library  # noqa: F401  (the three-site analytic library fixture)

TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


def _draws(scale, floor, n=20_000, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.3, 3.0, n)                         # raw σ spread over a decade
    true = np.sqrt((scale * s) ** 2 + floor ** 2)
    return rng.standard_normal(n) * true, s


def test_the_fitted_map_recovers_a_known_scale_and_floor():
    e, s = _draws(3.0, 0.0)
    cal = fit_sigma_calibration(e, s)
    assert cal.scale == pytest.approx(3.0, rel=0.03) and cal.floor_deg < 0.3
    e, s = _draws(1.5, 2.0, seed=1)
    cal = fit_sigma_calibration(e, s)
    assert cal.scale == pytest.approx(1.5, rel=0.1) and cal.floor_deg == pytest.approx(2.0, rel=0.1)


def test_calibrated_z_scores_have_unit_spread_on_their_own_data():
    e, s = _draws(2.5, 0.0, seed=2)
    before = z_summary(e, s)
    assert before["z_rms"] == pytest.approx(2.5, rel=0.03)
    cal = fit_sigma_calibration(e, s, floor=False)
    after = z_summary(e, cal.apply(s))
    assert after["z_rms"] == pytest.approx(1.0, abs=1e-9)       # the closed form's defining property
    assert after["nll"] < before["nll"]
    assert after["within_1sigma"] == pytest.approx(0.683, abs=0.02)


def test_identity_and_bad_input():
    s = np.array([0.5, 1.0, 4.0])
    np.testing.assert_allclose(SigmaCalibration().apply(s), s)
    assert SigmaCalibration.from_meta({}) is None
    with pytest.raises(ValueError):
        SigmaCalibration.from_meta({"sigma_calibration": {"scale": -1.0}})
    with pytest.raises(ValueError):
        fit_sigma_calibration([1.0], [1.0])
    with pytest.raises(ValueError):
        fit_sigma_calibration([1.0, 2.0], [1.0, 0.0])


@pytest.fixture()
def ckpt(tmp_path):
    torch.manual_seed(0)
    model = PolarTransformer(PolarTransformerConfig(**TINY)).eval()
    return save_checkpoint(tmp_path / "tiny", model,
                           provenance={"data": {"source": "synth", "exclude_sites": ["kona"]}})


def _inputs():
    rng = np.random.default_rng(0)
    frames = rng.uniform(-1, 1, (10, 3, 16, 16)).astype(np.float32)
    utc = 1.75e9 + np.arange(10) * 1800.0
    return frames, utc


def test_a_checkpoint_without_calibration_loads_with_raw_sigma(ckpt):
    model, _ = load_model(ckpt)
    assert model.sigma_calibration is None
    p, raw = predict_arrays(model, *_inputs()), predict_arrays(model, *_inputs(), calibrated=False)
    np.testing.assert_array_equal(p["sigma_deg"], raw["sigma_deg"])


def test_a_stored_calibration_is_applied_and_leaves_the_weights_valid(ckpt):
    j = ckpt.with_suffix(".json")
    w_before = ckpt.read_bytes()
    doc = json.loads(j.read_text())
    doc["sigma_calibration"] = {"scale": 3.0, "floor_deg": 0.5}
    j.write_text(json.dumps(doc))
    read_meta(ckpt)                                   # the weights' SHA-256 still matches
    assert ckpt.read_bytes() == w_before
    model, _ = load_model(ckpt)
    p, raw = predict_arrays(model, *_inputs()), predict_arrays(model, *_inputs(), calibrated=False)
    np.testing.assert_allclose(p["sigma_deg"], np.sqrt((3.0 * raw["sigma_deg"]) ** 2 + 0.25))
    np.testing.assert_array_equal(p["elevation_deg"], raw["elevation_deg"])
    doc["sigma_calibration"] = {"scale": 0.0}
    j.write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="scale"):
        load_model(ckpt)


def test_excluded_sites_are_those_every_library_stage_excluded():
    meta = {"provenance": {"data": {"source": "synth", "exclude_sites": ["a", "b"]},
                           "init_provenance": {"data": {"source": "analytic"}}}}
    assert excluded_sites(meta) == {"a", "b"}
    meta["provenance"]["init_provenance"] = {"data": {"source": "synth", "exclude_sites": ["b"]}}
    assert excluded_sites(meta) == {"b"}                 # the earlier stage saw a
    assert excluded_sites({"provenance": {"data": {"source": "analytic"}}}) == set()


def test_calibrating_on_a_library_writes_only_the_json(ckpt, library):  # noqa: F811
    lib = library
    w_before = ckpt.read_bytes()
    rec = calibrate_checkpoint(ckpt, [lib], n=3, seed=5)
    assert rec["fit"]["exclude_sites"] == ["kona"] and rec["fit"]["n_samples"] > 0
    assert rec["fit"]["after"]["nll"] <= rec["fit"]["before"]["nll"] + 1e-9
    assert ckpt.read_bytes() == w_before
    assert read_meta(ckpt)["sigma_calibration"]["scale"] == pytest.approx(rec["scale"])
    assert load_model(ckpt)[0].sigma_calibration == SigmaCalibration(rec["scale"], rec["floor_deg"])
