"""A location estimate of the locate pipeline and its GeoJSON form (RFC 7946, docs/design.md)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from polargeo.elevation_curve import ElevationCurve
from polargeo.report import finite_or_none


@dataclasses.dataclass(frozen=True)
class LocateResult:
    """A position estimate for one sequence, with what evaluation needs."""

    method: str
    geolocation: Any                # inversion.geolocate.Geolocation
    curve: ElevationCurve
    error_km: float | None
    elevation_rmse_deg: float | None
    correction: dict[str, Any] | None
    source: str
    calibration: Any = None         # inversion.ellipse_calibration.CalibratedEllipse
    head: tuple[float, float] | None = None   # the learned head's (lat, lon): the position of "learned"
    notes: tuple[str, ...] = ()     # what was done to the input (subsampling, resizing)
    checkpoint: str | None = None
    sun_track: dict | None = None   # inversion.sun_track.apply_sun_track's report (None: not checked)
    camera_tilt: tuple[float, float] | None = None   # the measured (lean, azimuth) [°] the fit used

    @property
    def lat_deg(self) -> float:
        return self.geolocation.lat_deg if self.head is None else self.head[0]

    @property
    def lon_deg(self) -> float:
        return self.geolocation.lon_deg if self.head is None else self.head[1]

    def to_geojson(self) -> dict[str, Any]:
        """RFC 7946 Feature: Point [lon, lat] (WGS84) with the docs/design.md properties."""
        g = self.geolocation
        c = self.calibration
        e = g.ellipse if c is None else c.ellipse
        if self.head is not None:   # the learned head gives a point, no ellipse of its own
            c, e = None, dataclasses.replace(g.ellipse, sigma_ns_km=float("nan"), sigma_ew_km=float("nan"),
                                             semi_major_km=float("nan"), semi_minor_km=float("nan"),
                                             orientation_deg=float("nan"))
        props = {
            "method": self.method, "lat": self.lat_deg, "lon": self.lon_deg,
            "sigma_ns_km": finite_or_none(e.sigma_ns_km), "sigma_ew_km": finite_or_none(e.sigma_ew_km),
            "semi_major_km": finite_or_none(e.semi_major_km), "semi_minor_km": finite_or_none(e.semi_minor_km),
            "orientation_deg": finite_or_none(e.orientation_deg),
            "ellipse_inflation": None if c is None else finite_or_none(c.inflation, 3),
            "solver_sigma_ns_km": finite_or_none(g.ellipse.sigma_ns_km),
            "solver_sigma_ew_km": finite_or_none(g.ellipse.sigma_ew_km),
            "model_mismatch": None if c is None else c.model_mismatch,
            "mismatch_reasons": [] if c is None else list(c.reasons),
            "residual_lag1": None if c is None else finite_or_none(c.residual_lag1, 3),
            "mismatch_score": None if c is None else finite_or_none(c.mismatch_score, 3),
            "mismatch_weight": None if c is None else finite_or_none(c.mismatch_weight, 3),
            "ellipse_2sigma": None if c is None or c.ellipse_2sigma is None else c.ellipse_2sigma.to_dict(),
            "ellipse_coverage": None if c is None else [round(p, 3) for p in c.coverage],
            "ellipse_floor_km": None if c is None else finite_or_none(c.floor_km),
            "calibration_method": None if c is None else c.calibration_method,
            "crlb_sigma_ns_km": finite_or_none(g.crlb_ellipse.sigma_ns_km),
            "crlb_sigma_ew_km": finite_or_none(g.crlb_ellipse.sigma_ew_km),
            "error_km": self.error_km, "elevation_rmse_deg": self.elevation_rmse_deg,
            "chi2_reduced": finite_or_none(g.chi2_reduced),
            "second_mode": None if g.second is None else g.second.to_dict(),
            "ambiguous": g.ambiguous, "ill_posed": g.ill_posed, "reasons": list(g.reasons),
            "n_frames": int(self.curve.utc.size), "n_used": int(g.n_samples),
            "bias_deg": finite_or_none(g.bias_deg), "correction": self.correction, "source": self.source,
            "elevation_curve": self.curve.rows(),
            "nuisances": self.curve.nuisances, "notes": list(self.notes), "checkpoint": self.checkpoint,
            "curve_solver": None if self.head is None else {"lat": g.lat_deg, "lon": g.lon_deg},
            "sun_track": self.sun_track,
            "camera_tilt": None if self.camera_tilt is None else {
                "tilt_deg": float(self.camera_tilt[0]), "azimuth_deg": float(self.camera_tilt[1])},
        }
        return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [self.lon_deg, self.lat_deg]},
                "properties": props}


def write_geojson(path, result) -> Path:
    """Write an estimate (a Feature) or several (a FeatureCollection) as GeoJSON, atomically."""
    from formats import write_json

    path = Path(path)
    if isinstance(result, LocateResult):
        write_json(path, result.to_geojson())
    else:
        write_json(path, {"type": "FeatureCollection", "features": [r.to_geojson() for r in result]})
    return path



__all__ = ["LocateResult", "write_geojson"]
