"""Model weights as safetensors (no pickle on the load path) with a JSON model card beside them."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, fields
from importlib import resources
from pathlib import Path

from safetensors.torch import load_file, save_file

from vidforecast.errors import InputError
from vidforecast.io_utils import atomic_path, write_text_atomic
from vidforecast.model import ModelConfig, TwoChannelTransformer


def _weights_dir() -> Path:
    """The shipped weights: the package ``vidforecast.weights_data`` (the repo's ``weights/`` folder)."""
    try:
        return Path(str(resources.files("vidforecast.weights_data")))
    except ModuleNotFoundError:  # a source tree used without installing
        return Path(__file__).resolve().parent.parent / "weights"


WEIGHTS_DIR = _weights_dir()
DEFAULT_WEIGHTS = WEIGHTS_DIR / "2chtr_smpl_trans.safetensors"
H36M_WEIGHTS = WEIGHTS_DIR / "2chtr_h36m.safetensors"  # the P = 99 exp-map model of the benchmark
FORMAT = "vidforecast-2chtr-v1"


def card_path(weights: Path) -> Path:
    return Path(weights).with_suffix(".json")


def save_model(model: TwoChannelTransformer, path: Path, card: dict | None = None) -> None:
    """Write the weights (config in the safetensors metadata) and, if given, the model card."""
    meta = {"format": FORMAT, "config": json.dumps(asdict(model.config))}
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    with atomic_path(Path(path)) as tmp:
        save_file(tensors, str(tmp), metadata=meta)
    if card is not None:
        with atomic_path(card_path(path)) as tmp:
            tmp.write_text(json.dumps(card, indent=2) + "\n")


def load_model(
    path: Path | None = None, expect: ModelConfig | None = None, device: str = "cpu"
) -> TwoChannelTransformer:
    """Load weights; one clear sentence if the file is missing, unreadable or of another configuration."""
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    if not path.exists():
        raise InputError(
            path,
            "is missing: the default weights ship in the repository's weights/ folder; "
            "pass --weights FILE or train your own with `vidforecast train`",
        )
    try:
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        tensors = load_file(str(path), device=device)
    except Exception as err:  # safetensors raises its own error types for corrupt headers
        raise InputError(path, f"is not a readable safetensors weights file ({err})") from err
    if meta.get("format") != FORMAT or "config" not in meta:
        raise InputError(path, f"is not a vidforecast 2CH-TR weights file (no '{FORMAT}' metadata)")
    names = {f.name for f in fields(ModelConfig)}
    config = ModelConfig(**{k: v for k, v in json.loads(meta["config"]).items() if k in names})
    if expect is not None and (config.n_params, config.n_observed, config.n_future) != (
        expect.n_params,
        expect.n_observed,
        expect.n_future,
    ):
        raise InputError(
            path,
            f"holds a model for P={config.n_params}, N={config.n_observed}, T'={config.n_future}, "
            f"not the expected P={expect.n_params}, N={expect.n_observed}, T'={expect.n_future}",
        )
    model = TwoChannelTransformer(config)
    try:
        model.load_state_dict(tensors)
    except RuntimeError as err:
        raise InputError(path, f"does not match its own configuration ({str(err).splitlines()[0]})") from err
    return model.eval().to(device)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_card(weights: Path) -> dict | None:
    p = card_path(weights)
    return json.loads(p.read_text()) if p.exists() else None


def update_card(weights: Path, key: str, value: dict) -> None:
    """Set one top-level entry of the model card beside ``weights`` (a new card if it has none).

    ``evaluate`` and ``bench`` write their figures into the cards that ship, so the card is
    replaced in one rename: an interrupted write leaves the old card, never half of one.
    """
    card = read_card(weights) or {}
    card[key] = value
    write_text_atomic(card_path(weights), json.dumps(card, indent=2) + "\n")
