"""Estimator-like training windows: what is shared by input and target, what only the input gets."""

import numpy as np
import pytest
import torch

from vidforecast.core import skeleton as smpl
from vidforecast.training.augment import EstimatorNoise, estimator_like


def _windows(b: int = 64, t: int = 35) -> torch.Tensor:
    rng = np.random.default_rng(0)
    pose = rng.normal(0.0, 0.2, (b, 1, 72)) + np.linspace(0, 0.3, t)[None, :, None] * rng.normal(0, 1, (b, 1, 72))
    trans = np.c_[np.zeros(t), np.full(t, 0.9), np.linspace(0.0, 1.2, t)][None].repeat(b, 0)
    return torch.from_numpy(np.concatenate([pose, trans], -1)).float()


def test_off_changes_nothing_and_the_share_is_respected():
    x = _windows()
    gen = torch.Generator().manual_seed(0)
    inp, tgt = estimator_like(x, 10, EstimatorNoise(share=0.0), gen)
    assert inp is x and tgt is x
    inp, tgt = estimator_like(x, 10, EstimatorNoise(share=0.5), gen)
    changed = (tgt != x).flatten(1).any(1)
    assert 15 < int(changed.sum()) < 50
    assert torch.equal(inp[~changed], x[~changed]) and torch.equal(tgt[~changed], x[~changed])


def test_the_future_is_clean_and_shared_the_observation_jittered():
    x = _windows()
    inp, tgt = estimator_like(x, 10, EstimatorNoise(share=1.0), torch.Generator().manual_seed(1))
    assert torch.equal(inp[:, 10:], tgt[:, 10:])  # the input's future rows are the target's
    assert (inp[:, :10] - tgt[:, :10]).abs().amax(dim=(1, 2)).min() > 0  # jitter on every observation
    # per-frame jitter is small: under a few degrees per joint, a few cm of translation
    joints = lambda m: smpl.forward_kinematics(m[..., :72].double(), m[..., 72:].double()).joints_m  # noqa: E731
    err = (joints(inp[:, :10]) - joints(tgt[:, :10])).norm(dim=-1)
    assert 0.002 < float(err.median()) < 0.06


def test_tilt_and_scale_keep_the_body_and_bone_lengths_and_move_the_path():
    x = _windows(16)
    noise = EstimatorNoise(share=1.0, bias_deg=0.0, jitter_deg=0.0, lateral_jitter_m=0.0, depth_jitter=0.0)
    inp, tgt = estimator_like(x, 10, noise, torch.Generator().manual_seed(2))
    torch.testing.assert_close(inp, tgt)
    torch.testing.assert_close(tgt[..., 3:72], x[..., 3:72], atol=1e-5, rtol=0)  # body joints untouched
    steps = lambda m: (m[:, 1:, 72:] - m[:, :-1, 72:]).norm(dim=-1)  # noqa: E731
    ratio = steps(tgt) / steps(x)
    assert float(ratio.min()) >= 0.85 - 1e-4 and float(ratio.max()) <= 1.15 + 1e-4
    # the walk (along +z) now also rises or falls: the world is tilted
    rise = (tgt[:, -1, 73] - tgt[:, 0, 73]).abs()
    assert float(rise.max()) > 0.05


def test_a_share_outside_zero_to_one_is_refused():
    with pytest.raises(ValueError, match="share"):
        EstimatorNoise(share=1.5)
