"""The synthetic demo sample: a scene, mocap-driven mannequins, estimator-like detections, the clip.

Modules, one job each: :mod:`.scene` (the camera, the backdrop, shadows, the label),
:mod:`.mannequin` (drawing the people), :mod:`.motions` (splicing and placing SMPL motions, a
generated walk), :mod:`.detections` (ground truth -> FrankMocap-like predictions, with noise and
gaps), :mod:`.clip` (:func:`make_clip`: the video, the prediction files and ``ground_truth.npz``).
The names most callers need are importable from the package itself.
"""

from vidforecast.synthetic.clip import GROUND_TRUTH_README, ClipResult, make_clip
from vidforecast.synthetic.detections import EstimatorNoise, PersonTruth, frame_detections, joints_box, person_truth
from vidforecast.synthetic.mannequin import DEFAULT_COLOURS, MannequinColours, MannequinPainter
from vidforecast.synthetic.motions import LocalMotion, generated_walk, place_motion, splice
from vidforecast.synthetic.scene import SceneCamera, background, draw_label, draw_shadow

__all__ = [
    "DEFAULT_COLOURS",
    "GROUND_TRUTH_README",
    "ClipResult",
    "EstimatorNoise",
    "LocalMotion",
    "MannequinColours",
    "MannequinPainter",
    "PersonTruth",
    "SceneCamera",
    "background",
    "draw_label",
    "draw_shadow",
    "frame_detections",
    "generated_walk",
    "joints_box",
    "make_clip",
    "person_truth",
    "place_motion",
    "splice",
]
