"""learned._synth_source: site splits for training/validation, and the cheaper small-frame rotation path."""

import numpy as np
import pytest

from formats import InputError
from formats.library import LibraryChunk, write_library
from learned._synth_source import synth_streams
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes
from scenes.worlds import WORLD_FIELDS, World
from synth import SequenceStream, SynthConfig, aop3_from_stokes, rotate_aop3

SITES = ["kona", "champaign", "lake_ohrid"]


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Three sites, each covering 1–86° of elevation, 32×32 analytic frames."""
    rng = np.random.default_rng(0)
    el = np.tile(np.arange(1.0, 86.0, 1.0), 3)
    site = np.repeat(np.arange(3), el.size // 3)
    az, hd = rng.uniform(0, 360, el.size), rng.uniform(0, 360, el.size)
    S = np.asarray(single_scattering_stokes(el, az - hd, FisheyeCamera.square(32), particle_fraction=0.99,
                                            particle_g=0.92, particle_p_max=0.5))
    n = el.size
    meta = {"site_index": site, "utc_s": np.zeros(n), "lat": np.zeros(n), "lon": np.zeros(n),
            "sun_elevation_deg": el, "sun_azimuth_deg": az, "heading_deg": hd, "world_id": site,
            "clip_id": np.arange(n)}
    chunk = LibraryChunk(frames=aop3_from_stokes(S), meta=meta, sites=SITES,
                         worlds=np.stack([World(visibility_m=v).to_vector() for v in (1.0, 0.5, 12.0)]),
                         world_fields=list(WORLD_FIELDS))
    return write_library(tmp_path_factory.mktemp("lib") / "lib.h5", chunk)


def _sites(stream, n=4):
    it = stream.iter_stream()
    got = set()
    for _ in range(n):
        s = next(it)
        got |= set(s["site_index"][s["mask"]].tolist())
    return {SITES[i] for i in got}


def test_excluded_and_validation_sites_are_split(library):
    data = {"libraries": [str(library)], "exclude_sites": ["kona"], "val_sites": ["lake_ohrid"]}
    train, val = synth_streams(data, 64, seed=0)
    assert _sites(train) == {"champaign"} and _sites(val) == {"lake_ohrid"}
    with pytest.raises(InputError, match="unknown site"):
        synth_streams({**data, "val_sites": ["atlantis"]}, 64, 0)
    with pytest.raises(InputError, match="also excluded"):
        synth_streams({**data, "val_sites": ["kona"]}, 64, 0)


def test_small_frames_match_rotating_first(library):
    """The adaptor = area-average then rotate; ≈ rotate then area-average (the synthesizer's order)."""
    small, _ = synth_streams({"libraries": [str(library)]}, 64, seed=3, image_size=16)
    a = next(small.iter_stream())
    raw = next(SequenceStream([str(library)], SynthConfig(n_samples=64, rotate=False), seed=3).iter_stream())
    m = raw["mask"]
    down = lambda f: f.reshape(len(f), 3, 16, 2, 16, 2).mean(axis=(3, 5))  # noqa: E731
    first_down = down(raw["frames"])
    first_down[m] = rotate_aop3(first_down[m], raw["rotation_deg"][m])
    np.testing.assert_array_equal(a["frames"], first_down)
    first_rot = raw["frames"].copy()
    first_rot[m] = rotate_aop3(first_rot[m], raw["rotation_deg"][m])
    b = down(first_rot)
    th = lambda f: 0.5 * np.arctan2(f[:, 1], f[:, 0])  # noqa: E731
    fa, fb = a["frames"][m], b[m]
    ok = (np.hypot(fa[:, 0], fa[:, 1]) > 0.8) & (np.hypot(fb[:, 0], fb[:, 1]) > 0.8)
    d = np.degrees(np.angle(np.exp(2j * (th(fa) - th(fb)))) / 2)[ok]
    assert ok.sum() > 1000 and np.median(np.abs(d)) < 2.0 and np.sqrt(np.mean(d ** 2)) < 8.0, \
        (ok.sum(), np.median(np.abs(d)), np.sqrt(np.mean(d ** 2)))


def test_training_on_a_library_excludes_the_held_out_site(library, tmp_path):
    from learned.checkpoint import read_meta
    from learned.train import run_training

    tiny = {"seq_len": 64, "image_size": 16, "cnn_channels": (8, 16), "d_model": 32, "n_layers": 1, "n_heads": 2}
    data = {"source": "synth", "libraries": [str(library)], "exclude_sites": ["kona"], "val_sites": ["lake_ohrid"]}
    s = run_training(tmp_path / "run", model_overrides=tiny, data=data, progress=False,
                     train_options=dict(steps=2, batch_size=2, warmup_steps=1, val_every=2, val_sequences=2))
    assert s["steps"] == 2 and np.isfinite(s["val_rmse_deg"])
    prov = read_meta(tmp_path / "run" / "final")["provenance"]
    assert prov["data"]["exclude_sites"] == ["kona"] and prov["git_commit"]
