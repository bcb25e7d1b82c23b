"""``run --mot FILE``: the tracks as a MOTChallenge results file.

One line per person per video frame the person was detected in, sorted by frame then id::

    frame,id,left,top,width,height,conf,-1,-1,-1

``frame`` counts from 1 (MOTChallenge's convention; the JSON's ``frames`` count from 0), ``id`` is
the track id of the JSON and the video (from 0), and the box is the one the tracker linked on
(:mod:`vidforecast.tracking.tracker`): the detection's ``bbox_xywh`` in pixels, each side at least 1 px:
the estimator's box around the visible keypoints with its margin, or FrankMocap's detector box.
``conf`` is 1: the detections carry no score. The last three are MOTChallenge's unused world
coordinates.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from vidforecast.core.files import atomic_path
from vidforecast.tracking.tracker import Track

MIN_SIDE_PX = 1.0  # as the tracker clamps a degenerate box (tracking._MIN_BOX_SIDE_PX)
COLUMNS = ("frame", "id", "left", "top", "width", "height", "conf", "x", "y", "z")


def mot_rows(tracks: list[Track]) -> np.ndarray:
    """(R, 10) float64 rows of the MOTChallenge file, sorted by frame then id (frames 1-based)."""
    rows = [
        [frame + 1, tr.id, *_box(det.bbox_xywh), 1.0, -1.0, -1.0, -1.0]
        for tr in tracks
        for frame, det in zip(tr.frames, tr.detections)
    ]
    out = np.array(rows, dtype=np.float64).reshape(-1, len(COLUMNS))
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def _box(bbox_xywh: np.ndarray) -> tuple[float, float, float, float]:
    x, y, w, h = (float(v) for v in np.asarray(bbox_xywh, dtype=np.float64).reshape(4))
    return x, y, max(w, MIN_SIDE_PX), max(h, MIN_SIDE_PX)


def mot_text(tracks: list[Track]) -> str:
    """The file's text: integers for frame and id, two decimals for the box."""
    lines = [
        f"{int(r[0])},{int(r[1])},{r[2]:.2f},{r[3]:.2f},{r[4]:.2f},{r[5]:.2f},{r[6]:g},-1,-1,-1"
        for r in mot_rows(tracks)
    ]
    return "".join(line + "\n" for line in lines)


def write_mot(path: Path, tracks: list[Track]) -> None:
    """Write the tracks to ``path`` as it is (no temporary file: see :func:`mot_written`)."""
    Path(path).write_text(mot_text(tracks))


@contextlib.contextmanager
def mot_written(path: Path | None, tracks: list[Track]) -> Iterator[None]:
    """The tracks written now to a temporary file beside ``path``, renamed onto it only when the block ends
    without an error (``run``'s other outputs are made inside it, so a failed run leaves no new file);
    nothing when ``path`` is None."""
    if path is None:
        yield
        return
    with atomic_path(Path(path)) as tmp:
        write_mot(tmp, tracks)
        yield
