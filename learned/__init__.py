"""The Polar Transformer (Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse Polarization Imagery").

Torch lives here only. Public surface: the model and its config, the loss,
checkpoints, training, the σ calibration, and inference on sequence
folders (the learned head, the learned curve with σ, the curve through
the shared solver, and its fusion with the analytic curve). Training
data come from the splice synthesizer (``synth``) or, without
libraries, from the analytic stand-in of :mod:`learned.analytic_stream`.
"""

from learned.calibration import SigmaCalibration, calibrate_checkpoint, fit_sigma_calibration
from learned.checkpoint import CheckpointError, load_checkpoint, read_meta, save_checkpoint
from learned.infer import (DEFAULT_CHECKPOINT, LearnedEstimate, fuse_with_analytic, load_model, predict_arrays,
                           predict_sequence, solve_curve)
from learned.model import PolarTransformer, PolarTransformerConfig, polar_loss
from learned.train import TrainConfig, run_training, train

__all__ = ["PolarTransformer", "PolarTransformerConfig", "polar_loss", "CheckpointError", "save_checkpoint",
           "load_checkpoint", "read_meta", "TrainConfig", "train", "run_training", "DEFAULT_CHECKPOINT",
           "LearnedEstimate", "load_model", "predict_sequence", "predict_arrays", "solve_curve",
           "fuse_with_analytic", "SigmaCalibration", "calibrate_checkpoint", "fit_sigma_calibration"]
