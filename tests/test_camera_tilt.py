"""``polargeo locate --camera-tilt``: a camera that leans under a level surface, its lean measured.

The sequence is synthesized with the analytic model (pure water) in the
surface's frame at the sun positions of the fast ephemeris, and seen by a
camera leaning 4° (physics/surface_tilt.py), so the pipeline told the lean
must find the place. That the leaning camera's pattern differs from a level
one's by degrees, and that the tilted model matches a Mitsuba render, is
tests/test_surface_tilt.py.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from formats import write_sequence
from physics.ephemeris import sun_position
from physics.fisheye import FisheyeCamera
from physics.single_scattering import single_scattering_stokes_at
from physics.surface_tilt import in_tilted_frame, sun_in_surface_frame, surface_rotation, surface_tilt_of_camera
from test_cli_fit_locate import env, run  # noqa: F401  (the shared subprocess environment)
from test_geolocate import day_samples, geodesic_km

LAT, LON, DAY = 27.76, -82.6, "2025-05-20"      # Tampa Bay (scenes/sites.toml)
CAM = FisheyeCamera.square(32)
HEADING, LEAN, LEAN_AZIMUTH = 75.0, 4.0, 120.0


@pytest.fixture(scope="module")
def leaning(tmp_path_factory):
    utc, _ = day_samples(LAT, LON, DAY, n=16, min_elev=10.0)
    tilt = tuple(float(v) for v in surface_tilt_of_camera(LEAN, LEAN_AZIMUTH))
    with jax.enable_x64(True):
        el, az = (np.asarray(x) for x in sun_position(utc, LAT, LON))
        # The sun in the leaning camera's frame: the surface frame rotated back (Rᵀ).
        e_cam, h_cam = sun_in_surface_frame(el, az - HEADING, surface_rotation(*tilt).T)
        stokes = np.stack([np.asarray(in_tilted_frame(single_scattering_stokes_at, e, h, CAM, tilt))
                           for e, h in zip(np.asarray(e_cam), np.asarray(h_cam))])
    folder = tmp_path_factory.mktemp("lean") / "tampa"
    write_sequence(folder, stokes.astype(np.float32), utc, CAM, truth={"lat": LAT, "lon": LON})
    return folder


def test_told_the_lean_the_robust_fit_finds_the_place(leaning, env):  # noqa: F811
    p = run(env, "locate", leaning, "--method", "robust", "--camera-tilt", LEAN, "--camera-tilt-azimuth",
            LEAN_AZIMUTH, "--json")
    assert p.returncode == 0, p.stderr
    props = json.loads(p.stdout)["properties"]
    assert props["camera_tilt"] == {"tilt_deg": LEAN, "azimuth_deg": LEAN_AZIMUTH}
    err = geodesic_km(LAT, LON, props["lat"], props["lon"])
    print(f"told the 4° lean: {err:.1f} km")
    # The same frames located without --camera-tilt land 637 km off (measured 2026-12-21: the lean
    # moves the sun the level fit reads by 4° or more); told, within a few km (measured 0.1 km).
    assert err < 25.0


@pytest.mark.parametrize("args,message", [
    (("--camera-tilt", "-1"), "--camera-tilt"),
    (("--camera-tilt", "50"), "--camera-tilt"),
    (("--camera-tilt", "3", "--method", "analytic"), "robust model only"),
    (("--camera-tilt", "3", "--method", "learned"), "robust model only"),
])
def test_a_bad_or_unusable_lean_is_refused_before_fitting(leaning, env, args, message):  # noqa: F811
    p = run(env, "locate", leaning, *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in p.stderr
