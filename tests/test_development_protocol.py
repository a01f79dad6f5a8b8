"""The development protocol (polargeo/eval_sequences.py): the cross-site conditions at places and worlds no test uses."""

from __future__ import annotations

import numpy as np
import pytest

from polargeo.eval_sequences import (DEVELOPMENT_SEED, DEVELOPMENT_SHIFT_DAYS, EVAL_SEED, RESERVED_PLACES,
                                     cross_site_specs, development_specs, mirror_place)
from polargeo.evaluate import plan_sequences
from physics.geodesy import geodesic_distance_km
from scenes import list_sites, load_site


def test_the_mirror_place_is_across_the_equator_and_half_way_round():
    assert mirror_place(40.1, -88.2) == pytest.approx((-40.1, 91.8))
    assert mirror_place(-31.2, 100.0) == pytest.approx((31.2, -80.0))
    assert mirror_place(0.0, 0.0) == pytest.approx((0.0, -180.0))     # wrapped to [-180, 180)


def test_development_days_are_the_cross_site_days_moved_and_redrawn():
    sites = list_sites()
    dev, test = development_specs(sites, 3), cross_site_specs(sites, 3)
    assert len(dev) == len(test) == 3 * len(sites)
    for d, t in zip(dev, test):
        assert d.protocol == "development" and d.site == f"dev_{t.site}"
        assert (d.lat, d.lon) == pytest.approx(mirror_place(t.lat, t.lon))
        assert np.datetime64(d.date) - np.datetime64(t.date) == np.timedelta64(DEVELOPMENT_SHIFT_DAYS, "D")
        assert d.arc_kind == t.arc_kind                      # the same share of partial arcs
        assert d.world.key() != t.world.key()                # a world of its own seed and clip ids
    # Far from every place a protocol reports: the six sites and the worlds protocol's places.
    places = [(load_site(s).lat, load_site(s).lon) for s in sites] + [(p[1], p[2]) for p in RESERVED_PLACES]
    nearest = min(float(geodesic_distance_km(d.lat, d.lon, lat, lon)) for d in dev for lat, lon in places)
    assert nearest > 1500.0


def test_the_plan_uses_the_development_seed_unless_told():
    assert DEVELOPMENT_SEED != EVAL_SEED
    plan = plan_sequences("development", ["kona"], 2)
    assert [s.world.key() for s in plan] == [s.world.key() for s in development_specs(["kona"], 2, DEVELOPMENT_SEED)]
    other = plan_sequences("development", ["kona"], 2, seed=EVAL_SEED)
    assert [s.world.key() for s in other] != [s.world.key() for s in plan]
