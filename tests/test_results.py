"""Results as data: row errors, aggregates recomputed independently, report checks, README blocks, figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from formats import InputError
from physics.geodesy import geodesic_distance_km
from polargeo import cli
from polargeo.figures import coastline_rings, error_circle
from polargeo.results import (THRESHOLDS_KM, aggregate, error_components_km, make_report, make_row, read_report,
                              write_report)
from polargeo.results_md import build_reports, update_readme

SITES = {"kona": (19.64, -155.997), "lake_ohrid": (41.112, 20.8)}


def _rows(seed=3):
    """Random estimates around two sites, two estimators, partial/cloudy subsets and one failure."""
    rng = np.random.default_rng(seed)
    rows = []
    for site, (la, lo) in SITES.items():
        for d in range(4):
            for est, scale in (("analytic", 4.0), ("robust", 0.8)):
                dla, dlo = rng.normal(0.0, scale, 2)
                t = 1.7e9 + np.linspace(0.0, 36000.0, 8)
                truth = 60.0 * np.sin(np.linspace(0.0, np.pi, 8))
                rows.append(make_row(protocol="cross-site", site=site, sequence_id=f"{site}/d{d}", estimator=est,
                                     lat_true=la, lon_true=lo, lat_est=la + dla, lon_est=lo + dlo,
                                     elevation_rmse_deg=scale * rng.uniform(0.5, 1.5), crlb_ns_km=2.0 + d,
                                     crlb_ew_km=3.0, n_frames=8, n_used=8, arc="partial" if d == 3 else "full",
                                     cloudy=d == 2, curve={"utc_s": t, "elevation_deg": truth + 1.0,
                                                           "true_elevation_deg": truth}))
    rows.append(make_row(protocol="cross-site", site="kona", sequence_id="kona/d9", estimator="robust",
                         lat_true=19.64, lon_true=-155.997, status="only 2 usable frames"))
    return rows


def test_error_components_signs_and_meridian_degree():
    # 1° of latitude north at the equator is the meridian arc 110.574 km (NIMA TR8350.2, km_per_degree).
    tot, ns, ew = error_components_km(0.0, 10.0, 1.0, 10.0)
    assert ns == pytest.approx(110.574, abs=0.01) and ew == 0.0 and tot == pytest.approx(ns)
    # South-west across the antimeridian: both components negative, E–W along the truth's parallel.
    tot, ns, ew = error_components_km(10.0, -179.5, 9.0, 179.5)
    assert ns < 0 and ew < 0
    assert -ew == pytest.approx(float(geodesic_distance_km(10.0, -179.5, 10.0, 179.5)))
    assert tot == pytest.approx(float(geodesic_distance_km(10.0, -179.5, 9.0, 179.5)))


def test_aggregates_match_an_independent_recomputation():
    rows = _rows()
    agg = aggregate(rows)
    for site in SITES:
        for est in ("analytic", "robust"):
            sel = [r for r in rows if r["site"] == site and r["estimator"] == est]
            err = np.array([r["error_km"] for r in sel if r["status"] == "ok"])
            s = agg["by_site"][site][est]
            assert s["n"] == len(sel) and s["n_failed"] == len(sel) - err.size
            assert s["median_km"] == pytest.approx(np.median(err), abs=1e-3)
            assert s["mean_km"] == pytest.approx(err.mean(), abs=1e-3)
            rmse = [r["elevation_rmse_deg"] for r in sel if r["status"] == "ok"]
            assert s["median_rmse_deg"] == pytest.approx(np.median(rmse), abs=1e-3)
            for t in THRESHOLDS_KM:           # failures count as outside every distance
                assert s[f"within_{t:g}km"] == pytest.approx(np.sum(err <= t) / len(sel), abs=1e-4)
    part = [r["error_km"] for r in rows if r["arc"] == "partial" and r["estimator"] == "robust"]
    assert agg["partial_arc"]["robust"]["median_km"] == pytest.approx(np.median(part), abs=1e-3)
    assert agg["cloudy"]["analytic"]["n"] == 2
    crlb = [np.hypot(r["crlb_ns_km"], r["crlb_ew_km"]) for r in rows if r["status"] == "ok" and r["estimator"] == "analytic"]
    assert agg["overall"]["analytic"]["median_crlb_km"] == pytest.approx(np.median(crlb), abs=1e-3)


def _report(tmp_path):
    rep = make_report("cross-site", _rows(), command="polargeo evaluate --protocol cross-site", seeds={"world": 0},
                      settings={"frames": 8}, estimators={"analytic": {"description": "a"},
                                                          "robust": {"description": "b", "oracle": False}})
    write_report(tmp_path / "cross-site", rep)
    return tmp_path / "cross-site"


def test_report_round_trip_and_tamper_check(tmp_path):
    folder = _report(tmp_path)
    rep = read_report(folder)
    assert rep["aggregates"] == aggregate(rep["rows"]) and len(rep["rows"]) == 17
    path = folder / "report.json"
    data = json.loads(path.read_text())
    data["aggregates"]["overall"]["robust"]["median_km"] = 1.0      # a hand-edited number
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match="stored aggregates differ"):
        read_report(folder)
    with pytest.raises(InputError, match="report.json"):
        read_report(tmp_path / "nowhere")


def test_readme_block_replaced_between_markers_only(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results:cross-site -->\nold table\n<!-- /results -->\noutro\n")
    update_readme(readme, {"cross-site": "new table\n"})
    assert readme.read_text() == "intro\n<!-- results:cross-site -->\nnew table\n<!-- /results -->\noutro\n"
    with pytest.raises(InputError, match="results:worlds"):
        update_readme(readme, {"worlds": "x\n"})


def test_build_reports_writes_figures_markdown_and_readme(tmp_path):
    folder = _report(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text("<!-- results:cross-site -->\n<!-- /results -->\n")
    out = build_reports([folder], readme)
    assert out["readme"] == ["cross-site"]
    names = {p.split("/")[-1] for p in out["written"]}
    assert {"map_kona.png", "map_lake_ohrid.png", "errors.png", "curves_kona.png", "report.md"} <= names
    assert all((folder / n).stat().st_size > 5000 for n in names if n.endswith(".png"))
    text = readme.read_text()
    robust = aggregate(json.loads((folder / "report.json").read_text())["rows"])["by_site"]["kona"]["robust"]
    assert f"{robust['median_km']:.0f} km" in text and "polargeo evaluate --protocol cross-site" in text
    assert "![map_kona](map_kona.png)" in (folder / "report.md").read_text()


def test_report_command_bad_input_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as ex:
        cli.main(["report"])
    assert ex.value.code == 2
    assert capsys.readouterr().err.strip().startswith("polargeo: error: results/: no */report.json here")


def test_error_circle_is_at_the_radius_and_coastlines_load():
    lat, lon = error_circle(19.64, -155.997, 800.0, n=37)
    d = geodesic_distance_km(np.full(37, 19.64), np.full(37, -155.997), lat, lon)
    np.testing.assert_allclose(d, 800.0, rtol=1e-9)
    rings = coastline_rings()
    pts = np.concatenate(rings)
    # The Natural Earth file as shipped: 288 rings, 10,643 vertices (polargeo/data/README.md), all on the globe.
    assert len(rings) == 288 and len(pts) == 10643
    assert np.all(np.abs(pts[:, 0]) <= 180.0) and np.all(np.abs(pts[:, 1]) <= 90.0)


def test_a_report_is_dirty_for_a_changed_source_but_not_for_rewritten_results(tmp_path):
    """git_commit's ``dirty``: a modified tracked source file sets it; a modified tracked file under
    results/ (what a run writes, e.g. a protocol running beside another) does not."""
    import subprocess

    from polargeo.results import git_commit

    def git(*a):
        subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "report.json").write_text("{}")
    (tmp_path / "model.py").write_text("x = 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    assert git_commit(tmp_path)["dirty"] is False
    (tmp_path / "results" / "report.json").write_text('{"rows": []}')
    assert git_commit(tmp_path)["dirty"] is False
    (tmp_path / "model.py").write_text("x = 2\n")
    assert git_commit(tmp_path)["dirty"] is True
