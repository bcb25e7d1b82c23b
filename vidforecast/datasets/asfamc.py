"""Acclaim ASF (skeleton) and AMC (motion) reader, as the CMU mocap database uses them.

Acclaim semantics (the spec, and e.g. CalciferZh/AMCParser):

- each bone has a rest ``direction`` (unit vector, world frame at rest) and ``length``, and an
  ``axis`` that orients its local frame: ``C = Euler(axis, order)``;
- a frame's dof values give ``M`` (rotations applied in the listed dof order, about the
  bone's local axes), and the bone's world rotation is ``R_b = R_parent @ C @ M @ C^-1``;
- the bone's end point is ``p_end = p_start + length * R_b @ direction``.

In a :class:`SourceSkeleton` a joint's position is moved by its *parent's* rotation, so a
bone's rotation belongs to the joint at the bone's *start*: one joint per bone, named after
the bone and placed where it starts (``lfemur`` sits at the hip and turns the thigh, like
BVH's ``LeftUpLeg``), plus the root and a ``<bone>_end`` joint at the tip of each leaf bone.
Hence joint ``b``'s local rotation is ``C @ M @ C^-1`` and its offset from its parent joint
is the parent bone's ``length * direction``.  (Naming joints after the bone *ending* there
cannot work at branch points such as ``thorax``, whose three child bones turn separately.)
The end point of bone ``b`` (AMCParser's ``joints[b].coordinate``) is the position of any
child joint of ``b``, or of ``b_end``.  CMU's ASF is y-up, so ``to_yup`` is the identity.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.core.errors import InputError
from vidforecast.datasets.source import SourceMotion, SourceSkeleton, open_text

INCH_M = 0.0254
# CMU's ASF files say ``:units length 0.45``: one length unit is 1/0.45 inch (5.644 cm). Their
# AMC root positions, BVH conversions and exp-map text files all keep that unit.
CMU_LENGTH_SCALE = 0.45
CMU_UNIT_M = INCH_M / CMU_LENGTH_SCALE
CMU_FPS = 120.0  # the CMU database records at 120 fps; AMC files do not say
# Acclaim's root channels; ``order`` lists them in the order of the AMC values
_ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")


@dataclass(frozen=True)
class AsfBone:
    """One ``bonedata`` entry. Angles in the ASF's angle unit, lengths in ASF units."""

    id: int
    name: str
    direction: np.ndarray  # (3,) unit vector in the world frame at rest
    length: float
    axis: np.ndarray  # (3,) Euler angles of the local frame, matching axis_order's letters
    axis_order: str  # e.g. "XYZ": rotate about X first, then Y, then Z (fixed axes)
    dof: tuple[str, ...]  # e.g. ("rx", "ry", "rz"), the order of the AMC values
    limits: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF file.

    length_scale: the ``units length`` value; one ASF length unit is ``1/length_scale``
        inches (CMU: 0.45, so 1 unit = 5.64 cm).
    angle_unit: ``"deg"`` or ``"rad"``, for ``axis``, ``orientation`` and AMC values.
    root_order: AMC channel order of the root, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
    children: the ``hierarchy`` section, parent name -> child bone names (``"root"`` first).
    """

    name: str
    mass: float
    length_scale: float
    angle_unit: str
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, AsfBone]
    children: dict[str, tuple[str, ...]]
    source_path: str = ""

    @property
    def unit_m(self) -> float:
        """Metres per ASF length unit."""
        return INCH_M / self.length_scale

    def joint_tree(self) -> tuple[list[str], list[int], list[str | None]]:
        """Joint names, parent indices and the bone each joint's offset runs along.

        Topological (depth-first) order: ``root``, then one joint per bone at the bone's start,
        and ``<bone>_end`` after each leaf bone.
        """
        names, parents = ["root"], [-1]
        offset_bone: list[str | None] = [None]

        def visit(bone: str, parent_joint: int, parent_bone: str | None) -> None:
            names.append(bone)
            parents.append(parent_joint)
            offset_bone.append(parent_bone)
            me = len(names) - 1
            kids = self.children.get(bone, ())
            for child in kids:
                visit(child, me, bone)
            if not kids:
                names.append(f"{bone}_end")
                parents.append(me)
                offset_bone.append(bone)

        for bone in self.children.get("root", ()):
            visit(bone, 0, None)
        return names, parents, offset_bone

    def source_skeleton(self) -> SourceSkeleton:
        """The joint tree as a :class:`SourceSkeleton` with offsets in metres."""
        names, parents, offset_bone = self.joint_tree()
        offsets = np.zeros((len(names), 3))
        for j, bone in enumerate(offset_bone):
            if bone is not None:
                b = self.bones[bone]
                offsets[j] = b.length * b.direction * self.unit_m
        return SourceSkeleton(name="asf", joint_names=tuple(names), parents=np.array(parents), offsets_m=offsets)


def _euler_matrix(order: str, angles: np.ndarray, degrees: bool) -> np.ndarray:
    """Rotations about fixed axes applied in ``order``: "XYZ" -> Rz @ Ry @ Rx. (..., 3, 3)."""
    # Lower-case axes are extrinsic in scipy: the first listed is applied first.
    return Rotation.from_euler(order.lower(), angles, degrees=degrees).as_matrix()


def _sections(path: str | Path, text: str) -> dict[str, list[tuple[int, str]]]:
    """``:keyword`` sections -> their (line number, stripped line) lists; the keyword's own
    value (``:name VICON``) is the first entry."""
    sections: dict[str, list[tuple[int, str]]] = {}
    current = None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(":"):
            key, _, value = line[1:].partition(" ")
            current = key.lower()
            sections[current] = [(n, value.strip())] if value.strip() else []
        elif current is not None:
            sections[current].append((n, line))
    return sections


def _floats(path, n: int, parts: list[str], what: str) -> np.ndarray:
    try:
        return np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise InputError(path, f"line {n}: {what} expects numbers, not {' '.join(parts)!r}") from None


def read_asf(path: str | Path) -> AsfSkeleton:
    """Read an ASF skeleton (plain or ``.xz``). Raises :class:`InputError` on bad input."""
    sec = _sections(path, open_text(path))
    for needed in ("root", "bonedata", "hierarchy"):
        if needed not in sec:
            raise InputError(path, f"is not an ASF file: it has no :{needed} section")
    mass, length_scale, angle_unit = _units(path, sec.get("units", []))
    root_order, root_axis, root_position, root_orientation = _root(path, sec["root"])
    bones = _bonedata(path, sec["bonedata"])
    children = _hierarchy(path, sec["hierarchy"], bones)
    name = sec.get("name", [(0, "")])[0][1] if sec.get("name") else ""
    skel = AsfSkeleton(
        name=name,
        mass=mass,
        length_scale=length_scale,
        angle_unit=angle_unit,
        root_order=root_order,
        root_axis=root_axis,
        root_position=root_position,
        root_orientation=root_orientation,
        bones=bones,
        children=children,
        source_path=str(path),
    )
    reached = set(skel.joint_tree()[0])
    if unreached := [b for b in bones if b not in reached]:
        raise InputError(path, f"bones {', '.join(unreached)} are not reached from the root in :hierarchy")
    return skel


def _units(path: str | Path, lines: list[tuple[int, str]]) -> tuple[float, float, str]:
    """(mass, length scale, "deg" or "rad") of the ``:units`` section; Acclaim's defaults where absent."""
    units = {ln.split()[0].lower(): ln.split()[1] for _, ln in lines if len(ln.split()) >= 2}
    try:
        mass, length_scale = float(units.get("mass", 1.0)), float(units.get("length", 1.0))
    except ValueError:
        raise InputError(path, "the :units section holds a value that is not a number") from None
    angle_unit = units.get("angle", "deg").lower()[:3]
    if angle_unit not in ("deg", "rad") or not length_scale > 0:
        raise InputError(path, f"has unsupported units (angle {angle_unit!r}, length {length_scale})")
    return mass, length_scale, angle_unit


def _root(path: str | Path, lines: list[tuple[int, str]]) -> tuple[tuple[str, ...], str, np.ndarray, np.ndarray]:
    """(channel order, axis order, position, orientation) of the ``:root`` section, with Acclaim's defaults."""
    root = {ln.split()[0].lower(): (n, ln.split()[1:]) for n, ln in lines}
    root_order = tuple(t.upper() for t in root.get("order", (0, list(_ROOT_CHANNELS)))[1])
    if any(t not in _ROOT_CHANNELS for t in root_order):
        raise InputError(path, f"unknown channel in the root order {' '.join(root_order)!r}")
    root_axis = "".join(root.get("axis", (0, ["XYZ"]))[1]).upper()
    root_position = _floats(path, *root.get("position", (0, ["0", "0", "0"])), "root position")
    root_orientation = _floats(path, *root.get("orientation", (0, ["0", "0", "0"])), "root orientation")
    return root_order, root_axis, root_position, root_orientation


def _bonedata(path: str | Path, lines: list[tuple[int, str]]) -> dict[str, AsfBone]:
    """The bones of the ``:bonedata`` section's ``begin`` ... ``end`` blocks, by name."""
    bones = {}
    block: list[tuple[int, str]] | None = None
    for n, line in lines:
        if line.lower() == "begin":
            block = []
        elif line.lower() == "end":
            if block is None:
                raise InputError(path, f"line {n}: 'end' without 'begin' in :bonedata")
            bone = _parse_bone(path, block)
            bones[bone.name] = bone
            block = None
        elif block is not None:
            block.append((n, line))
    if block is not None:
        raise InputError(path, "a :bonedata 'begin' block is never closed with 'end'")
    return bones


def _hierarchy(path: str | Path, lines: list[tuple[int, str]], bones: dict[str, AsfBone]) -> dict[str, tuple[str, ...]]:
    """The ``:hierarchy`` section, parent -> children; a parent may take several lines."""
    children: dict[str, tuple[str, ...]] = {}
    for n, line in lines:
        if line.lower() in ("begin", "end"):
            continue
        parent, *kids = line.split()
        for name in [parent, *kids]:
            if name != "root" and name not in bones:
                raise InputError(path, f"line {n}: hierarchy names unknown bone {name!r}")
        children[parent] = children.get(parent, ()) + tuple(kids)
    return children


def _parse_bone(path, block: list[tuple[int, str]]) -> AsfBone:
    fields: dict[str, tuple[int, list[str]]] = {}
    limit_lines: list[str] = []
    for n, line in block:
        key, *rest = line.split()
        key = key.lower()
        if key == "limits" or (key.startswith("(") and limit_lines):
            limit_lines.append(line[len("limits") :] if key == "limits" else line)
        else:
            fields[key] = (n, rest)
    first_line = block[0][0] if block else 0
    for needed in ("name", "direction", "length"):
        if needed not in fields:
            raise InputError(path, f"the bone block at line {first_line} has no {needed!r}")
    name = fields["name"][1][0]
    direction = _floats(path, *fields["direction"], "direction")
    if direction.shape != (3,) or np.linalg.norm(direction) < 1e-12:
        raise InputError(path, f"line {fields['direction'][0]}: bone {name} needs a non-zero 3-vector direction")
    n_axis, axis_parts = fields.get("axis", (first_line, ["0", "0", "0", "XYZ"]))
    if len(axis_parts) != 4 or sorted(axis_parts[3].upper()) != ["X", "Y", "Z"]:
        raise InputError(path, f"line {n_axis}: bone {name} axis must be three angles and an order like XYZ")
    dof = tuple(d.lower() for d in fields.get("dof", (0, []))[1])
    if bad := [d for d in dof if d not in ("rx", "ry", "rz")]:
        # Translation and length dofs (tx, ty, tz, l) are legal Acclaim but unused by CMU.
        raise InputError(path, f"bone {name} has dof {' '.join(bad)}; only rotation dofs rx ry rz are supported")
    pairs = re.findall(r"\(\s*(\S+)\s+(\S+?)\s*\)", " ".join(limit_lines))
    try:
        limits = tuple((float(a), float(b)) for a, b in pairs)
    except ValueError:
        raise InputError(path, f"bone {name} has limits that are not numbers") from None
    bone_id = _floats(path, *fields.get("id", (first_line, ["0"])), "id")
    return AsfBone(
        id=int(bone_id[0]),
        name=name,
        direction=direction / np.linalg.norm(direction),
        length=float(_floats(path, *fields["length"], "length")[0]),
        axis=_floats(path, n_axis, axis_parts[:3], "axis"),
        axis_order=axis_parts[3].upper(),
        dof=dof,
        limits=limits,
    )


def read_amc(
    amc_path: str | Path, asf_path_or_skeleton: str | Path | AsfSkeleton, fps: float = CMU_FPS
) -> SourceMotion:
    """Read an AMC motion on its ASF skeleton into a :class:`SourceMotion`.

    Returns local rotations (F, J, 3, 3) on :meth:`AsfSkeleton.source_skeleton`'s joints and
    root positions (F, 3) in metres; ``fps`` defaults to CMU's 120 (AMC does not store it).
    """
    asf = asf_path_or_skeleton if isinstance(asf_path_or_skeleton, AsfSkeleton) else read_asf(asf_path_or_skeleton)
    frames = _parse_amc(amc_path, asf)
    degrees = asf.angle_unit == "deg"
    names, _, _ = asf.joint_tree()
    n_frames = len(frames)
    local = np.tile(np.eye(3), (n_frames, len(names), 1, 1))

    root_vals = np.array([f["root"] for f in frames])  # (F, len(root_order))
    trans = np.zeros((n_frames, 3))
    rot_order, rot_cols = "", []
    for k, channel in enumerate(asf.root_order):
        if channel[0] == "T":
            trans[:, "XYZ".index(channel[1])] = root_vals[:, k]
        else:
            rot_order += channel[1]
            rot_cols.append(root_vals[:, k])
    # The root's rest frame is given by ``orientation`` (about ``axis`` order), as a bone's by
    # its ``axis``; CMU's is zero, so the root rotation is Rz @ Ry @ Rx of the AMC values.
    c_root = _euler_matrix(asf.root_axis, asf.root_orientation, degrees)
    if rot_order:
        m_root = _euler_matrix(rot_order, np.stack(rot_cols, axis=1), degrees)
        local[:, 0] = c_root @ m_root @ c_root.T

    for j, name in enumerate(names):
        bone = asf.bones.get(name)
        if bone is None or not bone.dof:
            continue  # root, <bone>_end joints and bones without dofs stay at C @ I @ C^-1 = I
        values = np.array([f[name] for f in frames])  # (F, n_dof)
        c = _euler_matrix(bone.axis_order, bone.axis, degrees)
        order = "".join(d[1].upper() for d in bone.dof)
        local[:, j] = c @ _euler_matrix(order, values, degrees) @ c.T
    return SourceMotion(
        skeleton=asf.source_skeleton(),
        local_rotations=local,
        root_position_m=trans * asf.unit_m,
        fps=float(fps),
        to_yup=np.eye(3),
        source_path=str(amc_path),
    )


def _parse_amc(path: str | Path, asf: AsfSkeleton) -> list[dict[str, np.ndarray]]:
    """AMC text -> one dict per frame: bone name (and ``"root"``) -> its dof values."""
    expected = {"root": len(asf.root_order)}
    expected.update({name: len(b.dof) for name, b in asf.bones.items() if b.dof})
    frames: list[dict[str, np.ndarray]] = []
    frame_line = 0
    for n, raw in enumerate(open_text(path).splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or line.startswith(":"):
            continue  # comments, :FULLY-SPECIFIED and :DEGREES
        parts = line.split()
        if len(parts) == 1 and parts[0].isdigit():
            _check_frame(path, frames, expected, frame_line)
            frames.append({})
            frame_line = n
            continue
        if not frames:
            raise InputError(path, f"line {n}: bone values before the first frame number")
        name = parts[0]
        if name not in expected:
            raise InputError(
                path,
                f"line {n}: frame {len(frames)} names unknown bone {name!r}"
                + ("" if name not in asf.bones else " (it has no dof in the ASF)"),
            )
        if len(parts) - 1 != expected[name]:
            raise InputError(
                path, f"line {n}: {name} has {len(parts) - 1} values, the ASF gives it {expected[name]} dof"
            )
        values = _floats(path, n, parts[1:], name)
        if not np.all(np.isfinite(values)):
            raise InputError(path, f"line {n}: {name} holds NaN or infinite values")
        frames[-1][name] = values
    _check_frame(path, frames, expected, frame_line)
    if not frames:
        raise InputError(path, "holds no frames")
    return frames


def _check_frame(path, frames: list[dict], expected: dict[str, int], line: int) -> None:
    if frames and (missing := [b for b in expected if b not in frames[-1]]):
        raise InputError(path, f"the frame at line {line} lacks {', '.join(missing)}")
