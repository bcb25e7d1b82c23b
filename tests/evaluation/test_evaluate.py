"""`vidforecast evaluate`: its typed --protocol, its one-sentence errors, the 2CH-TR as a Human3.6M protocol
forecaster, and the SMPL evaluation's grad mode."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.protocols import TINY_99, smooth_expmaps, write_expmap_file
from typer.testing import CliRunner

from vidforecast.cli.app import EvalProtocol, app
from vidforecast.evaluation.evaluate import evaluate
from vidforecast.evaluation.protocols import PROTOCOLS, evaluate_protocol, model_forecaster, zero_velocity_forecaster
from vidforecast.forecast.model import CONFIGS, ModelConfig, TwoChannelTransformer
from vidforecast.forecast.weights import save_model


def _evaluate(*args: str):
    return CliRunner().invoke(app, ["evaluate", *args])


def _assert_one_sentence(result, path: Path, problem: str) -> None:
    """exit 1 and a single line ``error: PATH: problem....``, not a traceback."""
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith(f"error: {path}: ") and problem in lines[0] and lines[0].endswith("."), lines[0]


# ------------------------------------------------------------------ --protocol


def test_protocol_choices_are_smpl_and_the_registry():
    assert [p.value for p in EvalProtocol] == ["smpl", *PROTOCOLS]


def test_an_unknown_protocol_is_a_usage_error():
    r = _evaluate("--protocol", "foo")
    assert r.exit_code == 2
    assert "Invalid value" in r.output and "'foo'" in r.output and "h36m-euler" in r.output


# ------------------------------------------------------------------ one-sentence errors


def test_a_missing_subject_folder_is_one_sentence(tmp_path: Path):
    missing = tmp_path / "nonexistent"
    _assert_one_sentence(_evaluate("--protocol", "h36m-euler", "--data", str(missing)), missing, "is not a folder")


def test_a_folder_without_action_files_is_one_sentence(tmp_path: Path):
    (tmp_path / "notes.txt").write_text("not motion\n")
    r = _evaluate("--protocol", "h36m-3d", "--data", str(tmp_path))
    _assert_one_sentence(r, tmp_path, "holds no Human3.6M exp-map pair")


def test_a_folder_of_too_short_actions_is_one_sentence(tmp_path: Path):
    for sub in (1, 2):
        write_expmap_file(tmp_path / f"walking_{sub}.txt", smooth_expmaps(300, seed=sub))
    r = _evaluate("--protocol", "h36m-euler", "--data", str(tmp_path))
    _assert_one_sentence(r, tmp_path, "has no action long enough")


def test_missing_or_wrong_weights_are_one_sentence(tiny_subject: Path, tmp_path: Path):
    missing = tmp_path / "missing.safetensors"
    r = _evaluate("--protocol", "h36m-euler", "--data", str(tiny_subject), "--weights", str(missing))
    _assert_one_sentence(r, missing, "is missing")
    smpl_model = tmp_path / "smpl.safetensors"  # P = 75: not a model of the 99 exp-map values
    save_model(TwoChannelTransformer(ModelConfig(d_model=16, n_heads=2, n_layers=1, d_ff=16)), smpl_model)
    r = _evaluate("--protocol", "h36m-euler", "--data", str(tiny_subject), "--weights", str(smpl_model))
    _assert_one_sentence(r, smpl_model, "P=75")


def test_evaluate_command_on_a_tiny_subject_writes_valid_json(tiny_subject: Path, tmp_path: Path):
    weights = tmp_path / "h36m.safetensors"
    save_model(TwoChannelTransformer(TINY_99), weights)
    out = tmp_path / "euler.json"
    r = _evaluate(
        "--protocol",
        "h36m-euler",
        "--data",
        str(tiny_subject),
        "--weights",
        str(weights),
        "--json",
        str(out),
        "--no-peer",
    )
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert {"protocol", "subject", "horizons_ms", "actions", "mean", "missing"} <= set(doc)
    assert set(doc["mean"]) == {"2CH-TR", "zero-velocity", "least-squares-line"}
    # an untrained model is zero-velocity: the two rows agree
    assert np.allclose(doc["mean"]["2CH-TR"], doc["mean"]["zero-velocity"], atol=1e-4)
    assert not np.allclose(doc["mean"]["least-squares-line"], doc["mean"]["zero-velocity"], atol=1e-4)
    assert "least-squares-line" in r.output
    r = _evaluate("--protocol", "h36m-euler")
    assert r.exit_code == 1 and "--data" in r.output


# ------------------------------------------------------------------ the 2CH-TR as a protocol forecaster


def test_model_forecaster_untrained_model_is_zero_velocity(tiny_subject: Path):
    torch.manual_seed(0)
    model = TwoChannelTransformer(ModelConfig(n_params=99, d_model=16, n_heads=2, n_layers=1, d_ff=32))
    model.train()
    forecast = model_forecaster(model)
    obs = np.random.default_rng(0).normal(size=(5, 10, 99))
    pred = forecast(obs)
    assert pred.shape == (5, 25, 99) and pred.dtype == np.float64
    # zero-initialised decoders: an untrained 2CH-TR is the zero-velocity forecast (to float32)
    np.testing.assert_allclose(pred, zero_velocity_forecaster(obs), atol=1e-5)
    assert model.training  # mode restored
    result = evaluate_protocol("h36m-euler", tiny_subject, {"2CH-TR": forecast, "zv": zero_velocity_forecaster})
    np.testing.assert_allclose(result["mean"]["2CH-TR"], result["mean"]["zv"], atol=1e-4)
    with pytest.raises(ValueError, match="n_params"):
        model_forecaster(TwoChannelTransformer(ModelConfig(n_params=75, d_model=16, n_heads=2, n_layers=1, d_ff=32)))


# ------------------------------------------------------------------ the SMPL evaluation


def _tiny_cache(cache_dir: Path, n_frames: int = 60) -> Path:
    """A held-out split ``h36m_test.npz`` of one generated clip, in the layout of ``write_cache``."""
    rng = np.random.default_rng(0)
    t = np.arange(n_frames)[:, None] / 25.0
    pose = 0.2 * np.sin(2 * np.pi * rng.uniform(0.3, 1.2, 72) * t + rng.uniform(0, 6, 72))
    trans = np.cumsum(np.full((n_frames, 3), 0.01), axis=0)
    path = cache_dir / "h36m_test.npz"
    np.savez(
        path,
        pose_aa=pose.astype(np.float32),
        translation_m=trans.astype(np.float32),
        clip_start=np.array([0, n_frames], dtype=np.int64),
        clip_name=np.array(["generated"]),
        fps=np.float32(25.0),
    )
    return path


@pytest.mark.parametrize("grad_enabled", [True, False])
def test_evaluate_leaves_grad_mode_as_it_found_it(tmp_path: Path, grad_enabled: bool):
    _tiny_cache(tmp_path)
    model = TwoChannelTransformer(CONFIGS["tiny"])
    with torch.set_grad_enabled(grad_enabled):
        result = evaluate(model, tmp_path, splits=("h36m",))
        assert torch.is_grad_enabled() is grad_enabled
    assert {"h36m_test", "h36m_test@occluded40", "h36m_test@occluded80"} <= set(result["splits"])
    assert result["splits"]["h36m_test"]["windows"] > 0
