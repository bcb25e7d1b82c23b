"""Data and test windows shared by the Human3.6M benchmark protocols (see :mod:`.protocols`).

One subject folder of the exp-map release (``<action>_<1,2>.txt[.xz]``, 50 fps, 99 values a
frame) is read at 25 fps (every second frame, Martinez's ``range(0, n, 2)``), and each action's
test windows are drawn by Jain et al.'s seeded RNG: ``find_indices_srnn`` of Martinez et al.
(``src/seq2seq_model.py``) for 8 windows, ``find_indices_256`` of HisRepItself / siMLPe for
256 (the same draws, 128 iterations instead of 4). A window's first predicted frame is
``start + 50`` (``get_batch_srnn``: ``idx = idx + 50``; ``decoder_outputs = data[idx:idx + 25]``);
its last observed frame is ``start + 49`` (the decoder's first input). Our forecasters see the
10 frames ``start + 40 .. start + 49``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vidforecast.core.errors import InputError
from vidforecast.datasets.expmap import H36M_COLUMNS, H36M_SKELETON, read_h36m_expmap_array
from vidforecast.forecast.model import ModelConfig

ACTIONS: tuple[str, ...] = (
    "walking",
    "eating",
    "smoking",
    "discussion",
    "directions",
    "greeting",
    "phoning",
    "posing",
    "purchases",
    "sitting",
    "sittingdown",
    "takingphoto",
    "waiting",
    "walkingdog",
    "walkingtogether",
)  # the order of Martinez's ``define_actions("all")`` and of siMLPe's ``H36MEval``
# The 99 columns of a frame: root position (3), then one exp-map per joint of the 32-joint tree,
# the root rotation first.
N_ROTATIONS = len(H36M_SKELETON.parents)  # 32
FIRST_ROTATION_COLUMN = H36M_COLUMNS - 3 * N_ROTATIONS  # 3
SUB_SEQUENCES = (1, 2)  # every action is recorded twice: <action>_1 and <action>_2
SUBSAMPLE = 2  # Martinez's load_data keeps range(0, n, 2): the 50 fps release at 25 fps
SEED = 1234567890  # Jain et al.'s fixed seed (RNNexp forecastTrajectories.py)
PREFIX, SUFFIX = 50, 100  # find_indices_srnn: start drawn in [16, T - PREFIX - SUFFIX)
MIN_START = 16
# The window the 2CH-TR sees and forecasts: the model's own N = 10 (the last is start + 49)
# and T' = 25 (start + 50 .. start + 74, the 1000 ms of the literature's tables).
_MODEL_DEFAULTS = ModelConfig()
N_OBSERVED = _MODEL_DEFAULTS.n_observed
N_FUTURE = _MODEL_DEFAULTS.n_future


def _find_file(subject_dir: Path, action: str, sub: int) -> Path | None:
    for name in (f"{action}_{sub}.txt", f"{action}_{sub}.txt.xz"):
        if (subject_dir / name).is_file():
            return subject_dir / name
    return None


def load_subject(subject_dir: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read one subject folder: action -> (sub-sequence 1, sub-sequence 2), each (F, 99) at 25 fps.

    Files are ``<action>_<1,2>.txt`` or ``.txt.xz`` (raw 50 fps values, see
    :func:`~vidforecast.datasets.expmap.read_h36m_expmap_array`); every second frame is kept
    from the first (``range(0, n, 2)``, Martinez's ``load_data``). An action whose two files are
    not both present is absent from the result (only :data:`ACTIONS` are looked for); a folder
    with none of them is an :class:`~vidforecast.core.errors.InputError`, as a missing folder is.
    """
    subject_dir = Path(subject_dir)
    if not subject_dir.is_dir():
        raise InputError(subject_dir, "is not a folder; pass a Human3.6M subject folder such as .../h36m/S11")
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for action in ACTIONS:
        found = [_find_file(subject_dir, action, sub) for sub in SUB_SEQUENCES]
        paths = [p for p in found if p is not None]
        if len(paths) == len(found):
            seq1, seq2 = (read_h36m_expmap_array(p)[::SUBSAMPLE] for p in paths)
            out[action] = (seq1, seq2)
    if not out:
        raise InputError(
            subject_dir,
            "holds no Human3.6M exp-map pair <action>_1.txt and <action>_2.txt (or .txt.xz) "
            f"for any of the {len(ACTIONS)} actions ({', '.join(ACTIONS[:3])}, ...)",
        )
    return out


def window_starts(len1: int, len2: int, n_windows: int = 8, seed: int = SEED) -> list[tuple[int, int]]:
    """The literature's test windows of one action: [(sub-sequence 1 or 2, start), ...].

    len1, len2: lengths (frames, 25 fps) of the two sub-sequences. ``n_windows // 2`` times,
    ``rng.randint(16, len1 - 150)`` then ``rng.randint(16, len2 - 150)`` with
    ``rng = numpy.random.RandomState(seed)`` (high bound exclusive): Martinez's
    ``find_indices_srnn`` for 8 windows, ``find_indices_256`` of HisRepItself / siMLPe for 256
    (same RNG stream, so the first 8 of the 256 are the 8). Returned in drawing order
    (1, 2, 1, 2, ...), which is also the order of Martinez's batch (``(i % 2) + 1``).
    A window's first forecast frame is ``start + 50``; it observes frames up to ``start + 49``.
    """
    if n_windows <= 0 or n_windows % 2:
        raise ValueError(f"n_windows must be a positive even number, got {n_windows}")
    for length in (len1, len2):
        if length - PREFIX - SUFFIX <= MIN_START:
            raise ValueError(
                f"a sub-sequence of {length} frames is too short for the protocol windows "
                f"(needs more than {MIN_START + PREFIX + SUFFIX} frames at 25 fps)"
            )
    rng = np.random.RandomState(seed)
    out: list[tuple[int, int]] = []
    for _ in range(n_windows // 2):
        out.append((1, int(rng.randint(MIN_START, len1 - PREFIX - SUFFIX))))
        out.append((2, int(rng.randint(MIN_START, len2 - PREFIX - SUFFIX))))
    return out


def protocol_windows(
    seq1: np.ndarray, seq2: np.ndarray, n_windows: int = 8, seed: int = SEED
) -> tuple[np.ndarray, np.ndarray]:
    """(observed (W, 10, 99), future (W, 25, 99)) of one action's windows (see :func:`window_starts`).

    observed = frames ``start + 40 .. start + 49``, future = ``start + 50 .. start + 74``.
    """
    seqs = {1: seq1, 2: seq2}
    starts = window_starts(len(seq1), len(seq2), n_windows, seed)
    first = [start + PREFIX for _, start in starts]
    obs = np.stack([seqs[s][f - N_OBSERVED : f] for (s, _), f in zip(starts, first)])
    fut = np.stack([seqs[s][f : f + N_FUTURE] for (s, _), f in zip(starts, first)])
    return obs, fut


def check_columns(x: np.ndarray) -> None:
    """Both metrics read the 99 columns by position: refuse any other layout before they do."""
    if x.shape[-1] != H36M_COLUMNS:
        raise ValueError(f"expected {H36M_COLUMNS} exp-map columns, got shape {x.shape}")


def check_pair(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 (W, T', 99) pred and truth of one shape, the forecast finite: what the metrics assume."""
    pred, truth = np.asarray(pred, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if pred.ndim != 3 or pred.shape != truth.shape:
        raise ValueError(f"pred and truth must both be (W, T', 99), got {pred.shape} and {truth.shape}")
    check_columns(pred)
    if not np.isfinite(pred).all():
        raise ValueError("the forecast contains NaN or infinite values")
    return pred, truth
