"""Synthetic crowds from a high camera: their MOTChallenge ground truth, the box scorer, the proposals.

Everything is generated (no ../shared data). The rendering tests need offscreen OpenGL, the
estimator tests the BlazePose models; each skips without them.
"""

from __future__ import annotations

import numpy as np
import pytest

from vidforecast.evaluation.boxes import FrameTruth, iou_matrix, read_mot, score_boxes
from vidforecast.inputs.proposals import zoom_tiles
from vidforecast.outputs import render
from vidforecast.synthetic.crowd import CrowdPerson, CrowdScene, CrowdSpec, crowd_scene, render_frame
from vidforecast.synthetic.detections import joints_box
from vidforecast.synthetic.mannequin import DEFAULT_COLOURS, MannequinPainter
from vidforecast.synthetic.motions import generated_walk
from vidforecast.synthetic.scene import SceneCamera, background

GL_OK, GL_REASON = render.renderer_available()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")
SMALL = CrowdSpec(width=480, height=270, fps=10.0, seconds=1.0, focal_px=350.0, walkers=6, standing=2)


def test_pitched_camera_puts_the_floor_ahead_on_the_centre_row():
    cam = SceneCamera(960, 540, (0.0, 4.5, 0.0), 700.0, 30.0)
    ahead = np.array([[0.0, 0.0, -4.5 / np.tan(np.radians(30.0))]])  # the optical axis meets the floor there
    assert np.allclose(cam.project(cam.world_to_camera(ahead)), [[480.0, 270.0]])
    far = cam.project(cam.world_to_camera(np.array([[0.0, 4.5, -1e6]])))
    assert far[0, 1] == pytest.approx(cam.horizon_row, abs=0.1)
    assert cam.horizon_row < 0  # looking down 30 deg with a 42 deg view: no sky
    assert np.allclose(SceneCamera(960, 540).r_cw, np.diag([1.0, -1.0, -1.0]))


def test_a_camera_that_sees_no_floor_is_refused_in_a_sentence():
    # pitched up past half its view, the bottom row is above the horizon: there is no floor to walk on
    with pytest.raises(ValueError, match="sees no floor"):
        crowd_scene(0, CrowdSpec(pitch_deg=(-40.0, -40.0)))


def test_crowd_scene_is_set_by_its_seed():
    a, b, c = crowd_scene(5, SMALL), crowd_scene(5, SMALL), crowd_scene(6, SMALL)
    assert len(a.people) == SMALL.walkers + SMALL.standing
    assert [p.start for p in a.people] == [p.start for p in b.people]
    assert np.array_equal(a.people[0].motion.translation_m, b.people[0].motion.translation_m)
    assert not np.array_equal(a.people[0].motion.translation_m, c.people[0].motion.translation_m)
    assert 30.0 <= a.camera.pitch_deg <= 33.0


def _one_person_frame(xz: tuple[float, float], heading: float) -> tuple[np.ndarray, np.ndarray]:
    """A 960x540 frame of one person standing at world ``xz`` under a camera 4.8 m up, pitched 32
    degrees, and their ground-truth box."""
    spec = CrowdSpec(fps=10.0, seconds=0.3, walkers=0, standing=0)
    cam = SceneCamera(spec.width, spec.height, (0.0, 4.8, 0.0), spec.focal_px, 32.0)
    motion = generated_walk(3, spec.fps, 0.0, 0.0, xz, heading)
    scene = CrowdScene(spec, 0, cam, [CrowdPerson(motion, 0, DEFAULT_COLOURS[1])])
    painter = MannequinPainter(cam)
    try:
        img, rows = render_frame(scene, scene.truths(), 0, painter, background(cam))
    finally:
        painter.close()
    return img, np.array(rows[0].box, float)


@needs_gl
def test_crowd_ground_truth_boxes_are_the_drawn_mannequins():
    scene = crowd_scene(3, SMALL)
    truths = scene.truths()
    painter = MannequinPainter(scene.camera)
    try:
        bg = background(scene.camera)
        img, rows = render_frame(scene, truths, 5, painter, bg)
        # the same scene alone, person by person: the drawn pixels of each, against the backdrop
        found = 0
        for r in rows:
            if r.visibility < 0.99 or r.inside < 0.99:
                continue
            alone = CrowdScene(scene.spec, 0, scene.camera, [scene.people[r.track]])
            solo, _ = render_frame(alone, [truths[r.track]], 5, painter, bg)
            changed = np.abs(solo.astype(int) - bg.astype(int)).max(axis=2) > 40  # not the soft shadow
            changed[:40, :200] = False  # the label
            ys, xs = np.nonzero(changed)
            drawn = np.array([xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()])
            assert iou_matrix(drawn, np.array(r.box))[0, 0] > 0.9
            jb = joints_box(truths[r.track].joints_cam[5], scene.camera)  # the joints' box, projected
            assert iou_matrix(np.array([jb[0], jb[1], jb[2] - jb[0], jb[3] - jb[1]]), np.array(r.box))[0, 0] > 0.6
            found += 1
        assert found >= 2
    finally:
        painter.close()
    assert all(r.conf == int(r.visibility >= 0.5 and r.inside >= 0.75) for r in rows)
    assert rows[0].mot_row().split(",")[:2] == ["6", str(rows[0].track + 1)]


def test_mot_rows_read_back(tmp_path):
    gt = tmp_path / "gt.txt"
    gt.write_text("1,1,11,21,30,60,1,-1,-1,-1\n1,2,101,21,30,60,0,-1,-1,-1\n3,1,12,21,30,60,1,-1,-1,-1\n")
    truth = read_mot(gt)
    assert sorted(truth) == [0, 2]
    assert np.allclose(truth[0].boxes[0], [10, 20, 30, 60]) and truth[0].care.tolist() == [True, False]


def test_box_scorer_counts_a_hand_made_frame():
    truth = {
        0: FrameTruth(
            np.array([[0, 0, 20, 30], [100, 0, 20, 50], [200, 0, 40, 100], [300, 0, 40, 100.0]]),
            np.arange(4),
            np.array([True, True, True, False]),
        )
    }
    dets = {
        0: np.array(
            [
                [1, 1, 20, 30],  # person 0 (IoU 0.84)
                [200, 40, 40, 100],  # on person 2 (IoU 0.43), but the next box overlaps it more: false
                [205, 0, 40, 100],  # person 2 (IoU 0.78): one match each, the best sum
                [300, 0, 40, 100],  # on the ignored box: neither found nor false
                [500, 0, 40, 100],  # nobody: false
            ]
        ),
        1: np.array([[0, 0, 10, 10.0]]),  # a frame without truth: false
    }
    s = score_boxes(truth, dets)
    assert (s.found, s.missed, s.false, s.ignored) == (2, 1, 3, 1)
    assert s.recall == pytest.approx(2 / 3) and s.precision == pytest.approx(2 / 5)
    assert s.by_height["<40"] == [1, 1] and s.by_height["40-60"] == [0, 1] and s.by_height["80-120"] == [1, 1]
    assert s.recall_over(60) == 1.0
    # at a stricter IoU the shifted box no longer counts
    assert score_boxes(truth, dets, min_iou=0.8).found == 1


def test_zoom_tiles_cover_the_frame_with_overlap():
    tiles = zoom_tiles(960, 540, 270)
    assert len(tiles) == 21 and all(s == 270 for _, _, s in tiles)
    xs, ys = sorted({x for x, _, _ in tiles}), sorted({y for _, y, _ in tiles})
    assert xs[0] == 0 and xs[-1] == 690 and ys == [0, 135, 270]
    assert max(np.diff(xs)) <= 135
    assert zoom_tiles(960, 540, 540) == [] and zoom_tiles(960, 540, 0) == []


@needs_gl
@pytest.mark.parametrize("heading", [0.0, np.pi], ids=["facing", "back"])
def test_zoom_tiles_find_a_distant_person_the_detector_misses(heading):
    ai_edge_litert = pytest.importorskip("ai_edge_litert", reason="the LiteRT interpreter is not installed")
    del ai_edge_litert
    from dataclasses import replace

    from vidforecast.inputs.blazepose import BlazePoseEstimator, EstimatorConfig, estimator_problem
    from vidforecast.inputs.blazepose_smpl import boxes_of

    if estimator_problem():
        pytest.skip(estimator_problem())
    img, truth = _one_person_frame((0.8, -14.0), heading)
    assert 60 <= truth[3] <= 100  # a distant person, as on the footage the detector fails on

    def boxes(config: EstimatorConfig) -> list[np.ndarray]:
        est = BlazePoseEstimator(config)
        people = [est(img, 10.0) for _ in range(3)][-1]
        return [boxes_of(p.image_px[None], p.visibility[None])[0] for p in people]

    assert boxes(replace(EstimatorConfig(), zoom_tile_frac=0.0)) == []
    # every tile of the grid in each frame (the default takes them in turn, 12 a second)
    found = boxes(replace(EstimatorConfig(), zoom_tiles_per_s=30 * 10.0))
    assert len(found) == 1 and iou_matrix(found[0], truth)[0, 0] >= 0.3
