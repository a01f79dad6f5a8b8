"""``polargeo demo`` end to end on a small budget: real Mitsuba renders, real fits, real solver."""

import json

import numpy as np

from polargeo.demo import run_demo


def test_demo_renders_locates_and_writes_everything(tmp_path):
    # Small budget (16 frames, 32 px, 16 spp) and the two analytic estimators (the learned ones have
    # tests of their own); the full-size figures are in the README, from `make demo`.
    r = run_demo(tmp_path / "demo", site="lake_ohrid", n_frames=16, size=32, spp=16,
                 methods=("robust", "analytic"))
    assert (r.sequence / "sequence.json").is_file()
    assert len(list((r.sequence / "frames").glob("*.exr"))) == 16
    assert r.plot.is_file() and r.plot.stat().st_size > 1000
    coll = json.loads(r.geojson.read_text())
    assert coll["type"] == "FeatureCollection" and [f["properties"]["method"] for f in coll["features"]] == \
        ["robust", "analytic"]
    for feat, m in zip(coll["features"], r.methods):
        lon, lat = feat["geometry"]["coordinates"]  # RFC 7946 order: [lon, lat]
        assert (lat, lon) == (m.lat, m.lon) and np.isfinite(m.error_km)
    # What the demo claims: a position from the frames alone, the water never given. A located
    # day is within a continent of the truth (the Earth's half circumference is 20,000 km) and the
    # robust fit's elevation curve is closer to the truth than the single-scattering fit's, whose
    # bias it models (the robust fit's raison d'être).
    robust, analytic = r.by_method("robust"), r.by_method("analytic")
    assert robust.error_km < 2000.0, r
    assert robust.elevation_rmse_deg < analytic.elevation_rmse_deg, r
