"""``vidforecast score FORECASTS.json --gt gt.txt``: each forecast pelvis against where the person
really was, from MOTChallenge ground-truth boxes (a synthetic crowd's, or an annotated clip's).

A forecast made at grid time t follows the ground-truth person whose box holds its last observed
pelvis (the nearest box centre, in box heights, where boxes overlap). At t + h, h in
:data:`~vidforecast.evaluation.score.HORIZONS_S`, its pelvis pixel is compared with that person's
box centre in the video frame nearest t + h, where the box is to be found (``conf`` 1), in % of
the box's height; the box centre is not the pelvis, but the offset is the same for every forecaster.

Beside 2CH-TR, the same baselines as ``score`` on the same observed pixels (zero-velocity, damped
constant velocity, the least-squares line), and ``line on the true boxes``: the least-squares line
through the true box centres at the 10 observed times, which says how predictable the people are.
Forecasts are split by the true motion over their observation: the box centre moving at most
:data:`STILL_PCT_BOX` % of the box height is standing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vidforecast.core.errors import InputError
from vidforecast.evaluation.boxes import FrameTruth, read_mot
from vidforecast.evaluation.forecast_json import PersonRun, RunForecasts, load_run
from vidforecast.evaluation.line_baseline import least_squares_line
from vidforecast.evaluation.score import HORIZONS_S, STILL_PCT_BOX, model_forecasts

TRUE_LINE = "line on the true boxes"


def _centres(truth: FrameTruth) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) box centres and (N,) heights, pixels."""
    b = truth.boxes
    return b[:, :2] + b[:, 2:] / 2.0, b[:, 3]


def person_at(truth: FrameTruth | None, point_px: np.ndarray) -> int | None:
    """The id of the ground-truth box holding ``point_px`` (the nearest centre, in box heights), or None."""
    if truth is None or not len(truth.ids):
        return None
    b = truth.boxes
    inside = (
        (b[:, 0] <= point_px[0])
        & (point_px[0] <= b[:, 0] + b[:, 2])
        & (b[:, 1] <= point_px[1])
        & (point_px[1] <= b[:, 1] + b[:, 3])
    )
    if not inside.any():
        return None
    centres, heights = _centres(truth)
    distance = np.linalg.norm(centres - point_px, axis=1) / np.maximum(heights, 1.0)
    return int(truth.ids[np.where(inside, distance, np.inf).argmin()])


def _box_of(truth: dict[int, FrameTruth], frame: int, person: int) -> tuple[np.ndarray, float] | None:
    """The centre and height of ``person``'s box in ``frame`` where it is to be found, else None."""
    t = truth.get(frame)
    if t is None:
        return None
    hit = np.flatnonzero((t.ids == person) & t.care)
    if not len(hit):
        return None
    centres, heights = _centres(t)
    return centres[hit[0]], float(heights[hit[0]])


def person_errors(p: PersonRun, truth: dict[int, FrameTruth], video_fps: float, grid_fps: float) -> dict:
    """{"errors": {model: (H, K) errors in % of box height, NaN where there is no target}, "still": (K,)
    1.0 standing, 0.0 moving, NaN unknown} for one person's K forecasts."""
    pelvis = {m: px[:, :, 0] for m, (_, px) in model_forecasts(p).items()}  # (K, 25, 2) each
    n_obs = p.observed_px.shape[1]
    k_total = len(p.steps)
    errors = {m: np.full((len(HORIZONS_S), k_total), np.nan) for m in [*pelvis, TRUE_LINE]}
    still = np.full(k_total, np.nan)

    def frame_of(time_s: float) -> int:  # the video frame nearest a time
        return int(round(time_s * video_fps))

    for k, step in enumerate(p.steps):
        t = step / grid_fps
        gt_id = person_at(truth.get(frame_of(t)), p.observed_px[k, -1, 0])
        if gt_id is None:
            continue
        seen = [_box_of(truth, frame_of(t - (n_obs - 1 - i) / grid_fps), gt_id) for i in range(n_obs)]
        boxes = [s for s in seen if s is not None]
        true_line = None
        if len(boxes) == n_obs:
            centres = np.stack([c for c, _ in boxes])  # (N, 2)
            moved = np.linalg.norm(centres[-1] - centres[0]) / boxes[-1][1] * 100.0
            still[k] = float(moved <= STILL_PCT_BOX)
            future = least_squares_line(torch.from_numpy(centres[None]), pelvis["2CH-TR"].shape[1])
            true_line = future[0].numpy()
        for i, h in enumerate(HORIZONS_S):
            target = _box_of(truth, frame_of(t + h), gt_id)
            if target is None:
                continue
            centre, height = target
            row = int(round(h * grid_fps)) - 1
            for m, px in pelvis.items():
                errors[m][i, k] = np.linalg.norm(px[k, row] - centre) / height * 100.0
            if true_line is not None:
                errors[TRUE_LINE][i, k] = np.linalg.norm(true_line[row] - centre) / height * 100.0
    return {"errors": errors, "still": still}


def _medians(errors: dict[str, list[np.ndarray]], keep: np.ndarray | None) -> dict:
    out = {}
    for m, parts in errors.items():
        e = np.concatenate(parts, axis=1) if parts else np.zeros((len(HORIZONS_S), 0))
        if keep is not None:
            e = e[:, keep]
        out[m] = [None if not np.isfinite(row).any() else round(float(np.nanmedian(row)), 2) for row in e]
        out[m + " (compared)"] = [int(np.isfinite(row).sum()) for row in e]
    return out


def score_against_boxes(forecasts: Path, gt: Path) -> dict:
    """Medians of every forecaster's pelvis error (% box height) at each horizon, overall and for
    the people standing and moving (see the module's docstring)."""
    run: RunForecasts = load_run(Path(forecasts))
    if run.video_fps is None:
        raise InputError(forecasts, "holds no video frame rate, so its forecasts cannot meet the ground truth's frames")
    try:
        truth = read_mot(gt)
    except (OSError, ValueError) as err:
        raise InputError(
            gt, f"is not a MOTChallenge ground-truth file (frame,id,left,top,width,height,conf): {err}"
        ) from None
    per = [person_errors(p, truth, run.video_fps, run.forecast_fps) for p in run.persons]
    errors = {m: [r["errors"][m] for r in per] for m in (per[0]["errors"] if per else {})}
    still = np.concatenate([r["still"] for r in per]) if per else np.zeros(0)
    return {
        "forecasts": str(forecasts),
        "gt": str(gt),
        "horizons_s": list(HORIZONS_S),
        "forecaster": run.forecaster,
        "still_pct_box": STILL_PCT_BOX,
        "all": _medians(errors, None),
        "standing": _medians(errors, still == 1.0),
        "moving": _medians(errors, still == 0.0),
    }


def print_truth_tables(result: dict, console) -> None:
    """One table per split: the forecasters' median pelvis error, % of box height, by horizon."""
    from rich import box
    from rich.table import Table

    for split in ("all", "moving", "standing"):
        medians = result[split]
        models = [m for m in medians if not m.endswith("(compared)")]
        n = medians[models[0] + " (compared)"] if models else []
        title = (
            f"{split}: pelvis against the true box centre, median % of box height ({', '.join(map(str, n))} compared)"
        )
        table = Table(title=title, box=box.SIMPLE, title_justify="left")
        table.add_column("forecaster")
        for h in result["horizons_s"]:
            table.add_column(f"{h:g} s", justify="right")
        for m in models:
            name = result["forecaster"] if m == "2CH-TR" else m
            table.add_row(name, *("-" if v is None else f"{v:.1f}" for v in medians[m]))
        console.print(table)
