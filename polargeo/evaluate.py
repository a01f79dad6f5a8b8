"""The evaluation protocols end to end: test sequences → every estimator → ``results/<protocol>/report.json``.

``polargeo evaluate --protocol cross-site|same-site|worlds|development`` renders the
protocol's test sequences in the Mitsuba world
(:mod:`polargeo.eval_sequences`, cached and resumable), runs every present
estimator on each (:mod:`polargeo.estimators`), and writes one row per
(sequence, estimator) with its aggregates (:mod:`polargeo.results`), the
figures and ``report.md`` (:mod:`polargeo.results_md`). docs/evaluation.md
describes the protocols and how to read the report.

Held out means held out:

* no estimator is told the water type or any truth attribute (the
  estimators read sequence folders through ``polargeo locate``);
* cross-site: a learned estimator runs on a site only with a checkpoint
  whose training excluded that site (its JSON sidecar lists
  ``exclude_sites``): the first such one of the given checkpoints (one per
  held-out site, e.g. leave-one-site-out ones); otherwise its rows are "not
  run", or, with ``train_missing``, a small model is trained here without
  that site. The report records which checkpoint served each site;
* the test sequences use the evaluation's own seed: their worlds, headings
  and sampler noise are never those of a library clip.

References
----------
.. [1] S. Aghajanzadeh et al., "Global Underwater Geolocation from Time-Lapse
   Polarization Imagery", §4 (cross-site and same-site protocols).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from formats import InputError, MissingFileError, read_json, write_json
from polargeo.eval_sequences import (DEVELOPMENT_SEED, EVAL_SEED, RenderConfig, TestSpec, cross_site_specs,
                                     describe, development_specs,
                                     render_test_sequence, same_site_specs, unrendered_fields, worlds_specs)
from polargeo.estimators import ESTIMATORS, Estimate, available, run_estimator
from polargeo.evaluate_training import (SAME_SITE_TRAINING, SMALL_MODEL, SMALL_TRAINING, checkpoint_excluded_sites,
                                        checkpoint_list, checkpoint_serving, same_site_split_date, train_excluding,
                                        train_same_site)
from polargeo.results import PROTOCOLS, make_report, make_row, shown_path, write_report

__all__ = ["DEFAULT_CACHE", "SAME_SITE_TRAINING", "SMALL_MODEL", "SMALL_TRAINING", "checkpoint_excluded_sites",
           "evaluate", "plan_sequences", "same_site_split_date", "train_excluding", "train_same_site"]

DEFAULT_CACHE = Path("eval_cache")
Progress = Callable[[str, int, int], None]


def world_seed(protocol: str) -> int:
    """The seed of a protocol's worlds, headings and arcs: the development protocol's is its own."""
    return DEVELOPMENT_SEED if protocol == "development" else EVAL_SEED


def plan_sequences(protocol: str, sites: Sequence[str] | None, days: int, variants: Sequence[str] | None = None,
                   seed: int | None = None) -> list[TestSpec]:
    """The protocol's test sequences (validated; an empty plan is an error); ``seed`` defaults to the protocol's."""
    from scenes import list_sites

    if protocol not in PROTOCOLS:
        raise InputError("--protocol", f"unknown protocol {protocol!r}", f"one of {', '.join(PROTOCOLS)}")
    seed = world_seed(protocol) if seed is None else seed
    if protocol == "worlds":
        if sites:
            raise InputError("--sites", "the worlds protocol runs at its reserved places, not at sites",
                             "drop --sites (choose worlds with --variants)")
        specs = worlds_specs(variants, seed)
    else:
        names = list(sites) if sites else list_sites()
        plan = {"cross-site": cross_site_specs, "same-site": same_site_specs, "development": development_specs}
        specs = plan[protocol](names, days, seed)
    if not specs:
        raise InputError("--protocol", f"{protocol}: no test sequences for these options", "name sites or variants")
    return specs


def _code_digest() -> str:
    """SHA-256 of the estimator code (cached estimates are reused only for the same code)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for pkg in ("physics", "inversion", "learned", "synth"):
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.read_bytes())
    for f in ("polargeo/locate.py", "polargeo/estimators.py"):
        if (root / f).is_file():
            h.update((root / f).read_bytes())
    return h.hexdigest()[:16]


def _file_digest(path: Path | None) -> str | None:
    if path is None:
        return None
    stem = path.with_suffix("") if path.suffix in (".safetensors", ".json") else path
    w = stem.with_suffix(".safetensors")
    return hashlib.sha256(w.read_bytes()).hexdigest()[:16] if w.is_file() else None


def _sigma_calibration(path: Path | None) -> dict[str, float] | None:
    """The σ calibration a checkpoint's JSON carries (scale, floor), or None."""
    if path is None:
        return None
    from learned.checkpoint import read_meta

    c = read_meta(path).get("sigma_calibration")
    return None if not isinstance(c, dict) else {"scale": c.get("scale"), "floor_deg": c.get("floor_deg")}


def _checkpoint_key(path: Path | None) -> list | None:
    """What of a checkpoint changes an estimate: its weights and its σ calibration."""
    if path is None:
        return None
    calibration = _sigma_calibration(path)      # reads the checkpoint first: a killed save is finished before hashing
    return [_file_digest(path), calibration]


def _cached_estimate(folder: Path, name: str, key: str, compute: Callable[[], Estimate]) -> Estimate:
    """An estimate stored beside its sequence, keyed by estimator, checkpoint and code (resumable)."""
    path = folder / f"estimate_{name}.json"
    if path.is_file():
        try:
            d = read_json(path)
            if d.get("key") == key:
                e = d["estimate"]
                e["utc"] = None if e["utc"] is None else np.array(e["utc"], dtype="datetime64[ns]")
                e["elevation_deg"] = None if e["elevation_deg"] is None else np.array(
                    [np.nan if v is None else v for v in e["elevation_deg"]], float)
                e["flags"] = tuple(e["flags"])
                return Estimate(**e)
        except (InputError, OSError, KeyError, TypeError):
            pass
    est = compute()
    if est.status.startswith("internal error"):
        return est                                  # a bug is not cached: a fixed estimator reruns
    d = dataclasses.asdict(est)
    d["utc"] = None if est.utc is None else [str(t) for t in np.asarray(est.utc, "datetime64[ns]")]
    d["elevation_deg"] = None if est.elevation_deg is None else [None if not np.isfinite(v) else float(v)
                                                                  for v in est.elevation_deg]
    d["flags"] = list(est.flags)
    write_json(path, {"key": key, "estimate": d})
    return est


def _guarded(name: str, folder: Path, checkpoint: Path | None) -> Estimate:
    """:func:`run_estimator`, with a bug in one estimator recorded in its row instead of ending the run."""
    try:
        return run_estimator(name, folder, checkpoint)
    except InputError:
        raise
    except Exception as exc:        # noqa: BLE001 - reported in the row (status) and by the command
        text = (str(exc).strip().splitlines() or [""])[0]
        return Estimate(status=f"internal error ({type(exc).__name__}: {text})")


def _true_elevation(utc: np.ndarray, lat: float, lon: float) -> np.ndarray:
    import jax

    from physics.ephemeris import sun_position

    with jax.enable_x64(True):
        return np.asarray(sun_position(np.asarray(utc, "datetime64[ns]"), float(lat), float(lon))[0], float)


def _row(protocol: str, spec: TestSpec, name: str, est: Estimate, wall_s: float) -> dict[str, Any]:
    """One results row: evaluation reads the truth here, after the estimate."""
    rmse, curve = None, None
    if est.utc is not None and est.elevation_deg is not None and len(est.utc):
        true = _true_elevation(est.utc, spec.lat, spec.lon)
        ok = np.isfinite(est.elevation_deg)
        if ok.any():
            rmse = float(np.sqrt(np.mean((est.elevation_deg[ok] - true[ok]) ** 2)))
        utc_s = (np.asarray(est.utc, "datetime64[ns]").astype("int64") / 1e9).tolist()
        curve = {"utc_s": utc_s, "elevation_deg": [None if not np.isfinite(v) else float(v) for v in est.elevation_deg],
                 "true_elevation_deg": true.tolist()}
    d = describe(spec)
    return make_row(protocol=protocol, site=d["site"], variant=d["variant"], sequence_id=d["sequence_id"],
                    day=d["day"], world=d["world"], arc=d["arc"], cloudy=d["cloudy"], estimator=name,
                    status=est.status, lat_true=spec.lat, lon_true=spec.lon, lat_est=est.lat, lon_est=est.lon,
                    elevation_rmse_deg=rmse, crlb_ns_km=est.crlb_ns_km, crlb_ew_km=est.crlb_ew_km,
                    n_frames=est.n_frames, n_used=est.n_used, flags=est.flags, curve=curve, wall_s=wall_s)


def _choose_estimators(requested: Sequence[str] | None, checkpoint: Path | None) -> tuple[list[str], list[dict]]:
    """(estimators to run, not-run notes). An explicitly requested one that cannot run is an error."""
    if requested:
        unknown = [e for e in requested if e not in ESTIMATORS]
        if unknown:
            raise InputError("--estimators", f"unknown estimator {unknown[0]!r}", f"one of {', '.join(ESTIMATORS)}")
        for e in requested:
            why = available(e, checkpoint)
            if why is not None:
                if ESTIMATORS[e].learned and "checkpoint" in why:
                    raise MissingFileError("--checkpoint", f"estimator {e} needs a checkpoint: {why}",
                                           "give --checkpoint PATH, or train one with `polargeo train`")
                raise InputError("--estimators", f"estimator {e} cannot run: {why}", "omit it")
        return list(requested), []
    run, notes = [], []
    for e in ESTIMATORS:
        why = available(e, checkpoint)
        (notes.append({"estimator": e, "site": "all", "reason": why}) if why else run.append(e))
    return run, notes


def _checkpoint_for(spec: TestSpec, protocol: str, ckpts: Sequence[Path], train_missing: bool, libraries, cache,
                    train_steps) -> tuple[Path | None, str, tuple[str, ...]]:
    """(checkpoint, why not, row flags) for a learned estimator on ``spec``.

    Cross-site: the first of ``ckpts`` that excluded the site; the other
    protocols use the first checkpoint only.
    """
    ckpt = ckpts[0] if ckpts else None
    if protocol == "cross-site":
        use = checkpoint_serving(spec.site, ckpts)
        if use is not None:
            return use, "", ()
        if train_missing:
            return train_excluding(spec.site, libraries, cache, steps=train_steps), "", ("trained here without the site",)
        return None, f"no checkpoint excluding {spec.site}", ()
    if ckpt is None:
        return None, "no checkpoint", ()
    excluded = checkpoint_excluded_sites(ckpt)
    if protocol == "same-site":
        return ckpt, "", ((f"(c) {spec.site} excluded from the checkpoint's synthesis",) if spec.site in excluded
                          else (f"(b) {spec.site} in the checkpoint's synthesis (its days not split)",))
    return ckpt, "", ()


def _checkpoint_record(path: Path) -> dict[str, Any]:
    """How a report names a checkpoint: path (checkout-relative), weights SHA-256 (16 hex), excluded sites, σ cal."""
    return {"path": shown_path(path), "sha256_16": _file_digest(path),
            "excluded_sites": sorted(checkpoint_excluded_sites(path)), "sigma_calibration": _sigma_calibration(path)}


def _same_site_a_row(spec: TestSpec, folder: Path, name: str, ckpt_a: Path, code: str) -> dict[str, Any]:
    """The row of learned estimator ``name`` with the same-site (a) checkpoint (named ``NAME_a``)."""
    t0 = time.perf_counter()
    key = json.dumps([name, _checkpoint_key(ckpt_a), code])
    est = _cached_estimate(folder, f"{name}_a", key, lambda: _guarded(name, folder, ckpt_a))
    note = f"(a) fine-tuned on {spec.site}'s library days before {same_site_split_date(spec.site)}"
    return _row("same-site", spec, f"{name}_a", dataclasses.replace(est, flags=est.flags + (note,)),
                time.perf_counter() - t0)


def _estimator_info(names: Sequence[str], with_a: bool) -> dict[str, dict]:
    info = {n: ESTIMATORS[n].info() for n in names}
    if with_a:
        for n in names:
            if ESTIMATORS[n].learned:
                info[f"{n}_a"] = {**info[n], "description": info[n]["description"] + "; the checkpoint fine-tuned on "
                                  "the test site's first 85 % (same-site (a))"}
    return info


def evaluate(protocol: str, *, sites: Sequence[str] | None = None, out: str | Path | None = None,
             days: int = 3, config: RenderConfig = RenderConfig(), estimators: Sequence[str] | None = None,
             checkpoint: str | Path | None = None, variants: Sequence[str] | None = None,
             cache: str | Path = DEFAULT_CACHE, train_missing: bool = False,
             libraries: Sequence[str | Path] = (), train_steps: int | None = None, command: str = "",
             figures: bool = True, progress: Progress | None = None) -> Path:
    """Run one protocol and write its report folder; returns ``report.json``'s path.

    Parameters
    ----------
    protocol : {'cross-site', 'same-site', 'worlds', 'development'}
    sites : sequence of str, optional
        Test sites (default all six; not for ``worlds``); ``development``
        moves each site's prior to its mirror place (:func:`polargeo.eval_sequences.development_specs`).
    out : path, optional
        Report folder (default ``results/<protocol>``).
    days : int
        Test days per site.
    config : RenderConfig
        Frames per day, image size, spp, sensor (the cache key includes all).
    estimators : sequence of str, optional
        Default: every present one (absent ones are listed as not run).
    checkpoint : path or sequence of paths, optional
        Learned model(s) (default: the shipped default checkpoint, if any).
        Cross-site uses, at each site, the first one whose training excluded
        it; same-site and worlds use the first one only.
    variants : sequence of str, optional
        World variants of the ``worlds`` protocol (default: all).
    cache : path
        Rendered sequences and cached estimates (resumable).
    train_missing : bool
        Cross-site: train a small model (:data:`SMALL_MODEL`, :data:`SMALL_TRAINING`)
        without each site that no checkpoint excludes, from ``libraries``.
        Same-site: also run protocol (a), the checkpoint fine-tuned on each
        site's first 85 % (:func:`train_same_site`); its rows are the learned
        estimators' names with ``_a``.
    train_steps : int, optional
        Steps of each such model (default ``SMALL_TRAINING["steps"]``, ``SAME_SITE_TRAINING["steps"]``).
    """
    t_start = time.perf_counter()
    specs = plan_sequences(protocol, sites, days, variants)
    ckpts = checkpoint_list(checkpoint)
    for c in ckpts if checkpoint else ():
        if not c.exists():
            raise MissingFileError("--checkpoint", f"{c} does not exist", "give an existing checkpoint")
    ckpt = ckpts[0] if ckpts else None
    names, not_run = _choose_estimators(estimators, ckpt)
    skip = {}
    for s in specs:
        missing = unrendered_fields(s) if protocol == "worlds" else []
        if missing:
            skip[s.variant] = f"the renderer cannot apply {', '.join(missing)} yet"
    not_run += [{"estimator": "all", "site": f"variant {v}", "reason": r} for v, r in sorted(skip.items())]
    specs = [s for s in specs if s.variant not in skip]
    if not specs:
        raise InputError("--variants", f"{protocol}: no test sequence can be rendered ({'; '.join(skip.values())})",
                         "choose other variants")
    wants_learned = any(ESTIMATORS[n].learned for n in names)
    if train_missing and protocol == "cross-site" and wants_learned:
        for site in sorted({s.site for s in specs}):      # before any render: bad libraries fail fast
            if checkpoint_serving(site, ckpts) is None:
                train_excluding(site, libraries, cache, steps=train_steps)
    same_a: dict[str, Path] = {}
    if train_missing and protocol == "same-site" and wants_learned:
        if ckpt is None:
            raise MissingFileError("--checkpoint", "same-site (a) fine-tunes a checkpoint", "give --checkpoint PATH")
        for site in sorted({s.site for s in specs}):
            same_a[site] = train_same_site(site, libraries, cache, ckpt, steps=train_steps)
    folders = []
    for i, s in enumerate(specs):
        folders.append(render_test_sequence(s, cache, config))
        if progress is not None:
            progress("render", i, len(specs))
    code = _code_digest()
    rows = []
    jobs = [(s, f, n) for s, f in zip(specs, folders) for n in names]
    skipped: dict[tuple[str, str], str] = {}
    served: dict[str, Path] = {}                   # site -> the checkpoint its learned rows used
    for i, (s, f, n) in enumerate(jobs):
        use, note = None, ()
        if ESTIMATORS[n].learned:
            use, why, note = _checkpoint_for(s, protocol, ckpts, train_missing, libraries, cache, train_steps)
            if use is None:
                skipped[(n, s.site)] = why
            else:
                served[s.site] = use
        if not ESTIMATORS[n].learned or use is not None:
            t0 = time.perf_counter()
            key = json.dumps([n, _checkpoint_key(use), code])
            est = _cached_estimate(f, n, key, lambda: _guarded(n, f, use))
            if note:
                est = dataclasses.replace(est, flags=est.flags + note)
            rows.append(_row(protocol, s, n, est, time.perf_counter() - t0))
        if ESTIMATORS[n].learned and s.site in same_a:
            rows.append(_same_site_a_row(s, f, n, same_a[s.site], code))
        if progress is not None:
            progress("locate", i, len(jobs))
    not_run += [{"estimator": n, "site": site, "reason": why} for (n, site), why in sorted(skipped.items())]
    if not rows:
        raise InputError("--estimators", f"{protocol}: no estimator could run on these sequences",
                         "give a checkpoint that excludes the test sites, or include the analytic estimators")
    ck_digest = _file_digest(ckpt)
    settings = {"protocol": protocol, **({} if protocol == "worlds" else {"days": int(days)}),
                **dataclasses.asdict(config),
                "sites": sorted({s.site for s in specs}), "variants": sorted({s.variant for s in specs}),
                "checkpoint": None if ckpt is None else shown_path(ckpt), "checkpoint_sha256_16": ck_digest,
                "checkpoint_sigma_calibration": _sigma_calibration(ckpt),
                "checkpoints": [_checkpoint_record(c) for c in ckpts],
                "checkpoint_by_site": {site: {"path": shown_path(c), "sha256_16": _file_digest(c)}
                                       for site, c in sorted(served.items())},
                **({} if protocol == "cross-site" or len(ckpts) < 2 else
                   {"checkpoint_use": "the first checkpoint only (several serve only cross-site)"}),
                "cache": str(cache)}
    report = make_report(protocol, rows, command=command or f"polargeo evaluate --protocol {protocol}",
                         seeds={"eval_seed": EVAL_SEED, "render_seed": config.seed,
                                **({"world_seed": world_seed(protocol)} if protocol == "development" else {})},
                         settings=settings, estimators=_estimator_info(names, bool(same_a)), not_run=not_run,
                         wall_s=time.perf_counter() - t_start)
    folder = Path(out) if out else Path("results") / protocol
    path = write_report(folder, report)
    from polargeo.results_md import build_reports

    build_reports([folder], None, figures=figures)
    return path
