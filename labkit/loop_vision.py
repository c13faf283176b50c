"""The vision side of the 1-DOF loop on frames: what the camera on the arm sees, and what is measured in it.

:func:`labkit.experiment.visual_loop` measures the object either by emulation, ``K_l·(x_o
- x_c)`` pixels from the acknowledged position, or on frames from a source of
:mod:`labkit.vision.frames`. On frames, every T2 it reads one, finds the spot in it
(:class:`SpotMeasure`: the spot followed from frame to frame, or a grid's centroid),
takes the spot's offset from the reference pixel along the image axis of the loop's
axis (``u`` for ``x``, ``v`` for ``y``: the camera's axes are taken along the arm's)
and divides it by ``K̂_l``. The measurement's age is the source's clock now less the
frame's capture stamp: measured, not assumed.

:class:`LoopScene` is the renderer's view in that loop: the target facing the camera
at :data:`LOOP_DEPTH`, displaced along the axis by the object's position relative to
the camera, which the loop sets before each frame (the object's motion less the
acknowledged position, as the emulated vision takes it). With the default camera
``Camera.pal()`` its lens gain ``fx/depth`` is :data:`labkit.sim.DEFAULT_LENS_GAIN`,
so the loop on rendered frames is the loop on emulated vision, up to the centroid's
error. :func:`loop_frames` makes the source that ``python -m labkit run --camera
SOURCE`` reads.
"""

from __future__ import annotations

import numpy as np

from labkit import _checks

__all__ = ["LOOP_DEPTH", "FRAME_AXES", "LoopScene", "SpotMeasure", "loop_frames"]

#: Distance of the target's plane from the camera in the rendered loop, m: the default
#: camera's ``fx/0.48`` is 2000 px/m, the lens gain the simulator assumes
#: (:data:`labkit.sim.DEFAULT_LENS_GAIN`).
LOOP_DEPTH = 0.48
#: The loop's axes that a spot's image shows, and the image coordinate each moves.
FRAME_AXES = {"x": 0, "y": 1}


def _frame_axis(axis) -> str:
    axis = _checks.text("axis", axis)
    if axis not in FRAME_AXES:
        raise ValueError(f"axis must be x or y on frames (a spot's image moves along u and v only; depth and "
                         f"the rotations need the emulated vision), got {axis!r}")
    return axis


class LoopScene:
    """ᶜH_o for :class:`~labkit.vision.frames.RenderedFrames` in the 1-DOF loop.

    The target faces the camera ``depth`` in front of it, displaced along the camera's
    ``x`` (or ``y``) by :attr:`relative`, which :func:`~labkit.experiment.visual_loop`
    sets to ``x_o - x_c`` before each frame.

    Parameters
    ----------
    depth : float
        The target's distance, m (> 0, at most 100).
    axis : {"x", "y"}
        The loop's axis.

    Attributes
    ----------
    relative : float
        The object's position relative to the camera along the axis, m.

    Raises
    ------
    TypeError
        If ``depth`` is not a number or ``axis`` not a string.
    ValueError
        If ``depth`` is out of range or ``axis`` is not x or y.
    """

    def __init__(self, depth: float = LOOP_DEPTH, axis: str = "x"):
        self.depth = _checks.number("depth", depth, minimum=0.0, strict=True, maximum=100.0, unit="m")
        self.axis = _frame_axis(axis)
        self.relative = 0.0

    def __call__(self, t: float) -> np.ndarray:
        """The pose now (``t`` plays no part: the loop sets :attr:`relative`).

        Parameters
        ----------
        t : float
            The capture time, s.

        Returns
        -------
        numpy.ndarray, shape (4, 4)

        Raises
        ------
        ValueError
            If :attr:`relative` is not a finite number of at most 100 m.
        """
        from labkit.vision.poses import target_pose

        offset = (self.relative, 0.0) if self.axis == "x" else (0.0, self.relative)
        return target_pose(self.depth, offset=offset)

    def describe(self) -> dict:
        """The scene, for a recording's header.

        Returns
        -------
        dict
        """
        return {"scene": "the target facing the camera, displaced along the loop's axis by x_o - x_c",
                "depth": self.depth, "axis": self.axis}


class SpotMeasure:
    """The image feature of a frame, px: the spot followed from frame to frame, or a grid's centroid.

    Without ``grid``, the first frame's spot nearest the reference pixel is taken, and
    from then on the spot nearest the one before (:func:`labkit.vision.detect_spots`).
    With ``grid``, the centroid of the grid's spots (:func:`labkit.vision.detect_grid`).

    Parameters
    ----------
    polarity : {"dark", "bright", "auto"}
        Black spots on white (the paper's targets), white on black, or chosen on the
        first frame: dark spots when its median grey level is above the middle of its
        range (a light background), else bright ones.
    grid : (int, int), optional
        ``(rows, cols)`` of a dot grid to find.
    reference : (float, float), optional
        The pixel ``(u, v)`` where the feature is when the object is where it should
        be (default: the image's centre, ``((W - 1) / 2, (H - 1) / 2)``, the principal
        point of ``Camera.pal()``).
    **spot_options
        Passed to :func:`~labkit.vision.detect_spots` (``downsample``, ``min_area``...).

    Attributes
    ----------
    last_miss : str or None
        Why the last frame gave no feature.

    Raises
    ------
    TypeError
        If ``polarity`` is not a string, ``reference`` not two numbers, or a spot
        option is unknown or of the wrong type.
    ValueError
        If ``polarity`` is unknown, ``grid`` is not a grid's shape, ``reference`` is
        not two finite numbers or a spot option is out of range.
    """

    def __init__(self, polarity: str = "dark", *, grid=None, reference=None, **spot_options):
        from labkit.vision.spots import check_spot_options

        self.polarity = _checks.choice("polarity", polarity, ("dark", "bright", "auto"))
        self.grid = None if grid is None else _checks.grid_shape(grid)
        self.reference = None if reference is None else _checks.points("reference", reference, count=1, single=True)[0]
        self.spot_options = check_spot_options(dict(spot_options))
        self.reset()

    def reset(self) -> None:
        """Forget the spot followed (and an automatic polarity)."""
        self._last = None
        self._polarity = None if self.polarity == "auto" else self.polarity
        self.last_miss = None

    def _centre(self, image) -> np.ndarray:
        if self.reference is not None:
            return self.reference
        return np.array([(image.shape[1] - 1) / 2, (image.shape[0] - 1) / 2])

    def __call__(self, image) -> np.ndarray | None:
        """The feature ``(u, v)`` in ``image``, px, or None (the reason in :attr:`last_miss`).

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            A grey frame.

        Returns
        -------
        numpy.ndarray, shape (2,), or None

        Raises
        ------
        TypeError, ValueError
            For an image that is not 2-D uint8, or too small for the detector.
        """
        from labkit.vision import GridNotFound, detect_grid, detect_spots

        image = _checks.image(image)
        if self._polarity is None:
            lo, hi = int(image.min()), int(image.max())
            self._polarity = "dark" if np.median(image) > (lo + hi) / 2 else "bright"
        if self.grid is not None:
            try:
                return detect_grid(image, self.grid, self._polarity, **self.spot_options).mean(axis=0)
            except GridNotFound as exc:
                self.last_miss = f"no {self.grid[0]}x{self.grid[1]} grid: {exc}"
                return None
        centroids = detect_spots(image, self._polarity, **self.spot_options).centroids
        if not len(centroids):
            self.last_miss = f"no {self._polarity} spot in the frame"
            return None
        near = self._centre(image) if self._last is None else self._last
        self._last = centroids[np.argmin(np.linalg.norm(centroids - near, axis=1))]
        return self._last.copy()

    def offset(self, image, axis: str = "x") -> float | None:
        """The feature's offset from the reference pixel along the loop's axis, px (None: no feature).

        Parameters
        ----------
        image : numpy.ndarray, shape (height, width), uint8
            A grey frame.
        axis : {"x", "y"}
            The loop's axis: ``u`` is measured for ``x``, ``v`` for ``y``.

        Returns
        -------
        float or None

        Raises
        ------
        TypeError, ValueError
            For a bad image, or an axis other than x and y.
        """
        k = FRAME_AXES[_frame_axis(axis)]
        feature = self(image)
        return None if feature is None else float(feature[k] - self._centre(image)[k])

    def describe(self) -> dict:
        """How the feature is measured, for a recording's header.

        Returns
        -------
        dict
        """
        return {"feature": "grid centroid" if self.grid else "spot followed", "polarity": self.polarity,
                "grid": self.grid, "reference": None if self.reference is None else self.reference.tolist(),
                "spot_options": self.spot_options}


def loop_frames(source, arm, *, axis: str = "x", camera=None, target=None, depth: float = LOOP_DEPTH,
                noise: float = 0.0, rng=None, rate: float | None = None):
    """The frame source a loop on ``arm`` reads, from a SOURCE of ``run --camera``.

    Parameters
    ----------
    source : str
        ``"render"``, a folder of images, ``"camera:N"``, an index or a URL (see
        :func:`labkit.vision.frames.parse_source`).
    arm : labkit.alter.arm.ArmBase
        The arm: the renderer and a folder are stamped on its clock (``arm.now``).
    axis : {"x", "y"}
        The loop's axis (the renderer's scene moves along it).
    camera, target : optional
        The renderer's camera and target (default ``Camera.pal()`` and the single
        spot of §2.1, ``DotGrid.single_spot()``).
    depth : float
        The renderer's target distance, m.
    noise : float
        The renderer's image noise, grey levels (needs ``rng``).
    rng : numpy.random.Generator, optional
        The noise's source.
    rate : float, optional
        A folder's frame rate, frames/s (default
        :data:`~labkit.vision.frames.DEFAULT_RATE`).

    Returns
    -------
    labkit.vision.frames.FrameSource
        Open: close it (or use it in a ``with`` block).

    Raises
    ------
    TypeError, ValueError
        For a bad source, axis or renderer option, or an arm that is not one.
    labkit.vision.frames.FrameError
        If a folder holds no frames or a camera cannot be opened.
    """
    from labkit.alter.arm import ArmBase
    from labkit.vision import Camera, DotGrid
    from labkit.vision.frames import DEFAULT_RATE, CameraFrames, FolderFrames, RenderedFrames, parse_source

    kind, where = parse_source(source)
    _checks.instance("arm", arm, ArmBase, "an arm of labkit.alter.arm")
    if kind == "renderer":
        scene = LoopScene(depth, axis)
        return RenderedFrames(Camera.pal() if camera is None else camera,
                              DotGrid.single_spot() if target is None else target, scene, clock=arm.now,
                              noise=noise, rng=rng)
    if kind == "folder":
        return FolderFrames(where, rate=DEFAULT_RATE if rate is None else rate, clock=arm.now)
    return CameraFrames(where)


class _EmulatedVision:
    """The emulated measurement of :func:`~labkit.experiment.visual_loop`: ``(K_l·(x_o - x_c) + noise)/K̂_l``."""

    kind = "emulated"

    def __init__(self, K_l, K_hat, noise_px, rng, T1, n):
        self.K_l, self.K_hat, self.noise_px, self.rng, self.T1, self.n = K_l, K_hat, noise_px, rng, T1, n
        self.pending = 0.0  # no image processed before the first: the vision reports zero
        self.missed = 0

    def prepare(self) -> None:
        """Nothing to load."""

    def begin(self) -> None:
        """Nothing to start: the emulated vision needs no clock."""

    def take(self, relative: float) -> float:
        """The measurement of the last T2 for the controller; this T2's image is taken."""
        e = self.pending
        noise = self.rng.normal(0.0, self.noise_px) if self.noise_px > 0 else 0.0
        self.pending = (self.K_l * relative + noise) / self.K_hat
        return e

    def age(self, i: int) -> float:
        """The age of the measurement in force ``i`` ticks into the T2: one T2 of processing, assumed."""
        return (self.n + i) * self.T1

    def describe(self) -> dict:
        return {"kind": "emulated", "from": "the acknowledged position, K_l·(x_o - x_c) px"}


class _FrameVision:
    """The measurement of :func:`~labkit.experiment.visual_loop` on frames (see the module docstring)."""

    def __init__(self, frames, measure, axis, K_hat):
        from labkit.vision.frames import FrameSource

        self.frames = _checks.instance("frames", frames, FrameSource, "a frame source of labkit.vision.frames")
        if frames.clock is None:
            raise ValueError("frames has no clock: its stamps are a recording's own, and the measurements' ages "
                             "could not be measured; give it one (FolderFrames(..., clock=arm.now))")
        self.measure = SpotMeasure() if measure is None else _checks.instance(
            "measure", measure, SpotMeasure, "a labkit.loop_vision.SpotMeasure")
        self.axis, self.K_hat = _frame_axis(axis), K_hat
        self.kind = frames.kind
        self.scene = getattr(frames, "pose_of", None)
        self.missed, self.last_miss = 0, None

    def prepare(self) -> None:
        """One measurement of a throwaway image, before anything moves: the detector's compiled kernels
        load on their first call, which would otherwise take the first T2's time (most of a second)."""
        import copy

        import cv2

        from labkit.vision.frames import RenderedFrames
        from labkit.vision.render import render

        if isinstance(self.frames, RenderedFrames):
            f = self.frames
            image = render(f.camera, f.target, f.pose_of(float(f.clock()))).image
        else:
            image = np.full((96, 96), 200, np.uint8)
            cv2.circle(image, (48, 48), 12, 30, -1)
        try:
            copy.deepcopy(self.measure).offset(image, self.axis)
        except ValueError:
            pass  # a detector that refuses this image refuses it again in the run, and says why there

    def begin(self) -> None:
        self.measure.reset()
        self.pending = (0.0, float(self.frames.clock()))  # nothing seen yet: zero, as old as the run
        self.used = self.pending

    def take(self, relative: float) -> float:
        """The measurement of the last T2's frame for the controller; this T2's frame is read and measured."""
        from labkit.vision.frames import FrameError, FramesEnded

        self.used = self.pending
        if isinstance(self.scene, LoopScene):
            self.scene.relative = relative
        try:
            frame = self.frames.read()
            offset = self.measure.offset(frame.image, self.axis)
            why = self.measure.last_miss
        except (FrameError, FramesEnded, ValueError) as exc:
            # no new measurement: the last one is held and ages, and the limits' watchdog acts on its age
            offset, why = None, str(exc)
        if offset is None:
            self.missed, self.last_miss = self.missed + 1, why
        else:
            self.pending = (offset / self.K_hat, frame.t)
        return self.used[0]

    def age(self, i: int) -> float:
        """The measured age of the measurement in force, s: the source's clock now less its frame's stamp."""
        return max(0.0, float(self.frames.clock()) - self.used[1])

    def describe(self) -> dict:
        return {**self.frames.describe(), "measure": self.measure.describe()}
