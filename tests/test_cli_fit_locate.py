"""``polargeo fit`` and ``polargeo locate`` end to end, and their bad-input errors.

The sequence is synthesized with the analytic model (physics/single_scattering.py)
at the sun positions of the fast ephemeris for a known place, and written with
formats.write_sequence, so the pipeline must find that place. The
Mitsuba world (multiple scattering) is the end-to-end run of tests/test_evaluate.py.
Subprocesses share a persistent JAX compilation cache, so only the first pays
the compile.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from physics.ephemeris import sun_position
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes
from formats import read_frame, write_frame, write_sequence
from test_geolocate import day_samples, geodesic_km

POLARGEO = Path(sys.executable).with_name("polargeo")
LAT, LON, DAY = -31.165, -64.323, "2025-01-15"     # Río Ceballos (scenes/sites.toml, assumed coordinates)
CAM = FisheyeCamera.square(64)
CAMERA_HEADING = 30.0


def synth_sequence(folder, n=32, night=(), lat=LAT, lon=LON, day=DAY):
    utc, _ = day_samples(lat, lon, day, n=n, min_elev=6.0)
    with jax.enable_x64(True):
        el, az = (np.asarray(x) for x in sun_position(utc, lat, lon))
    stokes = np.array(single_scattering_stokes(el, az - CAMERA_HEADING, CAM))
    stokes[list(night)] = 0.0
    attrs = [{"sun_elevation_deg": float(e), "sun_azimuth_deg": float(a), "heading_deg": CAMERA_HEADING,
              "lat": lat, "lon": lon, "water": "analytic", "renderer": "analytic"} for e, a in zip(el, az)]
    write_sequence(folder, stokes, utc, CAM, truth={"lat": lat, "lon": lon}, attrs=attrs)
    return Path(folder)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    return synth_sequence(tmp_path_factory.mktemp("seq") / "rio")


@pytest.fixture(scope="module")
def env(subprocess_jax_cache):
    e = dict(os.environ)
    e.update(JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(subprocess_jax_cache),
             JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    e.pop("POLARGEO_DEBUG", None)
    return e


def run(env, *args):
    return subprocess.run([str(POLARGEO), *map(str, args)], capture_output=True, text=True, env=env, timeout=600)


@pytest.fixture(scope="module")
def located(sequence, env, tmp_path_factory):
    """``polargeo locate SEQ --json --out estimate.geojson``: (process, printed, out folder)."""
    folder = tmp_path_factory.mktemp("out")
    p = run(env, "locate", sequence, "--method", "analytic", "--json", "--out", folder / "estimate.geojson")
    assert p.returncode == 0, p.stderr
    return p, json.loads(p.stdout), folder


def test_locate_writes_geojson_and_finds_the_place(located):
    p, printed, folder = located
    written = json.loads((folder / "estimate.geojson").read_text())
    assert printed == written
    assert [f.name for f in folder.iterdir()] == ["estimate.geojson"]   # atomic: no temporary left
    # RFC 7946: a Feature with a Point at [lon, lat].
    assert written["type"] == "Feature" and written["geometry"]["type"] == "Point"
    lon, lat = written["geometry"]["coordinates"]
    props = written["properties"]
    assert props["method"] == "analytic" and props["lat"] == lat and props["lon"] == lon
    assert {"sigma_ns_km", "sigma_ew_km", "error_km", "elevation_curve"} <= set(props)
    # Noise-free analytic frames: the frame fit is ~0.01°, the place within a few km (WGS84 geodesic).
    assert props["error_km"] == pytest.approx(geodesic_km(LAT, LON, lat, lon), rel=1e-9)
    assert props["error_km"] < 5.0 and props["elevation_rmse_deg"] < 0.05
    assert len(props["elevation_curve"]) == 32 and all(r["used"] for r in props["elevation_curve"])


def test_fit_prints_the_elevation_curve(sequence, env, located):
    p = run(env, "fit", sequence)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert lines[0].split(",")[:3] == ["utc", "elevation_deg", "sigma_deg"] and len(lines) == 33
    utc, _ = day_samples(LAT, LON, DAY, n=32, min_elev=6.0)
    with jax.enable_x64(True):
        truth = np.asarray(sun_position(utc, LAT, LON)[0])
    got = np.array([float(r.split(",")[1]) for r in lines[1:]])
    np.testing.assert_allclose(got, truth, atol=0.05)


@pytest.mark.slow
def test_fit_takes_frame_files(sequence, env, located):
    one = run(env, "fit", sequence / "frames" / "0005.exr", sequence / "frames" / "0006.exr", "--json")
    assert one.returncode == 0, one.stderr
    rows = json.loads(one.stdout)["frames"]
    utc, _ = day_samples(LAT, LON, DAY, n=32, min_elev=6.0)
    with jax.enable_x64(True):
        truth = np.asarray(sun_position(utc[5:7], LAT, LON)[0])
    np.testing.assert_allclose([r["elevation_deg"] for r in rows], truth, atol=0.05)


@pytest.mark.parametrize("method", ["analytic", "robust"])
def test_the_estimate_never_reads_truth(sequence, env, located, tmp_path, method):
    """Strip every truth attribute, or plant wrong ones (water, sun, heading, place): the same answer."""
    bare, planted = tmp_path / "bare", tmp_path / "planted"
    for copy in (bare, planted):
        shutil.copytree(sequence, copy)
    for f in sorted((bare / "frames").glob("*.exr")):
        fr = read_frame(f).without_truth()
        write_frame(f, fr.stokes, fr.attrs, fr.mask)
    for f in sorted((planted / "frames").glob("*.exr")):
        fr = read_frame(f)
        wrong = dict(fr.attrs, water="turbid", sun_elevation_deg=5.0, sun_azimuth_deg=0.0, heading_deg=123.0,
                     lat=-60.0, lon=100.0)
        write_frame(f, fr.stokes, wrong, fr.mask)
    meta = json.loads((bare / "sequence.json").read_text())
    meta.pop("truth")
    (bare / "sequence.json").write_text(json.dumps(meta))
    meta["truth"] = {"lat": -60.0, "lon": 100.0}
    (planted / "sequence.json").write_text(json.dumps(meta))
    outs = []
    for folder in ((sequence if method != "analytic" else None), bare, planted):
        if folder is None:
            outs.append(located[1])
            continue
        p = run(env, "locate", folder, "--method", method, "--json")
        assert p.returncode == 0, p.stderr
        outs.append(json.loads(p.stdout))
    a, b, c = outs
    assert a["geometry"] == b["geometry"] == c["geometry"]
    assert a["properties"]["nuisances"] == b["properties"]["nuisances"] == c["properties"]["nuisances"]
    assert b["properties"]["error_km"] is None and a["properties"]["error_km"] is not None
    assert "sun_elevation_deg" not in read_frame(bare / "frames" / "0000.exr").attrs


def _one_line_error(p, pattern):
    assert p.returncode != 0
    err = p.stderr.strip()
    assert "Traceback" not in p.stderr and len(err.splitlines()) == 1, p.stderr
    assert err.startswith("polargeo: error:") and pattern in err, err


def test_bad_sequences_give_one_line_errors(sequence, env, tmp_path):
    # Timestamps without a zone.
    nozone = tmp_path / "nozone"
    shutil.copytree(sequence, nozone)
    meta = json.loads((nozone / "sequence.json").read_text())
    meta["frames"][3]["utc"] = meta["frames"][3]["utc"].rstrip("Z")
    (nozone / "sequence.json").write_text(json.dumps(meta))
    _one_line_error(run(env, "locate", nozone), "time zone")
    # Out of order.
    shuffled = tmp_path / "shuffled"
    shutil.copytree(sequence, shuffled)
    meta = json.loads((shuffled / "sequence.json").read_text())
    meta["frames"][4]["utc"], meta["frames"][5]["utc"] = meta["frames"][5]["utc"], meta["frames"][4]["utc"]
    (shuffled / "sequence.json").write_text(json.dumps(meta))
    _one_line_error(run(env, "locate", shuffled), "out of order")
    # Frames of different sizes.
    mixed = tmp_path / "mixed"
    shutil.copytree(sequence, mixed)
    small = np.asarray(single_scattering_stokes(40.0, 0.0, FisheyeCamera.square(32)))
    write_frame(mixed / "frames" / "0007.exr", small, {"utc": meta["frames"][7]["utc"]})
    _one_line_error(run(env, "locate", mixed), "different sizes")
    # Not a sequence, an unknown method.
    _one_line_error(run(env, "locate", tmp_path / "nowhere"), "sequence.json")
    _one_line_error(run(env, "locate", sequence, "--method", "oracle"), "unknown method")


@pytest.mark.slow
def test_night_and_too_few_frames_give_one_line_errors(env, located, tmp_path):
    night = synth_sequence(tmp_path / "night", n=8, night=range(8))
    _one_line_error(run(env, "locate", night), "no frame carries a polarization signal")
    few = synth_sequence(tmp_path / "few", n=8, night=range(2, 8))
    _one_line_error(run(env, "locate", few), "only 2 usable frames")


@pytest.mark.slow
def test_fit_trains_a_correction_from_labelled_frames(env, tmp_path):
    """SYNTHETIC training frames: analytic frames rendered at e but labelled e + 3°·cos²(e), as if a
    renderer with more physics had produced them; the trained correction must learn that +3°·cos² shift
    and record its provenance."""
    rng = np.random.default_rng(8)
    e = np.linspace(10.0, 80.0, 8)
    label = e + 3.0 * np.cos(np.radians(e)) ** 2
    stokes = np.asarray(single_scattering_stokes(e, rng.uniform(0, 360, e.size), CAM))
    paths = []
    for i in range(e.size):
        p = tmp_path / f"train_{i}.exr"
        write_frame(p, stokes[i], {"sun_elevation_deg": float(label[i]), "water": "synthetic",
                                   "renderer": "analytic (test)"})
        paths.append(p)
    out = tmp_path / "mismatch.json"
    p = run(env, "fit", *paths, "--train-correction", out, "--degree", "3")
    assert p.returncode == 0, p.stderr
    from polargeo.correction_io import load_correction

    corr = load_correction(out)
    x = np.array([20.0, 50.0])
    np.testing.assert_allclose(corr.apply(x)[0], x + 3.0 * np.cos(np.radians(x)) ** 2, atol=0.1)
    assert corr.provenance["renderer"] == ["analytic (test)"] and corr.provenance["n_pairs"] == {"synthetic": 8}
    # The frame fit's DoLP contrast is stored per water (noise-free analytic frames: observed = model DoLP),
    # so --water auto can choose among the curves this writes.
    assert corr.provenance["median_contrast"]["synthetic"] == pytest.approx(1.0, abs=0.02)
    assert corr.waters_without_contrast() == []


def test_locate_on_a_sequence_never_imports_mitsuba(sequence, env):
    # Reading frames and locating needs formats/inversion only; the renderer stays unloaded.
    code = ("import sys\nfrom polargeo.cli import main\nrc = 0\n"
            "try:\n    main(['locate', sys.argv[1], '--method', 'analytic', '--json'])\n"
            "except SystemExit as e:\n    rc = e.code\n"
            "print('RC', rc, sorted(m for m in sys.modules if m.split('.')[0] in ('mitsuba', 'drjit', 'render')))")
    p = subprocess.run([sys.executable, "-c", code, str(sequence)], capture_output=True, text=True, env=env,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "RC 0 []", p.stdout[-2000:]
