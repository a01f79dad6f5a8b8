"""``polargeo train``: train (resume, fine-tune) the Polar Transformer on synthesized sequences."""

from __future__ import annotations

import shlex
import sys
from typing import List, Optional

import typer


def _channels(text: Optional[str]):
    if text is None:
        return None
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if not vals or min(vals) < 1:
        raise ValueError(f"--cnn-channels {text!r}: give positive integers separated by commas, e.g. 16,32,64,64")
    return vals


def train(
    out: str = typer.Option(..., "--out", "-o", help="Run folder: last.* (resume), final.*, log.csv, summary.json."),
    library: List[str] = typer.Option([], "--library", help="Site library (repeatable); none: the analytic stand-in."),
    exclude_site: List[str] = typer.Option([], "--exclude-site",
                                           help="Site never used for synthesis, training or validation (repeatable)."),
    val_site: List[str] = typer.Option([], "--val-site", help="Site whose frames only validation uses (repeatable)."),
    data_factory: Optional[str] = typer.Option(None, "--data-factory",
                                               help="Other sequence source: module:function returning (train, val) streams."),
    max_gap_deg: Optional[float] = typer.Option(None, "--max-gap-deg",
                                                help="Synthesizer: largest library-vs-target elevation gap [°]."),
    steps: int = typer.Option(1000, "--steps", help="Optimizer steps (the cosine schedule ends here)."),
    batch_size: int = typer.Option(16, "--batch-size", help="Sequences per step per rank."),
    lr: float = typer.Option(1e-3, "--lr", help="Peak learning rate."),
    warmup: int = typer.Option(50, "--warmup", help="Linear warm-up steps."),
    seed: int = typer.Option(0, "--seed"),
    init: Optional[str] = typer.Option(None, "--init", help="Fine-tune from this checkpoint (its model config)."),
    save_as: Optional[str] = typer.Option(None, "--save-as",
                                          help="Also write the final weights here (NAME.safetensors + NAME.json)."),
    library_command: Optional[str] = typer.Option(None, "--library-command",
                                                  help="How the libraries were built (recorded in the JSON)."),
    seq_len: Optional[int] = typer.Option(None, "--seq-len", help="Sample slots (64; ablation 128)."),
    image_size: Optional[int] = typer.Option(None, "--image-size", help="Model input size [px] (default 32)."),
    cnn_channels: Optional[str] = typer.Option(None, "--cnn-channels", help="e.g. 16,32,64,64"),
    d_model: Optional[int] = typer.Option(None, "--d-model"),
    layers: Optional[int] = typer.Option(None, "--layers", help="ViT encoder layers."),
    heads: Optional[int] = typer.Option(None, "--heads"),
    no_day_of_year: bool = typer.Option(False, "--no-day-of-year", help="Ablation: no e(d) token."),
    no_encoder: bool = typer.Option(False, "--no-encoder", help="Ablation: no ViT encoder."),
    point_head: Optional[str] = typer.Option(None, "--point-head", help="transformer (default) or mlp."),
    point_attention: Optional[str] = typer.Option(None, "--point-attention", help="absolute (default) or relative."),
    end_to_end: bool = typer.Option(False, "--end-to-end", help="Let the location loss flow into the curve."),
    no_trajectory_dropout: bool = typer.Option(False, "--no-trajectory-dropout", help="Ablation."),
    homoscedastic: bool = typer.Option(False, "--homoscedastic", help="Plain MSE, no σ head training."),
    val_every: int = typer.Option(200, "--val-every"),
    val_sequences: int = typer.Option(64, "--val-sequences"),
    ckpt_every: int = typer.Option(50, "--ckpt-every"),
    log_every: int = typer.Option(10, "--log-every"),
    workers: int = typer.Option(0, "--workers", help="DataLoader worker processes per rank."),
    threads: Optional[int] = typer.Option(None, "--threads", help="torch threads per rank."),
    no_progress: bool = typer.Option(False, "--no-progress"),
) -> None:
    """Train on sequences spliced from site libraries (or the analytic stand-in); resumes from OUT/last.*.

    The same command runs on one CPU or, under torchrun, on many CPUs/GPUs.
    """
    from learned.train import run_training

    model_overrides = {
        "seq_len": seq_len, "image_size": image_size, "cnn_channels": _channels(cnn_channels),
        "d_model": d_model, "n_layers": layers, "n_heads": heads,
        "use_day_of_year": False if no_day_of_year else None, "use_encoder": False if no_encoder else None,
        "point_head": point_head, "point_attention": point_attention,
        "detach_curve": False if end_to_end else None,
    }
    data = {"source": "synth" if library else "analytic", "libraries": list(library),
            "exclude_sites": list(exclude_site), "val_sites": list(val_site)}
    if data_factory:
        if library:
            raise ValueError("--data-factory and --library: give one source of sequences")
        data = {"source": "factory", "factory": data_factory}
    if max_gap_deg is not None:
        data["synth"] = {"max_gap_deg": max_gap_deg}
    summary = run_training(
        out=out, model_overrides={k: v for k, v in model_overrides.items() if v is not None}, data=data,
        train_options=dict(steps=steps, batch_size=batch_size, lr=lr, warmup_steps=warmup, seed=seed, init=init,
                           trajectory_dropout=0.0 if no_trajectory_dropout else 0.5,
                           heteroscedastic=not homoscedastic, val_every=val_every, val_sequences=val_sequences,
                           ckpt_every=ckpt_every, log_every=log_every, num_workers=workers, threads=threads),
        command=("polargeo " + " ".join(shlex.quote(a) for a in sys.argv[1:])) if sys.argv[1:2] == ["train"]
        else "polargeo train (called from Python)",
        library_command=library_command, save_as=save_as, progress=not no_progress)
    if summary.get("rank", 0) == 0:
        parts = [f"steps {summary['steps']}", f"wall {summary['wall_s']:.0f} s"]
        if "val_rmse_deg" in summary:
            parts.append(f"val curve RMSE {summary['val_rmse_deg']:.2f}° head median {summary['val_median_km']:.0f} km")
        typer.echo("trained: " + ", ".join(parts) + f"; wrote {out}/final.safetensors"
                   + (f" and {save_as}" if save_as else ""))


def calibrate_sigma(
    checkpoint: str = typer.Argument(..., help="Checkpoint (NAME.safetensors; its NAME.json gains the calibration)."),
    library: List[str] = typer.Option([], "--library", help="Site library (default: those the checkpoint records)."),
    sequences: int = typer.Option(96, "--sequences", "-n", help="Validation sequences spliced from its training sites."),
    seed: int = typer.Option(31_000_031, "--seed", help="Seed of those sequences (no training stream uses it)."),
    no_floor: bool = typer.Option(False, "--no-floor", help="Fit the scale alone (no σ floor)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Fit and print; write nothing."),
) -> None:
    """Fit the learned σ's calibration σ' = √((a·σ)² + b²) on the checkpoint's training sites; store it in its JSON."""
    from learned.calibration import calibrate_checkpoint

    rec = calibrate_checkpoint(checkpoint, library or None, n=sequences, seed=seed, floor=not no_floor,
                               command="polargeo " + " ".join(shlex.quote(a) for a in sys.argv[1:]), write=not dry_run)
    b, a = rec["fit"]["before"], rec["fit"]["after"]
    typer.echo(f"σ calibration: scale {rec['scale']:.3f}, floor {rec['floor_deg']:.3f}° from {rec['fit']['n_samples']} "
               f"samples; RMS z {b['z_rms']:.2f} -> {a['z_rms']:.2f}, NLL {b['nll']:.3f} -> {a['nll']:.3f}"
               + ("" if dry_run else f"; wrote it to {checkpoint}'s JSON"))


def ablation(
    out: str = typer.Option("out/ablation", "--out", "-o", help="Folder: one run per variant, report.json, report.md."),
    library: List[str] = typer.Option(..., "--library", help="Site library (repeatable)."),
    test_site: str = typer.Option("florida_keys", "--test-site", help="Excluded from training; scored on its frames."),
    variants: Optional[List[str]] = typer.Option(None, "--variants", help="Subset (default: all; comma-separated)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per variant (default: the tiny table's)."),
    d_model: Optional[int] = typer.Option(None, "--d-model", help="Scale the tiny model up."),
    layers: Optional[int] = typer.Option(None, "--layers"),
    n_test: int = typer.Option(8, "--test-sequences", help="Synthesized test sequences per variant."),
) -> None:
    """The ablation table (paper Fig. 8) at a tiny size: one model per switch, scored on a held-out site."""
    from learned.ablation import run_ablation

    names = [v.strip() for x in variants or () for v in x.split(",") if v.strip()] or None
    model = {k: v for k, v in {"d_model": d_model, "n_layers": layers}.items() if v is not None}
    rep = run_ablation(out, library, test_site=test_site, variants=names, model=model, steps=steps, n_test=n_test,
                       command="polargeo " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    for r in rep["rows"]:
        typer.echo(f"{r['variant']:22s} curve RMSE {r['median_curve_rmse_deg']:.2f}°  head {r['median_head_km']:.0f} km"
                   f"  solver {r['median_solver_km']:.0f} km")
    typer.echo(f"wrote {out}/report.json and report.md")


def register(app: typer.Typer) -> None:
    app.command("train")(train)
    app.command("ablation")(ablation)
    app.command("calibrate-sigma")(calibrate_sigma)
