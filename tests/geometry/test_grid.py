"""One 25 fps grid: the offline resampling and the stream engine's past-only track put the same
samples on the same grid steps, with the same poses and the same gaps."""

from __future__ import annotations

import numpy as np
from helpers.camera import INTR, synth_detection, upright_pose

from vidforecast.core.motion import FPS, grid_span, grid_step_at
from vidforecast.geometry.trajectory import detection_geometry, resample_to
from vidforecast.stream.online_track import OnlineTrack


def test_grid_span_and_the_step_a_frame_shows():
    assert grid_span(0.0, 0.4) == (0, 10)
    assert grid_span(1 / 30, 2 / 30) == (1, 1)  # 33 ms .. 67 ms holds the 40 ms step only
    assert grid_span(0.05, 0.07) == (2, 1)  # none: empty
    assert grid_span(0.04 + 1e-12, 0.08 - 1e-12) == (1, 2)  # a hair off a grid time is on it
    assert grid_step_at(np.array([0.0, 0.039, 0.04 - 1e-9, 0.04, 1.0])).tolist() == [0, 0, 1, 1, 25]


def test_the_stream_grid_is_the_offline_grid():
    rng = np.random.default_rng(4)
    times = np.cumsum(rng.choice([1 / 30, 2 / 30, 0.5], size=60, p=[0.8, 0.15, 0.05]))  # frames, skips, gaps
    dets = [synth_detection(upright_pose(0.02 * k, rng), np.array([0.02 * k, 0.0, 4.0]), INTR)[0] for k in range(60)]
    geometry = detection_geometry(dets, INTR)
    offline = resample_to(geometry.pose_aa, np.zeros((60, 3)), times)
    track, online = OnlineTrack(INTR, 20), {}  # a window longer than any gap: every step is seen
    for t, det in zip(times, dets):
        track.add(float(t), det)
        for step, pose, _, observed in track._grid:
            online[step] = (pose, observed)
    steps = np.round(offline.times_s * FPS).astype(int)
    assert sorted(online) == steps.tolist()
    for i, step in enumerate(steps):
        pose, observed = online[step]
        assert np.allclose(pose, offline.pose_aa[i], atol=1e-9), step
        assert observed == bool(offline.observed[i]), step
    assert not offline.observed.all() and offline.observed.any()  # the gaps were there to be matched
