"""Checks of scalar arguments, shared by the modules, with messages that say what is wrong."""

from __future__ import annotations

import math
from numbers import Real


def is_number(value) -> bool:
    """Whether ``value`` is a real number (numpy scalars included, bools excluded)."""
    return isinstance(value, Real) and not isinstance(value, bool)


def number(name: str, value, *, minimum: float | None = None, strict: bool = False,
           unit: str = "", allow_none: bool = False) -> float | None:
    """Return ``value`` as a finite float, or raise.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        What the caller passed.
    minimum : float, optional
        Lower bound.
    strict : bool
        The value must exceed ``minimum`` (not equal it).
    unit : str
        Unit named in the message (e.g. ``"s"``).
    allow_none : bool
        Let ``None`` through (meaning "not set").

    Returns
    -------
    float or None

    Raises
    ------
    TypeError
        If ``value`` is not a real number (a bool or a string is refused).
    ValueError
        If it is NaN, infinite or below ``minimum``.
    """
    if value is None and allow_none:
        return None
    if not is_number(value):
        raise TypeError(f"{name} must be a number{' of ' + unit if unit else ''}, got {value!r}")
    v = float(value)
    suffix = f" {unit}" if unit else ""
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (v < minimum or (strict and v == minimum)):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be {rel} {minimum:g}{suffix}, got {value!r}")
    return v
