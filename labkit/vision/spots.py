"""Spot detection: every dark (or bright) blob with a subpixel centroid.

Two scales. Blobs are *found* on a copy of the image shrunk by block averaging
(:func:`shrink`: it averages the noise away), thresholded half-way between its
darkest and brightest levels and labelled with ``cv2.connectedComponentsWithStats``.
They are *measured* at full resolution: each blob's intensity-weighted centroid, from
the background-corrected moments of :mod:`labkit.vision.moments`, in two looks. A
window wide enough for the coarse extent (and the coarse centre's error) gives a first
look at every second pixel: the spot's offset, size and depth. The moments are then
taken over the smallest disc that holds the spot and its blur, centred on the first
look's centroid (:func:`recentred`), which keeps the noise down. Spots whose
neighbours (a steep tilt) or the image border leave no room for that disc are measured
over ellipses fitted to their own shape, one by one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from labkit._checks import number
from labkit.vision import _fast
from labkit import _checks
from labkit.vision._ordering import lattice_groups
from labkit.vision.moments import (
    PLATEAU,
    RING,
    WindowMoments,
    _clip_to_plateau as clip_to_plateau,
    _gather as gather,
    _moment_matrix as moment_matrix,
    _moments_from_sums as moments_from_sums,
    _plateau_level as plateau_level,
)

__all__ = ["Spots", "detect_spots", "MIN_CONTRAST", "MAX_MARGIN", "SPOT_OPTIONS"]

#: Smallest difference, grey levels, between the brightest and darkest parts of the
#: shrunk image for it to hold any spot; below it the image is blank or saturated.
#: Ten times the noise of a good CCD (≈2 grey levels); an assumption of this module.
MIN_CONTRAST = 20.0

#: Margin, px, between a spot's measured semi-major axis and the edge of the disc its
#: moments are taken over: the blur's tail, 3σ for an optical blur of σ up to 1 px.
DEFAULT_MARGIN = 3.0
#: Largest ``margin``, px: for a blur of σ up to 30 px, where no spot of the course's
#: images would be left to measure. The margin widens every window, whose moment matrices
#: grow with its square.
MAX_MARGIN = 100.0
#: The options of :func:`detect_spots` that :func:`labkit.vision.detect_grid` and the
#: tracker pass on.
SPOT_OPTIONS = ("downsample", "min_area", "max_area", "min_roundness", "margin")
# Pixel step of the first look at each blob (its offset, size and depth, which choose
# the measuring disc, to a whole pixel, and the plateau level): every second pixel of
# every second row: a quarter of the pixels. Against the look at every pixel, over 667
# isolated spots of 60 random grid views (noise 2, blur 0.8): semi-axis within 0.06 px
# rms, offset 0.03 px rms, depth 0.9 % rms; the disc's whole-pixel radius changes for
# one spot in 25, and the centroid accuracy not at all (0.0387 vs 0.0386 px rms).
FIRST_LOOK_STEP = 2
# Smaller discs offered inside a blob's first window, px: the first window overshoots
# the spot by the coarse extent's error (the shrink factor) and by the spread of sizes
# across a grid seen in perspective.
_INNER_SPAN = 10


@dataclass(frozen=True)
class Spots:
    """The spots found in an image, in no particular order.

    Attributes
    ----------
    centroids : numpy.ndarray, shape (n, 2)
        Intensity-weighted centroids ``(u, v)``, px.
    areas : numpy.ndarray, shape (n,)
        Area of the uniform ellipse with the same second moments, px².
    roundness : numpy.ndarray, shape (n,)
        Minor over major axis of that ellipse (1: a circle).
    contrast : numpy.ndarray, shape (n,)
        Mean depth of the spot below (above, for bright spots) its background, grey levels.
    semi_axis : numpy.ndarray, shape (n,)
        Semi-major axis of the spot (with its blur), px: ``2·sqrt`` of the largest
        second moment.
    angle : numpy.ndarray, shape (n,)
        Direction of the major axis, rad from the ``u`` axis towards ``v``.
    crowded : numpy.ndarray, shape (n,), bool
        The spot's neighbours stood too close for the full measuring disc; its centroid
        is less accurate.
    at_border : int
        Blobs left out because they touch the image border or lie too close to it
        to be measured (a spot partly outside the image).
    image_contrast : float
        Brightest minus darkest level of the shrunk image, grey levels.
    threshold : float
        Grey level that separated blobs from background.
    """

    centroids: np.ndarray
    areas: np.ndarray
    roundness: np.ndarray
    contrast: np.ndarray
    semi_axis: np.ndarray
    angle: np.ndarray
    crowded: np.ndarray
    at_border: int
    image_contrast: float
    threshold: float

    def __len__(self) -> int:
        return len(self.centroids)

    def take(self, index) -> "Spots":
        """The spots at ``index``, in that order.

        Parameters
        ----------
        index : array_like of int or of bool
            Indices into the spots (each from ``-len(self)`` to ``len(self) - 1``), or a
            boolean mask of ``len(self)`` elements.

        Returns
        -------
        Spots

        Raises
        ------
        TypeError
            If ``index`` holds other than integers or bools.
        ValueError
            If it is not 1-D, a mask of the wrong length or an index out of range.
        """
        n = len(self)
        if isinstance(index, (str, bytes)) or index is None:
            raise TypeError(f"index must be integers or a boolean mask, got {index!r}")
        try:
            idx = np.asarray(index)
        except (TypeError, ValueError):
            raise ValueError(f"index must be a 1-D array of integers or a boolean mask, got {index!r}") from None
        if idx.ndim != 1:
            raise ValueError(f"index must be 1-D, got shape {idx.shape}")
        if idx.dtype == bool:
            if idx.size != n:
                raise ValueError(f"a boolean index must have {n} elements (one per spot), got {idx.size}")
        elif idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"index must be integers or a boolean mask, got {idx.dtype} values")
        elif idx.size and (idx.min() < -n or idx.max() >= n):
            raise ValueError(f"index must be from {-n} to {n - 1} (there are {n} spots), got "
                             f"{idx.min() if idx.min() < -n else idx.max()}")
        if idx.size == 0:
            idx = np.zeros(0, np.intp)
        return self._take(idx.astype(np.intp) if idx.dtype != bool else idx)

    def _take(self, index) -> "Spots":
        return Spots(self.centroids[index], self.areas[index], self.roundness[index],
                     self.contrast[index], self.semi_axis[index], self.angle[index], self.crowded[index],
                     self.at_border, self.image_contrast, self.threshold)


def shrink(image: np.ndarray, factor: int) -> np.ndarray:
    """The image in which blobs are found: each ``factor × factor`` block replaced by
    the mean, rounded half up, of its middle ``ceil(factor / 2)`` rows.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        Height and width multiples of ``factor``.
    factor : int
        Shrink factor, >= 1.

    Returns
    -------
    numpy.ndarray, shape (height // factor, width // factor), uint8

    Notes
    -----
    Half the rows: the blobs to be found are several blocks tall, the noise is
    averaged over ``factor²/2`` pixels (σ/√8 for the default 4), and reading the
    image from memory is most of the shrink's time, which the skipped rows halve.
    """
    f = int(factor)
    count, first = _fast.shrink_rows(f)
    h, w = image.shape[0] // f, image.shape[1] // f
    blocks = image[: h * f, : w * f].reshape(h, f, w, f)[:, first:first + count]
    n = f * count
    return ((blocks.sum(axis=(1, 3), dtype=np.uint32) + n // 2) // n).astype(np.uint8)


def _empty(at_border: int, contrast: float, threshold: float) -> Spots:
    z = np.zeros(0)
    return Spots(np.zeros((0, 2)), z, z, z, z, z, np.zeros(0, bool), at_border, contrast, threshold)


def detect_spots(image, polarity: str = "dark", *, downsample: int = 4, min_area: float = 12.0,
                 max_area: float | None = None, min_roundness: float = 0.2, margin: float = DEFAULT_MARGIN) -> Spots:
    """Find every spot in a grey image and measure it with subpixel accuracy.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    polarity : {"dark", "bright"}
        Black spots on white (the paper's targets, §2) or white spots on black.
    downsample : int
        Shrink factor of the image in which blobs are found. Spots must stay at least
        about two pixels across after it: 4 suits spots of 10 px and more, 2 spots of
        5 px and more, 1 anything.
    min_area, max_area : float
        Blobs whose area, px² at full resolution, falls outside are left out (default
        ``max_area``: a quarter of the image).
    min_roundness : float
        Blobs more elongated than this (minor/major axis) are left out: lines, edges,
        merged spots.
    margin : float
        Pixels added around a spot's semi-major axis for the blur's tail (default
        :data:`DEFAULT_MARGIN`, enough for a blur of σ ≤ 1 px; raise it for a more
        blurred image).

    Returns
    -------
    Spots
        Possibly empty: a blank, saturated or low-contrast image holds no spots.

    Raises
    ------
    TypeError
        If the image is not a uint8 numpy array; if ``polarity`` is not a string,
        ``downsample`` not an integer, or an area, ``min_roundness`` or ``margin`` not a
        number.
    ValueError
        If the image is not 2-D, is empty, or is smaller than four times the shrink
        factor; for an unknown polarity, a ``downsample`` below 1, a negative or
        non-finite area or margin, a margin above :data:`MAX_MARGIN`,
        ``max_area < min_area``, or ``min_roundness`` outside [0, 1].
    """
    s = _settings(image, polarity, downsample, min_area, max_area, min_roundness, margin)
    spots = compiled_spots(s)
    if spots is not None:
        return spots
    return _detect_reference(s.image, s.dark, s.downsample, s.min_area, s.max_area, s.min_roundness, s.margin)


def compiled_spots(s: _Settings) -> Spots | None:
    """:func:`detect_spots` by the compiled kernel, or None when it leaves the image to
    the reference path (crowded spots, windows of different sizes, no numba)."""
    if _fast.ENABLED:
        found = compiled(_fast.detect, s)
        if found is not None:
            return _spots_from_kernel(*found)
    return None


class _Settings(NamedTuple):
    """:func:`detect_spots`'s arguments, checked (a named tuple: a frozen dataclass
    takes microseconds to make, a noticeable part of a detection)."""

    image: np.ndarray
    dark: bool
    downsample: int
    min_area: float
    max_area: float
    min_roundness: float
    margin: float


def _settings(image, polarity="dark", downsample=4, min_area=12.0, max_area=None, min_roundness=0.2,
              margin=DEFAULT_MARGIN) -> _Settings:
    image = _checks.image(image)
    dark = _checks.polarity(polarity)
    options = (downsample, min_area, max_area, min_roundness, margin)
    try:
        f, min_area, max_area, min_roundness, margin = _options(*options)
    except TypeError:
        # An unhashable option (an array, say): checked again, uncached, for the message.
        f, min_area, max_area, min_roundness, margin = _options.__wrapped__(*options)
    height, width = image.shape
    if height < 4 * f or width < 4 * f:
        raise ValueError(f"image {width}x{height} is too small for downsample={f}")
    if max_area is None:
        max_area = width * height / 4
    return _Settings(image, dark, f, min_area, max_area, min_roundness, margin)


@lru_cache(maxsize=16, typed=True)  # typed: 4.0 and True must not hit the entries of 4 and 1
def _options(downsample, min_area, max_area, min_roundness, margin) -> tuple:
    """The scalar options of :func:`detect_spots`, checked (cached: a detection must
    not spend microseconds on the same checks frame after frame)."""
    downsample = _checks.integer("downsample", downsample, minimum=1)
    min_area = number("min_area", min_area, minimum=0.0, unit="px²")
    max_area = number("max_area", max_area, minimum=min_area, unit="px²", allow_none=True)
    min_roundness = number("min_roundness", min_roundness, minimum=0.0)
    if min_roundness > 1:
        raise ValueError(f"min_roundness is a ratio of axes, at most 1, got {min_roundness!r}")
    margin = number("margin", margin, minimum=0.0, maximum=MAX_MARGIN, unit="px")
    return downsample, min_area, max_area, min_roundness, margin


def check_spot_options(options: dict) -> dict:
    """``options`` for :func:`detect_spots` (by keyword), checked: the names, and the
    values against the defaults for those not given. Raises TypeError or ValueError."""
    unknown = sorted(set(options) - set(SPOT_OPTIONS))
    if unknown:
        raise TypeError(f"unknown spot option(s) {', '.join(map(repr, unknown))}; the options of detect_spots "
                        f"are {', '.join(SPOT_OPTIONS)}")
    given = dict(downsample=4, min_area=12.0, max_area=None, min_roundness=0.2, margin=DEFAULT_MARGIN)
    given.update(options)
    _options.__wrapped__(*(given[k] for k in SPOT_OPTIONS))
    return options


def compiled(kernel, s: _Settings, *extra):
    """Run ``kernel``, :func:`labkit.vision._fast.detect` or a kernel that starts with
    it and takes its arguments (then ``extra``), for the settings ``s``; None when the
    shrink factor is not a power of two (the kernels halve).

    The kernels take the window matrices of the outer radius they guess, the last
    image's; when the windows of this image want another (status 3), its matrices are
    made, kept for the next image, and the kernel runs again.
    """
    f = s.downsample
    halvings = f.bit_length() - 1
    if f != 1 << halvings:
        return None
    image = s.image
    height, width = image.shape
    trimmed = image[: height - height % f, : width - width % f]
    for _ in range(2):
        r_blocks, blocks, first = _last_blocks.get(s.dark, _NO_BLOCKS)
        found = kernel(trimmed, image, halvings, s.dark, MIN_CONTRAST, s.min_area, s.max_area, s.margin, RING,
                       blocks, first, FIRST_LOOK_STEP, r_blocks, _INNER_SPAN, PLATEAU, s.min_roundness, *extra)
        if found[0] != 3:
            return found
        R = int(found[4])
        _last_blocks[s.dark] = (R, _stacked_blocks(R, s.dark), moment_matrix(R, s.dark, FIRST_LOOK_STEP))
    raise AssertionError("the window matrices were made for the radius the kernel asked for")


def _spots_from_kernel(status, lo, hi, at_border, R, ic, cen, props) -> Spots | None:
    """The :class:`Spots` of :func:`labkit.vision._fast.detect`'s answer, or None when
    it left the image to the reference path."""
    lo, hi = float(lo), float(hi)
    if status == 0:
        return _empty(0, hi - lo, np.nan)
    threshold = (lo + hi) / 2
    if status == 1:
        return _empty(at_border, hi - lo, threshold)
    if status == 2:
        # Windows of different sizes, or crowded spots: their ellipses are fitted
        # one by one, in numpy.
        return None
    good = props[6]
    spots = Spots(cen, props[1], props[2], props[3], props[0], props[4], props[5] != 0, at_border, hi - lo,
                  threshold)
    return spots if good.all() else spots._take(good != 0)


#: The outer radius of the last image's windows and its matrices, per polarity: the
#: compiled call's guess for the next image.
_last_blocks: dict = {}
_NO_BLOCKS = (-1, np.zeros((1, 1, 9), np.float32), np.zeros((1, 9), np.float32))
_NO_BLOCKS[1].flags.writeable = _NO_BLOCKS[2].flags.writeable = False


@lru_cache(maxsize=64)
def _stacked_blocks(outer: int, dark: bool) -> np.ndarray:
    """:func:`moment_matrix` of each radius ``max(2, outer - _INNER_SPAN) .. outer`` as
    one (len(radii), P_outer, 9) array for the kernel, each on its own square window,
    in the first rows of its block (the rest zero)."""
    radii = range(max(2, outer - _INNER_SPAN), outer + 1)
    P = (2 * (outer + RING) + 1) ** 2
    out = np.zeros((len(radii), P, 9), np.float32)
    for k, r in enumerate(radii):
        m = moment_matrix(int(r), dark)
        out[k, :len(m)] = m
    out.flags.writeable = False
    return out


def grid_candidates(s: _Settings, need: int) -> tuple[Spots, bool]:
    """The spots of the blobs that could be a ``need``-spot grid, and whether some blobs
    were left out for it (:func:`_detect_reference` with ``need``)."""
    found = _detect_reference(s.image, s.dark, s.downsample, s.min_area, s.max_area, s.min_roundness, s.margin,
                              need)
    return found if isinstance(found, tuple) else (found, False)


def all_spots(s: _Settings) -> Spots:
    """Every blob's spot, by the reference path (what :func:`grid_candidates` may leave out)."""
    return _detect_reference(s.image, s.dark, s.downsample, s.min_area, s.max_area, s.min_roundness, s.margin)


def _detect_reference(image, dark, f, min_area, max_area, min_roundness, margin, need=None):
    """:func:`detect_spots` in OpenCV and numpy, step by step: the reference for the
    compiled path, and the path for every case it leaves out.

    With ``need`` (a grid's number of spots), only the blobs in groups of coarse lattice
    neighbours (:func:`labkit.vision._ordering.lattice_groups` on the shrunk blobs'
    centres and areas) are measured, when that leaves some out: in a cluttered scene
    most blobs are no grid's. It then returns ``(spots, restricted)`` once blobs were
    found (:func:`grid_candidates` takes care of the difference)."""
    height, width = image.shape
    # Whole multiples of the factor, so that shrunk pixel i is exactly full pixels
    # f·i .. f·i + f - 1 (a strip of fewer than f pixels at the right and bottom edges
    # is not searched; a spot in it would touch the border anyway).
    trimmed = image[: height - height % f, : width - width % f]
    # The compiled shrink is this one bit for bit, for a power-of-two factor.
    fast = _fast.ENABLED and f == 1 << (f.bit_length() - 1)
    small = _fast.shrink(trimmed, f.bit_length() - 1)[0] if fast else shrink(trimmed, f)
    lo, hi, _, _ = cv2.minMaxLoc(small)
    if hi - lo < MIN_CONTRAST:
        return _empty(0, hi - lo, np.nan)
    threshold = (lo + hi) / 2
    _, binary = cv2.threshold(small, threshold, 255, cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY)
    _, labels, stats, blob_centres = cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S,
                                                                                    cv2.CCL_BBDT)
    x, y, w, hgt, area = stats[1:].T
    sh, sw = small.shape
    keep = (area * (f * f) >= 0.25 * min_area) & (area * (f * f) <= max_area)
    # Fill ratio of the bounding box: π/4 for an ellipse; lines and rings fill less.
    keep &= area >= 0.3 * w * hgt
    touching = (x == 0) | (y == 0) | (x + w == sw) | (y + hgt == sh)
    at_border = int(np.count_nonzero(keep & touching))
    keep &= ~touching
    if not keep.any():
        return _empty(at_border, hi - lo, threshold)
    # A shrunk pixel i covers full-resolution pixels f·i .. f·i + f - 1.
    centre = blob_centres[1:][keep] * f + (f - 1) / 2
    extent = np.maximum(w, hgt)[keep] * (f / 2)
    room = _fast.room(centre, extent, np.flatnonzero(keep).astype(np.int32), _fast.runs_of(labels), f)
    restricted = False
    if need is not None and len(centre) > need:
        # coarse areas are a few shrunk pixels each: alike within 3, not 2
        groups = lattice_groups(centre, area[keep].astype(float), need, alike=3.0)
        chosen = np.unique(np.concatenate(groups)) if groups else np.zeros(0, int)
        if 0 < len(chosen) < len(centre):
            centre, extent, room, restricted = centre[chosen], extent[chosen], room[chosen], True

    # Empty or odd windows give NaNs here, which the final test drops.
    with np.errstate(divide="ignore", invalid="ignore"):
        m, semi, crowded, ok = _measure(image, centre, extent, room, f, margin, dark)
        if crowded.any():
            m, semi, inside = _refine_crowded(image, m, semi, crowded, margin, dark)
            ok &= inside
        lam = np.maximum(m.axes, 0.0)
        semi = np.where(crowded, semi, 2 * np.sqrt(lam[:, 0]))
        area_px = 4 * np.pi * np.sqrt(lam[:, 0] * lam[:, 1])
        roundness = np.sqrt(lam[:, 1] / lam[:, 0])
        contrast = m.mass / area_px
    at_border += int(np.count_nonzero(~ok))
    good = ok & (m.mass > 0) & (area_px >= min_area) & (area_px <= max_area) & (roundness >= min_roundness)
    spots = Spots(m.centroids, area_px, roundness, contrast, semi, m.angle, crowded, at_border,
                  float(hi - lo), float(threshold))
    spots = spots if good.all() else spots._take(good)
    return spots if need is None else (spots, restricted)


def _measure(image, centre, extent, room, f, margin, dark):
    """Measure every blob: a first look in one window per blob, wide enough for its
    coarse extent (and the coarse centre's error), then the moments over the smallest
    disc that holds the spot around where that first look found it."""
    height, width = image.shape
    n = len(centre)
    ic = np.rint(centre).astype(np.intp)
    border = np.minimum(np.minimum(ic[:, 0], width - 1 - ic[:, 0]), np.minimum(ic[:, 1], height - 1 - ic[:, 1]))
    # One outer radius for all (the largest any blob needs), so that a grid's spots
    # share one read of the image; only blobs short of room get a smaller one.
    outer = np.minimum(int(np.ceil(extent.max() + f + margin)), np.minimum(room, border) - RING).astype(int)
    ok = outer >= 2
    S = np.zeros((n, 9))
    centres = ic.copy()
    semi = extent.copy()
    crowded = np.zeros(n, dtype=bool)
    groups = [(int(outer[0]), np.arange(n))] if (outer == outer[0]).all() and ok.all() else \
        [(int(R), np.flatnonzero(ok & (outer == R))) for R in np.unique(outer[ok])]
    for R, sel in groups:
        radii = tuple(range(max(2, R - _INNER_SPAN), R + 1))
        # First look, over the whole window: the spot's offset, size and depth, from
        # every FIRST_LOOK_STEP-th pixel of its rows and columns.
        S1 = (gather(image, ic[sel], R, FIRST_LOOK_STEP) @ moment_matrix(R, dark, FIRST_LOOK_STEP)).astype(np.float64)
        m0 = S1[:, 0]
        d = S1[:, 1:3] / m0[:, None]
        uu, vv, uv = (S1[:, 3:6] / m0[:, None] - d[:, [0, 1, 0]] * d[:, [0, 1, 1]]).T
        half = np.sqrt(((uu - vv) / 2) ** 2 + uv**2)
        a = 2 * np.sqrt(np.maximum((uu + vv) / 2 + half, 0.0))
        contrast = m0 / (4 * np.pi * np.sqrt(np.maximum(uu * vv - uv**2, 0.0)))
        shift, r, short = recentred(d, a, margin, radii[0], R)
        centres[sel] = ic[sel] + shift
        level = plateau_level(S1[:, 6], contrast, dark)
        for radius in np.unique(r):
            these = r == radius
            W = clip_to_plateau(gather(image, centres[sel[these]], radius), level[these], dark)
            S[sel[these]] = W @ moment_matrix(int(radius), dark)
        semi[sel] = a
        crowded[sel] = short
    return moments_from_sums(S, centres), semi, crowded & ok, ok


def recentred(offset, semi, margin, smallest, outer):
    """Where and how large each spot's measuring disc is, from the first look at it.

    The disc is centred on the first look's centroid, rounded to a pixel (``shift``
    from the first window's centre), and is the smallest that holds the spot and its
    blur margin there: ``ceil(semi + margin + rounding offset)``, at least
    ``smallest``. It must fit inside the first window, whose room the neighbours and the
    image border set: when it does not (``short``) the spot is *crowded* and keeps the
    first window's centre and its largest disc, ``outer``. A window with no usable
    first look (NaN: an empty window) also keeps both, not crowded.

    Returns
    -------
    shift : (n, 2) intp
    radius : (n,) int
    short : (n,) bool
    """
    n = len(semi)
    shift = np.zeros((n, 2), np.intp)
    radius = np.full(n, int(outer))
    short = np.zeros(n, bool)
    usable = np.isfinite(offset).all(axis=1) & np.isfinite(semi)
    s = np.rint(offset[usable])
    r = np.maximum(np.ceil(semi[usable] + margin + np.abs(offset[usable] - s).max(axis=1)), smallest)
    fits = r + np.abs(s).max(axis=1) <= outer
    idx = np.flatnonzero(usable)
    shift[idx[fits]] = s[fits].astype(np.intp)
    radius[idx[fits]] = r[fits].astype(int)
    short[idx[~fits]] = True
    return shift, radius, short


def _refine_crowded(image, m: WindowMoments, semi, crowded, margin, dark, rounds: int = 3):
    """Re-measure crowded spots over elliptical discs fitted to their own shape; a
    round disc small enough to miss the neighbours (or the image border) cuts the spot's
    long axis off, so the ellipse grows from that first, short estimate over a few
    rounds (:func:`labkit.vision._fast.refine_crowded`, every spot and round in one
    compiled call). Also says which spots lie wholly inside the image."""
    cen, mass, cov = m.centroids.copy(), m.mass.copy(), m.cov.copy()
    semi = np.array(semi, dtype=np.float64)
    inside = _fast.refine_crowded(image, cen, mass, cov, semi, np.asarray(crowded, dtype=np.bool_), float(margin),
                                  bool(dark), RING, PLATEAU, int(rounds))
    return WindowMoments(cen, mass, cov), semi, inside
