"""scripts/estimator_compare.py: two fit codes' cached fits of the same days, scored side by side."""

from __future__ import annotations

import json
import sys

import pytest

from load_script import load_script


def _write(cache, code, name, lat, lon):
    path = cache / "fits" / code / "robust" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"name": name, "solved": True, "geolocation": {"lat": lat, "lon": lon}}))


def test_errors_and_counts_come_from_both_codes_fits(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))      # bench/coverage.py puts the root first
    mod = load_script("scripts/estimator_compare.py")
    cov = mod._coverage_module()
    cases = [c for c in cov._cases() if c[1] == "hazy_sky"][:3]
    # Day 0: old 1° of latitude off (111 km), new on the truth; day 1 the reverse; day 2 equal (0.5°).
    offsets = [(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)]
    for (name, _w, lat, lon, _d, _s), (o, n) in zip(cases, offsets):
        _write(tmp_path, "old", name, lat + o, lon)
        _write(tmp_path, "new", name, lat + n, lon)
    rep = mod.compare(tmp_path, "old", "robust", new_code="new")
    row = rep["per_world"]["hazy_sky"]
    assert row["n"] == 3 and row["better"] == 1 and row["worse"] == 1
    # One degree of latitude is 110.6-111.7 km on WGS84 (the meridian arc), half a degree half of it.
    assert 110.0 < row["old"]["worst_km"] < 112.0 and 110.0 < row["new"]["worst_km"] < 112.0
    assert row["old"]["median_km"] == pytest.approx(row["new"]["median_km"], abs=0.2)
    assert rep["all_days"]["n"] == 3 and set(rep["per_world"]) == {"hazy_sky"}


def test_no_common_day_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))
    mod = load_script("scripts/estimator_compare.py")
    with pytest.raises(SystemExit, match="no day has fits at both"):
        mod.compare(tmp_path, "old", "robust", new_code="new")
