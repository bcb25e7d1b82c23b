"""Exp-maps without their 2 pi jumps (issue 14, part 1): ``torch_rotations.continuous_expmap``, the 2CH-TR
that reads them (``ModelConfig.expmap_columns``) and ``train --continuous-expmap``."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.training import h36m_folder
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core.rotations import matrix_to_aa
from vidforecast.core.torch_rotations import aa_to_matrix, continuous_expmap
from vidforecast.forecast.model import CONFIGS, ModelConfig, TwoChannelTransformer, pad_observation
from vidforecast.forecast.weights import load_model, read_card, save_model

TINY_CONT = ModelConfig(n_params=9, d_model=16, n_heads=2, n_layers=1, d_ff=16, expmap_columns=(3, 9))


def _sweep(n: int = 35) -> torch.Tensor:
    """A rotation turning steadily from 0.5 to 6 rad about one axis: smooth, but its canonical
    exp-maps (angle at most pi) jump where it passes pi."""
    angle = torch.linspace(0.5, 6.0, n, dtype=torch.float64)
    axis = torch.tensor([0.3, 0.5, 0.81], dtype=torch.float64)
    return angle[:, None] * (axis / axis.norm())


def _same_rotations(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((aa_to_matrix(a.reshape(-1, 3)) - aa_to_matrix(b.reshape(-1, 3))).abs().max())


def test_the_same_rotations_come_out_without_jumps():
    smooth = _sweep()
    canonical = torch.from_numpy(matrix_to_aa(aa_to_matrix(smooth).numpy()))
    assert float((canonical[1:] - canonical[:-1]).norm(dim=-1).max()) > 5  # the raw jump at pi
    x = torch.zeros(2, 35, 9, dtype=torch.float64)
    x[0, :, 3:6], x[1, :, 3:6] = smooth, canonical
    x[:, :, :3] = torch.randn(2, 35, 3, dtype=torch.float64)  # not exp-maps: left alone
    x[:, :, 6:9] = 12.0 * torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)  # norm 12: 12 - 4 pi
    y = continuous_expmap(x, 3, 9)
    assert torch.equal(y[..., :3], x[..., :3])
    assert _same_rotations(y[..., 3:], x[..., 3:]) < 1e-6  # batch_rodrigues adds 1e-8 to each angle
    step = (y[:, 1:, 3:6] - y[:, :-1, 3:6]).norm(dim=-1)
    assert float(step.max()) < 0.2  # the sweep's own step is 5.5 / 34 = 0.16 rad
    assert torch.allclose(y[0, :, 3:], y[1, :, 3:], atol=1e-9)  # either writing gives one sequence
    first = y[:, 0, 3:9].reshape(2, 2, 3).norm(dim=-1)
    assert float(first.max()) <= math.pi + 1e-9
    assert torch.allclose(y[0, :, 6:9].norm(dim=-1), torch.full((35,), 4 * math.pi - 12.0, dtype=torch.float64))


def test_identity_rotations_stay_zero():
    x = torch.zeros(1, 5, 6)
    assert torch.equal(continuous_expmap(x, 0, 6), x)


def test_the_configuration_is_checked_and_survives_a_weights_file(tmp_path: Path):
    with pytest.raises(ValueError, match="expmap_columns"):
        ModelConfig(n_params=9, d_model=16, n_heads=2, n_layers=1, d_ff=16, expmap_columns=(3, 8))
    with pytest.raises(ValueError, match="expmap_columns"):
        ModelConfig(n_params=9, d_model=16, n_heads=2, n_layers=1, d_ff=16, expmap_columns=(3, 12))
    model = TwoChannelTransformer(TINY_CONT)
    save_model(model, tmp_path / "w.safetensors")
    back = load_model(tmp_path / "w.safetensors")
    assert back.config == TINY_CONT and back.config.expmap_columns == (3, 9)
    assert CONFIGS["small"].expmap_columns is None  # the shipped configurations read the values as they come


def test_an_untrained_continuous_model_holds_the_last_rotation_still():
    """The output writes the input's rotations continuously: the forecast is zero-velocity's rotation."""
    model = TwoChannelTransformer(TINY_CONT).eval()
    observed = torch.zeros(3, 10, 9)
    observed[..., 3:6] = _sweep(10).float()
    observed[..., 6:9] = 7.0 * torch.tensor([1.0, 0.0, 0.0])
    with torch.no_grad():
        out = model(pad_observation(observed, 25))
    last = observed[:, -1:, 3:].expand(-1, 25, -1)
    assert _same_rotations(out[:, 10:, 3:].double(), last.double()) < 1e-5
    assert float(out[:, 10:, 6:9].norm(dim=-1).max()) <= math.pi + 1e-5  # 7 rad, rewritten as 7 - 2 pi


def test_train_continuous_expmap_records_it(one_thread, tmp_path: Path, monkeypatch):
    monkeypatch.setattr("vidforecast.training.train.os.cpu_count", lambda: 1)
    out = tmp_path / "h.safetensors"
    args = ["train", "--config", "tiny", "--task", "h36m-expmap", "--h36m", str(h36m_folder(tmp_path / "h36m"))]
    args += ["--steps", "2", "--batch", "4", "--quiet", "--out", str(out), "--checkpoint", str(tmp_path / "c.pt")]
    r = CliRunner().invoke(app, [*args, "--continuous-expmap"])
    assert r.exit_code == 0, r.output
    card = read_card(out)
    assert card["training"]["recipe"]["continuous_expmap"] is True and card["config"]["expmap_columns"] == [3, 99]
    assert load_model(out).config.expmap_columns == (3, 99)
    r = CliRunner().invoke(app, ["train", "--config", "simlpe", "--continuous-expmap", "--steps", "1"])
    assert r.exit_code == 1 and "is a 2CH-TR option" in r.output and "Traceback" not in r.output


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None, reason="onnxruntime is not installed")
def test_a_continuous_model_exports_to_onnx_and_agrees(tmp_path: Path):
    from vidforecast.forecast.onnx_model import OnnxForecaster, export_onnx

    torch.manual_seed(0)
    model = TwoChannelTransformer(TINY_CONT).eval()
    for channel in (model.temporal_channel, model.spatial_channel):
        torch.nn.init.normal_(channel.decoder.weight, std=0.05)
    x = pad_observation(torch.randn(4, 10, 9) * 3, 25)
    ort = OnnxForecaster(export_onnx(model, tmp_path / "c.onnx", {}), threads=1)
    with torch.inference_mode():
        np.testing.assert_allclose(ort(x).numpy(), model(x).numpy(), atol=1e-4)
