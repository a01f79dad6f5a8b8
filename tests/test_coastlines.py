"""scripts/make_coastlines.py: the shapefile polygon reader, on a shapefile written here by the specification."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from load_script import load_script



def _module():
    return load_script("scripts/make_coastlines.py")


def _polygon_record(number: int, rings: list[np.ndarray]) -> bytes:
    """One polygon record (ESRI Shapefile Technical Description, 1998: record header + type 5 content)."""
    pts = np.concatenate(rings)
    parts = np.cumsum([0] + [len(r) for r in rings[:-1]])
    body = struct.pack("<i4dii", 5, *pts.min(0), *pts.max(0), len(rings), len(pts))
    body += np.asarray(parts, "<i4").tobytes() + np.asarray(pts, "<f8").tobytes()
    return struct.pack(">ii", number, len(body) // 2) + body


def _shapefile(path: Path, records: list[list[np.ndarray]]) -> Path:
    content = b"".join(_polygon_record(i + 1, r) for i, r in enumerate(records))
    header = struct.pack(">i5ii", 9994, 0, 0, 0, 0, 0, (100 + len(content)) // 2)
    header += struct.pack("<ii", 1000, 5) + struct.pack("<8d", -180, -90, 180, 90, 0, 0, 0, 0)
    path.write_bytes(header + content)
    return path


def test_reader_returns_every_ring_of_every_record(tmp_path):
    square = np.array([[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]], float)
    hole = 0.25 + 0.5 * square[::-1]
    island = np.array([[10, 10], [10, 12], [13, 10], [10, 10]], float)
    shp = _shapefile(tmp_path / "t.shp", [[square, hole], [island]])
    rings = _module().read_polygon_rings(shp)
    assert len(rings) == 3
    for got, want in zip(rings, (square, hole, island)):
        np.testing.assert_array_equal(got, want)


def test_converter_writes_the_npz_and_refuses_other_files(tmp_path):
    mod = _module()
    square = np.array([[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]], float)
    shp = _shapefile(tmp_path / "t.shp", [[square], [square + 5]])
    out = tmp_path / "land.npz"
    assert mod.main([str(shp), str(out)]) == 0
    with np.load(out) as z:
        assert z["lonlat"].dtype == np.float32 and list(z["offsets"]) == [0, 5, 10]
        np.testing.assert_array_equal(z["lonlat"][5:], square + 5)
    (tmp_path / "bad.shp").write_bytes(b"\0" * 100)
    with pytest.raises(ValueError, match="not an ESRI shapefile"):
        mod.read_polygon_rings(tmp_path / "bad.shp")
