"""Convert a Natural Earth polygon shapefile into the compact outline file polargeo ships.

Usage::

    python scripts/make_coastlines.py path/to/naturalearth_lowres.shp [polargeo/data/ne_110m_land.npz]

The input is the ESRI Shapefile of Natural Earth's 1:110m "Admin 0 – Countries"
(e.g. the ``naturalearth_lowres`` dataset bundled with geopandas 0.14.4). Only
the geometry (``.shp``) is read, by a plain ``struct`` reader of the
shapefile specification (ESRI, "ESRI Shapefile Technical Description", 1998):
polygon (type 5) records, each a list of rings. The output is an ``.npz`` with

* ``lonlat``   float32 [N, 2]  every ring's vertices (longitude, latitude) [°], rings concatenated;
* ``offsets``  int32   [R + 1] ring r is ``lonlat[offsets[r]:offsets[r + 1]]`` (closed: first = last vertex);
* ``source``   str             what it was made from (file name, SHA-256, record and ring counts).

Natural Earth is in the public domain (naturalearthdata.com/about/terms-of-use).
"""

from __future__ import annotations

import hashlib
import struct
import sys
from pathlib import Path

import numpy as np

POLYGON = 5
HEADER_BYTES = 100


def read_polygon_rings(path: Path) -> list[np.ndarray]:
    """Every ring of every polygon record of a shapefile, as float64 [n, 2] (x, y) arrays."""
    data = Path(path).read_bytes()
    code, = struct.unpack(">i", data[0:4])
    if code != 9994:
        raise ValueError(f"{path}: not an ESRI shapefile (file code {code}, expected 9994)")
    length_words, = struct.unpack(">i", data[24:28])
    _version, shape_type = struct.unpack("<ii", data[28:36])
    if shape_type != POLYGON:
        raise ValueError(f"{path}: shape type {shape_type}, expected {POLYGON} (polygon)")
    end = min(len(data), 2 * length_words)
    rings: list[np.ndarray] = []
    pos = HEADER_BYTES
    while pos + 8 <= end:
        _, content_words = struct.unpack(">ii", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + 2 * content_words]
        pos += 8 + 2 * content_words
        rec_type, = struct.unpack("<i", body[0:4])
        if rec_type == 0:                     # null shape
            continue
        if rec_type != POLYGON:
            raise ValueError(f"{path}: record of shape type {rec_type} in a polygon file")
        n_parts, n_points = struct.unpack("<ii", body[36:44])
        parts = np.frombuffer(body, "<i4", n_parts, 44)
        pts = np.frombuffer(body, "<f8", 2 * n_points, 44 + 4 * n_parts).reshape(n_points, 2)
        bounds = list(parts) + [n_points]
        rings.extend(pts[bounds[k]:bounds[k + 1]].copy() for k in range(n_parts))
    return rings


def main(argv: list[str]) -> int:
    if not argv or len(argv) > 2:
        print(__doc__.strip().splitlines()[0], "\nusage: make_coastlines.py SHP [OUT.npz]", file=sys.stderr)
        return 2
    shp = Path(argv[0])
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "polargeo/data/ne_110m_land.npz"
    rings = read_polygon_rings(shp)
    lonlat = np.concatenate(rings).astype(np.float32)
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rings])]).astype(np.int32)
    digest = hashlib.sha256(shp.read_bytes()).hexdigest()
    source = (f"{shp.name} sha256 {digest}; {len(rings)} rings, {len(lonlat)} vertices; "
              "Natural Earth 1:110m Admin 0 - Countries (public domain)")
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, lonlat=lonlat, offsets=offsets, source=np.array(source))
    tmp.replace(out)                          # atomic: a killed run leaves the old file
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB): {source}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
