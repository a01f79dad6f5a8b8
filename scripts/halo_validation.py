"""How much of multiple scattering the sun's halo explains: sun-only Mitsuba renders against the model.

Renders the sun alone (no sky) at 32 px, 1024 spp, in the coastal and turbid
waters at 1 m and 3 m and three sun elevations, twice: volpath depth 64
(every order, the multiply scattered part low-passed as in
:mod:`render.render_frame`) and depth 2 (single scattering). Against each
full render, with the true sun and the water's particle fraction, it fits
per frame (least squares on the unit AoP vector, weighted by √DoLP):

* ``sun``: the single-scattering sun term alone;
* ``sun+sky0``: plus the unpolarized window-sky component (the model's
  stand-in for diffuse light before the halo) at a fitted weight;
* ``sun+sky0+halo``: plus the halo of :mod:`physics.sun_halo` at a fitted τ
  (the robust model's terms for a sunlit frame, less the direct sky);
* ``free orders``: the halo's orders at free weights instead of τᵏ/k! (does
  the Poisson tie lose anything?).

and reports the DoLP-weighted AoP RMS [°] of each, the fitted τ, and how far
the single-scattering render is from the sun term (the render's own floor).
A diagnostic of the model for the developers: nothing here is used by an
estimator, and the renders are not protocol sequences.

Usage::

    python scripts/halo_validation.py [--out results/diagnostics/halo_validation.json]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = [(w, d, e) for w in ("coastal", "turbid") for d in (1.0, 3.0) for e in (10.0, 30.0, 55.0)]
RENDER = dict(size=32, spp=1024, sky="none", sky_ratio=0.0, seed=1)


def _unit(S):
    n = np.hypot(S[..., 1], S[..., 2]) + 1e-30
    return S[..., 1] / n, S[..., 2] / n


def _aop_rms(S, R, dolp, m) -> float:
    """DoLP-weighted RMS of the AoP difference between Stokes images S and R [°]."""
    c, s = _unit(S)
    co, so = _unit(R)
    d = 0.5 * np.arctan2(c * so - s * co, c * co + s * so)
    return float(np.degrees(np.sqrt(np.sum((dolp * d**2)[m]) / np.sum(dolp[m]))))


def fit_case(full, single, e: float, f: float) -> dict:
    """The fits of the module docstring for one sun-only frame pair."""
    import jax.numpy as jnp
    from scipy.optimize import least_squares

    from physics.fisheye import FisheyeCamera, pixel_polar
    from physics.single_scattering import single_scattering_stokes
    from physics.skylight import skylight_table, table_stokes
    from physics.sun_halo import halo_orders, halo_stokes, halo_table

    cam = FisheyeCamera.square(full.shape[0], 185.0)
    m = np.asarray(pixel_polar(cam)[2]).astype(bool)
    ss = np.asarray(single_scattering_stokes(e, 0.0, cam, particle_fraction=f, particle_g=0.924,
                                             particle_p_max=0.5))[..., :3]
    h = np.asarray(table_stokes(jnp.asarray(halo_table().values), e, 0.0, cam))
    sky0 = np.asarray(table_stokes(jnp.asarray(skylight_table().values), e, 0.0, cam))[..., 2, :]
    orders = halo_orders(h, f)
    dolp = np.hypot(full[..., 1], full[..., 2]) / np.maximum(full[..., 0], 1e-12)
    w = np.sqrt(np.clip(dolp, 0.0, 1.0))[m]
    co, so = _unit(full)

    def model(p, kind):
        S = ss + (np.exp(p[0]) * sky0 if kind != "sun" else 0.0)
        if kind == "sun+sky0+halo":
            S = S + halo_stokes(h, np.exp(p[1]), f)
        if kind == "free orders":
            S = S + sum(np.exp(p[1 + k]) * o for k, o in enumerate(orders))
        return S

    def res(p, kind):
        c, s = _unit(model(p, kind))
        return np.concatenate([(c - co)[m] * w, (s - so)[m] * w])

    out = {"single_render_vs_sun_deg": round(_aop_rms(single, ss, dolp, m), 2)}
    for kind, p0 in (("sun", []), ("sun+sky0", [-2.0]), ("sun+sky0+halo", [-2.0, -1.0]),
                     ("free orders", [-2.0] + [-1.0] * len(orders))):
        p = least_squares(res, p0, args=(kind,)).x if p0 else np.zeros(0)
        out[kind] = round(_aop_rms(model(p, kind), full, dolp, m), 2)
        if kind == "sun+sky0+halo":
            out["tau"] = round(float(np.exp(p[1])), 2)
    polarized = lambda S: float(np.linalg.norm(S[m][:, 1:3]))  # noqa: E731
    out["ms_over_single_polarized"] = round(polarized(full - single) / max(polarized(single), 1e-30), 2)
    return out


def main(argv: list[str]) -> int:
    from rich.progress import track

    from formats import write_json
    from polargeo.results import git_commit, shown_path
    from render.render_frame import render_frame
    from scenes import load_water

    out = Path(next((a.split("=", 1)[1] for a in argv if a.startswith("--out=")),
                    ROOT / "results" / "diagnostics" / "halo_validation.json"))
    rows = []
    for water, depth, e in track(CASES, description="sun-only renders"):
        full, _ = render_frame(e, 0.0, water=water, max_depth=64, depth_m=depth, **RENDER)
        single, _ = render_frame(e, 0.0, water=water, max_depth=2, depth_m=depth, **RENDER)
        f = load_water(water).particle_fraction
        rows.append({"water": water, "depth_m": depth, "sun_elevation_deg": e}
                    | fit_case(full.astype(np.float64), single.astype(np.float64), e, f))
        print(rows[-1], flush=True)
    rep = {"command": "python scripts/halo_validation.py " + " ".join(argv), "git_commit": git_commit(ROOT),
           "render": RENDER | {"full_max_depth": 64, "single_max_depth": 2}, "rows": rows}
    write_json(out, rep)
    print(f"wrote {shown_path(out)}")
    return 0


if __name__ == "__main__":
    sys.path[0] = str(ROOT)
    sys.exit(main(sys.argv[1:]))
