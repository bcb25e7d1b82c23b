"""Synthetic crowds seen from a high camera, with MOTChallenge ground truth, to measure detectors on.

A scene (:func:`crowd_scene`) is a camera a few metres up, pitched down 30-45 degrees, over a floor
that people walk across: walkers enter from outside the view (or are already in it at the start),
cross it along straight lines at their own speed and leave; a few stand still, some with their
back to the camera. Paths cross, so nearer people hide farther ones. People are the sample's
mannequins on :func:`~vidforecast.synthetic.motions.generated_walk` (no motion data needed).
Everything comes from one ``numpy.random.default_rng(seed)``.

:func:`render_crowd` writes the video and ``gt/gt.txt`` in MOTChallenge's layout
``frame,id,left,top,width,height,conf,-1,-1,-1`` (frames and pixel coordinates 1-based, as
MOTChallenge writes them; ids 1-based). A box is the person's drawn silhouette inside the image
(the pixels the renderer drew for them, parts hidden by nearer people included, as MOTChallenge's
boxes are). ``conf`` is 1 for a person a detector should find and 0 for one scoring ignores: less
than :data:`MIN_VISIBILITY` of the silhouette uncovered by nearer people, or less than
:data:`MIN_INSIDE` of the body inside the image. ``gt/visibility.txt`` holds
``frame,id,visibility,inside`` for the same rows.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vidforecast.core.motion import SmplMotion
from vidforecast.synthetic.detections import PersonTruth, joints_box, person_truth
from vidforecast.synthetic.mannequin import MannequinColours, MannequinPainter
from vidforecast.synthetic.motions import generated_walk
from vidforecast.synthetic.scene import SceneCamera, background, draw_label, draw_shadow

MIN_VISIBILITY = 0.5  # below this fraction of the silhouette in sight, a person is not expected to be found
MIN_INSIDE = 0.75  # below this fraction of the body box inside the image, neither
STRIDE_HZ_PER_M_S = 0.75  # steps get quicker with speed (0.9 Hz at 1.2 m/s, the generated walk's default)
FLOOR_MARGIN_M = 2.0  # walkers start and end this far outside the floor the camera sees


@dataclass(frozen=True)
class CrowdSpec:
    """What a crowd scene is made of; the defaults make 960x540 clips with people 40-150 px tall."""

    width: int = 960
    height: int = 540
    fps: float = 25.0
    seconds: float = 12.0
    focal_px: float = 700.0
    camera_height_m: tuple[float, float] = (4.0, 5.5)  # drawn from this range
    pitch_deg: tuple[float, float] = (30.0, 33.0)
    near_m: float = 3.0  # walkers turn and stand 3-25 m from the camera (along the floor)
    far_m: float = 25.0
    walkers: int = 24  # over the clip; about half are in view at a time
    standing: int = 3
    speed_m_s: tuple[float, float] = (0.9, 1.6)


@dataclass
class CrowdPerson:
    """One person: their motion (at the clip's rate) starts at clip frame ``start`` (may be negative)."""

    motion: SmplMotion
    start: int
    colours: MannequinColours


@dataclass
class CrowdScene:
    spec: CrowdSpec
    seed: int
    camera: SceneCamera
    people: list[CrowdPerson] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return int(round(self.spec.seconds * self.spec.fps))

    def truths(self) -> list[PersonTruth]:
        """Each person's camera-frame truth over the clip (NaN and not present outside their motion)."""
        out = []
        for p in self.people:
            full = person_truth(p.motion, self.camera, p.motion.n_frames)
            tr = PersonTruth(
                np.full((self.n_frames, 72), np.nan),
                np.full((self.n_frames, 3), np.nan),
                np.full((self.n_frames, 25, 3), np.nan),
                np.zeros(self.n_frames, bool),
            )
            a, b = max(p.start, 0), min(p.start + p.motion.n_frames, self.n_frames)
            if b > a:
                for name in ("pose_cam", "pelvis_cam", "joints_cam", "present"):
                    getattr(tr, name)[a:b] = getattr(full, name)[a - p.start : b - p.start]
            out.append(tr)
        return out

    def pelvis_world_xz(self, person: int, frame: int) -> np.ndarray:
        p = self.people[person]
        return np.asarray(p.motion.translation_m[frame - p.start], dtype=np.float64)[[0, 2]]


def floor_point(cam: SceneCamera, u: float, v: float) -> np.ndarray | None:
    """The world floor point (x, z) seen at pixel (u, v); None above the horizon."""
    k = cam.intrinsics
    ray = cam.r_cw @ np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
    if ray[1] >= -1e-9:
        return None
    s = -cam.position_m[1] / ray[1]
    return np.array([cam.position_m[0] + s * ray[0], cam.position_m[2] + s * ray[2]])


def _floor_below_horizon(cam: SceneCamera, u: float, v: float) -> np.ndarray:
    """:func:`floor_point` at a pixel the scene needs to see the floor; a camera that does not is refused."""
    point = floor_point(cam, u, v)
    if point is None:
        raise ValueError(
            f"a camera pitched {cam.pitch_deg:g} degrees sees no floor at image row {v:g} (its horizon is at "
            f"row {cam.horizon_row:.0f}); pitch it further down"
        )
    return point


def _visible_floor(cam: SceneCamera, spec: CrowdSpec) -> tuple[float, float, Callable[[float], float]]:
    """The floor the camera sees, as depths along -z (near, far, clipped to the spec's range) and the
    half-width of the view at a depth."""
    near = -_floor_below_horizon(cam, cam.width / 2, cam.height - 1)[1]
    top = floor_point(cam, cam.width / 2, 0)
    far = spec.far_m if top is None else min(-top[1], spec.far_m)
    near = max(near, spec.near_m)
    # the image's side edges, on the floor, widen linearly with depth
    lo = _floor_below_horizon(cam, 0, cam.height - 1)
    hi = _floor_below_horizon(cam, 0, max(cam.horizon_row + 1, 0))

    def half_width(depth: float) -> float:
        t = (depth + lo[1]) / max(-hi[1] + lo[1], 1e-9)
        return abs(lo[0] + t * (hi[0] - lo[0]))

    return near, far, half_width


def _rgb(values: np.ndarray) -> tuple[float, float, float]:
    r, g, b = (float(c) for c in values)
    return r, g, b


def _colours(rng: np.random.Generator) -> MannequinColours:
    shirt = _rgb(rng.uniform(0.15, 0.9, 3))
    trousers = _rgb(rng.uniform(0.1, 0.5, 1).repeat(3) + rng.uniform(-0.05, 0.05, 3))
    tone = rng.uniform(0.45, 0.9)
    skin = (tone, tone * 0.8, tone * 0.68)
    return MannequinColours(shirt=shirt, trousers=trousers, skin=skin)


def crowd_scene(seed: int, spec: CrowdSpec = CrowdSpec()) -> CrowdScene:
    """A random crowd scene (deterministic from ``seed``; see the module docstring)."""
    rng = np.random.default_rng(seed)
    cam = SceneCamera(
        spec.width,
        spec.height,
        (0.0, float(rng.uniform(*spec.camera_height_m)), 0.0),
        spec.focal_px,
        float(rng.uniform(*spec.pitch_deg)),
    )
    near, far, half_width = _visible_floor(cam, spec)
    scene = CrowdScene(spec, seed, cam)
    n = scene.n_frames

    def inside() -> np.ndarray:
        depth = rng.uniform(near + 0.5, far)
        return np.array([rng.uniform(-0.85, 0.85) * half_width(depth), -depth])

    def outside() -> np.ndarray:
        # just beyond a side edge, or beyond the far edge
        if rng.random() < 0.75:
            depth = rng.uniform(near + 0.5, far)
            return np.array([rng.choice([-1, 1]) * (half_width(depth) + FLOOR_MARGIN_M), -depth])
        return np.array([rng.uniform(-0.8, 0.8) * half_width(far), -(far + FLOOR_MARGIN_M)])

    for _ in range(spec.walkers):
        a = outside()
        b = inside()
        b = b + (b - a) / max(np.linalg.norm(b - a), 1e-9) * 30.0  # then on out of the view
        speed = float(rng.uniform(*spec.speed_m_s))
        heading = float(np.arctan2(b[0] - a[0], b[1] - a[1]))
        frames = int(np.linalg.norm(b - a) / speed * spec.fps)
        motion = generated_walk(frames, spec.fps, speed, STRIDE_HZ_PER_M_S * speed, tuple(a), heading)
        # in view at the start (started before the clip) or entering during it
        start = int(rng.integers(-frames // 3, max(n - frames // 6, 1)))
        scene.people.append(CrowdPerson(motion, start, _colours(rng)))
    for _ in range(spec.standing):
        where = inside()
        heading = float(rng.uniform(-np.pi, np.pi))  # facing anywhere, their back to the camera included
        motion = generated_walk(n, spec.fps, 0.0, 0.0, tuple(where), heading)
        scene.people.append(CrowdPerson(motion, 0, _colours(rng)))
    return scene


@dataclass(frozen=True)
class GtBox:
    """One MOTChallenge ground-truth row, in 0-based frames and pixels (written 1-based)."""

    frame: int
    track: int  # 0-based person index (written 1-based)
    box: tuple[float, float, float, float]  # left, top, width, height
    conf: int
    visibility: float
    inside: float

    def mot_row(self) -> str:
        left, top, w, h = self.box
        return f"{self.frame + 1},{self.track + 1},{left + 1:.0f},{top + 1:.0f},{w:.0f},{h:.0f},{self.conf},-1,-1,-1"


def _inside_fraction(joints_cam: np.ndarray, cam: SceneCamera) -> float:
    box = joints_box(joints_cam, cam)
    if box is None:
        return 0.0
    area = max(box[2] - box[0], 1e-9) * max(box[3] - box[1], 1e-9)
    cut = np.clip(box, [0, 0, 0, 0], [cam.width, cam.height, cam.width, cam.height])
    return float(max(cut[2] - cut[0], 0) * max(cut[3] - cut[1], 0) / area)


def render_frame(
    scene: CrowdScene, truths: list[PersonTruth], i: int, painter: MannequinPainter, bg: np.ndarray
) -> tuple[np.ndarray, list[GtBox]]:
    """Frame i of the scene (BGR) and its ground-truth rows."""
    img = bg.copy()
    present = [p for p, tr in enumerate(truths) if tr.present[i] and np.all(tr.joints_cam[i][:, 2] > 0.5)]
    for p in present:
        draw_shadow(img, scene.camera, scene.pelvis_world_xz(p, i))
    painted = painter.paint_people(img, [(truths[p].joints_cam[i], scene.people[p].colours) for p in present])
    rows = []
    for k, p in enumerate(present):
        box = painted.boxes[k]
        if box is None:
            continue
        x0, y0, x1, y1 = box
        vis, inside = painted.visibility(k), _inside_fraction(truths[p].joints_cam[i], scene.camera)
        conf = int(vis >= MIN_VISIBILITY and inside >= MIN_INSIDE)
        rows.append(GtBox(i, p, (x0, y0, x1 - x0, y1 - y0), conf, vis, inside))
    img = painted.image
    draw_label(img, "SYNTHETIC CROWD")
    return img, rows


@dataclass
class CrowdResult:
    video: Path
    gt: Path
    n_frames: int
    rows: int
    expected: int  # rows with conf 1
    max_at_once: int  # the most conf-1 people in one frame
    heights: tuple[float, float]  # min and max conf-1 box height, px


def render_crowd(
    scene: CrowdScene, out_dir: str | Path, progress: Callable[[int, int], None] | None = None
) -> CrowdResult:
    """Write ``crowd.mp4``, ``gt/gt.txt``, ``gt/visibility.txt`` and ``scene.json`` into ``out_dir``."""
    from vidforecast.core.video import VideoWriter

    out = Path(out_dir)
    (out / "gt").mkdir(parents=True, exist_ok=True)
    cam = scene.camera
    truths = scene.truths()
    painter = MannequinPainter(cam)
    rows: list[GtBox] = []
    try:
        bg = background(cam)
        with VideoWriter(out / "crowd.mp4", scene.spec.fps, cam.width, cam.height) as writer:
            for i in range(scene.n_frames):
                img, frame_rows = render_frame(scene, truths, i, painter, bg)
                writer.write(img)
                rows += frame_rows
                if progress is not None:
                    progress(i, scene.n_frames)
    finally:
        painter.close()
    (out / "gt" / "gt.txt").write_text("".join(r.mot_row() + "\n" for r in rows))
    (out / "gt" / "visibility.txt").write_text(
        "".join(f"{r.frame + 1},{r.track + 1},{r.visibility:.3f},{r.inside:.3f}\n" for r in rows)
    )
    meta = {
        "seed": scene.seed,
        "spec": asdict(scene.spec),
        "camera": {"position_m": cam.position_m, "pitch_deg": cam.pitch_deg, "focal_px": cam.f},
        "people": len(scene.people),
        "mot_format": "frame,id,left,top,width,height,conf,-1,-1,-1 (1-based; conf 0: ignored)",
    }
    (out / "scene.json").write_text(json.dumps(meta, indent=2) + "\n")
    expected = [r for r in rows if r.conf]
    per_frame = np.bincount([r.frame for r in expected], minlength=scene.n_frames)
    heights = [r.box[3] for r in expected] or [0.0]
    return CrowdResult(
        out / "crowd.mp4",
        out / "gt" / "gt.txt",
        scene.n_frames,
        len(rows),
        len(expected),
        int(per_frame.max(initial=0)),
        (float(min(heights)), float(max(heights))),
    )
