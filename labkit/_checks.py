"""labkit's one argument-checking policy, used by every public function.

* A value of the wrong **type** raises :class:`TypeError` (a string where a number is
  expected, a bool where a count is expected, a float such as ``5.0`` where an integer
  is expected, a complex number anywhere: nothing is converted silently).
* A value of the right type that is **out of range** (NaN, infinite, negative, too
  large, the wrong shape) raises :class:`ValueError`.

Each message names the argument, its unit and what was given, for example
``duration must be > 0 s, got -1.0``. Limits on the work a call may do (ticks,
samples, grid sizes) are checked the same way and the message states the limit.
"""

from __future__ import annotations

import math
from numbers import Integral, Number, Real

import numpy as np

#: The two polarities of a spot: black spots on white paper, or white spots on black.
POLARITIES = ("dark", "bright")


def is_number(value) -> bool:
    """Whether ``value`` is a real number (numpy scalars included, bools excluded)."""
    if type(value) is float or type(value) is int:  # the common case, without the ABC check
        return True
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _kind(unit: str, what: str = "a number") -> str:
    return f"{what} in {unit}" if unit else what


def _got(value) -> str:
    try:
        text = repr(value)
    except ValueError:  # an int too long for Python's int-to-str limit
        text = f"<int of {value.bit_length()} bits>"
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})" if not is_number(value) else text


def number(name: str, value, *, minimum: float | None = None, maximum: float | None = None,
           strict: bool = False, unit: str = "", allow_none: bool = False) -> float | None:
    """Return ``value`` as a finite float, or raise.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        What the caller passed.
    minimum, maximum : float, optional
        Bounds (inclusive, unless ``strict`` for the minimum).
    strict : bool
        The value must exceed ``minimum`` (not equal it).
    unit : str
        Unit named in the message (e.g. ``"s"``); empty for a dimensionless value.
    allow_none : bool
        Let ``None`` through (meaning "not set").

    Returns
    -------
    float or None

    Raises
    ------
    TypeError
        If ``value`` is not a real number (a bool, a string or a complex is refused).
    ValueError
        If it is NaN, infinite or outside the bounds.
    """
    if value is None and allow_none:
        return None
    if not is_number(value):
        raise TypeError(f"{name} must be {_kind(unit)}, got {_got(value)}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond float's range
        raise ValueError(f"{name} must be finite ({_kind(unit)}), got {_got(value)}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite ({_kind(unit)}), got {value!r}")
    if minimum is not None and (v < minimum or (strict and v == minimum)):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be {rel} {minimum:g}{_unit(unit)}, got {value!r}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}{_unit(unit)}, got {value!r}")
    return v


def integer(name: str, value, *, minimum: int | None = None, maximum: int | None = None,
            unit: str = "", allow_none: bool = False) -> int | None:
    """Return ``value`` as an ``int``, or raise.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (a bool, or a float such as ``5.0``, is refused).
    ValueError
        If it lies outside ``minimum … maximum``.
    """
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral):
        raise TypeError(f"{name} must be {_kind(unit, 'an integer')}, got {_got(value)}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}{_unit(unit)}, got {value!r}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}{_unit(unit)}, got {value!r}")
    return v


def flag(name: str, value) -> bool:
    """Return ``value`` if it is a bool (numpy's included), or raise :class:`TypeError`."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {_got(value)}")
    return bool(value)


def choice(name: str, value, options) -> str:
    """Return ``value`` if it is one of the strings ``options``, or raise.

    Raises
    ------
    TypeError
        If ``value`` is not a string.
    ValueError
        If it is not one of ``options``.
    """
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {sorted(options)}, got {_got(value)}")
    if value not in options:
        raise ValueError(f"{name} must be one of {sorted(options)}, got {value!r}")
    return value


def real_array(name: str, value, *, ndim: int | None = 1, unit: str = "", minimum: float | None = None,
               strict: bool = False, nonempty: bool = True, max_size: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array of finite numbers, or raise.

    Parameters
    ----------
    name, unit : str
        For the messages.
    value : array_like
        Numbers: a scalar, a sequence or an array (no strings, bools or complex).
    ndim : int, optional
        Required number of dimensions after ``np.atleast_1d`` (``None``: any).
    minimum : float, optional
        Lower bound for every element (``strict``: exclusive).
    nonempty : bool
        Refuse an empty array.
    max_size : int, optional
        Largest number of elements accepted (a bound on the work done with them).

    Raises
    ------
    TypeError
        If an element is not a real number.
    ValueError
        If the shape is wrong, an element is NaN, infinite or below ``minimum``, or the
        array is empty or larger than ``max_size``.
    """
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must hold numbers ({_kind(unit)}), got {_got(value)}")
    try:
        arr = np.atleast_1d(np.asarray(value))
    except (TypeError, ValueError) as exc:  # ragged nesting and the like
        raise ValueError(f"{name} must be an array of numbers ({_kind(unit)}): {exc}") from None
    if arr.size and (arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer)
                                                or np.issubdtype(arr.dtype, np.floating))):
        raise TypeError(f"{name} must hold real numbers ({_kind(unit)}), got {arr.dtype} values "
                        f"such as {arr.flat[0]!r}")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if nonempty and arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if max_size is not None and arr.size > max_size:
        raise ValueError(f"{name} may hold at most {max_size:,} values, got {arr.size:,}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite ({_kind(unit)}), got a NaN or infinite value")
    if minimum is not None:
        bad = arr <= minimum if strict else arr < minimum
        if np.any(bad):
            rel = ">" if strict else ">="
            raise ValueError(f"{name} must be {rel} {minimum:g}{_unit(unit)} everywhere, "
                             f"got {arr[bad].flat[0]!r}")
    return arr


def integer_array(name: str, value, *, minimum: int | None = None, maximum: int | None = None) -> np.ndarray:
    """Return ``value`` as a 1-D int array, or raise (like :func:`real_array`, integers only)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must hold integers, got {_got(value)}")
    try:
        arr = np.atleast_1d(np.asarray(value))
    except (TypeError, ValueError, OverflowError) as exc:  # ragged nesting and the like
        raise ValueError(f"{name} must be an integer or a non-empty 1-D array of them: {exc}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be an integer or a non-empty 1-D array of them, got shape {arr.shape}")
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name} must hold integers, got {arr.dtype} values such as {arr.flat[0]!r}")
    _no_bools(name, value, "")
    if minimum is not None and np.any(arr < minimum):
        raise ValueError(f"{name} must be >= {minimum} everywhere, got {arr.min()}")
    if maximum is not None and np.any(arr > maximum):
        raise ValueError(f"{name} must be <= {maximum} everywhere, got {arr.max()}")
    return arr.astype(int)


def work(name: str, amount: float, limit: float, what: str, hint: str = "") -> None:
    """Refuse a call whose ``amount`` of work exceeds ``limit``, stating the limit.

    Raises
    ------
    ValueError
        ``"{name} asks for {amount} {what}; labkit's limit is {limit}"``.
    """
    if not amount <= limit:
        raise ValueError(
            f"{name} asks for {_count(amount)} {what}; the limit is {_count(limit)}{'; ' + hint if hint else ''}"
        )


def _count(x) -> str:
    # an int of any size, exactly (float formatting overflows beyond 1e308)
    return f"{x:,}" if isinstance(x, Integral) else f"{x:,.0f}"


def discrete_siso(sys, name: str = "system"):
    """Return ``sys`` as a discrete SISO ``control.TransferFunction`` with a numeric ``dt``.

    The one input check for plants, controllers and closed loops.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
    name : str
        What it is, for the messages (``"plant"``, ``"the closed loop"``…).

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    TypeError
        If ``sys`` is not a python-control system.
    ValueError
        If it is not SISO, not discrete with a numeric sampling period in s (``dt=True``,
        "discrete, period unspecified", is refused), or has non-finite coefficients.
    """
    import control

    if isinstance(sys, control.StateSpace):
        sys = control.tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise TypeError(f"{name} must be a python-control TransferFunction, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"{name} must be SISO, got {sys.ninputs} inputs and {sys.noutputs} outputs")
    if not control.isdtime(sys, strict=True) or sys.dt is True or not is_number(sys.dt):
        raise ValueError(
            f"{name} must be a discrete-time system with a numeric dt in s; got dt = {sys.dt!r} "
            "(discretise it first, e.g. control.sample_system(G, Ts), or give the period)"
        )
    for part in (sys.num[0][0], sys.den[0][0]):
        coeffs = np.asarray(part)
        if np.iscomplexobj(coeffs) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"{name} must have finite real coefficients, got {coeffs.tolist()!r}")
    return sys


# --- images (labkit.vision) ----------------------------------------------------------


def image(value) -> np.ndarray:
    """The image as a C-contiguous 2-D uint8 array, or a clear error."""
    if not isinstance(value, np.ndarray):
        raise TypeError(f"image must be a numpy array, got {type(value).__name__}")
    if value.dtype != np.uint8:
        raise TypeError(
            f"image must be 8-bit grey (dtype uint8), got {value.dtype}; convert it, e.g. "
            "np.clip(img, 0, 255).astype(np.uint8), or cv2.cvtColor for a colour image"
        )
    if value.ndim != 2:
        hint = " (a colour image? convert it with cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))" if value.ndim == 3 else ""
        raise ValueError(f"image must be 2-D (height, width), got shape {value.shape}{hint}")
    if value.size == 0:
        raise ValueError(f"image is empty (shape {value.shape})")
    return np.ascontiguousarray(value)


def polarity(value) -> bool:
    """True for dark spots (``"dark"``), False for bright ones (``"bright"``)."""
    return choice("polarity", value, POLARITIES) == "dark"


def grid_shape(value) -> tuple[int, int]:
    """``(rows, cols)`` of a dot grid, each an integer >= 2."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"shape must be (rows, cols), got {_got(value)}")
    try:
        rows, cols = value
    except (TypeError, ValueError):
        raise TypeError(f"shape must be a pair (rows, cols), got {_got(value)}") from None
    rows = integer("shape rows", rows)
    cols = integer("shape cols", cols)
    if rows < 2 or cols < 2:
        raise ValueError(f"a grid needs at least 2 rows and 2 columns, got {rows}x{cols}")
    return rows, cols


# --- arrays of any shape, points, objects ---------------------------------------------


def _no_bools(name: str, value, unit: str) -> None:
    # numpy turns a list such as [True, 2] into integers: look at the elements themselves.
    if isinstance(value, (list, tuple)):
        if all(type(item) in (float, int) for item in value):
            return  # the common case, a flat list of plain numbers
        try:
            items = np.asarray(value, dtype=object).ravel()
        except (TypeError, ValueError):
            return  # ragged: refused by the caller
        for item in items:
            if isinstance(item, (bool, np.bool_)):
                raise TypeError(f"{name} must hold numbers ({_kind(unit)}), not True or False, got {_got(value)}")


_KINDS = {"U": "strings", "S": "bytes", "b": "bools", "c": "complex numbers", "O": "objects", "M": "dates",
          "m": "durations", "V": "records"}


def _elements(arr: np.ndarray) -> str:
    """What an array holds, in words, with its first element: ``strings such as 'a'``."""
    first = arr.flat[0]
    first = first.item() if isinstance(first, np.generic) else first
    return f"{_KINDS.get(arr.dtype.kind, str(arr.dtype))} such as {_got(first)}"


def real_values(name: str, value, *, unit: str = "", allow_nan: bool = False, allow_inf: bool = False,
                max_size: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array of its own shape (a number gives a 0-d array), or raise.

    Like :func:`real_array`, without a required shape: for functions that keep the
    shape of what they are given.

    Parameters
    ----------
    name, unit : str
        For the messages.
    value : array_like
        A real number or a (nested) sequence or array of them: no strings, bools,
        complex numbers or ``None``.
    allow_nan : bool
        Let NaN through (a value not known).
    allow_inf : bool
        Let ±inf through.
    max_size : int, optional
        Largest number of elements accepted (checked on a sequence's length before it
        is converted, so that a huge one is refused quickly).

    Returns
    -------
    numpy.ndarray of float64

    Raises
    ------
    TypeError
        If an element is not a real number.
    ValueError
        If the nesting is ragged, an element is NaN or infinite (unless allowed) or too
        large for a float, or there are more than ``max_size`` elements.
    """
    if type(value) is np.ndarray and value.dtype.kind in "fiu":
        arr = value  # the common case, an array of numbers: straight to the size and finiteness
    else:
        arr = _convert(name, value, unit, max_size)
    if max_size is not None and arr.size > max_size:
        raise ValueError(f"{name} may hold at most {max_size:,} values, got {arr.size:,}")
    arr = arr.astype(float) if arr.size else np.zeros(arr.shape)  # (an empty array of any dtype)
    if not (allow_nan and allow_inf) and not np.isfinite(arr).all():
        bad = ~np.isfinite(arr)
        if allow_nan:
            bad &= ~np.isnan(arr)
        if allow_inf:
            bad &= ~np.isinf(arr)
        if bad.any():
            allowed = " (NaN allowed)" if allow_nan else " (inf allowed)" if allow_inf else ""
            raise ValueError(f"{name} must be finite{allowed} ({_kind(unit)}), got {float(arr[bad].flat[0])!r}")
    return arr


def _length_at_most(name: str, value, limit: int | None, what: str) -> None:
    """Refuse a sequence longer than ``limit`` before converting it (a huge one quickly)."""
    if limit is not None and not isinstance(value, np.ndarray) and hasattr(value, "__len__"):
        try:
            length = len(value)
        except TypeError:
            length = 0
        if length > limit:
            raise ValueError(f"{name} may hold at most {limit:,} {what}, got {length:,}")


def _convert(name: str, value, unit: str, max_size: int | None) -> np.ndarray:
    """``value`` as an array of numbers (any dtype), for :func:`real_values`, or raise."""
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{name} must hold numbers ({_kind(unit)}), got {_got(value)}")
    _length_at_most(name, value, max_size, "values")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:  # ragged nesting and the like
        raise ValueError(f"{name} must be an array of numbers ({_kind(unit)}): {exc}") from None
    if arr.dtype == object and arr.size and all(is_number(v) for v in arr.flat):
        # Python ints beyond int64 (numpy keeps them as objects)
        try:
            arr = arr.astype(float)
        except OverflowError:
            raise ValueError(f"{name} holds a number too large for a float ({_kind(unit)})") from None
    if arr.size and arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must hold real numbers ({_kind(unit)}), got {_elements(arr)}")
    _no_bools(name, value, unit)
    return arr


def points(name: str, value, *, dim: int = 2, count: int | None = None, unit: str = "px",
           single: bool = False, allow_nan: bool = False, max_count: int | None = None) -> np.ndarray:
    """Return ``value`` as an ``(N, dim)`` float array of points, or raise.

    Parameters
    ----------
    name, unit : str
        For the messages.
    value : array_like, shape (N, dim)
        The points' coordinates (real numbers).
    dim : int
        Coordinates per point.
    count : int, optional
        Required number of points.
    single : bool
        Also accept one point of shape ``(dim,)`` (returned as ``(1, dim)``).
    allow_nan : bool
        Let NaN through (a point not known); ±inf is still refused.
    max_count : int, optional
        Largest number of points accepted (a bound on the work done with them).

    Returns
    -------
    numpy.ndarray, shape (N, dim)

    Raises
    ------
    TypeError
        If a coordinate is not a real number.
    ValueError
        If the shape is wrong, or a coordinate is not finite (the message names the
        first rows that are not).
    """
    _length_at_most(name, value, max_count, "points")
    arr = real_values(name, value, unit=unit, allow_nan=True, allow_inf=True)
    if max_count is not None and arr.ndim == 2 and arr.shape[0] > max_count:
        raise ValueError(f"{name} may hold at most {max_count:,} points, got {arr.shape[0]:,}")
    if single and arr.shape == (dim,):
        arr = arr[None, :]
    want = f"({'N' if count is None else count}, {dim})"
    if arr.ndim != 2 or arr.shape[1] != dim or (count is not None and arr.shape[0] != count):
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    bad = np.isinf(arr).any(axis=1) if allow_nan else ~np.isfinite(arr).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)[:5].tolist()
        what = "inf" if allow_nan else "NaN or inf"
        raise ValueError(f"{name} must be finite ({_kind(unit)}); rows {rows} hold {what}")
    return arr


def complex_array(name: str, value, *, unit: str = "", nonempty: bool = False,
                  max_size: int | None = None) -> np.ndarray:
    """Return ``value`` as a 1-D complex array of finite numbers, or raise.

    Parameters
    ----------
    name, unit : str
        For the messages.
    value : array_like
        A number or a 1-D sequence of real or complex numbers (no strings or bools).
    nonempty : bool
        Refuse an empty sequence.
    max_size : int, optional
        Largest number of elements accepted.

    Returns
    -------
    numpy.ndarray of complex128, shape (k,)

    Raises
    ------
    TypeError
        If an element is not a number.
    ValueError
        If the array is not 1-D, is empty (when refused), too long, or holds a NaN or
        infinite value.
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{name} must hold numbers ({_kind(unit)}), got {_got(value)}")
    _length_at_most(name, value, max_size, "values")
    try:
        arr = np.atleast_1d(np.asarray(value))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be an array of numbers ({_kind(unit)}): {exc}") from None
    if arr.dtype == object and arr.size and all(isinstance(v, Number) and not isinstance(v, (bool, np.bool_))
                                                 for v in arr.flat):
        try:
            arr = arr.astype(complex)
        except (OverflowError, TypeError):
            raise ValueError(f"{name} holds a number too large for a float ({_kind(unit)})") from None
    if arr.size and (arr.dtype == bool or not (np.issubdtype(arr.dtype, np.number))):
        raise TypeError(f"{name} must hold numbers ({_kind(unit)}), got {_elements(arr)}")
    _no_bools(name, value, unit)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if nonempty and arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if max_size is not None and arr.size > max_size:
        raise ValueError(f"{name} may hold at most {max_size:,} values, got {arr.size:,}")
    arr = arr.astype(complex) if arr.size else np.zeros(arr.shape, complex)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite ({_kind(unit)}), got a NaN or infinite value")
    return arr


def instance(name: str, value, types, what: str, *, allow_none: bool = False):
    """Return ``value`` if it is an instance of ``types``, or raise :class:`TypeError`.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        What the caller passed.
    types : type or tuple of type
        The accepted types.
    what : str
        What is expected, in words (``"a labkit.vision.Camera"``).
    allow_none : bool
        Let ``None`` through (meaning "not set").

    Returns
    -------
    object
        ``value``, unchanged.

    Raises
    ------
    TypeError
        If ``value`` is not an instance of ``types``.
    """
    if value is None and allow_none:
        return None
    if not isinstance(value, types):
        raise TypeError(f"{name} must be {what}, got {_got(value)}")
    return value


def byte_data(name: str, value):
    """``value`` if it is bytes-like (bytes, bytearray, memoryview); else :class:`TypeError` naming ``name``."""
    return instance(name, value, (bytes, bytearray, memoryview), "bytes")


def text(name: str, value, *, allow_none: bool = False) -> str | None:
    """Return ``value`` if it is a string, or raise :class:`TypeError`.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        What the caller passed.
    allow_none : bool
        Let ``None`` through (meaning "not set").

    Returns
    -------
    str or None

    Raises
    ------
    TypeError
        If ``value`` is not a string.
    """
    return instance(name, value, str, "a string", allow_none=allow_none)
