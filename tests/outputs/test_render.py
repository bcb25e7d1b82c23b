import numpy as np
import pytest

from vidforecast.core.skeleton import PARENTS, REST_JOINTS_M
from vidforecast.outputs import composite, mesh, overlay, render

GL_OK, GL_REASON = render.renderer_available()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"offscreen OpenGL (OSMesa) is not available: {GL_REASON}")

GREEN = (0.0, 0.8, 0.0, 1.0)
RED = (0.9, 0.0, 0.0, 1.0)
# deliberately off-centre, non-square pixels: catches swapped or flipped axes
CAMERA = render.Camera(fx=300.0, fy=330.0, cx=150.0, cy=110.0, width=320, height=240)


def t_pose(x=0.0, y=0.0, z=3.0):
    """The SMPL rest skeleton facing the camera, OpenCV camera axes (y down): 180 deg about x."""
    return REST_JOINTS_M * [1.0, -1.0, -1.0] + [x, y, z]


def is_colour(px, rgb):
    """px (..., 4) uint8 is drawn and its dominant channel is that of rgb."""
    px = np.asarray(px, dtype=int)
    main = int(np.argmax(rgb[:3]))
    others = [c for c in range(3) if c != main]
    return (px[..., 3] == 255) & np.all(px[..., [main]] > px[..., others] + 60, axis=-1)


@pytest.fixture(scope="module")
def renderer():
    r = render.SkeletonRenderer(CAMERA, PARENTS)
    yield r
    r.close()


def test_renderer_available_reports_a_reason():
    ok, text = render.renderer_available()
    assert isinstance(ok, bool) and isinstance(text, str) and text
    if ok:
        assert "OpenGL" in text


@needs_gl
def test_one_skeleton_is_green_where_its_joints_project(renderer):
    joints = t_pose(z=3.0)
    img = renderer.render([(joints, GREEN)])
    assert img.shape == (240, 320, 4) and img.dtype == np.uint8
    uv = np.rint(CAMERA.project(joints)).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < 320) & (uv[:, 1] >= 0) & (uv[:, 1] < 240)
    assert inside.sum() >= 20
    px = img[uv[inside, 1], uv[inside, 0]]
    assert is_colour(px, GREEN).all()
    for corner in (img[0, 0], img[0, -1], img[-1, 0], img[-1, -1]):
        assert corner[3] == 0
    assert 0.005 < (img[..., 3] > 0).mean() < 0.5
    # head above feet: camera y is down, so the head's row is smaller
    head, l_ankle = uv[15], uv[7]
    assert head[1] < l_ankle[1]
    assert is_colour(img[head[1], head[0]], GREEN)


@needs_gl
@pytest.mark.parametrize("point", [(0.0, 0.0, 2.0), (0.4, -0.25, 2.5), (-0.6, 0.3, 3.0), (0.2, 0.5, 1.5)])
def test_projection_matches_the_opencv_pinhole(renderer, point):
    one = render.SkeletonRenderer(CAMERA, np.array([-1]), mesh.SkeletonStyle(joint_radius_m=0.02))
    try:
        img = one.render([(np.array([point]), GREEN)])
    finally:
        one.close()
    ys, xs = np.nonzero(img[..., 3])
    assert len(xs) > 10
    expected = CAMERA.project(np.array(point))
    assert np.hypot(xs.mean() - expected[0], ys.mean() - expected[1]) < 0.5  # measured: < 0.1 px


@needs_gl
def test_two_skeletons_two_colours(renderer):
    left, right = t_pose(x=-0.9, z=4.0), t_pose(x=0.9, z=4.0)
    img = renderer.render([(left, RED), (right, GREEN)])
    for joints, colour, other in ((left, RED, GREEN), (right, GREEN, RED)):
        uv = np.rint(CAMERA.project(joints[[0, 3, 6, 9, 12, 15]])).astype(int)  # the spine, never hidden by the other
        px = img[uv[:, 1], uv[:, 0]]
        assert is_colour(px, colour).all()
        assert not is_colour(px, other).any()


@needs_gl
def test_nearer_skeleton_hides_farther_and_alpha_is_the_colours(renderer):
    near, far = t_pose(z=2.5), t_pose(z=5.0)
    img = renderer.render([(far, RED), (near, (0.0, 0.8, 0.0, 0.5))])
    uv = np.rint(CAMERA.project(near[[0, 3, 6]])).astype(int)
    px = img[uv[:, 1], uv[:, 0]]
    assert np.isin(px[:, 3], [127, 128]).all() and (px[:, 1] > px[:, 0] + 60).all()


@needs_gl
def test_empty_missing_and_bad_input(renderer):
    assert not renderer.render([]).any()
    gone = np.full((24, 3), np.nan)
    assert not renderer.render([(gone, GREEN)]).any()
    behind = t_pose(z=-3.0)
    assert not renderer.render([(behind, GREEN)]).any()
    partial = t_pose()
    partial[20:] = np.nan  # wrists and hands unknown: the rest is still drawn
    assert renderer.render([(partial, GREEN)])[..., 3].any()
    with pytest.raises(ValueError):
        renderer.render([(np.zeros((10, 3)), GREEN)])
    with pytest.raises(ValueError):
        renderer.render([(t_pose(), (0, 255, 0, 255))])


@needs_gl
def test_shader_programs_are_compiled_once(renderer):
    """Regression: under OSMesa pyrender's own cache missed on every draw (see render._make_program_cache)."""
    for i in range(3):
        renderer.render([(t_pose(x=0.1 * i), GREEN), (t_pose(x=-0.5), RED)])
    assert len(renderer._r._renderer._program_cache._program_cache) == 1


def test_composite_is_alpha_blending():
    frame = np.array([[[10, 20, 30], [10, 20, 30], [10, 20, 30], [200, 100, 0]]], np.uint8)  # BGR
    over = np.array([[[255, 0, 0, 0], [255, 0, 0, 255], [0, 0, 255, 128], [0, 0, 0, 0]]], np.uint8)  # RGBA
    out = composite.composite(frame, over)
    assert out.dtype == np.uint8 and out.shape == frame.shape
    assert out[0, 0].tolist() == [10, 20, 30]  # transparent: frame unchanged
    assert out[0, 1].tolist() == [0, 0, 255]  # opaque red (RGB) is BGR (0, 0, 255)
    a = 128 / 255
    assert out[0, 2].tolist() == [round(255 * a + 10 * (1 - a)), round(20 * (1 - a)), round(30 * (1 - a))]
    assert out[0, 3].tolist() == [200, 100, 0]
    assert frame[0, 1].tolist() == [10, 20, 30]  # input untouched
    assert composite.composite(frame, np.zeros((1, 4, 4), np.uint8)).tolist() == frame.tolist()
    with pytest.raises(ValueError):
        composite.composite(frame, np.zeros((2, 4, 4), np.uint8))


def test_forecast_colours_are_graded_greens():
    cols = overlay.forecast_colours(5)
    assert len(cols) == 5 and overlay.forecast_colours(0) == []
    assert len(overlay.forecast_colours(1)) == 1
    for r, g, b, a in cols:
        assert g > r + 0.3 and g > b + 0.3 and a == 1.0
    brightness = [sum(c[:3]) for c in cols]
    assert brightness == sorted(brightness, reverse=True)  # light (near future) -> dark (1 s)
    r, g, b, _ = overlay.OBSERVED_RGBA
    assert r > g + 0.5 and r > b + 0.5


def test_skeleton_geometry_counts():
    style = mesh.SkeletonStyle(sphere_subdivisions=1, cylinder_sections=8)
    pos, nrm, faces, owner = mesh.skeleton_geometry(np.stack([t_pose(), t_pose(x=1)]), PARENTS, style)
    n_sphere, n_tube = 42, 16
    assert len(pos) == len(nrm) == len(owner) == 2 * (24 * n_sphere + 23 * n_tube)
    assert faces.max() < len(pos)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-5)
    assert set(owner.tolist()) == {0, 1}


@needs_gl
def test_the_scissor_box_cuts_nothing_off(renderer):
    """render_crop draws and reads only the skeletons' projected box: the same pixels as the full frame."""
    skeletons = [(t_pose(x=-0.6, z=3.5), GREEN), (t_pose(x=0.5, y=0.3, z=2.5), RED)]
    crop = renderer.render_crop(skeletons)
    assert 0 < crop.rgba.shape[0] < 240 or 0 < crop.rgba.shape[1] < 320
    whole_box = render.SkeletonRenderer(CAMERA, PARENTS)
    whole_box._pixel_box = lambda joints, scale=1.0: (0, 0, 320, 240)
    try:
        full = whole_box.render_crop(skeletons)
    finally:
        whole_box.close()
    assert (full.x0, full.y0, full.rgba.shape[:2]) == (0, 0, (240, 320))
    assert (full.rgba[..., 3] > 0).sum() > 500
    assert np.array_equal(crop.full(320, 240), full.rgba)


def test_composite_of_a_crop_equals_composite_of_the_whole_overlay():
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    for alphas in ((0, 255), (0, 90, 255)):  # opaque (masked copy) and partly transparent (blend)
        rgba = rng.integers(0, 256, (12, 20, 4), dtype=np.uint8)
        rgba[..., 3] = rng.choice(alphas, size=(12, 20))
        crop = composite.OverlayCrop(30, 21, rgba)
        assert np.array_equal(composite.composite(frame, crop), composite.composite(frame, crop.full(60, 40)))
    with pytest.raises(ValueError):
        composite.composite(frame, composite.OverlayCrop(50, 30, rgba))  # sticks out of the frame


def test_a_skeleton_s_radius_scale_sizes_its_spheres_and_tubes():
    style = mesh.SkeletonStyle(sphere_subdivisions=1, cylinder_sections=8)
    two = np.stack([t_pose(), t_pose(x=1)])
    pos, _, _, owner = mesh.skeleton_geometry(two, PARENTS, style, np.array([1.0, 0.5]))
    n_sphere = 42
    for s, want in ((0, style.joint_radius_m), (1, 0.5 * style.joint_radius_m)):
        spheres = pos[owner == s][: 24 * n_sphere].reshape(24, n_sphere, 3)
        radius = np.linalg.norm(spheres - two[s][:, None], axis=2)
        np.testing.assert_allclose(radius, want, rtol=1e-4)


def _still_person(intr, frames: int = 12):
    """One person standing still, facing the camera 3 m away: every observed and forecast frame the same
    (what the still gate makes of someone who stood still: the last frame seen, held)."""
    from vidforecast.core.skeleton import forward_kinematics_np
    from vidforecast.forecast.predict import PersonForecasts

    k = frames - 9
    pose = np.zeros(72)
    pose[0] = np.pi  # upright in camera axes (y down)
    trans = np.array([0.0, 0.2, 3.0])
    joints = forward_kinematics_np(pose[None], trans[None])[0]
    steps = np.arange(9, frames)
    return PersonForecasts(
        person_id=1,
        frames=steps.copy(),
        frame_forecast=np.arange(k),
        steps=steps,
        time_s=steps / 25,
        observed_time_s=(steps[:, None] + np.arange(-9, 1)) / 25,
        observed_pose_aa=np.tile(pose, (k, 10, 1)),
        observed_translation_m=np.tile(trans, (k, 10, 1)),
        observed_filled=np.zeros((k, 10), bool),
        observed_joints_m=np.tile(joints, (k, 10, 1, 1)),
        observed_joints_px=np.tile(intr.project(joints), (k, 10, 1, 1)),
        forecast_time_s=(steps[:, None] + np.arange(1, 26)) / 25,
        pose_aa=np.tile(pose, (k, 25, 1)),
        translation_m=np.tile(trans, (k, 25, 1)),
        joints_m=np.tile(joints, (k, 25, 1, 1)),
        joints_px=np.tile(intr.project(joints), (k, 25, 1, 1)),
    )


@needs_gl
def test_a_still_person_s_forecast_shows_green_edged_in_red():
    """A forecast that lies on the observed skeleton (someone standing still) is drawn in front of it and
    thinner: green where the skeleton is, the red observed round it. Before, the green was hidden inside
    the red and the picture showed no forecast at all."""
    intr = CAMERA
    person = _still_person(intr)
    drawer = overlay.FrameDrawer([person], overlay.DrawnSteps.every(5), intr, show_ids=False)
    frame = np.full((240, 320, 3), 128, np.uint8)
    with render.SkeletonRenderer(intr, PARENTS) as r:
        out = drawer.draw(10, frame, r).astype(int)
    b, g, red = out[..., 0], out[..., 1], out[..., 2]
    green = (g > red + 60) & (g > b + 60)
    reds = (red > g + 60) & (red > b + 60)
    drawn = green | reds
    assert drawn.sum() > 300
    assert green.sum() > 0.4 * drawn.sum(), (green.sum(), reds.sum())  # the forecast reads first
    assert reds.sum() > 0.1 * drawn.sum(), (green.sum(), reds.sum())  # and the observed still shows
    uv = np.rint(intr.project(person.joints_m[0, -1])).astype(int)
    on_joints = [green[v - 1 : v + 2, u - 1 : u + 2].any() for u, v in uv if 1 <= u < 319 and 1 <= v < 239]
    assert np.mean(on_joints) > 0.8  # green at the joints themselves


def test_a_label_sits_on_a_dark_box_that_reads_on_light_and_dark_ground():
    """Each id label has a dark box round it (its edge rows and columns dark on a white frame), and its
    text in the track's colour, 2 px strokes, reads on white and on black alike."""
    for ground in (255, 0):
        frame = np.full((432, 320, 3), ground, np.uint8)
        colour = composite.track_colour_bgr(1)  # magenta
        composite.draw_label(frame, "id 1", (160.0, 100.0), colour)
        changed = (frame != ground).any(axis=2) if ground else (frame > 40).any(axis=2)
        ys, xs = np.nonzero(changed)
        box = frame[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1].astype(int)
        if ground:  # the changed area's border is the box, dark: not the white the frame was
            ring = np.concatenate([box[0], box[-1], box[:, 0], box[:, -1]])
            assert (ring.max(axis=1) < 90).all(), ring.max()
            assert box.shape[1] > 30 and box.shape[0] > 14
        near = np.abs(frame.astype(int) - colour).max(axis=2) < 40
        assert near.sum() >= 40  # the text in its colour
