"""Load FrankMocap's pickles without letting them run code or take unbounded memory.

A pickle names the functions that rebuild its objects, and ``pickle.load`` calls them, so an
untrusted ``*_prediction_result.pkl`` can run anything (``os.system`` and friends). The
:class:`RestrictedUnpickler` here resolves only the handful of names a real FrankMocap output
is made of and refuses every other one *before* anything is called:

- ``collections.OrderedDict`` (the top-level dict) and builtins containers and scalars;
- numpy array, dtype and scalar reconstruction (``_reconstruct``, ``scalar``, ``_frombuffer``) under both
  the numpy 1 paths (``numpy.core....``) and the numpy 2 paths (``numpy._core....``), whichever numpy
  wrote the file and whichever one is installed here;
- ``_codecs.encode`` (protocol-2 pickles' raw bytes), admitted only for its ``latin1`` use.

Torch tensors. Some FrankMocap versions keep the network input (``img_cropped_norm``, a torch tensor) in
each body-demo person dict, and ``save_pred_to_pkl`` saves every key. The few names that rebuild such
tensors (:data:`TORCH_TENSOR_NAMES`) are answered with an inert :class:`UnloadedTorchTensor` that never
imports or calls torch; the tensor's bytes (a nested ``torch.save`` stream, itself a pickle) are dropped
unread. Every other torch name (``torch.load``, ``torch.jit``...) is refused like any other.

Memory (issue 13). Admitted names can ask for memory a tiny file does not carry (numpy allocates the shape
given to ``_reconstruct``; ``bytearray(2e9)`` is 32 bytes), and the C unpickler sizes its memo by the largest
index named (9 bytes ask for 1.5 GB). So this is the pure-Python unpickler (~1 ms a person, 10x the C one),
each admitted callable checked first; one file may declare at most :data:`MAX_FRAME_BYTES` of arrays, buffers
and copied items (a real file's arrays hold no more than its bytes) and run :data:`MAX_OPCODES` opcodes.
"""

from __future__ import annotations

import _compat_pickle
import importlib
import io
import math
import operator
import os
import pickle
import stat
import struct
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from vidforecast.core.errors import InputError, a_or_an

__all__ = ["RestrictedUnpickler", "UnloadedTorchTensor", "load_pickle", "loads_pickle", "TORCH_TENSOR_NAMES"]

# FrankMocap writes ~0.3-1 MB a person (2 MB for five with meshes); 64 MiB is ~60 people with meshes.
MAX_FRAME_BYTES = 64 * 2**20
MAX_OPCODES = 2**20  # worst case ~250 bytes an opcode (an empty set): ~250 MB, with the cap above
_OBJECT_BYTES = 64  # what each item a constructor copies is charged: an object's size, roughly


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
    [("torch._utils", name) for name in ("_rebuild_tensor", "_rebuild_tensor_v2", "_rebuild_parameter")]
    + [("torch._tensor", "_rebuild_from_type"), ("torch._tensor", "_rebuild_from_type_v2")]
    + [("torch.storage", "_load_from_bytes"), ("torch", "Tensor")]
)


class _Refused(Exception):
    """Raised inside the unpickler for a name (or use) it will not admit; its one arg says what."""


class _Unsafe(Exception):
    """Raised inside the unpickler for a file that would cost more than a frame can; its one arg is the sentence."""


def _size(nbytes: int) -> str:
    unit, scale = next((u, s) for u, s in (("GiB", 2**30), ("MiB", 2**20), ("bytes", 1)) if nbytes >= s or s == 1)
    return f"{nbytes / scale:.1f} {unit}" if scale > 1 else f"{nbytes:,} bytes"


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


def _latin1_encode(obj: Any, encoding: Any = "utf-8", errors: str = "strict") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it: ``encode(str, 'latin1')`` -> bytes."""
    shown = repr(encoding[:40]) if isinstance(encoding, str) else a_or_an(type(encoding).__name__)  # never long
    if not isinstance(obj, str) or shown.lower().replace("-", "") not in ("'latin1'", "'iso88591'"):
        raise _Refused(f"_codecs.encode with encoding {shown}")
    return obj.encode("latin1")


def _index(value: Any) -> int | None:
    try:
        return operator.index(value)
    except TypeError:
        return None


def _dims(shape: Any) -> tuple[int, ...]:
    """A declared array shape as ints, so its size is known before numpy allocates it."""
    shape = (shape,) if _index(shape) is not None else shape
    dims = [_index(d) for d in shape] if isinstance(shape, (tuple, list)) and len(shape) <= 64 else [None]
    checked = tuple(d for d in dims if d is not None and d >= 0)
    if len(checked) != len(dims):
        raise _Unsafe("declares a numpy array shape that is not a tuple of non-negative integers")
    return checked


def _plain_dtype(value: Any) -> np.dtype:
    """``value`` as a dtype without fields or subarrays: FrankMocap writes none, and they hide what arrays allocate."""
    if not isinstance(value, (np.dtype, str, bytes)):
        raise _Refused(f"a numpy dtype described by {a_or_an(type(value).__name__)}")
    dtype = value if isinstance(value, np.dtype) else _np_dtype(value)
    if dtype.fields is not None or dtype.subdtype is not None:
        raise _Refused("a structured or subarray numpy dtype")
    return dtype


def _np_dtype(value: str | bytes, *args: Any) -> np.dtype:
    """``np.dtype(value, *args)``: numpy takes a name as bytes too (Python 2 pickles carry those)."""
    return np.dtype(value, *args)  # type: ignore[arg-type]  # numpy's stubs say str only; it accepts bytes


def _copy_count(value: Any, buffer: bool) -> int:
    """How many items a constructor copies out of ``value``; for ``bytes``/``bytearray``, how many bytes it takes."""
    if buffer and _index(value) is not None:  # bytes(n) is n zeros, np.int64 included
        return max(operator.index(value), 0)
    if isinstance(value, np.ndarray):
        return value.nbytes if buffer else value.size
    count = len(value) if isinstance(value, (str, bytes, bytearray, list, tuple, dict, set, frozenset)) else 0
    return 4 * count if buffer and isinstance(value, str) else count


class _OpcodeBudget(dict):
    """An opcode table that counts its lookups (one an opcode) up to the cap, and runs :func:`_check_items` first."""

    left = MAX_OPCODES
    owner: Any = None

    def __getitem__(self, key: int) -> Callable:
        self.left -= 1
        if self.left < 0:
            raise _Unsafe(f"has more than {MAX_OPCODES:,} pickle opcodes (a FrankMocap frame file has a few thousand)")
        if key in _ITEM_OPCODES:
            _check_items(self.owner, key)
        try:
            return dict.__getitem__(self, key)
        except KeyError:
            raise pickle.UnpicklingError(f"invalid load key, {bytes([key])!r}") from None


def _whole_line(line: bytes) -> bytes:  # a text opcode's argument cut short by the end of the data is truncation
    if not line.endswith(b"\n"):
        raise pickle.UnpicklingError("pickle data was truncated")
    return line


_ITEM_OPCODES = frozenset(op[0] for op in (pickle.SETITEM, pickle.SETITEMS, pickle.ADDITEMS, pickle.FROZENSET))


def _cheap(key: Any) -> bool:  # hashed at once: str and bytes cache their hash, and an int is kept short
    return isinstance(key, (str, bytes, float, complex, type(None))) or isinstance(key, int) and key.bit_length() <= 64


def _check_items(u: Any, op: int) -> None:
    """Items are set on dicts only: ``array[index] = list`` would have numpy convert a shared-reference list."""
    if op == pickle.SETITEM[0]:
        target, keys = (u.stack[-3] if len(u.stack) >= 3 else {}), u.stack[-2:-1]
    elif op == pickle.SETITEMS[0]:
        target, keys = (u.metastack[-1][-1] if u.metastack and u.metastack[-1] else {}), u.stack[::2]
    else:  # ADDITEMS, FROZENSET: the items since the mark
        target, keys = {}, u.stack
    if not isinstance(target, dict):
        raise _Refused(f"item assignment into {a_or_an(type(target).__name__)}")
    _check_keys(keys)


def _check_keys(keys: Any) -> None:
    """Dict keys and set items are cheap to hash, or short tuples of such: a tuple's hash walks all of it, each time,
    and a few opcodes of nested tuples that share their parts stand for more items than hashing ends in hours."""
    for k in keys:
        if not (_cheap(k) or isinstance(k, tuple) and len(k) <= 8 and all(_cheap(x) for x in k)):
            raise _Unsafe("has dict keys or set items that are slow to hash (nested or long tuples, or huge ints)")


def _ndarray_called(*args: Any, **kwargs: Any) -> None:  # numpy.ndarray: numpy's pickles only pass it on
    raise _Refused("numpy.ndarray called directly")


_Resolver = Callable[["RestrictedUnpickler"], Any]  # what an admitted name resolves to, for one unpickler


def _answer(value: Any) -> _Resolver:
    """A resolver that answers ``value`` whichever unpickler asks."""
    return lambda u: value


def _counted_by(ctor: Callable) -> _Resolver:
    """A resolver that answers ``ctor`` charged to the asking unpickler's budget (``RestrictedUnpickler.counted``)."""
    return lambda u: u.counted(ctor)


def _resolver_table() -> dict[tuple[str, str], _Resolver]:
    table: dict[tuple[str, str], _Resolver] = {
        ("collections", "OrderedDict"): lambda u: u.counted(OrderedDict),
        ("numpy", "ndarray"): lambda u: _ndarray_called,
        ("numpy", "dtype"): lambda u: u.dtype,
        ("_codecs", "encode"): lambda u: _latin1_encode,
    }
    for pkg in ("numpy.core", "numpy._core"):
        table[(f"{pkg}.multiarray", "_reconstruct")] = lambda u: u.reconstruct
        # scalar(dtype, data) takes only a dtype (which the checks made plain) and copies only the data it is given
        table[(f"{pkg}.multiarray", "scalar")] = lambda u: _numpy_module("multiarray").scalar
        table[(f"{pkg}.numeric", "_frombuffer")] = lambda u: u.frombuffer
    for ctor in (dict, list, tuple, set, frozenset, bytes, bytearray):
        table[("builtins", ctor.__name__)] = _counted_by(ctor)
    table[("builtins", "str")] = _answer(_text)
    for scalar in (int, float, complex, bool):  # their conversions are bounded (int from text: 4300 digits)
        table[("builtins", scalar.__name__)] = _answer(scalar)
    for key in TORCH_TENSOR_NAMES:
        table[key] = _answer(UnloadedTorchTensor if key == ("torch", "Tensor") else _unloaded_torch_tensor)
    return table


def _text(*args: Any) -> str:
    """``builtins.str`` for text, bytes and numbers only: ``str(list)`` would spell out a shared-reference list."""
    if args and not isinstance(args[0], (str, bytes, bytearray, int, float, complex)):
        raise _Refused(f"builtins.str of {a_or_an(type(args[0]).__name__)}")
    return str(*args)


class RestrictedUnpickler(pickle._Unpickler):
    """An unpickler that resolves only the names FrankMocap outputs are made of, within a memory budget.
    Pure-Python (``pickle._Unpickler``) so that each step can be checked before it allocates (see the module doc)."""

    dispatch: ClassVar[dict[int, Callable[[Any], None]]] = dict(pickle._Unpickler.dispatch)

    # The pure-Python unpickler's working state and reader methods, which typeshed leaves undeclared.
    stack: list[Any]
    metastack: list[list[Any]]
    read: Callable[[int], bytes]
    readinto: Callable[[bytearray], int]
    append: Callable[[Any], None]

    def __init__(self, file: Any, *, encoding: str = "latin1"):
        super().__init__(file, encoding=encoding)
        budget = _OpcodeBudget(type(self).dispatch)
        budget.owner = self
        # Per instance on purpose (the opcode count is this file's): typeshed declares the table a ClassVar.
        self.dispatch = budget  # type: ignore[misc]
        self.bytes_left = MAX_FRAME_BYTES
        self._file_readline = lambda: _whole_line(file.readline())

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names (__builtin__.set ...): the stock find_class maps them; so do we.
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        elif module in _compat_pickle.IMPORT_MAPPING:
            module = _compat_pickle.IMPORT_MAPPING[module]
        resolve = _RESOLVERS.get((module, name))
        if resolve is None:
            raise _Refused(f"{module}.{name}")
        return resolve(self)

    def persistent_load(self, pid: Any) -> Any:
        raise _Refused("a persistent object id")

    def charge(self, nbytes: int, what: Callable[[], str]) -> None:
        """Count what is about to be allocated against the file's budget, and stop before it is (``what`` says what
        it is, formatted only then: a dtype's name takes longer to spell than an array to check)."""
        self.bytes_left -= nbytes
        if self.bytes_left < 0:
            cap = f"the {_size(MAX_FRAME_BYTES)} of arrays and buffers one frame file may hold"
            past = "beyond" if nbytes > MAX_FRAME_BYTES else "which with what came before takes it past"
            raise _Unsafe(f"declares {what()} ({_size(nbytes)}), {past} {cap}, so it is not loaded")

    def charge_array(self, dims: tuple[int, ...], dtype: np.dtype) -> None:
        count = math.prod(dims)  # at least a byte an element: a zero-size dtype would still cost its count
        self.charge(max(count * dtype.itemsize, count), lambda: f"a numpy array of {count:,} {dtype} elements")

    # The admitted callables that allocate, each checked first.
    def reconstruct(self, subtype: Any, shape: Any, typecode: Any) -> np.ndarray:
        if subtype is not _ndarray_called:
            raise _Refused(f"numpy's _reconstruct of {a_or_an(type(subtype).__name__)}")
        dims, dtype = _dims(shape), _plain_dtype(typecode)
        self.charge_array(dims, dtype)
        return _numpy_module("multiarray")._reconstruct(np.ndarray, dims, dtype)

    def frombuffer(self, buf: Any, dtype: Any, shape: Any, order: str) -> np.ndarray:
        # A view of bytes the file carried, which numpy checks the shape against; the dtype could be a field list.
        return _numpy_module("numeric")._frombuffer(buf, _plain_dtype(dtype), _dims(shape), order)

    def dtype(self, value: Any, *args: Any) -> np.dtype:
        if not isinstance(value, (str, bytes)):  # a list would be parsed as fields, a shared one without end
            raise _Refused(f"numpy.dtype of {a_or_an(type(value).__name__)}")
        return _plain_dtype(_np_dtype(value, *args))

    def counted(self, ctor: Callable) -> Callable:
        """``ctor`` charged before it runs: ``bytes``/``bytearray`` for their size (``bytearray(2e9)`` is 32 bytes
        of pickle), containers for the items they copy (a few opcodes can copy one big container many times)."""
        buffer = ctor in (bytes, bytearray)

        def build(*args: Any, **kwargs: Any) -> Any:
            count = (_copy_count(args[0], buffer) if args else 0) + len(kwargs)
            if ctor in (set, frozenset, dict, OrderedDict) and args and isinstance(args[0], (list, tuple)):
                pairs = ctor in (dict, OrderedDict)  # dict([(key, value), ...]) hashes the first of each pair
                _check_keys(p[0] if pairs and isinstance(p, (list, tuple)) and p else p for p in args[0])
            what = f"{count:,} bytes in a {ctor.__name__}" if buffer else f"{a_or_an(ctor.__name__)} of {count:,} items"
            self.charge(count if buffer else count * _OBJECT_BYTES, lambda: what)
            return ctor(*args, **kwargs)

        return build

    # Opcodes that would allocate or convert what a file only declares.
    def load_build(self) -> None:
        """BUILD: an array's or dtype's ``__setstate__`` is checked first (numpy allocates the shape it is given,
        and crashes on an object array whose list is short); other states are charged for their items."""
        if len(self.stack) >= 2:
            inst, state = self.stack[-2], self.stack[-1]
            if isinstance(inst, np.ndarray):
                self._check_array_state(state)
            elif isinstance(inst, np.dtype) and isinstance(state, tuple) and any(x is not None for x in state[2:5]):
                raise _Refused("a structured or subarray numpy dtype")
            else:
                count = sum(_copy_count(p, False) for p in (state if isinstance(state, tuple) else (state,)))
                self.charge(count * _OBJECT_BYTES, lambda: f"object state of {count:,} items")
        super().load_build()  # type: ignore[misc]  # typeshed omits _Unpickler's load_* opcode methods

    def _check_array_state(self, state: Any) -> None:
        fields = state[1:] if isinstance(state, tuple) and len(state) == 5 else state
        if not (isinstance(fields, tuple) and len(fields) == 4 and isinstance(fields[1], np.dtype)):
            return  # not numpy's state layout: numpy refuses it without allocating
        dims, dtype = _dims(fields[0]), _plain_dtype(fields[1])
        self.charge_array(dims, dtype)
        if dtype.hasobject and not (isinstance(fields[3], list) and len(fields[3]) == math.prod(dims)):
            raise _Unsafe("has a numpy object array whose items do not match its shape (numpy would crash on it)")

    def load_bytearray8(self) -> None:
        """BYTEARRAY8 (protocol 5): charged before the pure-Python unpickler allocates the size it declares."""
        (size,) = struct.unpack("<Q", self.read(8))
        self.charge(size, lambda: f"{size:,} bytes in a bytearray")
        data = bytearray(size)
        if self.readinto(data) != size:
            raise pickle.UnpicklingError("pickle data was truncated")
        self.append(data)

    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.BYTEARRAY8[0]] = load_bytearray8


_RESOLVERS = _resolver_table()


def loads_pickle(data: bytes, path: str | Path | None = None) -> object:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`; ``path`` names it in errors."""
    try:
        return RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except _Refused as err:
        never = "which a FrankMocap output never contains; refusing to run code from a pickle"
        raise InputError(path, f"tries to load {err.args[0]}, {never}") from None
    except _Unsafe as err:
        raise InputError(path, err.args[0]) from None
    except Exception as err:  # any malformed stream: EOFError, UnpicklingError, ValueError, ...
        text = err.args[0] if err.args and isinstance(err.args[0], str) else ""  # str(err) could repr a huge arg
        detail = text.strip().rstrip(".")[:200] or "no detail"
        raise InputError(path, f"is truncated or not a pickle ({type(err).__name__}: {detail})") from None


def _check_file(path: str | Path, info: os.stat_result) -> None:
    """Refuse from its stat alone what is no regular file (a FIFO blocks a read forever, a link to /dev/zero
    never ends) or too big to be a frame (a huge or sparse file would fill memory)."""
    mode = info.st_mode
    if stat.S_ISDIR(mode):
        raise InputError(path, "is a folder, not a pickle file")
    if not stat.S_ISREG(mode):
        kind = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
        raise InputError(path, f"is {kind}, not a regular pickle file, so it is not opened")
    if info.st_size > MAX_FRAME_BYTES:
        limit = f"the {_size(MAX_FRAME_BYTES)} a FrankMocap frame file can be (real ones are about 1 MB a person)"
        raise InputError(path, f"is {_size(info.st_size)}, more than {limit}, so it is not read")


def read_frame_bytes(path: str | Path) -> bytes:
    """The bytes of one frame file, read only once its kind and size pass :func:`_check_file` (links followed).
    The open does not block, and what it opened is checked again (it could have been swapped) and read to its size."""
    try:
        _check_file(path, os.stat(path))
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        with os.fdopen(fd, "rb") as f:
            _check_file(path, info := os.fstat(f.fileno()))
            data = f.read(info.st_size + 1)
    except OSError as err:
        raise InputError(path, f"cannot be read ({err.strerror or err})") from None
    if len(data) > info.st_size:
        raise InputError(path, "grew while it was being read (is something still writing it?)")
    return data


def load_pickle(path: str | Path) -> object:
    """Read one pickle file, admitting only what FrankMocap outputs need (see the module doc).

    Raises :class:`InputError` naming ``path`` when it is no regular file, too big, unreadable, truncated or
    not a pickle, would take more memory than a frame can, or names anything outside the admitted set
    (nothing it names is ever called then)."""
    data = read_frame_bytes(path)
    if not data:
        raise InputError(path, "is truncated or not a pickle (the file is empty)")
    return loads_pickle(data, path)
