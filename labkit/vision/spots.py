"""Spot detection: every dark (or bright) blob with a subpixel centroid.

Two scales. Blobs are *found* on a copy of the image shrunk by block averaging
(:func:`shrink`: it averages the noise away), thresholded half-way between its
darkest and brightest levels and labelled with ``cv2.connectedComponentsWithStats``.
They are *measured* at full resolution: each blob's intensity-weighted centroid, from
the background-corrected moments of :mod:`labkit.vision.moments`, in two looks. A
window wide enough for the coarse extent (and the coarse centre's error) gives a first
look at every second pixel: the spot's offset, size and depth. The moments are then
taken over the smallest disc that holds the spot and its blur, centred on the first
look's centroid (:func:`labkit.vision._fast.first_look`), which keeps the noise down. Spots whose
neighbours (a steep tilt) or the image border leave no room for that disc are measured
over ellipses fitted to their own shape, one by one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from labkit._checks import number
from labkit.vision import _fast
from labkit import _checks
from labkit.vision.blobs import (
    FIRST_LOOK_STEP,
    INNER_SPAN,
    Blobs,
    kernel_blobs,
    measure,
    reference_blobs,
    stacked_blocks,
)
from labkit.vision.moments import PLATEAU, RING, _moment_matrix as moment_matrix

__all__ = ["Spots", "detect_spots", "MIN_CONTRAST", "MAX_MARGIN", "SPOT_OPTIONS", "THRESHOLDS", "LOCAL_TILE"]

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
SPOT_OPTIONS = ("downsample", "min_area", "max_area", "min_roundness", "margin", "threshold")
#: The ways blobs are told from the background (:func:`detect_spots`'s ``threshold``).
THRESHOLDS = ("local", "global")
#: Side, px at full resolution, of the blocks of the local threshold: each block's
#: threshold is taken over it and its eight neighbours, 96 px across, wide enough to
#: hold a spot and the paper around it at any distance of the course's scenes (a 5×5
#: template's spot is 19 px across at 0.5 m, its spacing 38 px), and narrow enough
#: that the light changes little across it.
LOCAL_TILE = 32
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
        Grey level that separated blobs from background: the one level, or the
        mean of the local ones (``threshold="local"``); NaN when no part of the
        image had the contrast for one.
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
                 max_area: float | None = None, min_roundness: float = 0.2, margin: float = DEFAULT_MARGIN,
                 threshold: str = "local") -> Spots:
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
    threshold : {"local", "global"}
        How blobs are told from the background in the shrunk image: ``"local"``
        follows the light across the image (half-way between the darkest and
        brightest levels around each block of :data:`LOCAL_TILE` px, see
        :func:`labkit.vision._fast.cuts`), for a scene lit unevenly or a template
        among darker and brighter things; ``"global"``, one level half-way between
        the image's darkest and brightest, for an evenly lit template that fills
        the view.

    Returns
    -------
    Spots
        Possibly empty: a blank, saturated or low-contrast image holds no spots.

    Raises
    ------
    TypeError
        If the image is not a uint8 numpy array; if ``polarity`` is not a string,
        ``downsample`` not an integer, an area, ``min_roundness`` or ``margin`` not a
        number, or ``threshold`` not a string.
    ValueError
        If the image is not 2-D, is empty, or is smaller than four times the shrink
        factor; for an unknown polarity, a ``downsample`` below 1, a negative or
        non-finite area or margin, a margin above :data:`MAX_MARGIN`,
        ``max_area < min_area``, ``min_roundness`` outside [0, 1], or an unknown
        ``threshold``.
    """
    s = _settings(image, polarity, downsample, min_area, max_area, min_roundness, margin, threshold)
    return measured(s, first_stage(s))


class Found(NamedTuple):
    """A detection's first stage: the spots, when the compiled kernel measured them all
    (the usual frame), else the blobs still to measure, and whether they are measured
    by the kernels (:func:`labkit.vision.blobs.measure`)."""

    spots: "Spots | None"
    blobs: Blobs | None
    compiled: bool


def first_stage(s: "_Settings") -> Found:
    """Find the blobs of the image and, in the usual frame, measure them: the compiled
    kernel (:func:`labkit.vision._fast.detect`) where it applies, else OpenCV's
    labelling (:func:`labkit.vision.blobs.reference_blobs`)."""
    if _fast.ENABLED:
        found = compiled(_fast.detect, s)
        if found is not None:
            return from_kernel(found)
    f = s.downsample
    height, width = s.image.shape
    # Whole multiples of the factor, so that shrunk pixel i is exactly full pixels
    # f·i .. f·i + f - 1 (a strip of fewer than f pixels at the right and bottom edges
    # is not searched; a spot in it would touch the border anyway).
    trimmed = s.image[: height - height % f, : width - width % f]
    # The compiled shrink is this one bit for bit, for a power-of-two factor.
    fast = _fast.ENABLED and f == 1 << (f.bit_length() - 1)
    small = _fast.shrink(trimmed, f.bit_length() - 1)[0] if fast else shrink(trimmed, f)
    return Found(None, reference_blobs(s.image, small, s.dark, f, s.min_area, s.max_area, MIN_CONTRAST, s.tile),
                 False)


def from_kernel(found) -> Found:
    """The :class:`Found` of a kernel's answer that starts as :func:`labkit.vision._fast.detect`'s."""
    status, lo, hi, level, at_border, _, _, cen, props, blobs = found[:10]
    if status == _fast.UNUSUAL:
        # Windows of different sizes, or crowded spots: measured one radius at a time.
        return Found(None, kernel_blobs(lo, hi, level, at_border, blobs), True)
    lo, hi = float(lo), float(hi)
    if status == _fast.NO_CONTRAST:
        return Found(_empty(0, hi - lo, np.nan), None, True)
    return Found(_spots(cen, props, at_border, hi - lo, level), None, True)


def measured(s: "_Settings", found: Found, chosen=None) -> "Spots":
    """The spots of the first stage: those it measured, or its blobs (those at
    ``chosen``, or all) measured now."""
    if found.spots is not None:
        return found.spots
    b = found.blobs
    contrast = float(b.hi - b.lo)
    if contrast < MIN_CONTRAST:
        return _empty(0, contrast, np.nan)
    threshold = float(b.level)
    if len(b) == 0 or (chosen is not None and len(chosen) == 0):
        return _empty(b.at_border, contrast, threshold)
    cen, props, outside = measure(s.image, b, s.downsample, s.margin, s.dark, s.min_area, s.max_area,
                                  s.min_roundness, found.compiled, chosen)
    return _spots(cen, props, b.at_border + outside, contrast, threshold)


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
    tile: int  # blocks of the local threshold, shrunk px (0: one threshold)


def _settings(image, polarity="dark", downsample=4, min_area=12.0, max_area=None, min_roundness=0.2,
              margin=DEFAULT_MARGIN, threshold="local") -> _Settings:
    image = _checks.image(image)
    dark = _checks.polarity(polarity)
    options = (downsample, min_area, max_area, min_roundness, margin, threshold)
    try:
        f, min_area, max_area, min_roundness, margin, tile = _options(*options)
    except TypeError:
        # An unhashable option (an array, say): checked again, uncached, for the message.
        f, min_area, max_area, min_roundness, margin, tile = _options.__wrapped__(*options)
    height, width = image.shape
    if height < 4 * f or width < 4 * f:
        raise ValueError(f"image {width}x{height} is too small for downsample={f}")
    if max_area is None:
        max_area = width * height / 4
    return _Settings(image, dark, f, min_area, max_area, min_roundness, margin, tile)


@lru_cache(maxsize=16, typed=True)  # typed: 4.0 and True must not hit the entries of 4 and 1
def _options(downsample, min_area, max_area, min_roundness, margin, threshold) -> tuple:
    """The scalar options of :func:`detect_spots`, checked (cached: a detection must
    not spend microseconds on the same checks frame after frame)."""
    downsample = _checks.integer("downsample", downsample, minimum=1)
    min_area = number("min_area", min_area, minimum=0.0, unit="px²")
    max_area = number("max_area", max_area, minimum=min_area, unit="px²", allow_none=True)
    min_roundness = number("min_roundness", min_roundness, minimum=0.0)
    if min_roundness > 1:
        raise ValueError(f"min_roundness is a ratio of axes, at most 1, got {min_roundness!r}")
    margin = number("margin", margin, minimum=0.0, maximum=MAX_MARGIN, unit="px")
    threshold = _checks.choice("threshold", threshold, THRESHOLDS)
    tile = 0 if threshold == "global" else max(2, -(-LOCAL_TILE // downsample))
    return downsample, min_area, max_area, min_roundness, margin, tile


def check_spot_options(options: dict) -> dict:
    """``options`` for :func:`detect_spots` (by keyword), checked: the names, and the
    values against the defaults for those not given. Raises TypeError or ValueError."""
    unknown = sorted(set(options) - set(SPOT_OPTIONS))
    if unknown:
        raise TypeError(f"unknown spot option(s) {', '.join(map(repr, unknown))}; the options of detect_spots "
                        f"are {', '.join(SPOT_OPTIONS)}")
    given = dict(downsample=4, min_area=12.0, max_area=None, min_roundness=0.2, margin=DEFAULT_MARGIN,
                 threshold="local")
    given.update(options)
    _options.__wrapped__(*(given[k] for k in SPOT_OPTIONS))
    return options


def compiled(kernel, s: _Settings, *extra):
    """Run ``kernel``, :func:`labkit.vision._fast.detect` or a kernel that starts with
    it and takes its arguments (then ``extra``), for the settings ``s``; None when the
    shrink factor is not a power of two (the kernels halve).

    The kernels take the window matrices of the outer radius they guess, the last
    image's; when the windows of this image want another (``OTHER_RADIUS``), its matrices are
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
        found = kernel(trimmed, image, halvings, s.dark, MIN_CONTRAST, s.tile, s.min_area, s.max_area, s.margin,
                       RING, blocks, first, FIRST_LOOK_STEP, r_blocks, INNER_SPAN, PLATEAU, s.min_roundness, *extra)
        if found[0] != _fast.OTHER_RADIUS:
            return found
        R = int(found[5])
        _last_blocks[s.dark] = (R, stacked_blocks(R, s.dark), moment_matrix(R, s.dark, FIRST_LOOK_STEP))
    raise AssertionError("the window matrices were made for the radius the kernel asked for")


def _spots(cen, props, at_border, contrast, threshold) -> "Spots":
    """The :class:`Spots` of measured centroids and their properties
    (:func:`labkit.vision._fast.spot_props`), the good ones."""
    good = props[6]
    spots = Spots(cen, props[1], props[2], props[3], props[0], props[4], props[5] != 0, int(at_border),
                  float(contrast), float(threshold))
    return spots if good.all() else spots._take(good != 0)


#: The outer radius of the last image's windows and its matrices, per polarity: the
#: compiled call's guess for the next image.
_last_blocks: dict = {}
_NO_BLOCKS = (-1, np.zeros((1, 1, 9), np.float32), np.zeros((1, 9), np.float32))
_NO_BLOCKS[1].flags.writeable = _NO_BLOCKS[2].flags.writeable = False
