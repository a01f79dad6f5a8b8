"""Worlds as data: per-site priors, the water mapping, vectors, and bad prior files."""

import math

import numpy as np
import pytest

from formats import InputError
from scenes import attenuation_from_visibility, list_sites, load_water
from scenes.worlds import WORLD_FIELDS, World, clip_rng, list_priors, load_prior


def _draws(site, n=2000, seed=0):
    prior = load_prior(site)
    rng = np.random.default_rng(seed)
    return [prior.sample(rng) for _ in range(n)]


def test_every_site_has_a_prior_and_draws_are_seeded():
    assert list_priors() == list_sites()
    a = load_prior("kona").sample(clip_rng(7, "kona", 3))
    b = load_prior("kona").sample(clip_rng(7, "kona", 3))
    c = load_prior("kona").sample(clip_rng(7, "kona", 4))
    assert a == b and a != c


def test_keys_and_kona_swing_from_0_3_to_5_m():
    # The paper: Keys and Kona "fluctuate between roughly 0.3 m and 5 m with the tides".
    for site in ("kona", "florida_keys"):
        v = np.array([w.visibility_m for w in _draws(site)])
        assert v.min() >= 0.3 and v.max() <= 5.0
        assert v.min() < 0.35 and v.max() > 4.5          # the prior reaches both ends
        # log-uniform: the median is the geometric mean sqrt(0.3 * 5) = 1.22 m
        assert abs(np.median(v) - math.sqrt(0.3 * 5.0)) < 0.1


def test_tampa_bay_mean_visibility_near_0_9_m():
    # Log-uniform on [a, b] has mean (b − a)/ln(b/a) = 0.946 m for [0.5, 1.6]; the paper: mean ≈ 0.9 m.
    v = np.array([w.visibility_m for w in _draws("tampa_bay", 4000)])
    expected = (1.6 - 0.5) / math.log(1.6 / 0.5)
    assert abs(v.mean() - expected) < 4 * v.std() / math.sqrt(len(v))
    assert abs(expected - 0.9) < 0.05


def test_priors_centre_on_the_site_water():
    # Lake Ohrid (clear) is clearer than every coastal and turbid site, in every draw.
    ohrid = min(w.visibility_m for w in _draws("lake_ohrid", 500))
    for site in ("kona", "champaign", "tampa_bay", "rio_ceballos"):
        assert max(w.visibility_m for w in _draws(site, 500)) < ohrid


def test_water_follows_the_visibility_mapping():
    w = World(visibility_m=1.6, albedo=0.8, g=0.92, p_max=0.45)
    water = w.water()
    assert water.sigma_t_per_m == pytest.approx(4.8 / 1.6)          # Zaneveld & Pegau c = 4.8/V
    assert water.sigma_t_per_m == pytest.approx(attenuation_from_visibility(1.6))
    b = 0.8 * 3.0
    assert w.particle_fraction == pytest.approx(1.0 - 0.0019 / b)  # f = 1 − b_w/b, b_w = 0.0019 1/m
    # The shipped coastal type is one world of the same mapping.
    coastal = load_water("coastal")
    same = World(visibility_m=coastal.visibility_m, albedo=coastal.albedo, g=coastal.g, p_max=coastal.p_max)
    assert same.water().sigma_t_per_m == pytest.approx(coastal.sigma_t_per_m)
    assert same.water().particle_fraction == pytest.approx(coastal.particle_fraction)


def test_vector_round_trip_and_older_layouts():
    w = load_prior("champaign").sample(np.random.default_rng(1))
    v = w.to_vector()
    assert v.shape == (len(WORLD_FIELDS),) and World.from_vector(v) == w
    old = World.from_vector(v[:3], WORLD_FIELDS[:3])
    assert old.visibility_m == w.visibility_m and old.wind_speed_m_s == World().wind_speed_m_s


def test_invalid_worlds_and_prior_files(tmp_path):
    with pytest.raises(ValueError, match="overcast_fraction"):
        World(overcast_fraction=1.5)
    with pytest.raises(InputError, match="unknown site"):
        load_prior("atlantis")
    bad = tmp_path / "p.toml"
    bad.write_text('[default]\nvisibility_m = {dist = "uniform", lo = 2.0, hi = 1.0}\n')
    with pytest.raises(InputError) as e:
        load_prior("kona", bad)
    assert "inconsistent" in str(e.value) and "\n" not in str(e.value)
    bad.write_text('[default]\nvisibility_m = {dist = "fixed", value = 1.0}\nfog = {dist = "fixed", value = 1}\n')
    with pytest.raises(InputError, match="unknown world field"):
        load_prior("kona", bad)
    bad.write_text("[default\n")
    with pytest.raises(InputError, match="invalid TOML"):
        load_prior("kona", bad)


def test_world_defaults_are_a_world_with_the_new_effects_off():
    """What an older library's missing world fields are merged with: a valid world, occluders and cloud off."""
    from scenes.worlds import WORLD_FIELDS, World, world_defaults

    d = world_defaults()
    assert list(d) == list(WORLD_FIELDS)
    assert d["occluder_count"] == 0.0 and d["cloud_cover"] == 0.0
    assert World.from_vector(np.array([d[k] for k in WORLD_FIELDS])) == World()
