"""scripts/error_drivers.py: rank correlations of the error with the world, on rows built here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from load_script import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "error_drivers.py"


def _module():
    return load_script("scripts/error_drivers.py")


def test_a_monotone_driver_has_rank_correlation_one_and_noise_does_not():
    """Spearman's ρ is 1 for any strictly increasing relation and −1 for a decreasing one (its definition:
    Pearson's r of the ranks); a parameter drawn independently of the error has |ρ| well below them; a
    constant parameter is left out (ρ undefined)."""
    rng = np.random.default_rng(4)
    turb = rng.uniform(0.1, 4.0, 40)
    noise = rng.uniform(0, 1, 40)
    rows = [{"error_km": float(np.exp(t)), "world": {"sigma_t": float(t), "visibility": float(1 / t),
                                                     "seed": float(s), "n_water": 1.333}}
            for t, s in zip(turb, noise)]
    table = {d["parameter"]: d for d in _module().drivers(rows)}
    assert set(table) == {"sigma_t", "visibility", "seed"}
    assert table["sigma_t"]["rho"] == 1.0 and table["visibility"]["rho"] == -1.0
    assert abs(table["seed"]["rho"]) < 0.5
    assert table["sigma_t"]["median_km_low_half"] < table["sigma_t"]["median_km_high_half"]
    assert list(table)[-1] == "seed"                       # strongest first


def test_no_report_is_a_one_line_error():
    p = subprocess.run([sys.executable, str(SCRIPT), "no/such/report.json"], capture_output=True, text=True)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
