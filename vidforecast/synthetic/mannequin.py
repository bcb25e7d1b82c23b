"""The mannequins: spheres and cylinders on the SMPL mean-shape skeleton, drawn back to front.

Nothing here is a real person or an SMPL mesh: each body part is a chain of SMPL joints drawn
by :class:`vidforecast.outputs.render.SkeletonRenderer` with its own radii, plus a head sphere
above SMPL's head joint. The head's size also sets where the detector's box and the head-top
joint are (:mod:`vidforecast.synthetic.detections`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vidforecast.synthetic.scene import SceneCamera

if TYPE_CHECKING:  # the renderer needs OpenGL: loaded only when a video is drawn
    from vidforecast.outputs.render import SkeletonRenderer

HEAD_CENTRE_ABOVE_M = 0.06  # mannequin head: a sphere this far beyond SMPL's head joint, along neck -> head
HEAD_RADIUS_M = 0.10
NECK, HEAD = 12, 15  # the SMPL joints whose line points the head up
# spheres this large get a finer mesh (the head; the limbs' joints look round enough coarser)
FINE_SPHERE_RADIUS_M = 0.08
OPAQUE_ALPHA = 127  # an overlay pixel above this alpha shows the mannequin (it draws opaque, 0 or 255)


@dataclass(frozen=True)
class MannequinColours:
    """RGB in 0..1: shirt (torso), trousers (legs), skin (arms, neck, head)."""

    shirt: tuple[float, float, float] = (0.55, 0.60, 0.70)
    trousers: tuple[float, float, float] = (0.33, 0.34, 0.38)
    skin: tuple[float, float, float] = (0.87, 0.72, 0.60)


DEFAULT_COLOURS = (
    MannequinColours(),
    MannequinColours(shirt=(0.80, 0.75, 0.60), trousers=(0.45, 0.42, 0.38), skin=(0.72, 0.56, 0.46)),
    MannequinColours(shirt=(0.50, 0.65, 0.62), trousers=(0.30, 0.30, 0.30), skin=(0.80, 0.65, 0.52)),
)


@dataclass(frozen=True)
class Painted:
    """A painted frame and its people: ``labels`` (H, W) int16, the person each pixel shows (-1:
    none); ``areas`` (P,) each person's drawn pixels before nearer people cover them; ``boxes``
    each person's silhouette box (x0, y0, x1, y1), exclusive ends, occluded parts included; None
    where nothing of them is in the image."""

    image: np.ndarray
    labels: np.ndarray
    areas: np.ndarray
    boxes: list[tuple[int, int, int, int] | None]

    def visibility(self, person: int) -> float:
        """The fraction of the person's drawn pixels that no nearer person covers (0 if none drawn)."""
        return float((self.labels == person).sum() / self.areas[person]) if self.areas[person] else 0.0


@dataclass(frozen=True)
class _Part:
    """One body part: SMPL joints (HEAD_CENTRE for the head sphere), their parents within the
    part (-1: none), which colour of :class:`MannequinColours`, and the joint and bone radii (m)."""

    name: str
    joints: tuple[int, ...]
    parents: tuple[int, ...]
    colour: str
    joint_radius_m: float
    bone_radius_m: float

    @property
    def style_key(self) -> tuple:
        """Parts that share this key share one renderer."""
        return (self.parents, self.joint_radius_m, self.bone_radius_m)


_HEAD_CENTRE = 25  # index of the head sphere's centre, appended after SMPL's 24 and the head top
_PARTS = (
    _Part("torso", (0, 3, 6, 9, 13, 14, 1, 2), (-1, 0, 1, 2, 3, 3, 0, 0), "shirt", 0.085, 0.075),
    _Part("neck", (NECK, HEAD), (-1, 0), "skin", 0.045, 0.045),
    _Part("head", (_HEAD_CENTRE,), (-1,), "skin", HEAD_RADIUS_M, HEAD_RADIUS_M),
    _Part("left_arm", (16, 18, 20, 22), (-1, 0, 1, 2), "skin", 0.05, 0.04),
    _Part("right_arm", (17, 19, 21, 23), (-1, 0, 1, 2), "skin", 0.05, 0.04),
    _Part("left_upper_arm", (13, 16), (-1, 0), "shirt", 0.06, 0.055),
    _Part("right_upper_arm", (14, 17), (-1, 0), "shirt", 0.06, 0.055),
    _Part("left_leg", (1, 4, 7, 10), (-1, 0, 1, 2), "trousers", 0.065, 0.06),
    _Part("right_leg", (2, 5, 8, 11), (-1, 0, 1, 2), "trousers", 0.065, 0.06),
)


def head_up(joints: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors from the neck to the head joint of (..., J >= 16, 3) joints."""
    up = joints[..., HEAD, :] - joints[..., NECK, :]
    return up / np.linalg.norm(up, axis=-1, keepdims=True)


class MannequinPainter:
    """Draws people as mannequins: body parts (spheres and cylinders) in back-to-front order.

    Each part is one :class:`~vidforecast.outputs.render.SkeletonRenderer` call (its own radii); parts
    are composited from the farthest to the nearest (people by pelvis depth, parts within a
    person by mean depth), a painter's algorithm that is right for bodies seen from the side or
    the front.
    """

    def __init__(self, cam: SceneCamera) -> None:
        from vidforecast.outputs.mesh import SkeletonStyle
        from vidforecast.outputs.render import SkeletonRenderer

        self._renderers: dict[tuple, SkeletonRenderer] = {}
        for part in _PARTS:
            if part.style_key not in self._renderers:
                style = SkeletonStyle(
                    joint_radius_m=part.joint_radius_m,
                    bone_radius_m=part.bone_radius_m,
                    sphere_subdivisions=3 if part.joint_radius_m > FINE_SPHERE_RADIUS_M else 2,
                    cylinder_sections=16,
                )
                self._renderers[part.style_key] = SkeletonRenderer(cam.intrinsics, np.array(part.parents), style)

    def paint(self, frame_bgr: np.ndarray, people: list[tuple[np.ndarray, MannequinColours]]) -> np.ndarray:
        """people: (joints_cam (25, 3) as :class:`~.detections.PersonTruth` holds them, colours)."""
        return self.paint_people(frame_bgr, people).image

    def paint_people(self, frame_bgr: np.ndarray, people: list[tuple[np.ndarray, MannequinColours]]) -> Painted:
        """As :meth:`paint`, and which person each pixel shows (for ground-truth boxes and visibility)."""
        from vidforecast.outputs.composite import composite

        out = frame_bgr
        h, w = frame_bgr.shape[:2]
        labels = np.full((h, w), -1, np.int16)
        areas = np.zeros(len(people), np.int64)
        boxes: list[tuple[int, int, int, int] | None] = [None] * len(people)
        for p in sorted(range(len(people)), key=lambda k: -float(people[k][0][0, 2])):
            joints, colours = people[p]
            ext = np.concatenate([joints[:25], (joints[HEAD] + HEAD_CENTRE_ABOVE_M * head_up(joints))[None]])
            parts = []
            for part in _PARTS:
                pts = ext[list(part.joints)]
                rgb = getattr(colours, part.colour)
                parts.append((float(pts[:, 2].mean()), pts, self._renderers[part.style_key], rgb))
            mine = np.zeros((h, w), bool)
            for _, pts, renderer, rgb in sorted(parts, key=lambda q: -q[0]):
                crop = renderer.render_crop([(pts, (*rgb, 1.0))])
                out = composite(out, crop)
                ch, cw = crop.rgba.shape[:2]
                mine[crop.y0 : crop.y0 + ch, crop.x0 : crop.x0 + cw] |= crop.rgba[..., 3] > OPAQUE_ALPHA
            areas[p] = int(mine.sum())
            if areas[p]:
                labels[mine] = p  # nearer people are drawn later and overwrite
                rows, cols = np.nonzero(mine.any(1))[0], np.nonzero(mine.any(0))[0]
                boxes[p] = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
        return Painted(out, labels, areas, boxes)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
