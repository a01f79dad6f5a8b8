"""polargeo camera input: raw polarization-camera files and timestamps in, a sequence folder out.

One module per step of :func:`ingest`: :mod:`camera.files` (finding and
reading raw frames), :mod:`camera.timestamps`, :mod:`camera.sensor` (bit
depth, unflip, demosaic, saturation), :mod:`camera.resample` (the image
circle to ``size × size``), :mod:`camera.frame` (one frame), and
:mod:`camera.ingest` (the folder, written atomically). The fisheye
calibration file is :mod:`camera.calibration`; estimating the image circle
from S0 is :mod:`camera.circle`. Imports :mod:`physics` and :mod:`formats`
only (never Mitsuba).
"""

from camera.calibration import FisheyeCalibration, read_calibration, write_calibration
from camera.circle import CircleEstimate, estimate_circle
from camera.files import IMAGE_SUFFIXES, INPUT_KINDS, RawFrame, find_raw_frames, read_image, read_image_datetime
from camera.frame import FrameResult, IngestOptions, ingest_frame
from camera.ingest import IngestReport, ingest
from camera.resample import box_integrals, downsample_stokes, resample_to_circle
from camera.sensor import (DEMOSAIC_METHODS, FLIPS, analyzers_bilinear, analyzers_superpixel, saturation_valid,
                           sensor_bit_depth, unflip)
from camera.timestamps import (frame_timestamps, parse_utc_offset, timestamp_from_exif, timestamp_from_name,
                               timestamps_from_csv)

__all__ = ["FisheyeCalibration", "read_calibration", "write_calibration", "CircleEstimate", "estimate_circle",
           "IMAGE_SUFFIXES", "INPUT_KINDS", "RawFrame", "find_raw_frames", "read_image", "read_image_datetime",
           "FrameResult", "IngestOptions", "ingest_frame", "IngestReport", "ingest",
           "box_integrals", "downsample_stokes", "resample_to_circle",
           "DEMOSAIC_METHODS", "FLIPS", "analyzers_bilinear", "analyzers_superpixel", "saturation_valid",
           "sensor_bit_depth", "unflip",
           "frame_timestamps", "parse_utc_offset", "timestamp_from_exif", "timestamp_from_name", "timestamps_from_csv"]
