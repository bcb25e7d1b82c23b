"""The top-down map: its geometry (ground of the camera's up, camera at the bottom, the scale bar's
metres), the inset ``run`` draws (only inside its corner, none without room, in the tracks' colours)
and ``vidforecast export --map`` (a PNG of the paths, the refusals)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core import skeleton as smpl
from vidforecast.core.video import VideoInfo
from vidforecast.forecast.predict import PersonForecasts
from vidforecast.geometry.camera import Intrinsics
from vidforecast.geometry.camera_up import rotation_from_up, up_from_pitch_roll
from vidforecast.geometry.trajectory import R_CW, world_to_camera
from vidforecast.outputs import inset_place as ip
from vidforecast.outputs import topdown_map as tm
from vidforecast.outputs.composite import OverlayCrop, track_colour_bgr
from vidforecast.outputs.export import document, write_document
from vidforecast.outputs.overlay import DrawnSteps, FrameDrawer, map_inset

TILTED = rotation_from_up(up_from_pitch_roll(25.0, -8.0))  # a camera looking down 25 degrees, rolled

# what export says it reads, after a file it cannot read
READS = "; export reads the JSON that `vidforecast run VIDEO --json FILE` writes."


def _world_path(n: int, start_xz: tuple[float, float], step_xz: tuple[float, float]) -> np.ndarray:
    """(n, 3) pelvis positions in the y-up world, 25 fps: from ``start_xz``, ``step_xz`` metres a step,
    0.9 m above the ground (the camera at the origin stands 1.2 m above it)."""
    k = np.arange(n)[:, None]
    xz = np.asarray(start_xz) + k * np.asarray(step_xz)
    return np.stack([xz[:, 0], np.full(n, -0.3), xz[:, 1]], axis=1)


def _person(pid: int, trans_w: np.ndarray, r_cw: np.ndarray, intr: Intrinsics) -> PersonForecasts:
    """Forecasts at every grid step with 10 of history, upright in the world, the forecast the path's
    own next 25 steps; seen by a camera whose world turn is ``r_cw``."""
    n = len(trans_w)
    pose_c, trans_c = world_to_camera(np.zeros((n, 72)), trans_w, r_cw)
    joints = smpl.forward_kinematics_np(pose_c, trans_c)
    px = intr.project(joints.reshape(-1, 3)).reshape(n, 24, 2)
    steps = np.arange(9, n)
    obs, fut = steps[:, None] + np.arange(-9, 1), np.clip(steps[:, None] + np.arange(1, 26), 0, n - 1)
    k = len(steps)
    return PersonForecasts(
        person_id=pid,
        frames=steps.copy(),
        frame_forecast=np.arange(k),
        steps=steps,
        time_s=steps / 25,
        observed_time_s=obs / 25,
        observed_pose_aa=pose_c[obs],
        observed_translation_m=trans_c[obs],
        observed_filled=np.zeros((k, 10), bool),
        observed_joints_m=joints[obs],
        observed_joints_px=px[obs],
        forecast_time_s=(steps[:, None] + np.arange(1, 26)) / 25,
        pose_aa=pose_c[fut],
        translation_m=trans_c[fut],
        joints_m=joints[fut],
        joints_px=px[fut],
    )


def _scene(r_cw: np.ndarray = R_CW, width: int = 960, height: int = 540):
    """Person 0 walks away from the camera, person 1 crosses to the left; 3 s at 25 fps."""
    intr = Intrinsics.default(width, height)
    away = _person(0, _world_path(75, (0.5, -3.0), (0.0, -0.05)), r_cw, intr)
    across = _person(1, _world_path(75, (2.0, -6.0), (-0.05, 0.0)), r_cw, intr)
    info = VideoInfo(Path("v.mp4"), fps=25.0, width=width, height=height, n_frames=75)
    return [away, across], info, intr


# --- geometry ------------------------------------------------------------------------------------


@pytest.mark.parametrize("r_cw", [R_CW, TILTED], ids=["level", "tilted"])
def test_walking_away_moves_up_the_map_across_moves_sideways_and_the_ground_is_flat(r_cw):
    view = tm.MapView(200, 160, 10.0, (100.0, 150.0))
    away_c = _world_path(50, (0.5, -3.0), (0.0, -0.05)) @ r_cw  # world -> camera (r_cw.T @ p per row)
    rows = view.to_px(tm.ground_xz_m(away_c, r_cw))
    assert np.all(np.diff(rows[:, 1]) < 0) and np.ptp(rows[:, 0]) < 1e-9  # up the picture, straight
    left_c = _world_path(50, (2.0, -6.0), (-0.05, 0.0)) @ r_cw
    cols = view.to_px(tm.ground_xz_m(left_c, r_cw))
    assert np.all(np.diff(cols[:, 0]) < 0) and np.ptp(cols[:, 1]) < 1e-9  # leftward, at one depth
    # on a circle of 5 m round the camera, at any height: 50 px from the camera (10 px a metre), so a
    # tilted camera's people walk on a flat map; the level turn would not give a circle here
    a = np.linspace(-1.2, 1.2, 30)
    ring_w = np.stack([5 * np.sin(a), np.linspace(-1.0, 0.8, 30), -5 * np.cos(a)], axis=1)
    ring = view.to_px(tm.ground_xz_m(ring_w @ r_cw, r_cw)) - view.camera_px
    np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 50.0, atol=1e-9)
    if r_cw is TILTED:
        wrong = view.to_px(tm.ground_xz_m(ring_w @ r_cw, R_CW)) - view.camera_px
        assert np.ptp(np.linalg.norm(wrong, axis=1)) > 5  # over 10% off with the level turn


def test_the_scale_bar_is_as_long_as_its_metres_at_the_map_s_scale():
    xz = np.array([[-2.0, -3.0], [2.5, -7.0]])
    view = tm.fit_view(xz, 240, 200)
    assert view.camera_px == (120.0, pytest.approx(200 - 1.5 * tm.MARGIN_OF_HEIGHT * 200))
    img = tm.map_background(view, None)
    step, bar_px, row = tm.scale_bar_px(view)
    cols = np.flatnonzero((img[row] == tm.TEXT_BGR).all(axis=1))
    measured = cols.max() - cols.min()  # the bar from its left tick to its right one, in the picture
    ahead = view.to_px(np.array([0.0, -step]))  # a point ``step`` metres in front of the camera
    assert abs(measured - (view.camera_px[1] - ahead[1])) <= 1.0
    assert abs(measured - bar_px) <= 1.0 and step in tm.NICE_STEPS_M
    # the people fit: the farthest 7 m ahead and 2.5 m to the right are inside the picture
    far = view.to_px(xz)
    assert (far >= 0).all() and (far[:, 0] < 240).all() and (far[:, 1] < 200).all()


def _boxes(*centres: tuple[float, float], half: float = 20.0) -> np.ndarray:
    return np.array([[u - half, v - half, u + half, v + half] for u, v in centres])


def test_inset_goes_where_the_people_are_not_and_is_left_out_without_room():
    none_there = ip.inset_rect(960, 540, 1.0)
    assert none_there is not None and none_there[0] > 480 and none_there[1] < 100  # top right by default
    crowd = _boxes(*[(900.0, 60.0)] * 10, *[(60.0, 60.0)] * 3, (900.0, 500.0), *[(60.0, 500.0)] * 2)
    x0, y0, w, h = ip.inset_rect(960, 540, 1.0, crowd, n_times=10)
    assert (x0, y0) == (none_there[0], 540 - h - none_there[1])  # bottom right: the least covered
    assert h == round(0.3 * 540) and w == h
    assert ip.inset_rect(320, 240, 1.0, crowd) is None  # 72 px high: no room
    persons, info, intr = _scene(width=320, height=240)
    assert map_inset(persons, info, intr, None) is None


def _captioned(width: int, height: int, corner: str) -> np.ndarray:
    """A plain frame with a caption (text, as the sample has top left) in one corner."""
    frame = np.full((height, width, 3), (200, 170, 140), np.uint8)
    x = 12 if corner.endswith("left") else width - 190
    y = 24 if corner.startswith("top") else height - 14
    cv2.putText(frame, "SYNTHETIC SAMPLE", (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return frame


def test_the_map_leaves_a_caption_alone_where_people_pass_a_little():
    """The sample's case: the caption sits in the corner the people pass least; the map goes to the corner
    whose people cover less than the caption's text does, not over the text."""
    detail = ip.image_detail([_captioned(960, 540, "top left")] * 3)
    assert detail is not None and detail.shape == (540, 960)
    feet = _boxes(*[(100.0, 480.0), (860.0, 480.0)] * 10, half=60.0)  # people walk the floor, both bottom corners
    heads = _boxes(*[(880.0, 80.0)] * 2, (60.0, 80.0), half=30.0)  # and cross the top right now and then
    passing = np.concatenate([feet, heads])
    x0, y0, _, _ = ip.inset_rect(960, 540, 1.0, passing, n_times=20, detail=detail)
    assert x0 > 480 and y0 < 100  # top right, not over the caption
    without_detail = ip.inset_rect(960, 540, 1.0, passing, n_times=20)
    assert without_detail[0] < 480  # by the people alone: top left, over the caption
    # a caption top right and nobody anywhere: top left
    x0, y0, _, _ = ip.inset_rect(960, 540, 1.0, detail=ip.image_detail([_captioned(960, 540, "top right")]))
    assert x0 < 480 and y0 < 100
    # a few long lines (a window's frame) count for little beside text: the people decide
    frame = np.full((540, 960, 3), 200, np.uint8)
    cv2.rectangle(frame, (20, -5), (150, 140), (20, 20, 20), 3)
    region = np.s_[:170, :170]
    lines, text = ip.image_detail([frame])[region].mean(), detail[region].mean()
    assert lines < 0.25 * text, (lines, text)


def test_map_inset_reads_the_frames_it_is_given_and_fits_a_portrait_frame_beside_its_subject():
    persons, info, intr = _scene()
    plain = map_inset(persons, info, intr, None)
    corner = f"{'top' if plain.y0 < 270 else 'bottom'} {'left' if plain.x0 < 480 else 'right'}"
    inset = map_inset(persons, info, intr, None, [_captioned(960, 540, corner)])  # a caption where it went
    assert (inset.x0, inset.y0) != (plain.x0, plain.y0)  # elsewhere once the caption is seen
    # portrait 540 x 960, a subject standing in the middle third: the map, 30% of the shorter side,
    # fits beside them (30% of the height would reach into them)
    w, h = ip.inset_size(540, 960, 1.0)
    assert h == round(0.3 * 540)
    subject = np.array([[180.0, 100.0, 360.0, 900.0]])
    x0, y0, w, h = ip.inset_rect(540, 960, 1.0, subject)
    assert x0 >= 360 or x0 + w <= 180


def test_no_room_is_said_in_one_sentence():
    assert ip.no_room_note(320, 240) == "no map: the frame is under 320 px high"
    assert ip.no_room_note(240, 427) == "no map: the frame is under 320 px wide"
    assert ip.no_room_note(768, 432) is None and ip.no_room_note(320, 320) is None
    assert ip.inset_size(320, 320, 1.5) is not None


# --- the inset of run -----------------------------------------------------------------------------


class _FakeRenderer:
    """Stands in for the OpenGL renderer: an opaque grey patch where the skeletons would be."""

    def render_crop(self, skeletons):
        rgba = np.zeros((40, 30, 4), np.uint8)
        rgba[..., :3], rgba[..., 3] = 128, 255
        return OverlayCrop(400, 300, rgba)


def _drawn(persons, intr, inset, f: int = 40) -> np.ndarray:
    frame = np.full((intr.height, intr.width, 3), 200, np.uint8)
    frame[:, ::7] = 90  # something to blend with
    return FrameDrawer(persons, DrawnSteps.every(5), intr, True, inset).draw(f, frame, _FakeRenderer())


@pytest.mark.parametrize("r_cw", [R_CW, TILTED], ids=["level", "tilted"])
def test_the_map_draws_only_inside_its_corner_and_without_it_frames_are_as_before(r_cw):
    persons, info, intr = _scene(r_cw)
    inset = map_inset(persons, info, intr, np.asarray(r_cw)[1])
    assert inset is not None
    without, with_map = _drawn(persons, intr, None), _drawn(persons, intr, inset)
    box = np.zeros(without.shape[:2], bool)
    box[inset.y0 : inset.y0 + inset.view.height_px, inset.x0 : inset.x0 + inset.view.width_px] = True
    changed = (without != with_map).any(axis=2)
    assert changed[box].mean() > 0.5 and not changed[~box].any()
    # without the map: the skeletons' patch and the id labels, nothing else (the frame as before the map)
    frame = np.full_like(without, 200)
    frame[:, ::7] = 90
    expected = _drawn(persons, intr, None)
    assert np.array_equal(without, expected) and (without != frame).any(axis=2).sum() < 0.02 * frame.size / 3


def test_each_track_is_drawn_in_its_label_s_colour_and_walking_away_goes_up():
    persons, info, intr = _scene()
    inset = map_inset(persons, info, intr, None)  # the up direction from the people's poses: level
    roi = lambda img: img[inset.y0 : inset.y0 + inset.view.height_px, inset.x0 : inset.x0 + inset.view.width_px]  # noqa: E731
    early, late = roi(_drawn(persons, intr, inset, 20)), roi(_drawn(persons, intr, inset, 60))
    for pid in (0, 1):
        for img in (early, late):
            assert (img == track_colour_bgr(pid)).all(axis=2).sum() >= 10  # its dot, forecast and id
    rows = [np.flatnonzero((img == track_colour_bgr(0)).all(axis=2).any(axis=1)).mean() for img in (early, late)]
    assert rows[1] < rows[0] - 5  # person 0, walking away, is higher on the map 1.6 s later
    cols = [np.flatnonzero((img == track_colour_bgr(1)).all(axis=2).any(axis=0)).mean() for img in (early, late)]
    assert cols[1] < cols[0] - 5  # person 1 crosses to the left
    label = _drawn(persons, intr, None, 20)  # the overlay's id labels: the same colours
    for pid in (0, 1):
        assert (label == track_colour_bgr(pid)).all(axis=2).sum() >= 10


# --- export --map -----------------------------------------------------------------------------------


def _write_json(path: Path, r_cw: np.ndarray = TILTED) -> None:
    persons, info, intr = _scene(r_cw)
    camera = {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy, "up_camera": [float(v) for v in r_cw[1]]}
    video = {"path": "v.mp4", "fps": 25.0, "width": info.width, "height": info.height, "frames": info.n_frames}
    model = {"name": "2CH-TR", "weights": "w", "sha256": "0" * 64}
    write_document(path, document(video, camera, model, 25.0, persons))


def _export(*args) -> object:
    return CliRunner().invoke(app, ["export", *map(str, args)])


def _sentence(r) -> str:
    return " ".join(r.output.split())


def test_export_map_writes_a_png_of_the_paths_in_the_tracks_colours(tmp_path):
    _write_json(tmp_path / "f.json")
    r = _export(tmp_path / "f.json", "--map", tmp_path / "out" / "map.png", "--at", "1", "--at", "2")
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and "forecasts made at 1, 2 s" in _sentence(r)
    data = (tmp_path / "out" / "map.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and sorted(p.name for p in (tmp_path / "out").iterdir()) == ["map.png"]
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape[0] == 720 and img.shape[1] >= 600
    spans = {}
    for pid in (0, 1):
        past = (img == tm.past_colour(track_colour_bgr(pid))).all(axis=2)
        forecast = (img == track_colour_bgr(pid)).all(axis=2)
        assert past.sum() > 100 and forecast.sum() > 20, pid  # the observed path and the forecasts
        v, u = np.nonzero(past)
        spans[pid] = (np.ptp(u), np.ptp(v))
    assert spans[0][1] > 3 * spans[0][0]  # walking away: a path up the picture
    assert spans[1][0] > 3 * spans[1][1]  # crossing: a path across it


def test_export_map_and_bvh_together_and_only_the_persons_asked(tmp_path):
    _write_json(tmp_path / "f.json")
    r = _export(tmp_path / "f.json", "--map", tmp_path / "m.png", "--bvh", tmp_path / "bvh", "--person", "1")
    assert r.exit_code == 0, r.output
    img = cv2.imread(str(tmp_path / "m.png"))
    assert (img == tm.past_colour(track_colour_bgr(1))).all(axis=2).sum() > 100
    assert not (img == tm.past_colour(track_colour_bgr(0))).all(axis=2).any()
    assert sorted(p.name for p in (tmp_path / "bvh").iterdir()) == ["person_1_forecast_2s.bvh", "person_1_observed.bvh"]


@pytest.mark.parametrize(
    ("content", "args", "sentence"),
    [
        (
            None,
            ["--map", "m.jpg"],
            "m.jpg: is no .png file name; --map writes a PNG picture, so name one ending in .png.",
        ),
        (None, [], "export needs --bvh OUT_DIR, --map PNG or both."),
        (None, ["--map", "afile/m.png"], "afile: is a file, not a folder, so nothing can be written under it."),
        (None, ["--map", "adir.png"], "adir.png: is a folder; --map must name a file"),
        (
            '{"persons": []}',
            ["--map", "m.png"],
            "f.json: is not a vidforecast forecast export (it has no schema_version)" + READS,
        ),
        (None, ["--map", "m.png", "--at", "0.1"], "f.json: has no forecast at 0.1 s for the persons asked"),
    ],
    ids=["not-png", "nothing-asked", "under-a-file", "a-folder", "not-an-export", "no-forecast-then"],
)
def test_export_map_refusals_are_one_sentence_and_write_nothing(tmp_path, monkeypatch, content, args, sentence):
    monkeypatch.chdir(tmp_path)
    if content is None:
        _write_json(tmp_path / "f.json")
    else:
        (tmp_path / "f.json").write_text(content)
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "adir.png").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    r = _export("f.json", *args)
    assert r.exit_code == 1 and sentence in _sentence(r) and "Traceback" not in r.output, r.output
    assert _sentence(r).count("error:") == 1 and sorted(p.name for p in tmp_path.iterdir()) == before


# --- the benchmark's pieces (the benchmark itself takes minutes: `vidforecast bench`) --------------


def test_the_benchmark_times_the_map_s_own_calls_and_puts_them_back(tmp_path):
    from vidforecast.bench.map import _timed_map, map_table
    from vidforecast.outputs import overlay
    from vidforecast.outputs.topdown_map import MapInset

    build, draw = overlay.map_inset, MapInset.draw
    persons, info, intr = _scene()
    spent: list[float] = []
    with _timed_map(spent):
        inset = overlay.map_inset(persons, info, intr, None)
        _drawn(persons, intr, inset)
    assert len(spent) == 1 and spent[0] > 0
    assert overlay.map_inset is build and MapInset.draw is draw
    result = {
        "video": "samples/walk_turn.mp4",
        "video_s": 8.37,
        "repeats": 2,
        "ratio": 0.97,
        "pair_ratio_median": 0.98,
        "map_ms_per_frame": 0.9,
        "map_share_of_wall": 0.011,
        **{
            m: {"realtime_factor": 0.5, "realtime_factor_runs": [0.5, 0.49], "render_ms_per_frame": 40.0}
            for m in ("map", "no_map")
        },
    }
    table = map_table(result)
    assert [c.header for c in table.columns] == ["mode", "real-time factor", "runs", "render ms/frame"]
    assert table.row_count == 2 and "1.1% of the run" in str(table.title)


@pytest.mark.slow
def test_a_map_of_absurd_extent_draws_no_grid_instead_of_one_line_per_100_m(tmp_path):
    """Translations of 1e300 m followed the schema: the grid ranged over some 1e300 lines and never ended."""
    import subprocess
    import sys

    code = (
        "from vidforecast.outputs.topdown_map import MapView, map_background; "
        "img = map_background(MapView(640, 480, 640 / 1e300, (320.0, 450.0)), None); print(img.shape)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "(480, 640, 3)", r.stderr
