"""The siMLPe peer (issue 14, part 2): the model on its own, and as a forecaster every command takes: its
weights file, `train --config simlpe`, `evaluate` beside the 2CH-TR, `run --model`, ONNX."""

from __future__ import annotations

import importlib.util
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.protocols import TINY_99
from helpers.training import h36m_folder, tiny_train_args
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.evaluation.evaluate import evaluate_split, named_models
from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer, architecture_of, build_model, pad_observation
from vidforecast.forecast.predict import predict
from vidforecast.forecast.simlpe import SiMLPe, SiMLPeConfig, dct_matrix
from vidforecast.forecast.weights import load_model, read_card, save_model

SMALL = SiMLPeConfig(n_blocks=3)


def _trained_looking(config: SiMLPeConfig, seed: int = 0) -> SiMLPe:
    """A model whose last layer is no longer zero, so that it forecasts something other than holding still."""
    torch.manual_seed(seed)
    model = SiMLPe(config).eval()
    torch.nn.init.normal_(model.spatial_out.weight, std=0.05)
    return model


def test_the_dct_is_orthonormal_and_inverted_by_its_transpose():
    m = dct_matrix(35).double()
    np.testing.assert_allclose((m @ m.T).numpy(), np.eye(35), atol=1e-6)
    x = torch.randn(35, 4, dtype=torch.float64)
    # the first coefficient of a constant sequence holds all of it: what the residual relies on
    const = torch.ones(35, 1, dtype=torch.float64)
    assert torch.allclose((m @ const)[1:], torch.zeros(34, 1, dtype=torch.float64), atol=1e-6)
    np.testing.assert_allclose((m.T @ (m @ x)).numpy(), x.numpy(), atol=1e-6)


def test_an_untrained_simlpe_is_the_zero_velocity_forecast():
    model = SiMLPe(SMALL).eval()
    observed = torch.randn(5, 10, 75)
    out = model(pad_observation(observed, 25))
    assert torch.equal(out[:, 10:], observed[:, -1:].expand(-1, 25, -1))
    assert torch.equal(out[:, :10], observed)


def test_each_window_is_forecast_on_its_own_and_a_wrong_shape_is_refused():
    model = _trained_looking(SMALL)
    x = pad_observation(torch.randn(4, 10, 75), 25)
    together = model(x)
    alone = torch.cat([model(x[i : i + 1]) for i in range(4)])
    torch.testing.assert_close(together, alone, atol=1e-5, rtol=1e-5)
    assert (together[:, 10:] - x[:, 10:]).abs().max() > 1e-3  # it does change the forecast
    with pytest.raises(ValueError, match=r"expected \(B, 35, 75\)"):
        model(torch.randn(2, 34, 75))


def test_the_shipped_configuration_has_the_papers_depth_and_is_registered():
    assert CONFIGS["simlpe"] == SiMLPeConfig() and SiMLPeConfig().n_blocks == 48
    assert architecture_of(CONFIGS["simlpe"]) == "simlpe" and architecture_of(CONFIGS["small"]) == "2chtr"
    assert isinstance(build_model(CONFIGS["simlpe"]), SiMLPe)
    with pytest.raises(ValueError, match="n_blocks must be a positive whole number"):
        SiMLPeConfig(n_blocks=0)


def test_weights_round_trip_and_name_their_architecture(tmp_path: Path):
    model = _trained_looking(replace(SMALL, n_params=99))
    path = tmp_path / "peer.safetensors"
    save_model(model, path)
    back = load_model(path)
    assert isinstance(back, SiMLPe) and back.config == model.config
    x = pad_observation(torch.randn(3, 10, 99), 25)
    torch.testing.assert_close(back(x), model(x))
    # the same tensors under another architecture's name are refused in one sentence, not loaded
    from safetensors.torch import load_file, save_file

    tensors = load_file(str(path))
    meta = {"format": "vidforecast-2chtr-v1", "architecture": "lstm", "config": json.dumps({"n_params": 99})}
    save_file(tensors, str(tmp_path / "odd.safetensors"), metadata=meta)
    with pytest.raises(InputError, match="unknown architecture 'lstm'"):
        load_model(tmp_path / "odd.safetensors")


def test_old_weights_without_an_architecture_entry_are_2chtr(tmp_path: Path):
    from safetensors.torch import save_file

    model = TwoChannelTransformer(CONFIGS["tiny"])
    meta = {"format": "vidforecast-2chtr-v1", "config": json.dumps(vars(model.config))}
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(tmp_path / "old.safetensors"), meta)
    assert isinstance(load_model(tmp_path / "old.safetensors"), TwoChannelTransformer)


def test_the_occlusion_recovery_works_through_the_peer():
    model = _trained_looking(SMALL)
    observed = torch.randn(6, 10, 75) * 0.2
    missing = torch.zeros_like(observed, dtype=torch.bool)
    missing[:, 2:6, 3:30] = True
    forecast, _ = predict(model, observed, missing, "model")
    assert forecast.shape == (6, 25, 75) and torch.isfinite(forecast).all()


def test_train_config_simlpe_writes_a_peer_card(one_thread, tmp_path: Path, monkeypatch):
    monkeypatch.setattr("vidforecast.training.train.os.cpu_count", lambda: 1)
    args, out = tiny_train_args(tmp_path, "simlpe")
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    card = read_card(out)
    assert card["model"] == "siMLPe (translation-aware: 72 SMPL axis-angle + 3 pelvis translation)"
    assert card["config_name"] == "simlpe" and card["config"]["n_blocks"] == 48
    assert isinstance(load_model(out), SiMLPe)
    h36m = h36m_folder(tmp_path / "h36m")
    args = ["train", "--config", "simlpe", "--task", "h36m-expmap", "--h36m", str(h36m), "--steps", "2"]
    args += [
        "--batch",
        "4",
        "--quiet",
        "--out",
        str(tmp_path / "h.safetensors"),
        "--checkpoint",
        str(tmp_path / "h.pt"),
    ]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert read_card(tmp_path / "h.safetensors")["model"].startswith("siMLPe (Human3.6M exp-map")


def test_the_smpl_tables_score_the_peer_beside_the_model():
    torch.manual_seed(1)
    windows = torch.randn(12, 35, 75) * 0.1
    tables = evaluate_split(TwoChannelTransformer(CONFIGS["tiny"]), windows, [_trained_looking(SMALL)])
    assert list(tables["clean"]) == ["2CH-TR", "siMLPe", "zero-velocity", "damped-const-velocity", "least-squares-line"]
    # the untrained 2CH-TR is zero-velocity; the peer, with a non-zero last layer, is not
    assert tables["clean"]["2CH-TR"].mpjpe_mm == tables["clean"]["zero-velocity"].mpjpe_mm
    assert tables["clean"]["siMLPe"].mpjpe_mm != tables["clean"]["zero-velocity"].mpjpe_mm
    assert "siMLPe (model recovery)" in tables["occluded80"] and "2CH-TR (linear interpolation)" in tables["occluded40"]


def test_a_peer_of_the_models_own_architecture_gets_its_own_name():
    a, b = TwoChannelTransformer(CONFIGS["tiny"]), TwoChannelTransformer(CONFIGS["tiny"])
    assert list(named_models([a, b])) == ["2CH-TR", "2CH-TR (peer)"]


def test_evaluate_h36m_protocol_with_a_peer(tiny_subject: Path, tmp_path: Path):
    main, peer = tmp_path / "main.safetensors", tmp_path / "peer.safetensors"
    save_model(TwoChannelTransformer(TINY_99), main)
    save_model(_trained_looking(replace(SMALL, n_params=99)), peer)
    out = tmp_path / "euler.json"
    args = ["evaluate", "--protocol", "h36m-euler", "--data", str(tiny_subject), "--weights", str(main)]
    r = CliRunner().invoke(app, [*args, "--peer", str(peer), "--json", str(out)])
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert list(doc["mean"]) == ["2CH-TR", "siMLPe", "zero-velocity", "least-squares-line"]
    assert "siMLPe" in r.output
    r = CliRunner().invoke(app, [*args, "--peer", str(tmp_path / "missing.safetensors")])
    assert r.exit_code == 1 and "missing.safetensors" in r.output and "is missing" in r.output
    smpl_peer = tmp_path / "smpl_peer.safetensors"
    save_model(_trained_looking(SMALL), smpl_peer)
    r = CliRunner().invoke(app, [*args, "--peer", str(smpl_peer)])
    assert r.exit_code == 1 and "P=75" in r.output, r.output


@pytest.mark.slow
def test_run_model_simlpe_uses_the_peer_and_names_it_in_the_json(tmp_path: Path, monkeypatch):
    """`run --model simlpe` forecasts with the peer's weights and the JSON says which model made them."""
    from vidforecast.forecast import weights as weights_module

    peer = tmp_path / "peer.safetensors"
    save_model(_trained_looking(SMALL), peer)
    monkeypatch.setitem(weights_module.RUN_WEIGHTS, "simlpe", peer)
    video = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
    out = tmp_path / "f.json"
    r = CliRunner().invoke(app, ["run", str(video), "--no-video", "--json", str(out), "--model", "simlpe", "--quiet"])
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["model"]["name"] == "siMLPe" and doc["model"]["weights"].endswith("peer.safetensors")
    r = CliRunner().invoke(app, ["run", str(video), "--no-video", "--model", "lstm"])
    assert r.exit_code == 2
    monkeypatch.setitem(weights_module.RUN_WEIGHTS, "simlpe", tmp_path / "simlpe_smpl_trans.safetensors")
    r = CliRunner().invoke(
        app, ["run", str(video), "--no-video", "--json", str(tmp_path / "g.json"), "--model", "simlpe"]
    )
    assert r.exit_code == 1 and "is not there yet" in r.output and "--model 2chtr" in " ".join(r.output.split())
    assert not (tmp_path / "g.json").exists()


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None, reason="onnxruntime is not installed")
def test_the_peer_exports_to_onnx_and_agrees(tmp_path: Path):
    from vidforecast.forecast.onnx_model import OnnxForecaster, export_onnx
    from vidforecast.forecast.predict import world_step

    model = _trained_looking(SMALL)
    path = export_onnx(model, tmp_path / "peer.onnx", {})
    ort = OnnxForecaster(path, threads=1)
    assert isinstance(ort.config, SiMLPeConfig)
    x = torch.randn(7, 10, 75) * 0.3
    with torch.inference_mode():
        np.testing.assert_allclose(ort.world_forecast(x).numpy(), world_step(model, x).numpy(), atol=1e-4)
