"""inversion.curve_fusion: inverse-variance fusion of the analytic and learned curves, inflated on disagreement."""

import numpy as np
import pytest

from inversion.curve_fusion import fuse_elevation_curves


def test_agreeing_curves_give_the_inverse_variance_mean():
    f = fuse_elevation_curves([10.0, 20.0], [1.0, 1.0], [10.5, 20.0], [2.0, 1.0])
    # Closed form: (10/1 + 10.5/4)/(1 + 1/4) = 10.1; σ̂ = (1 + 1/4)^-1/2.
    np.testing.assert_allclose(f.elevation_deg, [10.1, 20.0])
    np.testing.assert_allclose(f.sigma_deg, [(1.25) ** -0.5, 0.5 ** 0.5])
    np.testing.assert_allclose(f.weight_a, [0.8, 0.5])
    assert list(f.source) == ["both", "both"]


def test_disagreement_inflates_sigma_by_the_birge_ratio():
    f = fuse_elevation_curves([0.0], [1.0], [10.0], [1.0])
    # χ² = 100/2 = 50; σ̂² = 0.5 · 50 = 25.
    assert f.chi2[0] == pytest.approx(50.0) and f.sigma_deg[0] == pytest.approx(5.0)
    assert fuse_elevation_curves([0.0], [1.0], [10.0], [1.0], inflate=False).sigma_deg[0] == pytest.approx(0.5 ** 0.5)


def test_a_missing_sample_takes_the_other_curve():
    f = fuse_elevation_curves([np.nan, 5.0, np.nan], [1.0, 2.0, 1.0], [7.0, np.nan, np.nan], [3.0, 1.0, 1.0])
    np.testing.assert_allclose(f.elevation_deg[:2], [7.0, 5.0])
    np.testing.assert_allclose(f.sigma_deg[:2], [3.0, 2.0])
    assert np.isnan(f.elevation_deg[2]) and list(f.source) == ["b", "a", "none"]


def test_fused_sigma_matches_the_scatter_of_consistent_estimates():
    """Independent computation: Monte Carlo of two unbiased Gaussian estimators of the same elevation."""
    rng = np.random.default_rng(0)
    n, sa, sb = 200_000, 1.0, 2.0
    ea = 30.0 + sa * rng.standard_normal(n)
    eb = 30.0 + sb * rng.standard_normal(n)
    f = fuse_elevation_curves(ea, np.full(n, sa), eb, np.full(n, sb), inflate=False)
    assert np.std(f.elevation_deg) == pytest.approx(f.sigma_deg[0], rel=0.01)
    assert np.mean(f.chi2) == pytest.approx(1.0, rel=0.02)  # E[χ²] = 1 for consistent estimates


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="one elevation and one sigma"):
        fuse_elevation_curves([1.0, 2.0], [1.0, 1.0], [1.0], [1.0])
    with pytest.raises(ValueError, match="sigma_b_deg must be positive"):
        fuse_elevation_curves([1.0], [1.0], [1.0], [0.0])
