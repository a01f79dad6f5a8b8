"""learned.infer: a checkpoint on a sequence folder; subsampling, resizing and refusals say so."""

import json

import numpy as np
import pytest
import torch

from formats import InputError
from learned.analytic_stream import AnalyticSequenceStream, AnalyticStreamConfig
from learned.checkpoint import CheckpointError, save_checkpoint
from learned.infer import predict_arrays, predict_sequence
from learned.model import PolarTransformer, PolarTransformerConfig
from synth import write_synth_sequence

TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    seq = next(AnalyticSequenceStream(AnalyticStreamConfig(n_frames=24, image_size=32), seed=5).iter_stream())
    root = tmp_path_factory.mktemp("seq")
    write_synth_sequence(root, seq)
    return root, seq


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.manual_seed(0)
    model = PolarTransformer(PolarTransformerConfig(**TINY)).eval()
    path = tmp_path_factory.mktemp("ck") / "tiny"
    save_checkpoint(path, model)
    return path, model


def test_folder_prediction_subsamples_resizes_and_solves(folder, ckpt):
    root, seq = folder
    path, model = ckpt
    est = predict_sequence(root, path)
    assert est.elevation_deg.shape == est.sigma_deg.shape == (16,) and est.utc.shape == (16,)
    assert est.frame_index[0] == 0 and est.frame_index[-1] == 23 and np.all(np.diff(est.frame_index) > 0)
    assert any("24 frames: subsampled" in n for n in est.notes)
    assert any("32×32 frames: area-averaged to the model's 16×16" in n for n in est.notes)
    assert -90 <= est.head_lat_deg <= 90 and -180 <= est.head_lon_deg <= 180
    assert est.geolocation is not None and est.geolocation.n_samples == 16
    # Same numbers as the model run directly on those frames (the folder round trip changes nothing material).
    direct = predict_arrays(model, seq["frames"][est.frame_index], seq["utc_s"][est.frame_index])
    np.testing.assert_allclose(est.elevation_deg, direct["elevation_deg"], atol=0.05)


def test_truth_is_not_read(folder, ckpt, tmp_path):
    root, _ = folder
    path, _ = ckpt
    a = predict_sequence(root, path, solve=False)
    meta = json.loads((root / "sequence.json").read_text())
    meta["truth"] = {"lat": -60.0, "lon": 100.0}
    import shutil

    other = tmp_path / "seq"
    shutil.copytree(root, other)
    (other / "sequence.json").write_text(json.dumps(meta))
    b = predict_sequence(other, path, solve=False)
    assert a.head_lat_deg == b.head_lat_deg and np.array_equal(a.elevation_deg, b.elevation_deg)


def test_missing_checkpoint_and_odd_camera_are_refused(folder, ckpt, tmp_path):
    root, _ = folder
    with pytest.raises(CheckpointError, match="not found"):
        predict_sequence(root, tmp_path / "nope.safetensors")
    meta = json.loads((root / "sequence.json").read_text())
    meta["camera"]["cx"] = 10.0
    import shutil

    other = tmp_path / "off"
    shutil.copytree(root, other)
    (other / "sequence.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="not the centred"):
        predict_sequence(other, ckpt[0])
