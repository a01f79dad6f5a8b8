"""The spectral option: shipped spectra, QE-weighted frames and Beer–Lambert through pure water."""

import math

import numpy as np
import pytest

from physics.fisheye import FisheyeCamera, pixel_polar
from render import RenderRequest, render_stokes
from render.spectral import GRID, pure_water_absorption, sensor_qe, sensor_weight, sun_and_sky, water_spectra


def test_tables_are_colour_distributions_with_the_published_values():
    aw = pure_water_absorption()
    assert type(aw).__name__ == "SpectralDistribution"
    assert aw[550] == pytest.approx(0.0565)             # Pope & Fry (1997)
    assert aw[750] == pytest.approx(2.47)               # Smith & Baker (1981)
    assert 410 <= GRID[np.argmin(aw.values)] <= 430     # the minimum near 418 nm
    qe = sensor_qe()
    assert qe.values.max() == pytest.approx(1.0) and 480 <= GRID[np.argmax(qe.values)] <= 530


def test_the_low_sun_is_redder_and_the_sky_bluer_than_the_sun():
    hi_sun, hi_sky = sun_and_sky(60.0, 0.1)
    lo_sun, _ = sun_and_sky(5.0, 0.1)
    i450, i650 = int(np.argmin(abs(GRID - 450))), int(np.argmin(abs(GRID - 650)))
    assert lo_sun[i450] / lo_sun[i650] < 0.8 * hi_sun[i450] / hi_sun[i650]
    assert hi_sky[i450] / hi_sky[i650] > 2.0 * hi_sun[i450] / hi_sun[i650]
    w = sensor_weight()
    assert (hi_sun * w).sum() / w.sum() == pytest.approx(1.0)          # QE-weighted E_sun = 1
    assert (hi_sky * w).sum() / w.sum() == pytest.approx(0.1)          # and πL = sky_ratio


def test_water_spectra_keep_the_water_type_at_550_nm():
    from scenes import load_water

    for name in ("clear", "coastal", "turbid"):
        water = load_water(name)
        c, albedo = water_spectra(water)
        i = int(np.argmin(abs(GRID - 550)))
        assert c[i] == pytest.approx(water.sigma_t_per_m) and albedo[i] == pytest.approx(water.albedo)
        a = c * (1.0 - albedo)
        assert a[0] > a[i]                   # blue: dissolved matter absorbs
        assert a[-1] > a[i] + 1.0            # near infrared: water itself absorbs (a_w(800) ≈ 2.07 /m)
        assert c[0] * albedo[0] > c[i] * albedo[i]   # scattering rises toward the blue


def _pixel_mean(values_fn, size, sub=8):
    """Mean of values_fn(zenith [°]) over each pixel's footprint (sub × sub rays per pixel)."""
    zen, _, _ = (np.asarray(a) for a in pixel_polar(FisheyeCamera.square(size * sub, 185.0)))
    v = values_fn(np.minimum(zen, 89.0))
    return v.reshape(size, sub, size, sub, *v.shape[2:]).mean(axis=(1, 3))


def test_pure_absorbing_water_transmits_the_qe_weighted_beer_lambert_share(tmp_path):
    # A water that only absorbs, as pure water does (c(550) = a_w(550), no scattering): the sky seen
    # through the window at depth D is T_F · L(λ) · exp(−a_w(λ)·D/cos θ), so the ratio of two depths
    # is the QE-weighted mean of exp(−a_w·D2/cos θ) over that of exp(−a_w·D1/cos θ), weighted by the
    # sky spectrum (the Fresnel factor is the same at both depths, so the ratio is taken per pixel),
    # the transmission averaged over each pixel's footprint. Monte Carlo: 16 spp × ~150 pixels with the same seed at both depths; the
    # ratio repeats to ~0.2 % between seeds, so 1.5 % is a safe tolerance, while a monochromatic
    # (550 nm) Beer–Lambert differs by ~9 %.
    aw = pure_water_absorption().values
    aw550 = float(np.interp(550.0, GRID, aw))
    (tmp_path / "pure.toml").write_text(f'name = "pure"\nvisibility_m = {4.8 / aw550!r}\nalbedo = 0.0\n'
                                        'g = 0.9\np_max = 0.5\n')
    size, d1, d2 = 32, 0.5, 6.0
    base = dict(sun_elevation_deg=60.0, sun_azimuth_deg=0.0, water=str(tmp_path / "pure.toml"), size=size,
                spp=16, max_depth=2, sky="uniform", seed=4, spectral=True)
    s1 = render_stokes(RenderRequest(depth_m=d1, **base))
    s2 = render_stokes(RenderRequest(depth_m=d2, **base))
    assert s1.shape == (size, size, 4)
    zen, _, inside = (np.asarray(a) for a in pixel_polar(FisheyeCamera.square(size, 185.0)))
    sel = inside & (zen < 40.0)
    rendered = np.mean(s2[sel, 0] / s1[sel, 0])      # per pixel: the Fresnel factor cancels

    fine = np.arange(400.0, 800.01, 1.0)
    w = np.interp(fine, GRID, sensor_weight()) * np.interp(fine, GRID, sun_and_sky(60.0, 1.0)[1])
    a = np.interp(fine, GRID, aw)

    def transmitted(depth):
        return lambda z: (np.exp(-a * depth / np.cos(np.radians(z))[..., None]) * w).sum(-1) / w.sum()

    t1, t2 = _pixel_mean(transmitted(d1), size), _pixel_mean(transmitted(d2), size)
    predicted = np.mean(t2[sel] / t1[sel])
    mono = _pixel_mean(lambda z: np.exp(-aw550 * (d2 - d1) / np.cos(np.radians(z))), size)[sel].mean()
    assert rendered == pytest.approx(predicted, rel=0.015)
    assert abs(mono - predicted) > 0.05 * predicted          # the check can tell spectral from mono


def test_spectral_frames_leave_later_mono_frames_unchanged():
    small = dict(sun_elevation_deg=45.0, sun_azimuth_deg=30.0, water="coastal", size=16, spp=4, max_depth=2,
                 sky="rayleigh", seed=1)
    before = render_stokes(RenderRequest(**small))
    spectral = render_stokes(RenderRequest(**small, spectral=True))
    after = render_stokes(RenderRequest(**small))
    np.testing.assert_array_equal(before, after)
    assert np.isfinite(spectral).all() and spectral[..., 0].max() > 0
    # the same scene: the patterns agree to a few degrees where the sky is polarized
    from physics.stokes import aop_deg, dolp

    m = np.asarray(dolp(before)) > 0.2
    diff = (np.asarray(aop_deg(spectral)) - np.asarray(aop_deg(before)) + 90.0) % 180.0 - 90.0
    assert m.sum() > 20 and np.sqrt(np.mean(diff[m] ** 2)) < 15.0
    assert not math.isclose(float(spectral[..., 0].sum()), float(before[..., 0].sum()), rel_tol=1e-3)


def test_cli_spectral_frame_is_a_monochrome_stokes_frame(tmp_path):
    from formats import read_frame
    from polargeo.cli import main

    out = tmp_path / "spectral.exr"
    with pytest.raises(SystemExit) as ex:
        main(["render", "--elevation", "35", "--water", "coastal", "--size", "16", "--spp", "4",
              "--max-depth", "2", "--spectral", "--occluders", "2", "--cloud-cover", "0.4",
              "--out", str(out), "--json"])
    assert ex.value.code == 0
    fr = read_frame(out)
    assert fr.stokes.shape == (16, 16, 4) and np.isfinite(fr.stokes).all()
    assert "spectral_polarized (QE-weighted)" in fr.attrs["renderer"] and fr.attrs["spectral"]
    assert fr.attrs["occluder_count"] == 2 and fr.attrs["cloud_cover"] == pytest.approx(0.4)


def test_library_world_frames_render_spectrally_and_keep_older_build_keys():
    import dataclasses

    from render.library_build import BuildConfig, ClipSpec, render_world_frame
    from scenes.worlds import World

    spec = ClipSpec("kona", 1, "2025-06-01", (1.0e9,), 10.0, World())
    key = spec.key(BuildConfig())
    assert '"spectral"' not in key and spec.key(BuildConfig(spectral=True)) != key
    cfg = dataclasses.replace(BuildConfig(size=16, spp=2, max_depth=2, sensor=False), spectral=True)
    aop3, attrs = render_world_frame(World(), cfg, 3, heading_deg=0.0, sun_elevation_deg=40.0, sun_azimuth_deg=90.0)
    assert aop3.shape == (3, 16, 16) and np.isfinite(aop3).all()
    assert "spectral" in attrs["renderer"]
