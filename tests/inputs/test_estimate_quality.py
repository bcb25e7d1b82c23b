"""The CPU estimator end to end: the synthetic sample against its ground truth, and real footage.

The goals (issue 11): both people of the sample estimated where they are visible, with stable
ids; the estimated skeleton's root-relative joint error and the pelvis depth error (with the true
focal) small; on the real clip, a track for every person who walks in and none in the empty room.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vidforecast.core import skeleton as smpl
from vidforecast.core.video import VideoWriter, read_frames
from vidforecast.geometry.camera import Intrinsics, project
from vidforecast.geometry.trajectory import trajectory_of
from vidforecast.inputs.blazepose import estimator_problem
from vidforecast.inputs.frankmocap import load_mocap
from vidforecast.tracking.tracker import track

ROOT = Path(__file__).resolve().parents[2]
REAL_CLIP = ROOT.parent / "shared" / "video" / "one-by-one-person-detection.mp4"
MATCH_PX = 60  # an estimated pelvis this close to a true one's projection is that person
pytestmark = pytest.mark.skipif(estimator_problem() is not None, reason=str(estimator_problem()))


@pytest.fixture(scope="module")
def sample_estimate(tmp_path_factory):
    from vidforecast.inputs.estimate import estimate_video

    out = tmp_path_factory.mktemp("est") / "mocap"
    summary = estimate_video(ROOT / "samples" / "walk_turn.mp4", out)
    return out, summary


def _matches(mocap_dir: Path) -> tuple[dict, list[float], list[float]]:
    """{true person: {track id: frames}}, root-relative joint errors (m) and relative depth errors."""
    gt = np.load(ROOT / "samples" / "walk_turn" / "ground_truth.npz")
    f = float(gt["focal_px"])
    intr = Intrinsics(f, f, *map(float, gt["principal_point"]), int(gt["width"]), int(gt["height"]))
    fps = float(gt["fps"])
    truth_px = project(gt["joints_cam"][:, :, 0].astype(float), intr)
    hits: dict[int, dict[int, set]] = {}
    rel, depth = [], []
    for t in track(load_mocap(mocap_dir, len(truth_px)), fps):
        traj = trajectory_of(t, fps, intr, focal_known=True)
        joints = smpl.forward_kinematics_np(traj.pose_aa, traj.translation_m)
        for k, frame in enumerate(t.frames):
            d = np.linalg.norm(truth_px[frame] - project(traj.translation_m[k], intr), axis=-1)
            person = int(np.nanargmin(np.where(np.isfinite(d), d, np.inf)))
            if not d[person] < MATCH_PX:
                continue
            hits.setdefault(person, {}).setdefault(t.id, set()).add(int(frame))
            true = gt["joints_cam"][frame, person].astype(float)
            rel.append(float(np.linalg.norm((joints[k] - joints[k, :1]) - (true - true[:1]), axis=-1).mean()))
            depth.append(abs(traj.translation_m[k, 2] - true[0, 2]) / true[0, 2])
    return hits, rel, depth


@pytest.mark.slow
def test_both_people_of_the_sample_are_estimated_with_stable_ids(sample_estimate):
    mocap_dir, summary = sample_estimate
    gt = np.load(ROOT / "samples" / "walk_turn" / "ground_truth.npz")
    hits, rel, depth = _matches(mocap_dir)
    assert sorted(hits) == [0, 1]
    for person, by_track in hits.items():
        visible = set(np.flatnonzero(gt["detected"][:, person]))  # in view and not hidden behind the other
        found = set().union(*by_track.values())
        main = max(by_track.values(), key=len)
        assert len(found & visible) >= 0.85 * len(visible), f"person {person}: {len(found & visible)}/{len(visible)}"
        assert len(main) >= 0.95 * len(found), (
            f"person {person} split over tracks {[len(v) for v in by_track.values()]}"
        )
    assert np.median(rel) < 0.08  # root-relative joint error, metres
    assert np.median(depth) < 0.10  # pelvis depth error, fraction of the distance
    assert summary.frames == 251 and summary.frames_with_people == len(list(mocap_dir.glob("*.pkl")))


@pytest.mark.slow
def test_estimated_files_name_their_estimator_and_read_as_frankmocap(sample_estimate):
    from vidforecast.inputs.safe_pickle import load_pickle

    mocap_dir, _ = sample_estimate
    data = load_pickle(sorted(mocap_dir.glob("*_prediction_result.pkl"))[0])  # the restricted unpickler
    assert data["demo_type"] == "body" and "BlazePose" in data["estimator"]["name"]
    person = data["pred_output_list"][0]
    assert person["pred_joints_img"].shape == (49, 3) and person["pred_body_pose"].shape == (1, 72)
    assert load_mocap(mocap_dir, 251).frames  # the loader reads the folder


@pytest.mark.slow
def test_real_footage_every_person_who_walks_in_gets_a_track_and_the_empty_room_none(tmp_path):
    if not REAL_CLIP.exists():
        pytest.skip("../shared/video is absent (a user machine has no shared footage)")
    from vidforecast.inputs.estimate import estimate_video

    # the first 30 s: empty until frame 60, one person 60-198, empty, another from 228 (looked at by eye)
    clip = tmp_path / "first30s.mp4"
    with VideoWriter(clip, fps=10.0, width=768, height=432) as w:
        for k, frame in enumerate(read_frames(REAL_CLIP)):
            if k == 300:
                break
            w.write(frame)
    estimate_video(clip, tmp_path / "mocap")
    tracks = track(load_mocap(tmp_path / "mocap", 300), 10.0)
    long = [t for t in tracks if len(t) >= 10]
    assert len(long) == 2, [(t.id, int(t.frames[0]), int(t.frames[-1])) for t in tracks]
    first, second = long
    assert len(set(first.frames) & set(range(60, 199))) >= 0.8 * 139
    assert len(set(second.frames) & set(range(228, 300))) >= 0.8 * 72
    assert not [f for t in tracks for f in t.frames if f < 55]  # nobody in the empty room
