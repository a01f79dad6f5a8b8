"""bench/coverage_table.py: the README's coverage block is generated from the committed report, and in step with it."""

from __future__ import annotations

import json
import re
from pathlib import Path

from load_script import load_script

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "results" / "coverage" / "report.json"


def _module():
    return load_script("bench/coverage_table.py")


def test_the_readme_block_is_the_one_the_committed_report_makes():
    """Rerunning the generator on results/coverage/report.json must reproduce the README's block byte for
    byte: a hand-edited figure or a report committed without its table fails here."""
    block = _module().coverage_block(json.loads(REPORT.read_text()), "results/coverage/report.json")
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- results:coverage -->\n(.*?)<!-- /results -->", text, re.S)
    assert m and m.group(1) == block


def test_each_methods_row_carries_its_held_out_aggregates():
    """The bold 1σ / 2σ cells are the report's held-out calibrated coverage, rounded to a percent."""
    rep = json.loads(REPORT.read_text())
    block = _module().coverage_block(rep, "r.json")
    for m, v in rep["methods"].items():
        c = v["held_out"]["calibrated"]
        row = next(line for line in block.splitlines() if line.startswith(f"| `{m}` |"))
        assert f"**{100 * c['cover_1sigma']:.0f} %** | **{100 * c['cover_2sigma']:.0f} %**" in row
