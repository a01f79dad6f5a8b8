"""Occluders (dark fish in the field) and patchy cloud: off by default, known answers when on."""

import dataclasses
import hashlib
import json
import math

import numpy as np
import pytest

from physics.stokes import dolp
from render import RenderRequest, render_stokes
from render.clouds import cloud_field
from render.occluders import OCCLUDER_SLOTS, occluded_pixels, occluder_layout
from synth.aop3 import image_circle

BASE = dict(sun_elevation_deg=50.0, sun_azimuth_deg=10.0, water="coastal", size=32, spp=8, max_depth=2,
            sky="rayleigh", seed=2)
OCC = dict(occluder_count=3, occluder_radius_min_deg=10.0, occluder_radius_max_deg=14.0, occluder_seed=5)


def test_fields_left_off_change_neither_pixels_nor_keys():
    from render.render_frame import _LATER_FIELDS, request_key
    from render.scene import SceneSettings, scene_dict
    from render.mitsuba_setup import setup_mitsuba

    setup_mitsuba()
    import mitsuba as mi

    small = dict(BASE, size=16, spp=4)
    explicit = dict(occluder_count=0, cloud_cover=0.0, occluder_seed=0.0, cloud_seed=0.0)
    np.testing.assert_array_equal(render_stokes(RenderRequest(**small)),
                                  render_stokes(RenderRequest(**small, **explicit)))
    # the scene of a default request holds exactly what it held before occluders and clouds existed
    assert set(scene_dict(SceneSettings())) == {"type", "integrator", "water", "camera", "sun", "surface", "sky"}
    assert "clouds" not in scene_dict(SceneSettings())["sky"]
    # the render key of a default request is the digest of the older field set
    req = RenderRequest(**small)
    d = {k: v for k, v in dataclasses.asdict(req).items() if k not in _LATER_FIELDS}
    from scenes import load_water

    d["water"] = load_water(req.water).to_dict()
    d["ms_filter_px"] = req.filter_px()
    d["mitsuba"] = [mi.__version__, mi.variant()]
    old = hashlib.sha256(json.dumps(d, sort_keys=True, default=float).encode()).hexdigest()[:32]
    assert request_key(req) == old
    assert request_key(RenderRequest(**small, occluder_count=1)) != old


def test_occluded_pixels_are_dark_and_less_polarized_the_rest_unchanged():
    ref = render_stokes(RenderRequest(**BASE))
    req = RenderRequest(**BASE, **OCC)
    occ = render_stokes(req)
    from render.occluders import request_occluders as _occluders

    layout = _occluders(req, req.seed)
    assert len(layout) == 3
    inside = occluded_pixels(layout, 32, 185.0, 0.0, margin_deg=-3.0)
    clear = ~occluded_pixels(layout, 32, 185.0, 0.0, margin_deg=6.0) & image_circle(32, 32, 185.0)
    assert inside.sum() >= 10 and clear.sum() > 500
    # a black target 0.5 m away in c = 2.4 /m water keeps ~exp(−1.2) ≈ 0.30 of the background's
    # contrast: what is left is path radiance in front of it plus its own 5 % diffuse reflection
    ratio = occ[inside, 0].mean() / ref[inside, 0].mean()
    assert 0.15 < ratio < 0.5
    assert np.asarray(dolp(occ))[inside].mean() < 0.85 * np.asarray(dolp(ref))[inside].mean()
    # single scattering: rays that miss the spheres follow the same samples, so those pixels are unchanged
    np.testing.assert_array_equal(occ[clear], ref[clear])


def test_a_brighter_occluder_is_brighter_and_still_unpolarized_itself():
    # Seen from below, an occluder shows its underside, which the sun does not reach: it is lit only
    # by upwelling (multiply scattered) light, so only a multiple-scattering render sees its reflectance.
    ms = dict(BASE, spp=16, max_depth=8, ms_filter_px=0.0)
    dark = render_stokes(RenderRequest(**ms, **OCC, occluder_reflectance=0.0))
    light = render_stokes(RenderRequest(**ms, **OCC, occluder_reflectance=1.0))
    from render.occluders import request_occluders as _occluders

    inside = occluded_pixels(_occluders(RenderRequest(**BASE, **OCC), 2), 32, 185.0, 0.0, margin_deg=-3.0)
    assert light[inside, 0].mean() > 1.04 * dark[inside, 0].mean()
    # the added (diffuse) light carries no polarization: |S1, S2| barely change
    dq = np.abs(light[inside, 1:3] - dark[inside, 1:3]).mean()
    assert dq < 0.2 * (light[inside, 0] - dark[inside, 0]).mean()


def test_layout_is_seeded_bounded_and_stays_under_the_surface():
    a = occluder_layout(5, 3.0, 8.0, 2.0, seed=11, depth_m=0.6)
    assert a == occluder_layout(5, 3.0, 8.0, 2.0, seed=11, depth_m=0.6)
    assert a != occluder_layout(5, 3.0, 8.0, 2.0, seed=12, depth_m=0.6)
    for o in a:
        centre, r = o.sphere(0.6)
        assert centre[2] + r <= -0.02 + 1e-9           # below the surface
        assert r < o.distance_m                         # the camera is outside it
        assert 3.0 <= o.radius_deg <= 8.0 and o.zenith_deg <= 85.0
    with pytest.raises(ValueError):
        occluder_layout(OCCLUDER_SLOTS + 1, 3.0, 8.0, 1.0, 0, 1.0)


def _sky(clouds):
    from render.mitsuba_setup import setup_mitsuba

    setup_mitsuba()
    import mitsuba as mi

    sky = mi.load_dict({"type": "rayleigh_sky", "radiance": 2.0, "sun_x": 0.0, "sun_y": 0.6, "sun_z": 0.8,
                        "dolp_max": 0.75, "clouds": True})
    p = mi.traverse(sky)
    p["cloud_omega"] = mi.Float(clouds.omega.ravel().tolist())
    p["cloud_phase"] = mi.Float(clouds.phase.tolist())
    p["cloud_kappa"] = clouds.kappa
    p["cloud_threshold"] = clouds.threshold
    p["cloud_brightness"] = clouds.brightness
    p.update()
    return sky


def test_sky_plugin_inside_and_outside_the_cloud_patches():
    import mitsuba as mi

    from render.plugins.sky_dome import sky_stokes_basis

    clouds = cloud_field(0.5, 25.0, seed=4, brightness=1.7)
    rng = np.random.default_rng(0)
    v = rng.normal(size=(4000, 3))
    v[:, 2] = np.abs(v[:, 2])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    o = clouds.opacity(v)
    assert 0.4 < (o > 0.5).mean() < 0.6                # the cover fraction is the share of the dome
    sky = _sky(clouds)
    for want in (1.0, 0.0):
        d = v[o == want][:50]
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*(-d.T))
        val = sky.eval(si)
        s = np.array([np.asarray(val[i][0][0]) for i in range(3)])
        c0, c1, c2 = (np.asarray(x) for x in sky_stokes_basis(mi.Vector3f(*d.T), mi.Vector3f(0.0, 0.6, 0.8),
                                                              2.0, 0.75))
        if want == 1.0:      # cloud: unpolarized, 1.7 × the clear radiance
            np.testing.assert_allclose(s[0], 1.7 * 2.0, rtol=1e-5)
            np.testing.assert_allclose(s[1:], 0.0, atol=1e-6)
        else:                # clear: the Rayleigh pattern
            np.testing.assert_allclose(s, np.stack([np.broadcast_to(c0, s[0].shape), c1, c2]), rtol=1e-4, atol=1e-6)
            assert np.hypot(s[1], s[2]).mean() / s[0].mean() > 0.2


def test_cloud_over_the_sun_dims_it():
    from render.scene import SceneSettings, WaterScene
    from scenes import load_water

    to_sun = np.array([0.0, math.cos(math.radians(40.0)), math.sin(math.radians(40.0))])
    seeds = [s for s in range(40) if cloud_field(0.5, 20.0, s).opacity(to_sun) == 1.0]
    free = [s for s in range(40) if cloud_field(0.5, 20.0, s).opacity(to_sun) == 0.0]
    assert seeds and free
    scene = WaterScene(SceneSettings(size=8, max_depth=2, clouds=True))
    irr = {}
    for name, seed in (("covered", seeds[0]), ("free", free[0])):
        scene.set_frame(sun_elevation_deg=40.0, sun_azimuth_deg=0.0, water=load_water("clear"),
                        clouds=cloud_field(0.5, 20.0, seed, sun_transmittance=0.25))
        irr[name] = float(np.asarray(scene.params["sun.irradiance"])[0])
    assert irr["covered"] == pytest.approx(0.25 * irr["free"], rel=1e-6)


def test_snell_window_dolp_drops_with_cloud_cover():
    circle = image_circle(32, 32, 185.0)
    means = []
    for cover in (0.0, 0.5, 0.95):
        s = render_stokes(RenderRequest(**dict(BASE, water="clear"), cloud_cover=cover, cloud_seed=3))
        means.append(float(np.asarray(dolp(s))[circle].mean()))
    assert means[0] > means[1] > means[2]
    assert means[0] - means[2] > 0.05


def test_world_fields_reach_the_renderer_and_priors_leave_them_off():
    from render.library_build import world_render_kwargs
    from scenes.worlds import BASE_WORLD_FIELDS, World, clip_rng, load_prior

    w = load_prior("kona").sample(clip_rng(0, "kona", 3))
    assert w.occluder_count == 0 and w.cloud_cover == 0.0
    assert w.key() == [round(float(getattr(w, k)), 12) for k in BASE_WORLD_FIELDS]
    kw = world_render_kwargs(dataclasses.replace(w, occluder_count=2.0, cloud_cover=0.3))
    assert kw["occluder_count"] == 2.0 and kw["cloud_cover"] == 0.3
    with pytest.raises(ValueError, match="occluder_count"):
        World(occluder_count=1.5)
    with pytest.raises(ValueError, match="cloud_cover"):
        World(cloud_cover=1.2)
