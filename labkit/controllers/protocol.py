"""The controller contract: what labkit takes as a controller, and the two conversions.

:class:`Controller` (``step``, ``reset``, ``to_tf``, ``dt``), :func:`as_controller` (a gain,
a transfer function or a controller, to a controller) and :func:`retimed`. Import them
from :mod:`labkit.controllers`.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import control

from labkit._checks import is_number
from labkit.controllers._base import DEFAULT_DT, DifferenceEquation, _period, proportional


@runtime_checkable
class Controller(Protocol):
    """What labkit takes as a controller of the visual level (see the module docstring)."""

    dt: float

    def step(self, error: float) -> float:
        """The command (m/tick) for the ``error`` (m) of this T2 instant."""
    def reset(self) -> None:
        """Forget the past."""
    def to_tf(self) -> control.TransferFunction:
        """The controller's linear part as a transfer function at ``dt``."""


def as_controller(controller, dt: float | None = None) -> Controller:
    """A controller of the contract, from a gain, a transfer function or a controller.

    Parameters
    ----------
    controller : float, control.TransferFunction or Controller
        A real number is a proportional gain, (m/tick)/m; a discrete SISO transfer
        function becomes its :class:`DifferenceEquation`; an object with ``step``,
        ``reset``, ``to_tf`` and a numeric ``dt`` is returned as it is.
    dt : float, optional
        The period the controller is to run at, s. A gain gets it (default
        :data:`DEFAULT_DT`); a controller that states another one is refused.

    Returns
    -------
    Controller

    Raises
    ------
    TypeError
        If ``controller`` is none of the above (a string, a complex, an object lacking one).
    ValueError
        If ``dt`` is not a positive number of seconds, or the controller was designed
        for another period (a design for another ``n`` would run at the wrong rate).
    """
    dt = None if dt is None else _period(dt)
    if is_number(controller):
        return proportional(controller, DEFAULT_DT if dt is None else dt)
    if isinstance(controller, (control.TransferFunction, control.StateSpace)):
        controller = DifferenceEquation.from_tf(controller)
    missing = [m for m in ("step", "reset", "to_tf") if not callable(getattr(controller, m, None))]
    own = getattr(controller, "dt", None)
    if missing or not is_number(own):
        lacks = ", ".join([f"{m}()" for m in missing] + ([] if is_number(own) else ["a numeric dt"]))
        raise TypeError(
            "controller must be a gain (a real number), a discrete transfer function or an "
            "object with step(error), reset(), to_tf() and dt (labkit.controllers); "
            f"got {type(controller).__name__}, which lacks {lacks}"
        )
    if dt is not None and not math.isclose(float(own), dt, rel_tol=1e-9):
        raise ValueError(
            f"the controller was designed for dt = {float(own):g} s but runs at {dt:g} s; "
            "design it for this period (for the visual level: T2 = n·T1 of this n)"
        )
    return controller


def retimed(controller, dt: float) -> "DifferenceEquation":
    """The same difference equation run at another period: what a linear controller
    designed for one ``n`` does when the loop runs at another. (The simulators refuse a
    controller whose ``dt`` is not their T2; this runs one there on purpose.)

    Parameters
    ----------
    controller : Controller or float
        A linear controller (or a gain), anything :func:`as_controller` takes.
    dt : float
        The new period, s.

    Returns
    -------
    DifferenceEquation

    Raises
    ------
    TypeError
        If ``controller`` is not a controller.
    ValueError
        If it is not linear, or ``dt`` is not a positive number of seconds.
    """
    c = as_controller(controller)
    if not getattr(c, "linear", False):
        raise ValueError(f"only a linear controller can be retimed, and {c!r} is not")
    de = c if isinstance(c, DifferenceEquation) else DifferenceEquation.from_tf(c.to_tf())
    return DifferenceEquation(de.b, de.a, dt)
