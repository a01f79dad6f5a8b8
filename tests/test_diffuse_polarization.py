"""The diffuse light's polarization (physics/diffuse_polarization.py): identities and the overcast Mitsuba render.

The render check isolates what the term stands for: an overcast sky
(uniform, unpolarized; sun irradiance 0) over a clear water 1 m deep,
rendered with full multiple scattering (path depth 64). The once-scattered
sky and the direct sky (physics/skylight.py, physics/direct_skylight.py)
leave the multiply scattered part; the symmetric profile must take most of
it up, with the measured sign (horizontal E-vector: Q < 0 in the view's
basis, Waterman 1954).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls

from physics.diffuse_polarization import (DIFFUSE_COMPONENTS, diffuse_polarization_stokes,
                                          diffuse_polarization_stokes_at, diffuse_profile_hats,
                                          diffuse_profile_nodes_deg)
from physics.direct_skylight import direct_skylight_stokes
from physics.fisheye import FisheyeCamera, pixel_polar
from physics.skylight import skylight_table, table_stokes
from physics.snell import critical_angle_deg


def test_hats_interpolate_their_nodes_and_sum_to_one_past_the_first():
    nodes = np.array(diffuse_profile_nodes_deg())
    assert nodes[0] == pytest.approx(float(critical_angle_deg()), abs=1e-4)     # 48.61° for n = 1.333
    at_nodes = np.asarray(diffuse_profile_hats(nodes))
    np.testing.assert_allclose(at_nodes, np.eye(DIFFUSE_COMPONENTS), atol=1e-6)
    z = np.linspace(nodes[0], 95.0, 57)
    np.testing.assert_allclose(np.asarray(diffuse_profile_hats(z)).sum(0), 1.0, atol=1e-6)
    assert np.all(np.asarray(diffuse_profile_hats(np.array([0.0, nodes[0] - 15.0]))) == 0.0)
    # Halfway up the first hat's rise (θc − 7.5°): 0.5.
    assert float(diffuse_profile_hats(nodes[0] - 7.5)[0]) == pytest.approx(0.5, abs=1e-6)


def test_the_pattern_is_radial_or_tangential_about_the_zenith():
    # Q = Λ, U = 0 in the view's (e_θ, ·) basis: in the image frame the AoP is the polar angle φ itself
    # (weight > 0: the E-vector in the vertical plane, radial in the image) and S0 = 0.
    phi = np.linspace(0.0, 350.0, 36)
    S = np.asarray(diffuse_polarization_stokes_at(np.full_like(phi, 70.0), phi))
    assert S.shape == (DIFFUSE_COMPONENTS, 36, 3)
    s = S.sum(0)
    np.testing.assert_allclose(s[:, 0], 0.0)
    aop = 0.5 * np.degrees(np.arctan2(s[:, 2], s[:, 1]))
    np.testing.assert_allclose((aop - phi + 90.0) % 180.0 - 90.0, 0.0, atol=1e-3)
    np.testing.assert_allclose(np.hypot(s[:, 1], s[:, 2]), 1.0, atol=1e-6)


def test_the_multiply_scattered_overcast_sky_is_taken_up_with_a_horizontal_e_vector():
    from render.mitsuba_setup import setup_mitsuba
    from render.scene import SceneSettings, WaterScene
    from scenes import load_water

    setup_mitsuba()
    w = load_water("clear")
    size, spp = 32, 1024
    cam = FisheyeCamera.square(size, 185.0)
    sc = WaterScene(SceneSettings(size=size, max_depth=64, sky="rayleigh"))
    e, az, hd = 20.0, 100.0, 10.0
    sc.set_frame(sun_elevation_deg=e, sun_azimuth_deg=az, water=w, heading_deg=hd, sky_ratio=1.0,
                 overcast_fraction=1.0, depth_m=1.0)
    sc.params["sun.irradiance"] = 0.0
    sc.params.update()
    R1, R2 = (np.asarray(sc.render(spp=spp, seed=s))[..., :3] for s in (5, 6))
    R = 0.5 * (R1 + R2)
    comp = np.asarray(table_stokes(jnp.asarray(skylight_table().values), e, az - hd, cam))
    f = w.particle_fraction
    K = (1 - f) * comp[..., 0, :] + f * comp[..., 2, :]            # the once-scattered unpolarized sky (δ = 0)
    D = np.asarray(direct_skylight_stokes(e, az - hd, cam, dolp_max=0.0))
    H = np.asarray(diffuse_polarization_stokes(cam))
    zen, _, inside = (np.asarray(a) for a in pixel_polar(cam))
    # Pixels whose footprint (~6° here) stays clear of the window's steep edge.
    keep = inside & (np.abs(zen - float(critical_angle_deg())) > 7.0) & (zen < 88.0)
    y = R[..., 1:][keep].ravel()
    noise = 0.5 * np.linalg.norm((R1 - R2)[..., 1:][keep]) / np.linalg.norm(y)   # the mean's noise, relative
    cols = [K[..., 1:][keep].ravel(), D[..., 1:][keep].ravel()]

    def fit(columns):
        # Weights of K and D >= 0; the profile's weights are fitted as −a >= 0 (the model's bound a <= 0).
        A = np.stack(columns, 1)
        c, res = nnls(A, y)
        return c, res / np.linalg.norm(y)

    _, without = fit(cols)
    c, with_profile = fit(cols + [-H[k][..., 1:][keep].ravel() for k in range(DIFFUSE_COMPONENTS)])
    excess = [np.sqrt(max(r**2 - noise**2, 0.0)) for r in (without, with_profile)]
    print(f"relative residual without the profile {without:.3f}, with {with_profile:.3f}, noise {noise:.3f}; "
          f"beyond the noise {excess[0]:.3f} -> {excess[1]:.3f}; -a = {c[2:]}")
    # Measured 2026-12-21: 32 px, 2 x 1024 spp, beyond the noise 0.082 -> 0.015; a 64 px, 2 x 2048 spp render:
    # relative residual 0.100 -> 0.040, where the render without multiple scattering (path depth 3) leaves 0.044.
    assert excess[1] < 0.5 * excess[0]
    # The horizontal E-vector carries it: the outer nodes (outside the window) take weight.
    assert c[2 + 1:].max() > 0.0 and c[2:].sum() > 0.0
