import numpy as np
import torch
from scipy.spatial.transform import Rotation

from vidforecast.core.torch_rotations import aa_to_matrix, matrix_to_aa
from vidforecast.geometry.canonical import frame_at, from_canonical, to_canonical


def _sequences(n=6, frames=35, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, frames, 75, generator=g, dtype=torch.float64) * 0.3
    x[..., :3] = torch.as_tensor(Rotation.random(n * frames, random_state=seed).as_rotvec()).reshape(n, frames, 3)
    x[..., 72:] = torch.randn(n, frames, 3, generator=g, dtype=torch.float64) * 2
    return x


def test_round_trip_returns_the_input():
    x = _sequences()
    frame = frame_at(x, 9)
    back = from_canonical(to_canonical(x, frame), frame)
    assert torch.allclose(aa_to_matrix(back[..., :3]), aa_to_matrix(x[..., :3]), atol=1e-7)
    assert torch.allclose(back[..., 3:], x[..., 3:], atol=1e-9)


def test_canonical_frame_has_origin_and_heading_removed_at_the_last_observed_frame():
    x = _sequences(seed=2)
    c = to_canonical(x, frame_at(x, 9))
    assert torch.allclose(c[:, 9, 72:], torch.zeros(6, 3, dtype=torch.float64), atol=1e-12)
    fwd = aa_to_matrix(c[:, 9, :3])[..., :, 2]
    assert torch.allclose(fwd[:, 0], torch.zeros(6, dtype=torch.float64), atol=1e-7)  # no sideways component
    assert (fwd[:, 2] >= 0).all()
    # the body pose (joints 1..23) does not change
    assert torch.equal(c[..., 3:72], x[..., 3:72])


def test_matrix_to_aa_is_stable_near_zero_and_pi():
    aa = torch.tensor([[0, 0, 0], [1e-9, 0, 0], [0, np.pi - 1e-7, 0], [0.3, -0.2, 2.0]], dtype=torch.float64)
    back = matrix_to_aa(aa_to_matrix(aa))
    assert torch.allclose(aa_to_matrix(back), aa_to_matrix(aa), atol=1e-7)
