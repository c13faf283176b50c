"""What the two trackers share: their answer for a frame, and the tests of a spot.

:class:`~labkit.vision.GridTracker` and :class:`~labkit.vision.SpotTracker` both
answer each frame with a :class:`TrackUpdate` (and :class:`TrackEvent` records of what
changed), and both keep, for every spot, running values of what its window held: its
*mass* (the sum of its background-corrected weights, contrast × area) and its *shape*
(its spread, the trace of its second moments, and its anisotropy ``((uu - vv)/2, uv)``
over that trace). A frame's measurement is the spot only if it still looks like it.

Each spot's ratio to its running values is judged relative to the ratio the tracked
spots share (their median: an approach, a tilt, a lighting change moves every spot's
alike): :func:`_shared_ratio`, counted only from :data:`MIN_SHARED` spots and within
:data:`SHARED_RANGE`. Its mass must then lie within :data:`MASS_RANGE`
(:func:`_mass_in_range`, :func:`_mass_reason` for why not) and its anisotropy within a
tracker's own tolerance of its reference (:func:`_anisotropy_change`). The trackers
differ in how they follow the shape: a grid's spots relative to the grid's median shape
(:func:`_relative_shapes`), any spots against their own running shape relative to the
change they share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TrackUpdate", "TrackEvent", "MASS_RANGE", "SHARED_RANGE", "MIN_SHARED"]

#: Range of a spot's mass over its running value, relative to the ratio the tracked
#: spots share, for its window to hold the spot and nothing else: outside, it is partly
#: hidden or something else is in the window. A clean synthetic grid's ratio varies with
#: σ = 0.006 from frame to frame (noise 2 grey levels, blur 0.8 px, 19 px spots), within
#: 0.99 to 1.01; the dots of ViSP's real cube sequence stay within 0.92 to 1.07. A window
#: holding 0.80 of its spot (a fifth hidden, centroid 2 px off) is outside, as is a spot
#: 15 % hidden from one frame to the next.
MASS_RANGE = (0.85, 1.15)
#: Range of the shared ratio (of masses, or of spreads) for it to count: a fast approach
#: is then not a loss (the running mean lags: at 0.4 % of the distance a frame every
#: spot reads 17 % above it; an approach at 1 m/s at 0.5 m, 11 % of mass a frame at
#: 28 ms, reads 1.9). Beyond it (most windows empty after a jump, a blank frame) each
#: spot is judged on its own ratio.
SHARED_RANGE = (0.5, 2.0)
#: Fewest spots whose median tells the change they share: the median of two is their
#: mean, which one spot hidden or touched pulls as far as itself.
MIN_SHARED = 3


@dataclass(frozen=True)
class TrackEvent:
    """Something that happened to a spot (or to the grid) in a frame.

    Attributes
    ----------
    kind : str
        ``"acquired"`` (the grid, or a first spot, was found; ``spot`` is -1),
        ``"lost"``, ``"recovered"`` or ``"detection failed"`` (a detection ran and did
        not find the grid; ``spot`` is -1 and ``reason`` says why and where it looked:
        the region around the held grid, or the whole frame).
    spot : int
        Index of the spot in the tracker's order (grid order for a
        :class:`~labkit.vision.GridTracker`, the order of the positions given to
        :meth:`SpotTracker.start <labkit.vision.SpotTracker.start>`), or -1 for all.
    frame : int
        Frame number (0 for the first image given to the tracker).
    reason : str
        Why, for losses and failed detections.
    """

    kind: str
    spot: int
    frame: int
    reason: str = ""


@dataclass(frozen=True)
class TrackUpdate:
    """A tracker's answer for one frame.

    Attributes
    ----------
    frame : int
        Frame number.
    points : numpy.ndarray, shape (n, 2)
        Spot centroids, px, in the tracker's order: grid order (``n = rows*cols``)
        for a :class:`~labkit.vision.GridTracker`, the order of the positions given to
        :meth:`SpotTracker.start <labkit.vision.SpotTracker.start>` for a
        :class:`~labkit.vision.SpotTracker`; NaN for spots not measured in this frame.
    tracked : numpy.ndarray, shape (n,), bool
        Which spots were measured in this frame, in the same order.
    events : tuple of TrackEvent
        What changed in this frame.
    detected : bool
        Whether a :class:`~labkit.vision.GridTracker` found the grid by a detection
        in this frame (in the region around the held grid, or in the whole frame) or,
        in :meth:`~labkit.vision.GridTracker.start`, at the given positions; always
        False for a :class:`~labkit.vision.SpotTracker`, which runs no detection.
    """

    frame: int
    points: np.ndarray
    tracked: np.ndarray
    events: tuple
    detected: bool

    @property
    def complete(self) -> bool:
        """Every spot was measured in this frame."""
        return bool(self.tracked.all())


def _median(values) -> np.ndarray:
    """Median of each column of ``values`` (of a 1-D array, a 0-d one).

    Parameters
    ----------
    values : numpy.ndarray, shape (n, ...), n >= 1

    Returns
    -------
    numpy.ndarray, shape (...)
    """
    v = np.sort(values, axis=0)
    return (v[len(v) // 2] + v[(len(v) - 1) // 2]) / 2


def _shared_ratio(ratio, usable) -> np.ndarray:
    """The ratio the ``usable`` spots share: their median, where it lies in
    :data:`SHARED_RANGE`; 1 elsewhere, and with fewer than :data:`MIN_SHARED` usable.

    Parameters
    ----------
    ratio : numpy.ndarray, shape (n,) or (n, k)
        Each spot's value over its running value (a column per quantity).
    usable : numpy.ndarray, shape (n,), bool
        The spots that tell it (measured, tracked).

    Returns
    -------
    numpy.ndarray, shape () or (k,)
    """
    if usable.sum() < MIN_SHARED:
        return np.ones(ratio.shape[1:])
    common = _median(ratio[usable])
    return np.where((common > SHARED_RANGE[0]) & (common < SHARED_RANGE[1]), common, 1.0)


def _mass_in_range(ratio) -> np.ndarray:
    """Whether each mass ratio (to the running value, over the shared ratio) lies
    strictly inside :data:`MASS_RANGE` (NaN does not).

    Parameters
    ----------
    ratio : numpy.ndarray or float

    Returns
    -------
    numpy.ndarray of bool, or bool
    """
    with np.errstate(invalid="ignore"):
        return (ratio > MASS_RANGE[0]) & (ratio < MASS_RANGE[1])


def _mass_reason(ratio: float) -> str:
    """Why a window whose mass ratio (over the shared one) is ``ratio``, outside
    :data:`MASS_RANGE`, does not hold its spot.

    Parameters
    ----------
    ratio : float

    Returns
    -------
    str
    """
    if ratio < 1:
        return f"its window holds {ratio:.0%} of its mass (partly hidden, or out of the window)"
    return f"its window holds {ratio:.0%} of its mass (another blob or a shadow in it)"


def _anisotropy_change(a, b) -> np.ndarray:
    """Distance between anisotropies ``(e1, e2)``, row by row.

    Parameters
    ----------
    a, b : numpy.ndarray, shape (n, 2)

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    return np.sqrt(((a - b) ** 2).sum(axis=1))


def _relative_shapes(shape, usable) -> np.ndarray:
    """Each spot's shape relative to its grid's (the grid tracker's shape, which is the
    same for every spot of a grid whatever its scale and nearly whatever its tilt): its
    spread over the median spread of the ``usable`` spots, its anisotropy less theirs.

    Parameters
    ----------
    shape : numpy.ndarray, shape (n, 3)
        Each spot's spread, px², and anisotropy ``(e1, e2)``.
    usable : numpy.ndarray, shape (n,), bool
        The spots that tell the grid's shape.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        ``(1, 0, 0)`` for every spot where none is usable.
    """
    out = np.zeros_like(shape)
    out[:, 0] = 1.0
    if usable.any():
        mid = _median(shape[usable])
        out[:, 0] = shape[:, 0] / mid[0]
        out[:, 1:] = shape[:, 1:] - mid[1:]
    return out
