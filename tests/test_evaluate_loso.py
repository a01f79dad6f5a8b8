"""Several checkpoints in one evaluation: cross-site serves each site with a checkpoint that excluded it.

Tiny untrained Polar Transformers with different seeds stand in for the
leave-one-site-out checkpoints (their numbers mean nothing; what is tested
is which one runs where, and that the report says so). Real renders at
16×16 px, 8 frames, 8 spp, one day per site.
"""

from __future__ import annotations

import hashlib

import pytest
import torch

from learned.checkpoint import save_checkpoint
from learned.model import PolarTransformer, PolarTransformerConfig
from polargeo import cli
from polargeo.eval_sequences import RenderConfig, cross_site_specs, same_site_specs
from polargeo.estimators import run_estimator
from polargeo.evaluate import evaluate
from polargeo.evaluate_training import checkpoint_list, checkpoint_serving
from polargeo.results import read_report

SITES = ["lake_ohrid", "rio_ceballos"]
CONFIG = RenderConfig(size=16, spp=8, frames=8)
TINY = dict(seq_len=16, image_size=16, cnn_channels=(8, 16), feature_dim=16, d_model=32, n_layers=1,
            n_heads=2, curve_hidden=32, point_dim=16, point_layers=1, point_heads=2)


def _tiny(folder, name: str, seed: int, exclude: list[str]):
    torch.manual_seed(seed)
    model = PolarTransformer(PolarTransformerConfig(**TINY)).eval()
    return save_checkpoint(folder / name, model, provenance={"data": {"source": "synth", "exclude_sites": exclude}})


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    """(without lake_ohrid, without both, without neither): the first two serve one site each, in this order."""
    d = tmp_path_factory.mktemp("ck")
    return (_tiny(d, "no_ohrid", 1, ["lake_ohrid"]), _tiny(d, "no_both", 2, ["lake_ohrid", "rio_ceballos"]),
            _tiny(d, "sees_all", 3, []))


def _sha16(path) -> str:
    return hashlib.sha256(path.with_suffix(".safetensors").read_bytes()).hexdigest()[:16]


def test_the_first_checkpoint_excluding_a_site_serves_it(ckpts):
    ohrid, both, sees_all = ckpts
    assert checkpoint_serving("lake_ohrid", [sees_all, ohrid, both]) == ohrid
    assert checkpoint_serving("rio_ceballos", [sees_all, ohrid, both]) == both
    assert checkpoint_serving("kona", [sees_all, ohrid, both]) is None
    assert checkpoint_list(str(ohrid)) == [ohrid] and checkpoint_list([ohrid, both]) == [ohrid, both]


@pytest.fixture(scope="module")
def cross(tmp_path_factory, ckpts):
    """The cross-site run through the CLI, --checkpoint repeated (the one that sees every site first)."""
    ohrid, both, sees_all = ckpts
    root = tmp_path_factory.mktemp("eval")
    argv = ["evaluate", "--protocol", "cross-site", "--sites", ",".join(SITES + ["kona"]), "--days", "1",
            "--frames", "8", "--size", "16", "--spp", "8", "--estimators", "learned", "--no-figures",
            "--cache", str(root / "cache"), "--out", str(root / "r")]
    for c in (sees_all, ohrid, both):
        argv += ["--checkpoint", str(c)]
    with pytest.raises(SystemExit) as ex:
        cli.main(argv)
    assert ex.value.code == 0
    return read_report(root / "r" / "report.json"), root / "cache"


def test_each_site_is_served_by_its_own_checkpoint(cross, ckpts):
    rep, cache = cross
    ohrid, both, sees_all = ckpts
    by_site = rep["settings"]["checkpoint_by_site"]
    assert by_site == {"lake_ohrid": {"path": str(ohrid), "sha256_16": _sha16(ohrid)},
                       "rio_ceballos": {"path": str(both), "sha256_16": _sha16(both)}}
    assert [c["excluded_sites"] for c in rep["settings"]["checkpoints"]] == [[], ["lake_ohrid"], SITES]
    assert {r["site"] for r in rep["rows"]} == set(SITES)                 # kona: no checkpoint excluded it
    notes = {(x["estimator"], x["site"]): x["reason"] for x in rep["not_run"]}
    assert notes[("learned", "kona")] == "no checkpoint excluding kona"
    # The estimate in each row is the serving checkpoint's, not another's.
    for site, ck, other in (("lake_ohrid", ohrid, both), ("rio_ceballos", both, sees_all)):
        (row,) = [r for r in rep["rows"] if r["site"] == site]
        folder = cross_site_specs([site], 1)[0].folder(cache, CONFIG)
        mine, theirs = run_estimator("learned", folder, ck), run_estimator("learned", folder, other)
        assert (row["lat_est"], row["lon_est"]) == pytest.approx((mine.lat, mine.lon), abs=1e-9)
        assert (theirs.lat, theirs.lon) != pytest.approx((mine.lat, mine.lon), abs=1e-6)


def test_same_site_uses_the_first_checkpoint_and_says_so(ckpts, tmp_path):
    ohrid, both, _ = ckpts
    path = evaluate("same-site", sites=["rio_ceballos"], days=1, config=CONFIG, estimators=["learned"],
                    checkpoint=[ohrid, both], cache=tmp_path / "cache", out=tmp_path / "r", figures=False)
    rep = read_report(path)
    assert rep["settings"]["checkpoint_by_site"]["rio_ceballos"]["sha256_16"] == _sha16(ohrid)
    assert "first checkpoint only" in rep["settings"]["checkpoint_use"]
    (row,) = rep["rows"]
    folder = same_site_specs(["rio_ceballos"], 1)[0].folder(tmp_path / "cache", CONFIG)
    est = run_estimator("learned", folder, ohrid)
    assert (row["lat_est"], row["lon_est"]) == pytest.approx((est.lat, est.lon), abs=1e-9)
    assert any(f.startswith("(b) rio_ceballos in the checkpoint's synthesis") for f in row["flags"])


def test_a_missing_second_checkpoint_is_one_line(ckpts, capsys, tmp_path):
    with pytest.raises(SystemExit) as ex:
        cli.main(["evaluate", "--protocol", "cross-site", "--sites", "kona", "--estimators", "learned",
                  "--checkpoint", str(ckpts[0]), "--checkpoint", str(tmp_path / "gone.safetensors"),
                  "--cache", str(tmp_path / "c"), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert ex.value.code == 2 and len(err.splitlines()) == 1
    assert err.startswith(f"polargeo: error: --checkpoint: {tmp_path / 'gone.safetensors'} does not exist")
    assert not (tmp_path / "c").exists()
