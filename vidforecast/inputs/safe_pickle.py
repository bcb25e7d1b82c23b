"""Load FrankMocap's pickles without letting them run code.

A pickle names the functions that rebuild its objects, and ``pickle.load`` calls them, so an
untrusted ``*_prediction_result.pkl`` can run anything (``os.system`` and friends). The
:class:`RestrictedUnpickler` here resolves only the handful of names a real FrankMocap output
is made of and refuses every other one *before* anything is called:

- ``collections.OrderedDict`` (the top-level dict) and builtins containers and scalars;
- numpy array, dtype and scalar reconstruction, under both numpy 1 paths
  (``numpy.core.multiarray._reconstruct``, ``numpy.core.multiarray.scalar``,
  ``numpy.core.numeric._frombuffer``) and numpy 2 paths (``numpy._core....``), whichever numpy
  wrote the file and whichever one is installed here;
- ``_codecs.encode``, which protocol-2 pickles use for raw bytes, admitted only for its
  ``latin1`` use.

Torch tensors. Some FrankMocap versions keep the network input (``img_cropped_norm``, a torch
tensor) in each body-demo person dict, and ``save_pred_to_pkl`` saves every key, so those files
name ``torch._utils._rebuild_tensor_v2`` and ``torch.storage._load_from_bytes``. These few
tensor-rebuilding names (:data:`TORCH_TENSOR_NAMES`) are answered with an inert stand-in that
never imports or calls torch and returns an :class:`UnloadedTorchTensor`; its bytes (a nested
``torch.save`` stream, itself a pickle) are dropped unread. Every other torch name
(``torch.load``, ``torch.jit``...) is refused like any other.
"""

from __future__ import annotations

import _compat_pickle
import importlib
import io
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vidforecast.errors import InputError

__all__ = ["RestrictedUnpickler", "UnloadedTorchTensor", "load_pickle", "loads_pickle", "TORCH_TENSOR_NAMES"]


class UnloadedTorchTensor:
    """Stands in for a torch tensor (or its storage) found in a pickle; it was never loaded."""

    __slots__ = ()

    def __setstate__(self, state: Any) -> None:  # BUILD on a stand-in: ignore the state
        pass

    def __repr__(self) -> str:
        return "UnloadedTorchTensor()"


def _unloaded_torch_tensor(*args: Any, **kwargs: Any) -> UnloadedTorchTensor:
    return UnloadedTorchTensor()


# The names a plain-pickled CPU tensor is made of (torch 1.x and 2.x). Answered with stand-ins.
TORCH_TENSOR_NAMES = frozenset(
    {
        ("torch._utils", "_rebuild_tensor"),
        ("torch._utils", "_rebuild_tensor_v2"),
        ("torch._utils", "_rebuild_parameter"),
        ("torch._tensor", "_rebuild_from_type"),
        ("torch._tensor", "_rebuild_from_type_v2"),
        ("torch.storage", "_load_from_bytes"),
        ("torch", "Tensor"),
    }
)

_BUILTINS = frozenset(
    {
        "dict",
        "list",
        "tuple",
        "set",
        "frozenset",
        "str",
        "bytes",
        "bytearray",
        "int",
        "float",
        "complex",
        "bool",
    }
)


class _Refused(Exception):
    """Raised inside the unpickler for a name (or use) it will not admit."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def _numpy_module(leaf: str) -> Any:
    """numpy's ``_core.<leaf>`` (numpy 2) or ``core.<leaf>`` (numpy 1), without deprecation shims."""
    for prefix in ("numpy._core.", "numpy.core."):
        try:
            module = importlib.import_module(prefix + leaf)
        except ImportError:
            continue
        if leaf != "multiarray" or hasattr(module, "_reconstruct"):
            return module
    raise ImportError(f"numpy has no {leaf} module")  # pragma: no cover - numpy always has one


def _latin1_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it: ``encode(str, 'latin1')`` -> bytes."""
    if not isinstance(obj, str) or str(encoding).lower().replace("-", "") not in ("latin1", "iso88591"):
        raise _Refused(f"_codecs.encode with encoding {encoding!r}")
    return obj.encode("latin1")


def _resolver_table() -> dict[tuple[str, str], Callable[[], Any]]:
    table: dict[tuple[str, str], Callable[[], Any]] = {
        ("collections", "OrderedDict"): lambda: __import__("collections").OrderedDict,
        ("numpy", "ndarray"): lambda: np.ndarray,
        ("numpy", "dtype"): lambda: np.dtype,
        ("_codecs", "encode"): lambda: _latin1_encode,
    }
    for pkg in ("numpy.core", "numpy._core"):
        table[(f"{pkg}.multiarray", "_reconstruct")] = lambda: _numpy_module("multiarray")._reconstruct
        table[(f"{pkg}.multiarray", "scalar")] = lambda: _numpy_module("multiarray").scalar
        table[(f"{pkg}.numeric", "_frombuffer")] = lambda: _numpy_module("numeric")._frombuffer
    for name in _BUILTINS:
        table[("builtins", name)] = lambda n=name: getattr(__import__("builtins"), n)
    for key in TORCH_TENSOR_NAMES:
        table[key] = (lambda: UnloadedTorchTensor) if key == ("torch", "Tensor") else (lambda: _unloaded_torch_tensor)
    return table


_RESOLVERS = _resolver_table()


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only the names FrankMocap outputs are made of."""

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names (__builtin__.set ...): the stock find_class maps them; so do we.
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        resolve = _RESOLVERS.get((module, name))
        if resolve is None:
            raise _Refused(f"{module}.{name}")
        return resolve()

    def persistent_load(self, pid: Any) -> Any:
        raise _Refused("a persistent object id")


def loads_pickle(data: bytes, path: str | Path | None = None) -> object:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`; ``path`` names it in errors."""
    try:
        return RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except _Refused as err:
        raise InputError(
            path,
            f"tries to load {err.what}, which a FrankMocap output never contains; refusing to run code from a pickle",
        ) from None
    except RecursionError:
        raise InputError(path, "is truncated or not a pickle (it nests too deeply)") from None
    except Exception as err:  # any malformed stream: EOFError, UnpicklingError, ValueError, ...
        detail = str(err).strip().rstrip(".") or "no detail"
        raise InputError(path, f"is truncated or not a pickle ({type(err).__name__}: {detail})") from None


def load_pickle(path: str | Path) -> object:
    """Read one pickle file, admitting only what FrankMocap outputs need (see the module doc).

    Raises :class:`InputError` naming ``path`` when it cannot be read, is truncated or is not a
    pickle, or names anything outside the admitted set (nothing it names is ever called then).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(path, "is a folder, not a pickle file") from None
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from None
    if not data:
        raise InputError(path, "is truncated or not a pickle (the file is empty)")
    return loads_pickle(data, path)
