"""Background-corrected intensity moments of spots, in windows, all at once.

The one measurement behind spot detection and tracking. Around each spot a square
window is cut: the pixels within ``radius`` of its centre (the disc) carry the spot,
those in the annulus from ``radius`` to ``radius + RING`` carry the background, fitted
by a plane ``a + b x + c y``; the corners beyond get no weight, so a neighbouring spot
may come as close as the annulus. The weights are ``plane - image`` for dark spots
(``image - plane`` for bright ones), not clipped at zero, so the noise stays zero-mean
and the centroid is the centroid of the spot's light deficit: for a uniform spot, the
area centroid of its image whatever the blur or the pixel sampling (both are symmetric
kernels, which move no centroid).

Two refinements keep real images honest:

* the deficit is divided by the plane (to first order in its slope,
  :func:`moments_from_sums`): light falls on the spot as on the paper around it, so an
  illumination gradient scales the deficit across the spot and would pull the centroid
  towards the brighter side;
* pixels darker than the spot's plateau are clipped to it (:func:`clip_to_plateau`):
  cameras that sharpen their images ring the edge of a spot with a darker line, not
  always symmetric.

The plane fit and the moments are both linear in the pixels, so the sums come from one
``(n, P) @ (P, 9)`` product of the windows' pixels with a fixed matrix that depends only
on ``radius`` (cached); the rest is arithmetic on ``n × 9`` numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from labkit import _checks
from labkit.vision import _fast

__all__ = ["WindowMoments", "window_moments", "ellipse_moments", "moment_matrix", "moments_from_sums",
           "centroids_from_sums", "spot_shape", "plateau_level", "clip_to_plateau", "PLATEAU", "gather", "half_size",
           "RING", "MAX_RADIUS"]

#: Width of the background annulus, px: two pixels keep the plane fit's noise well below
#: the disc's (its lever arm is the whole circumference).
RING = 2
#: Largest disc radius of the public functions, px: past half a PAL image (a moment matrix of a million rows).
MAX_RADIUS = 512


def _half_size(radius: int) -> int:
    """:func:`half_size`, unchecked."""
    return int(radius) + RING


def _grid(radius: int, step: int = 1):
    h = _half_size(radius)
    k = h - h % step
    y, x = np.mgrid[-k:k + 1:step, -k:k + 1:step].astype(np.float64)
    x, y = x.ravel(), y.ravel()
    r2 = x * x + y * y
    disc = r2 <= radius**2
    # The square's corners beyond the annulus get zero weight: they could hold a
    # neighbour. They are still read, because reading whole squares is faster.
    bg = (r2 > radius**2) & (r2 <= (radius + RING) ** 2)
    return h, x, y, disc, bg


@lru_cache(maxsize=256)
def _moment_matrix(radius: int, dark: bool = True, step: int = 1) -> np.ndarray:
    """:func:`moment_matrix` (cached, arguments unchecked)."""
    h, x, y, disc, bg = _grid(radius, step)
    A = np.stack([np.ones(bg.sum()), x[bg], y[bg]], axis=1)
    G = np.zeros((x.size, 3))
    G[bg] = np.linalg.pinv(A).T
    d = disc.astype(np.float64)
    F = np.stack([d, d * x, d * y, d * x * x, d * y * y, d * x * y], axis=1)
    # Background moments: sum over the disc of f_k · (a + b x + c y), (a, b, c) = Gᵀ I.
    P = np.stack([F.sum(axis=0), (F * x[:, None]).sum(axis=0), (F * y[:, None]).sum(axis=0)], axis=0)
    M = (G @ P - F) * step**2
    if not dark:
        M = -M
    return np.ascontiguousarray(np.concatenate([M, G], axis=1).astype(np.float32))


def _moments_from_sums(S: np.ndarray, centres: np.ndarray) -> "WindowMoments":
    """:func:`moments_from_sums`, arguments unchecked."""
    cen, mass, cov = _fast.sums_moments(np.ascontiguousarray(S, dtype=np.float64), np.asarray(centres))
    return WindowMoments(cen, mass, cov)


def _centroids_from_sums(S: np.ndarray, centres: np.ndarray):
    """:func:`centroids_from_sums`, arguments unchecked (the tracker's hot path)."""
    cen, mass, cov = _fast.sums_moments(np.ascontiguousarray(S, dtype=np.float64), np.asarray(centres))
    return cen, mass, _fast.spot_shape(cov)


def _spot_shape(cov: np.ndarray) -> np.ndarray:
    """:func:`spot_shape`, arguments unchecked."""
    return _fast.spot_shape(np.ascontiguousarray(cov, dtype=np.float64))


#: Level, as a fraction of the spot's contrast below the background, at which darker
#: pixels are clipped: cameras that sharpen their image ring the spot's edge with a
#: darker line (and a brighter halo) that need not be symmetric; the plateau itself is
#: left alone (it lies deeper than this only by its noise).
PLATEAU = 0.95


def _plateau_level(background, contrast, dark: bool = True) -> np.ndarray:
    """:func:`plateau_level`, arguments unchecked."""
    b, c = np.asarray(background, dtype=np.float64), np.asarray(contrast, dtype=np.float64)
    b, c = np.broadcast_arrays(b, c)
    return _fast.plateau_levels(b.ravel().copy(), c.ravel().copy(), PLATEAU, bool(dark)).reshape(b.shape)


def _clip_to_plateau(windows: np.ndarray, level, dark: bool = True) -> np.ndarray:
    """:func:`clip_to_plateau`, arguments unchecked."""
    level = np.asarray(level, dtype=windows.dtype)[:, None]
    return np.maximum(windows, level) if dark else np.minimum(windows, level)


def _gather(image: np.ndarray, centres: np.ndarray, radius: int, step: int = 1) -> np.ndarray:
    """:func:`gather`, arguments unchecked (``image`` C-contiguous, every window inside it)."""
    h = _half_size(radius)
    k = h - h % step
    side = 2 * k // step + 1
    c = np.asarray(centres, dtype=np.intp)
    # A strided view of every window position, then one fancy index that copies whole
    # rows: several times faster than gathering pixel by pixel.
    windows = np.lib.stride_tricks.as_strided(
        image, shape=(image.shape[0] - 2 * k, image.shape[1] - 2 * k, side, side),
        strides=image.strides + (image.strides[0] * step, image.strides[1] * step), writeable=False)
    return windows[c[:, 1] - k, c[:, 0] - k].reshape(len(c), side * side)


@dataclass(frozen=True)
class WindowMoments:
    """Moments of the spots in ``n`` windows.

    Attributes
    ----------
    centroids : numpy.ndarray, shape (n, 2)
        Intensity-weighted centroids ``(u, v)``, px.
    mass : numpy.ndarray, shape (n,)
        Sum of the weights, grey levels × px (contrast × area for a uniform spot).
    cov : numpy.ndarray, shape (n, 3)
        Central second moments ``(uu, vv, uv)`` of the weights, px².
    """

    centroids: np.ndarray
    mass: np.ndarray
    cov: np.ndarray

    @property
    def axes(self) -> np.ndarray:
        """Eigenvalues ``(largest, smallest)`` of the second-moment matrix, shape (n, 2), px²."""
        return _fast.axes_angles(np.ascontiguousarray(self.cov, dtype=np.float64))[:, :2]

    @property
    def angle(self) -> np.ndarray:
        """Direction of the major axis, rad from the ``u`` axis towards ``v``, shape (n,)."""
        return _fast.axes_angles(np.ascontiguousarray(self.cov, dtype=np.float64))[:, 2]

    @property
    def area(self) -> np.ndarray:
        """Area of the uniform ellipse with the same second moments, shape (n,), px².

        A blur of standard deviation ``s`` adds ``s²`` to both eigenvalues, so a blurred
        spot reads slightly larger.
        """
        lam = np.maximum(self.axes, 0.0)
        return 4 * np.pi * np.sqrt(lam[:, 0] * lam[:, 1])

    @property
    def roundness(self) -> np.ndarray:
        """Minor over major axis of that ellipse, in [0, 1] (1: a circle), shape (n,)."""
        lam = np.maximum(self.axes, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.sqrt(lam[:, 1] / lam[:, 0])
        return np.nan_to_num(r, nan=0.0)


def _ellipse_moments(image: np.ndarray, centre, semi_major: float, semi_minor: float, angle: float,
                     dark: bool = True) -> "WindowMoments | None":
    """:func:`ellipse_moments`, arguments unchecked (the compiled
    :func:`labkit.vision._fast.ellipse_moments`, which the detector's crowded spots also
    use)."""
    status, u, v, m0, uu, vv, uv = _fast.ellipse_moments(image, float(centre[0]), float(centre[1]),
                                                         float(semi_major), float(semi_minor), float(angle),
                                                         bool(dark), RING, PLATEAU)
    if status != 0:
        return None
    return WindowMoments(np.array([[u, v]]), np.array([m0]), np.array([[uu, vv, uv]]))


# --- the public functions, checked (the detectors and the tracker call the ones above,
# with arguments they made themselves, frame after frame) ------------------------------


def _radius(value, name: str = "radius", maximum: int = MAX_RADIUS) -> int:
    return _checks.integer(name, value, minimum=1, maximum=maximum, unit="px")


def _window_centres(image: np.ndarray, centres, radius: int, step: int = 1) -> np.ndarray:
    """Integer window centres (n, 2) whose windows lie inside ``image``."""
    c = _checks.points("centres", centres)
    if c.size and not np.issubdtype(np.asarray(centres).dtype, np.integer):
        raise TypeError(f"centres must be integer pixel positions (u, v), got {np.asarray(centres).dtype} values")
    k = _half_size(radius) - _half_size(radius) % step
    height, width = image.shape
    inside = (c[:, 0] >= k) & (c[:, 0] < width - k) & (c[:, 1] >= k) & (c[:, 1] < height - k)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise ValueError(f"centres: the window of half-size {k} px around {tuple(int(v) for v in c[i])} reaches "
                         f"outside the {width}x{height} image")
    return c.astype(np.intp)


def _sums(S) -> np.ndarray:
    return _checks.points("S", S, dim=9, unit="")


def half_size(radius: int) -> int:
    """Half-size, px, of the square window holding a disc of ``radius`` and its annulus.

    Parameters
    ----------
    radius : int
        Disc radius, px, from 1 to :data:`MAX_RADIUS`.

    Returns
    -------
    int
        ``radius + RING``.

    Raises
    ------
    TypeError, ValueError
        For a ``radius`` that is not an integer, or out of range.
    """
    return _half_size(_radius(radius))


def moment_matrix(radius: int, dark: bool = True, step: int = 1) -> np.ndarray:
    """The (P, 9) matrix taking a window's P = (2h+1)² pixels (row by row) to the sums
    behind its spot's moments.

    Columns: ``m0, mx, my, mxx, myy, mxy``, the raw moments (about the window centre)
    of the weights ``±(plane - image)`` over the disc, where the plane is the
    least-squares fit ``a + b x + c y`` to the annulus; then ``a, b, c``. Fit and
    moments are both linear in the pixels, so they fold into one matrix.

    Parameters
    ----------
    radius : int
        Disc radius, px, from 1 to :data:`MAX_RADIUS`.
    dark : bool
        Dark spots on a bright background (True) or the reverse.
    step : int
        From 1 to ``radius``. With ``step`` > 1 the matrix is for the window's pixels at
        offsets that are multiples of ``step`` from its centre (:func:`gather` with that
        step), and the moments are estimates of the whole disc's (each pixel stands for
        ``step²``): a first look at a spot, at a fraction of the cost.

    Returns
    -------
    numpy.ndarray, shape (P, 9), float32
        Cached: do not modify it.

    Raises
    ------
    TypeError, ValueError
        For a ``radius`` or ``step`` that is not an integer in range, or a ``dark``
        that is not a bool.
    """
    radius = _radius(radius)
    return _moment_matrix(radius, _checks.flag("dark", dark), _radius(step, "step", radius))


def gather(image: np.ndarray, centres, radius: int, step: int = 1) -> np.ndarray:
    """The square window (disc, annulus and corners) of each spot.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    centres : array_like of int, shape (n, 2)
        Window centres ``(u, v)``, px; every window must lie inside the image.
    radius : int
        Disc radius, px, from 1 to :data:`MAX_RADIUS`: windows of half-size
        ``h = half_size(radius)``.
    step : int
        From 1 to ``radius``; with ``step`` > 1, only the pixels at offsets from the
        centre that are multiples of ``step`` (for ``moment_matrix(radius, dark, step)``).

    Returns
    -------
    numpy.ndarray, shape (n, (2k/step + 1)²), uint8
        The windows' pixels row by row, ``k = h - h % step``.

    Raises
    ------
    TypeError, ValueError
        For an image that is not 2-D uint8 or is empty, ``centres`` that are not
        integers of shape (n, 2) or whose windows reach outside the image, or a
        ``radius`` or ``step`` that is not an integer in range.
    """
    image = _checks.image(image)
    radius = _radius(radius)
    step = _radius(step, "step", radius)
    return _gather(image, _window_centres(image, centres, radius, step), radius, step)


def window_moments(image: np.ndarray, centres, radius: int, dark: bool = True) -> WindowMoments:
    """Moments of the spot around each integer ``centres`` position.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    centres : array_like of int, shape (n, 2)
        Window centres ``(u, v)``, px; every window must lie inside the image.
    radius : int
        Radius of the disc that holds the spot and its blur, px, 1 to :data:`MAX_RADIUS`.
    dark : bool
        Dark spots on a bright background (True) or the reverse.

    Returns
    -------
    WindowMoments
        NaN centroids for windows whose weights sum to zero.

    Raises
    ------
    TypeError, ValueError
        As :func:`gather`; also if ``dark`` is not a bool.
    """
    image = _checks.image(image)
    radius = _radius(radius)
    dark = _checks.flag("dark", dark)
    c = _window_centres(image, centres, radius)
    return _moments_from_sums(_gather(image, c, radius) @ _moment_matrix(radius, dark), c)


def ellipse_moments(image: np.ndarray, centre, semi_major: float, semi_minor: float, angle: float,
                    dark: bool = True) -> WindowMoments | None:
    """Moments of one spot over an elliptical disc, for spots too crowded for a round one.

    Same weights as :func:`window_moments`, over an ellipse and its annulus ``RING`` px
    wider; one spot per call, for a tilted grid that packs spots closer than their axes.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    centre : array_like, shape (2,)
        Centre ``(u, v)`` of the ellipse, px (rounded to a pixel).
    semi_major, semi_minor : float
        Semi-axes, px, each from 0.5 to :data:`MAX_RADIUS`.
    angle : float
        Direction of the major axis, rad from the ``u`` axis towards ``v``.
    dark : bool
        Dark spots on a bright background (True) or the reverse.

    Returns
    -------
    WindowMoments or None
        Moments of one spot; None if the ellipse reaches out of the image or holds none.

    Raises
    ------
    TypeError, ValueError
        For an image that is not 2-D uint8 or is empty, a ``centre`` that is not two
        finite numbers, a semi-axis or angle that is not a number in range, or a
        ``dark`` that is not a bool.
    """
    image = _checks.image(image)
    c = _checks.real_values("centre", centre, unit="px")
    if c.shape != (2,):
        raise ValueError(f"centre must be (u, v), px, got shape {c.shape}")
    # Below half a pixel an ellipse may hold no pixel centre at all.
    a = _checks.number("semi_major", semi_major, minimum=0.5, maximum=MAX_RADIUS, unit="px")
    b = _checks.number("semi_minor", semi_minor, minimum=0.5, maximum=MAX_RADIUS, unit="px")
    angle = _checks.number("angle", angle, minimum=-1e6, maximum=1e6, unit="rad")
    return _ellipse_moments(image, c, a, b, angle, _checks.flag("dark", dark))


def moments_from_sums(S, centres) -> WindowMoments:
    """:class:`WindowMoments` from the sums of :func:`moment_matrix` about integer window
    centres.

    The weights are divided by the background plane (see the module docstring).

    Parameters
    ----------
    S : array_like, shape (n, 9)
        The windows' pixels times :func:`moment_matrix`.
    centres : array_like, shape (n, 2)
        The windows' centres, px.

    Returns
    -------
    WindowMoments
        NaN (or inf) where a window's weights (or its background) sum to zero.

    Raises
    ------
    TypeError, ValueError
        For ``S`` or ``centres`` that are not finite real arrays of shapes (n, 9) and
        (n, 2).
    """
    S = _sums(S)
    c = _checks.points("centres", centres, count=len(S))
    with np.errstate(all="ignore"):  # extreme sums give inf or NaN, as documented
        return _moments_from_sums(S, c)


def centroids_from_sums(S, centres):
    """Only the centroids, masses and shapes of :func:`moments_from_sums`.

    Parameters
    ----------
    S : array_like, shape (n, 9)
        The windows' pixels times :func:`moment_matrix`.
    centres : array_like, shape (n, 2)
        The windows' centres, px.

    Returns
    -------
    centroids, mass, shape : numpy.ndarray, shapes (n, 2), (n,), (n, 3)
        px; grey levels × px; the spread and anisotropy of :func:`spot_shape`. NaN
        where a window's weights sum to zero.

    Raises
    ------
    TypeError, ValueError
        For ``S`` or ``centres`` that are not finite real arrays of shapes (n, 9) and
        (n, 2).
    """
    S = _sums(S)
    c = _checks.points("centres", centres, count=len(S))
    with np.errstate(all="ignore"):
        return _centroids_from_sums(S, c)


def spot_shape(cov) -> np.ndarray:
    """Spread and anisotropy of second moments.

    Parameters
    ----------
    cov : array_like, shape (n, 3)
        Central second moments ``(uu, vv, uv)``, px².

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        ``uu + vv`` (px²), then ``((uu - vv) / 2, uv)`` over it (NaN for no spread).

    Raises
    ------
    TypeError, ValueError
        For a ``cov`` that is not a finite real array of shape (n, 3).
    """
    cov = _checks.points("cov", cov, dim=3, unit="px²")
    with np.errstate(all="ignore"):
        return _spot_shape(cov)


def plateau_level(background, contrast, dark: bool = True) -> np.ndarray:
    """The grey level beyond which a spot's pixels are clipped.

    ``background ∓ PLATEAU · contrast`` in whole grey levels (the plateau's noise is
    larger than the rounding); no usable contrast (NaN: an empty window) clips nothing.

    Parameters
    ----------
    background : array_like, shape (n,)
        Each spot's background level, grey levels, from a first measurement.
    contrast : array_like, shape (n,)
        Depth of each spot below (above, for bright spots) its background, grey
        levels; NaN for none.
    dark : bool
        Dark spots on a bright background (True) or the reverse.

    Returns
    -------
    numpy.ndarray, shape (n,), uint8

    Raises
    ------
    TypeError, ValueError
        For arrays that are not real, 1-D of the same length, ``background`` finite and
        ``contrast`` finite or NaN; or a ``dark`` that is not a bool.
    """
    b = _checks.real_values("background", background, unit="grey levels")
    c = _checks.real_values("contrast", contrast, unit="grey levels", allow_nan=True)
    if b.ndim != 1 or c.shape != b.shape:
        raise ValueError(f"background and contrast must be 1-D of the same length, got shapes {b.shape} "
                         f"and {c.shape}")
    return _plateau_level(b, c, _checks.flag("dark", dark))


def clip_to_plateau(windows, level, dark: bool = True) -> np.ndarray:
    """Windows with the pixels beyond their spot's plateau clipped to it.

    Parameters
    ----------
    windows : numpy.ndarray, shape (n, P), uint8
        Windows' pixels, as :func:`gather` gives them.
    level : array_like of int, shape (n,)
        Each window's plateau, grey levels 0 to 255 (:func:`plateau_level`).
    dark : bool
        Dark spots (darker pixels raised to the level) or bright ones (lowered to it).

    Returns
    -------
    numpy.ndarray, shape (n, P), uint8

    Raises
    ------
    TypeError, ValueError
        For ``windows`` that are not a 2-D uint8 array, a ``level`` that is not one
        integer grey level per window, or a ``dark`` that is not a bool.
    """
    if not isinstance(windows, np.ndarray) or windows.dtype != np.uint8:
        raise TypeError(f"windows must be a uint8 numpy array, got "
                        f"{windows.dtype if isinstance(windows, np.ndarray) else type(windows).__name__}")
    if windows.ndim != 2:
        raise ValueError(f"windows must have shape (n, P), got {windows.shape}")
    if windows.shape[0] == 0:
        lv = _checks.real_values("level", level, unit="grey levels")
    else:
        lv = _checks.integer_array("level", level, minimum=0, maximum=255)
    if lv.shape != (windows.shape[0],):
        raise ValueError(f"level must hold one grey level per window ({windows.shape[0]}), got {lv.size}")
    return _clip_to_plateau(windows, lv.astype(np.uint8), _checks.flag("dark", dark))
