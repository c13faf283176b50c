"""Cluttered lab scenes: the dot template on a white sheet, in front of a real photograph.

:func:`labkit.vision.render` draws the template on paper that fills the whole image. In
the lab the paper is a sheet: its edges are in the frame, and beyond them are the
posters, faces, cables and other dots of the room. :func:`cluttered_scene` makes such a
frame, with the same truth as :func:`~labkit.vision.render`:

1. the spots' coverage is :func:`~labkit.vision.spot_coverage`, the grey levels
   :data:`~labkit.vision.render.WHITE` paper and :data:`~labkit.vision.render.BLACK`
   spots, as ``render`` makes them;
2. the sheet is the part of the target's plane inside the rectangle whose edges lie
   ``sheet_margin`` spot spacings beyond the outer spot centres; its outline is
   projected through the camera (lens distortion included, 16 points an edge) and
   filled at 4×4 sub-samples a pixel, so its edge is anti-aliased like the spots';
3. outside the sheet, every pixel is the background photograph, fitted to the camera's
   image by :func:`fit_background` (scaled to cover the image, aspect ratio kept, then
   cropped about its centre);
4. the blur and the noise then act on the whole composite, photograph and sheet alike.

The dot centres (``Scene.centres``) are exactly those ``render`` gives for the same
pose: the background changes the pixels, not the geometry.

:func:`scene_set` draws a seeded set of such scenes: poses 0.6 to 1.2 m away, tilted up
to 35°, any roll, anywhere in the image with the whole grid in it, in front of ViSP's
real photographs (``visp-images``: the three ``backgrounds/`` and the 80 ``cube/``
frames, GPL-2.0-or-later, found through :func:`labkit.data_path`, never copied into
labkit).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import cv2
import numpy as np

from labkit import _checks
from labkit._checks import number
from labkit.vision.render import (BLACK, MAX_BLUR, MAX_NOISE, MAX_PIXELS, MAX_SUPERSAMPLE, WHITE, Frame, _spot_boxes,
                                 spot_coverage)
from labkit.vision.camera import Camera, _as_pose
from labkit.vision.poses import MAX_DISTANCE, target_pose
from labkit.vision.target import DotGrid

__all__ = ["Scene", "cluttered_scene", "fit_background", "scene_set", "photographs", "MAX_SHEET_MARGIN",
           "MIN_SHEET_MARGIN", "MAX_SCENES", "MAX_ATTEMPTS", "DEFAULT_BORDER", "MAX_TILT", "BACKGROUND_NAMES"]

#: Smallest ``sheet_margin``, spot spacings: half a spacing beyond the outer centres
#: still holds every spot (a spot is narrower than the spacing).
MIN_SHEET_MARGIN = 0.5
#: Largest ``sheet_margin``, spot spacings: a sheet 200 spacings wider than the grid is
#: a wall, not a sheet.
MAX_SHEET_MARGIN = 100.0
#: Most scenes of one :func:`scene_set`: each PAL frame is 442 kB, so 1000 are 442 MB.
MAX_SCENES = 1000
#: Poses drawn for one scene of :func:`scene_set` before it gives up (with the default
#: ranges about half the draws keep the grid in the image).
MAX_ATTEMPTS = 200
#: Default least distance from a projected spot centre to the image's edge, px: the
#: radius of a spot at 0.6 m (8 px) and three times as much again, so that every spot
#: and some paper around it are in the image.
DEFAULT_BORDER = 24.0
#: Largest ``max_tilt`` of :func:`scene_set`, rad (80°): beyond it the spots are slivers.
MAX_TILT = np.radians(80.0)
#: The photographs of ``visp-images/backgrounds`` that :func:`photographs` loads.
BACKGROUND_NAMES = ("klimt.png", "solvay-1927.png", "office-desk.png")

# Sub-samples per pixel side of the sheet's mask: 16 a pixel, coverage in steps of 1/16,
# finer than the blur (σ = 0.8 px) makes visible.
_SHEET_SUPERSAMPLE = 4
# Points per edge of the sheet's projected outline: enough to follow a distorted lens.
_OUTLINE_SAMPLES = 16
# Fractional bits of the vertices given to cv2.fillPoly.
_SHIFT = 3
# Vertices are clipped to this range (sub-sample px, before the shift): only a sheet seen
# almost edge-on reaches it, and int32 must hold it shifted.
_COORD_LIMIT = 2.0**26
# Largest zoom of the window :func:`scene_set` takes from a photograph, beyond covering
# the image: a random part of it, not always the same middle.
_MAX_ZOOM = 1.3


@dataclass(frozen=True)
class Scene(Frame):
    """A rendered cluttered frame and its truth: a :class:`~labkit.vision.Frame` (``image``,
    ``centres`` as :func:`labkit.vision.render` gives them for the same pose, ``inside``,
    ``pose``) and the sheet and the photograph around it.

    Attributes
    ----------
    image, centres, inside, pose
        As for :class:`~labkit.vision.Frame`.
    sheet : numpy.ndarray, shape (k, 2)
        The sheet's projected outline, px, a closed polygon (its last point joins the
        first).
    background : str
        Which photograph is behind the sheet (its file below ``visp-images``, or
        ``"backgrounds[i]"`` for the ``i``-th one passed to :func:`scene_set`); empty
        when :func:`cluttered_scene` was called directly.
    source : str
        ``"rendered"``: a synthetic frame (around a real photograph), not a camera's.
    """

    sheet: np.ndarray
    background: str = ""
    source: ClassVar[str] = "rendered"


def _background(value, name: str = "background") -> np.ndarray:
    """A background photograph as a 2-D uint8 array, or the error naming ``name``."""
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a grey photograph, a 2-D uint8 numpy array, got {type(value).__name__}")
    if value.dtype != np.uint8:
        raise TypeError(f"{name} must be 8-bit grey (dtype uint8), got {value.dtype}; convert it, e.g. with "
                        "cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)")
    if value.ndim != 2 or value.size == 0:
        hint = " (a colour photograph? convert it with cv2.cvtColor)" if value.ndim == 3 else ""
        raise ValueError(f"{name} must be a non-empty 2-D (height, width) grey photograph, got shape "
                         f"{value.shape}{hint}")
    return value


def fit_background(background, camera: Camera) -> np.ndarray:
    """A photograph fitted to the camera's image: scaled to cover it, then cropped.

    The photograph is scaled by ``max(width / w, height / h)`` (aspect ratio kept,
    ``cv2.INTER_AREA`` when it shrinks, ``cv2.INTER_LINEAR`` when it grows), so that
    it covers the whole image, and the middle of the scaled photograph is kept. A
    photograph of the camera's size is returned as it is (a copy).

    Parameters
    ----------
    background : numpy.ndarray, shape (h, w), uint8
        The grey photograph.
    camera : Camera
        The camera whose image size, ``(camera.height, camera.width)`` px, is wanted,
        at most :data:`~labkit.vision.render.MAX_PIXELS` pixels.

    Returns
    -------
    numpy.ndarray, shape (camera.height, camera.width), uint8

    Raises
    ------
    TypeError
        If ``background`` is not a uint8 numpy array or ``camera`` not labkit's.
    ValueError
        If ``background`` is not 2-D or is empty, or the camera has more than
        ``MAX_PIXELS`` pixels.
    """
    photo = _background(background)
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    _pixel_limit(camera)
    return _fit(photo, camera.width, camera.height)


def _pixel_limit(camera: Camera) -> None:
    _checks.work("camera", camera.width * camera.height, MAX_PIXELS, "pixels",
                 "render a crop of it (Camera.crop)")


def _fit(photo: np.ndarray, width: int, height: int) -> np.ndarray:
    """:func:`fit_background` on checked arguments."""
    h, w = photo.shape
    if (w, h) == (width, height):
        return photo.copy()
    scale = max(width / w, height / h)
    sw, sh = max(width, int(np.ceil(w * scale - 1e-9))), max(height, int(np.ceil(h * scale - 1e-9)))
    scaled = cv2.resize(photo, (sw, sh), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    x0, y0 = (sw - width) // 2, (sh - height) // 2
    return np.ascontiguousarray(scaled[y0:y0 + height, x0:x0 + width])


def _sheet_outline(camera: Camera, target: DotGrid, H: np.ndarray, margin: float) -> np.ndarray:
    """The sheet's projected outline, px, shape (4 * _OUTLINE_SAMPLES, 2)."""
    a = ((target.cols - 1) / 2 + margin) * target.spacing
    b = ((target.rows - 1) / 2 + margin) * target.spacing
    corners = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    t = np.arange(_OUTLINE_SAMPLES)[:, None] / _OUTLINE_SAMPLES
    edges = [corners[k] + t * (corners[(k + 1) % 4] - corners[k]) for k in range(4)]
    obj = np.concatenate(edges)
    obj = np.column_stack([obj, np.zeros(len(obj))])
    if not ((obj @ H[:3, :3].T + H[:3, 3])[:, 2] > 0).all():
        raise ValueError("the sheet is not wholly in front of the camera at this pose (pose must face the "
                         "camera, its target at a positive depth)")
    with np.errstate(all="ignore"):
        uv = camera._project(obj @ H[:3, :3].T + H[:3, 3])
    if not np.isfinite(uv).all():
        raise ValueError("the sheet's outline does not project to finite pixels at this pose")
    return uv


def _sheet_mask(outline: np.ndarray, width: int, height: int) -> np.ndarray:
    """Fraction of each pixel on the sheet, float32 in [0, 1], shape (height, width)."""
    mask = np.zeros((height, width), dtype=np.float32)
    lo = np.maximum(np.floor(outline.min(axis=0)).astype(np.int64) - 1, 0)
    hi = np.minimum(np.ceil(outline.max(axis=0)).astype(np.int64) + 2, [width, height])
    if (hi <= lo).any():
        return mask  # the sheet is out of the image
    (x0, y0), (x1, y1) = lo, hi
    s = _SHEET_SUPERSAMPLE
    fine = np.zeros(((y1 - y0) * s, (x1 - x0) * s), dtype=np.uint8)
    # Sub-sample (i, j) of the box has its centre at pixel x0 + (i + 0.5) / s - 0.5.
    sub = (outline - [x0, y0] + 0.5) * s - 0.5
    sub = np.clip(sub, -_COORD_LIMIT, _COORD_LIMIT)
    cv2.fillPoly(fine, [np.round(sub * 2**_SHIFT).astype(np.int32)], 255, cv2.LINE_8, _SHIFT)
    box = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)
    mask[y0:y1, x0:x1] = box / np.float32(255.0)
    return mask


def _look(noise, blur, sheet_margin) -> tuple[float, float, float]:
    noise = number("noise", noise, minimum=0.0, maximum=MAX_NOISE, unit="grey levels")
    blur = number("blur", blur, minimum=0.0, maximum=MAX_BLUR, unit="px")
    sheet_margin = number("sheet_margin", sheet_margin, minimum=MIN_SHEET_MARGIN, maximum=MAX_SHEET_MARGIN,
                          unit="spot spacings")
    return noise, blur, sheet_margin


def _scene_args(camera, target, rng) -> None:
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    _checks.instance("target", target, DotGrid, "a labkit.vision.DotGrid")
    _checks.instance("rng", rng, np.random.Generator, "a numpy.random.Generator")


def cluttered_scene(camera: Camera, target: DotGrid, pose, background, *, rng: np.random.Generator,
                    noise: float = 2.0, blur: float = 0.8, sheet_margin: float = 1.0,
                    supersample: int = 4) -> Scene:
    """Render ``target`` on a white sheet, in front of a photograph, seen from ``pose``.

    See the module's docstring for the steps. The dots and the sheet are rendered as
    :func:`labkit.vision.render` renders its paper; the photograph, fitted by
    :func:`fit_background`, fills every pixel off the sheet; blur and noise act on the
    whole image.

    Parameters
    ----------
    camera : Camera
        The camera, at most :data:`~labkit.vision.render.MAX_PIXELS` pixels.
    target : DotGrid
        The target printed on the sheet.
    pose : array_like, shape (4, 4)
        ᶜH_o, m.
    background : numpy.ndarray, shape (h, w), uint8
        A real grey photograph, of any size (fitted to the image).
    rng : numpy.random.Generator
        Source of the noise.
    noise : float
        Standard deviation of additive Gaussian noise, grey levels, 0 to
        :data:`~labkit.vision.render.MAX_NOISE`.
    blur : float
        Standard deviation of the optics' Gaussian blur, px, 0 to
        :data:`~labkit.vision.render.MAX_BLUR`.
    sheet_margin : float
        Distance from the outer spot centres to the sheet's edge, in spot spacings,
        :data:`MIN_SHEET_MARGIN` to :data:`MAX_SHEET_MARGIN`.
    supersample : int
        Sub-samples per pixel side for the spots' edges, 1 to
        :data:`~labkit.vision.render.MAX_SUPERSAMPLE`.

    Returns
    -------
    Scene

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``rng`` not a numpy Generator,
        ``background`` not a uint8 array, ``pose`` holds other than real numbers, a
        number is not a real number or ``supersample`` not an integer.
    ValueError
        If ``pose`` is not a finite 4x4 transform or leaves part of the sheet behind
        the camera, ``background`` is not a non-empty 2-D image, a number is not finite
        or out of range, or the camera has more than ``MAX_PIXELS`` pixels.
    """
    _scene_args(camera, target, rng)
    H = _as_pose(pose)
    photo = _background(background)
    noise, blur, sheet_margin = _look(noise, blur, sheet_margin)
    supersample = _checks.integer("supersample", supersample, minimum=1, maximum=MAX_SUPERSAMPLE)
    _pixel_limit(camera)
    outline = _sheet_outline(camera, target, H, sheet_margin)
    cov = spot_coverage(camera, target, H, supersample)
    img = cov * np.float32(BLACK - WHITE)
    img += np.float32(WHITE)
    behind = _fit(photo, camera.width, camera.height).astype(np.float32)
    alpha = _sheet_mask(outline, camera.width, camera.height)
    img -= behind
    img *= alpha
    img += behind  # alpha * sheet + (1 - alpha) * photograph: exactly the photograph off the sheet
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur, borderType=cv2.BORDER_REPLICATE)
    if noise > 0:
        img += np.float32(noise) * rng.standard_normal(img.shape, dtype=np.float32)
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    centres = np.full((target.n, 2), np.nan)
    front = (target.centres() @ H[:3, :3].T + H[:3, 3])[:, 2] > 0
    if front.any():
        centres[front] = camera.project_object(target.centres()[front], H)
    inside = _spot_boxes(camera, target, H)[1]
    return Scene(img.astype(np.uint8), centres, inside, H, outline)


@lru_cache(maxsize=1)
def _load_photographs() -> tuple:
    """``((name, image), ...)`` pools: each background photograph alone, the cube frames together."""
    from labkit._setup import data_path

    def read(path, name):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise FileNotFoundError(f"cannot read the photograph {path} of visp-images/{name}")
        return name, image

    try:
        pools = [(read(data_path("visp-images", "backgrounds", n), f"backgrounds/{n}"),) for n in BACKGROUND_NAMES]
        cube = sorted(data_path("visp-images", "cube").glob("image.*.png"))
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"the cluttered scenes need ViSP's real photographs (the visp-images data set), "
                                f"not found: {exc}. Pass backgrounds= your own grey photographs instead") from None
    if not cube:
        raise FileNotFoundError("visp-images/cube holds no image.*.png frames; the cluttered scenes need them "
                                "(or pass backgrounds= your own grey photographs)")
    pools.append(tuple(read(p, f"cube/{p.name}") for p in cube))
    return tuple(pools)


def photographs() -> list[tuple[str, np.ndarray]]:
    """ViSP's real photographs that :func:`scene_set` puts behind the sheet by default.

    Loaded once (later calls return the same arrays: do not write into them): the three
    photographs of ``visp-images/backgrounds`` (:data:`BACKGROUND_NAMES`) and the 80
    frames of ``visp-images/cube``.

    Returns
    -------
    list of (str, numpy.ndarray)
        ``(name, image)``: the file below ``visp-images`` and its grey uint8 image.

    Raises
    ------
    FileNotFoundError
        If the data set is not where :func:`labkit.data_path` looks, or a file of it
        cannot be read; the message says where it looked (a test skips on it).
    """
    return [item for pool in _load_photographs() for item in pool]


def _window(photo: np.ndarray, width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A random part of ``photo`` with the image's aspect ratio, at least 1/_MAX_ZOOM of
    what :func:`fit_background` would keep."""
    h, w = photo.shape
    scale = max(width / w, height / h) * rng.uniform(1.0, _MAX_ZOOM)
    cw, ch = min(w, max(1, int(round(width / scale)))), min(h, max(1, int(round(height / scale))))
    x0, y0 = int(rng.integers(w - cw + 1)), int(rng.integers(h - ch + 1))
    return photo[y0:y0 + ch, x0:x0 + cw]


def _pools(backgrounds) -> tuple:
    """The pools backgrounds are drawn from: one per given photograph, or the defaults."""
    if backgrounds is None:
        return _load_photographs()
    if isinstance(backgrounds, np.ndarray) or not isinstance(backgrounds, (list, tuple)):
        raise TypeError(f"backgrounds must be a list of grey photographs (2-D uint8 arrays) or None, got "
                        f"{type(backgrounds).__name__}")
    if not backgrounds:
        raise ValueError("backgrounds must hold at least one photograph (or be None for ViSP's)")
    return tuple(((f"backgrounds[{k}]", _background(b, f"backgrounds[{k}]")),) for k, b in enumerate(backgrounds))


def _distances(distance) -> tuple[float, float]:
    d = _checks.real_values("distance", distance, unit="m", allow_nan=True, allow_inf=True)
    if d.shape != (2,):
        raise ValueError(f"distance must be (nearest, farthest), m, got shape {d.shape}")
    lo = number("distance[0]", d[0], minimum=0.0, strict=True, maximum=MAX_DISTANCE, unit="m")
    hi = number("distance[1]", d[1], minimum=lo, maximum=MAX_DISTANCE, unit="m")
    return lo, hi


def _fitting_pose(camera: Camera, target: DotGrid, rng: np.random.Generator, distance, max_tilt: float,
                  border: float) -> np.ndarray:
    """A random pose whose projected spot centres all lie ``border`` px inside the image."""
    lo, hi = distance
    for _ in range(MAX_ATTEMPTS):
        d = rng.uniform(lo, hi)
        tilt = rng.uniform(0.0, max_tilt)
        axis, roll = rng.uniform(0.0, 2 * np.pi, size=2)
        u, v = rng.uniform(0.0, camera.width - 1), rng.uniform(0.0, camera.height - 1)
        pose = target_pose(d, tilt, axis, roll, (d * (u - camera.cx) / camera.fx, d * (v - camera.cy) / camera.fy))
        P = target.centres() @ pose[:3, :3].T + pose[:3, 3]
        if not (P[:, 2] > 0).all():
            continue
        uv = camera._project(P)
        if (uv >= border).all() and (uv[:, 0] <= camera.width - 1 - border).all() and \
                (uv[:, 1] <= camera.height - 1 - border).all():
            return pose
    raise ValueError(f"no pose of {MAX_ATTEMPTS} drawn kept the whole grid {border:g} px inside the "
                     f"{camera.width}x{camera.height} image at distance {lo:g} to {hi:g} m: move the target "
                     "farther, or lower border")


def scene_set(camera: Camera, n: int, rng: np.random.Generator, backgrounds=None, distance=(0.6, 1.2),
              max_tilt: float = np.radians(35.0), *, target: DotGrid | None = None, noise: float = 2.0,
              blur: float = 0.8, sheet_margin: float = 1.0, border: float = DEFAULT_BORDER) -> list[Scene]:
    """``n`` seeded cluttered scenes of the template, the whole grid in each image.

    For each scene, in this order from ``rng``: a pose (distance uniform in
    ``distance``, tilt uniform up to ``max_tilt`` about an axis of any direction, any
    roll, the target's centre at a uniformly drawn pixel; drawn again, at most
    :data:`MAX_ATTEMPTS` times, until every spot centre is ``border`` px inside the
    image), a photograph (one of the pools with equal chances, then one of its images:
    by default the three background photographs are a pool each and the 80 cube frames
    one pool, so a quarter of the scenes show the cube), a random window of it (up to
    1.3 times closer than :func:`fit_background`'s, anywhere in it), and the noise of
    :func:`cluttered_scene`.

    Parameters
    ----------
    camera : Camera
        The camera (:meth:`Camera.pal` for the lab's 768×576 frames).
    n : int
        Number of scenes, 0 to :data:`MAX_SCENES`.
    rng : numpy.random.Generator
        The one source of randomness: the same seed gives the same scenes.
    backgrounds : list of numpy.ndarray, optional
        Grey uint8 photographs to draw from, each with equal chances; by default ViSP's
        (:func:`photographs`), loaded once.
    distance : (float, float)
        Nearest and farthest depth of the target's centre, m.
    max_tilt : float
        Largest tilt of the target, rad, 0 to :data:`MAX_TILT`.
    target : DotGrid, optional
        The target (default the paper's 5×5, 20 mm spacing, 10 mm spots).
    noise : float
        Noise σ, grey levels (see :func:`cluttered_scene`).
    blur : float
        Blur σ, px.
    sheet_margin : float
        Sheet edge beyond the outer spot centres, spot spacings.
    border : float
        Least distance of a projected spot centre from the image's edge, px, >= 0.

    Returns
    -------
    list of Scene
        With ``Scene.background`` naming the photograph behind each.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``rng`` not a numpy Generator,
        ``n`` not an integer, ``backgrounds`` not a list of uint8 arrays, or a number not
        a real number.
    ValueError
        If a number is out of range (``distance`` not ``0 < nearest <= farthest``), a
        background is not a non-empty 2-D image, or no pose in ``MAX_ATTEMPTS`` fits
        the grid in the image.
    FileNotFoundError
        If ``backgrounds`` is None and ViSP's data set is absent (see
        :func:`photographs`).
    """
    target = DotGrid() if target is None else target
    _scene_args(camera, target, rng)
    n = _checks.integer("n", n, minimum=0, maximum=MAX_SCENES)
    span = _distances(distance)
    max_tilt = number("max_tilt", max_tilt, minimum=0.0, maximum=MAX_TILT, unit="rad")
    border = number("border", border, minimum=0.0, maximum=float(min(camera.width, camera.height)), unit="px")
    _look(noise, blur, sheet_margin)
    _pixel_limit(camera)
    pools = _pools(backgrounds) if n else ()
    scenes = []
    for _ in range(n):
        pose = _fitting_pose(camera, target, rng, span, max_tilt, border)
        pool = pools[int(rng.integers(len(pools)))]
        name, photo = pool[int(rng.integers(len(pool)))]
        window = _window(photo, camera.width, camera.height, rng)
        scene = cluttered_scene(camera, target, pose, window, rng=rng, noise=noise, blur=blur,
                                sheet_margin=sheet_margin)
        scenes.append(dataclasses.replace(scene, background=name))
    return scenes
