import numpy as np
import pytest
import torch

from vidforecast.forecast.predict import hold_fill, linear_fill
from vidforecast.training.masks import expand_mask, time_consistent_mask, whole_prefix_mask


@pytest.mark.parametrize("ratio", [0.2, 0.4, 0.8])
def test_time_consistent_mask_misses_exactly_the_ratio_in_intervals(ratio):
    m = time_consistent_mask(50, 10, ratio, np.random.default_rng(0))
    assert m.shape == (50, 10, 25)
    assert np.all(m.sum(axis=(1, 2)) == round(ratio * 240))
    assert not m[..., 24].any()  # the translation is never hidden
    # each group misses one contiguous interval
    runs = np.abs(np.diff(m.astype(int), axis=1, prepend=0, append=0)).sum(axis=1) // 2
    assert runs.max() <= 1


def test_whole_prefix_mask_hides_body_joints_over_every_frame():
    m = whole_prefix_mask(20, 10, 0.8, np.random.default_rng(1))
    assert np.all(m.all(axis=1).sum(axis=1) == round(0.8 * 23))
    assert not m[:, :, [0, 24]].any()  # never the root orientation nor the translation


def test_fills():
    x = torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0]]).T[None]  # (1, 5, 1)
    missing = torch.tensor([[True, False, True, True, False]]).T[None]
    assert hold_fill(x, missing)[0, :, 0].tolist() == [2.0, 2.0, 2.0, 2.0, 5.0]
    assert linear_fill(x, missing)[0, :, 0].tolist() == [2.0, 2.0, 3.0, 4.0, 5.0]
    all_missing = torch.ones_like(missing)
    assert hold_fill(x, all_missing).abs().sum() == 0 and linear_fill(x, all_missing).abs().sum() == 0
    assert expand_mask(torch.zeros(2, 10, 25, dtype=torch.bool)).shape == (2, 10, 75)
