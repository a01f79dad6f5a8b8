"""Wind waves on the surface (Cox–Munk facets, polarized) and the world's sky card."""

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from physics.stokes import dolp
from render.render_frame import make_request, render_frame, request_key
from physics import cox_munk_mean_square_slope
from render.scene import SceneSettings, WaterScene
from scenes import load_water

# Sky only (no sun), single scattering: what the camera sees is the sky through the surface.
SKY = dict(water="clear", size=64, spp=32, max_depth=2, seed=3, sky="uniform", sun_dimming=0.0, sky_ratio=0.3)


def _profile(S, width=2.5):
    n = S.shape[0]
    yy, xx = np.mgrid[0:n, 0:n]
    theta = np.hypot(xx - (n - 1) / 2, yy - (n - 1) / 2) / (n / 2) * 92.5   # equidistant fisheye, fov 185°
    edges = np.arange(0.0, 92.5 + width, width)
    return np.array([S[..., 0][(theta >= a) & (theta < b)].mean() for a, b in zip(edges[:-1], edges[1:])]), width


def test_cox_munk_slope_variance():
    # Cox & Munk (1954): σ² = 0.003 + 5.12e-3 U; U = 10 m/s gives 0.0542.
    assert cox_munk_mean_square_slope(10.0) == pytest.approx(0.0542)
    assert cox_munk_mean_square_slope(0.0) == 0.0
    with pytest.raises(ValueError, match="wind_speed_m_s"):
        cox_munk_mean_square_slope(-1.0)


def test_flat_facets_are_the_smooth_dielectric_sample_for_sample():
    water = load_water("clear")
    frames = []
    for waves in (False, True):
        sc = WaterScene(SceneSettings(size=32, max_depth=2, sky="rayleigh", waves=waves))
        sc.set_frame(sun_elevation_deg=40.0, sun_azimuth_deg=30.0, water=water, sky_ratio=0.3)
        frames.append(sc.render(16, 5))
    assert np.allclose(frames[0], frames[1], atol=1e-6 * np.abs(frames[0]).max())


def test_snells_window_edge_blurs_as_the_slope_variance_predicts():
    flat, _ = render_frame(40.0, 0.0, **SKY)
    pf, w = _profile(flat)
    c = np.arange(len(pf)) * w + w / 2
    sel = (c > 30) & (c < 70)                      # around the critical angle 48.6°
    U = 8.0
    wavy, attrs = render_frame(40.0, 0.0, **SKY, wind_speed_m_s=U)
    pw, _ = _profile(wavy)
    # First order: a facet tilted by β in the ray's plane shifts the angle of incidence by β,
    # so the wavy profile is the flat one convolved with the in-plane tilt, σ = sqrt(σ²/2).
    sigma_deg = math.degrees(math.sqrt(cox_munk_mean_square_slope(U) / 2.0))
    err = {f: np.sqrt(np.mean((gaussian_filter1d(pf, f * sigma_deg / w, mode="nearest")[sel] - pw[sel]) ** 2))
           for f in (0.5, 1.0, 2.0)}
    assert err[1.0] < 0.6 * err[0.5] and err[1.0] < 0.6 * err[2.0]
    assert err[1.0] < 0.05 * pf[sel].max()
    assert attrs["wind_speed_m_s"] == U
    # the facets keep the Fresnel polarization of the window (not an unpolarized rough BSDF)
    assert np.asarray(dolp(wavy))[24:40, 24:40].mean() > 0.5 * np.asarray(dolp(flat))[24:40, 24:40].mean() > 0


def test_sky_card_changes_the_window_and_the_render_key():
    kw = dict(water="clear", size=32, spp=16, max_depth=2, seed=1)
    base, a = render_frame(40.0, 10.0, **kw)
    window = (slice(12, 20), slice(12, 20))
    d0 = np.asarray(dolp(base))[window].mean()
    half, b = render_frame(40.0, 10.0, **kw, sky_dolp_max=0.375)
    cloud, c = render_frame(40.0, 10.0, **kw, overcast_fraction=1.0)
    dim, d = render_frame(40.0, 10.0, **kw, sun_dimming=0.5)
    assert np.asarray(dolp(half))[window].mean() < 0.8 * d0
    assert np.asarray(dolp(cloud))[window].mean() < 0.2 * d0
    # the sun's share of S0 halves; the sky's stays (independent: the sky-only render)
    sky_only, _ = render_frame(40.0, 10.0, **kw, sun_dimming=0.0)
    sun_part = base[..., 0].sum() - sky_only[..., 0].sum()
    assert dim[..., 0].sum() - sky_only[..., 0].sum() == pytest.approx(0.5 * sun_part, rel=0.02)
    keys = {x["render_key"] for x in (a, b, c, d)}
    assert len(keys) == 4
    assert a["render_key"] == request_key(make_request(40.0, 10.0, **kw))
