"""The targets: black circular spots on a white plane (§2.1, §2.2), any layout.

A :class:`DotTarget` is the one description of a planar dot target: where its spots'
centres lie in the target's plane and how large each is. Rendering, the projected-centre
correction, exposure compensation, detection and tracking all take it; a
:class:`DotGrid`, the paper's rows×cols matrix of equal spots, is one.

The template frame has its origin on the target's plane, ``x`` and ``y`` in the plane
and ``z`` into the target (away from a camera that sees its printed face). For a grid
the origin is at its centre, ``x`` along a row (towards increasing column) and ``y``
along a column (towards increasing row), so a camera looking at the face with no
rotation sees row 0 at the top and column 0 on the left; the other layouts made here
are centred and numbered in the same spirit (their constructors say how).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from labkit import _checks, params
from labkit._checks import number

__all__ = ["DotTarget", "DotGrid", "DEFAULT_SPACING", "DEFAULT_DIAMETER", "MAX_SPOTS", "MIN_DIAMETER",
           "MAX_SPACING", "MAX_BOUNDARY_POINTS", "VISP_SIDE", "VISP_DIAMETER", "MARK_DIAMETER"]

#: Centre-to-centre spacing of the template's spots, m. The paper gives 25 spots in a
#: 5×5 matrix (§2.2) but no dimensions: an assumption, chosen so that the gap between
#: spots equals their diameter.
DEFAULT_SPACING = 0.02
#: Diameter of a spot, m (assumed, see :data:`DEFAULT_SPACING`).
DEFAULT_DIAMETER = 0.01
#: Most spots in a target: 400 times the paper's 25. Rendering, detection and tracking
#: do some work per spot in Python loops, and a grid's lattice is kept in memory.
MAX_SPOTS = 10_000
#: Smallest spot diameter, m: a micrometre, far below anything printed; keeps a spot's
#: image area (a product of small numbers) from underflowing to zero.
MIN_DIAMETER = 1e-6
#: Largest spacing (and diameter, and distance of a spot's centre from the origin
#: along ``x`` or ``y``), m: a template ten metres between spots is a building.
MAX_SPACING = 10.0
#: Most points :meth:`DotTarget.boundaries` returns (all spots together): 240 MB of floats.
MAX_BOUNDARY_POINTS = 10**7
#: Side of ViSP's four-dot target, m: its dots are the corners of a 12 cm square, at
#: ``(±0.06, ±0.06, 0)`` (ViSP's ``tutorial-pose-from-points-image.cpp``).
VISP_SIDE = 0.12
#: Diameter of a dot of ViSP's four-dot target, m. ViSP's tutorial gives no size: an
#: assumption, a sixth of the side (large enough to be seen at a metre).
VISP_DIAMETER = 0.02
#: Diameter of the large spots of :meth:`DotTarget.marked_grid` on the default grid,
#: m: 1.6 times the others (2.56 times their area, which perspective at 35° of tilt
#: changes by less than 1.4 across a 5×5 grid), with a gap of 0.7 of a small spot's
#: diameter left to its neighbours.
MARK_DIAMETER = 0.016


def _diameters(diameters, n: int) -> np.ndarray:
    """``diameters`` as an (n,) array of checked diameters, m (one number for all)."""
    if _checks.is_number(diameters):
        d = number("diameters", diameters, minimum=MIN_DIAMETER, maximum=MAX_SPACING, unit="m")
        return np.full(n, d)
    d = _checks.real_values("diameters", diameters, unit="m", max_size=MAX_SPOTS)
    if d.shape != (n,):
        raise ValueError(f"diameters must be one number or one per spot, shape ({n},), m; got shape {d.shape}")
    if d.min() < MIN_DIAMETER or d.max() > MAX_SPACING:
        bad = d[(d < MIN_DIAMETER) | (d > MAX_SPACING)][0]
        raise ValueError(f"diameters must be from {MIN_DIAMETER:g} to {MAX_SPACING:g} m, got {bad!r}")
    return d


def _check_apart(pos: np.ndarray, d: np.ndarray) -> None:
    """Refuse spots that touch or overlap: every pair farther apart than the sum of
    their radii. Each spot is compared with the spots no larger than itself within its
    diameter (any overlap has one of its two spots so placed), found with a k-d tree."""
    if len(pos) < 2:
        return
    tree = cKDTree(pos)
    gap, nearest = tree.query(pos, k=2)
    j = nearest[:, 1]
    close = gap[:, 1] <= (d + d[j]) / 2
    if not close.any():
        # The nearest neighbour of each is clear; a larger spot further off may not be.
        for i, near in enumerate(tree.query_ball_point(pos, d)):
            near = np.asarray(near, dtype=int)
            near = near[(near != i) & (d[near] <= d[i])]
            dist = np.linalg.norm(pos[near] - pos[i], axis=1)
            hit = dist <= (d[i] + d[near]) / 2
            if hit.any():
                close[i], j[i] = True, near[hit][0]
                break
    if close.any():
        i = int(np.flatnonzero(close)[0])
        k = int(j[i])
        raise ValueError(
            f"spots {i} and {k} overlap: their centres are {np.linalg.norm(pos[i] - pos[k]):.6g} m apart, "
            f"less than the sum of their radii ({(d[i] + d[k]) / 2:.6g} m); move them apart or make them smaller")


def _marks(marks, rows: int, cols: int) -> list:
    """``marks`` as distinct (row, col) pairs within a rows×cols grid, or raise."""
    sequence = (list, tuple, np.ndarray)
    if not isinstance(marks, sequence):
        raise TypeError(f"marks must be a sequence of (row, col) pairs, got {type(marks).__name__}")
    if isinstance(marks, np.ndarray) and marks.ndim != 2:
        raise ValueError(f"marks must be a sequence of (row, col) pairs, got an array of shape {marks.shape}")
    seen = []
    for m in marks:
        if not isinstance(m, sequence) or len(m) != 2 or (isinstance(m, np.ndarray) and m.ndim != 1):
            raise ValueError(f"marks must hold (row, col) pairs, got {m!r}")
        pair = (_checks.integer("mark row", m[0], minimum=0, maximum=rows - 1),
                _checks.integer("mark col", m[1], minimum=0, maximum=cols - 1))
        if pair in seen:
            raise ValueError(f"marks holds the spot at row {pair[0]}, column {pair[1]} twice")
        seen.append(pair)
    return seen


class DotTarget:
    """A planar template of black circular spots at given places, of given sizes.

    Parameters
    ----------
    positions : array_like, shape (n, 2)
        Centres ``(x, y)`` of the spots in the template frame, m, each coordinate within
        ±:data:`MAX_SPACING`; 1 to :data:`MAX_SPOTS` spots. Their order is the target's
        numbering: detection returns image points in it.
    diameters : float or array_like, shape (n,)
        Spot diameters, m, one for all or one per spot (spots of different sizes on one
        target are allowed), each from :data:`MIN_DIAMETER` to :data:`MAX_SPACING`.

    Raises
    ------
    TypeError
        If ``positions`` or ``diameters`` holds other than real numbers.
    ValueError
        If ``positions`` is not a finite (n, 2) array of 1 to ``MAX_SPOTS`` points
        within range, ``diameters`` is neither one number nor one per spot, a diameter
        is out of range, or two spots touch or overlap.

    See Also
    --------
    DotGrid : the paper's rows×cols grid of equal spots.

    Notes
    -----
    The constructors :meth:`grid`, :meth:`four_dots`, :meth:`square_ring` and
    :meth:`marked_grid` make the layouts the course uses. The order of the spots in
    an image depends on how the target is turned; when the layout looks the same
    turned (:func:`labkit.vision.target_symmetries`), detection returns one of the
    equivalent orders by a documented rule (:func:`labkit.vision.detect_target`).
    """

    def __init__(self, positions, diameters=DEFAULT_DIAMETER):
        pos = _checks.points("positions", positions, unit="m", max_count=MAX_SPOTS)
        if len(pos) == 0:
            raise ValueError("positions must hold at least one spot, got shape (0, 2)")
        if np.abs(pos).max() > MAX_SPACING:
            raise ValueError(f"positions must lie within ±{MAX_SPACING:g} m of the origin along x and y, got "
                             f"{np.abs(pos).max():.6g} m")
        d = _diameters(diameters, len(pos))
        _check_apart(pos, d)
        self._store(pos, d)

    def _store(self, pos: np.ndarray, d: np.ndarray) -> None:
        pos, d = np.array(pos, dtype=np.float64), np.array(d, dtype=np.float64)
        pos.flags.writeable = d.flags.writeable = False
        object.__setattr__(self, "_positions", pos)
        object.__setattr__(self, "_diameters", d)

    def __setattr__(self, name, value):
        raise AttributeError(f"a {type(self).__name__} cannot be changed: make another")

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return (np.array_equal(self._positions, other._positions)
                and np.array_equal(self._diameters, other._diameters))

    def __hash__(self):
        return hash((type(self).__name__, self._positions.tobytes(), self._diameters.tobytes()))

    def __reduce__(self):
        # Made again through the constructor (checked, its arrays read-only again).
        return (DotTarget, (np.array(self._positions), np.array(self._diameters)))

    def __repr__(self):
        sizes = np.unique(self._diameters)
        size = f"{sizes[0]:g} m" if len(sizes) == 1 else f"{len(sizes)} sizes, {sizes[0]:g} to {sizes[-1]:g} m"
        return f"DotTarget({self.n} spots, diameters {size})"

    # --- the description -------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Spot centres ``(x, y)`` in the template frame, shape (n, 2), m, read-only."""
        return self._positions

    @property
    def diameters(self) -> np.ndarray:
        """Spot diameters, shape (n,), m, read-only."""
        return self._diameters

    @property
    def radii(self) -> np.ndarray:
        """Spot radii, shape (n,), m."""
        return self._diameters / 2

    @property
    def n(self) -> int:
        """Number of spots."""
        return len(self._positions)

    def centres(self) -> np.ndarray:
        """Spot centres in the template frame.

        Returns
        -------
        numpy.ndarray, shape (n, 3)
            ``(x, y, 0)`` of each spot, m, in the target's order.
        """
        return np.concatenate([self._positions, np.zeros((self.n, 1))], axis=1)

    def boundaries(self, samples: int = 256) -> np.ndarray:
        """Points on each spot's circular edge, in the template frame.

        Parameters
        ----------
        samples : int
            Points per circle, at least 3; all spots together at most
            :data:`MAX_BOUNDARY_POINTS`.

        Returns
        -------
        numpy.ndarray, shape (n, samples, 3)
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
        r = self.radii[:, None]
        ring = np.stack([r * np.cos(t)[None, :], r * np.sin(t)[None, :], np.zeros((self.n, samples))], axis=2)
        return self.centres()[:, None, :] + ring

    # --- the layouts ----------------------------------------------------------------
    @classmethod
    def grid(cls, rows: int = int(params.GRID_ROWS), cols: int = int(params.GRID_COLS),
             spacing: float = DEFAULT_SPACING, diameter: float = DEFAULT_DIAMETER) -> "DotGrid":
        """A rows×cols grid of equal spots (default the paper's 5×5, §2.2).

        Parameters
        ----------
        rows, cols : int
            Number of rows and columns.
        spacing : float
            Centre-to-centre distance, m.
        diameter : float
            Spot diameter, m.

        Returns
        -------
        DotGrid
            Numbered row by row.

        Raises
        ------
        TypeError, ValueError
            As :class:`DotGrid`.
        """
        return DotGrid(rows, cols, spacing, diameter)

    @classmethod
    def four_dots(cls, side: float = VISP_SIDE, diameter: float = VISP_DIAMETER) -> "DotTarget":
        """ViSP's four-dot target: four equal dots on the corners of a square.

        Parameters
        ----------
        side : float
            The square's side, m (default ViSP's 12 cm, :data:`VISP_SIDE`).
        diameter : float
            Dot diameter, m (default :data:`VISP_DIAMETER`, an assumption), less than
            ``side``.

        Returns
        -------
        DotTarget
            Centred on the origin, in ViSP's order: ``(-s, -s)``, ``(s, -s)``,
            ``(s, s)``, ``(-s, s)`` with ``s = side / 2`` (top left, top right, bottom
            right, bottom left as seen with no rotation).

        Raises
        ------
        TypeError
            If a size is not a real number.
        ValueError
            If a size is not finite or out of range, or the dots overlap.
        """
        side = number("side", side, minimum=0.0, strict=True, maximum=MAX_SPACING, unit="m")
        s = side / 2
        return cls([[-s, -s], [s, -s], [s, s], [-s, s]], number("diameter", diameter, unit="m"))

    @classmethod
    def square_ring(cls, side: int = 4, spacing: float = DEFAULT_SPACING,
                    diameter: float = DEFAULT_DIAMETER) -> "DotTarget":
        """The border of a side×side grid: ``4 (side - 1)`` equal spots (12 for 4).

        Parameters
        ----------
        side : int
            Spots along each side of the square, 2 to 2,501.
        spacing : float
            Centre-to-centre distance along a side, m.
        diameter : float
            Spot diameter, m, less than ``spacing``.

        Returns
        -------
        DotTarget
            Centred on the origin, numbered clockwise as seen with no rotation from
            the top-left corner: along the top row, down the right column, back along
            the bottom row and up the left column.

        Raises
        ------
        TypeError
            If ``side`` is not an integer or a size not a real number.
        ValueError
            If ``side`` or a size is out of range, or the spots overlap.
        """
        side = _checks.integer("side", side, minimum=2, maximum=MAX_SPOTS // 4 + 1)
        spacing = number("spacing", spacing, minimum=0.0, strict=True, maximum=MAX_SPACING, unit="m")
        k = np.arange(side - 1)
        last = side - 1
        cr = np.concatenate([np.stack([k, 0 * k], 1), np.stack([last + 0 * k, k], 1),
                             np.stack([last - k, last + 0 * k], 1), np.stack([0 * k, last - k], 1)])
        return cls((cr - last / 2) * spacing, number("diameter", diameter, unit="m"))

    @classmethod
    def marked_grid(cls, rows: int = int(params.GRID_ROWS), cols: int = int(params.GRID_COLS),
                    spacing: float = DEFAULT_SPACING, diameter: float = DEFAULT_DIAMETER,
                    marks=((0, 0),), mark_diameter: float = MARK_DIAMETER) -> "DotTarget":
        """A grid with some spots larger than the others: a mixed-size layout.

        Larger spots placed where no rotation of the grid takes them onto each other
        (a single one anywhere but the centre) break its symmetry, so that detection
        can tell every spot from every other.

        Parameters
        ----------
        rows, cols : int
            The grid's rows and columns.
        spacing : float
            Centre-to-centre distance, m.
        diameter : float
            Diameter of the ordinary spots, m.
        marks : sequence of (int, int)
            ``(row, col)`` of each large spot, distinct (default the top-left corner).
        mark_diameter : float
            Diameter of the large spots, m (default :data:`MARK_DIAMETER`).

        Returns
        -------
        DotTarget
            Numbered row by row as :class:`DotGrid`.

        Raises
        ------
        TypeError
            If a count, row or column is not an integer, or a size not a real number.
        ValueError
            If a size, row or column is out of range, ``marks`` holds a spot twice or
            is not a sequence of pairs, or the spots overlap.
        """
        g = DotGrid(rows, cols, spacing, diameter)
        d = np.full(g.n, g.diameter)
        mark_diameter = number("mark_diameter", mark_diameter, minimum=MIN_DIAMETER, maximum=MAX_SPACING, unit="m")
        for r, c in _marks(marks, g.rows, g.cols):
            d[r * g.cols + c] = mark_diameter
        return cls(g.positions, d)


@dataclass(frozen=True)
class DotGrid(DotTarget):
    """A planar template of ``rows × cols`` equal black circular spots.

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
    A :class:`DotTarget`: everything that takes a target takes a grid. The spots are
    numbered row by row: spot ``k`` is at row ``k // cols`` and column ``k % cols``.
    :func:`labkit.vision.detect_grid` returns image points in this order (up to the
    rotations the template's shape allows).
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
        from labkit.vision._ordering import _lattice  # the one lattice, (col, row) in grid order

        cr = _lattice(self.rows, self.cols)
        x = (cr[:, 0] - (self.cols - 1) / 2) * self.spacing
        y = (cr[:, 1] - (self.rows - 1) / 2) * self.spacing
        self._store(np.stack([x, y], axis=1), np.full(self.rows * self.cols, self.diameter))

    def __reduce__(self):
        return (DotGrid, (self.rows, self.cols, self.spacing, self.diameter))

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
