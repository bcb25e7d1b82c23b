"""The CPU estimator frame by frame, for the stream engine: a BGR frame in, its detections out.

``vidforecast estimate`` writes a folder for the whole video before anything is forecast; a robot's
camera has no whole video. :class:`LiveEstimator` makes, for one frame, what ``estimate`` writes for
it (BlazePose, the SMPL solve, FrankMocap's layout: :func:`~vidforecast.inputs.frankmocap_writer.frame_data`)
and reads it back as the reader reads a file (:func:`~vidforecast.inputs.frankmocap.frame_contents`,
every field checked), in memory, so that ``stream --live`` forecasts exactly what ``stream`` does over
an estimate of the same video. Usage, with frames from any source (a camera, here OpenCV's)::

    estimator = LiveEstimator(width=1280, height=720)
    stream = ForecastStream(load_model(DEFAULT_WEIGHTS), fps=30.0, width=1280, height=720)
    for frame, image in enumerate(frames):  # BGR uint8 (720, 1280, 3), in time order
        for f in stream.push(estimator(image, fps=30.0, frame=frame), time_s=frame / 30.0, frame=frame):
            ...
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.geometry.camera import Intrinsics
from vidforecast.inputs.blazepose import BlazePoseEstimator, EstimatorConfig, estimator_problem
from vidforecast.inputs.blazepose_smpl import LandmarkBatch, frankmocap_people, landmarks_to_smpl
from vidforecast.inputs.frankmocap import Detection, frame_contents
from vidforecast.inputs.frankmocap_writer import frame_data


class LiveEstimator:
    """Every person of one frame after another, as FrankMocap-format :class:`Detection` s.

    ``width``, ``height``: the frames' size in pixels (the estimator's pinhole camera is the default
    one of that size, as ``estimate``'s); ``source``: how the sentences name the frames (a file,
    ``camera 0``). Call on consecutive frames of one source: the estimator tracks between calls.
    """

    def __init__(self, width: int, height: int, source: str = "live frames", config: EstimatorConfig | None = None):
        problem = estimator_problem()
        if problem is not None:
            raise InputError(None, f"the CPU estimator cannot run: {problem}")
        self.intr = Intrinsics.default(width, height)
        self.source = source
        self._estimator = BlazePoseEstimator(config or EstimatorConfig())

    def __call__(self, frame_bgr: np.ndarray, fps: float, frame: int) -> list[Detection]:
        people = self._estimator(frame_bgr, fps)
        if not people:
            return []
        persons = frankmocap_people(landmarks_to_smpl(LandmarkBatch.of(people), self.intr), self.intr)
        where = f"{self.source}#frame={frame}"
        return frame_contents(Path(where), frame_data(persons, where, placeholders=False))[1]
