"""FrankMocap outputs: the safe unpickler, the loader and the writer (generated fixtures only)."""

from __future__ import annotations

import os
import pickle
import pickletools
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
from helpers.frankmocap import body_frame_dict, dump, good_person_dict

from vidforecast.core.errors import InputError
from vidforecast.core.rotations import aa_to_matrix
from vidforecast.inputs.frankmocap import (
    Detection,
    MocapFrames,
    load_mocap,
    read_frame_file,
)
from vidforecast.inputs.frankmocap_writer import crop_of_bbox, person_from_params, write_frame
from vidforecast.inputs.mocap_places import find_mocap_dir, mocap_dir_candidates
from vidforecast.inputs.safe_pickle import UnloadedTorchTensor, load_pickle, loads_pickle

REPO = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------- fixtures
def make_person(seed: int = 0, bbox=(100, 50, 80, 200)) -> tuple[dict, dict]:
    """A person dict for the writer and the parameters it was made from."""
    rng = np.random.default_rng(seed)
    params = {
        "pose_aa": rng.normal(0, 0.3, 72).astype(np.float32),
        "betas": rng.normal(0, 1, 10).astype(np.float32),
        "camera_wp": np.array([0.9 + 0.1 * rng.random(), 0.05, -0.1], dtype=np.float32),
        "bbox_xywh": np.array(bbox, dtype=np.float64),
        "joints_img": rng.uniform(0, 500, (49, 3)).astype(np.float32),
    }
    return person_from_params(**params), params


class Touch:
    """A malicious object: unpickling it calls os.system('touch <marker>')."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch '{self.marker}'",))


def global_call_pickle(module: str, name: str) -> bytes:
    """Protocol-0 bytes that import module.name and call it with one string argument."""
    return f"c{module}\n{name}\n(S'x'\ntR.".encode()


def to_numpy1_paths(data: bytes) -> bytes:
    """Rewrite a numpy-2 pickle so it names numpy 1's module paths (numpy.core.*).

    GLOBAL (protocols 0-3) is a text line: a plain replace. From protocol 4 the names are
    length-prefixed unicode inside frames: re-emit the opcodes without FRAME (frames are
    optional) and with new lengths.
    """
    if b"\x95" not in data[:3]:  # no framing
        return data.replace(b"numpy._core.", b"numpy.core.")
    out = bytearray()
    ops = list(pickletools.genops(data))
    for i, (op, arg, pos) in enumerate(ops):
        end = ops[i + 1][2] if i + 1 < len(ops) else len(data)
        if op.name == "FRAME":
            continue
        if op.name == "SHORT_BINUNICODE" and isinstance(arg, str) and arg.startswith("numpy._core."):
            new = arg.replace("numpy._core.", "numpy.core.").encode()
            out += b"\x8c" + bytes([len(new)]) + new
            continue
        out += data[pos:end]
    return bytes(out)


# ----------------------------------------------------------------------------- safe_pickle
SAMPLE = OrderedDict(
    demo_type="body",
    arr=np.arange(12, dtype=np.float32).reshape(3, 4),
    ints=np.array([1, 2, 3, 4], dtype=np.int32),
    half=np.ones((2, 3), dtype=np.float16),
    scalar=np.float64(0.25),
    iscalar=np.int64(7),
    flag=True,
    nothing=None,
    seq=[None, {"left_hand": None, "right_hand": np.zeros(4)}],
    tup=(1, 2.5, "s"),
    raw=b"\x00\x01",
    sets={1, 2},
)


def assert_sample_equal(got):
    assert isinstance(got, OrderedDict) and list(got) == list(SAMPLE)
    for key in ("arr", "ints", "half"):
        assert got[key].dtype == SAMPLE[key].dtype
        np.testing.assert_array_equal(got[key], SAMPLE[key])
    assert got["scalar"] == 0.25 and isinstance(got["scalar"], np.float64)
    assert got["iscalar"] == 7
    assert got["flag"] is True and got["nothing"] is None
    assert got["seq"][0] is None
    np.testing.assert_array_equal(got["seq"][1]["right_hand"], np.zeros(4))
    assert got["tup"] == (1, 2.5, "s") and got["raw"] == b"\x00\x01" and got["sets"] == {1, 2}


@pytest.mark.parametrize("protocol", [0, 1, 2, 3, 4, 5])
def test_safe_pickle_round_trip_numpy2(protocol):
    data = pickle.dumps(SAMPLE, protocol=protocol)
    assert_sample_equal(loads_pickle(data))


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_safe_pickle_reads_numpy1_module_paths(protocol):
    data = to_numpy1_paths(pickle.dumps(SAMPLE, protocol=protocol))
    assert b"numpy.core." in data and b"numpy._core" not in data
    assert_sample_equal(loads_pickle(data))


def test_load_pickle_file(tmp_path):
    assert_sample_equal(load_pickle(dump(tmp_path / "a.pkl", SAMPLE)))


@pytest.mark.parametrize("protocol", [0, 2, 3, 4, 5])
def test_malicious_os_system_is_refused_and_not_run(tmp_path, protocol):
    marker = tmp_path / "MARKER"
    path = dump(tmp_path / "evil.pkl", Touch(marker), protocol)
    with pytest.raises(InputError) as err:
        load_pickle(path)
    assert not marker.exists()
    msg = str(err.value)
    assert str(path) in msg
    assert f"tries to load {os.system.__module__}.system" in msg
    assert "refusing to run code from a pickle" in msg


def test_malicious_object_nested_in_a_real_looking_frame(tmp_path):
    marker = tmp_path / "MARKER"
    person = good_person_dict()
    person["pred_camera"] = Touch(marker)
    path = dump(tmp_path / "00000_prediction_result.pkl", body_frame_dict([person]))
    with pytest.raises(InputError, match="refusing to run code"):
        load_pickle(path)
    assert not marker.exists()


@pytest.mark.parametrize(
    "module,name,shown",
    [
        ("os", "system", "os.system"),
        ("posix", "system", "posix.system"),
        ("builtins", "eval", "builtins.eval"),
        ("builtins", "exec", "builtins.exec"),
        ("builtins", "getattr", "builtins.getattr"),
        ("builtins", "__import__", "builtins.__import__"),
        ("builtins", "open", "builtins.open"),
        ("__builtin__", "eval", "builtins.eval"),  # a Python 2 name, mapped then refused
        ("subprocess", "Popen", "subprocess.Popen"),
        ("functools", "partial", "functools.partial"),
        ("torch", "load", "torch.load"),
        ("torch.serialization", "load", "torch.serialization.load"),
        ("numpy", "load", "numpy.load"),
        ("numpy.testing._private.utils", "runstring", "numpy.testing._private.utils.runstring"),
        ("copyreg", "_reconstructor", "copyreg._reconstructor"),
        ("collections", "defaultdict", "collections.defaultdict"),
    ],
)
def test_refused_names(tmp_path, module, name, shown):
    path = tmp_path / "x_prediction_result.pkl"
    path.write_bytes(global_call_pickle(module, name))
    with pytest.raises(InputError) as err:
        load_pickle(path)
    assert str(err.value) == (
        f"{path}: tries to load {shown}, which a FrankMocap output never contains; refusing to run code from a pickle."
    )


def test_codecs_encode_only_for_latin1(tmp_path):
    path = tmp_path / "x.pkl"
    path.write_bytes(b"c_codecs\nencode\n(S'x'\nS'rot13'\ntR.")
    with pytest.raises(InputError, match=r"x\.pkl: tries to load _codecs\.encode with encoding 'rot13'"):
        load_pickle(path)


def test_persistent_ids_are_refused(tmp_path):
    path = tmp_path / "x.pkl"
    path.write_bytes(b"Pfoo\n.")
    with pytest.raises(InputError, match="tries to load a persistent object id"):
        load_pickle(path)


@pytest.mark.parametrize(
    "content",
    [
        pickle.dumps(SAMPLE, protocol=4)[:-40],
        pickle.dumps(SAMPLE, protocol=3)[:25],
        b"",
        b"not a pickle at all\n",
        bytes(range(256)),
        b"\x80\x04\x95",
    ],
    ids=["cut-end", "cut-early", "empty", "text", "binary", "header-only"],
)
def test_truncated_or_not_a_pickle(tmp_path, content):
    path = tmp_path / "00003_prediction_result.pkl"
    path.write_bytes(content)
    with pytest.raises(InputError) as err:
        load_pickle(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ")
    assert "is truncated or not a pickle (" in msg


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        load_pickle(tmp_path / "nope.pkl")
    with pytest.raises(InputError, match="is a folder"):
        load_pickle(tmp_path)


def test_torch_tensors_become_inert_stand_ins(tmp_path):
    torch = pytest.importorskip("torch")
    data = OrderedDict(a=np.ones(3), img_cropped_norm=torch.zeros(1, 3, 4, 4), param=torch.nn.Parameter(torch.ones(2)))
    path = dump(tmp_path / "t.pkl", data)
    got = load_pickle(path)
    np.testing.assert_array_equal(got["a"], np.ones(3))
    assert isinstance(got["img_cropped_norm"], UnloadedTorchTensor)
    # and the loader never imports torch to do it
    code = (
        "import sys; from vidforecast.inputs.safe_pickle import load_pickle, UnloadedTorchTensor; "
        f"d = load_pickle({str(path)!r}); "
        "assert isinstance(d['img_cropped_norm'], UnloadedTorchTensor); "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, timeout=120)


# ----------------------------------------------------------------------------- writer
def test_writer_layout_and_dtypes_body(tmp_path):
    person, params = make_person()
    path = write_frame(tmp_path, 7, [person, None], "/data/frames/00007.jpg", protocol=4)
    assert path.name == "00007_prediction_result.pkl"
    with open(path, "rb") as f:  # our own file: plain pickle is fine here
        raw = pickle.load(f)
    assert type(raw) is OrderedDict
    assert list(raw) == [
        "demo_type",
        "smpl_type",
        "image_path",
        "body_bbox_list",
        "hand_bbox_list",
        "save_mesh",
        "pred_output_list",
    ]
    assert raw["demo_type"] == "body" and raw["smpl_type"] == "smpl" and raw["save_mesh"] is False
    assert raw["image_path"] == "/data/frames/00007.jpg"
    assert raw["hand_bbox_list"] == [None, None]
    assert [b.dtype for b in raw["body_bbox_list"]] == [np.int32, np.int32]
    np.testing.assert_array_equal(raw["body_bbox_list"][0], [100, 50, 80, 200])
    p = raw["pred_output_list"][0]
    assert raw["pred_output_list"][1] is None
    expect = {
        "img_cropped": ((224, 224, 3), np.uint8),
        "pred_joints_img": ((49, 3), np.float32),
        "pred_body_pose": ((1, 72), np.float32),
        "pred_rotmat": ((1, 24, 3, 3), np.float32),
        "pred_betas": ((1, 10), np.float32),
        "pred_camera": ((3,), np.float32),
        "bbox_top_left": ((2,), np.int64),
        "faces": ((13776, 3), None),
    }
    assert set(p) == set(expect) | {"bbox_scale_ratio"}
    for key, (shape, dtype) in expect.items():
        assert p[key].shape == shape, key
        if dtype is not None:
            assert p[key].dtype == dtype, key
    assert p["faces"].dtype.kind in "iu"
    assert type(p["bbox_scale_ratio"]) is float
    # rotation matrices are the same pose as the axis-angle
    np.testing.assert_allclose(
        p["pred_rotmat"][0], aa_to_matrix(params["pose_aa"].reshape(24, 3).astype(float)), atol=1e-5
    )


def test_writer_crop_follows_frankmocap():
    top_left, ratio = crop_of_bbox(np.array([100, 50, 80, 200]))
    # centre (140, 150), side 1.2 * 200 = 240 -> corners (20, 30) and (260, 270)
    np.testing.assert_array_equal(top_left, [20, 30])
    assert top_left.dtype == np.int64
    assert ratio == pytest.approx(224 / 240)


def test_writer_save_mesh_and_frank_layout(tmp_path):
    person, _ = make_person()
    path = write_frame(tmp_path, 0, [person], "/f/00000.jpg", demo_type="frank", save_mesh=True)
    with open(path, "rb") as f:
        raw = pickle.load(f)
    assert raw["smpl_type"] == "smplx" and raw["save_mesh"] is True
    assert raw["hand_bbox_list"] == [{"left_hand": None, "right_hand": None}]
    p = raw["pred_output_list"][0]
    assert "pred_rotmat" not in p and "img_cropped" not in p and "pred_joints_img" not in p
    assert p["pred_body_joints_img"].shape == (49, 3)
    assert p["faces"].shape == (20908, 3)
    assert p["pred_vertices_smpl"].shape == (10475, 3) and p["pred_vertices_smpl"].dtype == np.float16
    assert p["pred_left_hand_pose"].shape == (1, 45) and p["pred_lhand_joints_img"].shape == (21, 3)
    assert p["pred_left_hand_betas"] is None


# ----------------------------------------------------------------------------- loader
def assert_detection_matches(det: Detection, params: dict, person: dict):
    np.testing.assert_array_equal(det.pose_aa, params["pose_aa"])
    assert det.pose_aa.dtype == np.float32 and det.pose_aa.shape == (72,)
    np.testing.assert_array_equal(det.betas, params["betas"])
    np.testing.assert_allclose(det.camera_wp, params["camera_wp"], rtol=1e-6)
    np.testing.assert_array_equal(det.bbox_xywh, params["bbox_xywh"])
    np.testing.assert_array_equal(det.bbox_top_left, person["bbox_top_left"])
    assert det.bbox_scale_ratio == person["bbox_scale_ratio"]
    np.testing.assert_allclose(det.joints_img, params["joints_img"], rtol=1e-6)


@pytest.mark.parametrize("demo_type", ["body", "frank"])
@pytest.mark.parametrize("protocol", [3, 4])
def test_round_trip_with_gaps_and_none(tmp_path, demo_type, protocol):
    written = {}
    for frame in (0, 1, 4, 9):  # frames 2, 3, 5-8 had no detection: no file
        a, pa = make_person(frame, bbox=(10 + frame, 20, 100, 220))
        b, pb = make_person(100 + frame, bbox=(300, 40, 50, 120))
        persons = [a, None, b] if frame == 4 else [a, b]
        write_frame(tmp_path, frame, persons, f"/v/frames/{frame:05d}.jpg", demo_type=demo_type, protocol=protocol)
        written[frame] = [(a, pa), (b, pb)]
    mocap = load_mocap(tmp_path, n_video_frames=10)
    assert isinstance(mocap, MocapFrames)
    assert mocap.demo_type == demo_type and mocap.skipped == [] and mocap.n_frames_hint == 10
    assert list(mocap.frames) == [0, 1, 4, 9]
    for frame, expected in written.items():
        dets = mocap.frames[frame]
        assert len(dets) == 2  # the None entry of frame 4 is skipped
        for det, (person, params) in zip(dets, expected):
            assert_detection_matches(det, params, person)


def test_round_trip_save_mesh_and_compact(tmp_path):
    person, params = make_person()
    write_frame(tmp_path, 0, [person], "/f/0.jpg", save_mesh=True)
    write_frame(tmp_path, 1, [person], "/f/1.jpg", placeholders=False)
    mocap = load_mocap(tmp_path)
    assert mocap.n_frames_hint is None
    for frame in (0, 1):
        assert_detection_matches(mocap.frames[frame][0], params, person)


def test_webcam_names_and_all_none_frame(tmp_path):
    person, _ = make_person()
    write_frame(tmp_path, "scene_00003", [person], "/w/scene_00003.jpg")
    write_frame(tmp_path, "scene_00012", [None], "/w/scene_00012.jpg")
    mocap = load_mocap(tmp_path)
    assert list(mocap.frames) == [3, 12]
    assert mocap.frames[12] == []


def test_image_folder_names_map_by_natural_sorted_order(tmp_path):
    names = ["img10", "img2", "img1", "IMG_x", "img1²"]  # '²' is a digit to str.isdigit, not a number to int()
    for k, name in enumerate(names):
        person, _ = make_person(k, bbox=(k, 0, 10, 10))
        write_frame(tmp_path, name, [person], f"/imgs/{name}.jpg")
    mocap = load_mocap(tmp_path)
    # natural order: IMG_x, img1, img1², img2, img10 (upper case sorts first)
    order = [int(mocap.frames[i][0].bbox_xywh[0]) for i in range(5)]
    assert order == [3, 2, 4, 1, 0]


def test_flat_pose_shape_and_missing_joints(tmp_path):
    person = good_person_dict()
    person["pred_body_pose"] = np.arange(72, dtype=np.float32) / 100
    person["pred_betas"] = np.zeros(10, np.float32)
    del person["pred_joints_img"]
    dump(tmp_path / "00002_prediction_result.pkl", body_frame_dict([person]), protocol=3)
    det = load_mocap(tmp_path).frames[2][0]
    np.testing.assert_allclose(det.pose_aa, np.arange(72) / 100, rtol=1e-6)
    assert det.joints_img is None


def test_frank_optimisation_layout_uses_pred_joints_img(tmp_path):
    # integration/eft.py writes the frank demo's joints under 'pred_joints_img'
    person = {k: v for k, v in good_person_dict().items() if k != "pred_rotmat"}
    person["pred_joints_img"] = np.full((49, 3), 5.0, np.float32)
    person["pred_left_hand_pose"] = np.zeros((1, 45), np.float32)
    person["left_hand_camera"] = None
    dump(tmp_path / "00000_prediction_result.pkl", body_frame_dict([person], demo_type="frank"))
    mocap = load_mocap(tmp_path)
    assert mocap.demo_type == "frank"
    np.testing.assert_array_equal(mocap.frames[0][0].joints_img, np.full((49, 3), 5.0))


def test_body_output_with_torch_tensor_and_eft_extras(tmp_path):
    # some FrankMocap versions keep 'img_cropped_norm' (a torch tensor), 'bbox_scale' and
    # 'bbox_center' in each body-demo person dict, and save_pred_to_pkl saves them all
    torch = pytest.importorskip("torch")
    person = good_person_dict()
    person["img_cropped_norm"] = torch.zeros(1, 3, 8, 8)
    person["bbox_scale"] = np.float64(1.2)
    person["bbox_center"] = np.array([40.0, 50.0])
    dump(tmp_path / "00000_prediction_result.pkl", body_frame_dict([person]))
    mocap = load_mocap(tmp_path)
    assert mocap.skipped == [] and len(mocap.frames[0]) == 1


def _set(key, value):
    def change(data):
        data["pred_output_list"][0][key] = value

    return change


def _delete(key):
    def change(data):
        del data["pred_output_list"][0][key]

    return change


def _top(key, value):
    def change(data):
        data[key] = value

    return change


BAD_FRAMES = {
    "pose-shape": (_set("pred_body_pose", np.zeros((1, 69), np.float32)), "pred_body_pose'] of shape (1, 69)"),
    "pose-nan": (_set("pred_body_pose", np.full((1, 72), np.nan, np.float32)), "NaN or infinite values"),
    "pose-text": (_set("pred_body_pose", np.array(["a"] * 72)), "array in pred_output_list[0]['pred_body_pose']"),
    "betas-shape": (_set("pred_betas", np.zeros((1, 16), np.float32)), "pred_betas'] of shape (1, 16)"),
    "camera-inf": (_set("pred_camera", np.array([np.inf, 0, 0], np.float32)), "NaN or infinite values"),
    "camera-shape": (_set("pred_camera", np.zeros(4, np.float32)), "pred_camera'] of shape (4,)"),
    "joints-shape": (_set("pred_joints_img", np.zeros((45, 3), np.float32)), "pred_joints_img'] of shape (45, 3)"),
    "joints-inf": (_set("pred_joints_img", np.full((49, 3), -np.inf, np.float32)), "NaN or infinite values"),
    "top-left-shape": (_set("bbox_top_left", np.zeros(3)), "bbox_top_left'] of shape (3,)"),
    "ratio-nan": (_set("bbox_scale_ratio", float("nan")), "NaN or infinite"),
    "ratio-zero": (_set("bbox_scale_ratio", 0.0), "non-positive"),
    "ratio-text": (_set("bbox_scale_ratio", "big"), "a str in pred_output_list[0]['bbox_scale_ratio']"),
    "missing-betas": (_delete("pred_betas"), "has no 'pred_betas'"),
    "bbox-shape": (_top("body_bbox_list", [np.zeros(5, np.int32)]), "body_bbox_list[0] of shape (5,)"),
    "bbox-count": (_top("body_bbox_list", []), "0 body bboxes but 1 entries"),
    "bbox-missing": (_top("body_bbox_list", None), "no 'body_bbox_list'"),
    "outputs-not-list": (_top("pred_output_list", {"a": 1}), "'pred_output_list' where a list belongs"),
    "person-not-dict": (_top("pred_output_list", [[1, 2]]), "a list in pred_output_list[0]"),
    "demo-type": (_top("demo_type", "face"), "demo_type 'face'"),
}


@pytest.mark.parametrize("case", sorted(BAD_FRAMES))
def test_bad_frame_contents_name_the_file(tmp_path, case):
    change, expected = BAD_FRAMES[case]
    data = body_frame_dict([good_person_dict()])
    change(data)
    path = dump(tmp_path / "00001_prediction_result.pkl", data)
    with pytest.raises(InputError) as err:
        read_frame_file(path)
    assert str(err.value).startswith(f"{path}: ")
    assert expected in str(err.value)
    # alone in its folder, it makes the folder unusable, and the message names both
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path)
    assert str(err.value).startswith(f"{tmp_path}: has no readable FrankMocap prediction file")
    assert path.name in str(err.value)


def test_torch_tensor_where_a_parameter_belongs(tmp_path):
    torch = pytest.importorskip("torch")
    data = body_frame_dict([good_person_dict()])
    data["pred_output_list"][0]["pred_body_pose"] = torch.zeros(1, 72)
    path = dump(tmp_path / "00001_prediction_result.pkl", data)
    with pytest.raises(InputError, match=r"has a torch tensor in pred_output_list\[0\]\['pred_body_pose'\]"):
        read_frame_file(path)


def test_not_a_dict_or_no_output_list(tmp_path):
    a = dump(tmp_path / "00000_prediction_result.pkl", [1, 2, 3])
    b = dump(tmp_path / "00001_prediction_result.pkl", {"demo_type": "body"})
    with pytest.raises(InputError, match=rf"{a}: holds a list, not the dict"):
        read_frame_file(a)
    with pytest.raises(InputError, match=rf"{b}: has no 'pred_output_list'"):
        read_frame_file(b)


def test_one_bad_file_among_good_ones_is_skipped(tmp_path):
    marker = tmp_path / "MARKER"
    person, params = make_person()
    for frame in (0, 1, 2, 3):
        write_frame(tmp_path, frame, [person], f"/f/{frame}.jpg")
    good = (tmp_path / "00001_prediction_result.pkl").read_bytes()
    (tmp_path / "00001_prediction_result.pkl").write_bytes(good[: len(good) // 2])  # truncated
    dump(tmp_path / "00002_prediction_result.pkl", Touch(marker))  # malicious
    bad = body_frame_dict([good_person_dict()])
    bad["pred_output_list"][0]["pred_camera"] = np.array([np.nan, 0, 0])
    dump(tmp_path / "00005_prediction_result.pkl", bad)  # NaN
    mocap = load_mocap(tmp_path, n_video_frames=6)
    assert not marker.exists()
    assert list(mocap.frames) == [0, 3]
    assert_detection_matches(mocap.frames[3][0], params, person)
    skipped = dict(mocap.skipped)
    assert list(skipped) == [
        "00001_prediction_result.pkl",
        "00002_prediction_result.pkl",
        "00005_prediction_result.pkl",
    ]
    assert skipped["00001_prediction_result.pkl"].startswith("is truncated or not a pickle")
    assert "refusing to run code" in skipped["00002_prediction_result.pkl"]
    assert "NaN or infinite" in skipped["00005_prediction_result.pkl"]


def test_nothing_readable(tmp_path):
    for frame in (0, 1):
        (tmp_path / f"{frame:05d}_prediction_result.pkl").write_bytes(b"garbage")
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path)
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path}: has no readable FrankMocap prediction file: all 2 failed")
    assert "00000_prediction_result.pkl is truncated or not a pickle" in msg


def test_empty_folder_and_missing_folder(tmp_path):
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path)
    assert str(err.value) == f"{tmp_path}: holds no FrankMocap *_prediction_result.pkl files."
    (tmp_path / "00000_bbox.json").write_text("{}")
    (tmp_path / "notes.pkl").write_bytes(b"")
    with pytest.raises(InputError, match="holds no FrankMocap"):
        load_mocap(tmp_path)
    with pytest.raises(InputError, match="does not exist"):
        load_mocap(tmp_path / "nope")
    with pytest.raises(InputError, match="is not a folder"):
        load_mocap(tmp_path / "notes.pkl")


@pytest.mark.parametrize("frame", [10, 11, 250])
def test_frame_beyond_the_video(tmp_path, frame):
    person, _ = make_person()
    write_frame(tmp_path, 3, [person], "/f/3.jpg")
    path = write_frame(tmp_path, frame, [person], f"/f/{frame}.jpg")
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path, n_video_frames=10)
    msg = str(err.value)
    assert msg.startswith(f"{path}: is for frame {frame}, but the video has only 10 frames")
    assert load_mocap(tmp_path, n_video_frames=frame + 1).frames.keys() == {3, frame}


def test_image_folder_with_more_files_than_frames(tmp_path):
    person, _ = make_person()
    for name in ("a", "b", "c"):
        write_frame(tmp_path, name, [person], f"/i/{name}.jpg")
    with pytest.raises(
        InputError,
        match=r"c_prediction_result\.pkl: is for file number 3 in sorted order, "
        r"but the video has only 2 frames",
    ):
        load_mocap(tmp_path, n_video_frames=2)


def hand_frame() -> OrderedDict:
    data = OrderedDict()
    data["demo_type"] = "hand"
    data["smpl_type"] = "smplx"
    data["image_path"] = "/h/00000.jpg"
    data["body_bbox_list"] = [None]
    data["hand_bbox_list"] = [{"left_hand": np.array([1, 2, 3, 4]), "right_hand": None}]
    data["save_mesh"] = False
    data["pred_output_list"] = [{"left_hand": {"pred_hand_pose": np.zeros((1, 48), np.float32)}, "right_hand": None}]
    return data


def test_hand_demo_outputs_are_refused(tmp_path):
    path = dump(tmp_path / "00000_prediction_result.pkl", hand_frame())
    dump(tmp_path / "00001_prediction_result.pkl", hand_frame())
    with pytest.raises(InputError, match=rf"{path}: is a FrankMocap hand-demo output .*needs body outputs"):
        read_frame_file(path)
    with pytest.raises(InputError) as err:
        load_mocap(tmp_path)
    assert str(err.value).startswith(f"{tmp_path}: holds FrankMocap hand-demo outputs only")
    assert "needs body outputs" in str(err.value)
    # one hand file among body files is just skipped
    person, _ = make_person()
    write_frame(tmp_path, 2, [person], "/f/2.jpg")
    mocap = load_mocap(tmp_path)
    assert list(mocap.frames) == [2] and len(mocap.skipped) == 2
    assert all("hand-demo output" in reason for _, reason in mocap.skipped)


def test_mixed_body_and_frank_outputs(tmp_path):
    person, _ = make_person()
    write_frame(tmp_path, 0, [person], "/f/0.jpg", demo_type="body")
    write_frame(tmp_path, 1, [person], "/f/1.jpg", demo_type="frank")
    with pytest.raises(InputError, match=rf"{tmp_path}: mixes FrankMocap body-demo and frank-demo outputs"):
        load_mocap(tmp_path)


def test_two_files_for_one_frame(tmp_path):
    person, _ = make_person()
    write_frame(tmp_path, 4, [person], "/f/4.jpg")
    write_frame(tmp_path, "scene_00004", [person], "/f/s4.jpg")
    with pytest.raises(InputError, match="is a second file for frame 4"):
        load_mocap(tmp_path)


# ----------------------------------------------------------------------------- find_mocap_dir
@pytest.mark.parametrize("which", [0, 1, 2, 3])
def test_find_mocap_dir_each_place(tmp_path, which):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"")
    place = mocap_dir_candidates(video)[which]
    assert place in (
        tmp_path / "clip" / "mocap",
        tmp_path / "mocap_output" / "mocap",
        tmp_path / "clip_mocap",
        tmp_path / "mocap",
    )
    person, _ = make_person()
    write_frame(place, 0, [person], "/f/0.jpg", placeholders=False)
    assert find_mocap_dir(video) == place


def test_find_mocap_dir_order_and_failure(tmp_path):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"")
    (tmp_path / "clip" / "mocap").mkdir(parents=True)  # exists but empty: not chosen
    person, _ = make_person()
    write_frame(tmp_path / "mocap", 0, [person], "/f/0.jpg", placeholders=False)
    write_frame(tmp_path / "clip_mocap", 0, [person], "/f/0.jpg", placeholders=False)
    assert find_mocap_dir(video) == tmp_path / "clip_mocap"

    empty = tmp_path / "e"
    empty.mkdir()
    other = empty / "other.mp4"
    with pytest.raises(InputError) as err:
        find_mocap_dir(other)
    places = mocap_dir_candidates(other)
    assert str(err.value) == (
        f"{other}: has no FrankMocap outputs; looked in {', '.join(map(str, places))} (pass --mocap DIR)."
    )
