"""Tracking spots started from given positions, each in a window of its own size.

Where :class:`~labkit.vision.GridTracker` finds a whole grid by itself, a
:class:`SpotTracker` is told roughly where its spots are (a click, as ViSP's
``vpDot2::initTracking``), and follows any set of them: spots of different sizes,
on any background.

*Start.* Around each given position the image is thresholded half-way between the
local background (the median of a square patch's border; the patch grows until the
blob fits in it) and the most extreme pixel within ``search`` of the position; the
connected blob nearest the position is the spot. Its area at half contrast gives its
edge radius ``a``, and its measuring disc the radius ``ceil(a + margin)``: a small
dot beside a large disc gets a small window, clutter near a spot stays out of it.

*Each frame.* Every tracked spot is measured in a disc around its predicted position
(last position plus last motion) with the background-corrected moments of
:mod:`labkit.vision.moments`; the window is re-centred on the centroid until it stays
(a mean shift, a few passes at most). The measurement is accepted only if the spot
still looks like itself against its running values: its mass (contrast × area), its
spread (the trace of its second moments) and its anisotropy, each relative to the
change the tracked spots share (an approach, a tilt, a lighting change); if it moved no further
than ``search`` from the prediction; and if no other spot lies within its window.
Otherwise the spot is lost (``tracked`` False, its point NaN, an event saying why):
losing a spot is better than reporting one that is off. Its window's background
annulus must also be free of anything beyond half the spot's contrast (a blob or an
edge touching it). A lost spot is searched for, frame after frame, near its last
position moved by the tracked spots' median motion, with the start's threshold, and
taken back when it again looks like itself (a spot not found at the start is not
searched for: start again to take it). No search reads the whole frame: each looks in
a patch around the spot's search position, of half-size at most the larger of
``search + 4`` and ``max(16, 4 r)`` px (``r`` its disc's radius; 256 px at the start),
and takes only a blob within ``search`` of that position.
The mass test, the shared ratios and the answer are those of
:mod:`labkit.vision.track_checks`, shared with the grid tracker.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from labkit import _checks
from labkit.vision.moments import (
    RING,
    _centroids_from_sums as centroids_from_sums,
    _gather as gather,
    _moment_matrix as moment_matrix,
)
from labkit.vision.spots import MIN_CONTRAST
from labkit.vision.track_checks import (
    MASS_RANGE,
    MIN_SHARED,
    TrackEvent,
    TrackUpdate,
    _anisotropy_change as anisotropy_change,
    _mass_in_range as mass_in_range,
    _mass_reason as mass_reason,
    _median,
    _shared_ratio as shared_ratio,
)

__all__ = ["SpotTracker", "DEFAULT_SEARCH", "SPOT_MARGIN", "MASS_RANGE", "SPREAD_TOLERANCE",
           "ANISOTROPY_TOLERANCE", "RING_PIXELS", "AGREEMENT", "MAX_SPOTS", "MAX_SEARCH"]

#: How far, px, a given position may be from its spot's edge, and a spot from where its
#: motion put it: the ±1–3 px of a click, and a pixel to spare.
DEFAULT_SEARCH = 4.0
#: Largest ``search``, px.
MAX_SEARCH = 100.0
#: Pixels between a spot's edge (its radius at half contrast) and the edge of the disc
#: it is measured over, for the blur's tail. On ViSP's cube sequence (white dots of
#: 3.3 to 4.1 px radius, a face edge 6 px from some of them) 1 to 1.5 px keep every
#: centroid within 0.3 px of an Otsu threshold's, 2.5 px lets the edge in (1.4 px).
SPOT_MARGIN = 1.5
# MASS_RANGE (of labkit.vision.track_checks, shared with GridTracker): the range of a
# spot's mass over its running value, relative to the ratio the tracked spots share.
#: Largest relative change of a spot's spread (trace of its second moments) against its
#: running value, relative to the tracked spots' shared ratio: on the cube sequence,
#: 0.92 to 1.05 (synthetic, 0.99 to 1.01).
SPREAD_TOLERANCE = 0.15
#: Largest change of a spot's anisotropy (``((uu - vv)/2, uv)`` over the trace)
#: against its running value, less the change the tracked spots share: a circle's is 0,
#: an ellipse of axes ratio 0.8 reads 0.1. On the cube sequence, 0.032 at most
#: (synthetic, 0.005); a blob or an edge that has moved a spot's centroid by 0.5 to
#: 0.9 px, 0.06 to 0.1.
ANISOTROPY_TOLERANCE = 0.06
#: Pixels of a window's background annulus beyond half the spot's contrast for the
#: window to count as touched by something (a blob, an edge, a neighbour not tracked),
#: whose light would enter the background fit and soon the disc. A clean spot's annulus
#: holds none (its edge at half contrast lies ``margin`` inside the disc); on the cube
#: sequence, one pixel at most, in two frames; a blurred blob of 1 px radius, three.
RING_PIXELS = 3
#: Largest distance, px, between a spot's offset from its prediction and the median
#: offset of the others, for spots looked for together after a jerk left most windows
#: empty. On the cube sequence seen every 1 to 6 frames, the dots' prediction errors lie
#: within 1.6 px of their median (up to 13 px); a dot taken for another, a spacing.
AGREEMENT = 2.0
#: Most spots one tracker follows (the neighbour test compares every pair).
MAX_SPOTS = 1000
# Running-mean rates of a spot's values, per frame. With three spots or more tracked,
# the change they share (an approach, a tilt, a lighting change) moves every spot's
# values, and each spot's own difference is followed slowly: a blob creeping onto a
# spot, or an edge slowly hiding it, is not absorbed. With fewer, and for contrast and
# edge radius (the window's size), fast. By column of SpotTracker._ref, without and
# with a shared change; _NO_CHANGE is the shared change of fewer than three spots.
_SLOW_RATE, _RATE = 0.05, 0.3
_RATES = (np.full(6, _RATE), np.array([_SLOW_RATE] * 4 + [_RATE] * 2))
_NO_CHANGE = np.array([1.0, 1.0, 0.0, 0.0, 0.0])
# Re-centre a window when the centroid is further than this from its centre, px: past
# half a pixel, so that a centroid on a pixel's edge settles, and within what the
# disc's margin allows without cutting the spot's tail (0.5 and 1.0 give the same
# centroids to 0.001 px rms on synthetic grids). On the cube sequence 0.8 measures 1.04
# windows a spot and frame, 0.6 1.12.
_RECENTRE = 0.8
_PASSES = 4  # measuring passes in a frame at most: at the prediction, then re-centred
# A window whose spot's contrast fell below this fraction of its running contrast
# holds no spot (the background's texture), as opposed to part of one: _NO_SPOT.
_EMPTY_WINDOW = 0.5
_NO_SPOT = "no spot in its window (hidden, or moved out of it)"
_MAX_PATCH = 256  # largest patch half-size, px, the start grows to around a position


@lru_cache(maxsize=64)
def _window_index(radius: int) -> tuple:
    """Indices, in a window of :func:`labkit.vision.moments.gather`, of its disc's
    pixels then of its annulus's, and the number of the disc's."""
    h = radius + RING
    y, x = np.mgrid[-h:h + 1, -h:h + 1]
    r2 = (x * x + y * y).ravel()
    disc = np.flatnonzero(r2 <= radius**2)
    return np.concatenate([disc, np.flatnonzero((r2 > radius**2) & (r2 <= (radius + RING) ** 2))]), len(disc)


def _measure(image, ic, radii, dark):
    """Moments of spots in windows around integer centres ``ic`` (every window inside
    the image), disc radii ``radii``: an (n, 9) array of ``u, v`` (px), then the
    columns of ``SpotTracker._ref`` (mass, spread, anisotropy ``e1, e2``, contrast,
    edge radius: the radius of the disc's area beyond half contrast), then the number
    of the annulus's pixels beyond half contrast."""
    out = np.empty((len(ic), 9))
    groups = [radii[0]] if (radii == radii[0]).all() else np.unique(radii)
    for r in groups:
        sel = slice(None) if len(groups) == 1 else np.flatnonzero(radii == r)
        r = int(r)
        W = gather(image, ic[sel], r)
        S = W @ moment_matrix(r, dark)
        with np.errstate(all="ignore"):
            cen, mass, shape = centroids_from_sums(S, ic[sel])
        index, nd = _window_index(r)
        pix = W[:, index]
        bg = S[:, 6].astype(np.float64)
        ext = (pix[:, :nd].min(axis=1) if dark else pix[:, :nd].max(axis=1)).astype(np.float64)
        level = (np.ceil if dark else np.floor)((bg + ext) / 2).clip(0, 255).astype(np.uint8)[:, None]
        beyond = pix < level if dark else pix > level
        out[sel, :2], out[sel, 2], out[sel, 3:6] = cen, mass, shape
        out[sel, 6] = bg - ext if dark else ext - bg
        out[sel, 7] = np.sqrt(beyond[:, :nd].sum(axis=1) / np.pi)
        out[sel, 8] = beyond[:, nd:].sum(axis=1)
    return out


def _inside(ic, radii, shape) -> np.ndarray:
    h = radii + RING
    return (ic[:, 0] >= h) & (ic[:, 0] < shape[1] - h) & (ic[:, 1] >= h) & (ic[:, 1] < shape[0] - h)


def _look(image, centres, radii, dark):
    """Measure spots around ``centres`` (px), re-centring each window on its centroid
    until it stays (``_PASSES`` at most): ``inside`` (the window stayed inside the
    image), ``settled`` (the last centroid lies within ``_RECENTRE`` of its window's
    centre) and the (n, 9) measurements of :func:`_measure` (NaN where none)."""
    n = len(centres)
    ic = np.rint(np.clip(centres, -1e9, 1e9)).astype(np.intp)  # (finite: positions, predictions)
    inside = _inside(ic, radii, image.shape)
    out = np.full((n, 9), np.nan)
    todo = np.flatnonzero(inside)
    for _ in range(_PASSES):
        if not len(todo):
            break
        m = _measure(image, ic[todo], radii[todo], dark)
        out[todo] = m
        with np.errstate(invalid="ignore"):
            offset = np.abs(m[:, :2] - ic[todo]).max(axis=1)
        moved = ~(offset <= _RECENTRE)
        # A centroid outside its disc is not that of a spot's part (an empty window's
        # noise, a negative mass): the window does not follow it.
        todo = todo[moved & (offset <= radii[todo])]
        if len(todo):
            ic[todo] = np.rint(out[todo, :2]).astype(np.intp)
            gone = ~_inside(ic[todo], radii[todo], image.shape)
            inside[todo[gone]] = False
            todo = todo[~gone]
    with np.errstate(invalid="ignore"):
        settled = np.abs(out[:, :2] - ic).max(axis=1) <= _RECENTRE
    return inside, settled, out


def _find(image, p, search, dark, min_contrast, max_half=_MAX_PATCH):
    """The blob nearest ``p`` (px) within ``search``: ``(centre, edge radius)`` from its
    threshold at half contrast, or a string saying why there is none. The patch around
    ``p`` grows (to ``max_half``) until its border is background (the blob's contrast
    shows it: inside a large spot, a patch first sees only the spot) and holds the blob."""
    height, width = image.shape
    if not (-search <= p[0] <= width - 1 + search and -search <= p[1] <= height - 1 + search):
        return "its position is outside the image"
    u, v = int(round(min(max(p[0], 0), width - 1))), int(round(min(max(p[1], 0), height - 1)))
    h = int(np.ceil(search)) + 4
    while True:
        u0, u1, v0, v1 = max(u - h, 0), min(u + h, width - 1), max(v - h, 0), min(v + h, height - 1)
        patch = image[v0:v1 + 1, u0:u1 + 1].astype(np.float64) * (-1.0 if dark else 1.0)
        y, x = np.mgrid[v0:v1 + 1, u0:u1 + 1]
        d2 = (x - p[0]) ** 2 + (y - p[1]) ** 2
        near = d2 <= search**2
        if not near.any():
            return "its position is outside the image"
        border = np.concatenate([patch[0], patch[-1], patch[1:-1, 0], patch[1:-1, -1]])
        bg, ext = float(np.median(border)), float(patch[near].max())
        if ext - bg >= min_contrast:
            mask = (patch > (bg + ext) / 2).astype(np.uint8)
            _, labels = cv2.connectedComponents(mask, connectivity=8)
            blob = labels == labels.flat[int(np.argmin(np.where(near & (mask > 0), d2, np.inf)))]
            sides = blob[0].any(), blob[-1].any(), blob[:, 0].any(), blob[:, -1].any()
            if not any(sides):
                return np.array([x[blob].mean(), y[blob].mean()]), float(np.sqrt(blob.sum() / np.pi))
            if (sides[0] and v0 == 0) or (sides[1] and v1 == height - 1) or (sides[2] and u0 == 0) or \
                    (sides[3] and u1 == width - 1):
                return "its blob reaches the image border"
        if h >= max_half:
            if ext - bg >= min_contrast:
                return f"its blob is larger than {2 * max_half + 1} px, or joins a larger region"
            return (f"no spot within {search:g} px of its position (contrast {ext - bg:.0f} grey levels, "
                    f"less than {min_contrast:g})")
        h = min(2 * h, max_half)


class SpotTracker:
    """Follow spots, started from given positions, through a sequence of images.

    Parameters
    ----------
    polarity : {"dark", "bright"}
        Black spots on a bright background, or white spots on a dark one.
    search : float
        How far, px, a given position may be from its spot, and a spot may move
        between frames beyond its predicted motion, from 0.5 to :data:`MAX_SEARCH`.
    margin : float
        Pixels between a spot's edge (its radius at half contrast) and the edge of the
        disc it is measured over, for the blur's tail, from 0.5 to :data:`MAX_SEARCH`.
    min_contrast : float
        Smallest depth (height, for bright spots) of a spot below (above) its local
        background, grey levels, for a start or a search to take it, from 1 to 255.
    predict : bool
        Predict each spot's position from its last motion (constant velocity in the
        image); without it, windows open at the last positions.

    Raises
    ------
    TypeError
        If ``polarity`` is not a string, ``search``, ``margin`` or ``min_contrast``
        not a number, or ``predict`` not a bool.
    ValueError
        If ``polarity`` is unknown, or a number is out of its range.

    Examples
    --------
    >>> tracker = SpotTracker("bright")            # doctest: +SKIP
    >>> update = tracker.start(frames[0], clicks)  # doctest: +SKIP
    >>> for image in frames[1:]:                   # doctest: +SKIP
    ...     update = tracker.update(image)
    ...     use(update.points[update.tracked])
    """

    def __init__(self, polarity: str = "dark", *, search: float = DEFAULT_SEARCH, margin: float = SPOT_MARGIN,
                 min_contrast: float = MIN_CONTRAST, predict: bool = True):
        self._dark = _checks.polarity(polarity)
        self.polarity = polarity
        self.search = _checks.number("search", search, minimum=0.5, maximum=MAX_SEARCH, unit="px")
        self.margin = _checks.number("margin", margin, minimum=0.5, maximum=MAX_SEARCH, unit="px")
        self.min_contrast = _checks.number("min_contrast", min_contrast, minimum=1.0, maximum=255.0, unit="grey levels")
        self.predict = _checks.flag("predict", predict)
        self.reset()

    def reset(self) -> None:
        """Forget the spots: the next call must be :meth:`start`."""
        self._size, self._frame = None, -1
        self._set_spots(0)

    def _set_spots(self, n: int) -> None:
        self._pos = np.full((n, 2), np.nan)  # last measured (or, lost, searched) positions
        self._vel = np.zeros((n, 2))
        self._tracked = np.zeros(n, dtype=bool)
        self._known = np.zeros(n, dtype=bool)  # measured once: its running values hold
        # Running values, the columns of _measure after (u, v): mass (grey levels × px²),
        # spread (px²), anisotropy e1, e2, contrast (grey levels), edge radius (px).
        self._ref = np.zeros((n, 6))
        self._radius = np.ones(n, dtype=np.intp)  # measuring disc, px

    @property
    def points(self) -> np.ndarray:
        """Last measured positions, shape (n, 2), px; NaN for spots not tracked."""
        return np.where(self._tracked[:, None], self._pos, np.nan)

    @property
    def radii(self) -> np.ndarray:
        """Each spot's radius at half contrast, shape (n,), px (NaN until it is measured)."""
        return np.where(self._known, self._ref[:, 5], np.nan)

    # --- the start ------------------------------------------------------------------
    def start(self, image, points) -> TrackUpdate:
        """Take the spots nearest ``points`` in ``image``, and track them from there.

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            The first frame (frame 0); later frames must have its size.
        points : array_like, shape (n, 2)
            Rough positions ``(u, v)`` of the spots, px, each within ``search`` of its
            spot's centre and nearer to it than to any other; 1 to :data:`MAX_SPOTS`.

        Returns
        -------
        TrackUpdate
            Frame 0: each spot's centroid, and a ``"lost"`` event saying why for each
            spot that was not found; an ``"acquired"`` event (spot -1) if any was.

        Raises
        ------
        TypeError
            If ``image`` is not a uint8 numpy array or ``points`` not real numbers.
        ValueError
            If ``image`` is not 2-D or is empty, or ``points`` is not of shape (n, 2),
            not finite, empty or longer than :data:`MAX_SPOTS`.
        """
        image = _checks.image(image)
        pts = _checks.points("points", points, max_count=MAX_SPOTS)
        if not len(pts):
            raise ValueError("points must hold at least one position (u, v), px")
        self._size, self._frame = image.shape, 0
        self._set_spots(len(pts))
        self._pos[:] = pts
        lost = {}
        found = np.zeros(len(pts), dtype=bool)
        centres = pts.copy()
        for i, p in enumerate(pts):
            got = _find(image, p, self.search, self._dark, self.min_contrast)
            if isinstance(got, str):
                lost[i] = got
            else:
                centres[i], found[i] = got[0], True
                self._radius[i] = self._disc(got[1])
        lost.update(self._accept(image, centres, found, "start", pts))
        events = [TrackEvent("acquired", -1, 0)] if self._tracked.any() else []
        return self._answer(events + [TrackEvent("lost", i, 0, lost[i]) for i in sorted(lost)])

    def _disc(self, edge):  # measuring disc radius, px, for a spot of edge radius edge
        return np.maximum(np.ceil(edge + self.margin), 1).astype(np.intp)

    def _accept(self, image, centres, which, mode: str, expected, agree=False) -> dict:
        """Measure spots ``which`` around ``centres``, take those that pass the tests
        and return the others' reasons, ``{spot: reason}``.

        Each spot must lie within ``search`` of where it is ``expected`` (of its edge,
        for a search), nearer to there than to where any other is. ``mode``:
        ``"start"`` (it needs only to be measurable and uncrowded), ``"track"`` (it
        must look like itself, relative to the spots' shared change) or ``"search"``
        (it must look like itself; if ``agree``, see :func:`_agree`).
        """
        idx = np.flatnonzero(which)
        if not len(idx):
            return {}
        inside, settled, m = _look(image, centres[idx], self._radius[idx], self._dark)
        reach = np.full(len(idx), self.search)
        if mode == "search":
            reach += self._ref[idx, 5]
        judged = np.full(len(idx), mode != "start")
        reasons, common = self._judge(idx, expected, inside, settled, m, reach, judged, mode == "track")
        if mode == "track":
            self._common = common
        if agree:
            reasons = _agree(m[:, :2] - expected[idx], reasons)
        good = np.array([k not in reasons for k in range(len(idx))], dtype=bool)
        self._tracked[idx[~good]] = False
        self._take(idx[good], m[good], common)
        return {int(idx[k]): why for k, why in reasons.items()}

    def _judge(self, idx, expected, inside, settled, m, reach, judged, shared) -> tuple:
        """Why measurements ``m`` of spots ``idx`` are not those spots, ``{row: reason}``
        for those that are not: against where every spot is ``expected`` (NaN where not
        known), each spot's running values where ``judged`` (and, if ``shared``,
        relative to the change they share), and its neighbours. Also the shared change:
        mass and spread ratios, anisotropy change, and whether three spots or more told
        it."""
        ref = self._ref[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            usable = inside & settled & (m[:, 2] > 0) & (m[:, 3] > 0) & (m[:, 6] > 0)
            ratio = m[:, 2:4] / ref[:, :2]
            change = m[:, 4:6] - ref[:, 2:4]
            common = _shared(ratio, change, usable & judged) if shared else _NO_CHANGE
            ratio /= common[:2]
            contrast = m[:, 6] / ref[:, 4]
            aniso = anisotropy_change(change, common[2:4])
            jump = np.sqrt(((m[:, :2] - expected[idx]) ** 2).sum(axis=1))
            odd = judged & ~((contrast >= _EMPTY_WINDOW) & mass_in_range(ratio[:, 0])
                             & (np.abs(ratio[:, 1] - 1) <= SPREAD_TOLERANCE) & (aniso <= ANISOTROPY_TOLERANCE))
            bad = np.flatnonzero(~usable | odd | ~(jump <= reach) | (m[:, 8] >= RING_PIXELS))
        reasons = {int(k): _why(inside[k], usable[k], judged[k], ratio[k], contrast[k], aniso[k], jump[k], reach[k],
                                m[k, 8]) for k in bad}
        return self._crowded(idx, m, reasons, expected, jump), common

    def _crowded(self, idx, m, reasons, expected, jump) -> dict:
        """``reasons`` with, for each spot still good, another spot within its window,
        or one expected nearer to it than it is to where it was expected (``jump``)."""
        if len(self._pos) < 2 or len(reasons) == len(idx):
            return reasons
        n = len(self._pos)
        pos = np.where(self._tracked[:, None], self._pos, np.nan)
        good = np.array([k not in reasons for k in range(len(idx))], dtype=bool)
        pos[idx] = np.where(good[:, None], m[:, :2], np.nan)
        rows = np.flatnonzero(good)
        own = idx[rows]
        edge = self._ref[:, 5].copy()
        edge[idx] = m[:, 7]
        # No other spot's edge in the window, no other spot's expected place nearer.
        limit = np.concatenate([(self._radius[own] + RING)[:, None] + edge, np.repeat(jump[rows, None], n, 1)], 1)
        with np.errstate(invalid="ignore"):
            d = np.sqrt(((pos[own][:, None] - np.concatenate([pos, expected])[None]) ** 2).sum(axis=2))
            d[np.arange(len(rows)), own] = d[np.arange(len(rows)), n + own] = np.inf
            room = d - limit
            near = np.flatnonzero((room < 0).any(axis=1))
        for r in near:
            j = int(np.nanargmin(room[r, :n] if (room[r, :n] < 0).any() else d[r, n:]))
            reasons[int(rows[r])] = (
                f"spot {j} lies within its window ({d[r, j]:.1f} px away): the two cannot be measured apart"
                if room[r, j] < 0 else f"it is nearer to where spot {j} should be ({d[r, n + j]:.1f} px) than to "
                f"where it should be ({jump[rows[r]]:.1f} px)")
        return reasons

    def _take(self, idx, m, common) -> None:
        """Accept measurements ``m`` (rows of :func:`_measure`) of spots ``idx``, whose
        running values first move by the ``common`` change of :func:`_shared`."""
        ref = self._ref[idx]
        ref[:, :2] *= common[:2]
        ref[:, 2:4] += common[2:4]
        rate = _RATES[bool(common[4])]
        ref += rate * (m[:, 2:8] - ref)
        back = ~self._tracked[idx]
        if back.any():
            ref = np.where(self._known[idx][:, None], ref, m[:, 2:8])
            self._vel[idx] = np.where(back[:, None], 0.0, m[:, :2] - self._pos[idx])
        else:
            self._vel[idx] = m[:, :2] - self._pos[idx]
        self._ref[idx] = ref
        self._pos[idx] = m[:, :2]
        self._radius[idx] = self._disc(ref[:, 5])
        self._known[idx] = True
        self._tracked[idx] = True

    # --- each frame -----------------------------------------------------------------
    def update(self, image) -> TrackUpdate:
        """Measure the spots in the next image.

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            The next frame, of the size of the one the tracker was started on.

        Returns
        -------
        TrackUpdate
            The spots' centroids (NaN where not tracked), ``"lost"`` events saying
            why, ``"recovered"`` events for lost spots found again.

        Raises
        ------
        TypeError
            If ``image`` is not a uint8 numpy array.
        ValueError
            If it is not 2-D, is empty, or is not of the size of the first frame.
        RuntimeError
            If the tracker has not been started (:meth:`start`).
        """
        image = _checks.image(image)
        if self._size is None:
            raise RuntimeError("the tracker has no spots: call start(image, points) first")
        if image.shape != self._size:
            raise ValueError(f"image must be {self._size[1]}x{self._size[0]} px (width x height), as the frame "
                             f"the tracker was started on, got {image.shape[1]}x{image.shape[0]}")
        self._frame += 1
        before = self._tracked.copy()
        self._common = _NO_CHANGE
        pred = self._pos + self._vel if self.predict else self._pos.copy()
        expected = np.where(before[:, None], pred, self._pos)  # (lost: where they are searched for)
        expected[~self._known] = np.nan
        lost = self._accept(image, pred, before, "track", expected)
        # Spots are looked for again (an empty window's within search of its prediction,
        # those lost before where the tracked spots' motion puts them) while that motion
        # is known: most spots, and three, tracked (or the only spot); else a spot could
        # be taken for another. After a jerk that emptied most windows, those found must
        # agree on the jerk.
        kept = int((before & self._tracked).sum())
        known = len(before) == 1 or (kept >= min(3, int(self._known.sum())) and 2 * kept >= before.sum())
        again = np.zeros(len(before), dtype=bool)
        again[[i for i, why in lost.items() if why == _NO_SPOT]] = True
        if known or again.sum() >= 3:
            was = self._pos.copy()
            for i in self._search(image, again, pred, np.where(self._tracked[:, None], self._pos, expected),
                                  agree=not known):
                self._vel[i] = self._pos[i] - was[i]
                del lost[i]
        self._follow(before)
        found = []
        if known:
            found = self._search(image, ~self._tracked & ~before & self._known, self._pos,
                                 np.where(self._known[:, None], self._pos, np.nan))
        return self._answer([TrackEvent("lost", i, self._frame, lost[i]) for i in sorted(lost)]
                            + [TrackEvent("recovered", i, self._frame) for i in found])

    def _search(self, image, which, near, expected, agree=False) -> list:
        """Look for spots ``which`` near ``near`` with the start's threshold; take those
        that look like themselves (and, if ``agree``, agree on their offsets from
        ``expected``) and return them."""
        centres = near.copy()
        for i in np.flatnonzero(which):
            got = _find(image, near[i], self.search, self._dark, self.min_contrast, max(16, 4 * int(self._radius[i])))
            if isinstance(got, str):
                which[i] = False
            else:
                centres[i] = got[0]
        failed = self._accept(image, centres, which, "search", expected, agree)
        return [int(i) for i in np.flatnonzero(which) if i not in failed]

    def _follow(self, before) -> None:
        """Move the lost spots' search positions with the spots tracked in the last two
        frames (the affine motion of three or more, or their median translation), and
        their running values by the change those share."""
        kept = before & self._tracked
        lost = ~self._tracked
        if not kept.any() or not lost.any():
            return
        now = self._pos[kept]
        was = np.column_stack([now - self._vel[kept], np.ones(len(now))])
        A, _, rank, _ = np.linalg.lstsq(was, now, rcond=None) if len(now) >= 3 else (None, None, 0, None)
        if rank == 3:
            self._pos[lost] = np.column_stack([self._pos[lost], np.ones(int(lost.sum()))]) @ A
        else:
            self._pos[lost] += _median(self._vel[kept])
        self._ref[lost, :2] *= self._common[:2]
        self._ref[lost, 2:4] += self._common[2:4]

    def _answer(self, events) -> TrackUpdate:
        return TrackUpdate(self._frame, self.points, self._tracked.copy(), tuple(events), False)


def _shared(ratio, change, usable) -> np.ndarray:
    """The change the ``usable`` spots share: their mass and spread ratios (columns of
    ``ratio``, :func:`~labkit.vision.track_checks._shared_ratio`) and median anisotropy
    change, then 1 (enough spots told it); or ``_NO_CHANGE`` with fewer."""
    if usable.sum() < MIN_SHARED:
        return _NO_CHANGE
    return np.concatenate([shared_ratio(ratio, usable), _median(change[usable]), [1.0]])


def _agree(offset, reasons) -> dict:
    """``reasons`` with, if fewer than half the spots (or than three) are good, every
    one; else each good one whose ``offset`` (px) is further than ``AGREEMENT`` from
    the good ones' median."""
    good = np.array([k not in reasons for k in range(len(offset))], dtype=bool)
    if good.sum() < max(3, len(offset) / 2):
        return {k: reasons.get(k, "too few spots found to agree on their motion") for k in range(len(offset))}
    off = np.sqrt(((offset - _median(offset[good])) ** 2).sum(axis=1))
    for k in np.flatnonzero(good & ~(off <= AGREEMENT)):
        reasons[int(k)] = f"its offset disagrees with the other spots' by {off[k]:.1f} px"
    return reasons


def _why(inside, usable, judged, ratio, contrast, aniso, jump, reach, ring) -> str:
    """The reason for a spot's loss, from the tests of ``SpotTracker._judge``."""
    if not inside:
        return "its window left the image"
    if not usable or (judged and not contrast >= _EMPTY_WINDOW):
        return _NO_SPOT
    if not jump <= reach:
        if not judged:  # a start: measured against the position given, not a prediction
            return f"its centre is {jump:.1f} px from the position given (more than {reach:.1f} px)"
        return f"it moved {jump:.1f} px from where its motion put it (more than {reach:.1f} px)"
    if ring >= RING_PIXELS:
        return f"{ring:.0f} px of its window's background ring are beyond half its contrast: a blob or an edge near it"
    if not mass_in_range(ratio[0]):
        return mass_reason(ratio[0])
    what = (f"its spread changed by {ratio[1] - 1:+.0%} (tolerance {SPREAD_TOLERANCE:.0%})"
            if not abs(ratio[1] - 1) <= SPREAD_TOLERANCE else
            f"its shape changed by {aniso:.2f} (tolerance {ANISOTROPY_TOLERANCE})")
    return what + ": a blob touching it, or partly hidden"
