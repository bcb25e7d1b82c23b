"""The 2CH-TR as ONNX, and ONNX Runtime as an inference backend (issue 15, part 2).

:func:`export_onnx` writes a model as one ``.onnx`` file with a dynamic batch axis and the model
card's essentials in its ``metadata_props``, so the file says what it holds without the card beside
it. An SMPL model's file holds its whole world-frame step, canonical frame included
(:func:`vidforecast.forecast.predict.world_step`): on the stream engine's few windows a call, those dozens of
tiny tensor operations cost torch more than the model. :class:`OnnxForecaster` runs such a file in ONNX
Runtime behind what :func:`vidforecast.forecast.predict.predict` uses of a model, so the forecaster works
unchanged on either backend. :func:`cached_forecaster` is what ``run --backend onnx``
loads: the chosen weights exported once into a cache folder keyed by their sha256.

The exporter is torch's TorchScript-based one (``dynamo=False``): it needs only the ``onnx`` package
(torch 2.13 imports it while writing), where the default torch.export-based one also needs
onnxscript and onnx-ir and takes about five times as long. ``onnx`` and ``onnxruntime`` are imported
inside the functions, so nothing else pays for them, and their absence is one sentence.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import tempfile
import warnings
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import TypeVar

import numpy as np
import torch
from torch import Tensor

from vidforecast.core.errors import InputError
from vidforecast.core.files import atomic_path, check_not_overwriting, check_output_file, ensure_writable_folder
from vidforecast.forecast.model import ForecastConfig, ForecastModel, ModelConfig, architecture_of
from vidforecast.forecast.predict import WorldForecaster
from vidforecast.geometry.canonical import POSE_DIMS

FORMAT = "vidforecast-2chtr-onnx-v1"
INPUT, OUTPUT = "x", "x_hat"  # the model's own graph (canonical frame, padded)
WORLD_INPUT, WORLD_OUTPUT = "observed", "motion"  # an SMPL model's whole step (forecast.WorldForecaster)
OPSET = 18  # LayerNormalization is a single operator from opset 17 on; ONNX Runtime 1.32 runs up to 23
# Raised when the exported graph changes for the same weights, so that ``cached_forecaster`` makes a
# cached export again (2: sizes and the causal mask as constants, no shape arithmetic per call;
# 3: SMPL models take world-frame motion, the canonical frame inside the graph).
EXPORT_VERSION = "3"
INSTALL = 'pip install "vidforecast[onnx]"'
_Batch = TypeVar("_Batch", Tensor, np.ndarray)  # OnnxForecaster's input and output: torch or numpy alike


def available() -> bool:
    """Whether the ONNX backend can run here (onnx and onnxruntime installed), without importing them."""
    return all(importlib.util.find_spec(m) is not None for m in ("onnx", "onnxruntime"))


def resolve_backend(backend: str) -> str:
    """``auto`` -> ``onnx`` where :func:`available`, else ``torch``; ``torch`` and ``onnx`` as they are;
    one sentence for anything else."""
    if backend == "auto":
        return "onnx" if available() else "torch"
    if backend not in ("torch", "onnx"):
        raise InputError(None, f"the backend must be auto, torch or onnx (got {backend!r})")
    return backend


def require(module: str) -> ModuleType:
    """``onnx`` or ``onnxruntime``, imported now; one sentence saying how to install it if it is missing."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise InputError(
            None, f"the ONNX backend needs the {module} package, which is not installed: {INSTALL}"
        ) from err


def takes_world(config: ForecastConfig) -> bool:
    """Whether the export of a model of ``config`` is its whole world-frame step: SMPL motion (72
    axis-angle values and a translation), which the canonical frame applies to."""
    return config.n_params == POSE_DIMS + 3


def layout(config: ForecastConfig) -> dict:
    """The input and output tensors, as the metadata records them (see :mod:`vidforecast.forecast.model`)."""
    n, t = config.n_observed, config.n_frames
    if takes_world(config):
        return {
            WORLD_INPUT: {
                "shape": ["batch", n, config.n_params],
                "dtype": "float32",
                "holds": f"{n} observed frames at 25 fps in the y-up world: 72 SMPL axis-angle values (global "
                "orientation first) and the pelvis translation in metres; no gaps (fill them first)",
            },
            WORLD_OUTPUT: {
                "shape": ["batch", t, config.n_params],
                "dtype": "float32",
                "holds": f"the same world: rows 0-{n - 1} reconstruct the observation, rows {n}-{t - 1} are "
                "the forecast, at 25 fps",
            },
        }
    shape = ["batch", t, config.n_params]
    return {
        INPUT: {
            "shape": shape,
            "dtype": "float32",
            "holds": f"{n} observed frames in the canonical frame, padded to {t} "
            "by repeating the last (vidforecast.forecast.model.pad_observation)",
        },
        OUTPUT: {
            "shape": shape,
            "dtype": "float32",
            "holds": f"rows 0-{n - 1} reconstruct the observation, rows {n}-{t - 1} are the forecast, at 25 fps",
        },
    }


def export_onnx(model: ForecastModel, path: Path, metadata: dict) -> Path:
    """Write ``model`` to ``path`` as ONNX (batch axis dynamic; eval mode) with ``metadata`` (values
    JSON-encoded unless strings) plus its format, configuration and layout in ``metadata_props``.
    An SMPL model is written as its whole world-frame step (:class:`~vidforecast.forecast.predict.WorldForecaster`:
    observed motion in, reconstruction and forecast out, :func:`layout`), others as the model alone.

    Written to a temporary file beside ``path`` and renamed, so a failed export leaves nothing."""
    onnx = require("onnx")
    c = model.config
    props = {
        **{k: v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()},
        "format": FORMAT,
        "export_version": EXPORT_VERSION,
        "architecture": architecture_of(c),
        "config": json.dumps(asdict(c)),
        "layout": json.dumps(layout(c)),
    }
    was_training = model.training
    with atomic_path(Path(path)) as tmp:
        try:
            model.eval()
            with warnings.catch_warnings():  # the legacy exporter's deprecation and tracer notes: not the user's
                warnings.simplefilter("ignore")
                world = takes_world(c)
                names = (WORLD_INPUT, WORLD_OUTPUT) if world else (INPUT, OUTPUT)
                torch.onnx.export(
                    WorldForecaster(model) if world else model,
                    (torch.zeros(1, c.n_observed if world else c.n_frames, c.n_params),),
                    str(tmp),
                    dynamo=False,
                    input_names=[names[0]],
                    output_names=[names[1]],
                    dynamic_axes={name: {0: "batch"} for name in names},
                    opset_version=OPSET,
                )
        finally:
            model.train(was_training)
        proto = onnx.load(str(tmp))
        for key, value in props.items():
            proto.metadata_props.add(key=key, value=value)
        onnx.checker.check_model(proto)
        onnx.save(proto, str(tmp))
    return Path(path)


def card_metadata(weights: Path, sha256: str | None = None) -> dict:
    """The model card's essentials for the ONNX metadata: the weights file, its sha256, its training."""
    from vidforecast.forecast.weights import read_card, sha256_of

    card = read_card(weights) or {}
    training = card.get("training")
    if not isinstance(training, dict):
        training = {}
    return {
        "model": str(card.get("model", "2CH-TR")),
        "config_name": str(card.get("config_name", "")),
        "weights": Path(weights).name,
        "weights_sha256": sha256 or sha256_of(weights),
        "training_steps": training.get("steps"),
    }


def export_weights(weights: Path, target: Path) -> tuple[ForecastModel, dict]:
    """``export-model``: the weights file (checked as ``run`` checks it) written to ``target`` as ONNX.
    Every problem is one sentence before anything is written; returns the model and the metadata."""
    from vidforecast.forecast.weights import card_path, load_model

    require("onnx")
    check_output_file(Path(target), "--onnx")
    check_not_overwriting(
        [(Path(target), "--onnx")], [(Path(weights), "the weights file"), (card_path(weights), "its model card")]
    )
    model = load_model(weights)
    ensure_writable_folder(Path(target))  # after the weights' checks: a failing call makes no folder
    meta = card_metadata(weights)
    export_onnx(model, target, meta)
    return model, meta


class OnnxForecaster:
    """An exported 2CH-TR in ONNX Runtime, behind what :mod:`vidforecast.forecast.predict` uses of a model:
    ``f.config`` (its :class:`ModelConfig`), and for an SMPL model (``f.takes_world``) the whole step,
    ``f.world_forecast(observed)`` (:func:`~vidforecast.forecast.predict.world_step`), else the model itself,
    ``f(x)`` ((B, T, P) -> (B, T, P)). Run in float32; outputs in the input's dtype, on its device
    (numpy arrays in, numpy arrays out: the stream engine's windows skip torch's conversions).

    ``threads``: ONNX Runtime's intra-op threads (default: torch's, so both backends use the same
    cores). Inter-op threads are 1: the graph is one chain, run sequentially. Idle pool threads do not
    spin, so ``run``'s other stages between forecast batches keep their cores."""

    def __init__(self, path: Path, threads: int | None = None):
        ort = require("onnxruntime")
        path = Path(path)
        if not path.is_file():
            raise InputError(path, "is missing: write one with `vidforecast export-model --onnx FILE`")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads if threads is not None else torch.get_num_threads()
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # ONNX Runtime raises its own types (InvalidProtobuf, Fail, ...)
            raise InputError(path, f"is not a model ONNX Runtime can load ({str(err).splitlines()[0]})") from err
        self.path = path
        self.metadata: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        from vidforecast.forecast.weights import config_of

        self.config = config_of(path, self.metadata, "ONNX model", FORMAT)
        self.takes_world = self.session.get_inputs()[0].name == WORLD_INPUT

    def __call__(self, x: Tensor) -> Tensor:
        if self.takes_world:
            raise ValueError(f"{self.path} holds an SMPL model's whole step: call world_forecast(observed)")
        return self._run(x, self.config.n_frames, "padded", INPUT, OUTPUT)

    def world_forecast(self, observed: _Batch) -> _Batch:
        if not self.takes_world:
            raise ValueError(f"{self.path} holds the model alone (not SMPL motion): call it on padded input")
        return self._run(observed, self.config.n_observed, "observed", WORLD_INPUT, WORLD_OUTPUT)

    def _run(self, x: _Batch, n_frames: int, what: str, input_name: str, output_name: str) -> _Batch:
        c = self.config
        if x.ndim != 3 or tuple(x.shape[1:]) != (n_frames, c.n_params):
            raise ValueError(f"expected (B, {n_frames}, {c.n_params}) {what} input, got {tuple(x.shape)}")
        if isinstance(x, np.ndarray):  # the stream engine's windows: numpy in and out, no torch conversions
            (out,) = self.session.run([output_name], {input_name: np.ascontiguousarray(x, np.float32)})
            return out.astype(x.dtype, copy=False)
        arr = x.detach().to("cpu", torch.float32).contiguous().numpy()
        (out,) = self.session.run([output_name], {input_name: arr})
        return torch.from_numpy(out).to(device=x.device, dtype=x.dtype)  # as torch keeps it (float32 inside)


def cache_dir() -> Path:
    """Where ``run --backend onnx`` keeps its exports: ``$XDG_CACHE_HOME/vidforecast/onnx`` (~/.cache)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vidforecast" / "onnx"


def cached_forecaster(weights: Path, expect: ModelConfig | None = None, threads: int | None = None) -> OnnxForecaster:
    """The weights (checked as the torch backend checks them) in ONNX Runtime, from
    ``cache_dir()/<sha256>.onnx``, exported there first when absent or not this file's export.
    Where the cache cannot be written (a read-only home, another run writing the same file) the
    export goes to a temporary folder instead, deleted once ONNX Runtime has read it."""
    from vidforecast.forecast.weights import load_model, sha256_of

    require("onnxruntime")
    model = load_model(weights, expect=expect)
    sha = sha256_of(weights)
    cached = cache_dir() / f"{sha}.onnx"
    if cached.is_file():
        try:
            found = OnnxForecaster(cached, threads)
            if found.metadata.get("weights_sha256") == sha and found.metadata.get("export_version") == EXPORT_VERSION:
                return found
        except InputError:
            pass  # damaged, or written by another version: made again below
    meta = card_metadata(weights, sha)
    try:
        return OnnxForecaster(export_onnx(model, cached, meta), threads)
    except InputError:
        with tempfile.TemporaryDirectory(prefix="vidforecast-onnx-") as tmp:
            return OnnxForecaster(export_onnx(model, Path(tmp) / f"{sha}.onnx", meta), threads)
