"""polargeo/calibration_fit.py: the mismatch correction fitted on real Mitsuba renders, and the shipped file.

Real renders (multiple scattering + Rayleigh sky, the renderer's defaults),
but few and small: 32x32 px, 16 spp, one water. Physics expectation: the
single-scattering model fitted to multiply-scattered frames returns
elevations biased low at mid elevations (docs/design.md measured
figures; docs/evaluation.md), so a correction fitted on independent renders
must shrink the mean |bias| on held-out renders.
"""

from __future__ import annotations

import numpy as np
import pytest

from polargeo.correction_io import load_correction
from scenes import SHIPPED_CORRECTION
from polargeo.calibration_fit import (TRAIN_SEED_OFFSET, fit_mitsuba_correction,
                                      fit_training_frames, render_training_frames, training_geometry)

WATER = "clear"
SIZE, SPP = 32, 16
TRAIN_ELEVATIONS = (15.0, 25.0, 35.0, 45.0, 55.0, 70.0, 85.0)
TEST_ELEVATIONS = (20.0, 30.0, 40.0, 50.0, 62.0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    work = tmp_path_factory.mktemp("train")
    corr, pairs = fit_mitsuba_correction(None, [WATER], work_dir=work, elevations=TRAIN_ELEVATIONS, repeats=1,
                                         size=SIZE, spp=SPP, degree=3)
    return corr, pairs, work


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    # Different geometry seed and sampler seeds: renders the correction never saw.
    geo = training_geometry([WATER], TEST_ELEVATIONS, 1, seed=7)
    for k, g in enumerate(geo):
        g["seed"] = 5 * TRAIN_SEED_OFFSET + k
    paths = render_training_frames(tmp_path_factory.mktemp("test"), geo, size=SIZE, spp=SPP)
    return fit_training_frames(paths)


def test_training_geometry_is_seeded_and_apart_from_sequence_seeds():
    a = training_geometry(["clear", "turbid"], (10.0, 20.0), 2)
    b = training_geometry(["clear", "turbid"], (10.0, 20.0), 2)
    assert a == b
    assert len(a) == 8 and len({g["name"] for g in a}) == 8
    # Sequences use sampler seeds 0..n_frames-1; training frames never do.
    assert min(g["seed"] for g in a) >= TRAIN_SEED_OFFSET
    assert np.ptp([g["heading_deg"] for g in a]) > 30.0


def test_correction_reduces_bias_on_held_out_renders(trained, held_out):
    corr, pairs, _ = trained
    assert pairs["used"].all()
    u = held_out["used"]
    assert u.sum() >= 4
    et, ef = held_out["true"][u], held_out["fitted"][u]
    before = np.mean(np.abs(ef - et))
    after = np.mean(np.abs(corr.apply(ef, water=WATER)[0] - et))
    # Multiple scattering biases the analytic fit low by degrees at mid elevation (docs/evaluation.md).
    assert np.mean(ef - et) < -0.5
    assert after < 0.6 * before, (before, after)


def test_training_renders_are_cached(trained):
    _, _, work = trained
    before = {p: p.stat().st_mtime_ns for p in work.glob("*/*.exr")}
    geo = training_geometry([WATER], TRAIN_ELEVATIONS, 1)
    render_training_frames(work, geo, size=SIZE, spp=SPP)     # resumes: nothing re-rendered
    assert {p: p.stat().st_mtime_ns for p in work.glob("*/*.exr")} == before


def test_provenance_records_the_renders(trained):
    from formats import read_frame

    corr, _, work = trained
    p = corr.provenance
    # What the provenance says must be what the frame files on disk say (their own headers).
    headers = [read_frame(f).attrs for f in sorted(work.glob("*/*.exr"))]
    assert sorted(p["pairs"]["true_deg"]) == pytest.approx(sorted(float(h["sun_elevation_deg"]) for h in headers))
    assert {int(h["spp"]) for h in headers} == {p["renderer"]["spp"]}
    assert {int(h["max_depth"]) for h in headers} == {p["renderer"]["max_depth"]}
    assert {str(h["sky"]) for h in headers} == {p["renderer"]["sky"]}
    assert p["renderer"]["max_depth"] > 2                    # multiple scattering, not the analytic regime
    import importlib.metadata as md

    assert p["versions"]["mitsuba"] == md.version("mitsuba")


def test_shipped_correction_loads_and_applies():
    corr = load_correction(SHIPPED_CORRECTION)
    assert SHIPPED_CORRECTION.stat().st_size < 50_000
    p = corr.provenance
    assert p["renderer"]["size"] == 64 and p["renderer"]["spp"] == 64 and p["renderer"]["max_depth"] > 2
    assert set(corr.per_water) == {"clear", "coastal", "turbid"}
    e = np.array([10.0, 30.0, 60.0, np.nan])
    out, sig = corr.apply(e, np.full(4, 0.5), water="coastal")
    assert np.isnan(out[-1]) and np.all(np.isfinite(out[:3])) and np.all(sig[:3] >= 0.5)
    # Measured (docs/evaluation.md): coastal fits ~7-11° low at true 20°-40°, so fitted 30° corrects upward.
    assert out[1] > 33.0
    assert np.all(np.diff(out[:3]) > 0)        # monotone


def test_shipped_correction_stores_the_contrast_that_water_auto_needs():
    """--water auto picks the curve by the sequence's own DoLP contrast; the shipped file must carry it.

    The medians are those of a re-fit from the file's own stored pairs, whose
    curves must match the shipped ones (fitted elevations are stored to 1e-3°).
    """
    import json

    from polargeo.calibration_fit import refit_from_provenance

    corr = load_correction(SHIPPED_CORRECTION)
    assert corr.waters_without_contrast() == []
    refit = refit_from_provenance(json.loads(SHIPPED_CORRECTION.read_text()))
    grid = np.linspace(5.0, 85.0, 81)
    for w in [None, "clear", "coastal", "turbid"]:
        assert np.max(np.abs(refit.curve(w)(grid) - corr.curve(w)(grid))) < 0.01
    mc = corr.provenance["median_contrast"]
    assert refit.provenance["median_contrast"] == pytest.approx(mc, abs=1e-6)
    # More particles depolarize more: clear > coastal > turbid (the waters' albedo and σt, scenes/waters).
    assert mc["clear"] > mc["coastal"] > mc["turbid"]
    assert corr.nearest_water(np.full(8, mc["coastal"] + 0.01)) == "coastal"


def test_lowo_refit_excludes_the_held_out_water():
    from inversion.mismatch import fit_mismatch_correction

    corr = load_correction(SHIPPED_CORRECTION)
    pp = corr.provenance["pairs"]
    f = np.array([np.nan if v is None else v for v in pp["fitted_deg"]])
    ok = np.isfinite(f)
    et, ef, wa = np.asarray(pp["true_deg"])[ok], f[ok], np.asarray(pp["water"])[ok]
    lowo = fit_mismatch_correction(et, ef, wa, exclude=["coastal"], per_water=False)
    assert "coastal" not in lowo.provenance["waters"]
    # Excluding a water is the same as never having its pairs, and differs from keeping them.
    keep = wa != "coastal"
    without = fit_mismatch_correction(et[keep], ef[keep], wa[keep], per_water=False)
    pooled = fit_mismatch_correction(et, ef, wa, per_water=False)
    grid = np.linspace(15.0, 80.0, 27)
    np.testing.assert_allclose(lowo.apply(grid)[0], without.apply(grid)[0], atol=1e-9)
    assert np.max(np.abs(lowo.apply(grid)[0] - pooled.apply(grid)[0])) > 0.1


def test_cli_unwritable_correction_output_is_one_line_exit_2():
    import os
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("polargeo")
    p = subprocess.run([str(exe), "correction", "fit", "--out", "/nonexistent-polargeo-dir/c.json"],
                       capture_output=True, text=True, timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
