"""Tests for the 2-Channel Transformer (vidforecast.forecast.model). Fast: tiny models, CPU only."""

from __future__ import annotations

import math

import pytest
import torch

from vidforecast.forecast.model import (
    CONFIGS,
    ModelConfig,
    TwoChannelTransformer,
    count_parameters,
    pad_observation,
)

# the 2CH-TR configurations (the siMLPe peer has its own tests, tests/forecast/test_simlpe.py)
TRANSFORMERS = {name: c for name, c in CONFIGS.items() if isinstance(c, ModelConfig)}


def build(name: str = "tiny", seed: int = 0, **overrides) -> TwoChannelTransformer:
    torch.manual_seed(seed)
    config = CONFIGS[name]
    if overrides:
        config = ModelConfig(**{**config.__dict__, **overrides})
    return TwoChannelTransformer(config)


def randomise_decoders(model: TwoChannelTransformer) -> None:
    """Give both decoders non-zero weights, so each channel's output depends on its input."""
    for channel in (model.temporal_channel, model.spatial_channel):
        torch.nn.init.normal_(channel.decoder.weight)
        torch.nn.init.normal_(channel.decoder.bias)


def report_parameter_counts() -> dict[str, int]:
    counts = {name: count_parameters(TwoChannelTransformer(c)) for name, c in TRANSFORMERS.items()}
    for name, n in counts.items():
        print(f"{name}: {n:,d} parameters")
    return counts


def expected_parameters(c: ModelConfig) -> int:
    """The count the architecture gives, written out: per attention block W^Q, W^K, W^V, W^O, the
    feed-forward and two LayerNorms; per channel an encoder, L blocks and a decoder; two channels,
    whose tokens are the T frames (P values each) and the P parameters (T values each)."""
    d, f = c.d_model, c.d_ff
    block = (d * 3 * d + 3 * d) + (d * d + d) + (d * f + f + f * d + d) + 2 * (2 * d)
    channel = lambda n_in: (n_in * d + d) + c.n_layers * block + (d * n_in + n_in)  # noqa: E731
    return channel(c.n_params) + channel(c.n_frames)


def test_parameter_counts():
    counts = report_parameter_counts()
    assert {"paper", "small", "tiny"} <= counts.keys()
    assert CONFIGS["paper"].n_params == 75
    for name, c in TRANSFORMERS.items():
        assert counts[name] == expected_parameters(c), name
    assert counts["paper"] == 2_407_790  # the paper configuration: D 128, 8 heads, 6 layers a channel, d_ff 512


@pytest.mark.parametrize("name", sorted(TRANSFORMERS))
def test_shapes(name):
    model = build(name).eval()
    c = model.config
    assert c.n_frames == c.n_observed + c.n_future
    observed = torch.randn(2, c.n_observed, c.n_params)
    x = pad_observation(observed, c.n_future)
    assert x.shape == (2, c.n_frames, c.n_params)
    for out in (model(x), model.temporal(x), model.spatial(x)):
        assert out.shape == x.shape and out.dtype == torch.float32


def test_h36m_variant_shapes():
    model = build(n_params=99).eval()
    x = pad_observation(torch.randn(1, 10, 99), 25)
    assert model(x).shape == (1, 35, 99)


def test_wrong_input_shape_is_rejected():
    model = build()
    with pytest.raises(ValueError):
        model(torch.randn(1, 10, 75))  # unpadded observation
    with pytest.raises(ValueError):
        ModelConfig(d_model=30, n_heads=4)


def test_pad_observation_repeats_last_frame():
    observed = torch.randn(3, 10, 75)
    x = pad_observation(observed, 25)
    assert torch.equal(x[:, :10], observed)
    assert torch.equal(x[:, 10:], observed[:, -1:].expand(-1, 25, -1))


@pytest.mark.parametrize("train", [False, True])
def test_fresh_model_is_zero_velocity(train):
    model = build().train(train)
    c = model.config
    observed = torch.randn(4, c.n_observed, c.n_params)
    x = pad_observation(observed, c.n_future)
    out = model(x)
    assert torch.equal(out, x)
    assert torch.equal(out[:, c.n_observed :], observed[:, -1:].expand(-1, c.n_future, -1))


def test_temporal_channel_is_causal():
    model = build(n_layers=3).eval()
    randomise_decoders(model)
    c = model.config
    x = torch.randn(1, c.n_frames, c.n_params)
    base = model.temporal(x)
    for t in (0, 4, c.n_observed - 1, c.n_observed + 3, c.n_frames - 1):
        x2 = x.clone()
        x2[:, t] += torch.randn(c.n_params)
        out = model.temporal(x2)
        assert torch.equal(out[:, :t], base[:, :t]), f"frame {t} leaked into earlier outputs"
        assert not torch.allclose(out[:, t:], base[:, t:])


def test_spatial_channel_is_not_masked():
    model = build(n_layers=3).eval()
    randomise_decoders(model)
    c = model.config
    x = torch.randn(1, c.n_frames, c.n_params)
    base = model.spatial(x)
    t = c.n_frames - 1
    x2 = x.clone()
    x2[:, t] += torch.randn(c.n_params)
    out = model.spatial(x2)
    assert (out[:, :t] - base[:, :t]).abs().amax() > 1e-4


def sinusoids(n: int, c: ModelConfig, seed: int = 0) -> torch.Tensor:
    """(n, T, P): per parameter a fixed frequency and amplitude, a random phase per sequence."""
    g = torch.Generator().manual_seed(seed)
    freq = 0.5 + 1.5 * torch.rand(c.n_params, generator=g)  # Hz
    amp = 0.2 + 0.8 * torch.rand(c.n_params, generator=g)
    phase = 2 * math.pi * torch.rand(n, 1, c.n_params, generator=g)
    t = torch.arange(c.n_frames, dtype=torch.float32)[None, :, None] / 25.0
    return amp * torch.sin(2 * math.pi * freq * t + phase)


def test_few_training_steps_lower_the_loss(one_thread):
    model = build(seed=0)
    c = model.config
    data = sinusoids(32, c)
    x = pad_observation(data[:, : c.n_observed], c.n_future)

    def loss_fn() -> torch.Tensor:
        return torch.mean((model(x) - data) ** 2)

    model.eval()
    with torch.no_grad():
        initial = loss_fn().item()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    model.train()
    for _ in range(30):
        optimizer.zero_grad()
        loss = loss_fn()
        loss.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        final = loss_fn().item()
    print(f"training loss {initial:.4f} -> {final:.4f}")
    assert math.isfinite(final) and final < 0.7 * initial
