"""ONNX export and ONNX Runtime as an inference backend (issue 15, part 2): the export computes what the
torch model computes, on random and on real windows, in ``predict`` and in ``run``; its metadata holds the
model card's essentials; bad input and a missing onnxruntime are one sentence."""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer
from vidforecast.forecast.onnx_model import FORMAT, OnnxForecaster, cache_dir, cached_forecaster, export_onnx
from vidforecast.forecast.predict import predict, world_step
from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model, read_card, sha256_of
from vidforecast.run.options import RunOptions
from vidforecast.run.pipeline import run_clip

HAVE_ORT = importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None
needs_ort = pytest.mark.skipif(
    not HAVE_ORT, reason='onnxruntime or onnx is not installed: pip install "vidforecast[onnx]"'
)
SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"
REPO_WEIGHTS = Path(__file__).resolve().parents[2] / "weights"
TOL = 1e-4  # model outputs, torch vs ONNX Runtime
TOL_M = 1e-3  # run's forecasts, metres


def _one_line(r) -> str:
    return " ".join(r.output.split())


class Recorder:
    """The torch model, keeping every world-frame window ``predict`` gives its whole step."""

    takes_world = True

    def __init__(self, model: TwoChannelTransformer):
        self.model, self.config, self.inputs = model, model.config, []

    def world_forecast(self, observed: torch.Tensor) -> torch.Tensor:
        self.inputs.append(observed.clone())
        return world_step(self.model, observed)


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> tuple[TwoChannelTransformer, OnnxForecaster]:
    if not HAVE_ORT:
        pytest.skip('onnxruntime or onnx is not installed: pip install "vidforecast[onnx]"')
    from vidforecast.forecast.onnx_model import export_weights

    path = tmp_path_factory.mktemp("onnx") / "shipped.onnx"
    model, _ = export_weights(DEFAULT_WEIGHTS, path)
    return model, OnnxForecaster(path, threads=1)


@pytest.fixture(scope="module")
def sample_run(tmp_path_factory, shipped) -> tuple[Recorder, Path]:
    """The sample through ``run`` with the torch model: the windows it forecast from and its JSON."""
    out = tmp_path_factory.mktemp("run") / "torch.json"
    recorder = Recorder(shipped[0])
    run_clip(SAMPLE, RunOptions(json_out=out, quiet=True), model=recorder)
    return recorder, out


def _max_diff(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max())


@needs_ort
@pytest.mark.parametrize("batch", [1, 7, 64])
def test_the_shipped_weights_agree_on_random_windows(shipped, batch):
    model, ort_model = shipped
    x = torch.randn(batch, 10, 75, generator=torch.Generator().manual_seed(batch)) * 0.3
    with torch.no_grad():
        want = world_step(model, x)
    got = ort_model.world_forecast(x)
    assert want.shape == (batch, 35, 75)
    assert got.dtype == torch.float32 and got.shape == want.shape and got.device == x.device
    assert _max_diff(got, want) <= TOL


@needs_ort
def test_the_shipped_weights_agree_on_the_samples_real_windows(shipped, sample_run):
    model, ort_model = shipped
    windows = torch.cat(sample_run[0].inputs)
    assert len(windows) > 300 and windows.shape[1:] == (10, 75)  # both people's windows
    with torch.no_grad():
        assert _max_diff(ort_model.world_forecast(windows), world_step(model, windows)) <= TOL


@needs_ort
def test_a_tiny_random_model_agrees_and_keeps_its_training_mode(tmp_path):
    torch.manual_seed(3)
    model = TwoChannelTransformer(CONFIGS["tiny"])
    for channel in (model.temporal_channel, model.spatial_channel):  # decoders start at zero (X_hat == X)
        torch.nn.init.normal_(channel.decoder.weight, std=0.1)
    model.train()
    path = export_onnx(model, tmp_path / "tiny.onnx", {"note": "random"})
    assert model.training and sorted(p.name for p in tmp_path.iterdir()) == ["tiny.onnx"]  # no temporary left
    ort_model = OnnxForecaster(path, threads=2)
    assert ort_model.config == model.config and ort_model.metadata["note"] == "random"
    assert ort_model.session.get_session_options().intra_op_num_threads == 2
    assert ort_model.takes_world  # an SMPL model: its whole step, the canonical frame inside the graph
    x = torch.randn(5, 10, 75) * 0.5
    with torch.no_grad():
        assert _max_diff(ort_model.world_forecast(x), world_step(model.eval(), x)) <= TOL
    with pytest.raises(ValueError, match=r"expected \(B, 10, 75\) observed input, got \(5, 9, 75\)"):
        ort_model.world_forecast(x[:, 1:])
    with pytest.raises(ValueError, match="holds an SMPL model's whole step: call world_forecast"):
        ort_model(x)


@needs_ort
def test_a_model_of_other_values_is_exported_alone(tmp_path):
    """No canonical frame for H3.6M's 99 exp-map values: the file holds the model, on padded input."""
    from dataclasses import replace

    torch.manual_seed(4)
    model = TwoChannelTransformer(replace(CONFIGS["tiny"], n_params=99)).eval()
    for channel in (model.temporal_channel, model.spatial_channel):
        torch.nn.init.normal_(channel.decoder.weight, std=0.1)
    ort_model = OnnxForecaster(export_onnx(model, tmp_path / "h36m.onnx", {}), threads=1)
    assert not ort_model.takes_world and [i.name for i in ort_model.session.get_inputs()] == ["x"]
    x = torch.randn(3, 35, 99) * 0.5
    with torch.no_grad():
        assert _max_diff(ort_model(x), model(x)) <= TOL
    with pytest.raises(ValueError, match=r"expected \(B, 35, 99\) padded input, got \(3, 34, 99\)"):
        ort_model(x[:, 1:])
    with pytest.raises(ValueError, match="holds the model alone"):
        ort_model.world_forecast(x[:, :10])


@needs_ort
@pytest.mark.parametrize("recovery", ["model", "linear"])
def test_predict_gives_the_same_forecasts_with_either_backend(shipped, sample_run, recovery):
    model, ort_model = shipped
    observed = torch.cat(sample_run[0].inputs)[:200]
    missing = torch.rand(observed.shape, generator=torch.Generator().manual_seed(1)) < 0.3
    f_torch, o_torch = predict(model, observed, missing, recovery)
    f_ort, o_ort = predict(ort_model, observed, missing, recovery)
    assert _max_diff(f_ort, f_torch) <= TOL and _max_diff(o_ort, o_torch) <= TOL


@needs_ort
def test_the_metadata_holds_the_cards_essentials(shipped):
    import onnx

    ort_model = shipped[1]
    card = read_card(DEFAULT_WEIGHTS)
    meta = {p.key: p.value for p in onnx.load(str(ort_model.path)).metadata_props}  # read without ONNX Runtime
    assert meta == ort_model.metadata
    config = json.loads(meta["config"])  # the card's, plus options added since it was written, at their defaults
    assert meta["format"] == FORMAT and card["config"].items() <= config.items()
    assert config == asdict(load_model(DEFAULT_WEIGHTS).config) and meta["architecture"] == "2chtr"
    assert meta["weights_sha256"] == sha256_of(DEFAULT_WEIGHTS) and meta["weights"] == DEFAULT_WEIGHTS.name
    assert (
        json.loads(meta["training_steps"]) == card["training"]["steps"] and meta["config_name"] == card["config_name"]
    )
    layout = json.loads(meta["layout"])
    assert layout["observed"]["shape"] == ["batch", 10, 75] and layout["motion"]["shape"] == ["batch", 35, 75]
    assert "rows 10-34 are the forecast" in layout["motion"]["holds"] and "y-up world" in layout["observed"]["holds"]
    (inp,) = ort_model.session.get_inputs()
    assert inp.name == "observed" and inp.shape == ["batch", 10, 75] and inp.type == "tensor(float)"


@pytest.mark.slow
@needs_ort
def test_run_with_the_onnx_backend_matches_the_torch_run(tmp_path, monkeypatch, sample_run):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    out = tmp_path / "onnx.json"
    r = CliRunner().invoke(app, ["run", str(SAMPLE), "--no-video", "--json", str(out), "--quiet", "--backend", "onnx"])
    assert r.exit_code == 0, r.output
    assert [p.name for p in cache_dir().iterdir()] == [f"{sha256_of(DEFAULT_WEIGHTS)}.onnx"]
    want, got = (json.loads(Path(p).read_text()) for p in (sample_run[1], out))
    assert got["model"]["backend"] == "onnx" and want["model"]["backend"] == "torch"
    assert [p["id"] for p in got["persons"]] == [p["id"] for p in want["persons"]] == [0, 1]
    worst = 0.0
    for pw, pg in zip(want["persons"], got["persons"]):
        assert len(pg["forecasts"]) == len(pw["forecasts"])
        for fw, fg in zip(pw["forecasts"], pg["forecasts"]):
            for key in ("translation_m", "joints_m"):
                worst = max(worst, float(np.abs(np.subtract(fg["forecast"][key], fw["forecast"][key])).max()))
    assert worst <= TOL_M


@needs_ort
def test_the_cached_export_is_reused_and_a_damaged_one_replaced(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    first = cached_forecaster(DEFAULT_WEIGHTS)
    stamp = first.path.stat().st_mtime_ns
    assert first.path == cache_dir() / f"{sha256_of(DEFAULT_WEIGHTS)}.onnx"
    assert cached_forecaster(DEFAULT_WEIGHTS).path.stat().st_mtime_ns == stamp
    first.path.write_bytes(b"not an onnx model")
    assert cached_forecaster(DEFAULT_WEIGHTS).metadata["weights_sha256"] == sha256_of(DEFAULT_WEIGHTS)


@needs_ort
def test_an_unwritable_cache_falls_back_to_a_temporary_export(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))
    found = cached_forecaster(DEFAULT_WEIGHTS)
    assert not found.path.exists() and found.config == load_model(DEFAULT_WEIGHTS).config


@needs_ort
def test_export_model_writes_a_file_onnx_runtime_loads(tmp_path):
    r = CliRunner().invoke(app, ["export-model", "--onnx", str(tmp_path / "m.onnx")])
    assert r.exit_code == 0, r.output
    assert "observed (batch, 10, 75) float32 -> motion (batch, 35, 75)" in _one_line(r)
    assert "wrote" in _one_line(r) and ": 2CH-TR small (P=75, N=10, T'=25)," in _one_line(r)
    peer = REPO_WEIGHTS / "simlpe_smpl_trans.safetensors"
    r = CliRunner().invoke(app, ["export-model", "--onnx", str(tmp_path / "p.onnx"), "--weights", str(peer)])
    assert r.exit_code == 0 and ": siMLPe (P=75, N=10, T'=25), observed" in _one_line(r), r.output
    assert OnnxForecaster(tmp_path / "m.onnx").metadata["weights_sha256"] == sha256_of(DEFAULT_WEIGHTS)


@needs_ort
@pytest.mark.parametrize(
    ("target", "weights", "sentence"),
    [
        ("m.onnx", "absent.safetensors", "absent.safetensors: is missing:"),
        ("file/m.onnx", None, "file: is a file, not a folder, so nothing can be written under it."),
        (".", None, "is a folder; --onnx must name a file"),
        ("w.safetensors", "w.safetensors", "w.safetensors: is the weights file; writing --onnx there would overwrite"),
    ],
    ids=["missing-weights", "under-a-file", "a-folder", "the-weights-file"],
)
def test_export_model_bad_input_is_one_sentence(tmp_path, target, weights, sentence):
    import shutil

    (tmp_path / "file").write_text("mine")
    shutil.copy(DEFAULT_WEIGHTS, tmp_path / "w.safetensors")
    before = sorted(p.name for p in tmp_path.iterdir())
    args = ["export-model", "--onnx", str(tmp_path / target)]
    r = CliRunner().invoke(app, args + (["--weights", str(tmp_path / weights)] if weights else []))
    assert r.exit_code == 1 and sentence in _one_line(r) and "Traceback" not in r.output, r.output
    assert _one_line(r).count("error:") == 1 and _one_line(r).endswith(".")
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "w.safetensors").read_bytes() == DEFAULT_WEIGHTS.read_bytes()


def test_a_missing_onnxruntime_is_one_sentence(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime now raises ImportError
    with pytest.raises(InputError, match=r'needs the onnxruntime package.*pip install "vidforecast\[onnx\]"\.$'):
        OnnxForecaster(tmp_path / "m.onnx")
    args = ["run", str(SAMPLE), "--no-video", "--json", str(tmp_path / "f.json"), "--quiet", "--backend", "onnx"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 1 and "Traceback" not in r.output, r.output
    sentence = "the ONNX backend needs the onnxruntime package, which is not installed"
    assert _one_line(r) == f'error: {sentence}: pip install "vidforecast[onnx]".'
    assert not (tmp_path / "f.json").exists()


@needs_ort
def test_auto_is_onnx_runtime_where_installed_else_torch(monkeypatch):
    from vidforecast.forecast.onnx_model import resolve_backend

    assert resolve_backend("auto") == "onnx" and resolve_backend("torch") == "torch"
    with pytest.raises(InputError, match="the backend must be auto, torch or onnx"):
        resolve_backend("tensorrt")
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if it were not installed
    assert resolve_backend("auto") == "torch"


@pytest.mark.slow
@needs_ort
def test_bench_times_both_backends_in_one_run():
    from rich.console import Console

    from vidforecast.bench.suite import bench_backends, print_bench_tables

    b = bench_backends("tiny", repeats=10, rounds=2)
    assert b["calls"] == 10 and set(b["batch1_threads1_ms"]) == {"torch", "onnxruntime", "torch_model_alone"}
    assert all(v > 0 for v in b["batch256_all_threads_forecasts_per_s"].values()) and b["max_abs_diff"] <= TOL
    console = Console(record=True, width=400)
    print_bench_tables({"backends": b, "torch": "2.x"}, console)
    text = console.export_text()
    assert "whole step (canonical frame, model, back) in torch and in ONNX Runtime, measured in one run" in text
    assert "ONNX Runtime 1." in text and "the model alone" in text
    console = Console(record=True, width=400)
    print_bench_tables({"backends": {"skipped": "no onnxruntime."}}, console)
    assert "torch beside ONNX Runtime: skipped (no onnxruntime.)" in console.export_text()
