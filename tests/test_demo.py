"""``polargeo demo`` end to end on a small budget: real Mitsuba renders, real fits, real solver."""

import json

import numpy as np

from polargeo.demo import run_demo


def test_demo_renders_locates_and_writes_everything(tmp_path):
    # Small budget (12 frames, 32 px, 16 spp; docs/evaluation.md has the full 64-frame figures).
    r = run_demo(tmp_path / "demo", site="lake_ohrid", n_frames=12, size=32, spp=16)
    assert (r.sequence / "sequence.json").is_file()
    assert len(list((r.sequence / "frames").glob("*.exr"))) == 12
    assert r.plot.is_file() and r.plot.stat().st_size > 1000
    feat = json.loads(r.geojson.read_text())
    assert feat["type"] == "Feature" and feat["geometry"]["type"] == "Point"
    lon, lat = feat["geometry"]["coordinates"]  # RFC 7946 order: [lon, lat]
    assert (lat, lon) == (r.lat, r.lon)
    assert feat["properties"]["method"] == "analytic"
    assert np.isfinite(r.error_km) and r.uncorrected_error_km is not None
    # What the demo claims: the shipped mismatch correction turns the single-scattering model's
    # biased fix into a good one. Regression snapshot at this budget and seed: 55 km corrected,
    # 236 km uncorrected; the bounds leave room for platform noise, not for losing the correction.
    assert r.correction is not None
    assert r.error_km < 120.0, r
    assert r.error_km < 0.5 * r.uncorrected_error_km, r
    assert r.elevation_rmse_deg < r.uncorrected_elevation_rmse_deg
