"""The ``train`` command's work: load the cache, train with a progress bar, write weights + card."""

from __future__ import annotations

import os
import platform
import time
from dataclasses import asdict
from pathlib import Path

import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from vidforecast.datasets.catalog import dataset_by_name
from vidforecast.datasets.convert import default_cache_dir
from vidforecast.errors import InputError
from vidforecast.training.data import h36m_windows, load_windows
from vidforecast.training.train import TrainConfig, train
from vidforecast.weights import save_model


def run_training(
    *,
    config: str,
    steps: int,
    minutes: float | None,
    batch: int,
    lr: float,
    seed: int,
    cache_dir: Path | None,
    datasets: list[str],
    out: Path,
    checkpoint: Path,
    resume: bool,
    console: Console,
    quiet: bool = False,
    task: str = "smpl",
    h36m_dir: Path | None = None,
    shares: dict[str, float] | None = None,
    extend_to: int | None = None,
    mirror: bool = True,
) -> dict:
    if task == "h36m-expmap":
        cfg = TrainConfig(
            model=config, task=task, steps=steps, batch=batch, lr=lr, seed=seed, mirror=mirror, occlusion_share=0.0
        )
        if h36m_dir is None:
            raise InputError(None, "--task h36m-expmap needs --h36m DIR (the folder holding S1, S6, S7, S8, S9)")
        windows = h36m_windows(h36m_dir, cfg.model_config().n_frames)
        datasets = ["h36m"]
    else:
        cache_dir = cache_dir or default_cache_dir()
        files = [cache_dir / f"{name}_train.npz" for name in datasets]
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            raise InputError(missing[0], "does not exist; build the cache first with `vidforecast data build DATA_DIR`")
        cfg = TrainConfig(
            model=config, steps=steps, batch=batch, lr=lr, seed=seed, mirror=mirror, shares=dict(shares or {})
        )
        windows = load_windows(files, cfg.model_config().n_frames)
        if cfg.shares:
            try:
                windows = windows.with_shares(cfg.shares)
            except ValueError as err:
                raise InputError(None, str(err)) from None
        console.print("batch shares: " + ", ".join(f"{n} {v:.1%}" for n, v in windows.source_shares().items()))
    console.print(
        f"training '{config}' on {len(windows.starts):,} windows from {len(windows.names):,} clips "
        f"({', '.join(datasets)}), {os.cpu_count()} CPU threads" + (", CUDA" if torch.cuda.is_available() else "")
    )
    start = time.time()
    with Progress(
        TextColumn("train"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("loss {task.fields[loss]:.4f}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
    ) as progress:
        task = progress.add_task("train", total=cfg.steps, loss=float("nan"))

        def on_step(step: int, loss: float) -> None:
            progress.update(task, completed=step, total=cfg.steps, loss=loss)

        model, state = train(
            windows,
            cfg,
            checkpoint=checkpoint,
            resume=resume,
            on_step=on_step,
            budget_s=minutes * 60 if minutes else None,
            extend_to=extend_to,
        )
    card = {
        "model": "2CH-TR (translation-aware: 72 SMPL axis-angle + 3 pelvis translation)"
        if task == "smpl"
        else "2CH-TR (Human3.6M exp-map, 99 values: root increments + 32 joints)",
        "config_name": config,
        "config": asdict(model.config),
        "training": {
            "recipe": asdict(cfg),
            "steps": state.step,
            "seconds": round(state.seconds, 1),
            "hardware": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU threads"
            + (", CUDA" if torch.cuda.is_available() else ""),
            "final_loss_mean_last_100": round(sum(state.losses[-100:]) / max(1, len(state.losses[-100:])), 5),
            "torch": torch.__version__,
            **({"resumed_at_step": state.resumed_at_step} if state.resumed_at_step is not None else {}),
        },
        "data": {name: {"split": "train", "licence": dataset_by_name(name).licence} for name in datasets},
        "splits": "held out: Human3.6M S11; Bandai-Namco clips whose name's sha1 first byte is 0 mod 10; CMU exp-map test/ folder"
        if task == "smpl"
        else "train: Human3.6M S1, S6, S7, S8, S9 (both 25 fps phases of the 50 fps files); validation: S11; S5 (the literature's test subject) not available",
        "windows": len(windows.starts),
    }
    save_model(model, out, card)
    console.print(f"wrote {out} and {out.with_suffix('.json')} ({state.step} steps, {time.time() - start:.0f} s)")
    return card
