"""``polargeo sun``: JSON and text output, and the one-line error for bad input."""

import json
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from physics import sun_position_astropy
from polargeo.cli import app

POLARGEO = str(Path(sys.executable).with_name("polargeo"))   # .venv/bin/polargeo


def test_json_matches_astropy():
    res = CliRunner().invoke(app, ["sun", "--lat", "24.66", "--lon", "-81.45",
                                   "--utc", "2025-12-20T15:00:00Z", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["utc"] == "2025-12-20T15:00:00Z" and out["method"] == "spa-fast"
    el, az = sun_position_astropy("2025-12-20T15:00:00Z", 24.66, -81.45)
    # Fast SPA vs the Astropy reference: 2e-4° max (tests/test_ephemeris.py).
    assert abs(out["elevation_deg"] - float(el)) < 1e-3
    assert abs(out["azimuth_deg"] - float(az)) < 1e-3


def test_text_output_and_offset_zone():
    # 10:00−05:00 is 15:00Z: the same sun.
    r = subprocess.run([POLARGEO, "sun", "--lat", "24.66", "--lon", "-81.45",
                        "--utc", "2025-12-20T10:00:00-05:00"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == ["elevation_deg", "azimuth_deg"]
    el = float(lines[0].split()[1])
    assert abs(el - float(sun_position_astropy("2025-12-20T15:00:00Z", 24.66, -81.45)[0])) < 1e-3


def _one_line_error(args):
    r = subprocess.run([POLARGEO, "sun", *args], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("polargeo: error:")
    return lines[0]


def test_zone_less_utc_is_a_one_line_error():
    msg = _one_line_error(["--lat", "24.66", "--lon", "-81.45", "--utc", "2025-12-20T15:00:00"])
    assert "time zone" in msg


def test_latitude_out_of_range_is_a_one_line_error():
    msg = _one_line_error(["--lat", "91", "--lon", "0", "--utc", "2025-12-20T15:00:00Z"])
    assert "latitude" in msg
