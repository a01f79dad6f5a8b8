"""inversion/robust_model.py: the model at a fixed sun is the mix Σⱼ cⱼ(θ)·Bⱼ that the nuisance step evaluates."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from inversion.robust_model import BASIS_IMAGES, BOUNDS, NUISANCES, RobustModel, _sky_values, _unbounded
from physics.fisheye import FisheyeCamera
from physics.snell import N_WATER

CAM = FisheyeCamera.square(16)


@pytest.mark.parametrize("tilt", [(0.0, 0.0), (2.0, -1.5)])
def test_the_basis_mix_is_the_model_at_any_nuisances(tilt):
    # Identity, not a fit: every term is affine in f, f·p_max, δ and linear in the tables' weights, so the
    # mix must reproduce stokes() to float rounding at nuisances far from the two points the basis used.
    sky = jnp.asarray(_sky_values(N_WATER, jax.config.jax_enable_x64))   # sky_table(), from the suite's store
    model = RobustModel(surface_tilt=tilt)
    rng = np.random.default_rng(3)
    for e, h in ((8.0, 40.0), (35.0, 200.0), (72.0, 310.0)):
        basis = model.basis(e, h, CAM, sky)
        assert basis.shape == (BASIS_IMAGES,) + (CAM.height, CAM.width, 3)
        for _ in range(3):
            t = jnp.asarray(_unbounded([lo + (hi - lo) * rng.uniform(0.05, 0.95) for lo, hi in
                                        (BOUNDS[k] for k in NUISANCES)]))
            direct = np.asarray(model.stokes(e, h, CAM, (t, sky)))
            mixed = np.asarray(jnp.tensordot(model.coefficients(t), basis, axes=1))
            assert np.abs(direct[..., 1:]).max() > 0
            # Measured 6e-8 of the largest value (float32 rounding); a 1 % error in any of the five
            # leading weights or the larger table weights moves it by 1e-5 to 7e-3.
            np.testing.assert_allclose(mixed, direct, rtol=0, atol=1e-6 * np.abs(direct).max())
