"""Every benchmark script still runs: a ``--smoke`` run of each (tiny sizes, seconds), so none rots.

Timings are not checked here (speed claims are the scripts' own ratios, run
by ``make bench``); a smoke run only has to finish and print its report.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "bench"
SCRIPTS = sorted(BENCH.glob("*.py"))


def test_there_are_bench_scripts():
    assert {"analytic_model.py", "ephemeris.py", "ingest.py", "inversion.py", "render.py"} <= {
        p.name for p in SCRIPTS}


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_bench_script_smoke_run(script, tmp_path):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, str(script), "--smoke"], capture_output=True, text=True,
                       timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0, (p.stdout[-2000:], p.stderr[-3000:])
    assert p.stdout.strip(), "a benchmark prints its report"


def test_inversion_bench_synthetic_sequence_sets_every_nuisance():
    # The bench writes its sequence from the robust model with these nuisances; a nuisance the
    # model gained and the bench lacks is a KeyError only when a fresh sequence is written.
    import importlib.util

    from inversion.sequence_fit import NUISANCES

    spec = importlib.util.spec_from_file_location("bench_inversion", BENCH / "inversion.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert set(mod.SYNTHETIC_NUISANCES) == set(NUISANCES)
