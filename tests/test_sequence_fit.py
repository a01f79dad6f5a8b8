"""The joint sequence fit with water and sky nuisances (inversion/sequence_fit.py).

Frames are synthesized with the full forward model (sun with particles +
scattered Rayleigh skylight, physics/skylight.py) at nuisances the fit is not
told; with the nuisances given the fit is exact, fitted it must cut the
pure-water fit's bias.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from inversion.frame_fit import fit_frames
from inversion.robust_model import _sky_values
from inversion.sequence_fit import NUISANCES, RobustModel, _unbounded, fit_sequence
from physics.fisheye import FisheyeCamera
from physics.snell import N_WATER

CAM = FisheyeCamera.square(32)
TRUE = {"particle_fraction": 0.97, "particle_p_max": 0.35, "sky_ratio": 0.3, "sky_dolp_max": 0.7, "direct_sky": 1.2,
        "sun_halo": 0.6, "diffuse_1": -0.0005, "diffuse_2": -0.001, "diffuse_3": -0.002, "diffuse_4": -0.002}
ELEV = np.array([12.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 78.0])
HEAD = np.array([100.0, 110.0, 125.0, 145.0, 180.0, 220.0, 245.0, 260.0])


def synthetic_sequence():
    t = jnp.asarray(_unbounded([TRUE[k] for k in NUISANCES]))
    sky = jnp.asarray(_sky_values(N_WATER, jax.config.jax_enable_x64))   # sky_table(), from the suite's store
    m = RobustModel()
    S = np.stack([np.asarray(m.stokes(e, h, CAM, (t, sky))) for e, h in zip(ELEV, HEAD)])
    return np.concatenate([S, np.zeros(S.shape[:-1] + (1,))], -1)


def test_full_model_frames_reduce_the_pure_water_bias():
    """Regression snapshot of this synthetic sequence (measured 2026-12-21, with the direct sky and the
    sun's halo in the model and in the frames, w = 1.2, τ = 0.6): RMS elevation error pure-water fit
    4.5°, alternation (default) 0.83°, joint nuisance step 0.32° (the residual is the priors' pull on
    weakly identified nuisances: the sky ratio and the halo trade off, fitted r = 0.23 and τ = 0.39
    against 0.3 and 0.6; w 0.67 against 1.2)."""
    S = synthetic_sequence()
    rms = lambda fit: float(np.sqrt(np.mean((fit.elevation_deg - ELEV) ** 2)))  # noqa: E731
    old = rms(fit_frames(S, CAM, fit_size=None))
    alt = fit_sequence(S, CAM, fit_size=None)
    joint = fit_sequence(S, CAM, fit_size=None, joint=True)
    assert old > 3.0
    assert rms(alt) < 0.6 * old
    assert rms(joint.frames) < 0.8
    assert abs(joint.nuisances["sky_ratio"] - TRUE["sky_ratio"]) < 0.1
    assert not alt.frames.no_signal.any()
    assert [h["round"] for h in alt.history] == list(range(len(alt.history)))


def test_fixed_nuisances_skip_the_nuisance_fit():
    S = synthetic_sequence()[:3]
    fit = fit_sequence(S, CAM, fit_size=None, nuisances=TRUE)
    assert len(fit.history) == 1
    np.testing.assert_allclose([fit.nuisances[k] for k in NUISANCES], [TRUE[k] for k in NUISANCES], atol=1e-3)
    assert np.max(np.abs(fit.elevation_deg - ELEV[:3])) < 0.05


def test_bad_options_are_clear_errors():
    S = synthetic_sequence()[:1]
    with pytest.raises(ValueError, match="nuisances"):
        fit_sequence(S, CAM, nuisances={"sky_ratio": 0.1})
    with pytest.raises(ValueError, match="rounds"):
        fit_sequence(S, CAM, rounds=-1)
