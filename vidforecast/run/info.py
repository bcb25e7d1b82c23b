"""``vidforecast info``: what is installed and found, in one screen."""

from __future__ import annotations

import platform

import torch
from rich.console import Console
from rich.table import Table

from vidforecast import __version__
from vidforecast.forecast.model import (
    ARCHITECTURE_NAMES,
    CONFIGS,
    DEFAULT_CONFIG,
    ModelConfig,
    architecture_of,
    build_model,
    count_parameters,
)
from vidforecast.forecast.weights import DEFAULT_WEIGHTS, read_card


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 60 else f"{seconds:.0f} s"


def training_summary(training: dict) -> str:
    """How the weights were trained, from the card's ``training``: every stage, following the chain of
    ``initialised_from`` (a fine-tuned card records the weights it started from, and their training), so
    that fine-tuned weights are not said to have cost only their last stage."""
    stages: list[dict] = []
    stage: object = training
    while isinstance(stage, dict) and stage:
        stages.append(stage)
        stage = stage.get("initialised_from")
    if not stages:
        return "its card records no training"
    last = stages[0]
    steps = [s.get("steps") for s in stages]
    seconds = [s.get("seconds") for s in stages]
    hardware = ", ".join(dict.fromkeys(str(s["hardware"]) for s in stages if s.get("hardware"))) or "?"
    if len(stages) <= 1:
        took = f" in {_minutes(last['seconds'])}" if last.get("seconds") is not None else ""
        return f"{last.get('steps', '?')} steps{took} on {hardware}"
    total_steps = f"{sum(s or 0 for s in steps):,}" if None not in steps else f"over {sum(s for s in steps if s):,}"
    known = [s for s in seconds if s is not None]
    total_time = f"{'' if len(known) == len(seconds) else 'over '}{_minutes(sum(known))}"
    last_took = f" in {_minutes(last['seconds'])}" if last.get("seconds") is not None else ""
    return (
        f"trained in {len(stages)} stages: {total_steps} steps in {total_time} on {hardware}, "
        f"the last {last.get('steps', '?')} steps{last_took}"
    )


def print_info(console: Console) -> None:
    console.print(
        f"vidforecast {__version__}  (python {platform.python_version()}, torch {torch.__version__}, "
        f"device {'cuda' if torch.cuda.is_available() else 'cpu'})"
    )
    table = Table(title="model configurations")
    for col in ("name", "model", "P", "N", "T'", "D", "heads", "layers", "d_ff", "parameters"):
        table.add_column(col, justify="right")
    for name, c in CONFIGS.items():
        n = count_parameters(build_model(c))
        # the siMLPe peer has blocks (one T x T layer each) where the 2CH-TR has attention layers
        shape = (
            (c.d_model, c.n_heads, f"{c.n_layers}/channel", c.d_ff)
            if isinstance(c, ModelConfig)
            else ("-", "-", c.n_blocks, "-")
        )
        table.add_row(
            name + (" (default)" if name == DEFAULT_CONFIG else ""),
            ARCHITECTURE_NAMES[architecture_of(c)],
            *(str(v) for v in (c.n_params, c.n_observed, c.n_future, *shape)),
            f"{n:,}",
        )
    console.print(table)
    if DEFAULT_WEIGHTS.exists():
        card = read_card(DEFAULT_WEIGHTS) or {}
        console.print(
            f"default weights: {DEFAULT_WEIGHTS} (config {card.get('config_name', '?')}, "
            f"{training_summary(card.get('training', {}))}; data: {', '.join(card.get('data', {}))})",
            highlight=False,
            soft_wrap=True,
        )
    else:
        console.print(f"default weights: missing ({DEFAULT_WEIGHTS})")
    from vidforecast.core.video import encoder_available
    from vidforecast.outputs.render import renderer_available

    ok, what = renderer_available()
    console.print(f"renderer: {what}" if ok else f"renderer: unavailable ({what})", highlight=False, soft_wrap=True)
    console.print(f"video encoder: {encoder_available()}", highlight=False)
    from vidforecast.inputs.blazepose import estimator_problem

    problem = estimator_problem()
    console.print(
        "pose estimator: BlazePose on the CPU (for videos without FrankMocap outputs)"
        if problem is None
        else f"pose estimator: unavailable ({problem})",
        highlight=False,
        soft_wrap=True,
    )
