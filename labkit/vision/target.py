"""The targets: a grid of black circular spots on a white plane (§2.1, §2.2).

The template frame has its origin at the centre of the grid, ``x`` along a row (towards
increasing column), ``y`` along a column (towards increasing row), both in the plane,
and ``z`` into the target (away from a camera that sees its printed face), so a camera
looking at the face with no rotation sees row 0 at the top and column 0 on the left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import params
from labkit._checks import number

__all__ = ["DotGrid", "DEFAULT_SPACING", "DEFAULT_DIAMETER"]

#: Centre-to-centre spacing of the template's spots, m. The paper gives 25 spots in a
#: 5×5 matrix (§2.2) but no dimensions: an assumption, chosen so that the gap between
#: spots equals their diameter.
DEFAULT_SPACING = 0.02
#: Diameter of a spot, m (assumed, see :data:`DEFAULT_SPACING`).
DEFAULT_DIAMETER = 0.01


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
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        object.__setattr__(self, "diameter", number("diameter", self.diameter, minimum=0.0, strict=True, unit="m"))
        object.__setattr__(self, "spacing", number("spacing", self.spacing, minimum=0.0, strict=True, unit="m"))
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
        """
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
        from labkit.vision.grid import lattice  # the one lattice, (col, row) in grid order

        cr = lattice(self.rows, self.cols)
        x = (cr[:, 0] - (self.cols - 1) / 2) * self.spacing
        y = (cr[:, 1] - (self.rows - 1) / 2) * self.spacing
        return np.stack([x, y, np.zeros(self.n)], axis=1)

    def boundaries(self, samples: int = 256) -> np.ndarray:
        """Points on each spot's circular edge, in the template frame.

        Parameters
        ----------
        samples : int
            Points per circle.

        Returns
        -------
        numpy.ndarray, shape (rows*cols, samples, 3)
            m, counter-clockwise seen from the camera side.
        """
        t = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        ring = np.stack([self.radius * np.cos(t), self.radius * np.sin(t), np.zeros_like(t)], axis=1)
        return self.centres()[:, None, :] + ring[None, :, :]
