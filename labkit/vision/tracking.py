"""Tracking a dot grid from frame to frame.

A full detection (:func:`labkit.vision.detect_grid`) reads the whole image; between two
frames the spots move a few pixels, so the tracker measures each spot only in a small
window around where it predicts it (last position plus last motion), with the same
background-corrected, illumination-normalised moments as the detector (without its
plateau clipping, which would need a second pass). A spot is *lost* when its window
leaves the image or holds too little or too much of a spot (occlusion, a passing blob,
a jump beyond the window). In the frame where spots are lost a detection runs; if it
finds the grid, every spot is recovered at once, otherwise the lost spots are searched,
frame after frame, where the grid's homography through the tracked ones puts them (and
the detection is tried again). Spots keep their identity (their index in grid order)
throughout: a re-detection is matched to the last known positions among the grid's
rotations.

*Where the detection looks.* While the tracker holds the grid (:data:`HOLD_SPOTS` spots
or more tracked in this frame or in one of the last :data:`HOLD_FRAMES`), a detection
reads only the *region* around where the grid is predicted: the bounding box of the
spots' predicted centres (and of those tracked, where they were measured), grown by
:data:`REGION_SPACINGS` of the grid's spacing, the largest spot's semi-axis and the
tracker's ``margin`` for each frame since the grid was last held, clipped to the image;
its spots are mapped back to the image's coordinates. The detector drops the blobs its
image's border cuts, here the region's edge: those are blobs of the clutter, as the
held grid's spots lie a spacing inside it; a grid that left the region is not found in
it (too few spots), never found cut. The whole frame is read only when nothing is held:
before the first acquisition, after :meth:`reset`, and once fewer than
:data:`HOLD_SPOTS` spots have been tracked for more than :data:`HOLD_FRAMES` frames (a
jump may leave a few windows on other spots, which look tracked but no longer say where
the grid is). In a cluttered scene this keeps the room's other dots out of the
detection, and its cost to the region's pixels.
"""

from __future__ import annotations

import dataclasses
import inspect

import cv2
import numpy as np

from labkit._checks import number
from labkit.vision import _fast
from labkit import _checks
from labkit.vision._ordering import GridNotFound, _lattice, _match_rotation, _shape
from labkit.vision.grid import PAPER_GRID, grid_spots
from labkit.vision.moments import (
    RING,
    _centroids_from_sums as centroids_from_sums,
    _ellipse_moments as ellipse_moments,
    _gather as gather,
    _moment_matrix as moment_matrix,
    _spot_shape as spot_shape,
)
from labkit.vision.spots import DEFAULT_MARGIN, MAX_MARGIN, check_spot_options, detect_spots
from labkit.vision.track_checks import (
    MASS_RANGE,
    SHARED_RANGE,
    TrackEvent,
    TrackUpdate,
    _anisotropy_change as anisotropy_change,
    _mass_in_range as mass_in_range,
    _mass_reason as mass_reason,
    _relative_shapes as relative_shapes,
    _shared_ratio as shared_ratio,
)

__all__ = ["GridTracker", "TrackUpdate", "TrackEvent", "MASS_RANGE", "MASS_JUMP", "SHAPE_TOLERANCE", "TRACK_MARGIN",
           "IDENTITY_TOLERANCE", "HOLD_FRAMES", "HOLD_SPOTS", "REGION_SPACINGS"]

#: Range of the mass ratio the grid's spots share (their median) for it to count:
#: :data:`labkit.vision.track_checks.SHARED_RANGE` (its ``MASS_RANGE`` is this module's).
MASS_JUMP = SHARED_RANGE
#: Largest change, against its running mean, of a spot's shape relative to the grid's:
#: its spread (the trace of its second moments) over the grid's median spread, as a
#: relative change, and its anisotropy (``((uu - vv)/2, uv)`` over the trace) less the
#: grid's median one. Both are the same for every spot of a grid whatever its scale and
#: nearly whatever its tilt, so a spot whose shape changed has something in its window.
#: Clean sequences (noise 2, blur 0.8, 19 px spots; approaching 0.4 % a frame, tilting
#: 0.6° or rolling 2.3° a frame): the spread varies by 0.6 to 0.9 % rms, 3 % at most,
#: the anisotropy by 0.012 to 0.038 at most. A blob of 2 px radius touching a spot
#: (centroid 0.65 px off) adds 11 to 12 % to the spread and 0.075 to the anisotropy;
#: one of 5 px half inside the window's edge, which the spread misses, 0.34 to the
#: anisotropy.
SHAPE_TOLERANCE = 0.08
# Running-mean rate of the reference spread ratio: faster than the mass's, because the
# ratio moves with perspective (about 1 % a frame for a spot of a grid tilting by 1°
# a frame at 45°), while a blob arriving in a frame still shows in full.
_SHAPE_RATE = 0.3  # per frame
# Running-mean rate of the reference mass: follows lighting and scale changes over a
# few tens of frames without absorbing a sudden occlusion.
_MASS_RATE = 0.1  # per frame
#: Default window margin, px: the detector's blur margin plus 2 px of motion the
#: constant-velocity prediction may miss between two frames (at T2 = 28 ms, an image
#: acceleration of 2500 px/s²).
TRACK_MARGIN = DEFAULT_MARGIN + 2.0
#: Largest mean distance, as a fraction of the grid's spacing, between a re-detected
#: grid (in its best rotation) and the last known positions for the identities to be
#: kept: beyond half a spacing the grid may have moved or turned by a whole cell, and
#: which spot is which is a guess.
IDENTITY_TOLERANCE = 0.5
# ... unless the best rotation beats every other by this factor: a grid that jumped by
# most of a spacing without turning (a fast translation) is still told apart from
# itself turned by a quarter turn, whose spots are several spacings away. A turn by θ
# while blind gives costs in the ratio (90° − θ)/θ: 3 accepts up to 22°.
_CLEAR_WIN = 3.0
#: Frames, after the last in which :data:`HOLD_SPOTS` of its spots were tracked, that
#: the tracker still holds the grid and detects it only in the region around where it
#: is predicted: a hand or a tool passing in front of the target hides it for a few
#: frames, and the grid is then near where it was. A grid unseen for longer may be
#: anywhere: the whole frame is read.
HOLD_FRAMES = 5
#: Tracked spots that hold the grid: four place the lost ones (the homography of the
#: grid through them); with fewer, the grid's place is a guess from its last motion.
HOLD_SPOTS = 4
#: Room, in spacings of the grid (px between neighbouring spots in the image), from the
#: held grid's predicted spot centres to the edge of the region a detection reads,
#: before the largest spot's semi-axis and the motion margin are added. A spacing keeps
#: every spot of the held grid, its blur and the detector's windows well inside the
#: region (none cut by its edge), and holds a grid that moved three quarters of a
#: spacing beyond its prediction, or turned by 60° about its centre while unseen (a
#: 5x5 grid's outer spots then reach 0.73 spacing beyond its old bounding box).
REGION_SPACINGS = 1.0
# The detection's default shrink factor: the region's corners are put on its blocks, so
# that it sees the blocks a whole-frame detection would.
_DOWNSAMPLE = inspect.signature(detect_spots).parameters["downsample"].default
# Room, px, kept between a window's disc and the nearest neighbour's spot edge: one
# pixel for the disc's rounding, half a pixel for the neighbour's blur tail.
_NEIGHBOUR_ROOM = 1.5
# A window holding less than this fraction of its spot's mass holds no spot at all (the
# background's noise), as opposed to part of one.
_EMPTY_WINDOW = 0.1


#: How far from a given position (:meth:`GridTracker.start`) its spot may be, as a
#: fraction of the positions' spacing: a click a third of a spacing off still points at
#: one spot and no other.
START_REACH = 0.3


def _nearest_spots(found: np.ndarray, given: np.ndarray) -> tuple[np.ndarray, str]:
    """For each given position the nearest spot found, or why not (a reason; '' if all)."""
    if len(found) == 0:
        return np.zeros(0, int), "no spot in the image"
    d = np.sqrt(((given[:, None] - found[None]) ** 2).sum(axis=2))
    g = np.sqrt(((given[:, None] - given[None]) ** 2).sum(axis=2))
    np.fill_diagonal(g, np.inf)
    reach = START_REACH * float(np.median(g.min(axis=1)))
    pick = d.argmin(axis=1)
    far = d[np.arange(len(given)), pick] > reach
    if far.any():
        k = int(np.flatnonzero(far)[0])
        return pick, (f"no spot within {reach:.1f} px ({START_REACH} of the positions' spacing) of position {k} "
                      f"at ({given[k, 0]:.0f}, {given[k, 1]:.0f})")
    if len(np.unique(pick)) < len(pick):
        return pick, "two positions point at the same spot"
    return pick, ""


class GridTracker:
    """Follow a rows×cols dot grid through a sequence of images.

    Parameters
    ----------
    shape : (int, int)
        ``(rows, cols)`` of the grid.
    polarity : {"dark", "bright"}
        Black spots on white or the reverse.
    margin : float
        Pixels around a spot's semi-major axis for the blur's tail and for motion the
        prediction did not foresee; a spot moving further than about this between
        frames, beyond its predicted motion, is re-measured and, if it has left its
        window, lost and searched for. The region a detection of the held grid reads
        grows by this much for each frame since the grid was last held.
    predict : bool
        Predict each spot's position from its last motion (constant velocity in the
        image); without it, windows open at the last positions.
    **spot_options
        Passed to the full detection (:func:`labkit.vision.detect_grid`).

    Raises
    ------
    TypeError
        If ``shape`` is not a pair of integers, ``polarity`` not a string, ``margin``
        not a number, ``predict`` not a bool, or a spot option unknown or of the wrong
        type.
    ValueError
        If ``shape`` is not a valid grid, ``polarity`` unknown, ``margin`` not in
        (0, ``MAX_MARGIN``], or a spot option out of range.

    Examples
    --------
    >>> tracker = GridTracker((5, 5))              # doctest: +SKIP
    >>> for image in frames:                       # doctest: +SKIP
    ...     update = tracker.update(image)
    ...     if update.complete:
    ...         use(update.points)
    """

    def __init__(self, shape=PAPER_GRID, polarity: str = "dark", *, margin: float = TRACK_MARGIN,
                 predict: bool = True, **spot_options):
        self.shape = _shape(shape)
        self._dark = _checks.polarity(polarity)
        self.polarity = polarity
        self.margin = number("margin", margin, minimum=0.0, strict=True, maximum=MAX_MARGIN, unit="px")
        self.predict = _checks.flag("predict", predict)
        self._spot_options = dict(check_spot_options(spot_options))
        self.reset()

    def reset(self) -> None:
        """Forget the grid: the next update detects it in the whole frame."""
        n = self.shape[0] * self.shape[1]
        self._frame = -1
        self._seen = -1  # the last frame in which HOLD_SPOTS spots were tracked
        self._acquired = False
        self._pts = np.full((n, 2), np.nan)
        self._vel = np.zeros((n, 2))
        self._tracked = np.zeros(n, dtype=bool)
        self._mass = np.zeros(n)
        self._spot_shape = np.zeros((n, 3))
        self._spot_shape[:, 0] = 1.0
        self._semi = np.zeros(n)
        self._radius = np.zeros(n, dtype=int)
        self._crowded = np.zeros(n, dtype=bool)
        self._r0 = 0
        self._one_radius = False
        self._fast = False
        self._all = np.ones(n, dtype=bool)
        self._all.flags.writeable = False
        self._round = np.ones(n)
        self._angle = np.zeros(n)

    @property
    def points(self) -> np.ndarray:
        """Last measured positions, shape (rows*cols, 2), px (NaN before acquisition)."""
        return self._pts.copy()

    # --- the full detection -------------------------------------------------------
    def start(self, image, points) -> TrackUpdate:
        """Acquire the grid from given positions of its spots, as from a click on each.

        For a grid a full detection cannot order (clutter around it, part of another
        grid in view): each given position takes the spot nearest it, within
        :data:`START_REACH` of the positions' spacing, and the tracker follows them
        from there as from a detection. The positions must be in grid order; the
        tracker keeps that order.

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            The frame the positions were taken in.
        points : array_like, shape (rows*cols, 2)
            Rough positions of the spots, px, row by row.

        Returns
        -------
        TrackUpdate
            ``complete`` when every spot was found; otherwise no spot is tracked and
            the event says which position has no spot near it.

        Raises
        ------
        TypeError
            If ``image`` is not a uint8 numpy array, or ``points`` not real numbers.
        ValueError
            If ``image`` is not 2-D or is empty, or ``points`` does not hold one finite
            position per spot of the grid.
        """
        image = _checks.image(image)
        n = self.shape[0] * self.shape[1]
        given = _checks.points("points", points, count=n)
        self.reset()
        self._frame = 0
        events: list[TrackEvent] = []
        spots = detect_spots(image, self.polarity, **self._spot_options)
        pick, why = _nearest_spots(spots.centroids, given)
        if why:
            events.append(TrackEvent("detection failed", -1, self._frame, why))
            return self._answer(events, False)
        self._adopt(spots._take(pick), image, events)
        return self._answer(events, True)

    def _detect(self, image, events, around=None) -> bool:
        """Detect the grid and take it: in the region around ``around`` (the held
        grid's predicted spot centres, px), or with None in the whole frame."""
        u0 = v0 = 0
        crop, where = image, ""
        if around is not None:
            u0, v0, u1, v1 = self._region(around, image.shape)
            crop = image[v0:v1, u0:u1]
            where = f"in the region u {u0}..{u1 - 1}, v {v0}..{v1 - 1} px around the held grid: "
            if not crop.size:
                events.append(TrackEvent("detection failed", -1, self._frame,
                                         "the held grid is predicted outside the image"))
                return False
        elif self._acquired:
            where = f"in the whole frame (fewer than {HOLD_SPOTS} spots tracked for more than {HOLD_FRAMES} frames): "
        try:
            spots = grid_spots(crop, self.shape, self.polarity, **self._spot_options)
        except GridNotFound as exc:
            why = str(exc)
            if around is not None:
                edge = f", {exc.at_border} more at the region's edge" if exc.at_border else ""
                why = f"{exc.reason} (found {exc.n_spots} spots{edge}; a grid needs {exc.expected})"
            events.append(TrackEvent("detection failed", -1, self._frame, where + why))
            return False
        if u0 or v0:
            spots = dataclasses.replace(spots, centroids=spots.centroids + np.array([u0, v0], float))
        return self._adopt(spots, image, events)

    def _region(self, around, size) -> tuple[int, int, int, int]:
        """``(u0, v0, u1, v1)``, px: the pixels ``u0 <= u < u1``, ``v0 <= v < v1`` a
        detection of the held grid reads (see the module's docstring), corners on the
        detection's shrink blocks."""
        since = max(self._frame - self._seen, 1)
        grow = REGION_SPACINGS * self._spacing(self._pts) + float(np.max(self._semi)) + self.margin * since
        around = around[np.isfinite(around).all(axis=1)]
        if not len(around):
            return 0, 0, 0, 0
        f = int(self._spot_options.get("downsample", _DOWNSAMPLE))
        # Out to whole blocks, and to the image's edge (the last blocks of fewer than f
        # pixels with it).
        edge = np.array(size[::-1], float)
        lo = np.clip(np.floor((around.min(axis=0) - grow) / f) * f, 0, edge).astype(int)
        hi = np.clip(np.ceil((around.max(axis=0) + grow + 1) / f) * f, lo, edge).astype(int)
        return int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])

    def _adopt(self, spots, image, events) -> bool:
        """Take the grid's spots (in grid order) as the tracker's, keeping identities."""
        pts = spots.centroids
        perm = np.arange(len(pts))
        uncertain = ""
        cost = spacing = runner_up = np.inf
        if self._acquired:
            # Keep identities: the rotation of the new grid closest to the last known
            # (or homography-predicted) positions.
            perm, cost, runner_up = _match_rotation(pts, self._pts, self.shape)
            spacing = self._spacing(pts)
            if not self._tracked.any():
                uncertain = "every spot had been lost"
            elif cost > IDENTITY_TOLERANCE * spacing and runner_up < _CLEAR_WIN * cost:
                uncertain = (f"the grid is {cost / spacing:.1f} spacing from where it was "
                             f"(more than {IDENTITY_TOLERANCE}) and another rotation fits nearly as well")
        pts = pts[perm]
        was = self._tracked.copy()
        old_mass = self._mass.copy()
        self._vel[:] = 0.0
        if self._acquired and cost < spacing and runner_up >= _CLEAR_WIN * cost:
            # An unambiguous shift since the grid was last held: it goes on moving so, and
            # a steady motion of more than a window a frame is followed, not re-detected.
            self._vel = (pts - self._pts) / max(self._frame - self._seen, 1)
        self._pts = pts.copy()
        self._semi = spots.semi_axis[perm]
        self._crowded = spots.crowded[perm]
        self._round = spots.roundness[perm]
        self._angle = spots.angle[perm]
        self._radius = self._disc_radii(pts, self._semi)
        self._r0 = int(self._radius[0])
        self._one_radius = bool((self._radius == self._r0).all())
        self._fast = self._one_radius and not self._crowded.any()
        self._h = self._r0 + RING
        self._matrix = moment_matrix(self._r0, self._dark)
        self._far = float(np.min(self._radius - self._semi) - DEFAULT_MARGIN)
        # The reference mass in the tracker's own windows (the detector's differs by a
        # few per cent: other windows, plateau clipping).
        ok, _, mass, shape = self._measure(image, pts)
        self._mass = np.where(ok & (mass > 0), mass, (spots.contrast * spots.areas)[perm])
        self._spot_shape = relative_shapes(shape, ok & (mass > 0))
        if self._acquired and not uncertain:
            back = ~was & (old_mass > 0)
            # Relative to the ratio the spots tracked until now share (the grid came
            # nearer, turned or was lit differently meanwhile).
            kept = was & (old_mass > 0)
            shared = float(shared_ratio(self._mass[kept] / old_mass[kept], np.ones(int(kept.sum()), bool)))
            ratio = self._mass[back] / old_mass[back] / shared
            off = ~mass_in_range(ratio)
            if off.any():
                k = int(np.flatnonzero(back)[np.argmax(np.abs(np.log(ratio)))])
                uncertain = (f"spot {k} came back with {self._mass[k] / old_mass[k] / shared:.0%} of its mass "
                             "(against the others')")
        if not self._acquired:
            events.append(TrackEvent("acquired", -1, self._frame))
        elif uncertain:
            events.append(TrackEvent("acquired", -1, self._frame, f"identity uncertain: {uncertain}"))
        else:
            events.extend(TrackEvent("recovered", int(i), self._frame) for i in np.flatnonzero(~was))
        self._acquired = True
        self._tracked[:] = True
        self._seen = self._frame
        return True

    @staticmethod
    def _spacing(pts) -> float:
        """The grid's spacing in the image, px: the median nearest-neighbour distance."""
        d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(axis=2))
        np.fill_diagonal(d, np.inf)
        return float(np.median(d.min(axis=1)))

    def _disc_radii(self, pts, semi) -> np.ndarray:
        # The disc must hold the spot and its motion margin without reaching a
        # neighbour; a grid's spots are alike, so one radius (the largest that fits
        # everywhere) makes the whole update one matrix product.
        d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(axis=2)) - semi[None, :]
        np.fill_diagonal(d, np.inf)
        room = np.floor(d.min(axis=1) - _NEIGHBOUR_ROOM) - RING
        want = np.ceil(semi.max() + self.margin)
        return np.maximum(np.minimum(want, room), 1).astype(int)

    # --- one frame ------------------------------------------------------------------
    def update(self, image) -> TrackUpdate:
        """Measure the grid in the next image.

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            The next frame.

        Returns
        -------
        TrackUpdate
            The spots in grid order; when spots were lost, the detection's outcome
            (``detected``, or a ``"detection failed"`` event saying where it looked:
            the region around the held grid, or the whole frame).

        Raises
        ------
        TypeError
            If ``image`` is not a uint8 numpy array.
        ValueError
            If it is not 2-D or is empty.
        """
        image = _checks.image(image)
        self._frame += 1
        if self._fast:
            update = self._fast_update(image)
            if update is not None:
                return update
        events: list[TrackEvent] = []
        if not self._acquired or not self._tracked.any():
            # Nothing to start from (or every spot lost: a spot found in its old window
            # could be any spot of a grid that moved meanwhile): a detection, around
            # where the grid's last motion carries it while it is held.
            since = self._frame - self._seen
            around = None
            if self._acquired and since <= HOLD_FRAMES:
                around = np.concatenate([self._pts, self._pts + since * self._vel if self.predict else self._pts])
            detected = self._detect(image, events, around)
            return self._answer(events, detected)

        pred = self._pts + self._vel if self.predict else self._pts.copy()
        lost_before = ~self._tracked
        if lost_before.any() and self._tracked.sum() >= 4:
            pred[lost_before] = self._from_homography(lost_before)
        ok, cen, mass, shape, common, change, other, good = self._judge(image, pred)
        if not (good.all() and self._tracked.all()):
            for i in np.flatnonzero(self._tracked & ~good):
                events.append(TrackEvent("lost", int(i), self._frame,
                                         self._why(i, ok, mass, common, change, other, cen, pred)))
            for i in np.flatnonzero(lost_before & good):
                events.append(TrackEvent("recovered", int(i), self._frame))
            self._vel[good & lost_before] = 0.0
            self._vel[good & ~lost_before] = cen[good & ~lost_before] - self._pts[good & ~lost_before]
            self._pts[good] = cen[good]
            self._mass[good] += _MASS_RATE * (mass[good] - self._mass[good])
            self._spot_shape[good] += _SHAPE_RATE * (shape[good] - self._spot_shape[good])
        else:
            self._vel = cen - self._pts
            self._pts = cen
            self._mass += _MASS_RATE * (mass - self._mass)
            self._spot_shape += _SHAPE_RATE * (shape - self._spot_shape)
        self._tracked = good
        self._fast = self._one_radius and not self._crowded.any() and bool(good.all())
        detected = False
        if good.sum() >= min(HOLD_SPOTS, len(good)):
            self._seen = self._frame
        if not good.all():
            # Around where the spots were predicted and those tracked were measured (not
            # where this frame's homography puts the lost ones: after a jump, the few
            # windows that held a spot may be a neighbour's, in a line).
            held = self._frame - self._seen <= HOLD_FRAMES
            detected = self._detect(image, events, np.concatenate([pred, cen[good]]) if held else None)
            if not detected and self._tracked.sum() >= 4:
                # Next frame, search the lost spots where the others say they are.
                lost = ~self._tracked
                self._pts[lost] = self._from_homography(lost)
                self._vel[lost] = 0.0
        return self._answer(events, detected)

    def _judge(self, image, pred) -> tuple:
        """Measure every spot around its prediction ``pred`` (px) and test it against
        its running values: ``ok`` (its window was inside the image), centroid, mass,
        shape relative to the grid's, the mass ratio the spots share, the ``change`` of
        the spot's shape, ``other`` (the spot whose prediction it lies nearer to than
        to its own, -1 if none) and ``good``, whether it passed every test."""
        ok, cen, mass, shape = self._measure(image, pred)
        # A centroid far from its window's centre may have been cut by the disc's edge:
        # measure those again around where they are.
        with np.errstate(invalid="ignore"):
            far = ok & (np.abs(cen - np.rint(pred)).max(axis=1) > self._radius - self._semi - DEFAULT_MARGIN)
        if far.any():
            ok2, cen2, mass2, shape2 = self._measure(image, cen, far)
            cen[far], mass[far], shape[far], ok[far] = cen2[far], mass2[far], shape2[far], ok2[far]
        with np.errstate(invalid="ignore", divide="ignore"):
            common = float(shared_ratio(mass / self._mass, ok))
            good = ok & mass_in_range(mass / self._mass / common)
            shape = relative_shapes(shape, good)
            change = np.maximum(np.abs(shape[:, 0] / self._spot_shape[:, 0] - 1),
                                anisotropy_change(shape[:, 1:], self._spot_shape[:, 1:]))
            # A spot with no reference shape yet (its window was outside the image when
            # the grid was found) takes this frame's.
            unknown = ~np.isfinite(self._spot_shape).all(axis=1)
            change[unknown] = 0.0
            good &= change <= SHAPE_TOLERANCE
            # Nearer to another spot's prediction than to its own: an empty window's
            # noise led its second look onto a neighbour, or the grid moved by more than
            # half a spacing. Either way it is not this spot.
            d = np.sqrt(((cen[:, None] - pred[None]) ** 2).sum(axis=2))
            nearer = d < d.diagonal()[:, None]
        np.fill_diagonal(nearer, False)
        other = np.where(nearer.any(axis=1), np.where(nearer, d, np.inf).argmin(axis=1), -1)
        good &= other < 0
        self._spot_shape[unknown & good] = shape[unknown & good]
        return ok, cen, mass, shape, common, change, other, good

    def _fast_update(self, image):
        """The usual frame: every spot tracked, one window size, nothing odd, in one
        compiled call. Returns None (having changed nothing) when anything is odd, for
        the general path."""
        if not self.predict:
            self._vel[:] = 0.0
        cen = _fast.track(image, self._pts, self._vel, self._h, self._matrix, self._mass, self._spot_shape,
                          self._far, MASS_RANGE[0], MASS_RANGE[1], MASS_JUMP[0], MASS_JUMP[1], SHAPE_TOLERANCE,
                          _MASS_RATE, _SHAPE_RATE)
        if not len(cen):
            return None
        self._seen = self._frame
        return TrackUpdate(self._frame, cen, self._all, (), False)

    def _measure(self, image, centres, which=None):
        n = len(centres)
        height, width = image.shape
        ic = np.rint(np.nan_to_num(centres, nan=-1e6)).astype(np.intp)
        h = self._radius + RING
        ok = (ic[:, 0] >= h) & (ic[:, 0] < width - h) & (ic[:, 1] >= h) & (ic[:, 1] < height - h)
        if which is not None:
            ok &= which
        round_ok = ok & ~self._crowded
        if round_ok.all() and self._one_radius:
            # The usual case: every window the same size, one product.
            cen, mass, shape = centroids_from_sums(gather(image, ic, self._r0) @ moment_matrix(self._r0, self._dark),
                                                   ic)
            return ok, cen, mass, shape
        cen = np.full((n, 2), np.nan)
        mass = np.zeros(n)
        shape = np.full((n, 3), np.nan)
        for r in np.unique(self._radius[round_ok]):
            sel = round_ok & (self._radius == r)
            cen[sel], mass[sel], shape[sel] = centroids_from_sums(
                gather(image, ic[sel], int(r)) @ moment_matrix(int(r), self._dark), ic[sel])
        for i in np.flatnonzero(ok & self._crowded):
            # Crowded spots (a steep tilt) are measured over their own ellipse, as the
            # detector did.
            w = ellipse_moments(image, centres[i], self._semi[i] + DEFAULT_MARGIN,
                                self._semi[i] * self._round[i] + DEFAULT_MARGIN, self._angle[i], self._dark)
            if w is None:
                ok[i] = False
            else:
                cen[i], mass[i], shape[i] = w.centroids[0], w.mass[0], spot_shape(w.cov)[0]
        return ok, cen, mass, shape

    def _why(self, i, ok, mass, common, change, other, cen, pred) -> str:
        if not ok[i]:
            return "its window left the image"
        if other[i] >= 0:
            j = other[i]
            return (f"it lies nearer to where spot {j} should be ({np.hypot(*(cen[i] - pred[j])):.1f} px) than to "
                    f"where it should be ({np.hypot(*(cen[i] - pred[i])):.1f} px): another spot in its window")
        ratio = mass[i] / self._mass[i] if self._mass[i] > 0 else np.nan
        if not ratio > _EMPTY_WINDOW:
            return "no spot in its window (hidden, or moved out of the window)"
        ratio /= common
        if not mass_in_range(ratio):
            return mass_reason(ratio)
        return (f"its shape changed by {change[i]:.2f} against the other spots' (tolerance "
                f"{SHAPE_TOLERANCE}): another blob touching it, or partly hidden")

    def _from_homography(self, lost) -> np.ndarray:
        nodes = _lattice(*self.shape)
        H, _ = cv2.findHomography(nodes[~lost], self._pts[~lost], 0)
        if H is None:
            return self._pts[lost]
        return cv2.perspectiveTransform(nodes[lost].reshape(-1, 1, 2), H).reshape(-1, 2)

    def _answer(self, events, detected) -> TrackUpdate:
        pts = np.where(self._tracked[:, None], self._pts, np.nan)
        return TrackUpdate(self._frame, pts, self._tracked.copy(), tuple(events), detected)
