"""Shared by the tests (frankmocap): body_frame_dict, dump, good_person_dict."""

from __future__ import annotations

import pickle
from collections import OrderedDict
from pathlib import Path

import numpy as np


def body_frame_dict(persons: list[dict | None], demo_type: str = "body") -> OrderedDict:
    """What write_frame would write, built in memory (to corrupt it for the error tests)."""
    data = OrderedDict()
    data["demo_type"] = demo_type
    data["smpl_type"] = "smpl"
    data["image_path"] = "/x/frames/00000.jpg"
    data["body_bbox_list"] = [np.array([1, 2, 30, 40], dtype=np.int32) for _ in persons]
    data["hand_bbox_list"] = [None] * len(persons)
    data["save_mesh"] = False
    data["pred_output_list"] = persons
    return data


def good_person_dict() -> dict:
    return {
        "pred_joints_img": np.zeros((49, 3), np.float32),
        "pred_body_pose": np.zeros((1, 72), np.float32),
        "pred_rotmat": np.tile(np.eye(3, dtype=np.float32), (1, 24, 1, 1)),
        "pred_betas": np.zeros((1, 10), np.float32),
        "pred_camera": np.array([1.0, 0.0, 0.0], np.float32),
        "bbox_top_left": np.array([3, 4], np.int64),
        "bbox_scale_ratio": 0.5,
    }


def dump(path: Path, obj, protocol: int = 4) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(obj, protocol=protocol))
    return path
