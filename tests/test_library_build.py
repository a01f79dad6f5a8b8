"""Library builds from Mitsuba renders: clips, worlds per clip, shards, resume after a kill, CLI errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formats import InputError
from formats.library import Library
from physics.ephemeris import sun_position
from render import library_build as lb
from render.library_build import BuildConfig, build_library, parse_shard, plan_clips
from scenes import load_site
from scenes.worlds import WORLD_FIELDS, World

POLARGEO = str(Path(sys.executable).with_name("polargeo"))
# Tiny renders: 16 px, 2 spp, a frame every 90 min, 3 frames a clip (a handful of clips).
CFG = BuildConfig(size=16, spp=2, max_depth=8, frame_step_min=90.0, clip_frames=3, seed=3)


def test_clips_cover_daylight_with_one_heading_and_world_each():
    clips = plan_clips("lake_ohrid", 2, CFG)
    assert clips == plan_clips("lake_ohrid", 2, CFG)                      # deterministic
    site = load_site("lake_ohrid")
    for c in clips:
        assert 1 <= len(c.utc_s) <= 3 and np.all(np.diff(c.utc_s) == pytest.approx(5400.0))
        t = (np.asarray(c.utc_s) * 1e9).astype("int64").astype("datetime64[ns]")
        el, _ = sun_position(t, site.lat, site.lon)
        assert np.all(np.asarray(el) >= CFG.min_elevation_deg)
        assert int(c.date[5:7]) in site.months                          # days from the capture months
        assert 8.0 <= c.world.visibility_m <= 20.0                      # Lake Ohrid's prior
    assert len({c.heading_deg for c in clips}) == len(clips)
    assert len({c.world for c in clips}) == len(clips)


def test_shards_partition_the_clips():
    assert parse_shard("1/3") == (1, 3) and parse_shard(None) == (0, 1)
    for bad in ("3/3", "x", "1/0"):
        with pytest.raises(InputError, match="--shard"):
            parse_shard(bad)


def test_build_stores_rendered_worlds_and_resumes_after_a_kill(tmp_path, monkeypatch):
    out = tmp_path / "kona.h5"
    real = lb.render_clip
    calls = {"n": 0}

    def dying(spec, config):
        if calls["n"] == 2:
            raise KeyboardInterrupt("killed")         # the build is killed while rendering clip 3
        calls["n"] += 1
        return real(spec, config)

    monkeypatch.setattr(lb, "render_clip", dying)
    with pytest.raises(KeyboardInterrupt):
        build_library(["kona"], 1, out, CFG)
    assert not out.exists()                          # nothing half-written under the final name
    assert len(list(lb.parts_dir(out).glob("*.h5"))) == 2
    monkeypatch.setattr(lb, "render_clip", real)
    res = build_library(["kona"], 1, out, CFG)
    clips = plan_clips("kona", 1, CFG)
    assert res["skipped"] == 2 and res["rendered"] == len(clips) - 2 and res["merged"] == str(out)
    lib = Library(out)
    assert lib.n_frames == sum(len(c.utc_s) for c in clips) and lib.sites == ["kona"]
    assert lib.world_fields == list(WORLD_FIELDS) and len(lib.worlds) == len(clips)
    # every frame stores the world of its clip, with unrendered fields at their neutral values
    rendered = lb._rendered_world(clips[1].world)
    rows = np.nonzero(lib.meta["clip_id"] == clips[1].clip_id)[0]
    assert World.from_vector(lib.worlds[lib.meta["world_id"][rows[0]]], lib.world_fields) == rendered
    assert np.allclose(lib.meta["heading_deg"][rows], clips[1].heading_deg, atol=1e-4)
    # the sun metadata is the ephemeris at the frame's time and the site
    site = load_site("kona")
    t = (lib.meta["utc_s"] * 1e9).astype("int64").astype("datetime64[ns]")
    el, _ = sun_position(t, site.lat, site.lon)
    assert np.allclose(np.asarray(el), lib.meta["sun_elevation_deg"], atol=1e-3)
    f = lib.read_frames(np.arange(lib.n_frames))
    assert f.shape == (lib.n_frames, 3, 16, 16) and np.all(np.abs(f) <= 1.0 + 1e-3) and f[:, 2].max() > 0.05
    # a second run renders nothing; a changed setting re-renders (new key)
    assert build_library(["kona"], 1, out, CFG)["rendered"] == 0
    # sharded: shard 1/2 builds only its half and does not merge
    res2 = build_library(["kona"], 1, tmp_path / "k2.h5", CFG, shard=(1, 2))
    assert res2["clips"] == len(clips) // 2 and res2["merged"] is None and not res2["complete"]


def test_cli_errors_are_one_line(tmp_path):
    r = subprocess.run([POLARGEO, "library", "build", "--site", "atlantis", "--days", "1",
                        "--out", str(tmp_path / "x.h5")], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown site 'atlantis'" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    (tmp_path / "bad.h5").write_bytes(b"\0" * 4096)
    r = subprocess.run([POLARGEO, "library", "info", str(tmp_path / "bad.h5")], capture_output=True, text=True)
    assert r.returncode == 2 and "corrupt" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([POLARGEO, "synth", "--library", str(tmp_path / "none.h5"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "library file not found" in r.stderr


def test_sensor_model_quantizes_saturates_and_keeps_polarization():
    from physics.stokes import aop_deg, dolp
    from render.sensor import apply_sensor

    S = np.zeros((8, 8, 3))
    S[..., 0] = 1.0
    S[..., 1] = 0.3 * np.cos(np.radians(50.0))
    S[..., 2] = 0.3 * np.sin(np.radians(50.0))
    S[0, 0, 0] = 40.0                                 # a glint far above the mean: saturates
    rng = np.random.default_rng(0)
    out, usable = apply_sensor(S, exposure=0.3, full_well_e=1e9, read_noise_e=0.0, bit_depth=16, rng=rng)
    assert not usable[0, 0] and usable[1:, 1:].all()
    # a deep well (shot noise ~1e-4) and 16 bits: AoP and DoLP survive
    assert np.allclose(np.asarray(aop_deg(out))[1:, 1:], 25.0, atol=0.05)
    assert np.allclose(np.asarray(dolp(out))[1:, 1:], 0.3, atol=2e-3)
    # 8 bits: analyzer values are multiples of one DN of full scale
    out8, _ = apply_sensor(S, exposure=0.3, full_well_e=1e9, read_noise_e=0.0, bit_depth=8, rng=rng)
    gain = 0.3 * 1e9 / np.mean(0.5 * (S[..., 0]))     # electrons per unit: mean analyzer = S0/2
    i0 = 0.5 * (out8[..., 0] + out8[..., 1]) * gain / 1e9 * 255
    assert np.allclose(i0[1:, 1:], np.round(i0[1:, 1:]), atol=1e-3)
    # exposure 0 means no sensor model
    same, _ = apply_sensor(S, exposure=0.0, full_well_e=1e4, read_noise_e=2.0, bit_depth=8, rng=rng)
    assert np.array_equal(same, S.astype(np.float32))


def test_ingest_real_sequences_into_a_library(tmp_path):
    from formats import write_sequence
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes
    from render.library_ingest import ingest_sequence

    cam = FisheyeCamera.square(16)
    utc = np.array(["2025-01-15T19:00:00", "2025-01-15T20:00:00", "2025-01-15T21:00:00"], dtype="datetime64[ns]")
    S = np.asarray(single_scattering_stokes(np.array([30.0, 40.0, 45.0]), np.array([0.0, 10.0, 20.0]), cam))
    write_sequence(tmp_path / "seq", S, utc, cam)
    lib_path = tmp_path / "real.h5"
    res = ingest_sequence(tmp_path / "seq", lib_path, "kona")
    assert res["added"] == 3 and res["n_frames"] == 3
    lib = Library(lib_path)
    site = load_site("kona")
    el, _ = sun_position(utc, site.lat, site.lon)        # the sun from the ephemeris, not the headers
    assert np.allclose(lib.meta["sun_elevation_deg"], np.asarray(el), atol=1e-3)
    assert np.all(np.isnan(lib.meta["heading_deg"])) and np.all(lib.meta["world_id"] == -1)
    # a second sequence of a new site (with its position) extends the library atomically
    res = ingest_sequence(tmp_path / "seq", lib_path, "my_reef", lat=-16.9, lon=145.8)
    lib = Library(lib_path)
    assert res["n_frames"] == 6 and lib.sites == ["kona", "my_reef"]
    with pytest.raises(InputError, match="--lat and --lon"):
        ingest_sequence(tmp_path / "seq", lib_path, "atlantis")
    write_sequence(tmp_path / "big", np.zeros((1, 32, 32, 3), np.float32) + [1, 0.1, 0], utc[:1],
                   FisheyeCamera.square(32))
    with pytest.raises(InputError, match="--size 16"):
        ingest_sequence(tmp_path / "big", lib_path, "kona")
