"""Ground truth -> FrankMocap-like predictions: what a detector and body regressor would write.

What each prediction file holds, per detected person (see :func:`frame_detections`)
    - ``body_bbox_list``: the box around the projected joints (plus margins in metres that
      cover the mannequin's thickness and head), each edge jittered (by less than the margins),
      rounded to integers, clipped to the image;
    - crop: FrankMocap's (1.2 x the box's longer side, :func:`~vidforecast.inputs.frankmocap_writer.crop_of_bbox`);
    - ``pred_camera`` [s, tx, ty]: FITTED by least squares
      (:func:`~vidforecast.inputs.frankmocap_writer.fit_weak_perspective`) so that the
      weak-perspective image of the body-space joints matches their true perspective image, then
      s jittered. Body space is SMPL's model space as FrankMocap uses it: the pelvis sits at
      ``camera.SMPL_PELVIS_REST_M`` (J0), not at the origin, so the points fitted are
      ``joints_cam - pelvis_cam + J0`` (:func:`~vidforecast.inputs.frankmocap_writer.body_space`).
      (A weak camera fitted to a whole body puts the body's scale at roughly the pelvis depth, so
      the reader's ``2 f / (s b) + J0_z`` is biased by about +J0_z = 2.8 cm on top of the noise;
      real FrankMocap outputs share that property.)
    - ``pred_body_pose``: the true SMPL pose with noise on every joint (a random rotation of
      about ``pose_rad`` per axis, applied in each joint's frame). Its global orientation is in
      the camera frame *as seen through the crop*, like FrankMocap's regressor gives it
      (:func:`~vidforecast.inputs.frankmocap_writer.orientation_in_crop`); the project's reader
      (``trajectory_of``) applies ``R_ray @`` and gets the camera-frame orientation back.
      ``crop_relative_orientation=False`` writes ``R_cam`` itself.
    - ``pred_betas`` zeros (the mean shape, what the mannequin's skeleton is);
    - ``pred_joints_img`` (49, 3): the true perspective projection of the SMPL joint that each
      of the 49 stands for (:data:`~vidforecast.inputs.frankmocap_writer.JOINTS49_FROM_SMPL`:
      exact for the 14 of ``SMPL_TO_JOINTS49``, the nearest SMPL joint or the head's top for the
      others), jittered, z column 0.

Gaps, as a detector and regressor make them
    A person is not detected where they are off-screen (less than ``min_inside`` of their box in
    the image), hidden (more than ``max_hidden`` of their box behind a nearer person's box), or
    missed at random (``drop_prob`` per person and frame). People in a frame are sorted by bbox
    area, largest first, as FrankMocap sorts them: list position is not an identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vidforecast.core import skeleton as smpl
from vidforecast.core.motion import SmplMotion
from vidforecast.core.rotations import aa_to_matrix, matrix_to_aa
from vidforecast.inputs.frankmocap_writer import (
    JOINTS49_FROM_SMPL,
    body_space,
    crop_window,
    fit_weak_perspective,
    orientation_in_crop,
    person_from_params,
)
from vidforecast.synthetic.mannequin import HEAD, HEAD_CENTRE_ABOVE_M, HEAD_RADIUS_M, head_up
from vidforecast.synthetic.scene import MIN_DEPTH_M, SceneCamera

# detector-box margins beyond the projected joints (metres at the person's depth): the
# mannequin's thickness, its head above the head-top point, its soles below the foot joints
BOX_MARGIN_SIDE_M, BOX_MARGIN_TOP_M, BOX_MARGIN_BOTTOM_M = 0.09, 0.03, 0.07
BBOX_CLIP_SIGMA = 2.5  # box-edge jitter is cut off here, inside the margins (EstimatorNoise.bbox_rel)
MIN_BOX_AREA_PX2 = 1e-9  # guards the overlap fractions against an empty box
# why a person has no entry in a frame (FrameResult.reasons); the first two mean "not in view"
ABSENT, OFFSCREEN, HIDDEN, DROPPED, NONE_ENTRY = "absent", "offscreen", "hidden", "dropped", "none"
NOT_IN_VIEW = (ABSENT, OFFSCREEN)


@dataclass
class EstimatorNoise:
    """How far the written predictions stray from the truth (standard deviations), and the gaps.

    pose_rad: per axis, every joint; scale_rel: relative jitter of s; cam_t: jitter of tx, ty
    (crop units); bbox_rel: per box edge, as a fraction of the box's height (0.008: 2-3 px for a
    person 300 px tall), clipped at 2.5 sigma, which stays inside the box's margins, so the box
    always holds the joints; joints_px: per coordinate of pred_joints_img.
    drop_prob: chance a visible person is missed in a frame; min_inside: fraction of the box
    that must be in the image; max_hidden: fraction of a box behind a nearer person's box beyond
    which the farther person is missed.
    """

    pose_rad: float = 0.04
    scale_rel: float = 0.025
    cam_t: float = 0.004
    bbox_rel: float = 0.008
    joints_px: float = 2.0
    drop_prob: float = 0.02
    min_inside: float = 0.75
    max_hidden: float = 0.6

    @staticmethod
    def none() -> EstimatorNoise:
        """Exact predictions, and no random misses (off-screen and hidden people are still missed)."""
        return EstimatorNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class PersonTruth:
    """One person over the clip, camera frame. Frames outside the motion are NaN / False."""

    pose_cam: np.ndarray  # (F, 72) global orientation in the camera frame
    pelvis_cam: np.ndarray  # (F, 3)
    joints_cam: np.ndarray  # (F, 25, 3): SMPL's 24 and the head top (frankmocap_writer.HEAD_TOP)
    present: np.ndarray  # (F,) bool


def person_truth(motion: SmplMotion, cam: SceneCamera, n_frames: int) -> PersonTruth:
    """Ground truth of a motion (already at the clip's fps) in the camera frame, over ``n_frames``."""
    m = min(motion.n_frames, n_frames)
    pose = np.asarray(motion.pose_aa[:m], dtype=np.float64)
    joints_w = smpl.forward_kinematics_np(pose, np.asarray(motion.translation_m[:m], dtype=np.float64))
    head_top = joints_w[:, HEAD] + (HEAD_CENTRE_ABOVE_M + HEAD_RADIUS_M) * head_up(joints_w)
    joints_w = np.concatenate([joints_w, head_top[:, None]], axis=1)
    pose_cam = pose.copy()
    pose_cam[:, :3] = matrix_to_aa(cam.rotation_to_camera(aa_to_matrix(pose[:, :3])))
    out = PersonTruth(
        np.full((n_frames, 72), np.nan),
        np.full((n_frames, 3), np.nan),
        np.full((n_frames, 25, 3), np.nan),
        np.zeros(n_frames, bool),
    )
    out.pose_cam[:m] = pose_cam
    out.joints_cam[:m] = cam.world_to_camera(joints_w)
    out.pelvis_cam[:m] = out.joints_cam[:m, 0]
    out.present[:m] = True
    return out


def joints_box(joints_cam: np.ndarray, cam: SceneCamera) -> np.ndarray | None:
    """[x0, y0, x1, y1] px: the projected joints (25, 3) plus the mannequin margins; None if behind."""
    if not np.all(joints_cam[:, 2] > MIN_DEPTH_M):
        return None
    px = cam.project(joints_cam)
    m = cam.f / float(joints_cam[0, 2])  # pixels per metre at the pelvis
    return np.array(
        [
            px[:, 0].min() - BOX_MARGIN_SIDE_M * m,
            px[:, 1].min() - BOX_MARGIN_TOP_M * m,
            px[:, 0].max() + BOX_MARGIN_SIDE_M * m,
            px[:, 1].max() + BOX_MARGIN_BOTTOM_M * m,
        ]
    )


def _area(box: np.ndarray) -> float:
    return float(max(box[2] - box[0], 0.0) * max(box[3] - box[1], 0.0))


def _fraction_inside(box: np.ndarray, other: np.ndarray) -> float:
    """The fraction of ``box``'s area inside ``other`` (both [x0, y0, x1, y1]); not an IoU."""
    overlap = np.array([max(box[0], other[0]), max(box[1], other[1]), min(box[2], other[2]), min(box[3], other[3])])
    return _area(overlap) / max(_area(box), MIN_BOX_AREA_PX2)


@dataclass
class FrameResult:
    persons: list[dict | None]  # in FrankMocap's order (bbox area, largest first)
    order: list[int]  # person id of each entry
    reasons: dict[int, str]  # person id -> why not detected (ABSENT, OFFSCREEN, HIDDEN, DROPPED, NONE_ENTRY, ...)


@dataclass
class _Draws:
    """One person's random draws for one frame, all standard normal but ``drop`` (uniform)."""

    drop: float
    bbox: np.ndarray  # (4,)
    scale: float
    cam_t: np.ndarray  # (2,)
    pose: np.ndarray  # (24, 3)
    joints: np.ndarray  # (49, 2)

    @staticmethod
    def of(rng: np.random.Generator) -> _Draws:
        # keyword arguments are evaluated in this order: the stream is the same whatever is used
        return _Draws(
            drop=rng.random(),
            bbox=rng.normal(0.0, 1.0, 4),
            scale=rng.normal(0.0, 1.0),
            cam_t=rng.normal(0.0, 1.0, 2),
            pose=rng.normal(0.0, 1.0, (24, 3)),
            joints=rng.normal(0.0, 1.0, (49, 2)),
        )


def _visible_boxes(
    truths: list[PersonTruth], frame: int, cam: SceneCamera, noise: EstimatorNoise
) -> tuple[dict[int, np.ndarray], dict[int, str]]:
    """The true boxes of the people in view, and why the others are not (absent, off-screen, hidden)."""
    image = np.array([0.0, 0.0, cam.width - 1.0, cam.height - 1.0])
    reasons: dict[int, str] = {}
    boxes: dict[int, np.ndarray] = {}
    for p, tr in enumerate(truths):
        if not tr.present[frame]:
            reasons[p] = ABSENT
            continue
        box = joints_box(tr.joints_cam[frame], cam)
        if box is None or _fraction_inside(box, image) < noise.min_inside:
            reasons[p] = OFFSCREEN
        else:
            boxes[p] = box
    depth = {p: truths[p].pelvis_cam[frame, 2] for p in boxes}
    for p in boxes:
        for q in boxes:
            nearer = q != p and depth[q] < depth[p]
            if nearer and _fraction_inside(boxes[p], boxes[q]) > noise.max_hidden:
                reasons[p] = HIDDEN
    return boxes, reasons


def _detector_bbox(box: np.ndarray, cam: SceneCamera, noise: EstimatorNoise, draws: _Draws) -> np.ndarray:
    """[x, y, w, h]: the true box with each edge jittered, rounded to pixels, clipped to the image."""
    W, H = cam.width, cam.height
    box = box + noise.bbox_rel * (box[3] - box[1]) * np.clip(draws.bbox, -BBOX_CLIP_SIGMA, BBOX_CLIP_SIGMA)
    box = np.clip(np.rint(box), [0, 0, 0, 0], [W - 1, H - 1, W - 1, H - 1])
    return np.array([box[0], box[1], box[2] - box[0], box[3] - box[1]])


def _noisy_pose(pose_cam: np.ndarray, noise: EstimatorNoise, draws: _Draws) -> np.ndarray:
    """(72,) the true pose, each joint turned by a small random rotation in its own frame."""
    pose = pose_cam.copy()
    if noise.pose_rad > 0:
        pose = matrix_to_aa(aa_to_matrix(pose.reshape(24, 3)) @ aa_to_matrix(noise.pose_rad * draws.pose))
        pose = pose.reshape(72)
    return pose


def _prediction(
    tr: PersonTruth,
    frame: int,
    box: np.ndarray,
    cam: SceneCamera,
    noise: EstimatorNoise,
    draws: _Draws,
    crop_relative_orientation: bool,
) -> tuple[np.ndarray, dict]:
    """One person's detector box [x, y, w, h] and FrankMocap-like dict (see the module docstring)."""
    bbox = _detector_bbox(box, cam, noise, draws)
    centre, side = crop_window(bbox)
    joints = tr.joints_cam[frame]
    px = cam.project(joints)
    wp = fit_weak_perspective(body_space(joints[:24]), px[:24], centre, side)
    wp[0] *= 1.0 + noise.scale_rel * draws.scale
    wp[1:] += noise.cam_t * draws.cam_t
    pose = _noisy_pose(tr.pose_cam[frame], noise, draws)
    if crop_relative_orientation:
        pose[:3] = orientation_in_crop(pose[:3], centre, cam.intrinsics)
    j49 = np.zeros((49, 3))
    j49[:, :2] = px[JOINTS49_FROM_SMPL] + noise.joints_px * draws.joints
    return bbox, person_from_params(pose, np.zeros(10), wp, bbox, j49)


def frame_detections(
    truths: list[PersonTruth],
    frame: int,
    cam: SceneCamera,
    noise: EstimatorNoise,
    rng: np.random.Generator,
    none_person: int | None = None,
    crop_relative_orientation: bool = True,
) -> FrameResult:
    """The FrankMocap-like person dicts of one frame (see the module docstring).

    ``none_person``: the person whose entry is written as ``None`` (a failed regression); it
    still takes its place in the order by its box.
    """
    boxes, reasons = _visible_boxes(truths, frame, cam, noise)
    detected: list[tuple[float, int, dict | None]] = []
    for p in range(len(truths)):
        # one draw per person and frame whatever happens, so changing one frame's gaps leaves the
        # others' noise as it was
        draws = _Draws.of(rng)
        if p in reasons or p not in boxes:
            continue
        if draws.drop < noise.drop_prob:
            reasons[p] = DROPPED
            continue
        bbox, person = _prediction(truths[p], frame, boxes[p], cam, noise, draws, crop_relative_orientation)
        if none_person == p:
            reasons[p] = NONE_ENTRY
        detected.append((bbox[2] * bbox[3], p, None if none_person == p else person))
    detected.sort(key=lambda d: -d[0])
    return FrameResult([d[2] for d in detected], [d[1] for d in detected], reasons)
