"""Camera geometry: pinhole intrinsics, FrankMocap's weak-perspective crop camera -> metres.

Conventions: the camera frame has OpenCV axes (x right, y down, z forward), metres; pixels
are (u, v) with u to the right and v down, the centre of the top-left pixel at (0, 0) as in
FrankMocap's own image coordinates.

What FrankMocap's camera locates
--------------------------------
FrankMocap (``bodymocap/body_mocap_api.py`` ``BodyMocap.regress``) runs its SMPL layer
(``bodymocap/models/smpl.py``, smplx's ``SMPL`` built with ``create_transl=False``) with no
translation and maps every body-space point X with ``mocap_utils/coordconv.py``
``convert_smpl_to_bbox`` (``(s * X + [tx, ty]) * 112``) then ``convert_bbox_to_oriIm``
(``/ r + bbox_top_left + 112 / r``), i.e. ``u = c + (b / 2) (s X[:2] + [tx, ty])`` with crop side
``b = 224 / r`` and crop centre ``c = bbox_top_left + b / 2``. The body space is SMPL's model
space: its origin is the SMPL **model origin, not the pelvis**. In smplx's ``lbs`` the global
orientation rotates the body about the rest pelvis joint ``J0 = J_regressor[0] @ v_shaped``, so
the posed pelvis sits at ``X = J0(betas)`` whatever the pose, about (0.00, -0.22, 0.03) m for the
SMPL neutral mean shape (:data:`SMPL_PELVIS_REST_M`; SMPL-X's J0 differs by about 13 cm).

So :func:`weak_to_perspective` gives the translation of the **SMPL model origin** (the point
X = 0), and the pelvis (SMPL joint 0, what :class:`vidforecast.core.motion.SmplMotion` calls the
translation) is found by :func:`pelvis_translation`: it puts the pelvis on the viewing ray through
its own projected pixel (``pred_joints_img[8]``, OpenPose MidHip, which FrankMocap's joint map
fills from SMPL joint 0), at depth ``tz + J0_z``. That pixel carries the exact ``J0`` of the
person's betas and body model (SMPL or SMPL-X); only when ``joints_img`` is missing is the mean
SMPL ``J0`` used to predict it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vidforecast.core.rotations import aa_to_matrix, rotation_between_aa

IMG_RES = 224  # FrankMocap's crop resolution (pixels)
# SMPL neutral mean-shape rest pelvis joint J0 = J_regressor[0] @ v_template, metres, in SMPL's
# model space (y up at identity orientation). These numbers are the first row of ``smpl_offsets``
# in Stanford-TML/EDGE's ``vis.py`` (MIT; derived from the SMPL mean shape); public
# AMASS-processing code uses the same root offset for zero-beta SMPL-H (to 4e-7 m). The true J0
# moves with betas and gender by about a centimetre.
SMPL_PELVIS_REST_M = np.array([-0.00179506, -0.22333345, 0.02821913])
# SMPL joint -> index in FrankMocap's 49 joints (docs/frankmocap_format.md, "Joints")
SMPL_TO_JOINTS49 = {0: 8, 1: 12, 2: 9, 4: 13, 5: 10, 7: 14, 8: 11, 12: 1, 16: 5, 17: 2, 18: 6, 19: 3, 20: 7, 21: 4}
PELVIS_JOINT49 = 8
# median absolute deviation -> standard deviation of a normal distribution (robust sigma)
_MAD_TO_SIGMA = 1.4826
# smooth_scale: residuals beyond this many robust sigmas are outliers (single-frame glitches)
_OUTLIER_SIGMAS = 3.0


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: focal lengths fx, fy and principal point cx, cy in pixels; image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @staticmethod
    def default(width: int, height: int, focal_px: float | None = None) -> Intrinsics:
        """Square pixels, principal point at the image centre (W/2, H/2).

        Without a known focal length, f = sqrt(W^2 + H^2) (the image diagonal in pixels, a field
        of view of about 53 degrees across the diagonal), the usual guess of CLIFF and
        4D-Humans. Depth scales linearly with f: a wrong guess scales every distance.
        """
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, not {width}x{height}")
        f = float(np.hypot(width, height)) if focal_px is None else float(focal_px)
        if not f > 0:
            raise ValueError(f"focal length must be positive, not {f}")
        return Intrinsics(fx=f, fy=f, cx=width / 2.0, cy=height / 2.0, width=int(width), height=int(height))

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> (..., 2) pixels (see :func:`project`)."""
        return project(points_cam, self)

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) calibration matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def crop_geometry(det) -> tuple[np.ndarray, float]:
    """(crop centre c (2,) px, crop side b px) of a detection's 224x224 crop.

    b = 224 / bbox_scale_ratio, c = bbox_top_left + b / 2 (as ``convert_bbox_to_oriIm`` uses them).
    """
    side = IMG_RES / float(det.bbox_scale_ratio)
    centre = np.asarray(det.bbox_top_left, dtype=np.float64).reshape(2) + side / 2.0
    return centre, side


def weak_to_perspective(camera_wp, crop_centre, crop_side, intr: Intrinsics) -> np.ndarray:
    """(..., 3) camera-frame translation (metres) of the SMPL model origin (body-space X = 0).

    camera_wp (..., 3) ``[s, tx, ty]``; crop_centre (..., 2) px; crop_side (...,) px. The weak
    camera gives s * b / 2 pixels per metre at the body's depth, and a pinhole gives f / Z, so

        tz = (fx + fy) / (s b)                       (= 2 f / (s b) for square pixels)
        tx = tz (c_x + (b/2) tx_wp - cx) / fx        (= tx_wp / s + 2 (c_x - cx) / (s b))
        ty = tz (c_y + (b/2) ty_wp - cy) / fy

    i.e. the format doc's formulas with the intrinsics' principal point in place of (W/2, H/2):
    the origin lies on the ray through the pixel the weak camera maps it to, at depth tz.
    The pelvis is not at the origin: see :func:`pelvis_translation`.
    """
    cam = np.asarray(camera_wp, dtype=np.float64)
    c = np.asarray(crop_centre, dtype=np.float64)
    b = np.asarray(crop_side, dtype=np.float64)
    s, tx, ty = cam[..., 0], cam[..., 1], cam[..., 2]
    tz = (intr.fx + intr.fy) / (s * b)
    u0 = c[..., 0] + 0.5 * b * tx
    v0 = c[..., 1] + 0.5 * b * ty
    return np.stack([tz * (u0 - intr.cx) / intr.fx, tz * (v0 - intr.cy) / intr.fy, tz], axis=-1)


def weak_project(points_body, camera_wp, crop_centre, crop_side) -> np.ndarray:
    """FrankMocap's image of body-space points: (..., N, 3) -> (..., N, 2) px.

    u = c + (b/2) (s X[:2] + [tx, ty]); camera_wp (..., 3), crop_centre (..., 2), crop_side (...,).
    """
    X = np.asarray(points_body, dtype=np.float64)
    cam = np.asarray(camera_wp, dtype=np.float64)[..., None, :]
    c = np.asarray(crop_centre, dtype=np.float64)[..., None, :]
    b = np.asarray(crop_side, dtype=np.float64)[..., None, None]
    return c + 0.5 * b * (cam[..., :1] * X[..., :2] + cam[..., 1:])


def pelvis_pixel(det) -> np.ndarray:
    """(2,) px: where FrankMocap drew the pelvis (SMPL joint 0).

    ``joints_img[8]`` when the detection has joints, else the weak projection of the mean-shape
    SMPL pelvis :data:`SMPL_PELVIS_REST_M`.
    """
    if det.joints_img is not None:
        return np.asarray(det.joints_img, dtype=np.float64)[PELVIS_JOINT49, :2].copy()
    c, b = crop_geometry(det)
    return weak_project(SMPL_PELVIS_REST_M[None], det.camera_wp, c, b)[0]


def pelvis_translation(camera_wp, crop_centre, crop_side, pelvis_px, intr: Intrinsics) -> np.ndarray:
    """(..., 3) camera-frame pelvis (SMPL joint 0) position, metres.

    Depth: the weak camera's tz (:func:`weak_to_perspective`) plus the pelvis's body-space depth
    J0_z (mean SMPL shape, 2.8 cm). Lateral: on the ray through ``pelvis_px`` (..., 2), its pixel
    (:func:`pelvis_pixel`). Pass a smoothed s in ``camera_wp`` to smooth the depth; the pelvis
    stays on its observed ray.
    """
    z = weak_to_perspective(camera_wp, crop_centre, crop_side, intr)[..., 2] + SMPL_PELVIS_REST_M[2]
    p = np.asarray(pelvis_px, dtype=np.float64)
    return np.stack([z * (p[..., 0] - intr.cx) / intr.fx, z * (p[..., 1] - intr.cy) / intr.fy, z], axis=-1)


def project(points_cam, intr: Intrinsics) -> np.ndarray:
    """Pinhole projection of camera-frame points (..., 3) metres -> (..., 2) pixels."""
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    return np.stack([intr.fx * p[..., 0] / z + intr.cx, intr.fy * p[..., 1] / z + intr.cy], axis=-1)


def crop_ray_rotation(crop_centre, intr: Intrinsics) -> np.ndarray:
    """(..., 3, 3): the rotation of :func:`crop_ray_aa` as matrices."""
    return aa_to_matrix(crop_ray_aa(crop_centre, intr))


def crop_ray_aa(crop_centre, intr: Intrinsics) -> np.ndarray:
    """(..., 3) axis-angle: the smallest rotation taking +z onto the viewing ray through ``crop_centre``.

    FrankMocap's regressor saw only the crop, so its global orientation is relative to the crop's
    viewing direction; ``R_ray @ R_crop`` is the orientation in the camera frame (the correction of
    CLIFF / SPEC for people away from the image centre). Identity at the principal point.
    """
    c = np.asarray(crop_centre, dtype=np.float64)
    ray = np.stack([(c[..., 0] - intr.cx) / intr.fx, (c[..., 1] - intr.cy) / intr.fy, np.ones(c.shape[:-1])], axis=-1)
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), ray.shape)
    return rotation_between_aa(z, ray)


def reprojection_error_px(joints_cam, joints_img, intr: Intrinsics) -> float:
    """Mean pixel distance between the projection of SMPL joints and FrankMocap's 2D joints.

    joints_cam (24, 3) camera-frame SMPL joints, metres; joints_img (49, 3) FrankMocap's
    ``pred_joints_img``. Mean over the 14 SMPL joints that have a counterpart in the 49
    (:data:`SMPL_TO_JOINTS49`).
    """
    joints_cam = np.asarray(joints_cam, dtype=np.float64)
    joints_img = np.asarray(joints_img, dtype=np.float64)
    smpl_idx = list(SMPL_TO_JOINTS49)
    img_idx = [SMPL_TO_JOINTS49[j] for j in smpl_idx]
    uv = project(joints_cam[smpl_idx], intr)
    return float(np.linalg.norm(uv - joints_img[img_idx, :2], axis=-1).mean())


def _windows(t: np.ndarray, half: float, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi) of the samples within +-half of each time ``at`` (default: every sample's own)."""
    at = t if at is None else at
    return (np.searchsorted(t, at - half - 1e-9, side="left"), np.searchsorted(t, at + half + 1e-9, side="right"))


_SHORT = 64  # up to this many samples, every window's median in one call (a K x K table)


def _window_median(t: np.ndarray, x: np.ndarray, half: float) -> np.ndarray:
    if len(t) and t[-1] - t[0] <= half + 0.5e-9:  # every window holds every sample (_windows' 1e-9 slack)
        return np.full(len(t), np.median(x))
    lo, hi = _windows(t, half)
    if len(t) <= _SHORT:  # the stream engine's past-only windows, one per frame: no loop per sample
        k = np.arange(len(t))
        inside = (k[None, :] >= lo[:, None]) & (k[None, :] < hi[:, None])
        rows = np.sort(np.where(inside, x[None, :], np.inf), axis=1)  # each window's values first, in order
        n = hi - lo
        return 0.5 * (rows[k, (n - 1) // 2] + rows[k, n // 2])
    return np.array([np.median(x[a:b]) for a, b in zip(lo, hi)])


def _slope_shrinkage(
    slope: float, w: np.ndarray, centred: np.ndarray, dev: np.ndarray, var: float, slope_t: float
) -> float:
    """max(0, 1 - (slope_t / t)^2) for a weighted least-squares line's slope, t = slope / its standard
    error (n - 2 degrees of freedom): a slope within noise of zero goes, a clear one stays (a smooth
    positive-part shrinkage, so a person starting to walk does not jump from one reading to the other)."""
    if slope == 0.0:
        return 0.0
    resid = dev - slope * centred
    se2 = (w @ (resid * resid)) / (len(w) - 2) / var
    t2 = slope * slope / se2 if se2 > 0 else np.inf
    return float(max(0.0, 1.0 - slope_t**2 / t2))


def _local_linear(
    t: np.ndarray,
    x: np.ndarray,
    use: np.ndarray,
    half: float,
    sigma: float,
    only_last: bool = False,
    slope_t: float = 0.0,
) -> np.ndarray:
    """Gaussian-weighted local line through the ``use`` samples within +-half, read at each t (or the
    last); its slope shrunk by :func:`_slope_shrinkage` where ``slope_t`` > 0."""
    out = np.full(x.shape, np.nan)
    rows = np.arange(max(len(t) - 1, 0) if only_last else 0, len(t))
    lo, hi = _windows(t, half, t[rows])
    for i, a, b in zip(rows.tolist(), lo.tolist(), hi.tolist()):
        keep = use[a:b]
        dt, xi = t[a:b][keep] - t[i], x[a:b][keep]
        if dt.size == 0:
            continue
        w = np.exp(-0.5 * (dt / sigma) ** 2)
        sum_w = w.sum()
        mean_dt, mean_x = (w @ dt) / sum_w, (w @ xi) / sum_w
        centred = dt - mean_dt
        var = w @ (centred * centred)
        if dt.size < 2 or var <= 1e-12 * sigma**2 * sum_w:
            out[i] = mean_x
        else:
            slope = ((w * centred) @ (xi - mean_x)) / var
            if slope_t > 0 and dt.size > 2:  # two samples have no spread to judge a slope by: their line stands
                slope *= _slope_shrinkage(slope, w, centred, xi - mean_x, var, slope_t)
            out[i] = mean_x - slope * mean_dt
    return out


def smooth_scale(
    s, times_s, window_s: float = 0.3, outlier_rel: float = 0.05, only_last: bool = False, slope_t: float = 0.0
) -> np.ndarray:
    """Robust temporal smoothing of the weak-perspective scale s (one track).

    Depth is proportional to 1/s, so 1/s is smoothed, on the sample times (frames missing from
    the track do not shift the windows):

    1. outliers: a running median over +-window_s/2 is the reference; samples further from it
       than 3 robust sigmas of all residuals (1.4826 * their median absolute value), and more
       than ``outlier_rel`` of the reference, take no further part (single-frame glitches);
    2. a Gaussian-weighted (sigma = window_s/4) local straight line through the remaining
       samples within +-window_s/2, read at each sample time (a local-linear Gaussian smoother:
       unlike a moving average it does not lag at the ends of a track, and a depth that changes
       linearly in time passes through unchanged everywhere).

    Invalid entries (non-finite or <= 0) take no part and get the value interpolated in time (of
    1/s) from their neighbours, as do samples whose window holds no inlier. Returns s (same
    shape); all NaN if no entry is valid.

    ``only_last``: only the last sample's value is wanted (the stream engine, which smooths over
    the past): the others are then returned equal to it. ``slope_t`` > 0: each local line's slope is
    shrunk toward zero by its significance, by max(0, 1 - (slope_t / t)^2) for its t statistic (the
    line through two samples stands: a track's second sample is read as it came), so that a line
    read at the end of its window (the stream's) does not extrapolate the noise of a depth that is
    not changing; 0 (the default): the plain line.

    Depth is 2 f / (s b), so where the crop side b changes from frame to frame (detector jitter,
    which s then partly undoes) smooth the product s * b (pixels per metre) instead and divide
    by b afterwards; :func:`vidforecast.geometry.trajectory.trajectory_of` does that.
    """
    s = np.asarray(s, dtype=np.float64).reshape(-1)
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if s.shape != t.shape:
        raise ValueError(f"s has {s.shape[0]} entries but times_s has {t.shape[0]}")
    if s.size and np.any(np.diff(t) < 0):
        raise ValueError("times_s must be sorted")
    valid = np.isfinite(s) & (s > 0) & np.isfinite(t)
    out = np.full(s.shape, np.nan)
    if not valid.any():
        return out
    tv, inv = t[valid], 1.0 / s[valid]
    if window_s > 0 and inv.size > 1:
        half = window_s / 2.0
        ref = _window_median(tv, inv, half)
        resid = np.abs(inv - ref)
        sigma = _MAD_TO_SIGMA * np.median(resid)
        inlier = (resid <= _OUTLIER_SIGMAS * sigma) | (resid <= outlier_rel * np.abs(ref))
        smooth = _local_linear(tv, inv, inlier, half, window_s / 4.0, only_last and valid[-1], slope_t)
        ok = np.isfinite(smooth)
        if ok.any():
            tv, inv = tv[ok], smooth[ok]
    out = 1.0 / np.interp(t, tv, inv)
    return out
