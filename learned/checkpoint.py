"""Checkpoints: safetensors weights + a JSON sidecar (config, provenance, training state) + optimizer state.

A checkpoint named ``NAME`` is up to three files:

- ``NAME.safetensors`` — the model's tensors (float32, exact bytes);
- ``NAME.json`` — ``{"format", "model_config", "weights_sha256", "train"?,
  "provenance"?}``; it is written last and names the SHA-256 of the
  weights it belongs to, so a torn or mixed set is detected on load;
- ``NAME.optim.safetensors`` (resume checkpoints only) — the optimizer's
  per-parameter tensors; its hyper-parameters and step counters live in
  the JSON.

A save is a small two-phase commit, because renaming three files one by
one is not atomic as a set: the tensor files are first written (each
atomically) to staged names ``NAME.next.safetensors`` and
``NAME.optim.next.safetensors``; then the JSON is written as
``NAME.pending.json`` (the commit point); then the staged files and the
JSON are renamed onto their final names. Reading a checkpoint first rolls
forward a save that was killed after its commit point, so a kill -9 at
any moment leaves either the previous or the new checkpoint, whole.
Loading checks existence, parse, hash and config, and raises
:class:`CheckpointError` (one line: file, problem, fix).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from formats import InputError, atomic_path, write_json
from learned.model import PolarTransformer, PolarTransformerConfig

FORMAT = "polargeo.polar_transformer/1"


class CheckpointError(InputError):
    """A checkpoint that is missing, corrupt or made for another model."""


def _paths(path) -> tuple[Path, Path, Path]:
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".safetensors", ".json") else p
    return stem.with_suffix(".safetensors"), stem.with_suffix(".json"), Path(str(stem) + ".optim.safetensors")


def _staged(final: Path) -> Path:
    """Where a save stages ``final`` before its commit: ``X.safetensors`` -> ``X.next.safetensors``."""
    return final.with_name(final.name[: -len(".safetensors")] + ".next.safetensors")


def _pending(j: Path) -> Path:
    return j.with_name(j.name[: -len(".json")] + ".pending.json")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _save_tensors(tensors: dict[str, torch.Tensor], path: Path) -> None:
    with atomic_path(path, ".safetensors") as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp))


def _optimizer_split(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v) and v.ndim > 0:
                tensors[f"{pid}.{k}"] = v
            else:
                scalars[f"{pid}.{k}"] = float(v.item() if torch.is_tensor(v) else v)
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def save_checkpoint(path, model: torch.nn.Module, *, optimizer: torch.optim.Optimizer | None = None,
                    train_state: dict[str, Any] | None = None, provenance: dict[str, Any] | None = None) -> Path:
    """Write ``path`` (.safetensors + .json [+ .optim.safetensors]) atomically; returns the weights path."""
    w, j, o = _paths(path)
    w.parent.mkdir(parents=True, exist_ok=True)
    _roll_forward(w, j, o)  # an earlier save killed after its commit point is finished first
    model = getattr(model, "module", model)  # unwrap DistributedDataParallel
    meta: dict[str, Any] = {"format": FORMAT, "model_config": model.cfg.to_dict()}
    if optimizer is not None:
        tensors, rest = _optimizer_split(optimizer)
        _save_tensors(tensors, _staged(o))
        meta["optimizer"] = {**rest, "sha256": _sha256(_staged(o))}
    _save_tensors(dict(model.state_dict()), _staged(w))
    meta["weights_sha256"] = _sha256(_staged(w))
    meta["n_parameters"] = int(sum(p.numel() for p in model.parameters()))
    if train_state is not None:
        meta["train"] = train_state
    if provenance is not None:
        meta["provenance"] = provenance
    write_json(_pending(j), meta)  # the commit point
    _roll_forward(w, j, o)
    return w


def _roll_forward(w: Path, j: Path, o: Path) -> None:
    """Finish a save whose pending JSON exists: rename its staged files, then the JSON, onto the final names.

    Idempotent, so a kill during it is finished by the next read. Without
    a pending JSON, staged files are leftovers of a save killed before its
    commit point and are ignored (the next save overwrites them).
    """
    pending = _pending(j)
    try:
        meta = json.loads(pending.read_text())
    except FileNotFoundError:
        return                                   # nothing unfinished (or another process just finished it)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(pending, f"unfinished save not readable ({exc.__class__.__name__})",
                              "delete it to keep the previous checkpoint") from None
    try:
        want = {w: meta["weights_sha256"]}
        if "optimizer" in meta:
            want[o] = meta["optimizer"]["sha256"]
    except (KeyError, TypeError):
        raise CheckpointError(pending, "unfinished save not readable (fields missing)",
                              "delete it to keep the previous checkpoint") from None
    # Several processes may finish the same save at once (DDP ranks reading the resume checkpoint, a
    # reader beside the trainer): a file another one renamed first is not an error.
    for final, sha in want.items():
        staged = _staged(final)
        try:
            if _sha256(staged) == sha:
                os.replace(staged, final)
                continue
        except FileNotFoundError:
            pass
        if (not final.is_file() or _sha256(final) != sha) and pending.is_file():
            raise CheckpointError(pending, f"unfinished save lacks {staged.name}",
                                  "delete it to keep the previous checkpoint")
    try:
        os.replace(pending, j)
    except FileNotFoundError:
        pass


def has_checkpoint(path) -> bool:
    """Whether ``path`` names a saved checkpoint, counting a save killed after its commit point."""
    _, j, _ = _paths(path)
    return j.is_file() or _pending(j).is_file()


def read_meta(path) -> dict[str, Any]:
    """The JSON sidecar of a checkpoint, checked against its weights file (a killed save is finished first)."""
    w, j, o = _paths(path)
    _roll_forward(w, j, o)
    for f, what in ((j, "checkpoint config"), (w, "checkpoint weights")):
        if not f.is_file():
            raise CheckpointError(f, f"{what} not found", "give an existing checkpoint (NAME.safetensors + NAME.json)")
    try:
        meta = json.loads(j.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(j, f"not readable JSON ({exc.__class__.__name__})", "re-save the checkpoint") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or "model_config" not in meta:
        raise CheckpointError(j, f"not a {FORMAT} checkpoint config", "give a checkpoint written by polargeo train")
    if _sha256(w) != meta.get("weights_sha256"):
        raise CheckpointError(w, "weights do not match the SHA-256 in its JSON (corrupt or from another save)",
                              "re-train or restore both files together")
    return meta


def _config_diff(a: PolarTransformerConfig, b: PolarTransformerConfig) -> str:
    da, db = a.to_dict(), b.to_dict()
    return ", ".join(f"{k} {da[k]!r} in file vs {db[k]!r} requested" for k in da if da[k] != db[k])


def load_checkpoint(path, *, expect_config: PolarTransformerConfig | None = None,
                    map_location: str = "cpu") -> tuple[PolarTransformer, dict[str, Any]]:
    """Rebuild the model from a checkpoint (bit-exact weights); refuse one made for another config."""
    w, j, _ = _paths(path)
    meta = read_meta(path)
    try:
        cfg = PolarTransformerConfig.from_dict(meta["model_config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(j, f"bad model_config ({exc})", "give a checkpoint written by this version") from None
    if expect_config is not None and cfg != expect_config:
        raise CheckpointError(j, f"model config mismatch: {_config_diff(cfg, expect_config)}",
                              "use a checkpoint trained with this config, or drop the conflicting options")
    model = PolarTransformer(cfg)
    try:
        tensors = load_file(str(w), device=map_location)
        missing, unexpected = model.load_state_dict(tensors, strict=False)
    except Exception as exc:  # safetensors raises its own error types for torn files
        raise CheckpointError(w, f"cannot load weights ({exc.__class__.__name__}: {exc})".splitlines()[0],
                              "re-train or restore the file") from None
    if missing or unexpected:
        raise CheckpointError(w, f"weights do not fit the config (missing {list(missing)[:3]}, "
                              f"unexpected {list(unexpected)[:3]})", "re-save the checkpoint")
    return model, meta


def excluded_sites(meta: dict[str, Any]) -> set[str]:
    """The sites no stage of a checkpoint's training saw: the intersection of its synth stages' ``exclude_sites``.

    Every ``data`` description in the JSON (the training config's, the
    provenance's and, down the fine-tuning chain, each ``init_provenance``'s)
    is a stage; a stage on the analytic stand-in sees no site, a stage on
    libraries sees every site it does not exclude. A site counts as
    excluded only when every library stage excluded it.
    """
    stages: list[set[str]] = []

    def walk(x):
        if isinstance(x, dict):
            d = x.get("data")
            if isinstance(d, dict) and d.get("source") == "synth":
                stages.append({str(s) for s in d.get("exclude_sites") or ()})
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
    walk({k: v for k, v in meta.items() if k in ("train", "provenance")})
    return set.intersection(*stages) if stages else set()


def load_optimizer_state(path, optimizer: torch.optim.Optimizer, meta: dict[str, Any]) -> None:
    """Restore the optimizer saved beside a resume checkpoint."""
    _, _, o = _paths(path)
    info = meta.get("optimizer")
    if info is None or not o.is_file():
        raise CheckpointError(o, "no optimizer state beside this checkpoint", "resume from a checkpoint saved by training")
    if _sha256(o) != info.get("sha256"):
        raise CheckpointError(o, "optimizer state does not match its JSON", "restore the files together")
    tensors = load_file(str(o))
    state: dict[int, dict[str, Any]] = {}
    for key, v in tensors.items():
        pid, name = key.split(".", 1)
        state.setdefault(int(pid), {})[name] = v
    for key, v in info["scalars"].items():
        pid, name = key.split(".", 1)
        state.setdefault(int(pid), {})[name] = torch.tensor(v)
    optimizer.load_state_dict({"state": state, "param_groups": info["param_groups"]})


__all__ = ["CheckpointError", "excluded_sites", "has_checkpoint", "save_checkpoint", "load_checkpoint", "load_optimizer_state", "read_meta", "FORMAT"]
