import numpy as np
import pytest
import torch
from helpers.training import generated_windows

from vidforecast.core.errors import InputError
from vidforecast.evaluation.baselines import damped_constant_velocity, zero_velocity
from vidforecast.evaluation.evaluate import errors
from vidforecast.forecast.model import CONFIGS, TwoChannelTransformer
from vidforecast.forecast.predict import predict
from vidforecast.training.data import SMPL_MIRROR
from vidforecast.training.train import TrainConfig, train


@pytest.mark.slow
def test_a_few_training_steps_lower_the_loss(one_thread, tmp_path):
    cfg = TrainConfig(
        model="tiny", steps=60, batch=32, warmup=5, lr=3e-3, checkpoint_every=30, threads=1, occlusion_share=0.0
    )
    model, state = train(generated_windows(), cfg, checkpoint=tmp_path / "ckpt.pt")
    first, last = np.mean(state.losses[:5]), np.mean(state.losses[-5:])
    assert last < 0.7 * first, (first, last)
    assert (tmp_path / "ckpt.pt").exists()
    # resuming from the final checkpoint continues at its step and keeps the weights
    cfg2 = TrainConfig(
        model="tiny", steps=60, batch=32, warmup=5, lr=3e-3, checkpoint_every=30, threads=1, occlusion_share=0.0
    )
    model2, state2 = train(generated_windows(), cfg2, checkpoint=tmp_path / "ckpt.pt", resume=True)
    assert state2.step == 60
    for a, b in zip(model.state_dict().values(), model2.state_dict().values()):
        assert torch.equal(a, b)


def test_untrained_model_forecast_is_zero_velocity():
    model = TwoChannelTransformer(CONFIGS["tiny"]).eval()
    obs = torch.from_numpy(generated_windows().gather(np.array([0, 100])))[:, :10].double()
    model = model.double()
    forecast, _ = predict(model, obs)
    assert torch.allclose(forecast, zero_velocity(obs, 25), atol=1e-6)


def test_baselines_and_errors():
    obs = torch.zeros(2, 10, 75, dtype=torch.float64)
    obs[:, :, 72] = torch.arange(10, dtype=torch.float64)  # 1 m per frame along x
    dcv = damped_constant_velocity(obs, 25)
    assert torch.allclose(dcv[:, 0, 72], torch.full((2,), 9.5, dtype=torch.float64))
    assert torch.allclose(dcv[:, -1, 72], torch.full((2,), 9 + (1 - 0.5**25), dtype=torch.float64))
    e = errors(dcv, dcv)
    assert max(e.mpjpe_mm + e.root_mm + e.orient_deg) < 1e-6
    e = errors(zero_velocity(obs, 25), dcv)
    assert e.mpjpe_mm[0] < 1e-6 and abs(e.root_mm[0] - 750.0) < 1e-6  # first horizon: frame 2 = 0.5 + 0.25 m


def test_mirroring_twice_is_the_identity():
    x = np.random.default_rng(0).normal(size=(4, 35, 75)).astype(np.float32)
    twice = SMPL_MIRROR(SMPL_MIRROR(x))
    assert np.array_equal(twice, x)


@pytest.mark.slow
def test_h36m_expmap_task_trains_on_raw_99_values(one_thread):
    from vidforecast.training.data import windows_from_clips

    rng = np.random.default_rng(1)
    t = np.arange(2000)[:, None] / 25.0
    motion = 0.3 * np.sin(2 * np.pi * rng.uniform(0.3, 1.2, 99) * t + rng.uniform(0, 6, 99))
    windows = windows_from_clips([("a", motion[:1000]), ("b", motion[1000:])], 35)
    assert len(windows.starts) == 2 * (1000 - 35 + 1)  # no window crosses the clip boundary
    cfg = TrainConfig(
        model="tiny",
        task="h36m-expmap",
        steps=60,
        batch=32,
        warmup=5,
        lr=3e-3,
        threads=1,
        mirror=False,
        occlusion_share=0.0,
    )
    model, state = train(windows, cfg)
    assert model.config.n_params == 99
    assert np.mean(state.losses[-5:]) < 0.7 * np.mean(state.losses[:5])


def test_batch_shares_follow_the_request():
    from vidforecast.training.data import windows_from_clips

    motion = np.zeros((3000, 75), np.float32)
    motion[:, 0] = np.repeat([0.0, 1.0, 2.0], [2000, 900, 100])  # which source a window is from
    clips = [("big", motion[:2000]), ("mid", motion[2000:2900]), ("small", motion[2900:])]
    ws = windows_from_clips(clips, 35, clip_source=[0, 1, 2], source_names=("big", "mid", "small"))
    shared = ws.with_shares({"small": 0.3})
    expect = shared.source_shares()
    assert abs(expect["small"] - 0.3) < 1e-9
    assert abs(expect["big"] / expect["mid"] - (2000 - 34) / (900 - 34)) < 1e-6  # the rest by size
    x = shared.sample(20000, np.random.default_rng(0), mirror=False)
    got = np.bincount(x[:, 0, 0].astype(int), minlength=3) / len(x)
    assert np.allclose(got, [expect["big"], expect["mid"], expect["small"]], atol=0.015)
    with pytest.raises(ValueError, match="no data set named"):
        ws.with_shares({"cmu": 0.1})
    with pytest.raises(ValueError, match="sum to at most 1"):
        ws.with_shares({"small": 0.7, "mid": 0.5})


def test_model_recovery_keeps_seen_values_and_fills_missing_ones():
    from vidforecast.forecast.predict import recover

    torch.manual_seed(0)
    model = TwoChannelTransformer(CONFIGS["tiny"]).eval()
    obs = torch.from_numpy(generated_windows().gather(np.array([0, 50, 100])))[:, :10]
    missing = torch.zeros_like(obs, dtype=torch.bool)
    missing[:, 2:6, 3:9] = True
    out = recover(model, obs, missing)
    assert torch.equal(out[~missing], obs[~missing])
    assert torch.isfinite(out).all() and not torch.equal(out[missing], obs[missing])


@pytest.mark.slow
def test_training_with_recovered_occlusions_runs_and_learns(one_thread):
    cfg = TrainConfig(
        model="tiny", steps=40, batch=32, warmup=5, lr=3e-3, threads=1, occlusion_share=1.0, recovered_share=0.5
    )
    model, state = train(generated_windows(), cfg)
    assert np.isfinite(state.losses).all()
    assert np.mean(state.losses[-5:]) < np.mean(state.losses[:5])


@pytest.mark.slow
def test_resume_can_extend_a_finished_run(one_thread, tmp_path):
    cfg = TrainConfig(model="tiny", steps=20, batch=16, warmup=2, threads=1, occlusion_share=0.0, checkpoint_every=10)
    train(generated_windows(), cfg, checkpoint=tmp_path / "ckpt.pt")
    again = TrainConfig(model="tiny", steps=20, batch=16, warmup=2, threads=1, occlusion_share=0.0, checkpoint_every=10)
    _, state = train(generated_windows(), again, checkpoint=tmp_path / "ckpt.pt", resume=True, extend_to=35)
    assert state.step == 35 and len(state.losses) == 35 and state.config.steps == 35
    assert again.steps == 20  # the extension is in the effective recipe, not in the caller's config
    assert state.resumed_at_step == 20


def test_h36m_mirror_reflects_the_skeleton_and_its_root_path(tmp_path):
    """Forward kinematics of the mirrored values (root increments composed as the reader does)
    is the x-reflection of the original's, each joint at its twin's place."""
    from vidforecast.datasets.expmap import H36M_SKELETON, read_h36m_expmap
    from vidforecast.datasets.source import source_forward_kinematics
    from vidforecast.training.data import H36M_MIRROR, H36M_TWINS

    rng = np.random.default_rng(3)
    raw = rng.normal(scale=0.4, size=(12, 99))
    raw[:, :3] = rng.normal(scale=20.0, size=(12, 3))  # mm per frame
    positions = []
    for name, values in (("a.txt", raw), ("b.txt", H36M_MIRROR(raw))):
        (tmp_path / name).write_text("\n".join(",".join(f"{v:.9f}" for v in row) for row in values))
        motion = read_h36m_expmap(tmp_path / name)
        motion.to_yup = np.eye(3)  # the fitted floor tilt is a property of the clip, not of the mirror
        positions.append(source_forward_kinematics(motion)[0])
    original, mirrored = positions
    # the wrist-end bones are 100 mm on the left, 137.5 mm on the right in this skeleton
    symmetric = [j for j, n in enumerate(H36M_SKELETON.joint_names) if "Wrist_End" not in n]
    expected = original[:, H36M_TWINS] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(original[:, 0] - original[0, 0]).max() > 0.1  # the root really travels
    np.testing.assert_allclose(mirrored[:, symmetric], expected[:, symmetric], atol=1e-4)
    assert np.array_equal(H36M_MIRROR(H36M_MIRROR(raw)), raw)


class _Planted:
    """What a hostile checkpoint carries: unpickling it would call ``os.system``."""

    def __reduce__(self):
        import os

        return (os.system, ("touch PLANTED",))


def test_resume_never_runs_code_from_a_checkpoint(one_thread, tmp_path, monkeypatch):
    """A planted pickle as the checkpoint is refused with one sentence, and nothing it names runs."""
    monkeypatch.chdir(tmp_path)
    planted = tmp_path / "ckpt.pt"
    torch.save({"model": _Planted(), "optimizer": {}, "meta": "{}"}, planted)
    cfg = TrainConfig(model="tiny", steps=5, batch=8, warmup=1, threads=1, occlusion_share=0.0)
    with pytest.raises(InputError, match="is not a checkpoint this tool wrote"):
        train(generated_windows(), cfg, checkpoint=planted, resume=True)
    assert not (tmp_path / "PLANTED").exists()
