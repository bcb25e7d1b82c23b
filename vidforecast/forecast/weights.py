"""Model weights as safetensors (no pickle on the load path) with a JSON model card beside them."""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict, fields
from importlib import resources
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from vidforecast.core.errors import InputError, a_or_an
from vidforecast.core.files import atomic_path, check_regular_file, write_text_atomic
from vidforecast.forecast import RUN_MODELS
from vidforecast.forecast.model import (
    ARCHITECTURES,
    ForecastConfig,
    ForecastModel,
    ModelConfig,
    architecture_of,
    build_model,
)


def _weights_dir() -> Path:
    """The shipped weights: the package ``vidforecast.weights_data`` (the repo's ``weights/`` folder)."""
    try:
        return Path(str(resources.files("vidforecast.weights_data")))
    except ModuleNotFoundError:  # a source tree used without installing
        return Path(__file__).resolve().parents[2] / "weights"


WEIGHTS_DIR = _weights_dir()
DEFAULT_WEIGHTS = WEIGHTS_DIR / "2chtr_smpl_trans.safetensors"
H36M_WEIGHTS = WEIGHTS_DIR / "2chtr_h36m.safetensors"  # the P = 99 exp-map model of the benchmark
# The peer forecaster (siMLPe), trained on the same windows with the same budget as the 2CH-TR weights
# `2chtr_smpl_trans_mocap` (clean mocap) and `2chtr_h36m`.
PEER_WEIGHTS = WEIGHTS_DIR / "simlpe_smpl_trans.safetensors"
PEER_H36M_WEIGHTS = WEIGHTS_DIR / "simlpe_h36m.safetensors"
FORMAT = "vidforecast-2chtr-v1"
RUN_WEIGHTS = dict(zip(RUN_MODELS, (DEFAULT_WEIGHTS, PEER_WEIGHTS)))  # `run --model`: their weights


def run_weights(model: str) -> Path:
    """The shipped weights `run --model MODEL` uses; one sentence for a name that is not one."""
    if model not in RUN_WEIGHTS:
        raise InputError(None, f"the model must be one of {', '.join(RUN_WEIGHTS)} (got {model!r})")
    path = RUN_WEIGHTS[model]
    if model == "simlpe" and not path.exists():
        raise InputError(
            path,
            "is not there yet: the siMLPe peer's SMPL weights ship with vidforecast, so this install lacks them; "
            f"reinstall, or train them with `vidforecast train --config simlpe --out {path.name}` and pass "
            "--weights, or use --model 2chtr",
        )
    return path


MAX_CARD_BYTES = 16 * 2**20  # the shipped cards are a few KB
MAX_WEIGHTS = 100_000_000  # 40x the paper's configuration (2.4 million): a bigger file would fill memory to load


def card_path(weights: Path) -> Path:
    return Path(weights).with_suffix(".json")


def save_model(model: ForecastModel, path: Path, card: dict | None = None) -> None:
    """Write the weights (architecture and config in the safetensors metadata) and, if given, the model card."""
    meta = {"format": FORMAT, "architecture": architecture_of(model.config), "config": json.dumps(asdict(model.config))}
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    with atomic_path(Path(path)) as tmp:
        save_file(tensors, str(tmp), metadata=meta)
    if card is not None:
        with atomic_path(card_path(path)) as tmp:
            tmp.write_text(json.dumps(card, indent=2) + "\n")


def load_model(path: Path | None = None, expect: ForecastConfig | None = None, device: str = "cpu") -> ForecastModel:
    """Load weights; one clear sentence if the file is missing, unreadable, of another configuration,
    inconsistent with its own configuration or holding NaN or infinite values.

    The configuration and the tensors' shapes are checked against each other from the safetensors
    header before any tensor is read or the model is built, so a configuration that asks for a model
    far larger than the file (say 6 GB) fails at once instead of after allocating it.
    """
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    if not path.exists():
        raise InputError(
            path,
            "is missing: the default weights ship in the repository's weights/ folder; "
            "pass --weights FILE or train your own with `vidforecast train`",
        )
    check_regular_file(path, "a weights file")
    meta, shapes = _read_header(path)
    config = config_of(path, meta)
    if expect is not None:
        _check_expected(path, config, expect)
    _check_shapes(path, config, shapes)
    tensors = _read_tensors(path, device)
    model = build_model(config)
    try:
        model.load_state_dict(tensors)
    except RuntimeError as err:
        raise InputError(path, f"does not match its own configuration ({str(err).splitlines()[0]})") from err
    return model.eval().to(device)


def _read_header(path: Path) -> tuple[dict[str, str], dict[str, tuple[int, ...]]]:
    """The metadata and every tensor's shape, from the header alone (no tensor is read)."""
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            names = list(f.keys())
            shapes = {k: tuple(int(n) for n in f.get_slice(k).get_shape()) for k in names}
    except Exception as err:  # safetensors raises its own error types for corrupt headers
        raise InputError(path, f"is not a readable safetensors weights file ({err})") from err
    return meta, shapes


def config_of(
    path: Path, meta: dict[str, str], what: str = "weights file", file_format: str = FORMAT
) -> ForecastConfig:
    """The model configuration in a file's metadata (safetensors weights, or the ONNX models made from
    them: ``what`` the file is, ``file_format`` its metadata's format), validated (sizes positive whole
    numbers). Files without an ``architecture`` entry are 2CH-TR weights (written before the peer)."""
    if meta.get("format") != file_format or "config" not in meta:
        raise InputError(path, f"is not a vidforecast 2CH-TR {what} (no '{file_format}' metadata)")
    try:
        raw = json.loads(meta["config"])
    except json.JSONDecodeError as err:
        raise InputError(path, f"has a model configuration that is not valid JSON ({err})") from err
    if not isinstance(raw, dict):
        raise InputError(path, f"has a model configuration that is not a JSON object but {type(raw).__name__}")
    architecture = meta.get("architecture", "2chtr")
    if architecture not in ARCHITECTURES:
        raise InputError(
            path, f"holds a model of unknown architecture '{architecture}' (known: {', '.join(ARCHITECTURES)})"
        )
    config_type = ARCHITECTURES[architecture][0]
    names = {f.name for f in fields(config_type)}
    try:
        return config_type(**{k: v for k, v in raw.items() if k in names})
    except (TypeError, ValueError) as err:
        raise InputError(path, f"has an invalid model configuration ({err})") from err


# What weights of each width P are, and what needs them, so a mix-up says which file is which.
_KINDS = {
    75: (
        "SMPL + translation weights (for `run`)",
        "`run` needs SMPL + translation weights such as the default 2chtr_smpl_trans.safetensors",
    ),
    99: (
        "the Human3.6M exp-map weights (for `evaluate --protocol`)",
        "the Human3.6M protocols need exp-map weights such as 2chtr_h36m.safetensors",
    ),
}


def _check_expected(path: Path, config: ForecastConfig, expect: ForecastConfig) -> None:
    got = (config.n_params, config.n_observed, config.n_future)
    want = (expect.n_params, expect.n_observed, expect.n_future)
    if got == want:
        return
    problem = (
        f"holds a model for P={got[0]}, N={got[1]}, T'={got[2]}, "
        f"not the expected P={want[0]}, N={want[1]}, T'={want[2]}"
    )
    if got[0] != want[0] and got[0] in _KINDS and want[0] in _KINDS:
        problem += f": these are {_KINDS[got[0]][0]}; {_KINDS[want[0]][1]}"
    raise InputError(path, problem)


def _check_shapes(path: Path, config: ForecastConfig, shapes: dict[str, tuple[int, ...]]) -> None:
    """The tensors the configuration asks for, by name and shape, are the file's (from the header)."""
    total = sum(math.prod(shape) for shape in shapes.values())
    if total > MAX_WEIGHTS:
        raise InputError(path, f"holds {total:,} weights, more than the {MAX_WEIGHTS:,} it may, so it is not loaded")
    if isinstance(config, ModelConfig):
        layers = {
            int(m.group(1)) for k in shapes if (m := re.match(r"(?:temporal|spatial)_channel\.blocks\.(\d+)\.", k))
        }
        if len(layers) != config.n_layers:
            problem = f"n_layers={config.n_layers}, but it holds {len(layers)} layers per channel"
            raise InputError(path, f"does not match its own configuration ({problem})")
    with torch.device("meta"):  # shapes only: nothing is allocated
        want = {k: tuple(v.shape) for k, v in build_model(config).state_dict().items()}
    for name, shape in want.items():
        if shapes.get(name) != shape:
            found = "no such tensor" if name not in shapes else f"{list(shapes[name])} in the file"
            raise InputError(
                path, f"does not match its own configuration ({name}: {list(shape)} for {_sizes(config)}, {found})"
            )
    extra = sorted(set(shapes) - set(want))
    if extra:
        raise InputError(path, f"does not match its own configuration (unexpected tensor {extra[0]})")


def _sizes(c: ForecastConfig) -> str:
    if isinstance(c, ModelConfig):
        return f"P={c.n_params}, N={c.n_observed}, T'={c.n_future}, d_model={c.d_model}, d_ff={c.d_ff}"
    return f"P={c.n_params}, N={c.n_observed}, T'={c.n_future}, n_blocks={c.n_blocks}"


def _read_tensors(path: Path, device: str) -> dict[str, torch.Tensor]:
    """The tensors, each a floating-point array of finite values."""
    try:
        tensors = load_file(str(path), device=device)
    except Exception as err:
        raise InputError(path, f"is not a readable safetensors weights file ({err})") from err
    for name, t in tensors.items():
        if not t.is_floating_point():
            raise InputError(path, f"holds {name} as {t.dtype}, not floating-point weights")
        if not bool(torch.isfinite(t).all()):
            raise InputError(path, f"holds NaN or infinite values (in {name}): these weights are broken, train again")
    return tensors


def sha256_of(path: Path) -> str:
    check_regular_file(path, "a weights file")
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_card(weights: Path) -> dict | None:
    """The model card beside ``weights`` (None without one); one sentence if it is not a JSON object."""
    p = card_path(weights)
    if not p.exists():
        return None
    check_regular_file(p, "a JSON model card", MAX_CARD_BYTES)
    try:
        card = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(p, f"is not a valid JSON model card ({err})") from err
    if not isinstance(card, dict):
        raise InputError(p, f"is not a JSON model card ({a_or_an(type(card).__name__)}, not an object)")
    return card


def update_card(weights: Path, key: str, value: dict) -> None:
    """Set one top-level entry of the model card beside ``weights`` (a new card if it has none).

    ``evaluate`` and ``bench`` write their figures into the cards that ship, so the card is
    replaced in one rename: an interrupted write leaves the old card, never half of one.
    """
    card = read_card(weights) or {}
    card[key] = value
    write_text_atomic(card_path(weights), json.dumps(card, indent=2) + "\n")
