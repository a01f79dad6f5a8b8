"""The renderer against physics: single scattering vs the analytic model, heading, polarizer sign,
and what multiple scattering does to the pattern."""

import math

import numpy as np
import pytest

from physics.fisheye import FisheyeCamera, pixel_polar
from physics.single_scattering import single_scattering_stokes
from physics.stokes import aop_deg, dolp
from render.render_frame import render_frame
from scenes import load_water

SIZE, SPP = 64, 64
CAMERA = FisheyeCamera.square(SIZE)
#: Pixels whose centre lies inside the image circle (rim pixels are only partly lit).
INSIDE = np.asarray(pixel_polar(CAMERA)[2])


def _wrap(a):
    return (np.asarray(a) + 90.0) % 180.0 - 90.0


def _analytic(elevation, azimuth, heading, water):
    w = load_water(water)
    return np.asarray(single_scattering_stokes(
        elevation, azimuth - heading, CAMERA, n_water=w.n_water, particle_fraction=w.particle_fraction,
        particle_g=w.g, particle_p_max=w.p_max, depolarization=w.depolarization, depth_m=1.0,
        sigma_t_per_m=w.sigma_t_per_m, albedo=w.albedo))


def _single(elevation, azimuth, heading, water="clear", seed=1):
    S, _ = render_frame(elevation, azimuth, heading_deg=heading, water=water, size=SIZE, spp=SPP,
                        max_depth=2, sky="none", seed=seed)
    return S


@pytest.mark.parametrize("elevation", [20.0, 45.0, 70.0])
@pytest.mark.parametrize("azimuth,heading", [(30.0, 0.0), (200.0, 75.0)])
def test_single_scattering_render_matches_the_analytic_model(elevation, azimuth, heading):
    # Issue 4: ≤ 0.5° RMS AoP over pixels with DoLP > 0.05, DoLP mean within 2%, at 64x64/64 spp.
    S = _single(elevation, azimuth, heading)
    R = _analytic(elevation, azimuth, heading, "clear")
    m = (np.asarray(dolp(R)) > 0.05) & (R[..., 0] > 0)
    assert m.sum() > 0.5 * SIZE * SIZE
    err = _wrap(np.asarray(aop_deg(S)) - np.asarray(aop_deg(R)))[m]
    assert math.sqrt(np.mean(err**2)) <= 0.5
    d_r, d_a = np.asarray(dolp(S))[m].mean(), np.asarray(dolp(R))[m].mean()
    assert abs(d_r / d_a - 1.0) <= 0.02
    # absolute radiance too (per unit solar irradiance): the render is calibrated, not just shaped
    assert S[..., 0][m].sum() / R[..., 0][m].sum() == pytest.approx(1.0, abs=0.05)


def test_single_scattering_in_turbid_water_matches_too():
    # Forward-peaked particle phase (HG g = 0.924) with p_max polarization, c = 8 /m.
    S = _single(45.0, 120.0, 10.0, water="turbid")
    R = _analytic(45.0, 120.0, 10.0, "turbid")
    m = (np.asarray(dolp(R)) > 0.05) & (R[..., 0] > 0)
    err = _wrap(np.asarray(aop_deg(S)) - np.asarray(aop_deg(R)))[m]
    assert math.sqrt(np.mean(err**2)) <= 0.5
    assert abs(np.asarray(dolp(S))[m].mean() / np.asarray(dolp(R))[m].mean() - 1.0) <= 0.02


def test_heading_rotates_the_image_and_the_aop():
    # docs/design.md: φ = 90° + (α − h). Turning the camera by +90° moves every world direction
    # 90° clockwise in the image, and the image axes turn with the camera: AoP' = AoP − 90°,
    # so (S1, S2) → (−S1, −S2).
    a = _single(40.0, 30.0, 0.0, seed=3)
    b = _single(40.0, 30.0, 90.0, seed=3)
    expect = np.rot90(a, k=-1).copy()
    expect[..., 1:3] *= -1.0
    m = (np.asarray(dolp(expect)) > 0.05) & INSIDE
    err = _wrap(np.asarray(aop_deg(b)) - np.asarray(aop_deg(expect)))[m]
    assert math.sqrt(np.mean(err**2)) < 0.5
    # a non-trivial rotation changes the pattern a lot (the test could fail)
    assert math.sqrt(np.mean(_wrap(np.asarray(aop_deg(b)) - np.asarray(aop_deg(a)))[m] ** 2)) > 20.0


def test_only_the_relative_heading_matters():
    # Sun azimuth and camera heading both +37°: the same image (statistically).
    a = _single(55.0, 10.0, 0.0, seed=4)
    b = _single(55.0, 47.0, 37.0, seed=5)
    m = (np.asarray(dolp(a)) > 0.05) & INSIDE
    err = _wrap(np.asarray(aop_deg(b)) - np.asarray(aop_deg(a)))[m]
    assert math.sqrt(np.mean(err**2)) < 0.5   # two independent 64-spp renders: noise ~0.3°


@pytest.mark.parametrize("plate_deg,heading", [(30.0, 0.0), (30.0, 20.0), (-70.0, 45.0), (0.0, 0.0)])
def test_polarizer_sign_through_the_renderer(plate_deg, heading):
    # docs/design.md sign test: a linear polarizer (Mitsuba's `polarizer`, transmission axis along the
    # plate's local x) rotated by `plate_deg` about +z (counter-clockwise from East seen from
    # above) in front of an unpolarized sky, seen at the image centre. Its transmission axis has
    # azimuth α = 90° − plate_deg, which the image shows at φ = 90° + α − h: AoP = φ (mod 180).
    from render.mitsuba_setup import setup_mitsuba

    setup_mitsuba()
    import mitsuba as mi

    from render.plugins.image_stokes import stokes_from_film

    size = 33
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "image_stokes", "inner": {"type": "volpath", "max_depth": 4}},
        "camera": {"type": "fisheye", "heading": heading, "depth": 1.0,
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}},
                   "sampler": {"type": "independent", "sample_count": 16}},
        "sky": {"type": "constant", "radiance": 1.0},
        "plate": {"type": "rectangle",
                  "to_world": mi.ScalarTransform4f().translate([0, 0, -0.5]).rotate([0, 0, 1], plate_deg).scale(0.2),
                  "bsdf": {"type": "polarizer"}},
    })
    S = stokes_from_film(mi.render(scene, seed=0))
    c = S[size // 2, size // 2]
    expected = 90.0 + (90.0 - plate_deg) - heading
    assert float(_wrap(aop_deg(c) - expected)) == pytest.approx(0.0, abs=0.05)
    assert float(dolp(c)) == pytest.approx(1.0, abs=1e-3)      # ideal polarizer: fully polarized
    assert c[0] == pytest.approx(0.5, rel=1e-3)                # Malus: half the unpolarized light
    # outside the plate the sky is unpolarized
    assert float(dolp(S[2, size // 2])) < 1e-3


def _aop_rms_weighted(S, R):
    """RMS AoP difference weighted by the render's polarized radiance (noise-robust)."""
    w = np.hypot(S[..., 1], S[..., 2])
    e = _wrap(np.asarray(aop_deg(S)) - np.asarray(aop_deg(R)))
    return math.sqrt(np.sum(w * e**2) / np.sum(w))


@pytest.mark.slow
def test_multiple_scattering_and_turbidity_lower_dolp_but_keep_the_elevation_pattern():
    # Multiple scattering depolarizes (each order mixes scattering planes); more so in turbid
    # water (Horváth & Varjú 2004, ch. 14). AoP stays sun-elevation driven (paper, Fig. 3):
    # the single-scattering model at the true elevation fits the multiply-scattered AoP better
    # than the model at ±25°.
    elevation, azimuth = 45.0, 30.0
    ss = _analytic(elevation, azimuth, 0.0, "clear")
    m = np.asarray(dolp(ss)) > 0.05
    means = {}
    for water, spp in (("clear", 64), ("coastal", 128), ("turbid", 256)):
        S, _ = render_frame(elevation, azimuth, water=water, size=SIZE, spp=spp, sky="none", seed=2)
        single = _analytic(elevation, azimuth, 0.0, water)
        means[water] = np.asarray(dolp(S))[m].mean()
        assert means[water] < 0.95 * np.asarray(dolp(single))[m].mean()
        fit = {e: _aop_rms_weighted(S, _analytic(e, azimuth, 0.0, water)) for e in (20.0, 45.0, 70.0)}
        assert fit[45.0] < min(fit[20.0], fit[70.0])
    assert means["clear"] > means["coastal"] > means["turbid"]


def test_refraction_through_a_tilted_surface_obeys_snell():
    # Pure geometry (physics), no Mitsuba: runs in any order, with or without a variant set.
    from physics import N_WATER, refracted_sun, surface_normal

    n = surface_normal(12.0, 250.0)
    sun = refracted_sun(35.0, 100.0, N_WATER, n)
    d, s = sun["direction"], sun["to_sun_air"]
    # Snell (Born & Wolf §1.5.1): sin θi = n·sin θt about the tilted normal, all in one plane
    assert math.sin(math.radians(sun["theta_i_deg"])) == pytest.approx(
        N_WATER * math.sin(math.radians(sun["theta_t_deg"])), rel=1e-6)
    assert abs(np.dot(np.cross(s, n), d)) < 1e-6
    assert sun["theta_i_deg"] == pytest.approx(math.degrees(math.acos(np.dot(s, n))), abs=1e-6)
    with pytest.raises(ValueError, match="behind the tilted surface"):
        refracted_sun(5.0, 0.0, N_WATER, surface_normal(30.0, 180.0))
    with pytest.raises(ValueError, match="tilt"):
        surface_normal(60.0, 0.0)


@pytest.mark.parametrize("tilt_azimuth,symmetric", [(0.0, True), (90.0, False)])
def test_surface_tilt_keeps_or_breaks_the_mirror_symmetry(tilt_azimuth, symmetric):
    # Sun due North at heading 0: the sun's vertical plane is the image's vertical axis and the
    # scene is mirror-symmetric about it (AoP → −AoP across it). A tilt toward the sun keeps that
    # symmetry; a tilt toward the East breaks it.
    S, _ = render_frame(40.0, 0.0, heading_deg=0.0, water="clear", size=SIZE, spp=SPP, max_depth=2,
                        sky="none", seed=8, surface_tilt_deg=10.0, surface_tilt_azimuth_deg=tilt_azimuth)
    mirror = S[:, ::-1].copy()
    mirror[..., 2] *= -1.0
    m = (np.asarray(dolp(S)) > 0.05) & INSIDE & INSIDE[:, ::-1]
    rms = math.sqrt(np.mean(_wrap(np.asarray(aop_deg(S)) - np.asarray(aop_deg(mirror)))[m] ** 2))
    if symmetric:
        assert rms < 0.6      # two noisy halves of one 64-spp render
    else:
        assert rms > 2.0
