"""The equidistant fisheye mapping of docs/design.md."""

import numpy as np
import pytest

from physics.fisheye import (FisheyeCamera, azimuth_from_image_phi, image_phi_from_azimuth,
                             pixel_polar)


def test_default_camera_matches_the_sequence_json_example():
    # docs/design.md's example camera block: 64 px, cx = cy = 31.5, radius 32, fov 185°.
    c = FisheyeCamera.square(64)
    assert (c.cx, c.cy, c.radius_px, c.fov_deg) == (31.5, 31.5, 32.0, 185.0)
    assert FisheyeCamera.from_dict(c.to_dict()) == c


def test_equidistant_radius_and_image_axes():
    c = FisheyeCamera(height=5, width=5, fov_deg=180.0, radius_px=2.0)
    zen, phi, inside = pixel_polar(c)
    zen, phi = np.asarray(zen), np.asarray(phi)
    # Centre pixel looks at the zenith; r = f·θ with f = 2 px / 90°.
    assert zen[2, 2] == 0.0
    assert zen[2, 4] == pytest.approx(90.0) and zen[0, 2] == pytest.approx(90.0)
    assert zen[2, 3] == pytest.approx(45.0)
    # Image +x is +col (φ = 0), image +y is −row (φ = 90°: row 0 is at the top).
    assert phi[2, 3] == pytest.approx(0.0)
    assert phi[1, 2] == pytest.approx(90.0)
    assert phi[3, 2] == pytest.approx(-90.0)
    assert bool(inside[2, 4]) and not bool(inside[0, 0])


def test_heading_convention_upward_image_is_a_mirrored_map():
    # docs/design.md: image-up shows azimuth h; image right shows h − 90° (West when up is North).
    assert image_phi_from_azimuth(0.0, 0.0) == 90.0        # North at image up
    assert image_phi_from_azimuth(270.0, 0.0) % 360 == 0.0  # West at image right (+x)
    assert float(azimuth_from_image_phi(0.0, 0.0)) == 270.0
    assert float(azimuth_from_image_phi(90.0, 40.0)) == 40.0


@pytest.mark.parametrize("kw, msg", [({"fov_deg": -5.0}, "fov_deg"), ({"fov_deg": float("nan")}, "fov_deg"),
                                     ({"radius_px": 0.0}, "radius_px"), ({"height": 0}, "image size"),
                                     ({"projection": "stereographic"}, "projection")])
def test_bad_cameras_are_rejected(kw, msg):
    with pytest.raises(ValueError, match=msg):
        FisheyeCamera(**kw)
