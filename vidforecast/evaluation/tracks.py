"""``vidforecast score-tracks``: a MOTChallenge tracks file against MOTChallenge ground truth.

Both files are MOTChallenge text, one box a line, ``frame,id,left,top,width,height[,conf,class,
visibility | ,conf,x,y,z]`` (pixels; frames and ids integers). Ground-truth rows whose ``conf`` (the
7th value) is 0 are left out, and so are rows whose ``class`` (the 8th, MOT16/17's) is given and is
neither 1 (pedestrian) nor -1 (MOT15's "none"); the distractor classes are not handled as the
MOT16/17 devkit does (a box on a left-out row counts as a false positive). The tracks' extra
columns are not read.

Frame by frame, boxes are matched one to one (Hungarian, py-motmetrics' ``MOTAccumulator``) on the
IoU distance 1 - IoU, pairs under :data:`MIN_IOU` IoU never; a ground-truth person matched to
another track id than at its last match is an ID switch. Reported, over all frames: recall
(matched ground-truth boxes / all), precision (matched track boxes / all), ID switches, MOTA
(1 - (misses + false positives + switches) / ground-truth boxes), IDF1 (the F1 of the best
one-to-one pairing of whole ground-truth and track ids), mostly tracked / partially tracked /
mostly lost (ground-truth people matched in >= 80%, 20-80%, < 20% of their frames), and the
recall by ground-truth box height, :data:`HEIGHT_BINS` pixels.

py-motmetrics is an optional dependency (``pip install "vidforecast[tracks]"``); its
``distances.iou_matrix`` calls ``np.asfarray``, gone in NumPy 2, so :func:`iou_distances` makes
the same matrix from its ``boxiou``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

from vidforecast.core.errors import InputError
from vidforecast.core.files import not_text_error

MIN_IOU = 0.3  # a track box must overlap a ground-truth box this much (IoU) to be matched to it
HEIGHT_BINS: tuple[tuple[float, float], ...] = ((0, 40), (40, 60), (60, 80), (80, 120), (120, math.inf))
INSTALL = 'pip install "vidforecast[tracks]"'
PEDESTRIAN_CLASSES = (1, -1)  # MOT16/17's pedestrian, and MOT15's "no class"
METRICS = (  # py-motmetrics' names, as reported
    "recall",
    "precision",
    "num_switches",
    "mota",
    "idf1",
    "mostly_tracked",
    "partially_tracked",
    "mostly_lost",
    "num_objects",
    "num_predictions",
    "num_matches",
    "num_misses",
    "num_false_positives",
    "num_unique_objects",
)


@dataclass(frozen=True)
class MotBoxes:
    """The rows of a MOTChallenge file: frames (R,) and ids (R,) int64, boxes (R, 4) float64
    [left, top, width, height] pixels; ``left_out`` counts the ground-truth rows not scored."""

    frames: np.ndarray
    ids: np.ndarray
    boxes: np.ndarray
    left_out: int = 0

    def in_frame(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        keep = self.frames == frame
        return self.ids[keep], self.boxes[keep]


def _bad_line(path: Path, n: int, line: str, why: str) -> InputError:
    shown = line if len(line) <= 60 else line[:57] + "..."
    return InputError(path, f"line {n} ({shown!r}) is not a MOTChallenge row: {why}")


def read_mot(path: Path, ground_truth: bool = False) -> MotBoxes:
    """A MOTChallenge file's boxes; ``ground_truth``: leave out the rows that are not scored (see the
    module's docstring). InputError, one sentence naming the file and line, for a file that is not one."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "does not exist" if not path.exists() else "is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:  # a video given for its tracks, most often
        expected, reads = (
            ("MOTChallenge ground truth", "--gt reads a text file of frame,id,left,top,width,height,... rows (gt.txt)")
            if ground_truth
            else (
                "a MOTChallenge tracks file",
                "score-tracks reads the tracks `vidforecast run {video} --mot FILE` writes",
            )
        )
        raise not_text_error(path, expected, reads) from None
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from None
    frames, ids, boxes, left_out, seen = [], [], [], 0, set()
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        try:
            values = [float(v) for v in line.split(",")]
        except ValueError:
            raise _bad_line(path, n, line, "frame,id,left,top,width,height,... are numbers") from None
        if len(values) < 6:
            raise _bad_line(path, n, line, f"{len(values)} values, at least 6 needed (frame,id,left,top,width,height)")
        frame, pid, *xywh = values[:6]
        if not all(math.isfinite(v) for v in values[:6]):
            raise _bad_line(path, n, line, "a value is not finite")
        if frame != int(frame) or frame < 1 or pid != int(pid):
            raise _bad_line(path, n, line, "the frame (from 1) and the id must be integers")
        if xywh[2] <= 0 or xywh[3] <= 0:
            raise _bad_line(path, n, line, "the width and height must be above 0")
        if ground_truth and (
            (len(values) > 6 and values[6] == 0) or (len(values) > 7 and int(values[7]) not in PEDESTRIAN_CLASSES)
        ):
            left_out += 1
            continue
        key = (int(frame), int(pid))
        if key in seen:
            raise _bad_line(path, n, line, f"id {key[1]} has a box in frame {key[0]} already")
        seen.add(key)
        frames.append(key[0])
        ids.append(key[1])
        boxes.append(xywh)
    return MotBoxes(
        np.array(frames, dtype=np.int64),
        np.array(ids, dtype=np.int64),
        np.array(boxes, dtype=np.float64).reshape(-1, 4),
        left_out,
    )


def _motmetrics():
    try:
        import motmetrics
    except ImportError:
        raise InputError(None, f"score-tracks needs py-motmetrics, which is not installed: {INSTALL}") from None
    return motmetrics


def iou_distances(gt: np.ndarray, hyp: np.ndarray, min_iou: float = MIN_IOU) -> np.ndarray:
    """(G, H) 1 - IoU of (G, 4) and (H, 4) [left, top, width, height] boxes, NaN (never matched) where the
    IoU is under ``min_iou``: ``mm.distances.iou_matrix(gt, hyp, max_iou=1 - min_iou)``."""
    from motmetrics.distances import boxiou

    gt, hyp = np.asarray(gt, dtype=np.float64).reshape(-1, 4), np.asarray(hyp, dtype=np.float64).reshape(-1, 4)
    dist = 1.0 - boxiou(gt[:, None], hyp[None, :])
    return np.where(dist > 1.0 - min_iou, np.nan, dist).reshape(len(gt), len(hyp))


def _bin_name(lo: float, hi: float) -> str:
    return f"<{hi:g}" if lo == 0 else f">{lo:g}" if math.isinf(hi) else f"{lo:g}-{hi:g}"


def _recall_by_height(events, gt: MotBoxes) -> list[dict]:
    """Per :data:`HEIGHT_BINS`, the ground-truth boxes of that height (lo <= h < hi) and the share matched."""
    height = {(int(f), int(i)): float(b[3]) for f, i, b in zip(gt.frames, gt.ids, gt.boxes)}
    rows = events[events["Type"].isin(["MATCH", "SWITCH", "MISS"])]
    frames = rows.index.get_level_values("FrameId")
    h = np.array([height[(int(f), int(o))] for f, o in zip(frames, rows["OId"])], dtype=np.float64)
    found = (rows["Type"] != "MISS").to_numpy()
    out = []
    for lo, hi in HEIGHT_BINS:
        inside = (h >= lo) & (h < hi)
        n = int(inside.sum())
        out.append(
            {
                "bin": _bin_name(lo, hi),
                "min_px": lo,
                "max_px": None if math.isinf(hi) else hi,
                "gt_boxes": n,
                "recall": round(float(found[inside].mean()), 5) if n else None,
            }
        )
    return out


def score_boxes(gt: MotBoxes, tracks: MotBoxes, min_iou: float = MIN_IOU) -> dict:
    """The scores of ``tracks`` against ``gt`` (see the module's docstring); rates are None where undefined."""
    mm = _motmetrics()
    acc = mm.MOTAccumulator(auto_id=False)
    for frame in np.union1d(gt.frames, tracks.frames):
        gt_ids, gt_boxes = gt.in_frame(frame)
        hyp_ids, hyp_boxes = tracks.in_frame(frame)
        acc.update(gt_ids.tolist(), hyp_ids.tolist(), iou_distances(gt_boxes, hyp_boxes, min_iou), frameid=int(frame))
    summary = mm.metrics.create().compute(acc, metrics=list(METRICS), return_dataframe=False)
    values = {k: float(v) for k, v in summary.items()}
    out: dict = {
        "min_iou": min_iou,
        "frames": int(len(np.union1d(gt.frames, tracks.frames))),
        "gt_ids": int(len(np.unique(gt.ids))),
        "track_ids": int(len(np.unique(tracks.ids))),
        "gt_rows_left_out": gt.left_out,
    }
    for key in METRICS:
        v = values[key]
        if key in ("recall", "precision", "mota", "idf1"):
            out[key] = round(v, 5) if math.isfinite(v) else None
        else:
            out[key] = int(v)
    out["recall_by_height"] = _recall_by_height(acc.mot_events, gt) if len(gt.frames) else []
    return out


def score_tracks(gt_path: Path, tracks_path: Path, min_iou: float = MIN_IOU) -> dict:
    """Score the MOTChallenge tracks file ``tracks_path`` against the ground truth ``gt_path``."""
    _motmetrics()  # the missing dependency is said before the files are read
    gt = read_mot(Path(gt_path), ground_truth=True)
    tracks = read_mot(Path(tracks_path))
    if not len(gt.frames):
        raise InputError(gt_path, "holds no ground-truth box to score against")
    return {"gt": str(gt_path), "tracks": str(tracks_path), **score_boxes(gt, tracks, min_iou)}


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def print_track_tables(result: dict, console: Console | None = None) -> None:
    """The scores in one row, then the recall per ground-truth box height."""
    console = console or Console()
    table = Table(
        title=f"{result['tracks']} against {result['gt']} ({result['num_objects']} ground-truth boxes of "
        f"{result['gt_ids']} people, {result['frames']} frames, IoU >= {result['min_iou']:g})",
        box=box.SIMPLE_HEAD,
    )
    cells = {
        "recall": _pct(result["recall"]),
        "precision": _pct(result["precision"]),
        "ID switches": str(result["num_switches"]),
        "MOTA": _pct(result["mota"]),
        "IDF1": _pct(result["idf1"]),
        "mostly tracked": str(result["mostly_tracked"]),
        "partially": str(result["partially_tracked"]),
        "mostly lost": str(result["mostly_lost"]),
        "misses": str(result["num_misses"]),
        "false pos.": str(result["num_false_positives"]),
    }
    for name in cells:
        table.add_column(name, justify="right")
    table.add_row(*cells.values())
    console.print(table)
    by_height = Table(title="recall by ground-truth box height (px)", box=box.SIMPLE_HEAD)
    by_height.add_column("")
    for b in result["recall_by_height"]:
        by_height.add_column(b["bin"], justify="right")
    by_height.add_row("recall", *(_pct(b["recall"]) for b in result["recall_by_height"]))
    by_height.add_row("boxes", *(str(b["gt_boxes"]) for b in result["recall_by_height"]))
    console.print(by_height)
    if result["gt_rows_left_out"]:
        console.print(
            f"{result['gt_rows_left_out']} ground-truth rows left out (conf 0, or a class other than pedestrian)",
            highlight=False,
        )
