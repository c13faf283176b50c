"""Controllers of the visual level, in the paper's difference-equation form (§3.3, §4.2).

Every controller follows one contract, :class:`Controller`: ``step(error) -> command``
(the error seen at this T2 instant, m, in; the increment per T1 tick, m/tick, out, as a
Python ``float``), ``reset()`` (zero initial conditions), ``to_tf()`` (the controller as
a python-control ``TransferFunction``; for one with saturation, its linear part) and
``dt`` (the period it was designed for, s). :func:`as_controller` turns a gain, a
transfer function or such an object into a controller; the simulators, the batch mode
and :mod:`labkit.analysis` all take controllers through it.

Here: :class:`DifferenceEquation` (§3.3's form), :func:`proportional`, :class:`PolePlacement`
(eq. 2, from :func:`labkit.design.pole_placement`), :class:`SmithPredictor` and :class:`PID`
(python-control has no Smith predictor and no PID with anti-windup, so those two are
written here). Designing is :mod:`labkit.design`; checking a loop, :mod:`labkit.analysis`.

Sign convention: negative feedback, ``u = C(z)·e`` with ``e = r - y``; a closed loop
with plant ``P`` is ``control.feedback(C.to_tf() * P, 1)``.
"""

from labkit.controllers._base import DEFAULT_DT, MAX_ORDER, DifferenceEquation, PolePlacement, proportional
from labkit.controllers.pid import PID
from labkit.controllers.protocol import Controller, as_controller, retimed
from labkit.controllers.smith import MAX_DELAY_SAMPLES, SmithPredictor

__all__ = [
    "Controller",
    "as_controller",
    "retimed",
    "DifferenceEquation",
    "proportional",
    "PolePlacement",
    "SmithPredictor",
    "PID",
]
