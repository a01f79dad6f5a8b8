"""scripts/report_compare.py: one estimator's rows in several reports, grouped, with the medians of each."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from load_script import ROOT, load_script


def _row(seq, variant, rmse, km, estimator="robust", status="ok"):
    return {"sequence_id": seq, "site": seq.split("/")[0], "variant": variant, "estimator": estimator,
            "status": status, "elevation_rmse_deg": rmse, "error_km": km}


def _report(commit, rows):
    return {"git": {"commit": commit, "dirty": False}, "command": "polargeo evaluate --protocol worlds", "rows": rows}


def test_medians_over_the_sequences_every_report_holds():
    compare = load_script("scripts/report_compare.py").compare
    a = _report("aaaa", [_row("p1/default", "default", 0.5, 20.0), _row("p2/default", "default", 0.7, 30.0),
                         _row("p3/default", "default", 0.9, 40.0), _row("p1/deep", "deep", 2.0, 60.0),
                         _row("p1/default", "default", 9.0, 999.0, estimator="analytic")])
    # The second run has fewer sequences (p3 left out) and one failed row, which is not compared.
    b = _report("bbbb", [_row("p1/default", "default", 0.8, 22.0), _row("p2/default", "default", 1.0, 28.0),
                         _row("p1/deep", "deep", 2.5, 70.0, status="failed")])
    out = compare({"old": a, "new": b})
    assert list(out["groups"]) == ["default"]
    g = out["groups"]["default"]
    assert g["sequences"] == ["p1/default", "p2/default"]
    assert g["median_elevation_rmse_deg"] == {"old": 0.6, "new": 0.9}
    assert g["median_error_km"] == {"old": 25.0, "new": 25.0}
    assert out["reports"]["new"]["commit"] == "bbbb"


def _written_report(rmse):
    """A report as ``polargeo evaluate`` writes it (schema, aggregates), which the command line checks."""
    from polargeo.results import make_report, make_row

    row = make_row(protocol="worlds", site="p1", sequence_id="p1/default", estimator="robust", lat_true=10.0,
                   lon_true=20.0, lat_est=10.1, lon_est=20.0, elevation_rmse_deg=rmse, variant="default")
    return make_report("worlds", [row], command="polargeo evaluate --protocol worlds", seeds={}, settings={},
                       estimators={})


def test_the_command_line_writes_json_and_refuses_bad_input(tmp_path):
    a, b = _written_report(0.5), _written_report(0.6)
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    script = str(ROOT / "scripts" / "report_compare.py")
    out = tmp_path / "cmp.json"
    p = subprocess.run([sys.executable, script, f"x={tmp_path / 'a.json'}", f"y={tmp_path / 'b.json'}",
                        f"--out={out}"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())["groups"]["default"]["median_elevation_rmse_deg"] == {"x": 0.5, "y": 0.6}
    for args, message in (([f"x={tmp_path / 'a.json'}"], "at least two"),
                          ([f"x={tmp_path / 'a.json'}", f"y={tmp_path / 'missing.json'}"], "missing.json")):
        p = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
        assert p.returncode != 0 and message in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("estimator", ["robust", "analytic"])
def test_no_shared_sequence_is_an_error(estimator):
    compare = load_script("scripts/report_compare.py").compare
    with pytest.raises(SystemExit, match="share no solved"):
        compare({"a": _report("a", [_row("p1/default", "default", 0.5, 20.0)]),
                 "b": _report("b", [_row("p2/default", "default", 0.5, 20.0, estimator=estimator)])}, "robust")
