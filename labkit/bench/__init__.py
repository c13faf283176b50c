"""``python -m labkit bench``: speed benchmarks, each against its reference peer.

A benchmark is a function registered with :func:`benchmark`; it measures labkit and
the reference library in the same run and returns :class:`Measurement` objects. Most
targets are ratios between the two, so a slower or faster machine moves both sides
alike; a target in absolute time (a tracking update within a fraction of T1) depends
on the machine. Targets are printed as information: ``python -m labkit bench`` exits
with status 1 on a missed target only when run with ``--check``.

Benchmarks live in their own modules of this package (``labkit.bench.sim``,
``labkit.bench.vision``, ...), listed in :data:`MODULES`.
"""

from __future__ import annotations

import importlib
import os
import time
from dataclasses import dataclass
from typing import Callable

__all__ = ["Measurement", "benchmark", "best_time", "run", "count_setting", "MODULES"]

#: Modules that register benchmarks when imported; a module that is not built yet is
#: simply not listed.
MODULES: list[str] = ["labkit.bench.sim", "labkit.bench.vision", "labkit.bench.alter", "labkit.bench.clutter",
                      "labkit.bench.pose", "labkit.bench.pbvs"]

_REGISTRY: dict[str, Callable[[], list["Measurement"]]] = {}


@dataclass(frozen=True)
class Measurement:
    """One printed line of a benchmark.

    Attributes
    ----------
    name : str
        What was measured.
    value : float
        The measured number, in ``unit``.
    unit : str
        Unit of ``value`` (``"x"`` for a ratio).
    target : str
        The target, as printed, e.g. ``">= 1000 x"``; empty for a plain reading.
    met : bool or None
        Whether ``value`` meets ``target``; ``None`` for a plain reading.
    """

    name: str
    value: float
    unit: str
    target: str = ""
    met: bool | None = None

    @classmethod
    def note(cls, text: str) -> "Measurement":
        """A line of text without a number (e.g. a peer that is not installed).

        Parameters
        ----------
        text : str
            The line.

        Returns
        -------
        Measurement

        Raises
        ------
        TypeError
            If ``text`` is not a string.
        """
        if not isinstance(text, str):
            raise TypeError(f"text must be a string, got {type(text).__name__}")
        return cls(text, float("nan"), "")

    def line(self) -> str:
        """The measurement as one printed line: name, value, unit, target and verdict."""
        if self.value != self.value:  # a note
            return f"  {self.name}"
        verdict = {True: "met", False: "NOT met", None: ""}[self.met]
        target = f"target {self.target}" if self.target else ""
        return f"  {self.name:<58s} {self.value:>12.4g} {self.unit:<10s} {target:<18s} {verdict}"


def benchmark(name: str):
    """Register a benchmark function under ``name`` (a decorator).

    Parameters
    ----------
    name : str
        What ``python -m labkit bench NAME`` calls it.

    Returns
    -------
    callable
        The decorator.

    Raises
    ------
    TypeError
        If ``name`` is not a string.
    ValueError
        If a benchmark of that name is registered twice.
    """
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")

    def register(func):
        if name in _REGISTRY:
            raise ValueError(f"benchmark {name!r} is registered twice")
        _REGISTRY[name] = func
        return func

    return register


def best_time(func: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Best wall-clock time of ``number`` calls of ``func``, over ``repeat`` tries, in s per call.

    Parameters
    ----------
    func : callable
        Called with no arguments.
    repeat : int
        Tries; the best is kept (the least disturbed by the rest of the machine).
    number : int
        Calls per try.

    Returns
    -------
    float
        s per call.

    Raises
    ------
    TypeError, ValueError
        If ``repeat`` or ``number`` is not a positive integer.
    """
    from labkit import _checks

    repeat = _checks.integer("repeat", repeat, minimum=1)
    number = _checks.integer("number", number, minimum=1)
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            func()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def count_setting(variable: str, default: int, minimum: int, maximum: int, what: str) -> int:
    """A benchmark's count from the environment variable ``variable``, else ``default``.

    Parameters
    ----------
    variable : str
        The variable's name.
    default : int
        The count when it is not set (or empty).
    minimum, maximum : int
        The counts it may give.
    what : str
        What is counted, plural ("cycles", "scenes"), for the message.

    Returns
    -------
    int

    Raises
    ------
    TypeError
        If ``variable`` or ``what`` is not a string, or a count not an integer.
    ValueError
        If the variable holds anything but a whole number from ``minimum`` to
        ``maximum``, or ``minimum > maximum``.
    """
    from labkit import _checks

    variable, what = _checks.text("variable", variable), _checks.text("what", what)
    minimum = _checks.integer("minimum", minimum)
    maximum = _checks.integer("maximum", maximum, minimum=minimum)
    default = _checks.integer("default", default, minimum=minimum, maximum=maximum)
    text = os.environ.get(variable, "").strip()
    if not text:
        return default
    try:
        count = int(text)
    except ValueError:
        raise ValueError(f"{variable} must be a whole number of {what}, {minimum} to {maximum}, got {text!r}") \
            from None
    if not minimum <= count <= maximum:
        raise ValueError(f"{variable} must be {minimum} to {maximum} {what}, got {count}")
    return count


def available() -> list[str]:
    """Names of the registered benchmarks (importing :data:`MODULES` first)."""
    for module in MODULES:
        importlib.import_module(module)
    return list(_REGISTRY)


def run(names: list[str] | None = None, out=print) -> list[Measurement]:
    """Run the named benchmarks (all when ``names`` is empty) and print their lines.

    Parameters
    ----------
    names : list of str, optional
        Benchmarks to run (default: all).
    out : callable
        Where each line goes (default :func:`print`).

    Returns
    -------
    list of Measurement

    Raises
    ------
    TypeError
        If ``names`` is not a list of strings.
    ValueError
        If a name is not a registered benchmark.
    """
    if names is not None and (not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names)):
        raise TypeError(f"names must be a list of benchmark names (strings), got {names!r}")
    known = available()
    names = names or known
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown benchmark(s) {unknown}; available: {known}")
    results = []
    for name in names:
        out(f"{name}:")
        for m in _REGISTRY[name]():
            out(m.line())
            results.append(m)
    return results
