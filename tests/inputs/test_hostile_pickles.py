"""Issue 13: tiny or strange mocap files that ask for huge memory (or block) are skipped, not loaded.

Each hostile file is generated here (pickle bytes written by hand, or ``pickle.dumps`` of harmless
objects patched afterwards; nothing hostile is ever loaded with the real pickle) and put in a mocap
folder beside one good frame. ``load_mocap`` runs in a subprocess that imports only
``vidforecast.inputs.frankmocap`` (no torch) under an address-space limit, so a regression fails
(MemoryError, a crash, or a peak-memory assertion) instead of swapping, and under a timeout, so a
FIFO that the loader opened, or a hash that never ends, fails instead of hanging.
"""

from __future__ import annotations

import json
import os
import pickle
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vidforecast.inputs.frankmocap_writer import person_from_params, write_frame
from vidforecast.inputs.safe_pickle import MAX_FRAME_BYTES, MAX_OPCODES

resource = pytest.importorskip("resource")  # RLIMIT_AS: POSIX only

REPO = Path(__file__).resolve().parents[2]
BAD = "00001_prediction_result.pkl"
LIMIT = 1.5 * 2**30  # address space for the load, raised to baseline + 1 GiB if the interpreter already needs more
PEAK_GROWTH_MIB = 256  # a good frame and a refused one cost a few MiB; every hostile case asks for GBs
TIMEOUT_S = 60

RUNNER = r"""
import json, resource, sys
from vidforecast.inputs.frankmocap import load_mocap

try:
    baseline = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
except OSError:
    baseline = 0
soft = int(max(float(sys.argv[2]), baseline + 2**30))
hard = resource.getrlimit(resource.RLIMIT_AS)[1]
resource.setrlimit(resource.RLIMIT_AS, (soft if hard == resource.RLIM_INFINITY else min(soft, hard), hard))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
mocap = load_mocap(sys.argv[1])
growth = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
print(json.dumps({
    "frames": {str(k): len(v) for k, v in mocap.frames.items()},
    "skipped": mocap.skipped,
    "peak_growth_mib": growth / 1024 if sys.platform != "darwin" else growth / 2**20,
    "torch": any(m == "torch" or m.startswith("torch.") for m in sys.modules),
}))
"""


# ----------------------------------------------------------------------------- pickle bytes, by hand
def glob(module: str, name: str) -> bytes:
    return pickle.GLOBAL + f"{module}\n{name}\n".encode()


def i32(n: int) -> bytes:
    return pickle.BININT + struct.pack("<i", n)


def text(s: str) -> bytes:  # a Python 2 str (SHORT_BINSTRING); the loader decodes it as latin1
    return pickle.SHORT_BINSTRING + bytes([len(s)]) + s.encode("latin1")


def body(obj: object) -> bytes:
    """``pickle.dumps(obj)``'s opcodes without the protocol header and STOP, to embed in a stream (memo shared)."""
    data = pickle.dumps(obj, protocol=2)
    assert data[:2] == pickle.PROTO + b"\x02" and data[-1:] == pickle.STOP
    return data[2:-1]


PROTO2 = pickle.PROTO + b"\x02"
RECONSTRUCT = glob("numpy._core.multiarray", "_reconstruct") + glob("numpy", "ndarray")
OBJECT_DTYPE = glob("numpy", "dtype") + text("O8") + pickle.NEWFALSE + pickle.NEWTRUE + pickle.TUPLE3 + pickle.REDUCE


def reconstruct_declaring(n: int, module: str = "numpy._core.multiarray") -> bytes:
    """numpy's ``_reconstruct(ndarray, (n,), 'O')``: allocates n object slots (75 bytes of pickle for n = 3e8)."""
    call = glob(module, "_reconstruct") + glob("numpy", "ndarray") + i32(n) + pickle.TUPLE1 + text("O")
    return PROTO2 + call + pickle.TUPLE3 + pickle.REDUCE + pickle.STOP


def setstate_declaring(n: int, items: int) -> bytes:
    """An empty array, then ``__setstate__((1, (n,), dtype('O'), False, [None] * items))`` by BUILD."""
    empty = RECONSTRUCT + pickle.BININT1 + b"\x00" + pickle.TUPLE1 + text("b") + pickle.TUPLE3 + pickle.REDUCE
    listed = pickle.EMPTY_LIST + (pickle.MARK + pickle.NONE * items + pickle.APPENDS if items else b"")
    state = pickle.MARK + pickle.BININT1 + b"\x01" + i32(n) + pickle.TUPLE1 + OBJECT_DTYPE + pickle.NEWFALSE + listed
    return PROTO2 + empty + state + pickle.TUPLE + pickle.BUILD + pickle.STOP


def call_with_one(module: str, name: str, arg: bytes) -> bytes:
    return PROTO2 + glob(module, name) + arg + pickle.TUPLE1 + pickle.REDUCE + pickle.STOP


def laughs(depth: int, width: int = 10, leaf: object = 0.0, kind: type = list) -> object:
    """``width ** depth`` leaves in a few hundred bytes of pickle: every level is one object shared ``width`` times."""
    node = kind([leaf] * width)
    for _ in range(depth - 1):
        node = kind([node] * width)
    return node


def list_copies(items: int, copies: int) -> bytes:
    """A list of ``items`` Nones, then ``list(it)`` ``copies`` times over: few bytes a copy, 8 bytes an item each."""
    out = PROTO2 + pickle.EMPTY_LIST + pickle.BINPUT + b"\x00" + pickle.MARK + pickle.NONE * items + pickle.APPENDS
    for _ in range(copies):
        out += glob("builtins", "list") + pickle.BINGET + b"\x00" + pickle.TUPLE1 + pickle.REDUCE + pickle.POP
    return out + pickle.STOP


def setitem_into_array() -> bytes:
    """``array[0] = <a billion-leaf list>``: numpy would convert the list."""
    array = RECONSTRUCT + pickle.BININT1 + b"\x01" + pickle.TUPLE1 + text("f8") + pickle.TUPLE3 + pickle.REDUCE
    return PROTO2 + array + pickle.BININT1 + b"\x00" + body(laughs(9)) + pickle.SETITEM + pickle.STOP


def tuple_key() -> bytes:
    """``{<1e10-leaf tuple>: 1}``: hashing the key walks every leaf (hours). Not built here, which would hash it."""
    return (
        PROTO2
        + pickle.EMPTY_DICT
        + body(laughs(5, 100, 0, tuple))
        + pickle.BININT1
        + b"\x01"
        + pickle.SETITEM
        + pickle.STOP
    )


# ----------------------------------------------------------------------------- frames
def make_person(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return person_from_params(
        pose_aa=rng.normal(0, 0.3, 72).astype(np.float32),
        betas=rng.normal(0, 1, 10).astype(np.float32),
        camera_wp=np.array([0.95, 0.05, -0.1], dtype=np.float32),
        bbox_xywh=np.array([100, 50, 80, 200], dtype=np.float64),
        joints_img=rng.uniform(0, 500, (49, 3)).astype(np.float32),
    )


def frame_with(key: str, value: object) -> Callable[[Path], None]:
    """A real-looking frame 1 whose one person has ``key`` set to ``value`` (written, never loaded here)."""

    def write(folder: Path) -> None:
        person = make_person(1)
        person[key] = value
        write_frame(folder, 1, [person], "/f/1.jpg", placeholders=False)

    return write


def raw(data: bytes) -> Callable[[Path], None]:
    def write(folder: Path) -> None:
        (folder / BAD).write_bytes(data)

    return write


def link_to(target: str) -> Callable[[Path], None]:
    def write(folder: Path) -> None:
        if not os.path.exists(target):
            pytest.skip(f"no {target} here")
        os.symlink(target, folder / BAD)

    return write


def fifo(folder: Path) -> None:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    os.mkfifo(folder / BAD)


def sparse_past_the_cap(folder: Path) -> None:
    with open(folder / BAD, "wb") as f:
        f.truncate(MAX_FRAME_BYTES + 2**20)  # a hole: no disk, no memory to write it


def demo_type_array(folder: Path) -> None:
    write_frame(folder, 1, [make_person(1)], "/f/1.jpg", placeholders=False, extra={"demo_type": np.arange(2)})


CASES: dict[str, tuple[Callable[[Path], None], str]] = {
    "reconstruct-3e8-objects": (
        raw(reconstruct_declaring(300_000_000)),
        "declares a numpy array of 300,000,000 object elements (2.2 GiB)",
    ),
    "reconstruct-1e9-numpy1-path": (
        raw(reconstruct_declaring(10**9, "numpy.core.multiarray")),
        "declares a numpy array of 1,000,000,000 object elements (7.5 GiB)",
    ),
    "setstate-3e8-objects": (raw(setstate_declaring(300_000_000, 0)), "numpy array of 300,000,000 object elements"),
    "setstate-short-object-list": (raw(setstate_declaring(1000, 2)), "object array whose items do not match its shape"),
    "bytearray-2e9": (
        raw(call_with_one("builtins", "bytearray", i32(2 * 10**9))),
        "2,000,000,000 bytes in a bytearray",
    ),
    "bytes-2e9-python2-name": (
        raw(call_with_one("__builtin__", "bytes", i32(2 * 10**9))),
        "2,000,000,000 bytes in a bytes (1.9 GiB)",
    ),
    "bytearray8-opcode-2e9": (
        raw(pickle.PROTO + b"\x05" + pickle.BYTEARRAY8 + struct.pack("<Q", 2 * 10**9) + pickle.STOP),
        "2,000,000,000 bytes in a bytearray (1.9 GiB)",
    ),
    "memo-index-1e8": (
        raw(PROTO2 + pickle.NONE + pickle.LONG_BINPUT + struct.pack("<I", 10**8) + pickle.STOP),
        "holds a NoneType, not the dict",  # read fine in a few bytes; the C unpickler took 1.5 GB for it
    ),
    "list-copies": (  # each copy is small; together they pass the cap, and the sentence says so
        raw(list_copies(200_000, 500)),
        "declares a list of 200,000 items (12.2 MiB), which with what came before takes it past the 64.0 MiB",
    ),
    "opcode-flood": (raw(PROTO2 + pickle.NONE * (MAX_OPCODES + 10) + pickle.STOP), f"more than {MAX_OPCODES:,}"),
    "str-of-shared-list": (raw(call_with_one("builtins", "str", body(laughs(9)))), "builtins.str of a list"),
    "dtype-of-shared-list": (raw(call_with_one("numpy", "dtype", body(laughs(9)))), "numpy.dtype of a list"),
    "setitem-into-array": (raw(setitem_into_array()), "item assignment into a ndarray"),
    "tuple-dict-key": (raw(tuple_key()), "dict keys or set items that are slow to hash"),
    "tuple-frozenset-item": (
        raw(pickle.PROTO + b"\x04" + pickle.MARK + body(laughs(5, 100, 0, tuple)) + pickle.FROZENSET + pickle.STOP),
        "dict keys or set items that are slow to hash",
    ),
    "huge-int-dict-key": (
        raw(PROTO2 + pickle.EMPTY_DICT + body(2 ** (8 * 10**5)) + pickle.NONE + pickle.SETITEM + pickle.STOP),
        "dict keys or set items that are slow to hash",
    ),
    "billion-laughs-pose-1e8": (
        frame_with("pred_body_pose", laughs(8)),
        "pred_body_pose'] as a list that is not (1, 72) or (72,) numbers",
    ),
    "billion-laughs-pose-1e9": (frame_with("pred_body_pose", laughs(9)), "as a list that is not (1, 72) or (72,)"),
    "laughs-under-a-fitting-shape": (
        frame_with("pred_betas", [[laughs(8)] * 10]),
        "pred_betas'] as a list that is not (1, 10) or (10,) numbers",
    ),
    "shared-array-leaves": (
        frame_with("pred_joints_img", [[np.zeros(10**6)] * 3] * 49),
        "pred_joints_img'] as a list that is not (49, 3) numbers",
    ),
    "ratio-too-big-for-a-float": (frame_with("bbox_scale_ratio", 10**400), "bbox_scale_ratio'] too large for a float"),
    "demo-type-array": (demo_type_array, "has a ndarray as demo_type"),
    "link-to-dev-zero": (link_to("/dev/zero"), "is a device, not a regular pickle file"),
    "link-to-dev-urandom": (link_to("/dev/urandom"), "is a device, not a regular pickle file"),
    "fifo": (fifo, "is a FIFO (named pipe), not a regular pickle file, so it is not opened"),
    "one-person-5000-times": (  # a few hundred KB standing for 5,000 people: the tracker's cost is their square
        lambda folder: write_frame(folder, 1, [make_person(1)] * 5_000, "/f/1.jpg", placeholders=False),
        "has 5000 people in one frame; more than 64 is not a video's detections",
    ),
    "sparse-past-the-cap": (sparse_past_the_cap, "is 65.0 MiB, more than the 64.0 MiB a FrankMocap frame file can be"),
}


def load_in_subprocess(folder: Path) -> dict:
    """``load_mocap(folder)`` in a fresh interpreter under the address-space limit and the timeout."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    try:
        done = subprocess.run(
            [sys.executable, "-c", RUNNER, str(folder), str(LIMIT)],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=env,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"load_mocap did not return in {TIMEOUT_S} s (it opened a FIFO, or hashed without end)")
    assert done.returncode == 0, f"load_mocap died (rc {done.returncode}):\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("case", list(CASES))
def test_hostile_frame_is_skipped_with_its_reason(tmp_path, case):
    write_bad, expected = CASES[case]
    folder = tmp_path / "mocap"
    folder.mkdir()
    write_frame(folder, 0, [make_person(0)], "/f/0.jpg")
    write_bad(folder)
    result = load_in_subprocess(folder)
    assert result["frames"] == {"0": 1}  # the good frame, whole; the bad one is a frame without detections
    assert [name for name, _ in result["skipped"]] == [BAD]
    reason = result["skipped"][0][1]
    assert expected in reason, reason
    assert (
        "\n" not in reason and len(reason) < 300 and not reason.endswith(".")
    )  # one sentence, InputError adds the "."
    assert result["peak_growth_mib"] < PEAK_GROWTH_MIB, result
    assert not result["torch"]


def test_only_hostile_files_fail_the_folder_naming_the_first(tmp_path):
    """With no usable file the run still fails (existing behaviour), with a sentence, not a MemoryError."""
    folder = tmp_path / "mocap"
    folder.mkdir()
    raw(reconstruct_declaring(300_000_000))(folder)
    (folder / "00002_prediction_result.pkl").write_bytes(call_with_one("builtins", "bytearray", i32(2 * 10**9)))
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", RUNNER, str(folder), str(LIMIT)], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.returncode == 1
    assert "InputError" in done.stderr and "has no readable FrankMocap prediction file: all 2 failed" in done.stderr
    assert f"(first: {BAD} declares a numpy array of 300,000,000 object elements" in done.stderr
    assert "MemoryError" not in done.stderr
