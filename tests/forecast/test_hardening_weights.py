"""Issue 13, part 2: broken or mismatched weights files are one sentence, before any large allocation."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file
from typer.testing import CliRunner

from vidforecast.cli.app import app
from vidforecast.core.errors import InputError
from vidforecast.forecast import weights as weights_module
from vidforecast.forecast.model import ModelConfig, TwoChannelTransformer
from vidforecast.forecast.weights import FORMAT, H36M_WEIGHTS, card_path, load_model, read_card, save_model

TINY = ModelConfig(d_model=16, n_heads=2, n_layers=1, d_ff=16)
SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "walk_turn.mp4"


def _one_sentence(err: pytest.ExceptionInfo[InputError], path: Path, *parts: str) -> None:
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and msg.endswith(".") and "\n" not in msg, msg
    for part in parts:
        assert part in msg, msg


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.safetensors"
    save_model(TwoChannelTransformer(TINY), path, {"note": "tiny"})
    return path


def _rewrite(path: Path, tensors: dict | None = None, config: str | dict | None = None) -> Path:
    """The file again with other tensors and/or another configuration in its metadata."""
    tensors = load_file(str(path)) if tensors is None else tensors
    config = json.dumps({**TINY.__dict__, **config}) if isinstance(config, dict) else config
    save_file(tensors, str(path), metadata={"format": FORMAT, "config": config or json.dumps(TINY.__dict__)})
    return path


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_nan_or_infinite_weights_are_refused(tiny: Path, value: float):
    tensors = load_file(str(tiny))
    tensors["spatial_channel.blocks.0.qkv.weight"][3, 5] = value
    with pytest.raises(InputError) as err:
        load_model(_rewrite(tiny, tensors))
    _one_sentence(err, tiny, "NaN or infinite", "spatial_channel.blocks.0.qkv.weight")


def test_integer_weights_are_refused(tiny: Path):
    tensors = load_file(str(tiny))
    tensors["temporal_channel.decoder.bias"] = tensors["temporal_channel.decoder.bias"].to(torch.int32)
    with pytest.raises(InputError) as err:
        load_model(_rewrite(tiny, tensors))
    _one_sentence(err, tiny, "temporal_channel.decoder.bias", "not floating-point")


@pytest.mark.parametrize(
    ("config", "says"),
    [
        ('{"n_params": 75, "d_model": 16,', "not valid JSON"),
        ("[75, 10, 25]", "not a JSON object"),
        ({"n_heads": 0}, "n_heads must be a positive whole number, not 0"),
        ({"d_model": -16}, "d_model must be a positive whole number, not -16"),
        ({"d_model": "16"}, "d_model must be a positive whole number, not '16'"),
        ({"n_layers": 1.5}, "n_layers must be a positive whole number"),
        ({"n_future": True}, "n_future must be a positive whole number"),
        ({"dropout": 2.0}, "dropout must be a number in [0, 1)"),
        ({"d_model": 15}, "not divisible by n_heads"),
    ],
    ids=["bad-json", "not-object", "no-heads", "negative", "string", "fraction", "bool", "dropout", "indivisible"],
)
def test_an_invalid_configuration_is_one_sentence(tiny: Path, config, says: str):
    with pytest.raises(InputError) as err:
        load_model(_rewrite(tiny, config=config))
    _one_sentence(err, tiny, says)


@pytest.mark.parametrize(
    ("config", "says"),
    [
        ({"d_model": 1 << 16, "d_ff": 1 << 16, "n_heads": 2}, "temporal_channel.encoder.weight: [65536, 75]"),
        ({"n_layers": 1_000_000}, "n_layers=1000000, but it holds 1 layers per channel"),
        ({"d_ff": 32}, "temporal_channel.blocks.0.ff.0.weight: [32, 16]"),
        ({"n_future": 26}, "spatial_channel.encoder.weight: [16, 36]"),
    ],
    ids=["huge-width", "huge-depth", "d_ff", "n_future"],
)
def test_sizes_that_do_not_match_the_tensors_fail_from_the_header_alone(tiny: Path, monkeypatch, config, says):
    """The configuration is checked against the header's shapes before a tensor is read or the
    model is built: a real model of the huge configurations would need hundreds of GB."""
    _rewrite(tiny, config=config)

    def no_tensors(*args, **kwargs):
        raise AssertionError("tensors were read before the configuration was checked")

    monkeypatch.setattr(weights_module, "load_file", no_tensors)
    start = time.perf_counter()
    with pytest.raises(InputError) as err:
        load_model(tiny)
    assert time.perf_counter() - start < 5
    _one_sentence(err, tiny, "does not match its own configuration", says)


def test_missing_and_unexpected_tensors_are_refused(tiny: Path):
    tensors = load_file(str(tiny))
    del tensors["spatial_channel.blocks.0.norm2.bias"]
    with pytest.raises(InputError) as err:
        load_model(_rewrite(tiny, tensors))
    _one_sentence(err, tiny, "spatial_channel.blocks.0.norm2.bias", "no such tensor")
    tensors["spatial_channel.blocks.0.norm2.bias"] = torch.zeros(16)
    tensors["extra.weight"] = torch.zeros(2)
    with pytest.raises(InputError) as err:
        load_model(_rewrite(tiny, tensors))
    _one_sentence(err, tiny, "unexpected tensor extra.weight")


def test_the_human36m_weights_say_what_they_are_for():
    with pytest.raises(InputError) as err:
        load_model(H36M_WEIGHTS, expect=ModelConfig())  # run's window: P = 75, N = 10, T' = 25
    _one_sentence(err, H36M_WEIGHTS, "P=99", "not the expected P=75", "these are the Human3.6M exp-map weights")
    assert "(for `evaluate --protocol`); `run` needs SMPL + translation weights" in str(err.value)


def test_run_with_the_human36m_weights_is_one_sentence_not_a_traceback(tmp_path: Path):
    args = ["run", str(SAMPLE), "--no-video", "--json", str(tmp_path / "f.json"), "--quiet"]
    r = CliRunner().invoke(app, [*args, "--weights", str(H36M_WEIGHTS)])
    assert r.exit_code == 1 and not isinstance(r.exception, ValueError), r.output
    out = " ".join(r.output.split())
    assert "Human3.6M exp-map weights" in out and "`run` needs SMPL + translation weights" in out, r.output
    assert "Traceback" not in r.output and "ValueError" not in r.output


def test_smpl_weights_given_to_the_human36m_protocols_say_what_they_are_for(tiny: Path):
    with pytest.raises(InputError) as err:
        load_model(tiny, expect=ModelConfig(n_params=99))
    _one_sentence(err, tiny, "P=75", "these are SMPL + translation weights (for `run`)", "2chtr_h36m.safetensors")


def test_a_valid_tiny_file_still_loads_and_its_card_is_read(tiny: Path):
    assert load_model(tiny).config == TINY and read_card(tiny) == {"note": "tiny"}


@pytest.mark.parametrize(("text", "says"), [('{"note": ', "is not a valid JSON model card"), ("[1]", "a list")])
def test_a_broken_model_card_is_one_sentence(tiny: Path, text: str, says: str):
    card_path(tiny).write_text(text)
    with pytest.raises(InputError) as err:
        read_card(tiny)
    _one_sentence(err, card_path(tiny), says)
    assert load_model(tiny).config == TINY  # the weights need no card
