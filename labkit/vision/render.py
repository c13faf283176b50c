"""Synthetic camera images of a dot target (any :class:`~labkit.vision.DotTarget`), with known truth.

What the camera would grab: the target's spots, anti-aliased by supersampling every
pixel they touch (each sub-sample's ray is traced back through the lens model to the
target plane), optionally smeared by the camera's motion during the exposure, blurred by
the optics, lit unevenly, quantised to 8 bits and spoilt by noise drawn from the
``numpy.random.Generator`` passed in.

Timing convention: a frame's time stamp is the *end* of its exposure (when the CCD is
read out and the vision loop can use it); ``pose`` and the true centres of a
:class:`Frame` are at that instant, and the exposure covers the ``exposure`` seconds
before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from labkit._checks import number
from labkit import _checks
from labkit.vision.camera import Camera, _as_pose
from labkit.vision.poses import twist_motion
from labkit.vision.target import DotTarget

__all__ = ["Frame", "render", "spot_coverage", "crop_to_target", "WHITE", "BLACK", "MAX_PIXELS",
           "MAX_RENDER_WORK", "MAX_SUPERSAMPLE", "MAX_NOISE", "MAX_BLUR", "MAX_EXPOSURE", "MAX_MARGIN"]

#: Grey level of the white background, on a 0–255 scale. Assumed: a well exposed image
#: with headroom below saturation.
WHITE = 220.0
#: Grey level of a black spot (assumed: printed black reflects about 14 % of white).
BLACK = 30.0

# Sub-sample spacing in time, px of image motion: finer than a quarter pixel makes the
# smear indistinguishable from a continuous one at the accuracies measured here.
_MOTION_STEP_PX = 0.25
# A cap on the instants rendered per exposure (100 px of smear at that step), so that an
# absurd velocity costs seconds, not hours.
_MAX_TIME_SAMPLES = 400
#: Most pixels of a rendered image (``width × height``): 8192 × 4096, 75 times a PAL
#: frame. Each instant rendered allocates and sums a float image of that size.
MAX_PIXELS = 2**25
#: Most pixel-instants of one :func:`render` (pixels × instants of the exposure): a PAL
#: frame at the 400 instants of the longest smear fits, 1.5 times over.
MAX_RENDER_WORK = 2**28
#: Largest ``supersample``: 1024 sub-samples per edge pixel; beyond 8 the coverage
#: changes by less than the 8-bit quantisation.
MAX_SUPERSAMPLE = 32
#: Largest noise, grey levels: four times the whole 8-bit range (pure noise long before).
MAX_NOISE = 1000.0
#: Largest blur, px: a Gaussian kernel about 800 px wide, a fraction of a second on a PAL
#: frame; wider leaves nothing to see.
MAX_BLUR = 100.0
#: Longest exposure, s: a shutter open a whole minute on a moving camera.
MAX_EXPOSURE = 60.0
#: Largest margin of :func:`crop_to_target`, px.
MAX_MARGIN = 10_000


def _scene(camera, target) -> None:
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")


def _pixels(camera: Camera) -> int:
    pixels = camera.width * camera.height
    _checks.work("camera", pixels, MAX_PIXELS, "pixels", "render a crop of it (Camera.crop, crop_to_target)")
    return pixels


@dataclass(frozen=True)
class Frame:
    """A rendered image and its truth.

    Attributes
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    centres : numpy.ndarray, shape (n, 2)
        True projections of the spot centres at the frame's time stamp, px, in the
        target's order (row by row for a grid).
    inside : numpy.ndarray, shape (n,), bool
        Whether each spot lies wholly inside the image during the whole exposure.
    pose : numpy.ndarray, shape (4, 4)
        ᶜH_o at the time stamp.
    """

    image: np.ndarray
    centres: np.ndarray
    inside: np.ndarray
    pose: np.ndarray


def _spot_boxes(camera: Camera, target: DotTarget, pose: np.ndarray):
    """Pixel boxes ``(x0, y0, x1, y1)`` (exclusive ends) around each spot, clipped."""
    ring = target.boundaries(64).reshape(-1, 3)
    P = ring @ pose[:3, :3].T + pose[:3, 3]
    front = (P[:, 2] > 0).reshape(target.n, -1).all(axis=1)
    boxes = np.zeros((target.n, 4), dtype=int)
    inside = np.zeros(target.n, dtype=bool)
    if front.any():
        keep = np.repeat(front, 64)
        uv = np.full((P.shape[0], 2), np.nan)
        uv[keep] = camera._project(P[keep])
        uv = uv.reshape(target.n, -1, 2)
        lo = np.floor(np.nanmin(uv, axis=1)).astype(int) - 1
        hi = np.ceil(np.nanmax(uv, axis=1)).astype(int) + 2
        for i in np.flatnonzero(front):
            inside[i] = lo[i, 0] >= 0 and lo[i, 1] >= 0 and hi[i, 0] <= camera.width and hi[i, 1] <= camera.height
            x0, y0 = max(lo[i, 0], 0), max(lo[i, 1], 0)
            x1, y1 = min(hi[i, 0], camera.width), min(hi[i, 1], camera.height)
            if x1 > x0 and y1 > y0:
                boxes[i] = (x0, y0, x1, y1)
    return boxes, inside


def crop_to_target(camera: Camera, target: DotTarget, pose, margin: int = 16) -> Camera:
    """The part of ``camera``'s image that holds ``target`` seen from ``pose``.

    Rendering only that region (:meth:`Camera.crop`) gives the same pixels as the
    whole frame around the target, at a fraction of the cost; the rest of a frame is
    blank paper.

    Parameters
    ----------
    camera : Camera
        The whole camera.
    target : DotTarget
        The target seen.
    pose : array_like, shape (4, 4)
        ᶜH_o.
    margin : int
        Pixels of paper kept around the target's outline, 0 to :data:`MAX_MARGIN`.

    Returns
    -------
    Camera
        The cropped camera (its pixel (0, 0) is pixel ``(x0, y0)`` of ``camera``, with
        ``x0 = camera.cx - crop.cx``).

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``pose`` holds other than real
        numbers, or ``margin`` is not an integer.
    ValueError
        If ``pose`` is not a finite 4x4 transform, the target is not wholly in front of
        the camera or not in its image, or ``margin`` is out of range.
    """
    _scene(camera, target)
    H = _as_pose(pose)
    margin = _checks.integer("margin", margin, minimum=0, maximum=MAX_MARGIN, unit="px")
    edge = target.boundaries(32).reshape(-1, 3)
    if not ((edge @ H[:3, :3].T + H[:3, 3])[:, 2] > 0).all():
        raise ValueError("the target is not wholly in front of the camera at this pose")
    uv = camera.project_object(edge, H)
    x0, y0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - margin, 0)
    x1 = min(int(np.ceil(uv[:, 0].max())) + margin + 1, camera.width)
    y1 = min(int(np.ceil(uv[:, 1].max())) + margin + 1, camera.height)
    if x1 <= x0 or y1 <= y0:
        raise ValueError("the target is not in the camera's image")
    return camera.crop(x0, y0, x1 - x0, y1 - y0)


def spot_coverage(camera: Camera, target: DotTarget, pose, supersample: int = 4) -> np.ndarray:
    """Fraction of each pixel covered by the spots, seen from ``pose``.

    Parameters
    ----------
    camera : Camera
        The camera, at most :data:`MAX_PIXELS` pixels.
    target : DotTarget
        The target seen.
    pose : array_like, shape (4, 4)
        ᶜH_o.
    supersample : int
        Sub-samples per pixel along each axis (``supersample**2`` per pixel), 1 to
        :data:`MAX_SUPERSAMPLE`.

    Returns
    -------
    numpy.ndarray, shape (height, width), float32
        Coverage in [0, 1].

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``pose`` holds other than real
        numbers, or ``supersample`` is not an integer.
    ValueError
        If ``pose`` is not a finite 4x4 transform, the camera has more than
        ``MAX_PIXELS`` pixels, or ``supersample`` is out of range.
    """
    _scene(camera, target)
    H = _as_pose(pose)
    s = _supersample(supersample)
    _pixels(camera)
    return _spot_coverage(camera, target, H, s)


def _supersample(value) -> int:
    return _checks.integer("supersample", value, minimum=1, maximum=MAX_SUPERSAMPLE)


def _spot_coverage(camera: Camera, target: DotTarget, H: np.ndarray, s: int) -> np.ndarray:
    """:func:`spot_coverage` on checked arguments."""
    boxes, _ = _spot_boxes(camera, target, H)
    spots = np.flatnonzero((boxes[:, 2] > boxes[:, 0]))
    if spots.size == 0:
        return np.zeros((camera.height, camera.width), dtype=np.float32)
    flat, owner, us, vs = [], [], [], []
    for i in spots:
        x0, y0, x1, y1 = boxes[i]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        flat.append((yy * camera.width + xx).ravel())
        owner.append(np.full(xx.size, i))
        us.append(xx.ravel())
        vs.append(yy.ravel())
    flat = np.concatenate(flat)
    owner = np.concatenate(owner)
    u, v = np.concatenate(us).astype(np.float64), np.concatenate(vs).astype(np.float64)
    R, t = H[:3, :3], H[:3, 3]
    centres = target.centres()
    radius = target.radii[owner]  # each pixel's spot's radius, m

    # Pixel centres first: a pixel whose centre lies further from the spot's edge than
    # the pixel's own footprint on the target is wholly in or wholly out, and only the
    # pixels along the edges need sub-samples.
    obj, lam = _on_target(camera, R, t, u, v)
    d = np.sqrt((obj[:, 0] - centres[owner, 0]) ** 2 + (obj[:, 1] - centres[owner, 1]) ** 2)
    ou, _ = _on_target(camera, R, t, u + 1.0, v)
    ov, _ = _on_target(camera, R, t, u, v + 1.0)
    # Footprint: a pixel's half-diagonal on the target, doubled for the change of scale
    # across the pixel under a steep perspective.
    foot = np.hypot(np.linalg.norm(ou - obj, axis=1), np.linalg.norm(ov - obj, axis=1))
    per_pixel = ((d <= radius) & (lam > 0)).astype(np.float64)
    edge = np.flatnonzero(np.abs(d - radius) < foot) if s > 1 else np.zeros(0, dtype=int)
    if edge.size:
        off = (np.arange(s) + 0.5) / s - 0.5
        ox, oy = np.meshgrid(off, off)
        su = (u[edge, None] + ox.ravel()[None, :]).ravel()
        sv = (v[edge, None] + oy.ravel()[None, :]).ravel()
        sobj, slam = _on_target(camera, R, t, su, sv)
        c = centres[np.repeat(owner[edge], s * s)]
        r2 = np.repeat(radius[edge], s * s) ** 2
        hit = ((sobj[:, 0] - c[:, 0]) ** 2 + (sobj[:, 1] - c[:, 1]) ** 2 <= r2) & (slam > 0)
        per_pixel[edge] = hit.reshape(-1, s * s).mean(axis=1)
    cov = np.bincount(flat, weights=per_pixel, minlength=camera.width * camera.height).astype(np.float32)
    np.minimum(cov, 1.0, out=cov)
    return cov.reshape(camera.height, camera.width)


def _on_target(camera: Camera, R: np.ndarray, t: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Where the rays through pixels ``(u, v)`` meet the target plane, in target
    coordinates (shape (n, 3), m), and their depth parameter (positive: in front)."""
    xy = camera._undistort(np.stack([u, v], axis=1))  # (finite pixel positions, made here)
    # Ray (x, y, 1)·lam meets the plane n·X = n·t, with n the target's z axis.
    n = R[:, 2]
    denom = xy[:, 0] * n[0] + xy[:, 1] * n[1] + n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (n @ t) / denom
    X = np.stack([xy[:, 0] * lam, xy[:, 1] * lam, lam], axis=1) - t
    return X @ R, lam  # R^T (X - t), row-wise


def render(camera: Camera, target: DotTarget, pose, *, rng: np.random.Generator | None = None,
           noise: float = 0.0, blur: float = 0.0, white: float = WHITE, black: float = BLACK,
           polarity: str = "dark", illumination=(0.0, 0.0), velocity=None, exposure: float = 0.0,
           supersample: int = 4) -> Frame:
    """Render a grey image of ``target`` seen by ``camera`` from ``pose``.

    Parameters
    ----------
    camera : Camera
        The camera, at most :data:`MAX_PIXELS` pixels.
    target : DotTarget
        The target seen.
    pose : array_like, shape (4, 4)
        ᶜH_o at the frame's time stamp (the end of the exposure).
    rng : numpy.random.Generator, optional
        Needed when ``noise > 0``.
    noise : float
        Standard deviation of additive Gaussian noise, grey levels, 0 to
        :data:`MAX_NOISE`.
    blur : float
        Standard deviation of the optics' Gaussian blur, px, 0 to :data:`MAX_BLUR`.
    white, black : float
        Grey levels of the background and of the spots for ``polarity="dark"``;
        swapped for ``"bright"`` (white spots on black).
    polarity : {"dark", "bright"}
        Black spots on white paper, or white spots on black.
    illumination : (float, float)
        Relative brightness change across the image width and height: the image is
        multiplied by ``1 + gx (u - cx) / width + gy (v - cy) / height``.
    velocity : array_like, shape (6,), optional
        Camera twist ``(vx, vy, vz, wx, wy, wz)`` in its own frame, m/s and rad/s,
        held during the exposure.
    exposure : float
        Exposure time, s, 0 to :data:`MAX_EXPOSURE`; with ``velocity``, the image is the
        mean of the scene over ``[-exposure, 0]`` (without it the camera is still and
        the image sharp).
    supersample : int
        Sub-samples per pixel along each axis, 1 to :data:`MAX_SUPERSAMPLE`.

    Returns
    -------
    Frame

    Raises
    ------
    TypeError
        For a ``camera`` or ``target`` that is not labkit's, a number that is not a
        real number, a ``polarity`` that is not a string, a ``supersample`` that is
        not an integer, an ``rng`` that is not a numpy Generator, or noise without one.
    ValueError
        For a noise, blur, exposure or grey level that is not finite, negative or too
        large, an ``illumination`` that is not two finite numbers or leaves part of
        the image unlit (``|gx| + |gy| >= 2``), an unknown polarity, a ``velocity``
        that is not a finite 6-vector (or whose motion over the exposure leaves float
        range), a ``supersample`` out of range, or more work than ``MAX_PIXELS`` pixels
        or ``MAX_RENDER_WORK`` pixel-instants.
    """
    _scene(camera, target)
    H = _as_pose(pose)
    _checks.polarity(polarity)
    noise = number("noise", noise, minimum=0.0, maximum=MAX_NOISE, unit="grey levels")
    blur = number("blur", blur, minimum=0.0, maximum=MAX_BLUR, unit="px")
    exposure = number("exposure", exposure, minimum=0.0, maximum=MAX_EXPOSURE, unit="s")
    white = number("white", white, minimum=0.0, unit="grey levels")
    black = number("black", black, minimum=0.0, unit="grey levels")
    if max(white, black) > 255:
        raise ValueError(f"white and black are 8-bit grey levels (0 to 255), got {white:g} and {black:g}")
    gains = _checks.real_values("illumination", illumination, allow_nan=True, allow_inf=True)
    if gains.shape != (2,) or not np.isfinite(gains).all():
        raise ValueError(f"illumination must be (gx, gy), two finite numbers (relative change across the "
                         f"image's width and height), got {illumination!r}")
    gx, gy = (float(g) for g in gains)
    # The factor's smallest value over the image, at a corner (|u|, |v| <= 1/2).
    if 1 - (abs(gx) + abs(gy)) / 2 <= 0:
        raise ValueError(f"illumination {illumination!r} makes part of the image unlit or negative: the "
                         "factor 1 + gx u + gy v must stay positive, |gx| + |gy| < 2")
    _checks.instance("rng", rng, np.random.Generator, "a numpy.random.Generator", allow_none=True)
    if noise > 0 and rng is None:
        raise TypeError("noise > 0 needs rng, a numpy.random.Generator")
    supersample = _supersample(supersample)
    pixels = _pixels(camera)

    poses = [H]
    if velocity is not None and exposure > 0:
        start = twist_motion(H, velocity, -exposure)
        c = target.centres()
        with np.errstate(all="ignore"):
            shift = np.max(np.linalg.norm(camera.project_object(c, start) - camera.project_object(c, H), axis=1))
        steps = int(np.clip(np.ceil(shift / _MOTION_STEP_PX), 1, _MAX_TIME_SAMPLES)) if np.isfinite(shift) else \
            _MAX_TIME_SAMPLES
        _checks.work("render", pixels * steps, MAX_RENDER_WORK, "pixel-instants (pixels × instants of the smear)",
                     "render a crop (crop_to_target) or a shorter smear")
        taus = -exposure * (np.arange(steps) + 0.5) / steps
        poses = [twist_motion(H, velocity, tau) for tau in taus]
    elif velocity is not None:
        twist_motion(H, velocity, 0.0)  # checked even when unused

    cov = np.zeros((camera.height, camera.width), dtype=np.float32)
    inside = np.ones(target.n, dtype=bool)
    for P in poses:
        cov += _spot_coverage(camera, target, P, supersample)
        inside &= _spot_boxes(camera, target, P)[1]
    cov /= len(poses)
    if blur > 0:
        cov = cv2.GaussianBlur(cov, (0, 0), blur, borderType=cv2.BORDER_REPLICATE)

    background, spot = (white, black) if polarity == "dark" else (black, white)
    img = cov * np.float32(spot - background)
    img += np.float32(background)
    if gx or gy:
        u = ((np.arange(camera.width) - camera.cx) / camera.width).astype(np.float32)
        v = ((np.arange(camera.height) - camera.cy) / camera.height).astype(np.float32)
        img *= 1.0 + np.float32(gx) * u[None, :] + np.float32(gy) * v[:, None]
    if noise > 0:
        img += np.float32(noise) * rng.standard_normal(img.shape, dtype=np.float32)
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    image = img.astype(np.uint8)
    centres = np.full((target.n, 2), np.nan)
    front = (target.centres() @ H[:3, :3].T + H[:3, 3])[:, 2] > 0
    if front.any():
        centres[front] = camera.project_object(target.centres()[front], H)
    return Frame(image, centres, inside, H)
