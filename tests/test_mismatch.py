"""The model-mismatch correction (inversion/mismatch.py).

All pairs here are SYNTHETIC, with a known bias b(e) = −a·cos²(e) per water
(amplitudes chosen like docs/design.md's measured multiple-scattering bias: a few
degrees at low sun, under one degree near 75°). The real correction is fitted
on Mitsuba renders of the training waters by the lead once the renderer lands.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from inversion.geolocate import geolocate
from inversion.mismatch import (FORMAT, Curve, MismatchCorrection, fit_mismatch_correction,
                                identity_correction)
from polargeo.correction_io import load_correction, save_correction
from scenes import SHIPPED_CORRECTION
from test_geolocate import day_samples, geodesic_km

AMPLITUDE = {"clear": 1.5, "coastal": 5.0, "turbid": 7.0}   # [°] at the horizon, synthetic


def synthetic_bias(e, water):
    return -AMPLITUDE[water] * np.cos(np.radians(e)) ** 2


def synthetic_pairs(rng, n_per_water=60, noise=0.2, waters=tuple(AMPLITUDE)):
    et, ef, wa = [], [], []
    for w in waters:
        e = rng.uniform(8.0, 85.0, n_per_water)
        et.append(e)
        ef.append(e + synthetic_bias(e, w) + rng.normal(0.0, noise, e.size))
        wa += [w] * e.size
    return np.concatenate(et), np.concatenate(ef), np.array(wa)


def test_curves_recover_the_known_bias_and_are_monotone():
    et, ef, wa = synthetic_pairs(np.random.default_rng(0))
    corr = fit_mismatch_correction(et, ef, wa)
    grid = np.linspace(15.0, 80.0, 27)
    for w in AMPLITUDE:
        c = corr.curve(w)
        # f(e_fit) should return e_true: check on the noise-free relation.
        e_fit = grid + synthetic_bias(grid, w)
        assert np.max(np.abs(c(e_fit) - grid)) < 0.15, w
    # Pooled (waters weighted equally): near the mean relation — not exactly, since it regresses
    # e_true on e_fit across waters whose curves differ by up to 5.5° (the spread it averages over).
    mean_fit = grid + np.mean([synthetic_bias(grid, w) for w in AMPLITUDE], axis=0)
    assert np.max(np.abs(corr.pooled(mean_fit) - grid)) < 0.6
    assert np.all(corr.pooled.slope(np.linspace(0.0, 90.0, 181)) >= 0.0)
    assert corr.provenance["rms_after_deg"] < corr.provenance["rms_before_deg"] / 2


def test_monotone_even_when_the_data_are_not():
    """A non-monotone relation (a bump) is fitted by the best monotone curve: slope never negative."""
    rng = np.random.default_rng(1)
    e = rng.uniform(5.0, 85.0, 200)
    bump = e + 6.0 * np.exp(-0.5 * ((e - 40.0) / 4.0) ** 2) - 0.1 * (e - 40.0)
    corr = fit_mismatch_correction(bump, e, ["w"] * e.size, degree=8)
    x = np.linspace(0.0, 90.0, 361)
    assert np.all(corr.pooled.slope(x) >= -1e-9)
    assert np.all(np.diff(corr.pooled(x)) >= -1e-9)


def test_leave_one_water_out():
    et, ef, wa = synthetic_pairs(np.random.default_rng(2))
    corr = fit_mismatch_correction(et, ef, wa, exclude=["turbid"], provenance={"renderer": "synthetic"})
    assert corr.provenance["excluded"] == ["turbid"] and "turbid" not in corr.per_water
    assert corr.provenance["waters"] == ["clear", "coastal"] and corr.provenance["renderer"] == "synthetic"
    # Unknown water → the pooled curve.
    assert corr.curve("turbid") is corr.pooled


def test_save_load_round_trip(tmp_path):
    et, ef, wa = synthetic_pairs(np.random.default_rng(3))
    corr = fit_mismatch_correction(et, ef, wa)
    path = save_correction(corr, tmp_path / "mismatch.json")
    assert json.loads(path.read_text())["format"] == FORMAT
    back = load_correction(path)
    e = np.linspace(5.0, 85.0, 17)
    np.testing.assert_allclose(back.apply(e)[0], corr.apply(e)[0], rtol=0, atol=1e-12)
    assert back.provenance == corr.provenance
    assert list(tmp_path.iterdir()) == [path]      # no temporary left behind
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="format"):
        load_correction(tmp_path / "bad.json")
    with pytest.raises(OSError, match="not found"):
        load_correction(tmp_path / "missing.json")


def test_identity_and_sigma_propagation():
    ident = identity_correction()
    e = np.array([10.0, 45.0, np.nan])
    out, s = ident.apply(e, 0.5)
    np.testing.assert_allclose(out, e)
    np.testing.assert_allclose(s, 0.5)
    # σ' = √((f'σ)² + σ_curve²): a curve of slope 1.2 and scatter 0.3°.
    c = MismatchCorrection(Curve((-5.0, 103.0), (0.0, 90.0), 0.3, 10))
    _, s = c.apply(np.array([30.0]), np.array([1.0]))
    np.testing.assert_allclose(s, np.hypot(1.2, 0.3))
    # Outside the training domain the bias is held at the edge value.
    d = MismatchCorrection(Curve((-5.0, 103.0), (20.0, 60.0), 0.0, 10))
    np.testing.assert_allclose(d.pooled.bias_deg(np.array([5.0, 10.0])), d.pooled.bias_deg(20.0))


def test_correction_removes_the_position_error_it_causes():
    """SYNTHETIC: a coastal-water bias moves the fix by > 100 km; the curve trained on that water's
    pairs cuts the error tenfold, and a curve trained without it (leave-one-water-out) still helps."""
    lat, lon = 24.66, -81.45
    utc, elev = day_samples(lat, lon, "2025-12-20", min_elev=8.0)
    rng = np.random.default_rng(4)
    observed = elev + synthetic_bias(elev, "coastal")
    raw = geolocate(utc, observed, 0.5)
    et, ef, wa = synthetic_pairs(rng)
    same = fit_mismatch_correction(et, ef, wa)
    fixed = geolocate(utc, *same.apply(observed, 0.5, water="coastal"))
    loo = fit_mismatch_correction(et, ef, wa, exclude=["coastal"])
    partly = geolocate(utc, *loo.apply(observed, 0.5))
    e_raw = geodesic_km(lat, lon, raw.lat_deg, raw.lon_deg)
    e_fixed = geodesic_km(lat, lon, fixed.lat_deg, fixed.lon_deg)
    e_loo = geodesic_km(lat, lon, partly.lat_deg, partly.lon_deg)
    assert e_raw > 100.0 and e_fixed < e_raw / 10 and e_loo < e_raw
    print(f"\nsynthetic coastal bias: error {e_raw:.0f} km raw, {e_fixed:.1f} km corrected (same water), "
          f"{e_loo:.0f} km corrected (leave-one-water-out)")


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="one water per pair"):
        fit_mismatch_correction([10.0, 20.0], [9.0, 19.0], ["a"])
    with pytest.raises(ValueError, match="usable pairs"):
        fit_mismatch_correction([10.0, 20.0, 30.0], [9.0, 19.0, 29.0], ["a", "a", "b"], exclude=["a"])
    with pytest.raises(ValueError, match="fitted_elevation_deg"):
        fit_mismatch_correction(np.full(10, 10.0), np.full(10, 95.0), ["a"] * 10)
    with pytest.raises(ValueError, match="non-decreasing"):
        Curve((10.0, 5.0), (0.0, 90.0), 0.0, 0)


def test_nearest_water_by_contrast():
    """SYNTHETIC contrasts per water: a sequence's median contrast picks the training water closest to it."""
    rng = np.random.default_rng(5)
    et, ef, wa = synthetic_pairs(rng)
    level = {"clear": 0.57, "coastal": 0.40, "turbid": 0.20}
    contrast = np.array([level[w] for w in wa]) + rng.normal(0, 0.01, wa.size)
    corr = fit_mismatch_correction(et, ef, wa, contrast=contrast)
    assert corr.nearest_water([0.38, 0.41, 0.45]) == "coastal"
    assert corr.nearest_water(np.array([0.1, 0.2])) == "turbid"
    assert corr.nearest_water([np.nan]) is None
    loo = fit_mismatch_correction(et, ef, wa, contrast=contrast, exclude=["coastal"])
    assert loo.nearest_water([0.40]) in ("clear", "turbid")        # never the excluded water
    assert identity_correction().nearest_water([0.4]) is None


def test_shipped_correction_stays_in_range_and_monotone_up_to_the_zenith():
    # Regression guard (review finding): a bias held constant above the training domain
    # pushed a fitted 89.5° to 93° with the turbid curve, and the solver rejected it.
    corr = load_correction(SHIPPED_CORRECTION)
    e = np.linspace(0.0, 90.0, 901)
    for water in [None, *sorted(corr.per_water)]:
        out, sig = corr.apply(e, np.full(e.shape, 0.5), water=water)
        assert np.all((out >= 0.0) & (out <= 90.0)), water
        assert out[-1] == pytest.approx(90.0), water            # a zenith sun stays at the zenith
        assert np.all(np.diff(out) >= -1e-9), water              # monotone: order of elevations kept
        assert np.all(np.isfinite(sig)) and np.all(sig > 0), water


def test_unknown_water_name_is_an_error_not_the_pooled_curve():
    from inversion.mismatch import identity_correction

    with pytest.raises(ValueError, match="no correction curve for water 'turbdi'"):
        identity_correction().apply(np.array([30.0]), water="turbdi")


def test_auto_water_needs_the_stored_contrast_and_never_falls_back(tmp_path):
    """``--water auto`` with a correction that stores no per-water DoLP contrast is refused (naming the
    file and the fix) before any frame is fitted; with the contrast stored it picks a curve."""
    from formats import InputError
    from polargeo.locate import _load_correction

    rng = np.random.default_rng(6)
    et, ef, wa = synthetic_pairs(rng)
    no_contrast = fit_mismatch_correction(et, ef, wa)
    assert no_contrast.waters_without_contrast() == sorted(AMPLITUDE)
    path = save_correction(no_contrast, tmp_path / "old.json")
    with pytest.raises(InputError, match=r"old\.json.*--water auto.*retrain.*--water NAME") as err:
        _load_correction(path, "auto")
    assert "\n" not in str(err.value)
    assert _load_correction(path, "coastal").per_water.keys() == no_contrast.per_water.keys()
    with pytest.raises(ValueError, match="no correction curve for water 'sea'"):
        _load_correction(path, "sea")                       # a typo fails before fitting too
    level = {"clear": 0.57, "coastal": 0.40, "turbid": 0.20}
    stored = fit_mismatch_correction(et, ef, wa, contrast=[level[w] for w in wa])
    assert stored.waters_without_contrast() == []
    assert _load_correction(save_correction(stored, tmp_path / "new.json"), "auto").nearest_water([0.22]) == "turbid"
    with pytest.raises(InputError, match="no per-water curves"):
        _load_correction(identity_correction(), "auto")

