"""`polargeo ingest` as a user runs it: real subprocesses, exit codes, one-line errors."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from raw_mosaics import mosaic

EXE = Path(sys.executable).with_name("polargeo")


def run(*args):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("POLARGEO_DEBUG", None)
    return subprocess.run([str(EXE), "ingest", *map(str, args)], capture_output=True, text=True, timeout=300,
                          env=env)


@pytest.fixture
def day(tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    lines = ["file,utc"]
    for i in range(3):
        Image.fromarray(mosaic(aop=10.0 * i)).save(raw / f"f{i}.png")
        lines.append(f"f{i}.png,2025-12-20T1{i}:00:00Z")
    (raw / "times.csv").write_text("\n".join(lines) + "\n")
    return raw


def assert_clean_failure(p, tmp_path, *fragments):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    err = p.stderr.strip()
    assert "Traceback" not in p.stderr
    assert len(err.splitlines()) == 1, err
    for f in fragments:
        assert f in err, err
    # Nothing half-written: no sequence folder, no temporary folder beside it.
    assert sorted(os.listdir(tmp_path)) == ["raw"], os.listdir(tmp_path)


def test_ingest_command_writes_a_sequence(day, tmp_path):
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv", "--size", "32", "--json",
            "--save-calibration", tmp_path / "cal.toml")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["n_frames"] == 3 and rep["camera"]["radius_px"] == 16.0
    meta = json.loads((tmp_path / "seq" / "sequence.json").read_text())
    assert [f["utc"] for f in meta["frames"]] == ["2025-12-20T10:00:00Z", "2025-12-20T11:00:00Z",
                                                "2025-12-20T12:00:00Z"]
    # Reusing the estimated circle as a calibration file gives the same frames.
    p2 = run(day, "--out", tmp_path / "seq2", "--timestamps", day / "times.csv", "--size", "32",
             "--calibration", tmp_path / "cal.toml")
    assert p2.returncode == 0, p2.stderr
    assert "calibration" in p2.stdout


def test_odd_image_dimensions(day, tmp_path):
    Image.fromarray(mosaic()[:127]).save(day / "f1.png")
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv")
    assert_clean_failure(p, tmp_path, "f1.png", "even width and height")


def test_wrong_bit_depth(day, tmp_path):
    Image.fromarray((mosaic().astype(np.uint32) * 16).astype(np.uint16) + 1).save(day / "f2.png")
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv", "--bit-depth", "12")
    assert_clean_failure(p, tmp_path, "f2.png", "exceed 12 bit")


def test_missing_timestamps(day, tmp_path):
    p = run(day, "--out", tmp_path / "seq")
    assert_clean_failure(p, tmp_path, "no timestamps", "--timestamps")


def test_zone_less_timestamp(day, tmp_path):
    (day / "times.csv").write_text("file,utc\nf0.png,2025-12-20T10:00:00Z\nf1.png,2025-12-20T11:00:00\n"
                                   "f2.png,2025-12-20T12:00:00Z\n")
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv")
    assert_clean_failure(p, tmp_path, "f1.png", "no time zone")


def test_timestamp_csv_not_matching_the_files(day, tmp_path):
    (day / "times.csv").write_text("file,utc\nf0.png,2025-12-20T10:00:00Z\nf1.png,2025-12-20T11:00:00Z\n"
                                   "g9.png,2025-12-20T12:00:00Z\n")
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv")
    assert_clean_failure(p, tmp_path, "g9.png", "not one of the raw frames")
    (day / "times.csv").write_text("file,utc\nf0.png,2025-12-20T10:00:00Z\nf1.png,2025-12-20T11:00:00Z\n")
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv")
    assert_clean_failure(p, tmp_path, "f2.png", "no timestamp in")


def test_image_without_a_visible_circle(day, tmp_path):
    Image.fromarray(mosaic(lit=False)).save(day / "f1.png")  # lens cap on
    p = run(day, "--out", tmp_path / "seq", "--timestamps", day / "times.csv")
    assert_clean_failure(p, tmp_path, "f1.png", "no visible fisheye image circle")
