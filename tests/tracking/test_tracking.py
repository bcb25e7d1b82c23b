"""Tracking on generated scenes: FrankMocap-like detections, list order by bbox area."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.camera import synth_detection, upright_pose
from helpers.tracking import FPS, scene, walker

from vidforecast.inputs.frankmocap import MocapFrames
from vidforecast.tracking.tracker import Track, track


def names_of(tr: Track, who: dict[int, str]) -> set[str]:
    return {who[id(d)] for d in tr.detections}


def check_tracks(tracks: list[Track]) -> None:
    for k, tr in enumerate(tracks):
        assert tr.id == k
        assert tr.frames.dtype == np.int64 and len(tr.frames) == len(tr.detections)
        assert np.all(np.diff(tr.frames) > 0)
    firsts = [int(t.frames[0]) for t in tracks]
    assert firsts == sorted(firsts)


@pytest.mark.parametrize("same_facing", [False, True])
def test_crossing_keeps_ids(same_facing):
    n = 75
    yaw_a, yaw_b = (0.0, 0.0) if same_facing else (np.pi / 2, -np.pi / 2)
    a = walker(n, (-1.6, 1.6), (4.8, 3.4), yaw_a, seed=1)
    b = walker(n, (1.4, -1.8), (3.6, 4.6), yaw_b, seed=2)
    mocap, who = scene({"a": dict(enumerate(a)), "b": dict(enumerate(b))})
    # the list order swaps (by area) and the boxes overlap for a while
    first = [who[id(mocap.frames[f][0])] for f in range(n)]
    assert first[0] == "b" and first[-1] == "a"
    overlap = 0
    for f in range(n):
        (xa, _, wa, _), (xb, _, wb, _) = a[f].bbox_xywh, b[f].bbox_xywh
        iw = min(xa + wa, xb + wb) - max(xa, xb)
        overlap += iw > 0.5 * min(wa, wb)
    assert overlap >= 5
    tracks = track(mocap, FPS)
    check_tracks(tracks)
    assert len(tracks) == 2
    assert [names_of(t, who) for t in tracks] == [{"b"}, {"a"}]  # b is first in frame 0's list
    assert all(len(t) == n for t in tracks)


def test_crossing_with_occlusion():
    """The farther person is hidden for 5 frames while the boxes overlap."""
    n = 75
    a = walker(n, (-1.6, 1.6), (3.6, 3.6), np.pi / 2, seed=3)
    b = walker(n, (1.6, -1.6), (5.0, 5.0), -np.pi / 2, seed=4)
    centre = int(np.argmin([abs(a[f].bbox_xywh[0] - b[f].bbox_xywh[0]) for f in range(n)]))
    hidden = set(range(centre - 2, centre + 3))
    mocap, who = scene({"a": dict(enumerate(a)), "b": {f: d for f, d in enumerate(b) if f not in hidden}})
    tracks = track(mocap, FPS)
    check_tracks(tracks)
    assert [names_of(t, who) for t in tracks] == [{"a"}, {"b"}]
    assert len(tracks[1]) == n - len(hidden)


@pytest.mark.parametrize("yaws", [(np.pi / 2, -np.pi / 2), (0.0, 0.0)])
def test_crossing_while_both_hidden(yaws):
    """Same depth, both missed for 11 frames around the crossing: only the motion tells them apart.

    (Matching to the last-seen boxes swaps them: each reappears where the other was last seen.)
    """
    n = 75
    a = walker(n, (-1.6, 1.6), (4.2, 4.2), yaws[0], seed=3)
    b = walker(n, (1.6, -1.6), (4.2, 4.2), yaws[1], seed=4)
    centre = int(np.argmin([abs(a[f].bbox_xywh[0] - b[f].bbox_xywh[0]) for f in range(n)]))
    hidden = set(range(centre - 5, centre + 6))
    mocap, who = scene(
        {
            "a": {f: d for f, d in enumerate(a) if f not in hidden},
            "b": {f: d for f, d in enumerate(b) if f not in hidden},
        }
    )
    tracks = track(mocap, FPS)
    check_tracks(tracks)
    assert len(tracks) == 2
    assert sorted(tuple(names_of(t, who)) for t in tracks) == [("a",), ("b",)]
    assert all(len(t) == n - len(hidden) for t in tracks)


@pytest.mark.parametrize("gap_s, same", [(0.8, True), (2.0, False)])
def test_gap(gap_s, same):
    n = 100
    dets = walker(n, (-1.0, 1.0), (4.0, 4.0), np.pi / 2, seed=5)
    start = 30
    gap = int(round(gap_s * FPS))
    keep = {f: d for f, d in enumerate(dets) if not start <= f < start + gap}
    mocap, who = scene({"a": keep})
    tracks = track(mocap, FPS, max_gap_s=1.0)
    check_tracks(tracks)
    if same:
        assert len(tracks) == 1 and len(tracks[0]) == n - gap
    else:
        assert len(tracks) == 2
        assert tracks[0].frames[-1] == start - 1 and tracks[1].frames[0] == start + gap


def test_gap_person_stopped_while_hidden():
    """Walks, is hidden for 0.8 s during which it stops: the last box still finds it."""
    walk = walker(30, (-1.5, -0.3), (4.0, 4.0), np.pi / 2, seed=6)
    stand = walker(40, (-0.3, -0.3), (4.0, 4.0), np.pi / 2, seed=6)
    frames = dict(enumerate(walk))
    frames.update({50 + k: d for k, d in enumerate(stand)})
    mocap, who = scene({"a": frames})
    tracks = track(mocap, FPS)
    assert len(tracks) == 1 and len(tracks[0]) == 70


def test_spurious_detection_and_new_people():
    n = 60
    a = walker(n, (-1.0, 0.5), (4.0, 4.0), np.pi / 2, seed=7)
    b = walker(n - 20, (1.5, 1.0), (5.0, 4.5), -np.pi / 2, seed=8)  # comes in at frame 20
    ghost = walker(1, (1.8, 1.8), (3.0, 3.0), 0.0, seed=9)[0]  # one frame only
    ghost_on_a = synth_detection(upright_pose(0.3), np.array([-0.45, 0.25, 4.7]))[0]  # a duplicate box
    people = {
        "a": dict(enumerate(a)),
        "b": {20 + k: d for k, d in enumerate(b)},
        "ghost": {10: ghost},
        "ghost2": {int(np.argmin([abs(d.bbox_xywh[0] - ghost_on_a.bbox_xywh[0]) for d in a])): ghost_on_a},
    }
    mocap, who = scene(people)
    mocap.frames[55] = []  # a file whose regressions all failed
    tracks = track(mocap, FPS)
    check_tracks(tracks)
    assert [names_of(t, who) for t in tracks] == [{"a"}, {"b"}]
    assert len(tracks[0]) == n - 1 and len(tracks[1]) == n - 21
    everything = track(mocap, FPS, min_frames=1)
    check_tracks(everything)
    names = [names_of(t, who) for t in everything]
    assert {"a"} in names and {"b"} in names and {"ghost"} in names and {"ghost2"} in names
    assert names.index({"ghost"}) < names.index({"b"})  # numbered by first appearance


def test_rejects_bad_fps():
    with pytest.raises(ValueError):
        track(MocapFrames(Path("x"), None, {}), 0.0)
    assert track(MocapFrames(Path("x"), None, {}), 25.0) == []
