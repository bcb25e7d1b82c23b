"""``vidforecast train`` end to end on tiny generated data: the card it writes, its choices, its config."""

import json
from pathlib import Path

import pytest
from helpers.training import h36m_folder, tiny_cache
from typer.testing import CliRunner

from vidforecast.cli.app import TrainModel, TrainTask, app
from vidforecast.forecast.model import CONFIGS
from vidforecast.forecast.weights import load_model, read_card
from vidforecast.training.run import MODEL_DESCRIPTIONS, SPLITS
from vidforecast.training.train import TASK_PARAMS, TrainConfig, train


def _train(tmp_path: Path, *args: str):
    out = tmp_path / "w.safetensors"
    common = ["train", "--config", "tiny", "--steps", "3", "--batch", "4", "--quiet", "--out", str(out)]
    result = CliRunner().invoke(app, [*common, "--checkpoint", str(tmp_path / "ckpt.pt"), *args])
    assert result.exit_code == 0, result.output
    return out, read_card(out)


@pytest.fixture
def one_core(one_thread, monkeypatch):
    """``train`` sets torch to every core (threads=0); one keeps these tests quick on a busy machine."""
    monkeypatch.setattr("vidforecast.training.train.os.cpu_count", lambda: 1)


def test_train_command_writes_the_translation_aware_card(one_core, tmp_path):
    cache = tiny_cache(tmp_path / "cache")
    out, card = _train(
        tmp_path, "--cache-dir", str(cache), "--datasets", "h36m,cmu_expmap", "--share", "cmu_expmap=0.5"
    )
    assert card["model"] == "2CH-TR (translation-aware: 72 SMPL axis-angle + 3 pelvis translation)"
    assert card["splits"].startswith("held out: Human3.6M S11;")
    assert card["config_name"] == "tiny"
    assert card["training"]["steps"] == 3 and card["training"]["recipe"]["steps"] == 3
    assert card["training"]["recipe"]["task"] == "smpl" and card["training"]["recipe"]["shares"] == {"cmu_expmap": 0.5}
    assert set(card["data"]) == {"h36m", "cmu_expmap"}
    assert all(d["split"] == "train" and d["licence"] for d in card["data"].values())
    assert card["windows"] == (60 - 35 + 1) + (50 - 35 + 1) + (60 - 35 + 1) + (50 - 35 + 1)
    assert load_model(out).config.n_params == 75


def test_train_init_fine_tunes_given_weights_and_the_card_says_so(one_core, tmp_path):
    cache = tiny_cache(tmp_path / "cache")
    first, _ = _train(tmp_path, "--cache-dir", str(cache), "--datasets", "h36m", "--estimator-noise", "0")
    (tmp_path / "a").mkdir()
    out, card = _train(
        tmp_path / "a", "--cache-dir", str(cache), "--datasets", "h36m", "--init", str(first), "--still", "0.5"
    )
    init = card["training"]["initialised_from"]
    assert init["weights"] == "w.safetensors" and init["steps"] == 3 and len(init["sha256"]) == 64
    assert init["recipe"]["noise"]["share"] == 0.0 and card["training"]["recipe"]["noise"]["still_share"] == 0.5
    # weights of another configuration are refused with one sentence, before any step
    result = CliRunner().invoke(
        app,
        ["train", "--config", "small", "--steps", "3", "--quiet", "--cache-dir", str(cache), "--datasets", "h36m"]
        + ["--init", str(first), "--out", str(tmp_path / "b.safetensors"), "--checkpoint", str(tmp_path / "b.pt")],
    )
    assert result.exit_code == 1 and "configuration" in result.output and "Traceback" not in result.output


def test_train_command_writes_the_h36m_expmap_card(one_core, tmp_path):
    out, card = _train(tmp_path, "--task", "h36m-expmap", "--h36m", str(h36m_folder(tmp_path / "h36m")))
    assert card["model"] == MODEL_DESCRIPTIONS["h36m-expmap"].format(name="2CH-TR") and "99 values" in card["model"]
    assert card["splits"] == SPLITS["h36m-expmap"] and card["splits"].startswith("train: Human3.6M S1,")
    assert card["config_name"] == "tiny" and card["training"]["steps"] == 3
    assert card["training"]["recipe"]["occlusion_share"] == 0.0  # exp-map windows are never occluded
    assert card["training"]["recipe"]["noise"]["share"] == card["training"]["recipe"]["noise"]["still_share"] == 0.0
    assert list(card["data"]) == ["h36m"]
    assert card["windows"] == 2 * (50 - 35 + 1)  # both 25 fps phases of the 100 frames at 50 fps
    assert load_model(out).config.n_params == 99


def test_the_shipped_card_describes_the_translation_aware_model():
    card = json.loads((Path(__file__).resolve().parents[2] / "weights" / "2chtr_smpl_trans.json").read_text())
    assert card["training"]["recipe"]["task"] == "smpl"
    assert card["model"] == MODEL_DESCRIPTIONS["smpl"].format(name="2CH-TR") and card["splits"] == SPLITS["smpl"]


def test_command_line_choices_match_the_code():
    assert [m.value for m in TrainModel] == list(CONFIGS)
    assert {t.value for t in TrainTask} == set(TASK_PARAMS) == set(MODEL_DESCRIPTIONS) == set(SPLITS)


def test_bad_choices_and_shares_are_refused_before_any_work(tmp_path):
    result = CliRunner().invoke(app, ["train", "--config", "nope", "--cache-dir", str(tmp_path)])
    assert result.exit_code == 2 and "nope" in result.output
    result = CliRunner().invoke(app, ["train", "--task", "h36m", "--cache-dir", str(tmp_path)])
    assert result.exit_code == 2
    result = CliRunner().invoke(app, ["train", "--share", "cmu_expmap", "--cache-dir", str(tmp_path)])
    assert result.exit_code == 1
    assert "--share 'cmu_expmap' is not NAME=FRACTION" in result.output and "Traceback" not in result.output
    with pytest.raises(ValueError, match="unknown model configuration 'huge'"):
        TrainConfig(model="huge")
    with pytest.raises(ValueError, match="unknown task 'h36m'"):
        TrainConfig(task="h36m")
    assert TrainConfig(model=TrainModel.TINY, task=TrainTask.H36M_EXPMAP).model_config().n_params == 99


def test_train_leaves_its_callers_config_alone(one_thread):
    from helpers.training import generated_windows

    cfg = TrainConfig(model="tiny", steps=80, batch=4, warmup=2, threads=1, occlusion_share=0.0)
    seen = []
    _, state = train(generated_windows(300), cfg, budget_s=1e-6, on_step=lambda s: seen.append(s.config.steps))
    assert cfg.steps == 80  # the budget fitted a copy
    assert state.config.steps == 51 and state.step == 51 and seen[0] == 80 and seen[-1] == 51
