"""The checks on the values of one FrankMocap frame file (:mod:`vidforecast.inputs.frankmocap`): each array
of the expected shape, numeric, finite and within bounds no real frame comes near, each number likewise. The
file is untrusted, so what fails is an :class:`InputError` naming it, and the frame is skipped."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from vidforecast.core.errors import InputError, a_or_an
from vidforecast.inputs.safe_pickle import UnloadedTorchTensor

# Bounds far beyond any real frame: past them its numbers overflow downstream or put the person where no
# camera sees (s <= 0 is behind it), and the frame is skipped with its sentence rather than forecast.
MAX_PX = 1e6  # boxes, crop corners and image joints, in pixels: over 100x an 8K frame
MAX_AA = 100.0  # one joint's axis-angle in radians (a rotation needs at most pi)
MAX_BETA = 1e3  # SMPL shape coefficients (real ones are within about 5)
MAX_CROP = 1e3  # the weak camera's tx, ty, in crop half-widths
SCALE_RANGE = (1e-3, 1e3)  # weak-perspective s: a 1.7 m body spans 0.002 to 2000 crop widths
RATIO_RANGE = (1e-4, 1e3)  # bbox_scale_ratio = 224 / crop side: a crop of 2.2 Mpx down to 0.2 px


def type_name(value: Any) -> str:
    if isinstance(value, UnloadedTorchTensor):
        return "a torch tensor"
    return f"{a_or_an(type(value).__name__)}"


def checked_array(path: Path, where: str, value: Any, shapes: tuple[tuple[int, ...], ...], dtype: type, limit: float):
    """``value`` as a finite numeric array of one of ``shapes`` within +-``limit``, in the shortest of them."""
    if isinstance(value, (list, tuple)):
        if not any(nested_fits(value, shape) for shape in shapes):
            want = " or ".join(str(s) for s in shapes)
            raise InputError(path, f"has {where} as a list that is not {want} numbers")
        value = np.asarray(value)
    if not isinstance(value, np.ndarray):
        raise InputError(path, f"has {type_name(value)} in {where} where a numeric array belongs")
    if value.dtype.kind not in "iuf":
        raise InputError(path, f"has {a_or_an(str(value.dtype))} array in {where} where a numeric array belongs")
    if value.shape not in shapes:
        want = " or ".join(str(s) for s in shapes)
        raise InputError(path, f"has {where} of shape {value.shape}, expected {want}")
    if value.dtype.kind == "f" and not np.isfinite(value).all():
        raise InputError(path, f"has NaN or infinite values in {where}")
    value = value.reshape(min(shapes, key=len)).astype(dtype)
    worst = float(np.abs(value.astype(np.float64)).max(initial=0.0))
    if worst > limit:
        raise InputError(path, f"has {where} values as large as {worst:.3g}, beyond the {limit:g} of any real frame")
    return value


def nested_fits(value: Any, shape: tuple[int, ...]) -> bool:
    """Whether nested lists ``value`` are exactly ``shape``, numbers at the leaves. Checked before ``np.asarray``:
    a pickle can share one list many times over, so a 2 KB list can stand for 10^9 numbers ("billion laughs");
    this walk stops at the first length that differs, so it visits at most the shape's few numbers."""
    if not shape:
        return isinstance(value, (int, float, np.generic))
    return isinstance(value, (list, tuple)) and len(value) == shape[0] and all(nested_fits(v, shape[1:]) for v in value)


def checked_scalar(path: Path, where: str, value: Any, bounds: tuple[float, float]) -> float:
    if isinstance(value, np.ndarray) and value.size == 1 and value.dtype.kind in "iuf":
        value = value.reshape(()).item()
    if isinstance(value, np.generic) and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, f"has {type_name(value)} in {where} where a number belongs")
    try:
        value = float(value)
    except OverflowError:  # an int past 1.8e308
        raise InputError(path, f"has a {where} too large for a float") from None
    if not np.isfinite(value):
        raise InputError(path, f"has a NaN or infinite {where}")
    if value <= 0:
        raise InputError(path, f"has a non-positive {where} ({value:g})")
    if not bounds[0] <= value <= bounds[1]:
        raise InputError(
            path, f"has a {where} of {value:.3g}, outside the {bounds[0]:g} to {bounds[1]:g} of any real frame"
        )
    return value
