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
        tr = card.get("training", {})
        console.print(
            f"default weights: {DEFAULT_WEIGHTS} (config {card.get('config_name', '?')}, "
            f"{tr.get('steps', '?')} steps in {tr.get('seconds', '?')} s on {tr.get('hardware', '?')}; "
            f"data: {', '.join(card.get('data', {}))})"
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
