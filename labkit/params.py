"""The constants of the paper, each with its unit and where it comes from.

Every number here is stated in the paper (section, equation or figure given in
``source``). Numbers the paper does not give (a lens gain, an image size, a speed
limit) are not here: they live next to their use, with the derivation or assumption
stated there.

Each constant is a :class:`Constant`, a ``float`` that also carries ``unit``,
``source`` and ``description``, so it computes like a number and documents itself::

    >>> from labkit import params
    >>> 5 * params.T1
    0.14
    >>> params.T1.unit, params.T1.source
    ('s', '§3.1')

The module is read-only: assigning to a constant raises ``AttributeError``.
"""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass

from labkit import _checks

__all__ = [
    "Constant",
    "T1",
    "ALTER_DELAY",
    "ARM_RISE_TIME",
    "TAU1",
    "TAU2",
    "N_MIN",
    "N_MAX",
    "N_EXPERIMENT",
    "VISION_DELAY_PERIODS",
    "K_VALIDATION",
    "K_BEST",
    "POLE_PLACEMENT_POLE",
    "POLE_PLACEMENT_MULTIPLICITY",
    "GRID_ROWS",
    "GRID_COLS",
    "GRID_SPOTS",
    "Row",
    "table",
]


def _texts(unit, source, description) -> None:
    for name, value in (("unit", unit), ("source", source), ("description", description)):
        _checks.text(name, value)


class Constant(float):
    """A number from the paper with its unit and source.

    Parameters
    ----------
    value : float
        The value, in ``unit``.
    unit : str
        SI unit, ``"1"`` for a dimensionless number, or a period's name (``"T2"``) for
        a count of periods.
    source : str
        Section, equation or figure of the paper that states it.
    description : str
        One line saying what it is.

    Raises
    ------
    TypeError
        If ``value`` is not a real number (a string or a bool is refused) or a text
        field is not a string.
    ValueError
        If ``value`` is not finite.
    """

    __slots__ = ("unit", "source", "description")

    def __new__(cls, value: float, unit: str, source: str, description: str):
        _texts(unit, source, description)
        self = super().__new__(cls, _checks.number("value", value, unit=unit if unit != "1" else ""))
        object.__setattr__(self, "unit", unit)
        object.__setattr__(self, "source", source)
        object.__setattr__(self, "description", description)
        return self

    def __setattr__(self, name, value):
        raise AttributeError(f"labkit.params constants are read-only (tried to set {name!r})")

    def __repr__(self) -> str:
        return f"Constant({float(self)!r}, unit={self.unit!r}, source={self.source!r})"

    # printed and formatted as the plain number; repr() shows unit and source
    __str__ = float.__repr__

    def __reduce__(self):
        return (Constant, (float(self), self.unit, self.source, self.description))


class IntConstant(int):
    """An integer from the paper with its unit and source (see :class:`Constant`).

    Parameters
    ----------
    value : int
        The value, in ``unit``.
    unit, source, description : str
        As for :class:`Constant`.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (a float such as 5.0 or a bool is refused) or a
        text field is not a string.
    """

    def __new__(cls, value: int, unit: str, source: str, description: str):
        _texts(unit, source, description)
        self = super().__new__(cls, _checks.integer("value", value))
        object.__setattr__(self, "unit", unit)
        object.__setattr__(self, "source", source)
        object.__setattr__(self, "description", description)
        return self

    __setattr__ = Constant.__setattr__

    def __repr__(self) -> str:
        return f"IntConstant({int(self)!r}, unit={self.unit!r}, source={self.source!r})"

    __str__ = int.__repr__

    def __reduce__(self):
        return (IntConstant, (int(self), self.unit, self.source, self.description))


# --- the ALTER low level (§3.1, Fig. 2) -------------------------------------------
T1 = Constant(0.028, "s", "§3.1", "low-level (ALTER) sampling period")
ALTER_DELAY = Constant(
    0.0375, "s", "§3.1",
    "transport delay: the destination reaches the servos 37.5 ms after the start of each T1 cycle",
)
ARM_RISE_TIME = Constant(
    0.027, "s", "§3.1",
    "time after which the arm is guaranteed to have reached the destination",
)
TAU1 = Constant(0.003, "s", "eq. (1)", "first time constant of G_arm(s)")
TAU2 = Constant(0.005, "s", "eq. (1)", "second time constant of G_arm(s)")

# --- the visual level (§3.2, Fig. 3) ------------------------------------------------
N_MIN = IntConstant(3, "1", "§3.2", "smallest ratio n = T2/T1")
N_MAX = IntConstant(9, "1", "§3.2", "largest ratio n = T2/T1")
N_EXPERIMENT = IntConstant(5, "1", "§3.2, Fig. 4", "ratio n = T2/T1 used in the experiments")
VISION_DELAY_PERIODS = IntConstant(
    1, "T2", "§3.2", "image acquisition and processing delay, in high-level periods",
)

# --- controllers (§3.2 Fig. 4, §4.2, eq. 2) -----------------------------------------
K_VALIDATION = (
    Constant(0.04, "1", "Fig. 4a", "proportional gain of the first model-validation run"),
    Constant(0.08, "1", "Fig. 4b", "proportional gain of the second model-validation run"),
)
K_BEST = Constant(0.05, "1", "§4.2", "best proportional gain on the reduced model")
POLE_PLACEMENT_POLE = Constant(0.1, "1", "§4.2, eq. (2)", "closed-loop pole of the pole-placement design")
POLE_PLACEMENT_MULTIPLICITY = IntConstant(
    5, "1", "§4.2", "multiplicity of that pole: closed loop (z - 0.1)^5",
)

# --- the 6-DOF target (§2.2) ---------------------------------------------------------
GRID_ROWS = IntConstant(5, "1", "§2.2", "rows of black circular spots on the planar template")
GRID_COLS = IntConstant(5, "1", "§2.2", "columns of black circular spots on the planar template")
GRID_SPOTS = IntConstant(25, "1", "§2.2", "spots on the template (P_wi, i = 1..25)")


@dataclass(frozen=True)
class Row:
    """One line of :func:`table`.

    Attributes
    ----------
    name : str
        The constant's name in this module (``"K_VALIDATION[0]"`` for an element of a
        tuple).
    value : float
        The constant itself.
    unit, source, description : str
        As for :class:`Constant`.
    """

    name: str
    value: float
    unit: str
    source: str
    description: str


def table() -> list[Row]:
    """All constants of this module, in the order they are defined.

    Returns
    -------
    list of Row
        One row per constant (the two validation gains as ``K_VALIDATION[0]`` and
        ``K_VALIDATION[1]``).
    """
    rows = []
    for name in __all__:
        obj = globals()[name]
        if isinstance(obj, (Constant, IntConstant)):
            rows.append(Row(name, obj, obj.unit, obj.source, obj.description))
        elif isinstance(obj, tuple):
            for i, c in enumerate(obj):
                rows.append(Row(f"{name}[{i}]", c, c.unit, c.source, c.description))
    return rows


class _ReadOnlyModule(types.ModuleType):
    def __setattr__(self, name, value):
        raise AttributeError(f"labkit.params is read-only (tried to set {name!r})")

    def __delattr__(self, name):
        raise AttributeError(f"labkit.params is read-only (tried to delete {name!r})")


sys.modules[__name__].__class__ = _ReadOnlyModule
