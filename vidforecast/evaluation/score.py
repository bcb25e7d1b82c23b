"""``vidforecast score``: a run's forecasts against what the same run observed later (no ground truth).

The forecast made at grid time t (its last observed frame) is compared at t + h, h in
:data:`HORIZONS_S`, with the same person's observation at that grid time: the last observed frame
of the forecast made at t + h (or, where the JSON was thinned with ``--json-every``, that frame
in any later forecast's observed window). Only targets that were seen, not ``filled``, count.

Measures, per forecast and horizon:

- ``joints_2d_pct_bbox``: mean over the 24 joints of the pixel distance, in % of the person's box
  height, taken from the target frame's observed ``joints_px`` (max - min of v over the 24 joints);
- ``pelvis_3d_m``: the pelvis (joint 0 = ``translation_m``) distance, metres; ``pelvis_lateral_m``
  its lateral/vertical part (camera x, y); ``pelvis_depth_m`` its depth part (|z|);
- ``root_relative_mm``: mean over the 24 joints of the distance between the joints relative to
  their own pelvis (the pelvis adds 0, as in ``evaluate``'s MPJPE), millimetres.

Beside 2CH-TR, on the same windows and targets: zero-velocity, damped constant velocity
(:mod:`vidforecast.evaluation.baselines`, the same functions) and the least-squares line through
the 10 observed frames (:mod:`vidforecast.evaluation.line_baseline`), applied directly to the
observed joint positions, per coordinate, in metres for the 3D measures and in pixels for the 2D one. Each measure is
summarised by its median and 90th percentile over the forecasts, per person and overall.

First-frame jump: the median over forecasts of the root-relative distance (mean over joints, mm)
between the first forecast frame (40 ms) and the last observed one, beside the median observed
step (the same distance between the last two observed frames); over forecasts whose last two
observed frames were seen.

By motion: the same scores over the forecasts of people who stood still in their observation
(:func:`pelvis_motion_pct` under :data:`STILL_PCT_BOX`) and over the rest.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from rich import box
from rich.console import Console
from rich.table import Table

from vidforecast.core.errors import display_path
from vidforecast.core.wording import count
from vidforecast.evaluation.baselines import damped_constant_velocity, zero_velocity
from vidforecast.evaluation.forecast_json import PersonRun, RunForecasts, load_run, matching_person
from vidforecast.evaluation.line_baseline import least_squares_line
from vidforecast.forecast import still_gate

HORIZONS_S = (0.2, 0.4, 0.6, 0.8, 1.0)
MODELS = ("2CH-TR", "zero-velocity", "damped-const-velocity", "least-squares-line")
MEASURES = {  # key: (table label, digits)
    "joints_2d_pct_bbox": ("2D joints, % box height", 1),
    "pelvis_3d_m": ("pelvis 3D, m", 3),
    "pelvis_lateral_m": ("pelvis lateral (x, y), m", 3),
    "pelvis_depth_m": ("pelvis depth (z), m", 3),
    "root_relative_mm": ("root-relative joints, mm", 1),
}
MM_PER_M = 1000.0
# a person whose pelvis moved less than this in 400 ms (% of box height) stood still: the line under which
# `run`'s still gate holds a forecast still when the joints around the pelvis did not move either
STILL_PCT_BOX = still_gate.DEFAULT_GATE.from_pct_box


def _baseline(fn: Callable[[torch.Tensor, int], torch.Tensor], observed: np.ndarray, n_future: int) -> np.ndarray:
    """A reference forecaster of baselines.py on joint positions (K, N, 24, d) -> (K, T', 24, d)."""
    k, n, j, d = observed.shape
    out = fn(torch.from_numpy(observed.reshape(k, n, j * d)), n_future)
    return out.numpy().reshape(k, n_future, j, d)


def model_forecasts(p: PersonRun) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each model's (K, 25, 24, 3) metres and (K, 25, 24, 2) pixels forecasts of the person's windows."""
    n_future = p.forecast_m.shape[1]
    return {
        "2CH-TR": (p.forecast_m, p.forecast_px),
        "zero-velocity": (_baseline(zero_velocity, p.observed_m, n_future), p.observed_px[:, -1:].repeat(n_future, 1)),
        "damped-const-velocity": (
            _baseline(damped_constant_velocity, p.observed_m, n_future),
            _baseline(damped_constant_velocity, p.observed_px, n_future),
        ),
        "least-squares-line": (
            _baseline(least_squares_line, p.observed_m, n_future),
            _baseline(least_squares_line, p.observed_px, n_future),
        ),
    }


def _targets(p: PersonRun) -> tuple[dict[int, int], np.ndarray, np.ndarray, np.ndarray]:
    """Every grid step the person was observed at -> a row of the flattened observations, and those
    (S, 24, 3) metres, (S, 24, 2) pixels and (S,) filled flags. A step's row is the last observed frame
    of the forecast made there where there is one, else that frame in a later window."""
    n = p.observed_m.shape[1]
    steps = (p.steps[:, None] + np.arange(1 - n, 1)[None, :]).T.ravel()  # frame-major: last frames come last
    rows = {int(s): i for i, s in enumerate(steps)}  # a later row of the same step wins
    return rows, _frame_major(p.observed_m), _frame_major(p.observed_px), _frame_major(p.filled)


def _frame_major(a: np.ndarray) -> np.ndarray:
    """(K, N, ...) -> (N * K, ...), all windows' first frames first, their last frames last."""
    return np.swapaxes(a, 0, 1).reshape(-1, *a.shape[2:])


def root_relative(joints: np.ndarray) -> np.ndarray:
    return joints - joints[..., :1, :]


def _errors(pm: np.ndarray, ppx: np.ndarray, tm: np.ndarray, tpx: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample measures of predictions (B, 24, 3) m / (B, 24, 2) px against targets alike."""
    height = tpx[..., 1].max(-1) - tpx[..., 1].min(-1)
    d = pm[:, 0] - tm[:, 0]
    return {
        "joints_2d_pct_bbox": 100.0 * np.linalg.norm(ppx - tpx, axis=-1).mean(-1) / np.maximum(height, 1e-9),
        "pelvis_3d_m": np.linalg.norm(d, axis=-1),
        "pelvis_lateral_m": np.linalg.norm(d[:, :2], axis=-1),
        "pelvis_depth_m": np.abs(d[:, 2]),
        "root_relative_mm": MM_PER_M * np.linalg.norm(root_relative(pm) - root_relative(tm), axis=-1).mean(-1),
    }


def pelvis_motion_pct(p: PersonRun) -> np.ndarray:
    """(K,) how far each forecast's person moved in their observation: the pelvis pixel distance
    from the first to the last frame seen, in % of the box height, NaN where too little was seen
    (:func:`vidforecast.forecast.still_gate.pelvis_motion_pct`; ``run``'s still gate also looks at the joints'
    move around the pelvis, so a person turning in place is still here but not held)."""
    return still_gate.pelvis_motion_pct(p.observed_px, p.filled)


def person_samples(
    p: PersonRun, fps: float, keep: np.ndarray | None = None, truth: PersonRun | None = None
) -> dict[str, dict[str, list[np.ndarray]]]:
    """model -> measure -> per horizon, the errors of every forecast (of those ``keep`` selects)
    with a seen target there; the targets are ``truth``'s observations when given."""
    rows, obs_m, obs_px, obs_filled = _targets(truth or p)
    models = model_forecasts(p)
    out: dict[str, dict[str, list[np.ndarray]]] = {m: {k: [] for k in MEASURES} for m in models}
    for h in HORIZONS_S:
        ahead = int(round(h * fps))
        row = np.array([rows.get(int(s) + ahead, -1) for s in p.steps], dtype=np.int64)
        ok = (row >= 0) if keep is None else (row >= 0) & keep
        ok[ok] = ~obs_filled[row[ok]]
        target_m, target_px = obs_m[row[ok]], obs_px[row[ok]]
        for name, (fm, fpx) in models.items():
            errs = _errors(fm[ok, ahead - 1], fpx[ok, ahead - 1], target_m, target_px)
            for key, values in errs.items():
                out[name][key].append(values)
    return out


def _stat(values: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(values, q)), 5) if len(values) else None


def summarise(samples: dict[str, dict[str, list[np.ndarray]]]) -> dict:
    """model -> measure -> {"median": per horizon, "p90": per horizon}."""
    return {
        model: {
            key: {
                "median": [_stat(v, 50) for v in per_h],
                "p90": [_stat(v, 90) for v in per_h],
            }
            for key, per_h in measures.items()
        }
        for model, measures in samples.items()
    }


def first_frame_jump(p: PersonRun) -> tuple[np.ndarray, np.ndarray]:
    """(jump, observed step) in mm per forecast whose last two observed frames were seen."""
    seen = ~p.filled[:, -2:].any(-1)
    last, before = root_relative(p.observed_m[seen, -1]), root_relative(p.observed_m[seen, -2])
    first = root_relative(p.forecast_m[seen, 0])
    jump = MM_PER_M * np.linalg.norm(first - last, axis=-1).mean(-1)
    step = MM_PER_M * np.linalg.norm(last - before, axis=-1).mean(-1)
    return jump, step


def _jump_json(jumps: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    jump = np.concatenate([j for j, _ in jumps]) if jumps else np.zeros(0)
    step = np.concatenate([s for _, s in jumps]) if jumps else np.zeros(0)
    return {"median_mm": _stat(jump, 50), "observed_step_median_mm": _stat(step, 50), "forecasts": int(len(jump))}


def _pooled(per_person: list[dict[str, dict[str, list[np.ndarray]]]]) -> dict[str, dict[str, list[np.ndarray]]]:
    """The samples of all persons together, model -> measure -> per horizon."""
    return {
        m: {k: [np.concatenate([s[m][k][i] for s in per_person]) for i in range(len(HORIZONS_S))] for k in MEASURES}
        for m in MODELS
    }


def _counts(samples: dict[str, dict[str, list[np.ndarray]]]) -> list[int]:
    return [int(len(v)) for v in samples["2CH-TR"]["pelvis_3d_m"]]


def _pooled_or_empty(samples: list[dict[str, dict[str, list[np.ndarray]]]]) -> dict[str, dict[str, list[np.ndarray]]]:
    return _pooled(samples) if samples else {m: {k: [np.zeros(0)] * len(HORIZONS_S) for k in MEASURES} for m in MODELS}


def _by_motion(run: RunForecasts, truths: list[PersonRun | None]) -> dict:
    """The same scores for the forecasts of people who stood still in their observation (moved under
    ``STILL_PCT_BOX`` % of their box height) and for the rest: where a forecaster wins and loses."""
    out = {}
    motion = [pelvis_motion_pct(p) for p in run.persons]
    for group in ("still", "moving"):
        # a forecast with too little seen (NaN) is in neither group
        picks = [m < STILL_PCT_BOX if group == "still" else m >= STILL_PCT_BOX for m in motion]
        pooled = _pooled_or_empty(
            [person_samples(p, run.forecast_fps, k, t) for p, k, t in zip(run.persons, picks, truths)]
        )
        out[group] = {
            "forecasts": int(sum(k.sum() for k in picks)),
            "compared": _counts(pooled),
            "models": summarise(pooled),
        }
    return out


def score_file(path: Path, truth: Path | None = None) -> dict:
    """The scores of every forecast in a run's JSON (see the module's docstring for what is measured);
    with ``truth``, another run's JSON of the same clip, against what that run observed (the people
    matched by :func:`~vidforecast.evaluation.forecast_json.matching_person`; people without a match
    are left out): online and offline forecasts scored against one set of observations."""
    run = load_run(Path(path))
    other = load_run(Path(truth)) if truth is not None else None
    truths = [matching_person(p, other) if other else p for p in run.persons]
    unmatched = [p.id for p, t in zip(run.persons, truths) if t is None]
    run.persons = [p for p, t in zip(run.persons, truths) if t is not None]
    truths = [t for t in truths if t is not None]
    samples = [person_samples(p, run.forecast_fps, truth=t) for p, t in zip(run.persons, truths)]
    jumps = [first_frame_jump(p) for p in run.persons]
    pooled = _pooled_or_empty(samples)
    persons = [
        {
            "id": p.id,
            "forecasts": int(len(p.steps)),
            "compared": _counts(s),
            "models": summarise(s),
            "first_frame_jump": _jump_json([j]),
        }
        for p, s, j in zip(run.persons, samples, jumps)
    ]
    return {
        "file": run.path,
        "horizons_s": list(HORIZONS_S),
        "compared": _counts(pooled),
        "models": summarise(pooled),
        "first_frame_jump": _jump_json(jumps),
        "persons": persons,
        "by_motion": _by_motion(run, truths),
        "truth": str(truth) if truth is not None else None,
        "unmatched_persons": unmatched,
        "still_pct_box": STILL_PCT_BOX,
        "forecaster": run.forecaster,  # the model the "2CH-TR" entries hold (the key stays, for readers of the JSON)
    }


# how the tables name each forecaster (80 columns leave no room for the full names), explained once above them
SHORT = {
    "2CH-TR": "model",
    "zero-velocity": "zero-vel",
    "damped-const-velocity": "damped CV",
    "least-squares-line": "LS line",
}
# the measures of the per-person and still/moving tables, and their short column names
SHORT_MEASURES = {"joints_2d_pct_bbox": "2D % box", "pelvis_3d_m": "pelvis 3D m", "root_relative_mm": "root-rel mm"}


def _cell(stats: dict, i: int, digits: int) -> str:
    med, p90 = stats["median"][i], stats["p90"][i]
    return "-" if med is None else f"{med:.{digits}f} / {p90:.{digits}f}"


def _name(result: dict, model: str) -> str:
    """How a model of ``MODELS`` is named: the first is the run's own forecaster."""
    return result.get("forecaster", model) if model == MODELS[0] else model


def _table(title: str) -> Table:
    return Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False)


def _show(console: Console, table: Table) -> None:
    console.print()  # a blank line between tables: without the box's edges they would run together
    console.print(table)


def nothing_compared(result: dict) -> str | None:
    """The one sentence to say instead of tables when no forecast could be compared (else None)."""
    if any(result["compared"]):
        return None
    name = display_path(result["file"])
    if not result["persons"] and result.get("unmatched_persons"):
        return f"{name}: none of its people was found in {display_path(result['truth'])}, so there is nothing to score"
    if not result["persons"]:
        return f"{name}: holds no forecast, so there is nothing to score"
    return (
        f"{name}: no forecast has a later observation to compare with (the clip goes on for under "
        f"{HORIZONS_S[0]:g} s after its first forecast, or its people were not seen {HORIZONS_S[0]:g} to "
        f"{HORIZONS_S[-1]:g} s after their forecasts), so there is nothing to score"
    )


def print_score_tables(result: dict, console: Console | None = None) -> None:
    """What the scores are, then one table per measure (median / p90 per horizon and forecaster), the
    first-frame jump, each person's 1 s medians and the still / moving split; each table fits 80 columns."""
    console = console or Console()
    _print_legend(result, console)
    for key, (label, digits) in MEASURES.items():
        table = _table(label)
        table.add_column("ahead", justify="right", no_wrap=True)
        for model in MODELS:
            table.add_column(SHORT[model], justify="right", no_wrap=True)
        for i, h in enumerate(result["horizons_s"]):
            cells = [_cell(result["models"][model][key], i, digits) for model in MODELS]
            table.add_row(f"{h:.1f} s", *cells)
        _show(console, table)
    notes = []
    if result.get("unmatched_persons"):
        ids = ", ".join(map(str, result["unmatched_persons"]))
        notes.append(f"left out: person {ids}, not found in {display_path(result['truth'])}")
    jump = result["first_frame_jump"]
    if jump["median_mm"] is not None:
        notes.append(
            f'first-frame jump (model, root-relative; "jump mm" per person below): median {jump["median_mm"]:.1f} '
            f"mm from the last observed frame to the first forecast one, beside a median observed step of "
            f"{jump['observed_step_median_mm']:.1f} mm ({jump['forecasts']} forecasts)"
        )
    if notes:
        console.print()
    for note in notes:
        console.print(note, highlight=False)
    _print_persons(result, console)
    _print_by_motion(result, console)


def _print_legend(result: dict, console: Console) -> None:
    counts = ", ".join(str(n) for n in result["compared"])
    horizons = ", ".join(f"{h:.1f}" for h in result["horizons_s"])
    against = f"what {display_path(result['truth'])} observed" if result.get("truth") else "what it observed later"
    for line in (
        f"{display_path(result['file'])}: each forecast against {against}; a cell is the median / 90th "
        f"percentile of the error over the forecasts compared ({counts} at {horizons} s ahead).",
        f"model: {_name(result, MODELS[0])}, this run's forecaster; zero-vel: "
        "zero-velocity, the last observed pose held; damped CV: damped-const-velocity, the last step's "
        "velocity, slowing; LS line: least-squares-line, a straight line through the 10 observed frames.",
    ):
        console.print(line, highlight=False)


def _medians_at_1s(person: dict, key: str, digits: int) -> list[str]:
    values = [person["models"][m][key]["median"][-1] for m in MODELS]
    return ["-" if v is None else f"{v:.{digits}f}" for v in values]


def _print_persons(result: dict, console: Console) -> None:
    table = _table(f"per person, medians at {result['horizons_s'][-1]:.1f} s ahead")
    table.add_column("person", no_wrap=True)
    table.add_column("measure", no_wrap=True)
    for model in MODELS:
        table.add_column(SHORT[model], justify="right", no_wrap=True)
    for p in result["persons"]:
        jump = p["first_frame_jump"]["median_mm"]
        about = [str(p["id"]), count(p["forecasts"], "forecast"), f"{p['compared'][-1]} compared", ""]
        rows = [[SHORT_MEASURES[k], *_medians_at_1s(p, k, MEASURES[k][1])] for k in SHORT_MEASURES]
        rows.append(["jump mm", "-" if jump is None else f"{jump:.1f}", "", "", ""])
        for j, (person_cell, row) in enumerate(zip(about, rows)):
            table.add_row(person_cell, *row, end_section=j == len(rows) - 1)
    _show(console, table)


def _print_by_motion(result: dict, console: Console) -> None:
    """The still / moving split, medians at 0.4 and 1.0 s; a group without a forecast compared is left out."""
    still = result["still_pct_box"]
    table = _table(
        f"still (the pelvis moved under {still:g}% of the box height in 400 ms) and moving, medians at 0.4 / 1.0 s"
    )
    for name in ("group", "forecaster", *SHORT_MEASURES.values()):
        table.add_column(name, justify="left" if name in ("group", "forecaster") else "right", no_wrap=True)
    i04, i10 = result["horizons_s"].index(0.4), result["horizons_s"].index(1.0)
    for group, g in result["by_motion"].items():
        if not any(g["compared"]):
            continue
        about = [group, count(g["forecasts"], "forecast")]
        for j, model in enumerate(MODELS):
            cells = []
            for key in SHORT_MEASURES:
                at = [g["models"][model][key]["median"][i] for i in (i04, i10)]
                cells.append(" / ".join("-" if v is None else f"{v:.{MEASURES[key][1]}f}" for v in at))
            table.add_row(about[j] if j < len(about) else "", SHORT[model], *cells, end_section=model == MODELS[-1])
    _show(console, table)
