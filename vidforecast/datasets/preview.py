"""A picture of a retargeting: the source skeleton beside SMPL, front and side views, as a PNG."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.errors import InputError
from vidforecast.core.files import atomic_path
from vidforecast.core.rotations import aa_to_matrix, axis_rotation
from vidforecast.datasets.catalog import spec_for_file
from vidforecast.datasets.retarget import retarget
from vidforecast.datasets.source import SourceMotion, source_forward_kinematics
from vidforecast.geometry.canonical import heading_of

PANEL_PX = 260
PX_PER_M = 110.0
SOURCE_BGR = (160, 90, 30)
SMPL_BGR = (40, 170, 40)
LEFT_BGR = (40, 40, 200)  # the person's left side in red, to catch mirrored mappings


def _draw(canvas, origin, joints_m, parents, color, left_mask, view: str) -> None:
    axes = (0, 1) if view == "front" else (2, 1)
    pts = np.stack([joints_m[:, axes[0]], -joints_m[:, axes[1]]], axis=1) * PX_PER_M + origin
    for j, p in enumerate(parents):
        if p < 0:
            continue
        c = LEFT_BGR if left_mask[j] else color
        cv2.line(canvas, tuple(int(v) for v in pts[p]), tuple(int(v) for v in pts[j]), c, 2, cv2.LINE_AA)
    for q in pts:
        cv2.circle(canvas, (int(q[0]), int(q[1])), 3, color, -1, cv2.LINE_AA)


def render_retarget_strip(motion_file: Path, out: Path, n_frames: int = 6) -> Path:
    """Write a PNG: one column per sampled frame; rows: front view, side view; source left, SMPL right."""
    motion_file = Path(motion_file)
    spec = spec_for_file(motion_file)
    source = spec.read(motion_file)
    if not isinstance(source, SourceMotion) or spec.joint_map is None:
        raise InputError(motion_file, "is already SMPL motion; there is no source skeleton to compare with")
    jmap = spec.joint_map(source)
    result = retarget(source, jmap)
    src_pos, _ = source_forward_kinematics(source)
    smpl_pos = smpl.forward_kinematics_np(result.pose_aa_source_fps, result.translation_m_source_fps)
    scale = smpl.LEG_LENGTH_M / max(1e-6, _leg(src_pos, source, jmap))
    root = source.skeleton.index(jmap.joints["pelvis"])
    src_left = np.array([_is_left(n) for n in source.skeleton.joint_names])
    smpl_left = np.array([n.startswith("left_") for n in smpl.JOINT_NAMES])
    picks = np.linspace(0, source.n_frames - 1, n_frames).astype(int)
    h, w = 2 * PANEL_PX, n_frames * PANEL_PX
    canvas = np.full((h + 30, w, 3), 255, np.uint8)
    for col, f in enumerate(picks):
        # turn both so the body faces the viewer (+z), whatever its heading in the world
        face = axis_rotation("y", -heading_of(aa_to_matrix(result.pose_aa_source_fps[f, :3])))
        for row, view in enumerate(("front", "side")):
            for k, (pos, parents, color, left) in enumerate(
                (
                    ((src_pos[f] - src_pos[f, root]) * scale @ face.T, source.skeleton.parents, SOURCE_BGR, src_left),
                    ((smpl_pos[f] - smpl_pos[f, 0]) @ face.T, smpl.PARENTS, SMPL_BGR, smpl_left),
                )
            ):
                origin = np.array([(2 * col + k + 0.5) * PANEL_PX / 2, row * PANEL_PX + PANEL_PX * 0.45 + 30])
                _draw(canvas, origin, pos, parents, color, left, view)
        cv2.putText(canvas, f"frame {f}", (col * PANEL_PX + 8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    legend = (
        f"{motion_file.name}: source (blue) | SMPL retarget (green); left side red; "
        "rows: front, side (body turned to face the viewer)"
    )
    cv2.putText(canvas, legend, (8, h + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    with atomic_path(Path(out)) as tmp:
        if not cv2.imwrite(str(tmp), canvas):
            raise InputError(out, "could not be written as PNG")
    return Path(out)


def _is_left(name: str) -> bool:
    n = name.lower()
    return n.startswith("left") or n.endswith("_l") or (n.startswith("l") and not n.startswith(("lower", "lo")))


def _leg(src_pos: np.ndarray, source: SourceMotion, jmap) -> float:
    idx = [source.skeleton.index(jmap.joints[k]) for k in ("left_hip", "left_knee", "left_ankle")]
    return float(
        np.linalg.norm(src_pos[0, idx[1]] - src_pos[0, idx[0]])
        + np.linalg.norm(src_pos[0, idx[2]] - src_pos[0, idx[1]])
    )
