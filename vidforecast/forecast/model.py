"""2-Channel Transformer (2CH-TR), Valls Mascaro et al., IROS 2022.

The observed prefix X_{1:N} (B, N, P) is padded to T = N + T' frames by repeating the
last pose x_N (``pad_observation``). The model maps the padded X (B, T, P) to

    X_hat = X_T(X) + X_S(X) + X                     (the paper's architecture figure)

where the temporal channel X_T attends over the T frames (tokens: frames, features: P
parameters, causal mask M) and the spatial channel X_S attends over the P parameters
(tokens: parameters, features: T frames, no mask). Rows 0..N-1 of X_hat reconstruct the
observation, rows N..T-1 are the forecast. Both decoders start at zero, so an untrained
model is exactly the zero-velocity forecast (X_hat == X).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Protocol, runtime_checkable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vidforecast.core.torch_rotations import continuous_expmap
from vidforecast.forecast.simlpe import SiMLPe, SiMLPeConfig


@dataclass(frozen=True)
class ModelConfig:
    n_params: int = 75  # P: 72 SMPL axis-angle + 3 translation (99 for the H3.6M variant)
    n_observed: int = 10  # N (400 ms at 25 fps)
    n_future: int = 25  # T' (1 s)
    d_model: int = 128  # D
    n_heads: int = 8  # H (F = D / H per head)
    n_layers: int = 6  # L, per channel
    d_ff: int = 512  # feed-forward width of each attention block
    dropout: float = 0.1
    # columns [start, stop) of exp-map triples the model reads without their jumps
    # (``torch_rotations.continuous_expmap``); None: the values as they come
    expmap_columns: tuple[int, int] | None = None

    def __post_init__(self):
        for name in ("n_params", "n_observed", "n_future", "d_model", "n_heads", "n_layers", "d_ff"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
                raise ValueError(f"{name} must be a positive whole number, not {value!r}")
        if isinstance(self.dropout, bool) or not isinstance(self.dropout, Real) or not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be a number in [0, 1), not {self.dropout!r}")
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model={self.d_model} is not divisible by n_heads={self.n_heads}")
        if self.expmap_columns is not None:
            cols = tuple(self.expmap_columns)  # a JSON list from a weights file
            ok = len(cols) == 2 and all(isinstance(v, Integral) and not isinstance(v, bool) for v in cols)
            if not ok or not 0 <= cols[0] < cols[1] <= self.n_params or (cols[1] - cols[0]) % 3:
                raise ValueError(
                    f"expmap_columns must be [start, stop) of whole triples within P, not {self.expmap_columns!r}"
                )
            object.__setattr__(self, "expmap_columns", (int(cols[0]), int(cols[1])))

    @property
    def n_frames(self) -> int:  # T
        return self.n_observed + self.n_future


# The paper reports 2.6M parameters but not D, H or L; "paper" is our choice near that.
# "small" and "tiny" are sized for batch-1 CPU inference on one thread (< 2 ms, < 1.5 ms).
# "simlpe" is the peer forecaster (``vidforecast.forecast.simlpe``), the paper's 48 blocks.
CONFIGS: dict[str, ModelConfig | SiMLPeConfig] = {
    "paper": ModelConfig(d_model=128, n_heads=8, n_layers=6, d_ff=512),  # 2.41M params (P=75)
    # No dropout in the CPU-sized configs: on CPU its random masks cost half a training step,
    # and with ~0.5M frames of mocap plus mirroring and occlusion these models underfit first.
    "small": ModelConfig(d_model=80, n_heads=2, n_layers=2, d_ff=320, dropout=0.0),  # 329k
    "tiny": ModelConfig(d_model=64, n_heads=2, n_layers=2, d_ff=128, dropout=0.0),  # 148k
    "simlpe": SiMLPeConfig(),  # 80k
}
DEFAULT_CONFIG = "small"  # the shipped weights' configuration


def sinusoidal_encoding(length: int, dim: int) -> Tensor:
    """(length, dim) sinusoidal positional encoding of Vaswani et al. (dim may be odd).

    Always made on the CPU (a small constant), also inside ``torch.device("meta")``, where the
    weights loader builds a model for its shapes only: arange on the meta device costs seconds of
    imports.
    """
    pos = torch.arange(length, dtype=torch.float32, device="cpu")[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32, device="cpu") * (-math.log(10000.0) / dim))
    pe = torch.zeros(length, dim, device="cpu")
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq)[:, : dim // 2]
    return pe


class AttentionBlock(nn.Module):
    """Eqs. (1)-(3) + feed-forward, post-norm as in Vaswani et al.: (B, n, D) -> (B, n, D).

    Q, K, V = E W^Q, E W^K, E W^V (all heads in one matrix); head = softmax(Q K^T / sqrt(F) + M) V;
    E' = LayerNorm(E + [heads] W^O); E_hat = LayerNorm(E' + FF(E')). The paper writes sqrt(D)
    in eq. (2); we keep the usual sqrt(F), F = D / H.
    """

    def __init__(self, c: ModelConfig, n_tokens: int):
        super().__init__()
        self.n_heads, self.dropout = c.n_heads, c.dropout
        # Sizes as constants, not read from the input: the exported ONNX graph then has no shape
        # arithmetic per call (Shape, Gather, Concat, Sqrt: a third of its nodes before).
        self.n_tokens, self.d_model, self.scale = n_tokens, c.d_model, 1.0 / math.sqrt(c.d_model // c.n_heads)
        self.causal_mask: Tensor  # a buffer: nn.Module's attribute lookup types it Tensor | Module
        self.register_buffer(
            "causal_mask", torch.ones(n_tokens, n_tokens, dtype=torch.bool, device="cpu").tril(), persistent=False
        )
        self.qkv = nn.Linear(c.d_model, 3 * c.d_model)  # W^Q, W^K, W^V of all heads
        self.out = nn.Linear(c.d_model, c.d_model)  # W^O
        self.ff = nn.Sequential(
            nn.Linear(c.d_model, c.d_ff),
            nn.ReLU(),
            nn.Dropout(c.dropout),
            nn.Linear(c.d_ff, c.d_model),
        )
        self.norm1, self.norm2 = nn.LayerNorm(c.d_model), nn.LayerNorm(c.d_model)
        self.drop1, self.drop2 = nn.Dropout(c.dropout), nn.Dropout(c.dropout)

    def forward(self, e: Tensor, causal: bool) -> Tensor:
        n, d = self.n_tokens, self.d_model
        q, k, v = self.qkv(e).view(-1, n, 3, self.n_heads, d // self.n_heads).permute(2, 0, 3, 1, 4)
        p = self.dropout if self.training else 0.0
        # M = -inf above the diagonal, so token t attends to tokens <= t: torch's is_causal, or the
        # same mask as a constant in an ONNX export (is_causal exports as mask-building nodes run every call)
        if causal and torch.onnx.is_in_onnx_export():
            a = F.scaled_dot_product_attention(q, k, v, attn_mask=self.causal_mask, scale=self.scale)
        else:
            a = F.scaled_dot_product_attention(q, k, v, dropout_p=p, is_causal=causal, scale=self.scale)
        e = self.norm1(e + self.drop1(self.out(a.transpose(1, 2).reshape(-1, n, d))))
        return self.norm2(e + self.drop2(self.ff(e)))


class Channel(nn.Module):
    """One channel: encoder n_in -> D, + PE over the tokens, L blocks, decoder D -> n_in.

    (B, n_tokens, n_in) -> (B, n_tokens, n_in). The decoder starts at zero.
    """

    def __init__(self, n_tokens: int, n_in: int, c: ModelConfig, causal: bool):
        super().__init__()
        self.causal = causal
        self.encoder = nn.Linear(n_in, c.d_model)  # X -> E
        self.pe: Tensor  # a buffer (see AttentionBlock.causal_mask)
        self.register_buffer("pe", sinusoidal_encoding(n_tokens, c.d_model), persistent=False)
        self.dropout = nn.Dropout(c.dropout)
        self.blocks = nn.ModuleList(AttentionBlock(c, n_tokens) for _ in range(c.n_layers))
        self.decoder = nn.Linear(c.d_model, n_in)  # E_hat -> X_hat
        nn.init.zeros_(self.decoder.weight)
        nn.init.zeros_(self.decoder.bias)

    def forward(self, x: Tensor) -> Tensor:
        e = self.dropout(self.encoder(x) + self.pe)
        for block in self.blocks:
            e = block(e, self.causal)
        return self.decoder(e)


class TwoChannelTransformer(nn.Module):
    """2CH-TR. ``forward(x)``: padded sequence (B, T, P) -> (B, T, P) (see module docstring)."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = c = config
        # Temporal channel: tokens are the T frames, E_T in R^{T x D}, causal mask M.
        self.temporal_channel = Channel(c.n_frames, c.n_params, c, causal=True)
        # Spatial channel: tokens are the P parameters, E_S in R^{P x D}, no mask.
        self.spatial_channel = Channel(c.n_params, c.n_frames, c, causal=False)

    def _check(self, x: Tensor) -> None:
        c = self.config
        if x.dim() != 3 or x.shape[1:] != (c.n_frames, c.n_params):
            raise ValueError(f"expected (B, {c.n_frames}, {c.n_params}) padded input, got {tuple(x.shape)}")

    def temporal(self, x: Tensor) -> Tensor:
        """X_T: (B, T, P) -> (B, T, P)."""
        self._check(x)
        return self.temporal_channel(x)

    def spatial(self, x: Tensor) -> Tensor:
        """X_S: (B, T, P) -> transposed (B, P, T) -> channel -> transposed back (B, T, P)."""
        self._check(x)
        return self.spatial_channel(x.transpose(1, 2)).transpose(1, 2)

    def forward(self, x: Tensor) -> Tensor:
        """X_hat = X_T + X_S + X; x is ``pad_observation(observed, n_future)`` (its exp-maps first made
        continuous when the configuration says so: the output then writes the same rotations that way)."""
        if self.config.expmap_columns is not None:
            x = continuous_expmap(x, *self.config.expmap_columns)
        return self.temporal(x) + self.spatial(x) + x


def pad_observation(observed: Tensor, n_future: int) -> Tensor:
    """(B, N, P) -> (B, N + T', P): the last observed frame x_N repeated T' times."""
    last = observed[:, -1:].repeat(1, n_future, 1)  # not expand: its ONNX export reads the input's shape
    return torch.cat([observed, last], dim=1)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


# Every forecaster reads the padded window (B, T, P) and writes (B, T, P); ``config`` has
# n_params, n_observed, n_future and n_frames. The weights file names the architecture.
ForecastConfig = ModelConfig | SiMLPeConfig
ForecastModel = TwoChannelTransformer | SiMLPe


class ForecastBackend(Protocol):
    """What forecasting (:mod:`vidforecast.forecast.predict`, the stream engine) uses of a model: its ``config``
    and ``model(x)``, padded (B, T, P) -> (B, T, P). A :data:`ForecastModel` has it, and so has ONNX Runtime's
    :class:`~vidforecast.forecast.onnx_model.OnnxForecaster`."""

    @property
    def config(self) -> ForecastConfig: ...

    def __call__(self, x: Tensor) -> Tensor: ...


@runtime_checkable
class WorldStepBackend(Protocol):
    """A backend that can run the whole world-frame step itself where ``takes_world`` (ONNX Runtime on
    :class:`~vidforecast.forecast.predict.WorldForecaster`'s graph): ``world_forecast(observed)``."""

    takes_world: bool

    def world_forecast(self, observed: Tensor) -> Tensor: ...


ARCHITECTURES: dict[str, tuple[type, type]] = {
    "2chtr": (ModelConfig, TwoChannelTransformer),
    "simlpe": (SiMLPeConfig, SiMLPe),
}
ARCHITECTURE_NAMES = {"2chtr": "2CH-TR", "simlpe": "siMLPe"}


def architecture_of(config: ForecastConfig) -> str:
    """The ARCHITECTURES key of a configuration."""
    return next(name for name, (config_type, _) in ARCHITECTURES.items() if isinstance(config, config_type))


def build_model(config: ForecastConfig) -> ForecastModel:
    """A fresh forecaster of the configuration's architecture."""
    return ARCHITECTURES[architecture_of(config)][1](config)
