"""The Human3.6M benchmark protocols of the motion-forecasting literature, reproduced exactly.

Two protocols, both on one subject folder of the exp-map release (``<action>_<1,2>.txt[.xz]``,
50 fps, 99 values a frame), both at 25 fps (every second frame, ``range(0, n, 2)``), both
with windows drawn by the same seeded RNG, and both reported at future frames 2, 4, 8, 10, 14
and 25 (80, 160, 320, 400, 560 and 1000 ms):

``"h36m-euler"`` (Jain et al. 2016 S-RNN seeds as ported by Martinez et al. 2017,
una-dinosauria/human-motion-prediction; the protocol of the 2CH-TR paper's tables):
  * 8 windows per action, :func:`window_starts` with ``n_windows=8`` (``find_indices_srnn`` in
    ``src/seq2seq_model.py``). A window's first predicted frame is ``start + 50``
    (``get_batch_srnn``: ``idx = idx + 50``; ``decoder_outputs = data[idx:idx + 25]``); its
    last observed frame is ``start + 49`` (the decoder's first input). Our forecasters see the
    10 frames ``start + 40 .. start + 49``.
  * :func:`euler_error`: every exp-map triplet (columns 3..98, root rotation included, the loop
    ``for k in np.arange(3, 97, 3)``) -> ``expmap2rotmat`` -> ``rotmat2euler``; columns 0..5 set
    to 0 in prediction and truth; per window, the columns whose standard deviation over that
    window's 25 ground-truth future frames exceeds 1e-4 are kept (``src/baselines.py``,
    ``running_average``: ``np.std(dec_out[i], 0) > 1e-4``); the Euclidean norm over those
    columns per frame; the mean over the 8 windows. Radians.

``"h36m-3d"`` (Mao et al. 2020 "History repeats itself", wei-mao-2019/HisRepItself; Guo et al.
2023 siMLPe, dulucas/siMLPe; both ``find_indices_256``):
  * 256 windows per action: the same RNG and the same draws, 128 iterations instead of 4.
  * :func:`mpjpe_3d`: root position and rotation zeroed (siMLPe ``H36MEval._preprocess``:
    ``pose_info[:, :2] = 0``), forward kinematics of the 32-joint skeleton (Martinez's
    ``_some_variables`` offsets, millimetres), per-frame mean joint distance, mean over windows.
    The papers call it "MPJPE over 22 joints": the model predicts the 22 joints
    :data:`JOINTS_USED_3D`, the others come from the ground truth (0, 1, 6, 11: fixed once the
    root is zeroed) or copy a coincident joint (16, 20, 23, 24, 28, 31 <- 13, 19, 22, 13, 27, 30,
    ``joint_to_ignore`` / ``joint_equal``), and the code then averages over all **32** joints
    (``torch.mean(torch.norm(pred - gt, dim=3), dim=2)`` in siMLPe ``exps/baseline_h36m/test.py``
    ``regress_pred`` and HisRepItself ``main_h36m_3d_eval.py``). For a forecaster of exp-maps
    this is exactly the mean over the 32 forward-kinematics joints, which is the default here;
    ``joints="used22"`` gives the plain mean over the 22.

Missing action files (S7, S9 and S11 of this release lack some) are reported, never averaged.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from vidforecast.datasets.expmap import H36M_COLUMNS, H36M_SKELETON, read_h36m_expmap_array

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
HORIZON_FRAMES = (2, 4, 8, 10, 14, 25)  # 1-based future frames (Martinez prints errors[1, 3, 7, 9, 13, 24])
FPS = 25.0
HORIZONS_MS = tuple(int(round(f * 1000 / FPS)) for f in HORIZON_FRAMES)  # 80 ... 1000
SEED = 1234567890  # Jain et al.'s fixed seed (RNNexp forecastTrajectories.py)
PREFIX, SUFFIX = 50, 100  # find_indices_srnn: start drawn in [16, T - PREFIX - SUFFIX)
MIN_START = 16
N_OBSERVED = 10  # frames a forecaster sees (the 2CH-TR prefix N); the last is start + 49
N_FUTURE = 25  # frames evaluated, start + 50 .. start + 74
STD_THRESHOLD = 1e-4  # Martinez / Jain: Euler columns with a smaller std are left out

PROTOCOLS: dict[str, dict[str, Any]] = {
    "h36m-euler": {"n_windows": 8, "unit": "rad", "metric": "Euler-angle error"},
    "h36m-3d": {"n_windows": 256, "unit": "mm", "metric": "MPJPE"},
}

# 3D protocol joint bookkeeping (indices into the 32-joint tree of H36M_SKELETON).
JOINTS_IGNORED_3D = (0, 1, 6, 11, 16, 20, 23, 24, 28, 31)  # HisRepItself/LearnTrajDep joint_to_ignore
JOINTS_USED_3D = (2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 21, 22, 25, 26, 27, 29, 30)
JOINTS_COPIED_3D = {16: 13, 20: 19, 23: 22, 24: 13, 28: 27, 31: 30}  # joint_to_ignore -> joint_equal

Forecaster = Callable[[np.ndarray], np.ndarray]
"""(W, 10, 99) observed exp-map frames -> (W, 25, 99) forecast, same layout."""

GIMBAL_LOCK_COS = 1e-6  # below this cos(E2), rotmat_to_euler switches to a stable conversion


# --------------------------------------------------------------------------------------------
# Rotations in the conventions of Martinez et al.'s data_utils.py (ports of Jain's Matlab code)
# --------------------------------------------------------------------------------------------


def expmap_to_rotmat(r: np.ndarray) -> np.ndarray:
    """(..., 3) exp-map -> (..., 3, 3) rotation matrices (column vectors), Rodrigues' formula.

    Martinez's ``expmap2rotmat`` is the same formula, ``R = I + sin(t) K + (1 - cos(t)) K^2``
    with ``K`` the cross-product matrix of the axis, but it divides by ``|r| + eps32`` to get
    the axis, which shrinks it by up to 1.2e-7 / |r| (matrices off by at most 3.3e-7, not
    quite orthogonal, at small angles); we use the exact map (``Rotation.from_rotvec``).
    The difference moves the protocol errors by less than 1e-6.
    """
    r = np.asarray(r, dtype=np.float64)
    flat = r.reshape(-1, 3)
    return Rotation.from_rotvec(flat).as_matrix().reshape(r.shape[:-1] + (3, 3))


def rotmat_to_expmap(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) exp-map with angle in [0, pi].

    The inverse of :func:`expmap_to_rotmat` (Martinez's ``rotmat2expmap`` goes through a
    quaternion and loses precision near pi; scipy's conversion is the same map, stably).
    """
    rot = np.asarray(rot, dtype=np.float64)
    flat = rot.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(rot.shape[:-2] + (3,))


def rotmat_to_euler(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) Euler angles (E1, E2, E3), radians.

    Martinez et al.'s ``rotmat2euler`` (Jain's ``RotMat2Euler.m``), vectorised:
    ``E2 = -asin(R[0,2])``, ``E1 = atan2(R[1,2], R[2,2])``, ``E3 = atan2(R[0,1], R[0,0])``
    (their division of both atan2 arguments by ``cos E2 >= 0`` changes nothing), i.e.
    ``R.T = Rz(E3) Ry(E2) Rx(E1)`` -- scipy's extrinsic ``"xyz"`` angles of ``R.T``;
    E2 in [-pi/2, pi/2], E1 and E3 in (-pi, pi].

    Near gimbal lock (``cos E2 < 1e-6``) those formulas take E1 and E3 from entries of size
    ``cos E2`` and return noise; there we use scipy's stable conversion, which sets E3 to 0 at
    the lock. (The reference's own special case, taken only when ``R[0,2]`` is exactly +-1,
    returns ``E1 = atan2(R[0,1], R[0,2])``, which is 0 or pi whatever the rotation, so it is
    not reproduced. No frame of the release comes within 1e-6 of the lock: both give the same
    numbers on the data.)
    """
    rot = np.asarray(rot, dtype=np.float64)
    e2 = -np.arcsin(np.clip(rot[..., 0, 2], -1.0, 1.0))
    e1 = np.arctan2(rot[..., 1, 2], rot[..., 2, 2])
    e3 = np.arctan2(rot[..., 0, 1], rot[..., 0, 0])
    out = np.stack([e1, e2, e3], axis=-1)
    locked = np.hypot(rot[..., 0, 0], rot[..., 0, 1]) < GIMBAL_LOCK_COS
    if np.any(locked):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # scipy's "Gimbal lock detected"
            out[locked] = Rotation.from_matrix(np.swapaxes(rot[locked], -1, -2)).as_euler("xyz")
    return out


def euler_to_rotmat(euler: np.ndarray) -> np.ndarray:
    """(..., 3) Euler angles (E1, E2, E3) of :func:`rotmat_to_euler` -> (..., 3, 3) matrices.

    ``R = (Rz(E3) Ry(E2) Rx(E1)).T``.
    """
    euler = np.asarray(euler, dtype=np.float64)
    flat = euler.reshape(-1, 3)
    mats = Rotation.from_euler("xyz", flat).as_matrix().transpose(0, 2, 1)
    return mats.reshape(euler.shape[:-1] + (3, 3))


def expmap_to_euler(r: np.ndarray) -> np.ndarray:
    """(..., 3) exp-map -> (..., 3) Euler angles: ``rotmat2euler(expmap2rotmat(r))``."""
    return rotmat_to_euler(expmap_to_rotmat(r))


def euler_to_expmap(euler: np.ndarray) -> np.ndarray:
    """(..., 3) Euler angles -> (..., 3) exp-map (angle in [0, pi])."""
    return rotmat_to_expmap(euler_to_rotmat(euler))


def euler_channels(frames: np.ndarray) -> np.ndarray:
    """(..., 99) H3.6M exp-map frames -> (..., 99) the Euler form the error is computed on.

    Columns 3..98 (32 triplets: root rotation and the 31 joints) become Euler angles; columns
    0..5 (root position and rotation) are then set to zero, as in Martinez's ``translate.py``.
    """
    frames = np.asarray(frames, dtype=np.float64)
    _check_columns(frames)
    out = np.empty_like(frames)
    out[..., 3:] = expmap_to_euler(frames[..., 3:].reshape(frames.shape[:-1] + (32, 3))).reshape(
        frames.shape[:-1] + (96,)
    )
    out[..., :6] = 0.0
    return out


# --------------------------------------------------------------------------------------------
# Data and windows
# --------------------------------------------------------------------------------------------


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
    not both present is absent from the result (only :data:`ACTIONS` are looked for).
    """
    subject_dir = Path(subject_dir)
    if not subject_dir.is_dir():
        raise FileNotFoundError(f"{subject_dir}: not a directory")
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for action in ACTIONS:
        paths = [_find_file(subject_dir, action, sub) for sub in (1, 2)]
        if all(p is not None for p in paths):
            seq1, seq2 = (read_h36m_expmap_array(p)[::2] for p in paths)
            out[action] = (seq1, seq2)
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


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------


def _check_columns(x: np.ndarray) -> None:
    if x.shape[-1] != H36M_COLUMNS:
        raise ValueError(f"expected {H36M_COLUMNS} exp-map columns, got shape {x.shape}")


def _check_pair(pred: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, truth = np.asarray(pred, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if pred.ndim != 3 or pred.shape != truth.shape:
        raise ValueError(f"pred and truth must both be (W, T', 99), got {pred.shape} and {truth.shape}")
    _check_columns(pred)
    if not np.isfinite(pred).all():
        raise ValueError("the forecast contains NaN or infinite values")
    return pred, truth


def euler_error(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Martinez / Jain Euler-angle error: (W, T', 99) exp-map pred and truth -> (T',) radians.

    Per window: :func:`euler_channels` of both (Euler angles, columns 0..5 zeroed); keep the
    columns whose std over the window's T' ground-truth frames is > 1e-4; per frame the L2
    norm of the difference over those columns. Returns the mean over the W windows.
    """
    pred, truth = _check_pair(pred, truth)
    pe, te = euler_channels(pred), euler_channels(truth)
    used = np.std(te, axis=1, keepdims=True) > STD_THRESHOLD  # (W, 1, 99)
    err = np.sqrt(np.sum(np.where(used, (pe - te) ** 2, 0.0), axis=-1))  # (W, T')
    return err.mean(axis=0)


def h36m_positions_mm(frames: np.ndarray) -> np.ndarray:
    """(..., 99) exp-map frames -> (..., 32, 3) joint positions, millimetres, root zeroed.

    Martinez's ``fkl`` (row vectors): ``R_j = expmap2rotmat(r_j) @ R_parent``,
    ``p_j = offset_j @ R_parent + p_parent``, with columns 0..5 (root position and rotation)
    set to zero first, as the 3D protocol does.
    """
    frames = np.asarray(frames, dtype=np.float64)
    _check_columns(frames)
    lead = frames.shape[:-1]
    local = expmap_to_rotmat(frames[..., 3:].reshape(lead + (32, 3)))
    local[..., 0, :, :] = np.eye(3)  # zeroed root rotation
    offsets = H36M_SKELETON.offsets_m * 1000.0
    parents = H36M_SKELETON.parents
    glob = np.empty(lead + (32, 3, 3))
    pos = np.empty(lead + (32, 3))
    glob[..., 0, :, :] = local[..., 0, :, :]
    pos[..., 0, :] = offsets[0]  # zeroed root position (+ its zero offset)
    for j in range(1, 32):
        p = int(parents[j])
        pos[..., j, :] = np.einsum("k,...kl->...l", offsets[j], glob[..., p, :, :]) + pos[..., p, :]
        glob[..., j, :, :] = local[..., j, :, :] @ glob[..., p, :, :]
    return pos


def mpjpe_3d(pred: np.ndarray, truth: np.ndarray, joints: Literal["literature", "used22"] = "literature") -> np.ndarray:
    """3D-protocol MPJPE: (W, T', 99) exp-map pred and truth -> (T',) millimetres.

    Forward kinematics with the root zeroed (:func:`h36m_positions_mm`), per-joint distance,
    mean over joints, then over windows. ``joints="literature"`` averages over all 32 joints,
    which is what HisRepItself / siMLPe compute for their "22-joint" MPJPE (the 4 fixed joints
    contribute 0, the 6 duplicated joints repeat their twin's error; see the module docstring);
    ``"used22"`` averages over :data:`JOINTS_USED_3D` only.
    """
    pred, truth = _check_pair(pred, truth)
    dist = np.linalg.norm(h36m_positions_mm(pred) - h36m_positions_mm(truth), axis=-1)  # (W, T', 32)
    if joints == "used22":
        dist = dist[..., list(JOINTS_USED_3D)]
    elif joints != "literature":
        raise ValueError(f"joints must be 'literature' or 'used22', got {joints!r}")
    return dist.mean(axis=(0, 2))


# --------------------------------------------------------------------------------------------
# Forecasters
# --------------------------------------------------------------------------------------------


def zero_velocity_forecaster(observed: np.ndarray) -> np.ndarray:
    """(W, 10, 99) -> (W, 25, 99): the last observed frame repeated (Martinez's zero-velocity)."""
    observed = np.asarray(observed, dtype=np.float64)
    return np.repeat(observed[:, -1:], N_FUTURE, axis=1)


def model_forecaster(model, batch_size: int = 256) -> Forecaster:
    """Wrap a :class:`~vidforecast.model.TwoChannelTransformer` (``n_params = 99``) as a Forecaster.

    observed (W, 10, 99) -> float32 -> ``pad_observation`` -> ``model(x)[:, N:]`` under
    ``torch.inference_mode`` with the model in eval mode (its previous mode is restored),
    in batches of ``batch_size`` on the model's device -> (W, 25, 99) float64 numpy.
    The raw exp-map values go in and out: a model trained on normalised values needs a wrapper
    of its own.
    """
    import torch

    from vidforecast.model import pad_observation

    c = model.config
    if c.n_params != H36M_COLUMNS:
        raise ValueError(f"the model has n_params={c.n_params}; the H3.6M protocols need {H36M_COLUMNS}")
    if c.n_observed != N_OBSERVED or c.n_future != N_FUTURE:
        raise ValueError(
            f"the model observes {c.n_observed} and forecasts {c.n_future} frames; "
            f"the protocols give {N_OBSERVED} and score {N_FUTURE}"
        )

    def forecast(observed: np.ndarray) -> np.ndarray:
        observed = np.asarray(observed)
        if observed.ndim != 3 or observed.shape[1:] != (N_OBSERVED, H36M_COLUMNS):
            raise ValueError(f"expected (W, {N_OBSERVED}, {H36M_COLUMNS}) observed frames, got {observed.shape}")
        device = next(model.parameters()).device
        was_training = model.training
        model.eval()
        outs = []
        try:
            with torch.inference_mode():
                for i in range(0, len(observed), batch_size):
                    x = torch.as_tensor(observed[i : i + batch_size], dtype=torch.float32, device=device)
                    y = model(pad_observation(x, c.n_future))[:, c.n_observed :]
                    outs.append(y.float().cpu().numpy())
        finally:
            model.train(was_training)
        return np.concatenate(outs).astype(np.float64)

    return forecast


# --------------------------------------------------------------------------------------------
# Protocol runner and table
# --------------------------------------------------------------------------------------------


def evaluate_protocol(protocol: str, subject_dir: str | Path, forecasters: dict[str, Forecaster]) -> dict[str, Any]:
    """Run ``"h36m-euler"`` or ``"h36m-3d"`` on one subject folder for every forecaster.

    Returns a JSON-serialisable dict::

        {"protocol": str, "subject": folder name, "metric": str, "unit": "rad" | "mm",
         "n_windows": 8 | 256, "horizon_frames": [2, 4, 8, 10, 14, 25],
         "horizons_ms": [80, 160, 320, 400, 560, 1000],
         "actions": {action: {model: [6 floats]}},   # only the actions evaluated
         "mean": {model: [6 floats]},                 # mean over those actions
         "missing": [action, ...]}                    # files absent (or too short): not averaged
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; choose one of {sorted(PROTOCOLS)}")
    if not forecasters:
        raise ValueError("no forecasters given")
    spec = PROTOCOLS[protocol]
    metric = euler_error if protocol == "h36m-euler" else mpjpe_3d
    data = load_subject(subject_dir)
    cols = [f - 1 for f in HORIZON_FRAMES]
    actions: dict[str, dict[str, list[float]]] = {}
    missing: list[str] = []
    for action in ACTIONS:
        if action not in data:
            missing.append(action)
            continue
        seq1, seq2 = data[action]
        try:
            obs, fut = protocol_windows(seq1, seq2, spec["n_windows"])
        except ValueError:
            missing.append(action)
            continue
        actions[action] = {}
        for name, forecaster in forecasters.items():
            pred = np.asarray(forecaster(obs.copy()), dtype=np.float64)
            if pred.shape != fut.shape:
                raise ValueError(f"forecaster {name!r} returned {pred.shape}, expected {fut.shape}")
            actions[action][name] = [float(v) for v in metric(pred, fut)[cols]]
    mean = {
        name: [
            float(np.mean([actions[a][name][k] for a in actions])) if actions else math.nan for k in range(len(cols))
        ]
        for name in forecasters
    }
    return {
        "protocol": protocol,
        "subject": Path(subject_dir).name,
        "metric": spec["metric"],
        "unit": spec["unit"],
        "n_windows": spec["n_windows"],
        "horizon_frames": list(HORIZON_FRAMES),
        "horizons_ms": list(HORIZONS_MS),
        "actions": actions,
        "mean": mean,
        "missing": missing,
    }


def print_table(result: dict[str, Any], console=None) -> None:
    """Print an :func:`evaluate_protocol` result as a rich table, in the layout of the 2CH-TR
    paper's tables: one row per model per action, one column per horizon (ms), the best value
    of each column of an action in bold; then the mean over the evaluated actions, and the
    missing actions named under the table.
    """
    from rich import box
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    digits = 3 if result.get("unit") == "rad" else 1
    title = (
        f"{result['protocol']}: {result.get('metric', '')} ({result.get('unit', '')}) on "
        f"{result['subject']}, {result.get('n_windows', '?')} windows per action"
    )
    table = Table(title=title, box=box.SIMPLE_HEAD)
    table.add_column("action", no_wrap=True)
    table.add_column("model", no_wrap=True)
    for ms in result["horizons_ms"]:
        table.add_column(f"{ms}", justify="right")

    def add_block(label: str, rows: dict[str, list[float]], end_section: bool) -> None:
        names = list(rows)
        best = [min(rows[n][k] for n in names) for k in range(len(result["horizons_ms"]))]
        for i, name in enumerate(names):
            cells = []
            for k, v in enumerate(rows[name]):
                text = f"{v:.{digits}f}"
                cells.append(f"[bold]{text}[/bold]" if len(names) > 1 and v == best[k] else text)
            table.add_row(
                label.upper() if i == 0 else "", name, *cells, end_section=end_section and i == len(names) - 1
            )

    for action, rows in result["actions"].items():
        add_block(action, rows, end_section=True)
    if result["actions"]:
        add_block("mean", result["mean"], end_section=False)
    console.print(table)
    if result["missing"]:
        console.print(f"missing (not averaged): {', '.join(result['missing'])}")
