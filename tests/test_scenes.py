"""Water types and sites as data (scenes/): loading, derived optics, bad names."""

import math

import pytest

from scenes import attenuation_from_visibility, list_sites, list_waters, load_site, load_water


def test_the_three_water_types_exist():
    assert {"clear", "coastal", "turbid"} <= set(list_waters())


@pytest.mark.parametrize("name", ["clear", "coastal", "turbid"])
def test_attenuation_follows_the_visibility_law(name):
    # Zaneveld & Pegau (2003): black-target visibility y = 4.8 / c.
    w = load_water(name)
    assert w.sigma_t_per_m == pytest.approx(4.8 / w.visibility_m)
    assert 0.0 < w.albedo <= 1.0 and -1.0 < w.g < 1.0 and 0.0 <= w.p_max <= 1.0
    # particles' share of scattering: 1 − b_w / b
    assert w.particle_fraction == pytest.approx(1.0 - w.molecular_scattering_per_m / w.scattering_per_m)


def test_visibility_ranges_match_the_paper():
    # The paper's words per site: Lake Ohrid > 10 m; Río Ceballos near 2 m, Kona and the Keys
    # 0.3–5 m; Champaign and Tampa Bay 0.3–0.9 m. Every site's water must lie in its range.
    ranges = {"clear": (10.0, math.inf), "coastal": (1.5, 2.5), "turbid": (0.3, 0.9)}
    for site in list_sites():
        water = load_site(site).water
        lo, hi = ranges[water]
        assert lo <= load_water(water).visibility_m <= hi, (site, water)
    c = [load_water(n).sigma_t_per_m for n in ("clear", "coastal", "turbid")]
    assert c == sorted(c)


def test_unknown_water_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown water type 'muddy'.*clear, coastal, turbid"):
        load_water("muddy")


def test_water_from_a_toml_path(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text('name = "lab"\nvisibility_m = 4.8\nalbedo = 0.5\ng = 0.0\np_max = 1.0\n')
    w = load_water(str(p))
    assert w.name == "lab" and w.sigma_t_per_m == pytest.approx(1.0)
    p.write_text('name = "lab"\nvisibility_m = 4.8\nalbedo = 1.5\ng = 0.0\np_max = 1.0\n')
    with pytest.raises(ValueError, match="albedo must be in"):
        load_water(str(p))


def test_bad_visibility():
    with pytest.raises(ValueError, match="visibility_m"):
        attenuation_from_visibility(0.0)
    assert math.isclose(attenuation_from_visibility(2.4), 2.0)


def test_the_six_sites_of_the_paper():
    names = set(list_sites())
    assert names == {"rio_ceballos", "champaign", "tampa_bay", "lake_ohrid", "kona", "florida_keys"}
    waters = set(list_waters())
    for n in names:
        s = load_site(n)
        assert -90 <= s.lat <= 90 and -180 <= s.lon <= 180
        assert s.water in waters
        assert all(1 <= m <= 12 for m in s.months)
        assert int(s.day[5:7]) in s.months  # the representative day lies in a capture month
        assert "lat" in s.assumed  # coordinates are not in the paper: marked as assumed


def test_site_months_from_the_paper():
    # Paper, "Simulation": Ohrid (July), Champaign (Sept–Nov), Keys (Dec–Jan), Tampa (May–June).
    assert load_site("lake_ohrid").months == (7,)
    assert load_site("champaign").months == (9, 10, 11)
    assert load_site("florida_keys").months == (12, 1)
    assert load_site("tampa_bay").months == (5, 6)
    assert load_site("Lake-Ohrid").name == "lake_ohrid"  # forgiving spelling
    # Southern hemisphere site
    assert load_site("rio_ceballos").lat < 0


def test_unknown_site_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown site 'atlantis'.*lake_ohrid"):
        load_site("atlantis")
