"""scripts/elevation_bias.py: its configuration syntax and the binned medians it reports."""

from __future__ import annotations

import numpy as np
import pytest
from load_script import load_script


def test_a_configuration_is_a_label_and_pinned_bounds():
    parse = load_script("scripts/elevation_bias.py").parse_config
    assert parse("main") == ("main", {})
    assert parse("no_diffuse:diffuse_1=-1e-7,0;sun_halo=0,1e-6") == (
        "no_diffuse", {"diffuse_1": (-1e-7, 0.0), "sun_halo": (0.0, 1e-6)})
    for bad in ("x:diffuse_1=0", "x:diffuse_1=1,0", ":sun_halo=0,1", "x:sun_halo"):
        with pytest.raises(SystemExit, match="error:"):
            parse(bad)


def test_binned_medians_show_a_bias_and_leave_unused_frames_out():
    binned = load_script("scripts/elevation_bias.py").binned_medians
    true = np.array([2.0, 10.0, 12.0, 14.0, 30.0, 50.0, 70.0, 80.0])
    err = np.array([4.0, -1.0, -1.2, np.nan, -0.5, 0.1, 0.0, 0.2])     # NaN: a frame the fit did not use
    out = binned(true, err, bins=(0.0, 5.0, 15.0, 40.0, 90.0))
    assert [b["bin_deg"] for b in out] == [[0.0, 5.0], [5.0, 15.0], [15.0, 40.0], [40.0, 90.0]]
    assert [b["n"] for b in out] == [1, 2, 1, 3]
    assert out[1]["median_deg"] == pytest.approx(-1.1)
    assert out[1]["mad_deg"] == pytest.approx(0.1)
    assert out[3]["median_deg"] == pytest.approx(0.1)
    # An empty bin is left out, not reported as NaN.
    assert len(binned(true[:2], err[:2], bins=(0.0, 5.0, 15.0, 40.0))) == 2
