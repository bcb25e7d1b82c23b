"""BVH reader: any skeleton, any per-joint channel order, plain or ``.xz``.

BVH conventions followed here (Biovision, as Blender and MotionBuilder read it):

- each joint's rotation channels are intrinsic Euler angles in degrees, composed in the
  order they are listed: ``Zrotation Xrotation Yrotation`` gives ``L = Rz @ Rx @ Ry``;
- position channels, where a joint has them, *replace* its OFFSET (the Bandai-Namco files
  write the offset again into every non-root joint's position channels);
- ``End Site`` blocks become joints named ``<parent>_end`` so that the direction of the
  last bone of each chain is available;
- the world frame is y-up (checked on Bandai-Namco and CMU ``01_01.bvh``: heads are above
  feet along +y once the motion is applied, although Bandai-Namco's rest pose lies along x).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core.errors import InputError
from vidforecast.datasets.asfamc import CMU_UNIT_M, INCH_M
from vidforecast.datasets.source import SourceMotion, SourceSkeleton, open_text

# A channel: a position along axis 0-2 (x, y, z) or a rotation about the axis named "X", "Y" or "Z".
_Channel = tuple[Literal["pos"], int] | tuple[Literal["rot"], str]
_CHANNELS: dict[str, _Channel] = {
    "xposition": ("pos", 0),
    "yposition": ("pos", 1),
    "zposition": ("pos", 2),
    "xrotation": ("rot", "X"),
    "yrotation": ("rot", "Y"),
    "zrotation": ("rot", "Z"),
}

# Metres per file unit that a BVH is likely to use, and the typical "diameter" of a human
# skeleton (longest joint-to-joint path along the bones, foot tip to finger tip: about
# 2.0-2.1 m for Bandai-Namco and CMU).  CMU_UNIT_M (1/0.45 inch) is CMU's ASF length unit,
# which CMU's BVH conversions (01_01.bvh) keep: its offsets equal the ASF bone vectors.
_UNIT_CANDIDATES_M = (1.0, 0.01, 0.001, INCH_M, CMU_UNIT_M)
_HUMAN_DIAMETER_M = 2.0
# A non-root joint whose position channels move by more than this fraction of the skeleton
# diameter is animated (it carries the trajectory), not a fixed bone offset.
_ANIMATED_TOL = 1e-3


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: np.ndarray | None = None
    channels: list[_Channel] = field(default_factory=list)
    first_column: int = 0


def read_bvh(path: str | Path, unit_m: float | None = None) -> SourceMotion:
    """Read a BVH file (plain or ``.xz``) into a :class:`SourceMotion`.

    unit_m: metres per BVH length unit; None guesses it from the skeleton's size (among
        m, cm, mm, inch and CMU's 1/0.45 inch).
    Returns local rotations (F, J, 3, 3), root positions (F, 3) in metres, fps from
    ``Frame Time``; J counts End Sites as joints.  Raises :class:`InputError` on bad input.
    """
    lines = open_text(path).splitlines()
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion_at is None:
        raise InputError(path, "is not a BVH file: it has no MOTION section")
    joints = _parse_hierarchy(path, lines[:motion_at])
    frame_time, values = _parse_motion(path, lines, motion_at, joints)

    local_rot, local_pos = _channels_to_transforms(joints, values)
    names = [j.name for j in joints]
    parents = np.array([j.parent for j in joints])
    offsets = _offsets(joints)
    diameter = _tree_diameter(parents, offsets)
    animated = _animated_joints(joints, local_pos, tol=_ANIMATED_TOL * max(diameter, 1e-9))
    names, parents, local_rot, local_pos, animated = _fold_static_root_chain(
        names, parents, local_rot, local_pos, animated
    )
    for j in animated:
        if j != 0:
            warnings.warn(
                f"{path}: joint {names[j]} has animated translation; using its median "
                "offset (bone stretching is not represented)",
                stacklevel=2,
            )
    # Position channels on non-root joints hold a (near-)constant offset in Bandai-Namco's
    # files; the per-joint median over frames is that fixed offset, robust to stray frames.
    offsets = np.median(local_pos, axis=0)
    offsets[0] = 0.0
    if unit_m is None:
        unit_m = _guess_unit_m(_tree_diameter(parents, offsets))
    skeleton = SourceSkeleton(name="bvh", joint_names=tuple(names), parents=parents, offsets_m=offsets * unit_m)
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 1e-3 * fps:
        fps = float(round(fps))  # "0.0333333" is 30 fps printed with six digits
    return SourceMotion(
        skeleton=skeleton,
        local_rotations=local_rot,
        root_position_m=local_pos[:, 0] * unit_m,
        fps=fps,
        to_yup=np.eye(3),
        source_path=str(path),
    )


def _tokens(lines: list[str]) -> list[tuple[str, int]]:
    """Whitespace tokens with their 1-based line numbers; braces are tokens of their own."""
    out = []
    for number, line in enumerate(lines, start=1):
        for tok in re.sub(r"([{}])", r" \1 ", line).split():
            out.append((tok, number))
    return out


def _offsets(joints: list[_Joint]) -> np.ndarray:
    """The joints' OFFSETs, (J, 3); every joint :func:`_parse_hierarchy` returns has one."""
    rows = []
    for joint in joints:
        assert joint.offset is not None, joint.name  # _HierarchyParser.close_joint refuses a joint without one
        rows.append(joint.offset)
    return np.stack(rows)


def _parse_hierarchy(path: str | Path, lines: list[str]) -> list[_Joint]:
    """HIERARCHY section -> joints in file (topological) order, End Sites included."""
    toks = _tokens(lines)
    if not toks or toks[0][0].upper() != "HIERARCHY":
        raise InputError(path, "is not a BVH file: it does not start with HIERARCHY")
    joints = _HierarchyParser(path, toks).parse()
    column = 0
    for joint in joints:
        joint.first_column = column
        column += len(joint.channels)
    return joints


@dataclass
class _HierarchyParser:
    """A cursor over the HIERARCHY tokens and the joints read so far, one method per keyword.

    The cursor ``i`` starts past the ``HIERARCHY`` token; ``stack`` holds the indices of the
    joints whose braces are open (the last one is the joint an OFFSET or CHANNELS belongs to).
    """

    path: str | Path
    toks: list[tuple[str, int]]
    joints: list[_Joint] = field(default_factory=list)
    stack: list[int] = field(default_factory=list)
    i: int = 1

    def need(self, k: int) -> tuple[str, int]:
        """Token ``k``; a file that ends inside a joint is refused rather than read half."""
        if k >= len(self.toks):
            raise InputError(self.path, "the HIERARCHY section ends in the middle of a joint")
        return self.toks[k]

    def number(self, k: int, what: str) -> float:
        """Token ``k`` as a number, or an error naming its line."""
        tok, ln = self.need(k)
        try:
            return float(tok)
        except ValueError:
            raise InputError(self.path, f"line {ln}: {what} expects a number, not {tok!r}") from None

    def parse(self) -> list[_Joint]:
        """All joints, checking that every brace is closed and that there is a ROOT."""
        while self.i < len(self.toks):
            tok, ln = self.toks[self.i]
            key = tok.upper()
            if key in ("ROOT", "JOINT", "END"):
                self.open_joint(tok, ln)
            elif tok == "}":
                self.close_joint(ln)
            elif key == "OFFSET" and self.stack:
                self.joints[self.stack[-1]].offset = np.array([self.number(self.i + k, "OFFSET") for k in (1, 2, 3)])
                self.i += 4
            elif key == "CHANNELS" and self.stack:
                self.read_channels(ln)
            else:
                raise InputError(self.path, f"line {ln}: unexpected {tok!r} in the HIERARCHY section")
        if self.stack:
            joint = self.joints[self.stack[-1]]
            raise InputError(
                self.path, f"unbalanced braces: the block of {joint.name} opened at line {joint.line} is never closed"
            )
        if not self.joints:
            raise InputError(self.path, "has no ROOT joint")
        return self.joints

    def open_joint(self, tok: str, ln: int) -> None:
        """``ROOT name {``, ``JOINT name {`` or ``End Site {``: a new joint under the open one."""
        key = tok.upper()
        if key == "ROOT" and self.joints:
            raise InputError(self.path, f"line {ln}: a second ROOT; only one skeleton per file is supported")
        if key != "ROOT" and not self.stack:
            raise InputError(self.path, f"line {ln}: {tok} outside any joint's braces (unbalanced braces)")
        self.i += 1
        name_parts = []
        while self.need(self.i)[0] != "{":
            name_parts.append(self.need(self.i)[0])
            self.i += 1
        names = [j.name for j in self.joints]
        if key == "END":  # End Sites are nameless; name them after their parent, unique
            name = f"{self.joints[self.stack[-1]].name}_end"
            while name in names:
                name += "_"
        else:
            name = " ".join(name_parts)
            if not name:
                raise InputError(self.path, f"line {ln}: {tok} has no name")
            if name in names:
                raise InputError(self.path, f"line {ln}: joint name {name!r} appears twice")
        self.joints.append(_Joint(name=name, parent=self.stack[-1] if self.stack else -1, line=ln))
        self.stack.append(len(self.joints) - 1)
        self.i += 1  # past "{"

    def close_joint(self, ln: int) -> None:
        """``}``: the open joint is complete, and must have had its OFFSET."""
        if not self.stack:
            raise InputError(self.path, f"line {ln}: '}}' without a matching '{{' (unbalanced braces)")
        joint = self.joints[self.stack.pop()]
        if joint.offset is None:
            raise InputError(self.path, f"joint {joint.name} (line {joint.line}) has no OFFSET")
        self.i += 1

    def read_channels(self, ln: int) -> None:
        """``CHANNELS n name...``: the open joint's channels, in the order of the MOTION columns."""
        count_tok, _ = self.need(self.i + 1)
        if not count_tok.isdigit():
            raise InputError(self.path, f"line {ln}: CHANNELS expects a count, not {count_tok!r}")
        channels: list[_Channel] = []
        for k in range(int(count_tok)):
            ch, ch_ln = self.need(self.i + 2 + k)
            if ch.lower() not in _CHANNELS:
                raise InputError(self.path, f"line {ch_ln}: unknown channel name {ch!r}")
            channels.append(_CHANNELS[ch.lower()])
        self.joints[self.stack[-1]].channels = channels
        self.i += 2 + int(count_tok)


def _parse_motion(path: str | Path, lines: list[str], motion_at: int, joints: list[_Joint]) -> tuple[float, np.ndarray]:
    """MOTION section -> (frame time in seconds, values (F, C)) with C channels in all."""
    rest = [(n, ln.strip()) for n, ln in enumerate(lines[motion_at + 1 :], start=motion_at + 2)]
    rest = [(n, ln) for n, ln in rest if ln]
    header = {}
    for key in ("frames", "frame time"):
        if not rest:
            raise InputError(path, f"the MOTION section lacks its '{key.title()}:' line")
        n, ln = rest.pop(0)
        m = re.fullmatch(rf"{key}\s*:\s*(\S+)", ln, flags=re.IGNORECASE)
        if m is None:
            raise InputError(path, f"line {n}: expected '{key.title()}:', found {ln[:40]!r}")
        try:
            header[key] = float(m.group(1))
        except ValueError:
            raise InputError(path, f"line {n}: '{key.title()}:' is not a number") from None
    n_frames, frame_time = int(header["frames"]), header["frame time"]
    if n_frames <= 0 or not frame_time > 0:
        raise InputError(path, f"has Frames: {n_frames} and Frame Time: {frame_time}; both must be positive")
    if len(rest) < n_frames:
        raise InputError(path, f"is truncated: Frames: says {n_frames} but only {len(rest)} motion lines follow")
    if len(rest) > n_frames:
        warnings.warn(f"{path}: {len(rest) - n_frames} motion lines beyond Frames: {n_frames} ignored", stacklevel=3)
    n_channels = sum(len(j.channels) for j in joints)
    rows = []
    for n, ln in rest[:n_frames]:
        parts = ln.split()
        if len(parts) != n_channels:
            raise InputError(path, f"line {n} has {len(parts)} values but the HIERARCHY declares {n_channels} channels")
        rows.append(parts)
    try:
        values = np.array(rows, dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        bad = next(n for n, ln in rest[:n_frames] if not _all_numbers(ln))
        raise InputError(path, f"line {bad} holds a value that is not a number") from None
    if not np.all(np.isfinite(values)):
        raise InputError(path, "the MOTION section holds NaN or infinite values")
    return frame_time, values


def _all_numbers(line: str) -> bool:
    try:
        [float(v) for v in line.split()]
        return True
    except ValueError:
        return False


def _channels_to_transforms(joints: list[_Joint], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations (F, J, 3, 3) and local translations (F, J, 3), file units."""
    n_frames = values.shape[0]
    rot = np.tile(np.eye(3), (n_frames, len(joints), 1, 1))
    pos = np.tile(_offsets(joints), (n_frames, 1, 1))
    for j, joint in enumerate(joints):
        order, columns = "", []
        for k, channel in enumerate(joint.channels):
            col = values[:, joint.first_column + k]
            if channel[0] == "pos":
                pos[:, j, channel[1]] = col  # position channels replace the OFFSET component
            else:
                order += channel[1]
                columns.append(col)
        if order:
            # Upper-case axes = intrinsic rotations: "ZXY" -> Rz @ Rx @ Ry, as BVH means it.
            rot[:, j] = Rotation.from_euler(order, np.stack(columns, axis=1), degrees=True).as_matrix()
    return rot, pos


def _animated_joints(joints: list[_Joint], pos: np.ndarray, tol: float) -> list[int]:
    """Joints whose translation changes over the clip (always includes the root)."""
    out = [0]
    for j in range(1, len(joints)):
        has_position = any(kind == "pos" for kind, _ in joints[j].channels)
        if has_position and np.max(np.abs(pos[:, j] - np.median(pos[:, j], axis=0))) > tol:
            out.append(j)
    return out


def _fold_static_root_chain(
    names: list[str], parents: np.ndarray, rot: np.ndarray, pos: np.ndarray, animated: list[int]
) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """Make the deepest animated joint of the root's single-child chain the new root.

    Bandai-Namco's ROOT ``joint_Root`` stays at the origin and its only child ``Hips`` carries
    the trajectory in its position channels: a fixed offset cannot express that, so the chain
    above ``Hips`` is composed into ``Hips``, which becomes the root (exactly, per frame).
    """
    children = [[k for k in range(len(parents)) if parents[k] == j] for j in range(len(parents))]
    chain = [0]
    while len(children[chain[-1]]) == 1:
        chain.append(children[chain[-1]][0])
    new_root = max((k for k, j in enumerate(chain) if j in animated), default=0)
    if new_root == 0:
        return names, parents, rot, pos, animated
    g_rot, g_pos = rot[:, 0].copy(), pos[:, 0].copy()
    for j in chain[1 : new_root + 1]:
        g_pos = g_pos + np.einsum("fab,fb->fa", g_rot, pos[:, j])
        g_rot = g_rot @ rot[:, j]
    keep = [j for j in range(len(names)) if j not in chain[:new_root]]
    remap = {old: new for new, old in enumerate(keep)}
    rot, pos = rot[:, keep].copy(), pos[:, keep].copy()
    rot[:, 0], pos[:, 0] = g_rot, g_pos
    new_parents = np.array([-1] + [remap[int(parents[j])] for j in keep[1:]])
    animated = [remap[j] for j in animated if j in remap]
    return [names[j] for j in keep], new_parents, rot, pos, animated


def _tree_diameter(parents: np.ndarray, offsets: np.ndarray) -> float:
    """Longest path between two joints along the bones (file units)."""
    lengths = np.linalg.norm(offsets, axis=1)
    down = np.zeros(len(parents))  # longest path from each joint down to a leaf
    best = 0.0
    for j in range(len(parents) - 1, 0, -1):  # children come after parents
        p = int(parents[j])
        through = down[j] + lengths[j]
        best = max(best, down[p] + through)
        down[p] = max(down[p], through)
    return float(max(best, down.max(initial=0.0)))


def _guess_unit_m(diameter: float) -> float:
    """The candidate unit that makes the skeleton closest (in ratio) to a human's size."""
    if diameter <= 0:
        return 1.0
    return min(_UNIT_CANDIDATES_M, key=lambda u: abs(np.log(diameter * u / _HUMAN_DIAMETER_M)))
