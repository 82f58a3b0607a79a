"""One rule for the numbers, flags and arrays of the public API (every entry point uses these checks).

* a real number is an int or float, Python's or NumPy's (np.float32, np.int64, ...), never a bool, a
  string, a complex number or anything else that merely converts to float;
* an integer is an int or a NumPy integer: never a float, not even an integral one such as 3.0 (a float
  where a count is meant is a mistake, and truncating 2.7 to 2 would hide it), never a bool;
* a flag is a bool (Python's or np.bool_), never 0/1, a string such as "no" or None;
* an array holds integers or floats (returned as C-contiguous float64): boolean, complex (the imaginary
  part would be dropped), string, object and other dtypes are rejected.

Everything else raises ValueError naming the parameter, the value and what was expected (docs/design.md §7:
every bad input is a ValueError, so that callers that stop on ValueError, such as the monitor, also stop on
these). The checks concern types and shapes only: ranges are the caller's, which knows the unit.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

REAL = "a real number (int or float, not bool)"
INTEGER = "an integer (int or NumPy integer, not bool or float)"
FLAG = "True or False"

# what an array of a rejected dtype kind holds, for the message
_HOLDS = {"b": "booleans", "c": "complex numbers (the imaginary part would be lost)", "O": "Python objects",
          "U": "strings", "S": "bytes", "M": "dates", "m": "time differences", "V": "records"}


def real(name: str, value, expected: str = REAL) -> float:
    """`value` as a float when it is a real number (see the module's rule), else ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r}: expected {expected}")
    try:
        return float(value)
    except OverflowError:   # an int beyond the float range (tomllib reads integers of any size)
        raise ValueError(f"{name} = {value!r}: expected {expected} within the range of a float") from None


def integer(name: str, value, expected: str = INTEGER) -> int:
    """`value` as an int when it is an int or a NumPy integer, else ValueError (floats included)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} = {value!r}: expected {expected}")
    return int(value)


def flag(name: str, value, expected: str = FLAG) -> bool:
    """`value` as a bool when it is one (Python's or np.bool_), else ValueError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} = {value!r}: expected {expected}")
    return bool(value)


def real_array(name: str, value, shape: Optional[Tuple[Optional[int], ...]] = None, count: Optional[int] = None,
               length: str = "L") -> np.ndarray:
    """`value` as a C-contiguous float64 array (no copy when it already is one).

    shape: None (any shape), or the expected shape with None for the free first length, named `length` in
    messages, which must equal `count` when given. An empty 1-D input ([]) is an empty array of that
    shape (no segments, an empty cloud); any other empty array must have the expected shape: a (0, 4)
    cloud is an error, not an empty cloud.
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise ValueError(f"{name} could not be read as an array of floats: {exc}") from None
    if arr.dtype.kind not in "iuf":
        holds = _HOLDS.get(arr.dtype.kind, "values that are not numbers")
        raise ValueError(f"{name} could not be read as an array of floats: it holds {holds} (dtype {arr.dtype}): "
                         f"expected integer or floating-point numbers")
    arr = np.asarray(arr, dtype=np.float64, order="C")  # unlike np.ascontiguousarray, keeps a 0-d input 0-d
    if shape is None:
        return arr
    if arr.shape == (0,) and len(shape) > 1 and shape[0] is None:
        arr = arr.reshape((0,) + tuple(shape[1:]))
    expected = tuple(length if s is None else s for s in shape)
    if arr.ndim != len(shape) or any(s is not None and arr.shape[i] != s for i, s in enumerate(shape)):
        raise ValueError(f"{name} has shape {arr.shape}: expected {expected}".replace("'", ""))
    if count is not None and arr.shape[0] != count:
        raise ValueError(f"{name} has {arr.shape[0]} rows: expected {count} (one per entry of the first array)")
    return arr
