"""polargeo evaluate end to end, in miniature: real Mitsuba renders, the real estimators, a tiny learned model.

Two sites, three days each (the third a partial arc), 16×16 px, 8 frames,
8 spp: rendering and the analytic jit take most of the time. The tiny
Polar Transformer is untrained (its numbers mean nothing); what is tested is
the plumbing: held-out sites, rows, aggregates recomputed from the rows, the
cache, the figures, and one-line errors for bad input.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from formats import InputError, read_frame, write_frame
from learned.checkpoint import save_checkpoint
from learned.model import PolarTransformer, PolarTransformerConfig
from polargeo import cli
from polargeo.eval_sequences import RenderConfig, cross_site_specs
from polargeo.estimators import run_estimator
from polargeo.evaluate import checkpoint_excluded_sites, evaluate
from polargeo.results import aggregate, read_report

SITES = ["lake_ohrid", "rio_ceballos"]
CONFIG = RenderConfig(size=16, spp=8, frames=8)
ESTIMATORS = ["analytic", "learned", "learned_curve"]
TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    """A tiny checkpoint whose (recorded) training excluded lake_ohrid only."""
    torch.manual_seed(0)
    model = PolarTransformer(PolarTransformerConfig(**TINY)).eval()
    return save_checkpoint(tmp_path_factory.mktemp("ck") / "tiny", model,
                           provenance={"data": {"source": "synth", "exclude_sites": ["lake_ohrid"]}})


@pytest.fixture(scope="module")
def run(tmp_path_factory, ckpt):
    root = tmp_path_factory.mktemp("eval")
    kw = dict(sites=SITES, days=3, config=CONFIG, estimators=ESTIMATORS, checkpoint=ckpt, cache=root / "cache",
              out=root / "results" / "cross-site", command="polargeo evaluate --protocol cross-site (test)")
    path = evaluate("cross-site", **kw)
    return path, kw


def test_report_aggregates_match_its_rows(run):
    path, _ = run
    rep = read_report(path)                      # raises if the stored aggregates differ from the rows'
    rows = rep["rows"]
    assert rep["aggregates"] == aggregate(rows)
    # Independently: the analytic median per site from the rows themselves.
    for site in SITES:
        err = [r["error_km"] for r in rows if r["site"] == site and r["estimator"] == "analytic"
               and r["error_km"] is not None]
        s = rep["aggregates"]["by_site"][site]["analytic"]
        assert s["n"] == 3
        assert s["median_km"] == (None if not err else pytest.approx(float(np.median(err)), abs=1e-3))
    assert rep["aggregates"]["partial_arc"]["analytic"]["n"] == 2          # the third day of each site
    assert rep["git"]["commit"] is None or len(rep["git"]["commit"]) == 40
    assert rep["versions"]["mitsuba"] and rep["seeds"]["eval_seed"] == CONFIG.seed


def test_learned_rows_only_where_the_checkpoint_excludes_the_site(run, ckpt):
    path, _ = run
    rep = read_report(path)
    assert checkpoint_excluded_sites(ckpt) == {"lake_ohrid"}
    learned = [r for r in rep["rows"] if r["estimator"] in ("learned", "learned_curve")]
    assert learned and {r["site"] for r in learned} == {"lake_ohrid"}
    assert all(r["status"] == "ok" and r["lat_est"] is not None for r in learned if r["estimator"] == "learned")
    notes = {(x["estimator"], x["site"]): x["reason"] for x in rep["not_run"]}
    assert notes[("learned", "rio_ceballos")] == "no checkpoint excluding rio_ceballos"
    # 3 days x 2 sites x analytic + 3 days x 1 site x 2 learned estimators.
    assert len(rep["rows"]) == 6 + 6


def test_report_folder_has_figures_and_markdown(run):
    path, _ = run
    folder = path.parent
    for name in ("map_lake_ohrid.png", "map_rio_ceballos.png", "errors.png", "report.md"):
        assert (folder / name).stat().st_size > 1000, name
    md = (folder / "report.md").read_text()
    assert "polargeo evaluate --protocol cross-site (test)" in md and "![map_lake_ohrid](map_lake_ohrid.png)" in md


def test_rerun_resumes_from_the_cache(run):
    path, kw = run
    before = json.loads(path.read_text())["rows"]
    frames = sorted((kw["cache"]).rglob("*.exr"))
    stamps = [f.stat().st_mtime_ns for f in frames]
    evaluate("cross-site", **kw)
    after = json.loads(path.read_text())["rows"]
    assert [f.stat().st_mtime_ns for f in frames] == stamps              # nothing re-rendered
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(after) == strip(before)


def test_estimators_never_read_the_truth(run, ckpt, tmp_path):
    """Plant a wrong truth block and wrong truth header attributes: no estimate may change."""
    _, kw = run
    spec = cross_site_specs(["lake_ohrid"], 3)[0]
    src = spec.folder(kw["cache"], CONFIG)
    dst = tmp_path / "seq"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("estimate_*.json"))
    meta = json.loads((dst / "sequence.json").read_text())
    meta["truth"] = {"lat": -70.0, "lon": 100.0, "water": "turbid", "world": {}}
    (dst / "sequence.json").write_text(json.dumps(meta))
    for f in sorted(dst.glob("frames/*.exr")):
        fr = read_frame(f)
        attrs = {**fr.attrs, "sun_elevation_deg": 5.0, "sun_azimuth_deg": 1.0, "heading_deg": 77.0,
                 "lat": -70.0, "lon": 100.0, "water": "turbid"}
        write_frame(f, fr.stokes, attrs, mask=fr.mask)
    for name in ("analytic", "learned"):
        a, b = run_estimator(name, src, ckpt), run_estimator(name, dst, ckpt)
        assert a.status == b.status
        if a.status == "ok":
            assert (a.lat, a.lon) == pytest.approx((b.lat, b.lon), abs=1e-9)


def _cli(argv, capsys):
    with pytest.raises(SystemExit) as ex:
        cli.main(argv)
    return ex.value.code, capsys.readouterr().err.strip()


@pytest.mark.parametrize("argv, message", [
    (["--protocol", "cross-site", "--sites", "atlantis"], "--sites: unknown site"),
    (["--protocol", "everywhere"], "--protocol: unknown protocol 'everywhere'"),
    (["--protocol", "worlds", "--sites", "kona"], "--sites: the worlds protocol runs at its reserved places"),
    (["--protocol", "worlds", "--variants", "underwater_volcano"], "--variants: unknown world variant"),
    (["--protocol", "cross-site", "--sites", "kona", "--estimators", "learned", "--checkpoint",
      "/nonexistent-polargeo/ck.safetensors"], "--checkpoint: /nonexistent-polargeo/ck.safetensors does not exist"),
    (["--protocol", "cross-site", "--sites", "kona", "--estimators", "oracle"], "--estimators: unknown estimator"),
])
def test_bad_input_is_one_line_exit_2(argv, message, capsys, tmp_path):
    code, err = _cli(["evaluate", *argv, "--cache", str(tmp_path / "c"), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"polargeo: error: {message}"), err
    assert not (tmp_path / "c").exists()                                   # nothing rendered


def test_missing_library_for_training_is_one_line(ckpt, capsys, tmp_path):
    code, err = _cli(["evaluate", "--protocol", "cross-site", "--sites", "kona", "--estimators", "learned",
                      "--checkpoint", str(ckpt), "--train-missing", "--cache", str(tmp_path / "c")], capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith("polargeo: error: --library: training a model without a test site needs the site libraries")
    code, err = _cli(["evaluate", "--protocol", "cross-site", "--sites", "kona", "--estimators", "learned",
                      "--checkpoint", str(ckpt), "--train-missing", "--library", str(tmp_path / "none.h5"),
                      "--cache", str(tmp_path / "c")], capsys)
    assert code == 2 and err.startswith(f"polargeo: error: --library: {tmp_path / 'none.h5'} does not exist")


def test_a_protocol_with_no_renderable_sequence_is_an_error(monkeypatch, tmp_path):
    import polargeo.evaluate as ev

    monkeypatch.setattr(ev, "unrendered_fields", lambda spec: ["sky_dolp_max"])
    with pytest.raises(InputError, match="worlds: no test sequence can be rendered"):
        ev.evaluate("worlds", variants=["sky_dolp_0.5"], config=CONFIG, cache=tmp_path / "c", out=tmp_path / "r")
    assert not (tmp_path / "c").exists()


def test_a_bug_in_one_estimator_is_recorded_not_fatal(run, monkeypatch, tmp_path):
    import polargeo.evaluate as ev

    _, kw = run
    monkeypatch.setattr(ev, "_code_digest", lambda: "other code")        # cached estimates do not apply

    def boom(name, folder, checkpoint=None):
        raise RuntimeError("boom")

    monkeypatch.setattr(ev, "run_estimator", boom)
    path = ev.evaluate("cross-site", **{**kw, "estimators": ["analytic"], "out": tmp_path / "r"})
    rep = read_report(path)
    assert {r["status"] for r in rep["rows"]} == {"internal error (RuntimeError: boom)"}
    assert rep["aggregates"]["overall"]["analytic"]["n_failed"] == 6
    # Not cached: the stored estimates are still those of the real code.
    for f in kw["cache"].rglob("estimate_analytic.json"):
        assert "other code" not in f.read_text()


@pytest.fixture(scope="module")
def ohrid_library(tmp_path_factory):
    """lake_ohrid frames on 10 July (before its same-site split, 28 July) and on 30 July (after), 16×16 analytic."""
    from formats.library import LibraryChunk, write_library
    from physics.fisheye import FisheyeCamera
    from physics.single_scattering import single_scattering_stokes
    from scenes.worlds import WORLD_FIELDS, World
    from synth import aop3_from_stokes

    rng = np.random.default_rng(1)
    el = np.tile(np.arange(1.0, 75.0, 1.0), 2)
    day = np.repeat([np.datetime64("2025-07-10T10:00"), np.datetime64("2025-07-30T10:00")], el.size // 2)
    az, hd = rng.uniform(0, 360, el.size), rng.uniform(0, 360, el.size)
    S = np.asarray(single_scattering_stokes(el, az - hd, FisheyeCamera.square(16), particle_fraction=0.99,
                                            particle_g=0.92, particle_p_max=0.5))
    n = el.size
    meta = {"site_index": np.zeros(n), "utc_s": day.astype("datetime64[s]").astype(float), "lat": np.full(n, 41.1),
            "lon": np.full(n, 20.8), "sun_elevation_deg": el, "sun_azimuth_deg": az, "heading_deg": hd,
            "world_id": np.zeros(n), "clip_id": np.repeat([0, 1], n // 2)}
    chunk = LibraryChunk(frames=aop3_from_stokes(S), meta=meta, sites=["lake_ohrid"],
                         worlds=World().to_vector()[None], world_fields=list(WORLD_FIELDS))
    return write_library(tmp_path_factory.mktemp("lib") / "ohrid.h5", chunk)


def test_same_site_a_fine_tunes_on_the_sites_first_85_percent_only(ckpt, ohrid_library, tmp_path):
    from formats.library import Library
    from learned.checkpoint import read_meta
    from polargeo.evaluate import same_site_split_date

    assert same_site_split_date("lake_ohrid") == "2025-07-28"
    path = evaluate("same-site", sites=["lake_ohrid"], days=1, config=CONFIG, estimators=["learned", "learned_curve"],
                    checkpoint=ckpt, cache=tmp_path / "cache", out=tmp_path / "r", train_missing=True,
                    libraries=[ohrid_library], train_steps=2, figures=False)
    rep = read_report(path)
    by = {r["estimator"]: r for r in rep["rows"]}
    assert set(by) == {"learned", "learned_curve", "learned_a", "learned_curve_a"}
    assert all(r["status"] == "ok" for r in rep["rows"])
    assert any(f.startswith("(c) lake_ohrid excluded") for f in by["learned"]["flags"])
    assert any(f.startswith("(a) fine-tuned on lake_ohrid's library days before 2025-07-28")
               for f in by["learned_a"]["flags"])
    assert (by["learned_a"]["lat_est"], by["learned_a"]["lon_est"]) != (by["learned"]["lat_est"], by["learned"]["lon_est"])
    (final,) = (tmp_path / "cache" / "checkpoints").glob("same_site_lake_ohrid_85_*/final.safetensors")
    meta = read_meta(final)
    assert meta["provenance"]["init"] == str(ckpt) and "sigma_calibration" in meta
    assert "lake_ohrid" not in checkpoint_excluded_sites(final)       # (a) saw the site
    (subset,) = meta["provenance"]["data"]["libraries"]
    days = np.unique(Library(subset).meta["utc_s"] // 86400).astype("int64").astype("datetime64[D]")
    assert [str(d) for d in days] == ["2025-07-10"]                  # nothing from the test part
    # A cached model trained with other settings is refused, not served (it was, whatever the steps).
    from polargeo.evaluate_training import train_same_site

    with pytest.raises(InputError, match="steps 2 there vs 3 asked"):
        train_same_site("lake_ohrid", [ohrid_library], tmp_path / "cache", ckpt, steps=3)
    assert train_same_site("lake_ohrid", [ohrid_library], tmp_path / "cache", ckpt, steps=2) == final
