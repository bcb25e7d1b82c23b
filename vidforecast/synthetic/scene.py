"""The synthetic scene: the camera that films it, the sky and floor, shadows, the label.

Camera (:class:`SceneCamera`)
    A pinhole at ``position_m`` (world, y up) looking along world -z, level unless pitched down
    by ``pitch_deg`` (about its x axis; a high camera over a crowd). Its axes are
    OpenCV's (x right, y down, z forward): ``R_CW = diag(1, -1, -1)``
    (:data:`vidforecast.geometry.trajectory.R_CW`, the pipeline's own camera-to-world turn) holds the
    camera axes as columns in world coordinates, so a world point p is ``R_CW.T @ (p - position_m)``
    in the camera frame, and a world rotation R (a body's global orientation) is ``R_CW.T @ R`` there
    (pitched: :attr:`SceneCamera.r_cw` in place of ``R_CW``).
    Focal length f = sqrt(W^2 + H^2) by default (the project's default guess, so the pipeline's
    default intrinsics are the true ones), principal point (W/2, H/2), square pixels, pixel
    centres at integers (as :mod:`vidforecast.geometry.camera` and the renderer use them).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vidforecast.geometry.camera import Intrinsics
from vidforecast.geometry.trajectory import R_CW

# nearest camera-frame depth (m) at which something is still drawn: closer, or behind, is skipped
MIN_DEPTH_M = 0.3
# cv2 draws with 4 fractional bits (shift=4): coordinates are given in 1/16 px for anti-aliasing
SUBPIXEL_SHIFT = 4
SUBPIXEL = 1 << SUBPIXEL_SHIFT

# backdrop colours (BGR): the sky from the top of the image down to the horizon, the floor from
# the horizon (far) down to the bottom row (near)
SKY_TOP_BGR, SKY_LOW_BGR = np.array([200.0, 160.0, 120.0]), np.array([235.0, 225.0, 215.0])
FLOOR_FAR_BGR, FLOOR_NEAR_BGR = np.array([175.0, 180.0, 185.0]), np.array([120.0, 128.0, 135.0])
FLOOR_GAMMA = 0.6  # the floor darkens faster near the horizon than near the camera
GRID_NEAR_M, GRID_FAR_M, GRID_HALF_WIDTH_M = 1.0, 40.0, 30.0  # the floor grid's extent (1 m squares)
GRID_FADE_M = 25.0  # grid lines fade into the floor colour over this distance
SHADOW_DARKNESS = 0.35  # the shadow's centre keeps 1 - this of the floor's brightness


@dataclass(frozen=True)
class SceneCamera:
    """A pinhole camera at ``position_m`` (world, y up, metres) looking along world -z, pitched down
    by ``pitch_deg`` (0: level).

    Camera axes are OpenCV's; see the module docstring. ``focal_px`` None: sqrt(W^2 + H^2).
    """

    width: int
    height: int
    position_m: tuple[float, float, float] = (0.0, 1.0, 0.0)
    focal_px: float | None = None
    pitch_deg: float = 0.0

    @property
    def r_cw(self) -> np.ndarray:
        """(3, 3) the camera axes as columns in world coordinates: ``R_CW`` turned down by the pitch."""
        t = np.radians(self.pitch_deg)
        down = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(t), np.sin(t)], [0.0, -np.sin(t), np.cos(t)]])
        return down @ R_CW

    @property
    def horizon_row(self) -> float:
        """The image row of the horizon (above the image, negative, for a camera pitched well down)."""
        return self.intrinsics.cy - self.f * float(np.tan(np.radians(self.pitch_deg)))

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.default(self.width, self.height, self.focal_px)

    @property
    def f(self) -> float:
        return self.intrinsics.fx

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> camera frame: ``r_cw.T @ (p - position)``."""
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.position_m)) @ self.r_cw  # row form of R^T p

    def rotation_to_camera(self, rot_world: np.ndarray) -> np.ndarray:
        """(..., 3, 3) world-frame rotations (e.g. SMPL global orientations) -> ``r_cw.T @ R``."""
        return self.r_cw.T @ np.asarray(rot_world, dtype=np.float64)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> (..., 2) pixels (:func:`vidforecast.geometry.camera.project`)."""
        return self.intrinsics.project(points_cam)


def _backdrop(cam: SceneCamera) -> np.ndarray:
    """BGR uint8: the sky gradient above the horizon, the floor gradient below, no grid yet."""
    horizon = cam.horizon_row
    v = np.arange(cam.height, dtype=np.float64)[:, None]
    a = np.clip(v / max(horizon, 1.0), 0, 1)[..., None]
    sky = (1 - a) * SKY_TOP_BGR + a * SKY_LOW_BGR
    b = np.clip((v - horizon) / max(cam.height - horizon, 1.0), 0, 1)[..., None] ** FLOOR_GAMMA
    floor = (1 - b) * FLOOR_FAR_BGR + b * FLOOR_NEAR_BGR
    img = np.where((v < horizon)[..., None], sky, floor) * np.ones((1, cam.width, 1))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)  # anti-aliased lines need 8 bits


def _floor_line(img: np.ndarray, cam: SceneCamera, p0: tuple, p1: tuple, distance_m: float) -> None:
    """One anti-aliased grid line from world p0 to p1 (in place), faded by its distance."""
    shade = np.clip(distance_m / GRID_FADE_M, 0, 1)
    pts = cam.project(cam.world_to_camera(np.array([p0, p1])))
    colour = tuple(float(c) for c in (1 - shade) * FLOOR_NEAR_BGR * 0.72 + shade * FLOOR_FAR_BGR)
    ends = [tuple(int(x) for x in np.rint(pt * SUBPIXEL)) for pt in pts]
    cv2.line(img, ends[0], ends[1], colour, 1, cv2.LINE_AA, shift=SUBPIXEL_SHIFT)


def background(cam: SceneCamera) -> np.ndarray:
    """BGR uint8: a sky gradient above the horizon, a floor with a 1 m grid fading with distance."""
    img = _backdrop(cam)
    cz = cam.position_m[2]
    for z in np.arange(-np.ceil(GRID_NEAR_M), -GRID_FAR_M, -1.0):  # lines across, one per metre of depth
        d = cz - z
        _floor_line(img, cam, (-4 * d, 0.0, z), (4 * d, 0.0, z), d)
    for x in np.arange(-GRID_HALF_WIDTH_M, GRID_HALF_WIDTH_M + 1.0, 1.0):  # along the depth, 1 m pieces that fade
        for z in np.arange(-GRID_NEAR_M, -GRID_FAR_M, -1.0):
            _floor_line(img, cam, (x, 0.0, z), (x, 0.0, z - 1.0), cz - z)
    return img


def draw_shadow(img: np.ndarray, cam: SceneCamera, pelvis_world_xz: np.ndarray, radius_m: float = 0.35) -> None:
    """A soft dark ellipse on the floor under a person (in place)."""
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack(
        [
            pelvis_world_xz[0] + radius_m * np.cos(ang),
            np.zeros_like(ang),
            pelvis_world_xz[1] + 0.8 * radius_m * np.sin(ang),
        ],
        axis=1,
    )
    pc = cam.world_to_camera(ring)
    if not np.all(pc[:, 2] > MIN_DEPTH_M):
        return
    pts = np.rint(cam.project(pc) * SUBPIXEL).astype(np.int32)
    x0, y0 = np.maximum(pts.min(axis=0) // SUBPIXEL - 8, 0)
    x1, y1 = pts.max(axis=0) // SUBPIXEL + 8
    x1, y1 = min(x1, img.shape[1]), min(y1, img.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), np.float32)
    cv2.fillPoly(mask, [pts - np.array([x0, y0]) * SUBPIXEL], 1.0, cv2.LINE_AA, shift=SUBPIXEL_SHIFT)
    mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, (pts[:, 1].max() - pts[:, 1].min()) / SUBPIXEL / 6))
    roi = img[y0:y1, x0:x1].astype(np.float32)
    img[y0:y1, x0:x1] = (roi * (1 - SHADOW_DARKNESS * mask[..., None])).astype(np.uint8)


def draw_label(img: np.ndarray, text: str) -> None:
    """Small white text with a dark outline in the top-left corner (in place)."""
    scale = max(0.4, img.shape[0] / 1080.0)
    org = (int(12 * scale / 0.5), int(26 * scale / 0.5))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (40, 40, 40), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
