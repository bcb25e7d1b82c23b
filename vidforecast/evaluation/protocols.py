"""The Human3.6M benchmark protocols of the motion-forecasting literature, reproduced exactly.

Two protocols, both on one subject folder of the exp-map release (``<action>_<1,2>.txt[.xz]``,
50 fps, 99 values a frame), both at 25 fps (every second frame, ``range(0, n, 2)``), both
with windows drawn by the same seeded RNG (:mod:`.h36m_data`), and both reported at future
frames 2, 4, 8, 10, 14 and 25 (80, 160, 320, 400, 560 and 1000 ms, :mod:`.horizons`):

``"h36m-euler"`` (Jain et al. 2016 S-RNN seeds as ported by Martinez et al. 2017,
una-dinosauria/human-motion-prediction; the protocol of the 2CH-TR paper's tables):
  8 windows per action (``find_indices_srnn``), scored by the Euler-angle error of
  :func:`~.h36m_angles.euler_error`, radians.

``"h36m-3d"`` (Mao et al. 2020 "History repeats itself", wei-mao-2019/HisRepItself; Guo et al.
2023 siMLPe, dulucas/siMLPe; both ``find_indices_256``):
  256 windows per action (the same RNG and the same draws, 128 iterations instead of 4),
  scored by the 32-joint MPJPE of :func:`~.h36m_positions.mpjpe_3d`, millimetres.

This module holds the registry of the two, the forecasters they compare (2CH-TR, zero-velocity
and the least-squares line, per exp-map value), the runner and its table. Missing action files
(S7, S9 and S11 of this release lack some) are reported, never averaged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich import box
from rich.console import Console
from rich.table import Table

from vidforecast.core.errors import InputError
from vidforecast.datasets.expmap import H36M_COLUMNS
from vidforecast.evaluation.baselines import zero_velocity
from vidforecast.evaluation.h36m_angles import euler_error
from vidforecast.evaluation.h36m_data import ACTIONS, N_FUTURE, N_OBSERVED, load_subject, protocol_windows
from vidforecast.evaluation.h36m_positions import mpjpe_3d
from vidforecast.evaluation.horizons import HORIZON_FRAMES, HORIZON_INDICES, HORIZONS_MS
from vidforecast.evaluation.line_baseline import least_squares_line
from vidforecast.forecast.model import ForecastModel, ModelConfig, pad_observation
from vidforecast.forecast.weights import load_model

Forecaster = Callable[[np.ndarray], np.ndarray]
"""(W, 10, 99) observed exp-map frames -> (W, 25, 99) forecast, same layout."""

Metric = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(W, T', 99) prediction and truth -> (T',) error per future frame, mean over windows."""

FORECAST_BATCH = 256  # windows per forward pass of the model
TABLE_DIGITS = {"rad": 3, "mm": 1}  # decimals of the printed table per unit


@dataclass(frozen=True)
class ProtocolSpec:
    """What distinguishes the two protocols: how many windows, and how they are scored."""

    n_windows: int
    unit: str
    metric_name: str
    metric: Metric


# The names are those of ``vidforecast evaluate --protocol`` (its choices are checked against them in the tests).
PROTOCOLS: dict[str, ProtocolSpec] = {
    "h36m-euler": ProtocolSpec(8, "rad", "Euler-angle error", euler_error),
    "h36m-3d": ProtocolSpec(256, "mm", "MPJPE", mpjpe_3d),
}


# --------------------------------------------------------------------------------------------
# Forecasters
# --------------------------------------------------------------------------------------------


def zero_velocity_forecaster(observed: np.ndarray) -> np.ndarray:
    """(W, 10, 99) -> (W, 25, 99) float64: the last observed frame repeated (Martinez's zero-velocity).

    The same baseline as the SMPL evaluation's (:func:`~.baselines.zero_velocity`), on numpy.
    """
    observed_t = torch.as_tensor(np.asarray(observed, dtype=np.float64))
    return zero_velocity(observed_t, N_FUTURE).numpy()


def least_squares_line_forecaster(observed: np.ndarray) -> np.ndarray:
    """(W, 10, 99) -> (W, 25, 99) float64: each exp-map value's least-squares line through the 10 observed
    frames, continued (:func:`~.line_baseline.least_squares_line`, the SMPL evaluation's and ``score``'s)."""
    observed_t = torch.as_tensor(np.asarray(observed, dtype=np.float64))
    return least_squares_line(observed_t, N_FUTURE).numpy()


# The window shape of the protocols' models: a weights file of another shape is refused by name.
H36M_SHAPE = ModelConfig(n_params=H36M_COLUMNS, n_observed=N_OBSERVED, n_future=N_FUTURE)


def model_forecaster(model: ForecastModel, batch_size: int = FORECAST_BATCH) -> Forecaster:
    """Wrap a forecaster (2CH-TR or siMLPe, ``n_params = 99``) as a Forecaster.

    observed (W, 10, 99) -> float32 -> ``pad_observation`` -> ``model(x)[:, N:]`` under
    ``torch.inference_mode`` with the model in eval mode (its previous mode is restored),
    in batches of ``batch_size`` on the model's device -> (W, 25, 99) float64 numpy.
    The raw exp-map values go in and out: a model trained on normalised values needs a wrapper
    of its own.
    """
    c = model.config
    if c.n_params != H36M_COLUMNS:
        raise ValueError(f"the model has n_params={c.n_params}; the H3.6M protocols need {H36M_COLUMNS}")
    if c.n_observed != N_OBSERVED or c.n_future != N_FUTURE:
        raise ValueError(
            f"the model observes {c.n_observed} and forecasts {c.n_future} frames; "
            f"the protocols give {N_OBSERVED} and score {N_FUTURE}"
        )

    def forecast(observed: np.ndarray) -> np.ndarray:
        observed = np.asarray(observed)
        if observed.ndim != 3 or observed.shape[1:] != (N_OBSERVED, H36M_COLUMNS):
            raise ValueError(f"expected (W, {N_OBSERVED}, {H36M_COLUMNS}) observed frames, got {observed.shape}")
        device = next(model.parameters()).device
        was_training = model.training
        model.eval()
        outs = []
        try:
            with torch.inference_mode():
                for i in range(0, len(observed), batch_size):
                    x = torch.as_tensor(observed[i : i + batch_size], dtype=torch.float32, device=device)
                    y = model(pad_observation(x, c.n_future))[:, c.n_observed :]
                    outs.append(y.float().cpu().numpy())
        finally:
            model.train(was_training)
        return np.concatenate(outs).astype(np.float64)

    return forecast


def load_forecaster(weights: Path) -> Forecaster:
    """The 2CH-TR of a weights file as a Forecaster.

    Loading with the protocols' P = 99, N = 10, T' = 25 expected makes a file of another model
    (e.g. the SMPL weights, P = 75) an :class:`~vidforecast.core.errors.InputError` naming the file,
    not the ValueError of :func:`model_forecaster`.
    """
    return model_forecaster(load_model(weights, expect=H36M_SHAPE))


# --------------------------------------------------------------------------------------------
# Protocol runner and table
# --------------------------------------------------------------------------------------------


def _score_action(
    obs: np.ndarray, fut: np.ndarray, forecasters: dict[str, Forecaster], metric: Metric
) -> dict[str, list[float]]:
    """model -> error at each horizon, on one action's windows (each forecaster gets its own copy)."""
    rows: dict[str, list[float]] = {}
    for name, forecaster in forecasters.items():
        pred = np.asarray(forecaster(obs.copy()), dtype=np.float64)
        if pred.shape != fut.shape:
            raise ValueError(f"forecaster {name!r} returned {pred.shape}, expected {fut.shape}")
        rows[name] = [float(v) for v in metric(pred, fut)[list(HORIZON_INDICES)]]
    return rows


def evaluate_protocol(protocol: str, subject_dir: str | Path, forecasters: dict[str, Forecaster]) -> dict[str, Any]:
    """Run ``"h36m-euler"`` or ``"h36m-3d"`` on one subject folder for every forecaster.

    Returns a JSON-serialisable dict::

        {"protocol": str, "subject": folder name, "metric": str, "unit": "rad" | "mm",
         "n_windows": 8 | 256, "horizon_frames": [2, 4, 8, 10, 14, 25],
         "horizons_ms": [80, 160, 320, 400, 560, 1000],
         "actions": {action: {model: [6 floats]}},   # only the actions evaluated
         "mean": {model: [6 floats]},                 # mean over those actions
         "missing": [action, ...]}                    # files absent (or too short): not averaged

    A missing or empty folder, or one whose every action is too short, is an InputError.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; choose one of {sorted(PROTOCOLS)}")
    if not forecasters:
        raise ValueError("no forecasters given")
    spec = PROTOCOLS[protocol]
    data = load_subject(subject_dir)
    actions: dict[str, dict[str, list[float]]] = {}
    missing: list[str] = []
    for action in ACTIONS:
        try:
            obs, fut = protocol_windows(*data[action], spec.n_windows)
        except (KeyError, ValueError):  # files absent, or a sub-sequence too short for the windows
            missing.append(action)
            continue
        actions[action] = _score_action(obs, fut, forecasters, spec.metric)
    if not actions:
        raise InputError(subject_dir, f"has no action long enough for the {protocol} windows")
    mean = {
        name: [float(np.mean([actions[a][name][k] for a in actions])) for k in range(len(HORIZON_INDICES))]
        for name in forecasters
    }
    return {
        "protocol": str(protocol),
        "subject": Path(subject_dir).name,
        "metric": spec.metric_name,
        "unit": spec.unit,
        "n_windows": spec.n_windows,
        "horizon_frames": list(HORIZON_FRAMES),
        "horizons_ms": list(HORIZONS_MS),
        "actions": actions,
        "mean": mean,
        "missing": missing,
    }


def _add_block(table: Table, label: str, rows: dict[str, list[float]], digits: int, end_section: bool) -> None:
    """One action's rows (one per model), the best value of each column in bold when models compete."""
    names = list(rows)
    best = [min(column) for column in zip(*rows.values())]
    for i, name in enumerate(names):
        cells = []
        for k, v in enumerate(rows[name]):
            text = f"{v:.{digits}f}"
            cells.append(f"[bold]{text}[/bold]" if len(names) > 1 and v == best[k] else text)
        table.add_row(label.upper() if i == 0 else "", name, *cells, end_section=end_section and i == len(names) - 1)


def print_table(result: dict[str, Any], console: Console | None = None) -> None:
    """Print an :func:`evaluate_protocol` result as a rich table, in the layout of the 2CH-TR
    paper's tables: one row per model per action, one column per horizon (ms), the best value
    of each column of an action in bold; then the mean over the evaluated actions, and the
    missing actions named under the table.
    """
    console = console or Console()
    digits = TABLE_DIGITS.get(result.get("unit", ""), TABLE_DIGITS["mm"])
    title = (
        f"{result['protocol']}: {result.get('metric', '')} ({result.get('unit', '')}) on "
        f"{result['subject']}, {result.get('n_windows', '?')} windows per action"
    )
    table = Table(title=title, box=box.SIMPLE_HEAD)
    table.add_column("action", no_wrap=True)
    table.add_column("model", no_wrap=True)
    for ms in result["horizons_ms"]:
        table.add_column(f"{ms}", justify="right")
    for action, rows in result["actions"].items():
        _add_block(table, action, rows, digits, end_section=True)
    if result["actions"]:
        _add_block(table, "mean", result["mean"], digits, end_section=False)
    console.print(table)
    if result["missing"]:
        console.print(f"missing (not averaged): {', '.join(result['missing'])}")
