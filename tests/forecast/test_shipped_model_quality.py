"""The shipped model against zero-velocity on a slice of each held-out split (needs ../shared/data)."""

from pathlib import Path

import numpy as np
import pytest
import torch

from vidforecast.datasets.catalog import dataset_by_name
from vidforecast.datasets.convert import convert_file
from vidforecast.evaluation.baselines import zero_velocity
from vidforecast.evaluation.evaluate import errors
from vidforecast.evaluation.horizons import HORIZONS_MS
from vidforecast.forecast.predict import predict
from vidforecast.forecast.weights import WEIGHTS_DIR, load_model


def held_out_windows(data: Path, name: str, n_files: int, stride: int = 10) -> torch.Tensor:
    spec = dataset_by_name(name)
    files = [f for f in spec.files(data) if spec.split_of(f) == "test"]
    files = [files[i] for i in np.linspace(0, len(files) - 1, n_files).astype(int)]
    windows = []
    for f in files:
        m = convert_file(spec, f).motion
        x = np.concatenate([m.pose_aa, m.translation_m], axis=1)
        windows += [x[s : s + 35] for s in range(0, len(x) - 35 + 1, stride)]
    return torch.from_numpy(np.stack(windows)).float()


def mpjpe_at_400ms(model, data: Path, name: str, n_files: int) -> tuple[float, float, int]:
    """MPJPE at 400 ms of ``model`` and of zero-velocity on a slice of a held-out split, and its windows."""
    w = held_out_windows(data, name, n_files)
    obs, fut = w[:, :10], w[:, 10:]
    with torch.no_grad():
        pred, _ = predict(model, obs)
    i400 = HORIZONS_MS.index(400)
    return errors(pred, fut).mpjpe_mm[i400], errors(zero_velocity(obs, 25), fut).mpjpe_mm[i400], len(w)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,n_files",
    [
        ("h36m", 4),
        ("bandai_namco", 30),
        # Known shortfall of the shipped weights (README): 15% below zero-velocity on CMU's test
        # folder, not 25%. Strict, so the day it passes the marker must go.
        pytest.param(
            "cmu_expmap",
            3,
            marks=pytest.mark.xfail(
                strict=True, reason="shipped weights: 15% below zero-velocity on CMU at 400 ms, goal 25%"
            ),
        ),
    ],
)
def test_mpjpe_at_400ms_is_a_quarter_below_zero_velocity(shared_data, name, n_files):
    """The goal for clean input, met by the stage-1 weights kept for it (docs/results.md)."""
    model_err, zero_err, n = mpjpe_at_400ms(
        load_model(WEIGHTS_DIR / "2chtr_smpl_trans_mocap.safetensors"), shared_data, name, n_files
    )
    assert model_err <= 0.75 * zero_err, (name, n, model_err, zero_err)


@pytest.mark.slow
@pytest.mark.parametrize("name,n_files,below", [("h36m", 4, 0.2), ("bandai_namco", 30, 0.5)])
def test_the_default_weights_fine_tuned_for_video_stay_well_below_zero_velocity(shared_data, name, n_files, below):
    """Their price on clean input: H3.6M 23.6% below zero-velocity at 400 ms on the whole split (26.5%
    before the fine-tuning), Bandai-Namco 65.8% (68.0%)."""
    model_err, zero_err, n = mpjpe_at_400ms(load_model(), shared_data, name, n_files)
    assert model_err <= (1 - below) * zero_err, (name, n, model_err, zero_err)


def test_shipped_h36m_weights_load_as_the_99_value_model():
    from vidforecast.forecast.weights import H36M_WEIGHTS

    model = load_model(H36M_WEIGHTS)
    assert model.config.n_params == 99
    out = model(torch.zeros(1, 35, 99))
    assert torch.isfinite(out).all()


@pytest.mark.slow
def test_h36m_model_beats_zero_velocity_on_average_on_s11(shared_data):
    from vidforecast.evaluation import protocols as h36m
    from vidforecast.forecast.weights import H36M_WEIGHTS

    forecasters = {
        "2CH-TR": h36m.model_forecaster(load_model(H36M_WEIGHTS)),
        "zero-velocity": h36m.zero_velocity_forecaster,
    }
    result = h36m.evaluate_protocol("h36m-euler", shared_data / "h36m" / "S11", forecasters)
    assert all(m < z for m, z in zip(result["mean"]["2CH-TR"], result["mean"]["zero-velocity"])), result["mean"]
