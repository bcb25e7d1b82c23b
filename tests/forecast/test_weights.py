import numpy as np
import pytest
import torch

from vidforecast.core.errors import InputError
from vidforecast.forecast.model import CONFIGS, ModelConfig, TwoChannelTransformer
from vidforecast.forecast.predict import predict
from vidforecast.forecast.weights import DEFAULT_WEIGHTS, load_model, read_card, save_model


def test_save_and_load_round_trip(tmp_path):
    model = TwoChannelTransformer(CONFIGS["tiny"])
    torch.nn.init.normal_(model.temporal_channel.decoder.weight)
    path = tmp_path / "m.safetensors"
    save_model(model, path, {"note": "test"})
    back = load_model(path)
    assert back.config == model.config
    for a, b in zip(model.state_dict().values(), back.state_dict().values()):
        assert torch.equal(a, b)
    assert read_card(path) == {"note": "test"}


def test_missing_corrupt_and_mismatched_weights_are_one_sentence(tmp_path):
    with pytest.raises(InputError, match="is missing"):
        load_model(tmp_path / "none.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(InputError, match="not a readable safetensors"):
        load_model(bad)
    path = tmp_path / "h36m.safetensors"
    save_model(TwoChannelTransformer(ModelConfig(n_params=99, d_model=16, n_heads=2, n_layers=1, d_ff=16)), path)
    with pytest.raises(InputError, match="P=99.*not the expected P=75"):
        load_model(path, expect=CONFIGS["small"])


def test_pickle_checkpoints_are_not_weights(tmp_path):
    path = tmp_path / "ckpt.safetensors"
    torch.save({"x": torch.zeros(1)}, path)
    with pytest.raises(InputError):
        load_model(path)


def test_shipped_weights_load_and_forecast_a_generated_window():
    model = load_model()
    card = read_card(DEFAULT_WEIGHTS)
    assert card and "evaluation" in card and card["config"]["n_params"] == 75
    t = torch.linspace(0, 0.36, 10)[:, None]
    observed = torch.zeros(2, 10, 75)
    observed[:, :, 72] = 1.3 * t[:, 0]  # walking along x at 1.3 m/s
    observed[:, :, 73] = 0.95
    observed[:, :, 3:72] = 0.1 * torch.sin(6 * t)
    observed[:, :, :3] = torch.tensor([0.0, np.pi / 2, 0.0])  # facing +x, the way it walks
    forecast, _ = predict(model, observed)
    assert forecast.shape == (2, 25, 75) and torch.isfinite(forecast).all()
    # it keeps walking forward, not backward
    assert (forecast[:, -1, 72] > observed[:, -1, 72]).all()


def test_info_says_every_training_stage_of_the_default_weights_not_only_the_last():
    """The shipped card records its last stage and, under initialised_from, the ones before: info said "800
    steps in 813 s" of weights that took 166 minutes in three stages."""
    from rich.console import Console

    from vidforecast.forecast.weights import DEFAULT_WEIGHTS, read_card
    from vidforecast.run.info import print_info

    stages, stage = [], read_card(DEFAULT_WEIGHTS)["training"]
    while stage:
        stages.append(stage)
        stage = stage.get("initialised_from")
    minutes = sum(s["seconds"] for s in stages) / 60
    console = Console(record=True, width=300)
    print_info(console)
    said = " ".join(console.export_text().split())
    assert f"trained in {len(stages)} stages: {sum(s['steps'] for s in stages):,} steps in {minutes:.0f} min" in said
    assert f"the last {stages[0]['steps']} steps in {stages[0]['seconds'] / 60:.0f} min" in said
    assert len(stages) == 3 and round(minutes) == 166  # what the README says of them


def test_a_card_of_one_stage_or_one_missing_a_stages_time_is_said_as_it_is():
    from vidforecast.run.info import training_summary

    one = {"steps": 500, "seconds": 30.0, "hardware": "cpu"}
    assert training_summary(one) == "500 steps in 30 s on cpu"
    two = {"steps": 800, "seconds": 813.1, "hardware": "cpu", "initialised_from": {"weights": "a", "steps": 2000}}
    assert (
        training_summary(two) == "trained in 2 stages: 2,800 steps in over 14 min on cpu, the last 800 steps in 14 min"
    )
    assert training_summary({}) == "its card records no training"
