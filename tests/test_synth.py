"""The splice synthesizer: aop3, exact rotation, 5-nearest picks, held-out sites, streams, folders."""

import numpy as np
import pytest

from formats import InputError, read_frame, read_sequence
from formats.library import LibraryChunk, write_library
from physics.ephemeris import sun_position
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes
from physics.stokes import aop_deg, dolp
from scenes.worlds import WORLD_FIELDS, World
from synth import (FramePool, SequenceStream, SynthConfig, aop3_from_stokes, plan_block, rotate_aop3,
                   stokes_from_aop3, write_synth_sequence)

WATER = dict(particle_fraction=0.99, particle_g=0.92, particle_p_max=0.5)


def _analytic(el, rel_heading, size):
    """aop3 of the analytic single-scattering model (an independent stand-in for renders)."""
    S = np.asarray(single_scattering_stokes(np.asarray(el), np.asarray(rel_heading), FisheyeCamera.square(size),
                                            **WATER))
    return aop3_from_stokes(S)


def _theta(a):
    return 0.5 * np.arctan2(a[..., 1, :, :], a[..., 0, :, :])


def _aop_rms_deg(a, b):
    m = (a[..., 2, :, :] > 0) & (b[..., 2, :, :] > 0)
    d = np.angle(np.exp(2j * (_theta(a) - _theta(b)))) / 2
    return float(np.degrees(np.sqrt(np.mean(d[m] ** 2))))


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Three sites; lake_ohrid alone holds the frames above 60°, kona and champaign 1–60°."""
    rng = np.random.default_rng(0)
    parts = []
    for s, (lo, hi, step) in enumerate([(1.0, 60.0, 0.5), (1.2, 60.0, 0.5), (60.5, 86.0, 0.5)]):
        el = np.arange(lo, hi, step)
        heading = rng.uniform(0, 360, len(el))
        az = rng.uniform(0, 360, len(el))
        parts.append((s, el, az, heading))
    el = np.concatenate([p[1] for p in parts])
    az = np.concatenate([p[2] for p in parts])
    hd = np.concatenate([p[3] for p in parts])
    site = np.concatenate([np.full(len(p[1]), p[0]) for p in parts])
    n = len(el)
    frames = _analytic(el, az - hd, 16)
    meta = {"site_index": site, "utc_s": np.zeros(n), "lat": np.zeros(n), "lon": np.zeros(n),
            "sun_elevation_deg": el, "sun_azimuth_deg": az, "heading_deg": hd, "world_id": site,
            "clip_id": np.arange(n)}
    chunk = LibraryChunk(frames=frames, meta=meta, sites=["kona", "champaign", "lake_ohrid"],
                         worlds=np.stack([World(visibility_m=v).to_vector() for v in (1.0, 0.5, 12.0)]),
                         world_fields=list(WORLD_FIELDS))
    return write_library(tmp_path_factory.mktemp("lib") / "analytic.h5", chunk)


def test_aop3_of_a_linear_polarizer_and_back():
    # A polarizer at θ = 30° (from +x toward +y) with DoLP 0.4: aop3 = (cos 60°, sin 60°, 0.4).
    S = np.zeros((4, 4, 3), np.float32)
    S[..., 0], S[..., 1], S[..., 2] = 1.0, 0.4 * np.cos(np.radians(60)), 0.4 * np.sin(np.radians(60))
    a = aop3_from_stokes(S)
    assert np.allclose(a[:, 1, 1], [0.5, np.sqrt(3) / 2, 0.4], atol=1e-6)
    back = stokes_from_aop3(a)
    inside = back[..., 0] > 0
    assert np.allclose(np.asarray(aop_deg(back))[inside], 30.0, atol=1e-4)
    assert np.allclose(np.asarray(dolp(back))[inside], 0.4, atol=1e-6)
    S[0, 0] = 0.0                                  # undefined pixels are zero
    assert np.all(aop3_from_stokes(S)[:, 0, 0] == 0)


def test_rotation_equals_rendering_at_the_rotated_heading():
    # Heading h → h + Δ is sun heading (az − h) → (az − h − Δ) in the analytic model.
    a = _analytic(35.0, 20.0, 32)
    for delta in (90.0, 180.0, -90.0):               # pixel permutations: exact
        assert _aop_rms_deg(rotate_aop3(a, delta), _analytic(35.0, 20.0 - delta, 32)) < 1e-3
    # Other angles resample bilinearly: interpolation error, largest near the neutral points
    # where the AoP turns fast (regression snapshot: 0.36–0.9° RMS at 32 px, 0.3–0.45° at 64 px).
    a64 = _analytic(35.0, 20.0, 64)
    for delta in (13.0, 77.5, -140.0):
        e32 = _aop_rms_deg(rotate_aop3(a, delta), _analytic(35.0, 20.0 - delta, 32))
        e64 = _aop_rms_deg(rotate_aop3(a64, delta), _analytic(35.0, 20.0 - delta, 64))
        assert e32 < 1.5 and e64 < 0.8
    # a wrong sign (rotating the other way) is far off: the test can fail
    assert _aop_rms_deg(rotate_aop3(a, 40.0), _analytic(35.0, 20.0 + 40.0, 32)) > 5.0
    many = rotate_aop3(np.stack([a, a]), [90.0, 180.0])
    assert many.shape == (2, 3, 32, 32) and np.allclose(many[1], rotate_aop3(a, 180.0))


def test_nearest_picks_among_the_five_nearest(library):
    from formats.library import Library

    pool = FramePool([Library(library)])
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 90.0, 400)
    idx, gap = pool.nearest(t, rng, 5)
    el = pool.elevation_deg
    for ti, i, g in zip(t, idx, gap):
        d = np.abs(el - ti)                           # brute force over every frame
        fifth = np.sort(d)[4]
        assert abs(el[i] - ti) <= fifth + 1e-9 and g == pytest.approx(d.min())
    # over many draws every one of the five nearest is used (a uniform pick)
    idx, _ = pool.nearest(np.full(2000, 30.1), rng, 5)
    assert len(np.unique(idx)) == 5


def test_held_out_site_never_contributes_across_ranks_and_workers(library):
    cfg = SynthConfig(exclude_sites=("lake_ohrid",), max_gap_deg=1.0, min_present=8, locations_per_block=2)
    st = SequenceStream([library], cfg, seed=5)
    held = st.sites.index("lake_ohrid")
    assert not np.isin(held, st.pool.site_index[st.pool.allowed])      # frame-index level
    seen_high = False
    for rank in range(2):
        for worker in range(2):
            for seq in st.take(12, rank=rank, world_size=2, worker=worker, num_workers=2):
                assert held not in seq["site_index"]
                assert np.all(seq["site_index"][~seq["mask"]] == -1)
                seen_high |= bool(np.any(seq["elevation_deg"] > 62.0))
                # only the held-out site has frames above 60.5°: those samples are masked, not filled
                assert not np.any(seq["mask"] & (seq["elevation_deg"] > 61.0))
    assert seen_high
    # without the exclusion the high samples are filled from lake_ohrid
    st2 = SequenceStream([library], SynthConfig(max_gap_deg=1.0, min_present=8), seed=5)
    assert any(held in s["site_index"] for s in st2.take(20))


def test_streams_are_distinct_and_reproducible(library):
    st = SequenceStream([library], SynthConfig(max_gap_deg=2.0, min_present=8, locations_per_block=2), seed=1)
    firsts = {}
    for rank, worker in [(0, 0), (0, 1), (1, 0), (1, 1)]:
        s = st.take(2, rank=rank, world_size=2, worker=worker, num_workers=2)
        firsts[(rank, worker)] = (s[0]["lat"], s[0]["lon"], s[1]["utc_s"][5])
    assert len(set(firsts.values())) == 4
    again = st.take(2, rank=1, world_size=2, worker=0, num_workers=2)
    assert (again[0]["lat"], again[0]["lon"], again[1]["utc_s"][5]) == firsts[(1, 0)]
    other = SequenceStream([library], st.config, seed=2).take(1, rank=1, world_size=2, worker=0, num_workers=2)
    assert other[0]["lat"] != firsts[(1, 0)][0]
    with pytest.raises(InputError, match="rank"):
        next(st.iter_stream(rank=2, world_size=2))


def test_sequence_dict_follows_the_interface(library):
    st = SequenceStream([library], SynthConfig(max_gap_deg=2.0, min_present=8), seed=3)
    s = st.take(1)[0]
    assert s["frames"].shape == (64, 3, 16, 16) and s["frames"].dtype == np.float32
    assert s["utc_s"].dtype == np.float64 and s["mask"].dtype == bool and s["elevation_deg"].dtype == np.float32
    assert s["site_index"].dtype == np.int16 and s["world_id"].dtype == np.int32
    assert np.all(np.diff(s["utc_s"]) > 0) and 0 <= s["day_of_year"] < 366
    assert np.all(s["frames"][~s["mask"]] == 0)
    # the target elevation is the ephemeris at (utc, lat, lon): an independent evaluation
    t = (s["utc_s"] * 1e9).astype("int64").astype("datetime64[ns]")
    el, _ = sun_position(t, s["lat"], s["lon"])
    assert np.allclose(np.asarray(el), s["elevation_deg"], atol=1e-3)
    # the sequence is reproducible from its seed and row: each present frame is its library
    # frame rotated by the recorded angle
    plan = st.plan(s["seed"])
    row = s["block_row"]
    assert np.array_equal(plan.mask[row], s["mask"]) and plan.lat[row] == s["lat"]
    for i in np.nonzero(s["mask"])[0][::9]:
        want = rotate_aop3(st.pool.read([plan.frame[row][i]])[0], plan.rotation_deg[row][i])
        assert np.allclose(s["frames"][i], want, atol=1e-6)
        assert s["site_index"][i] == st.pool.site_index[plan.frame[row][i]]


def test_no_frame_near_the_requested_elevation_is_named(library):
    cfg = SynthConfig(exclude_sites=("lake_ohrid",), max_gap_deg=1.0, on_gap="error", region=(-5, 5, 0, 10))
    st = SequenceStream([library], cfg, seed=0)
    with pytest.raises(InputError) as e:
        st.take(1)
    msg = str(e.value)
    assert "no frame within 1° of the requested sun elevation" in msg and "library covers 1.0°–59.7°" in msg and "-0°" not in msg
    assert "\n" not in msg
    # a library that covers too little of any day: the stream says so instead of spinning
    narrow = SequenceStream([library], SynthConfig(exclude_sites=("kona", "champaign"), min_present=40,
                                                   region=(50, 60, 0, 10)), seed=0)
    with pytest.raises(InputError, match="covers only 60.5°–85.5°"):
        narrow.take(1)
    with pytest.raises(InputError, match="unknown site"):
        SequenceStream([library], SynthConfig(exclude_sites=("atlantis",)))


def test_region_and_partial_arcs(library):
    from formats.library import Library

    pool = FramePool([Library(library)])
    cfg = SynthConfig(region=(10.0, 20.0, -30.0, -20.0), arcs=("morning", "afternoon"), arc_weights=(1, 1),
                      max_gap_deg=2.0, min_present=8)
    plan = plan_block(pool, cfg, np.random.default_rng(0), 4)
    assert np.all((plan.lat >= 10) & (plan.lat <= 20) & (plan.lon >= -30) & (plan.lon <= -20))
    de = np.diff(plan.elevation_deg, axis=1)
    morning = plan.arc == "morning"
    assert morning.any() and (~morning).any()
    assert np.all(de[morning][:, :-1] > -1e-6) and np.all(de[~morning][:, 1:] < 1e-6)   # rising / setting


def test_written_folder_reads_back(library, tmp_path):
    st = SequenceStream([library], SynthConfig(max_gap_deg=2.0, min_present=8, dropout=0.2), seed=4)
    s = st.take(1)[0]
    path = write_synth_sequence(tmp_path / "seq", s, st.sites)
    seq = read_sequence(tmp_path / "seq")
    assert len(seq) == int(s["mask"].sum()) and seq.truth == {"lat": s["lat"], "lon": s["lon"]}
    present = np.nonzero(s["mask"])[0]
    fr = read_frame(tmp_path / "seq" / seq.files[3])
    a = aop3_from_stokes(fr.stokes)
    assert _aop_rms_deg(a, s["frames"][present[3]]) < 1e-3
    assert np.allclose(a[2], s["frames"][present[3], 2], atol=1e-6)
    t_ms = (s["utc_s"][present] * 1e3).round().astype("int64")
    assert np.array_equal(seq.utc.astype("datetime64[ms]").astype("int64"), t_ms)
    assert path.name == "sequence.json"
