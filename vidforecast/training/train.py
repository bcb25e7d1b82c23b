"""``vidforecast train``: fit the 2CH-TR on the retargeted cache, with occlusion augmentation."""

from __future__ import annotations

import json
import math
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.core.torch_rotations import continuous_expmap
from vidforecast.forecast.model import CONFIGS, ForecastConfig, ForecastModel, ModelConfig, build_model, pad_observation
from vidforecast.forecast.predict import prepare, recover
from vidforecast.geometry.canonical import to_canonical
from vidforecast.training.augment import EstimatorNoise, estimator_like, hold_still
from vidforecast.training.data import WindowSet
from vidforecast.training.masks import expand_mask, time_consistent_mask, whole_prefix_mask

TASK_PARAMS = {"smpl": 75, "h36m-expmap": 99}  # the tasks and the values a frame each forecasts
TASK_EXPMAP_COLUMNS = {"smpl": (0, 72), "h36m-expmap": (3, 99)}  # where each task's exp-map triples are


@dataclass
class TrainConfig:
    """Recipe. ``steps`` of Adam with warm-up then cosine decay; occlusion on a share of batches."""

    model: str = "small"
    task: str = "smpl"  # "smpl": SMPL pose + translation (75); "h36m-expmap": Human3.6M's raw 99 values
    steps: int = 20000
    batch: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup: int = 500
    seed: int = 0
    occlusion_share: float = 0.5  # of samples; half time-consistent, half whole-prefix
    occlusion_ratio: tuple[float, float] = (0.2, 0.8)
    # of the occluded samples, those fed the model's own recovery (``forecast.recover``, no
    # gradient) instead of the interpolated prefix: the second pass of inference-time recovery
    recovered_share: float = 0.5
    missing_weight: float = 1.0  # extra L1 on the reconstruction of the missing values
    shares: dict[str, float] = field(default_factory=dict)  # data set -> share of each batch
    mirror: bool = True
    # estimator- and camera-like corruption of a share of the windows (``augment.estimator_like``)
    noise: EstimatorNoise = field(default_factory=EstimatorNoise)
    joint_loss_weight: float = 1.0  # metres of joint error vs radians/metres of parameter error
    recon_weight: float = 0.5  # the observed rows: the reconstruction used for occlusion recovery
    checkpoint_every: int = 1000
    threads: int = 0  # 0: all cores
    # the 2CH-TR reads (and the loss compares) exp-maps without their jumps (ModelConfig.expmap_columns)
    continuous_expmap: bool = False
    # each SMPL window played at a rate drawn log-uniformly from (lo, hi) (``WindowSet.sample``)
    speed: tuple[float, float] = (1.0, 1.0)
    # share of the SMPL windows whose poses are seen through the CPU estimator's joint map, input and
    # target alike (``estimator_view``)
    estimator_view: float = 0.0

    def __post_init__(self) -> None:
        """Catch a wrong model or task name when the recipe is made, not later as a KeyError; both
        are kept as plain strings (an Enum member is accepted), so the card's recipe reads as before."""
        self.model = str(getattr(self.model, "value", self.model))
        self.task = str(getattr(self.task, "value", self.task))
        if self.model not in CONFIGS:
            raise ValueError(f"unknown model configuration '{self.model}': use {', '.join(CONFIGS)}")
        if self.task not in TASK_PARAMS:
            raise ValueError(f"unknown task '{self.task}': use {', '.join(TASK_PARAMS)}")
        self.model_config()  # a recipe the model cannot follow is refused here
        self.speed = (float(self.speed[0]), float(self.speed[1]))
        if not 0 < self.speed[0] <= self.speed[1]:
            raise InputError(None, f"--speed must be LO,HI with 0 < LO <= HI, not {self.speed[0]:g},{self.speed[1]:g}")
        if not 0 <= self.estimator_view <= 1:
            raise InputError(None, f"--estimator-view must be a share in [0, 1], not {self.estimator_view:g}")
        if self.estimator_view and (self.task != "smpl" or self.speed != (1.0, 1.0)):
            raise InputError(None, "--estimator-view is for the smpl task at normal speed (--speed 1,1)")
        if self.speed != (1.0, 1.0) and self.task != "smpl":
            raise InputError(None, "--speed is for the smpl task (Human3.6M's root channels are per-frame increments)")

    def model_config(self) -> ForecastConfig:
        config = replace(CONFIGS[self.model], n_params=TASK_PARAMS[self.task])
        if self.continuous_expmap:
            if not isinstance(config, ModelConfig):  # a combination of options: the user's one sentence
                raise InputError(
                    None, f"--continuous-expmap is a 2CH-TR option; --config {self.model} does not take it"
                )
            config = replace(config, expmap_columns=TASK_EXPMAP_COLUMNS[self.task])
        return config


def task_recipe(cfg: TrainConfig) -> TrainConfig:
    """The recipe as the task uses it. Exp-map windows are never occluded nor corrupted
    (``make_expmap_batch``) and come from Human3.6M alone, so their card records no occlusion, no
    estimator noise and no batch shares."""
    if cfg.task == "h36m-expmap":
        return replace(cfg, occlusion_share=0.0, shares={}, noise=replace(cfg.noise, share=0.0, still_share=0.0))
    return cfg


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up, then cosine decay reaching zero at ``cfg.steps``: the schedule spans the run
    exactly, so a step count fitted to ``--minutes`` or extended on resume re-spans it."""
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    progress = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return cfg.lr * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))


def joints_of(x: Tensor) -> Tensor:
    """(..., 75) -> (..., 24, 3) joint positions in metres (root at the translation)."""
    return smpl.forward_kinematics(x[..., :72], x[..., 72:75]).joints_m


def make_batch(
    windows: WindowSet,
    cfg: TrainConfig,
    mc: ForecastConfig,
    rng: np.random.Generator,
    model: ForecastModel | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Model input (B, T, 75), target (B, T, 75), both canonical, and the prefix's missing values
    (B, N, 75); the prefix occluded on a share of samples, some of them recovered by ``model``."""
    world = torch.from_numpy(windows.sample(cfg.batch, rng, cfg.mirror, cfg.speed))
    if cfg.noise.share or cfg.noise.still_share:
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        world = hold_still(world, mc.n_observed, cfg.noise.still_share, gen)
        noisy, world = estimator_like(world, mc.n_observed, cfg.noise, gen)
        observed = noisy[:, : mc.n_observed]
    else:
        observed = world[:, : mc.n_observed]
    n_occ = int(round(cfg.batch * cfg.occlusion_share))
    missing = torch.zeros_like(observed, dtype=torch.bool)
    if n_occ:
        ratio = rng.uniform(*cfg.occlusion_ratio, size=n_occ)
        half = n_occ // 2
        m = np.concatenate(
            [
                time_consistent_mask(half, mc.n_observed, ratio[:half], rng),
                whole_prefix_mask(n_occ - half, mc.n_observed, ratio[half:], rng),
            ]
        )
        missing[-n_occ:] = expand_mask(torch.from_numpy(m))
        n_rec = int(round(n_occ * cfg.recovered_share)) if model is not None else 0
        if n_rec and model is not None:
            was_training = model.training
            model.eval()
            observed = observed.clone()
            dev = next(model.parameters()).device
            observed[-n_rec:] = recover(model, observed[-n_rec:].to(dev), missing[-n_rec:].to(dev)).cpu()
            missing[-n_rec:] = False  # the second pass sees a complete (recovered) prefix
            model.train(was_training)
    prep = prepare(observed, mc.n_future, missing)
    target = to_canonical(world, prep.frame)
    return prep.x, target, missing


def make_expmap_batch(
    windows: WindowSet, cfg: TrainConfig, mc: ForecastConfig, rng: np.random.Generator
) -> tuple[Tensor, Tensor, None]:
    """Human3.6M exp-map windows as they are (the root channels are already per-frame increments),
    half of them mirrored with ``cfg.mirror``."""
    x = torch.from_numpy(windows.sample(cfg.batch, rng, cfg.mirror))
    return pad_observation(x[:, : mc.n_observed], mc.n_future), x, None


def param_loss(pred: Tensor, target: Tensor, cfg: TrainConfig, n_observed: int) -> Tensor:
    """L1 on the parameters, the observed rows (the reconstruction) down-weighted."""
    l1 = (pred - target).abs().mean(dim=(0, 2))
    weights = torch.ones_like(l1)
    weights[:n_observed] = cfg.recon_weight
    return (l1 * weights).sum() / weights.sum()


def loss_fn(pred: Tensor, target: Tensor, cfg: TrainConfig, n_observed: int, missing: Tensor | None = None) -> Tensor:
    """Parameter L1 (+ L1 on the reconstruction of missing values) + mean joint distance on the
    forecast rows (SMPL task)."""
    loss = param_loss(pred, target, cfg, n_observed)
    if missing is not None and missing.any():
        err = (pred[:, :n_observed] - target[:, :n_observed]).abs()
        loss = loss + cfg.missing_weight * err[missing].mean()
    if cfg.task == "h36m-expmap":
        return loss
    fut_p, fut_t = pred[:, n_observed:], target[:, n_observed:]
    joints = (joints_of(fut_p) - joints_of(fut_t)).norm(dim=-1).mean()
    return loss + cfg.joint_loss_weight * joints


@dataclass
class TrainState:
    """Progress of a run; ``config`` is the recipe actually followed (``train`` fits or extends the
    step count on a copy, never on its caller's config), which is what the model card records."""

    config: TrainConfig
    step: int = 0
    losses: list[float] = field(default_factory=list)
    seconds: float = 0.0
    resumed_at_step: int | None = None  # the step the latest --resume started from


def train(
    windows: WindowSet,
    cfg: TrainConfig,
    checkpoint: Path | None = None,
    resume: bool = False,
    on_step: Callable[[TrainState], None] | None = None,
    device: str | None = None,
    budget_s: float | None = None,
    extend_to: int | None = None,
    init: ForecastModel | None = None,
) -> tuple[ForecastModel, TrainState]:
    """Train; checkpoints (torch state, our own file) every ``checkpoint_every`` steps for ``--resume``.

    With ``budget_s`` the step count is fitted to the time budget after the first 50 steps
    (the learning-rate schedule then spans exactly the steps that fit). ``extend_to`` (with
    ``resume``) continues a run to that many steps in all: the cosine schedule is re-spanned
    over the new total, a warm restart when the old run had finished, so training can go on
    across sessions. ``init`` (a model of the recipe's configuration) starts from its weights
    instead of a fresh initialisation: a fine-tuning run, with its own optimiser and schedule.
    ``cfg`` is not changed: the effective recipe is ``state.config``.
    """
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    torch.set_num_threads(cfg.threads or os.cpu_count() or 1)
    torch.manual_seed(cfg.seed)
    mc = cfg.model_config()
    model = build_model(mc).to(device)
    if init is not None:
        if init.config != mc:
            raise ValueError(f"--init weights are of another configuration ({init.config}) than the recipe's ({mc})")
        model.load_state_dict(init.state_dict())
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    rng = np.random.default_rng(cfg.seed)
    state = TrainState(config=cfg)
    if resume and checkpoint is not None and checkpoint.exists():
        state = _resume(checkpoint, model, opt, rng, cfg, device, extend_to)
        cfg, budget_s = state.config, None
    model.train()
    start = time.perf_counter() - state.seconds
    while state.step < cfg.steps:
        state.losses.append(_step(state.step, model, opt, windows, cfg, mc, rng, device))
        state.step += 1
        state.seconds = time.perf_counter() - start
        if budget_s is not None and state.step == 50:
            state.config = cfg = replace(cfg, steps=max(51, min(cfg.steps, int(budget_s * 50 / state.seconds))))
        if on_step:
            on_step(state)
        if checkpoint is not None and (state.step % cfg.checkpoint_every == 0 or state.step == cfg.steps):
            _save_checkpoint(checkpoint, model, opt, state, rng, cfg)
    model.eval()
    return model, state


def _step(
    step: int,
    model: ForecastModel,
    opt: torch.optim.Optimizer,
    windows: WindowSet,
    cfg: TrainConfig,
    mc: ForecastConfig,
    rng: np.random.Generator,
    device: str,
) -> float:
    """One optimiser step at the scheduled learning rate (gradients clipped to norm 1); its loss."""
    for group in opt.param_groups:
        group["lr"] = lr_at(step, cfg)
    if cfg.task == "h36m-expmap":
        x, target, missing = make_expmap_batch(windows, cfg, mc, rng)
    else:
        x, target, missing = make_batch(windows, cfg, mc, rng, model)
    if isinstance(mc, ModelConfig) and mc.expmap_columns is not None:  # the loss in the representation the model writes
        target = continuous_expmap(target, *mc.expmap_columns)
    loss = loss_fn(
        model(x.to(device)), target.to(device), cfg, mc.n_observed, None if missing is None else missing.to(device)
    )
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
    opt.step()
    return float(loss.detach())


def _resume(
    path: Path,
    model: ForecastModel,
    opt: torch.optim.Optimizer,
    rng: np.random.Generator,
    cfg: TrainConfig,
    device: str,
    extend_to: int | None,
) -> TrainState:
    """Restore weights, optimiser, sampling state and progress from a checkpoint. The run goes on to
    the checkpoint's step count (or ``extend_to``), whatever ``cfg.steps`` says, so a resumed run
    keeps the schedule it started with."""
    # a checkpoint is data: torch's weights-only unpickler builds tensors and plain containers and
    # refuses anything that names a function; the rest of the state is JSON
    try:
        saved = torch.load(path, map_location=device, weights_only=True)
        meta = json.loads(saved["meta"])
    except (pickle.UnpicklingError, RuntimeError, ValueError, KeyError, TypeError, EOFError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(path, f"is not a checkpoint this tool wrote, so --resume cannot use it ({first})") from None
    model.load_state_dict(saved["model"])
    opt.load_state_dict(saved["optimizer"])
    rng.bit_generator.state = meta["rng"]
    progress = {k: v for k, v in meta["state"].items() if k != "config"}
    steps = max(meta["config"]["steps"], extend_to or 0)
    return replace(TrainState(config=replace(cfg, steps=steps), **progress), resumed_at_step=progress["step"])


def _save_checkpoint(
    path: Path,
    model: ForecastModel,
    opt: torch.optim.Optimizer,
    state: TrainState,
    rng: np.random.Generator,
    cfg: TrainConfig,
) -> None:
    """Write to a temporary file, then rename: a run killed mid-write still has its last checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    progress = {f.name: getattr(state, f.name) for f in fields(state) if f.name != "config"}
    meta = {"state": progress, "rng": rng.bit_generator.state, "config": asdict(cfg)}
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "meta": json.dumps(meta)}, tmp)
    os.replace(tmp, path)
