"""Read FrankMocap's per-frame prediction pickles (``--save_pred_pkl``) safely.

FrankMocap (facebookresearch/frankmocap) writes ``<out_dir>/mocap/<name>_prediction_result.pkl``
for every frame in which it found at least one person (``mocap_utils/demo_utils.py``
``save_pred_to_pkl``). The files are pickles; they are read here with
:mod:`vidforecast.inputs.safe_pickle`, which refuses anything but plain containers and numpy arrays,
so a malicious file cannot run code. See ``docs/frankmocap_format.md`` for the layout.

People are NOT tracked: FrankMocap re-sorts them by bbox area every frame, so a detection's
position in its frame's list is not an identity.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.core.wording import count
from vidforecast.inputs.frankmocap_values import (
    MAX_AA,
    MAX_BETA,
    MAX_CROP,
    MAX_PX,
    RATIO_RANGE,
    SCALE_RANGE,
    checked_array,
    checked_scalar,
    type_name,
)
from vidforecast.inputs.safe_pickle import load_pickle

SUFFIX = "_prediction_result.pkl"
N_BODY_JOINTS_IMG = 49
_INDEX_NAME = re.compile(r"^(?:scene_)?(\d+)$")
NEEDS_BODY = "vidforecast needs body outputs (run demo.demo_bodymocap or demo.demo_frankmocap with --save_pred_pkl)"
HAND_PROBLEM = f"is a FrankMocap hand-demo output (hands only); {NEEDS_BODY}"


@dataclass
class Detection:
    """One person in one frame, as FrankMocap wrote it.

    bbox_xywh: (4,) float64, the detector's box [x, y, w, h] in original-image pixels.
    pose_aa: (72,) float32 SMPL axis-angle (radians), 24 joints x 3, global orientation first,
        in the camera frame (x right, y down, z forward) as seen through the crop. Frank demo
        (SMPL-X body): joints 22 and 23 carry no meaning, wrists 20 and 21 come from the hands.
    betas: (10,) float32 SMPL shape coefficients.
    camera_wp: (3,) float64 weak-perspective camera [s, tx, ty] of the 224x224 crop
        (crop-normalised units: a body point X in metres lands at crop coords s*X[:2] + [tx, ty]
        in [-1, 1]).
    bbox_top_left: (2,) float64 the crop's top-left corner in original-image pixels.
    bbox_scale_ratio: 224 / crop side in pixels.
    joints_img: (49, 3) float64 joints in original-image pixels (x, y; z only scaled), from
        ``pred_joints_img`` (body demo, and frank demo with optimisation-based integration) or
        ``pred_body_joints_img`` (frank demo, copy-paste integration); None if neither is there.
    """

    bbox_xywh: np.ndarray
    pose_aa: np.ndarray
    betas: np.ndarray
    camera_wp: np.ndarray
    bbox_top_left: np.ndarray
    bbox_scale_ratio: float
    joints_img: np.ndarray | None


@dataclass
class MocapFrames:
    """A folder of FrankMocap predictions.

    folder: the folder read.
    n_frames_hint: the video's frame count when the caller gave it, else None (frames after the
        last detection leave no file, so the folder alone cannot tell).
    frames: video frame index -> detections, in index order. Frames with no file are absent; a
        file whose every entry is None (regression failed) gives an empty list.
    skipped: (file name, reason) for single files that could not be used; each such frame is
        treated as a frame without detections.
    demo_type: 'body' (demo_bodymocap) or 'frank' (demo_frankmocap).
    """

    folder: Path
    n_frames_hint: int | None
    frames: dict[int, list[Detection]]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    demo_type: str = "body"


def has_predictions(folder: Path) -> bool:
    """Whether ``folder`` is a folder holding FrankMocap prediction files."""
    try:
        return folder.is_dir() and any(p.name.endswith(SUFFIX) for p in folder.iterdir())
    except OSError:
        return False


# People one frame may hold: FrankMocap's detector finds a few; the tracker's link costs grow with the square
MAX_PEOPLE_PER_FRAME = 64


def _natural_key(name: str) -> list:
    return [int(part) if part.isdecimal() else part for part in re.split(r"(\d+)", name)]  # '²' is a digit


def _frame_indices(files: list[Path]) -> tuple[dict[Path, int], bool]:
    """Each file's video frame index, and whether the names carried the indices."""
    names = {f: f.name[: -len(SUFFIX)] for f in files}
    matches = {f: _INDEX_NAME.match(n) for f, n in names.items()}
    indices = {f: int(m.group(1)) for f, m in matches.items() if m}
    if len(indices) == len(matches):
        return indices, True
    numbered = next((f for f, m in matches.items() if m), None)
    if numbered is not None:  # numbering all by sorted name would shift the numbered files' frames
        other = next(f for f, m in matches.items() if not m)
        raise InputError(
            numbered.parent,
            f"mixes frame-numbered file names ({numbered.name}) with others ({other.name}), so which frame "
            "each file is for is unknown; keep one run per folder",
        )
    ordered = sorted(files, key=lambda f: _natural_key(names[f]))
    return {f: i for i, f in enumerate(ordered)}, False


# the person dict's arrays: key -> (the shapes accepted, dtype, largest magnitude)
_FIELDS = {
    "pred_body_pose": (((1, 72), (72,)), np.float32, MAX_AA),
    "pred_betas": (((1, 10), (10,)), np.float32, MAX_BETA),
    "pred_camera": (((3,), (1, 3)), np.float64, MAX_CROP),
    "bbox_top_left": (((2,), (1, 2)), np.float64, MAX_PX),
}


def _detection(path: Path, k: int, person: Any, bbox: Any) -> Detection:
    where = f"pred_output_list[{k}]"
    if not isinstance(person, dict):
        raise InputError(path, f"has {type_name(person)} in {where} where a person's dict belongs")
    for key in (*_FIELDS, "bbox_scale_ratio"):
        if key not in person:
            raise InputError(path, f"has no '{key}' in {where}")
    box = checked_array(path, f"body_bbox_list[{k}]", bbox, ((4,), (1, 4)), np.float64, MAX_PX)
    if box[2] < 0 or box[3] < 0:
        raise InputError(path, f"has a box of negative size in body_bbox_list[{k}] ({box[2]:g} x {box[3]:g} px)")
    arrays = {key: checked_array(path, f"{where}['{key}']", person[key], *spec) for key, spec in _FIELDS.items()}
    checked_scalar(path, f"weak-perspective scale s in {where}['pred_camera']", arrays["pred_camera"][0], SCALE_RANGE)
    joints_key = next((key for key in ("pred_body_joints_img", "pred_joints_img") if key in person), None)
    joints = None
    if joints_key is not None and person[joints_key] is not None:
        joints = checked_array(
            path, f"{where}['{joints_key}']", person[joints_key], ((N_BODY_JOINTS_IMG, 3),), np.float64, MAX_PX
        )
    return Detection(
        bbox_xywh=box,
        pose_aa=arrays["pred_body_pose"],
        betas=arrays["pred_betas"],
        camera_wp=arrays["pred_camera"],
        bbox_top_left=arrays["bbox_top_left"],
        bbox_scale_ratio=checked_scalar(path, f"{where}['bbox_scale_ratio']", person["bbox_scale_ratio"], RATIO_RANGE),
        joints_img=joints,
    )


def read_frame_file(path: Path) -> tuple[str, list[Detection]]:
    """(demo type, detections) of one ``*_prediction_result.pkl``; InputError naming it if unusable, and no other
    error: the file is untrusted, and one bad frame must be skipped, never abort the run."""
    path = Path(path)
    try:
        return frame_contents(path, load_pickle(path))
    except InputError:
        raise
    except Exception as err:  # a value no check above foresaw; its message is kept short, and never a repr of it
        text = err.args[0][:200] if err.args and isinstance(err.args[0], str) else "no detail"
        raise InputError(path, f"holds values that cannot be used ({type(err).__name__}: {text})") from None


def frame_contents(path: Path, data: Any) -> tuple[str, list[Detection]]:
    """What :func:`read_frame_file` returns, from the unpickled ``data`` (``path``: where it came from, for
    the sentences): each field checked before it is used."""
    if not isinstance(data, dict):
        raise InputError(path, f"holds {type_name(data)}, not the dict a FrankMocap prediction file holds")
    if "pred_output_list" not in data:
        raise InputError(path, "has no 'pred_output_list', so it is not a FrankMocap prediction file")
    demo_type = data.get("demo_type")
    if not isinstance(demo_type, (str, type(None))):  # an array would compare elementwise, a list print endlessly
        raise InputError(path, f"has {type_name(demo_type)} as demo_type where 'body' or 'frank' belongs")
    outputs = data["pred_output_list"]
    if not isinstance(outputs, (list, tuple)):
        raise InputError(path, f"has {type_name(outputs)} as 'pred_output_list' where a list belongs")
    if len(outputs) > MAX_PEOPLE_PER_FRAME:  # a few bytes of pickle can repeat one person thousands of times
        raise InputError(
            path,
            f"has {len(outputs)} people in one frame; more than {MAX_PEOPLE_PER_FRAME} is not a video's detections",
        )
    if demo_type is None:  # not written by save_pred_to_pkl; guess from the keys
        first = next((p for p in outputs if isinstance(p, dict)), {})
        demo_type = "hand" if "left_hand" in first else "frank" if "pred_body_joints_img" in first else "body"
    if demo_type == "hand":
        raise InputError(path, HAND_PROBLEM)
    if demo_type not in ("body", "frank"):
        raise InputError(path, f"has demo_type {demo_type[:40]!r}; expected 'body' or 'frank'")
    bboxes = data.get("body_bbox_list")
    if not isinstance(bboxes, (list, tuple)):
        raise InputError(path, "has no 'body_bbox_list' list")
    if len(bboxes) != len(outputs):
        raise InputError(path, f"has {len(bboxes)} body bboxes but {len(outputs)} entries in 'pred_output_list'")
    detections = [_detection(path, k, person, bboxes[k]) for k, person in enumerate(outputs) if person is not None]
    return demo_type, detections


def load_mocap(folder: Path, n_video_frames: int | None = None, allow_empty: bool = False) -> MocapFrames:
    """Read every ``*_prediction_result.pkl`` in ``folder`` (not recursively).

    Frame indices come from the file names: ``00042`` (video input, FrankMocap's ``%05d`` of the
    0-based frame index) and ``scene_00042`` (webcam) give frame 42. If any name is something
    else (image-folder input keeps the images' own basenames), the files are numbered 0, 1, 2...
    in natural sort order of their names (``img2`` before ``img10``) instead; frames without a
    detection leave no file, so in that case the numbering skips them and no gaps can be seen.

    A file that is unreadable, truncated, refused by the safe unpickler, or holds arrays of the
    wrong shape or non-finite values is put in ``skipped`` with its reason and treated as a
    frame without detections. Errors (:class:`InputError`): no such folder; no prediction files;
    no file readable; a frame index at or beyond ``n_video_frames``; only hand-demo outputs;
    body-demo and frank-demo outputs mixed in one folder; two files for one frame.
    ``allow_empty``: a folder without prediction files is a video nobody was found in (what the
    CPU estimator writes then), not an error.
    """
    folder = Path(folder)
    if allow_empty and folder.is_dir() and not has_predictions(folder):
        return MocapFrames(folder=folder, n_frames_hint=n_video_frames, frames={})
    files = _prediction_files(folder)
    indices, from_names = _frame_indices(files)
    _check_indices(files, indices, from_names, n_video_frames)
    read = _read_files(files, indices)
    _check_usable(folder, files, read)
    return MocapFrames(
        folder=folder,
        n_frames_hint=n_video_frames,
        frames=read.frames,
        skipped=read.skipped,
        demo_type=next(iter(read.types)),
    )


def _prediction_files(folder: Path) -> list[Path]:
    """The folder's ``*_prediction_result.pkl`` files, sorted; hidden files (``._*`` of macOS) are not ours."""
    if not folder.is_dir():
        raise InputError(folder, "is not a folder" if folder.exists() else "does not exist")
    files = sorted(p for p in folder.iterdir() if p.name.endswith(SUFFIX) and not p.name.startswith("."))
    if not files:
        raise InputError(folder, f"holds no FrankMocap *{SUFFIX} files")
    return files


def _check_indices(files: list[Path], indices: dict[Path, int], from_names: bool, n_video_frames: int | None) -> None:
    """Refuse two files for one frame, and frames the video does not have (the wrong video's outputs)."""
    seen: dict[int, Path] = {}
    for f in files:
        if indices[f] in seen:
            raise InputError(f, f"is a second file for frame {indices[f]} (with {seen[indices[f]].name})")
        seen[indices[f]] = f
    if n_video_frames is not None:
        for f in files:
            if indices[f] >= n_video_frames:
                what = f"frame {indices[f]}" if from_names else f"file number {indices[f] + 1} in sorted order"
                has = f"{count(n_video_frames, 'frame')} (0 to {n_video_frames - 1})"
                raise InputError(f, f"is for {what}, but the video has only {has}")


@dataclass
class _FolderRead:
    """What reading a folder's files gave, kept together so the folder-level checks can see it all.

    frames: frame index -> detections of the readable files. skipped: (file name, reason) of the
    others, first_error the first of them. types: demo type -> the first file of that type.
    hand_files: the files refused as hand-demo outputs.
    """

    frames: dict[int, list[Detection]] = field(default_factory=dict)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    types: dict[str, Path] = field(default_factory=dict)
    hand_files: list[Path] = field(default_factory=list)
    first_error: tuple[str, str] | None = None


def _read_files(files: list[Path], indices: dict[Path, int]) -> _FolderRead:
    """Read every file in frame order; an unusable one is skipped with its reason, not fatal."""
    read = _FolderRead()
    for f in sorted(files, key=lambda p: indices[p]):
        try:
            demo_type, detections = read_frame_file(f)
        except InputError as err:
            if err.problem == HAND_PROBLEM:
                read.hand_files.append(f)
            read.skipped.append((f.name, err.problem))
            read.first_error = read.first_error or read.skipped[-1]
            continue
        read.types.setdefault(demo_type, f)
        read.frames[indices[f]] = detections
    return read


def _check_usable(folder: Path, files: list[Path], read: _FolderRead) -> None:
    """Refuse a folder with no readable file, or with the outputs of two different demos."""
    if not read.frames:
        if read.hand_files and len(read.hand_files) == len(files):
            raise InputError(
                folder, f"holds FrankMocap hand-demo outputs only (e.g. {read.hand_files[0].name}); {NEEDS_BODY}"
            )
        assert read.first_error is not None
        raise InputError(
            folder,
            f"has no readable FrankMocap prediction file: all {len(files)} failed "
            f"(first: {read.first_error[0]} {read.first_error[1]})",
        )
    if len(read.types) > 1:
        raise InputError(
            folder,
            f"mixes FrankMocap body-demo and frank-demo outputs ({read.types['body'].name} is "
            f"'body', {read.types['frank'].name} is 'frank'); keep one run per folder",
        )
