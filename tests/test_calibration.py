"""Fisheye calibration files and the image circle found in S0 (camera.calibration, camera.circle)."""

import numpy as np
import pytest

from camera import FisheyeCalibration, estimate_circle, read_calibration, write_calibration


def disc_image(h, w, cx, cy, r, rng, bright=1000.0, dark=20.0, noise=2.0, ss=4, outer=None):
    """A lit disc (exact area coverage of each pixel, supersampled ss×ss) on a dark, noisy border.

    ``outer`` (fraction of ``r``, brightness) adds the dim ring beyond Snell's window.
    """
    yy, xx = np.mgrid[0:h * ss, 0:w * ss]
    x, y = (xx + 0.5) / ss - 0.5, (yy + 0.5) / ss - 0.5
    cov = (np.hypot(x - cx, y - cy) <= r).reshape(h, ss, w, ss).mean(axis=(1, 3))
    rad = np.hypot(np.arange(w)[None] - cx, np.arange(h)[:, None] - cy) / r
    level = np.full((h, w), bright) * (1 - 0.3 * rad ** 2)
    if outer is not None:
        level = np.where(rad < outer[0], level, outer[1] * bright)
    return cov * level + dark + rng.normal(0.0, noise, (h, w))


def test_toml_round_trip(tmp_path):
    cal = FisheyeCalibration(cx=1224.25, cy=1022.75, radius_px=826.5, fov_deg=185.0, width=2448, height=2048,
                             dark=64.0, gain=(1.0, 1.01, 0.99, 1.02))
    path = write_calibration(tmp_path / "cal.toml", cal, comment="measured in air")
    assert read_calibration(path) == cal
    (tmp_path / "d.toml").write_text('[fisheye]\ncx = 10\ncy = 11\nradius_px = 9.5\n[sensor]\ndark = "dark.tiff"\n')
    got = read_calibration(tmp_path / "d.toml")
    assert (got.cx, got.cy, got.radius_px, got.fov_deg) == (10, 11, 9.5, 185.0)
    assert got.dark == str(tmp_path / "dark.tiff")  # relative to the calibration file


@pytest.mark.parametrize("text, message", [
    ("[fisheye]\ncx = 1\ncy = 2\n", r"\[fisheye\] needs \['radius_px'\]"),
    ("[fisheye]\ncx = 1\ncy = 2\nradius_px = 3\nfocal = 4\n", r"unknown \[fisheye\] key\(s\) \['focal'\]"),
    ("[fisheye]\ncx = 1\ncy = 2\nradius_px = -3\n", "radius_px must be > 0"),
    ("[fisheye]\ncx = 1\ncy = 2\nradius_px = 3\nprojection = 'stereographic'\n", "unknown projection"),
    ("[fisheye\ncx = 1\n", "invalid TOML"),
    ("[lens]\ncx = 1\n", "unknown table"),
    ("[fisheye]\ncx = 1\ncy = 2\nradius_px = 3\n[sensor]\ngain = [1, 2]\n", "gain must be 4 positive numbers"),
])
def test_bad_calibration_files_name_the_file(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ValueError, match=message) as e:
        read_calibration(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_missing_calibration_file():
    with pytest.raises(OSError, match="nope.toml: calibration file not found"):
        read_calibration("nope.toml")


@pytest.mark.parametrize("cx, cy, r", [(611.3, 510.7, 412.4), (600.0, 520.5, 300.2), (640.8, 512.3, 540.0)])
def test_circle_estimate_is_subpixel(cx, cy, r):
    # 1224x1024 is the IMX250MZR's super-pixel grid; r = 540 clips the circle at top and bottom.
    rng = np.random.default_rng(0)
    img = disc_image(1024, 1224, cx, cy, r, rng, ss=2)
    est = estimate_circle(img, name="f.png")
    assert est.cx == pytest.approx(cx, abs=0.1)
    assert est.cy == pytest.approx(cy, abs=0.1)
    assert est.radius_px == pytest.approx(r, abs=0.1)
    assert est.rms_px < 0.5


def test_circle_estimate_ignores_what_lies_inside():
    # A dark object inside the circle and the dim ring beyond Snell's window (5 % of the
    # window's brightness, radius 0.53 of the lens circle for 185°) do not move the lens circle.
    rng = np.random.default_rng(1)
    img = disc_image(512, 612, 300.4, 260.2, 200.0, rng, outer=(0.53, 0.05))
    img[200:260, 280:330] = 20.0
    est = estimate_circle(img)
    assert (est.cx, est.cy, est.radius_px) == pytest.approx((300.4, 260.2, 200.0), abs=0.15)


def test_circle_from_a_nearby_guess():
    rng = np.random.default_rng(2)
    img = disc_image(512, 612, 300.4, 260.2, 200.0, rng)
    est = estimate_circle(img, guess=(303.0, 258.0, 197.0))
    assert (est.cx, est.cy, est.radius_px) == pytest.approx((300.4, 260.2, 200.0), abs=0.1)


@pytest.mark.parametrize("kind", ["dark", "uniform", "bright_corners", "noise_with_guess"])
def test_no_visible_circle_fails_clearly(kind):
    rng = np.random.default_rng(3)
    img = {"dark": np.zeros((300, 360)),
           "uniform": 500.0 + rng.normal(0, 3, (300, 360)),
           "bright_corners": 900.0 - disc_image(300, 360, 180, 150, 120, rng, bright=500.0),
           "noise_with_guess": 20.0 + rng.normal(0, 3, (300, 360))}[kind]
    with pytest.raises(ValueError, match=r"frame_007.tiff: no visible fisheye image circle .*give a calibration file"):
        estimate_circle(img, name="frame_007.tiff", guess=(180, 150, 120) if kind == "noise_with_guess" else None)
