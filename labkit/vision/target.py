"""The targets: a grid of black circular spots on a white plane (§2.1, §2.2).

The template frame has its origin at the centre of the grid, ``x`` along a row (towards
increasing column), ``y`` along a column (towards increasing row), both in the plane,
and ``z`` into the target (away from a camera that sees its printed face), so a camera
looking at the face with no rotation sees row 0 at the top and column 0 on the left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks, params
from labkit._checks import number

__all__ = ["DotGrid", "DEFAULT_SPACING", "DEFAULT_DIAMETER", "MAX_SPOTS", "MIN_DIAMETER", "MAX_SPACING",
           "MAX_BOUNDARY_POINTS"]

#: Centre-to-centre spacing of the template's spots, m. The paper gives 25 spots in a
#: 5×5 matrix (§2.2) but no dimensions: an assumption, chosen so that the gap between
#: spots equals their diameter.
DEFAULT_SPACING = 0.02
#: Diameter of a spot, m (assumed, see :data:`DEFAULT_SPACING`).
DEFAULT_DIAMETER = 0.01
#: Most spots in a grid (rows × cols): 400 times the paper's 25. Rendering, detection and
#: tracking do some work per spot in Python loops, and a grid's lattice is kept in memory.
MAX_SPOTS = 10_000
#: Smallest spot diameter, m: a micrometre, far below anything printed; keeps a spot's
#: image area (a product of small numbers) from underflowing to zero.
MIN_DIAMETER = 1e-6
#: Largest spacing (and diameter), m: a template ten metres between spots is a building.
MAX_SPACING = 10.0
#: Most points :meth:`DotGrid.boundaries` returns (all spots together): 240 MB of floats.
MAX_BOUNDARY_POINTS = 10**7


@dataclass(frozen=True)
class DotGrid:
    """A planar template of ``rows × cols`` black circular spots.

    Parameters
    ----------
    rows, cols : int
        Number of rows and columns (default the paper's 5×5, §2.2).
    spacing : float
        Centre-to-centre distance, m.
    diameter : float
        Spot diameter, m; smaller than ``spacing``.

    Raises
    ------
    TypeError
        If ``rows`` or ``cols`` is not an integer, or a size not a real number.
    ValueError
        If ``rows`` or ``cols`` is below 1, the grid has more than :data:`MAX_SPOTS`
        spots, a size is not finite or out of range (``MIN_DIAMETER`` to
        ``MAX_SPACING``), or the spacing does not exceed the diameter.

    Notes
    -----
    The spots are numbered row by row: spot ``k`` is at row ``k // cols`` and column
    ``k % cols``. :func:`labkit.vision.detect_grid` returns image points in this order
    (up to the rotations the template's shape allows).
    """

    rows: int = int(params.GRID_ROWS)
    cols: int = int(params.GRID_COLS)
    spacing: float = DEFAULT_SPACING
    diameter: float = DEFAULT_DIAMETER

    def __post_init__(self):
        for name in ("rows", "cols"):
            object.__setattr__(self, name, _checks.integer(name, getattr(self, name), minimum=1))
        _checks.work("DotGrid", self.rows * self.cols, MAX_SPOTS, "spots")
        object.__setattr__(self, "diameter", number("diameter", self.diameter, minimum=MIN_DIAMETER,
                                                    maximum=MAX_SPACING, unit="m"))
        object.__setattr__(self, "spacing", number("spacing", self.spacing, minimum=0.0, strict=True,
                                                   maximum=MAX_SPACING, unit="m"))
        if self.rows * self.cols > 1 and not (self.spacing > self.diameter):
            raise ValueError(
                f"spacing ({self.spacing} m) must exceed the diameter ({self.diameter} m), "
                "or the spots overlap"
            )

    @classmethod
    def single_spot(cls, diameter: float = DEFAULT_DIAMETER) -> "DotGrid":
        """The planar-case target (§2.1): one black spot, centred on the origin.

        Parameters
        ----------
        diameter : float
            Spot diameter, m.

        Returns
        -------
        DotGrid
            A 1×1 grid (its spacing, twice the diameter, plays no part).

        Raises
        ------
        TypeError
            If ``diameter`` is not a real number.
        ValueError
            If it is not finite or not from :data:`MIN_DIAMETER` to half of
            :data:`MAX_SPACING`.
        """
        diameter = number("diameter", diameter, minimum=MIN_DIAMETER, maximum=MAX_SPACING / 2, unit="m")
        return cls(1, 1, spacing=2 * diameter, diameter=diameter)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (self.rows, self.cols)

    @property
    def radius(self) -> float:
        """Spot radius, m."""
        return self.diameter / 2

    @property
    def n(self) -> int:
        """Number of spots."""
        return self.rows * self.cols

    def centres(self) -> np.ndarray:
        """Spot centres in the template frame.

        Returns
        -------
        numpy.ndarray, shape (rows*cols, 3)
            ``(x, y, 0)`` of each spot, m, row by row.
        """
        from labkit.vision._ordering import _lattice  # the one lattice, (col, row) in grid order

        cr = _lattice(self.rows, self.cols)
        x = (cr[:, 0] - (self.cols - 1) / 2) * self.spacing
        y = (cr[:, 1] - (self.rows - 1) / 2) * self.spacing
        return np.stack([x, y, np.zeros(self.n)], axis=1)

    def boundaries(self, samples: int = 256) -> np.ndarray:
        """Points on each spot's circular edge, in the template frame.

        Parameters
        ----------
        samples : int
            Points per circle, at least 3; all spots together at most
            :data:`MAX_BOUNDARY_POINTS`.

        Returns
        -------
        numpy.ndarray, shape (rows*cols, samples, 3)
            m, counter-clockwise seen from the camera side.

        Raises
        ------
        TypeError
            If ``samples`` is not an integer.
        ValueError
            If it is below 3 or the points would be more than ``MAX_BOUNDARY_POINTS``.
        """
        samples = _checks.integer("samples", samples, minimum=3)
        _checks.work("boundaries", self.n * samples, MAX_BOUNDARY_POINTS, "edge points")
        t = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        ring = np.stack([self.radius * np.cos(t), self.radius * np.sin(t), np.zeros_like(t)], axis=1)
        return self.centres()[:, None, :] + ring[None, :, :]
