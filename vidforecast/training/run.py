"""The ``train`` command's work: load the windows, train with a progress bar, write weights + card.

The recipe (:class:`TrainConfig`) is built once, by the command line, and passed in whole;
:class:`TrainRun` holds the rest (where the data are, where the outputs go, how long to run),
so that the card's recipe is exactly what shaped the weights.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from vidforecast.core.errors import InputError
from vidforecast.datasets.catalog import dataset_by_name
from vidforecast.datasets.convert import default_cache_dir
from vidforecast.forecast.model import ARCHITECTURE_NAMES, ForecastModel, architecture_of
from vidforecast.forecast.weights import save_model
from vidforecast.training.data import WindowSet, h36m_windows, load_windows
from vidforecast.training.train import TrainConfig, TrainState, task_recipe, train

# What the card says the weights forecast and which data were held out, per task.
MODEL_DESCRIPTIONS: dict[str, str] = {
    "smpl": "{name} (translation-aware: 72 SMPL axis-angle + 3 pelvis translation)",
    "h36m-expmap": "{name} (Human3.6M exp-map, 99 values: root increments + 32 joints)",
}
SPLITS: dict[str, str] = {
    "smpl": (
        "held out: Human3.6M S11; Bandai-Namco clips whose name's sha1 first byte is 0 mod 10; CMU exp-map test/ folder"
    ),
    "h36m-expmap": (
        "train: Human3.6M S1, S6, S7, S8, S9 (both 25 fps phases of the 50 fps files); "
        "validation: S11; S5 (the literature's test subject) not available"
    ),
}
DEFAULT_DATASETS = ("h36m", "bandai_namco", "cmu_expmap", "cmu_asfamc")


@dataclass(frozen=True)
class TrainRun:
    """Everything about a run that is not the recipe: inputs, outputs, resuming and the time budget.

    Kept apart from :class:`TrainConfig` because none of it changes what the weights learn from
    (``minutes`` only fits ``steps``, and the card records the steps that were taken).
    """

    cache_dir: Path | None = None  # the retargeted cache; None: ``default_cache_dir()``
    datasets: tuple[str, ...] = DEFAULT_DATASETS  # cached data sets whose train splits are used (smpl task)
    out: Path = Path("runs/2chtr_smpl_trans.safetensors")
    checkpoint: Path = Path("runs/train_checkpoint.pt")
    resume: bool = False
    minutes: float | None = None  # fit the step count to this budget
    extend_to: int | None = None  # with ``resume``: go on to this many steps in all
    h36m_dir: Path | None = None  # Human3.6M folder (S1 ... S9) for the h36m-expmap task
    init: Path | None = None  # weights to fine-tune instead of starting afresh
    quiet: bool = False  # no progress bar


def parse_shares(items: Sequence[str]) -> dict[str, float]:
    """``NAME=FRACTION`` items (``--share``, repeatable) -> {name: fraction}; one sentence for one that is not."""
    shares: dict[str, float] = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            shares[name] = float(value)
        except ValueError:
            raise InputError(None, f"--share '{item}' is not NAME=FRACTION (e.g. cmu_expmap=0.15)") from None
    return shares


def run_training(cfg: TrainConfig, run: TrainRun, console: Console) -> dict:
    """Train ``cfg`` on the data ``run`` names, write the weights and their card; returns the card.

    ``cfg`` is not changed; the card records the recipe followed (steps fitted to ``minutes``,
    extended on resume, and nothing the task does not use).
    """
    cfg = task_recipe(cfg)
    init = _init_model(cfg, run)
    windows, datasets = load_task_windows(cfg, run, console)
    console.print(
        f"training '{cfg.model}' on {len(windows.starts):,} windows from {len(windows.names):,} clips "
        f"({', '.join(datasets)}), {os.cpu_count()} CPU threads" + (", CUDA" if torch.cuda.is_available() else "")
    )
    start = time.time()
    model, state = _train_with_progress(windows, cfg, run, console, init)
    card = make_card(state.config, model, state, datasets, len(windows.starts))
    if run.init is not None:
        card["training"]["initialised_from"] = init_record(run.init)
    save_model(model, run.out, card)
    console.print(
        f"wrote {run.out} and {run.out.with_suffix('.json')} ({state.step} steps, {time.time() - start:.0f} s)"
    )
    return card


def load_task_windows(cfg: TrainConfig, run: TrainRun, console: Console) -> tuple[WindowSet, tuple[str, ...]]:
    """The task's training windows and the data sets they come from (the card's ``data``)."""
    if cfg.task == "h36m-expmap":
        if run.h36m_dir is None:
            raise InputError(None, "--task h36m-expmap needs --h36m DIR (the folder holding S1, S6, S7, S8, S9)")
        return h36m_windows(run.h36m_dir, cfg.model_config().n_frames), ("h36m",)
    return _cache_windows(cfg, run, console), run.datasets


def _cache_windows(cfg: TrainConfig, run: TrainRun, console: Console) -> WindowSet:
    """Windows of the cached train splits, drawn in ``cfg.shares``; one sentence for a split not
    built yet or shares that cannot be met, before any time is spent training."""
    cache_dir = run.cache_dir or default_cache_dir()
    files = [cache_dir / f"{name}_train.npz" for name in run.datasets]
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        raise InputError(missing[0], "does not exist; build the cache first with `vidforecast data build DATA_DIR`")
    windows = load_windows(files, cfg.model_config().n_frames)
    if cfg.shares:
        try:
            windows = windows.with_shares(cfg.shares)
        except ValueError as err:
            raise InputError(None, str(err)) from None
    console.print("batch shares: " + ", ".join(f"{n} {v:.1%}" for n, v in windows.source_shares().items()))
    if cfg.estimator_view:
        windows = windows.with_view(_estimator_view_of(windows.motion, console), cfg.estimator_view)
    return windows


def _estimator_view_of(motion: np.ndarray, console: Console, chunk: int = 4096) -> np.ndarray:
    """(F, 75) windows' frames with their poses through the estimator's joint map (translation kept),
    made once before training (about 0.4 ms a frame)."""
    from vidforecast.training.estimator_view import estimator_view

    view = motion.copy()
    console.print(f"estimator view of {len(motion):,} frames ...")
    for a in range(0, len(motion), chunk):
        view[a : a + chunk, :72] = estimator_view(motion[a : a + chunk, :72])
    return view


def _train_with_progress(
    windows: WindowSet, cfg: TrainConfig, run: TrainRun, console: Console, init: ForecastModel | None
) -> tuple[ForecastModel, TrainState]:
    """``train`` behind a progress bar whose total follows the step count as ``minutes`` fits it."""
    columns = (
        TextColumn("train"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("loss {task.fields[loss]:.4f}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, disable=run.quiet) as progress:
        bar = progress.add_task("train", total=cfg.steps, loss=float("nan"))

        def on_step(state: TrainState) -> None:
            progress.update(bar, completed=state.step, total=state.config.steps, loss=state.losses[-1])

        return train(
            windows,
            cfg,
            checkpoint=run.checkpoint,
            resume=run.resume,
            on_step=on_step,
            budget_s=run.minutes * 60 if run.minutes else None,
            extend_to=run.extend_to,
            init=init,
        )


def _init_model(cfg: TrainConfig, run: TrainRun) -> ForecastModel | None:
    """The weights ``--init`` names, checked for the recipe's configuration before any data are read."""
    if run.init is None:
        return None
    from vidforecast.forecast.weights import load_model

    model = load_model(run.init)
    if model.config != cfg.model_config():
        raise InputError(
            run.init,
            f"is a model of another configuration than --config {cfg.model} ({model.config}); --init needs one alike",
        )
    return model


def init_record(weights: Path) -> dict:
    """What a fine-tuning run started from: the file, its hash, and the training its own card records
    (with what that started from, if anything), so the whole cost of the weights can be read off the card."""
    from vidforecast.forecast.weights import read_card, sha256_of

    before = (read_card(weights) or {}).get("training", {})
    record = {"weights": Path(weights).name, "sha256": sha256_of(weights)}
    record.update({k: before[k] for k in ("steps", "seconds", "hardware", "recipe", "initialised_from") if k in before})
    return record


def make_card(
    recipe: TrainConfig, model: ForecastModel, state: TrainState, datasets: Sequence[str], n_windows: int
) -> dict:
    """The model card: what the weights forecast, the recipe followed, where and how long it ran,
    the data (with their licences) and what was held out, so the weights can be judged and reproduced."""
    last = state.losses[-100:]
    training = {
        "recipe": asdict(recipe),
        "steps": state.step,
        "seconds": round(state.seconds, 1),
        "hardware": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU threads"
        + (", CUDA" if torch.cuda.is_available() else ""),
        "final_loss_mean_last_100": round(sum(last) / max(1, len(last)), 5),
        "torch": torch.__version__,
        **({"resumed_at_step": state.resumed_at_step} if state.resumed_at_step is not None else {}),
    }
    return {
        "model": MODEL_DESCRIPTIONS[recipe.task].format(name=ARCHITECTURE_NAMES[architecture_of(model.config)]),
        "config_name": recipe.model,
        "config": asdict(model.config),
        "training": training,
        "data": {name: {"split": "train", "licence": dataset_by_name(name).licence} for name in datasets},
        "splits": SPLITS[recipe.task],
        "windows": n_windows,
    }
