"""polargeo inversion: the per-frame elevation fit and the one shared geolocation solver.

Imports only :mod:`physics` (never torch, never render): estimators hand it
arrays, it hands back elevations and positions.
"""

from inversion.branch import fold_elevation, on_branch
from inversion.curve_fusion import FusedCurve, fuse_elevation_curves
from inversion.ellipse_calibration import (CalibratedEllipse, calibrate_geolocation,
                                          residual_lag1)
from inversion.frame_fit import FrameFit, fit_frames
from inversion.geolocate import Ellipse, Geolocation, Mode, bias_shape_cot, crlb_latlon, geolocate, geolocate_batch
from inversion.sequence_fit import SequenceFit
from inversion.sequence_fit import fit_sequence as fit_sequence_robust
from inversion.mismatch import Curve, MismatchCorrection, fit_mismatch_correction, identity_correction

__all__ = ["FrameFit", "fit_frames", "Ellipse", "Geolocation", "Mode", "bias_shape_cot", "crlb_latlon",
           "geolocate", "geolocate_batch", "Curve", "MismatchCorrection", "fit_mismatch_correction",
           "identity_correction", "fold_elevation", "on_branch", "CalibratedEllipse",
           "calibrate_geolocation", "residual_lag1", "FusedCurve", "fuse_elevation_curves", "SequenceFit",
           "fit_sequence_robust"]
