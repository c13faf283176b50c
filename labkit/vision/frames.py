"""Frame sources: the images the vision side of a live run reads, each with its capture time stamp.

One interface for three kinds of source, so that the loop of :func:`labkit.experiment.visual_loop`
reads a real camera, a folder of recorded images or the renderer with the same calls.
Every source is a context manager with ``read() -> TimedFrame``, ``close()`` and
iteration (``for frame in source``, until it ends), and ``describe()`` for a
recording's header:

- :class:`CameraFrames`: a real camera (a device index) or a stream (a URL or a video
  file) through OpenCV's ``cv2.VideoCapture``, converted to grey. Its time stamps are
  ``time.monotonic()`` read right after ``grab()``, when the frame has been captured;
  the backend's own stamp (``CAP_PROP_POS_MSEC``) goes with it where the backend gives
  one. A live camera is read by a thread of its own, so that the newest frame is there
  when the loop asks: OpenCV's backends queue a few frames, and a camera read only
  once a T2 would hand out frames several periods old.
- :class:`FolderFrames`: recorded images in name order, time-stamped from their frame
  rate; given a clock, played as a camera would deliver them on it.
- :class:`RenderedFrames`: :func:`labkit.vision.render` driven by a pose callable. Its
  frames are synthetic (labelled ``"renderer"``), never camera data.

Each frame carries the time at which it was captured, on the source's ``clock``, so that
the age of a measurement made from it, and so the vision delay of a run, is measured
rather than assumed. The environment variable :data:`CAMERA_VARIABLE` names a real camera
for the code that reads it (``python -m labkit run``, notebook 13); no source reads it
itself.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from labkit import _checks

__all__ = ["SOURCES", "CAMERA_VARIABLE", "DEFAULT_RATE", "MAX_RATE", "MAX_FILES", "MAX_FILE_BYTES", "FrameError",
           "FramesEnded", "TimedFrame", "FrameSource", "CameraFrames", "FolderFrames", "RenderedFrames",
           "parse_source"]

#: The kinds of source, as a :class:`TimedFrame` labels them.
SOURCES = ("camera", "folder", "renderer")
#: The environment variable naming a real camera (``0``, ``camera:0``, a stream URL).
CAMERA_VARIABLE = "LABKIT_CAMERA"
#: Frame rate of a folder of images when none is given, frames/s: a PAL camera's 25
#: (the paper's Pulnix CCD is PAL, §5; the rate of a given recording is an assumption).
DEFAULT_RATE = 25.0
#: Highest frame rate a folder may be given, frames/s: far beyond any camera here.
MAX_RATE = 1e5
#: Most images a folder may hold: an hour of 25 frames/s, ten times over.
MAX_FILES = 1_000_000
#: Largest image file read, bytes: a 16-bit 8192×8192 PNG fits; a larger file is no frame.
MAX_FILE_BYTES = 2**28
#: Longest a live camera's ``read`` waits for a new frame when none is given, s.
DEFAULT_TIMEOUT = 2.0


class FrameError(OSError):
    """A source that cannot be opened, or a frame that cannot be read: the message names the device or file."""


class FramesEnded(EOFError):
    """The source has no more frames (the end of a file or a folder)."""


@dataclass(frozen=True)
class TimedFrame:
    """One grey image and when it was captured.

    Attributes
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    t : float
        Capture time stamp, s, on the source's ``clock`` (a folder read without a
        clock: from its first frame, on the recording's own clock).
    index : int
        The frame's number from the source's start, 0, 1, ... (frames a live camera
        captured and nobody read are counted).
    source : str
        ``"camera"``, ``"folder"`` or ``"renderer"`` (synthetic).
    name : str
        The file or the device it came from (empty for the renderer).
    device_time : float
        The backend's own stamp, s (``CAP_PROP_POS_MSEC``: a file's position, a
        driver's capture time); NaN where the source has none.
    """

    image: np.ndarray
    t: float
    index: int
    source: str
    name: str = ""
    device_time: float = math.nan


@contextlib.contextmanager
def _quiet_opencv():
    """OpenCV's own log off: a device that is not there or a broken file is reported by the error raised."""
    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        log.setLogLevel(level)


def _grey(image, where: str) -> np.ndarray:
    """An 8-bit grey image from what a backend gave (grey, BGR or BGRA), or a FrameError."""
    if not isinstance(image, np.ndarray) or image.size == 0:
        raise FrameError(f"{where} gave no image")
    if image.dtype != np.uint8:
        raise FrameError(f"{where} gave {image.dtype} pixels, not 8-bit ones")
    if image.ndim == 3 and image.shape[2] in (3, 4):
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim != 2:
        raise FrameError(f"{where} gave an image of shape {image.shape}, not a grey or colour one")
    return np.ascontiguousarray(image)


def _clock(clock):
    if clock is not None and not callable(clock):
        raise TypeError(f"clock must be callable (returning s), got {_checks._got(clock)}")
    return clock


class FrameSource:
    """What every frame source shares: the context manager, iteration, ``closed``.

    A kind sets ``kind`` and ``clock`` (the callable its stamps are read from, s; None
    when they are a recording's own) and implements ``_read``, ``_release`` and
    ``describe``.
    """

    kind = ""
    clock = None

    def __init__(self):
        self._closed = False
        self._index = 0

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def read(self) -> TimedFrame:
        """The next frame.

        Returns
        -------
        TimedFrame

        Raises
        ------
        FramesEnded
            If the source has no more frames.
        FrameError
            If the frame cannot be read (the message says which and why), or the
            source is closed.
        """
        if self._closed:
            raise FrameError(f"the {self.kind} source is closed")
        return self._read()

    def close(self) -> None:
        """Release the device (a second call does nothing)."""
        if not self._closed:
            self._closed = True
            self._release()

    def describe(self) -> dict:  # pragma: no cover - every kind has its own
        """What the source is, for a recording's header."""
        raise NotImplementedError

    def _read(self) -> TimedFrame:  # pragma: no cover
        raise NotImplementedError

    def _release(self) -> None:
        """Nothing to release (a kind that holds a device says otherwise)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self):
        while True:
            try:
                yield self.read()
            except FramesEnded:
                return


class CameraFrames(FrameSource):
    """A real camera or a stream, through ``cv2.VideoCapture``.

    Parameters
    ----------
    device : int or str
        A device index (0 for the first camera), or a stream OpenCV opens: a URL
        (``rtsp://...``, ``http://...``) or a video file.
    live : bool, optional
        Read by a thread of its own that keeps only the newest frame (see the module
        docstring); :meth:`read` then returns the newest frame captured since the
        last read, waiting for one if there is none. Without it each :meth:`read`
        grabs the stream's next frame, none skipped. Default: live for a device index
        or a URL, not for a file.
    timeout : float
        Longest a live read waits for a new frame, s.

    Attributes
    ----------
    clock : callable
        ``time.monotonic``: the clock of the frames' stamps, s.

    Raises
    ------
    TypeError
        If ``device`` is neither an integer nor a string, ``live`` is not a bool or
        ``timeout`` not a number.
    ValueError
        If ``device`` is a negative index or an empty string, or ``timeout`` is not
        positive.
    FrameError
        If the device or stream cannot be opened.
    """

    kind = "camera"

    def __init__(self, device, *, live: bool | None = None, timeout: float = DEFAULT_TIMEOUT):
        super().__init__()
        if isinstance(device, str):
            if not device:
                raise ValueError("device must be a device index, a URL or a video file, got an empty string")
        else:
            device = _checks.integer("device", device, minimum=0)
        self.device = device
        self.live = (isinstance(device, int) or "://" in device) if live is None else _checks.flag("live", live)
        self.timeout = _checks.number("timeout", timeout, minimum=0.0, strict=True, unit="s")
        self.clock = time.monotonic
        with _quiet_opencv():
            self._cap = cv2.VideoCapture(device)
            opened = self._cap.isOpened()
        if not opened:
            self._cap.release()
            self._closed = True
            what = f"camera {device}" if isinstance(device, int) else f"stream {device!r}"
            raise FrameError(f"cannot open the {what}: no backend of OpenCV could; check that it is there, "
                             "connected, and not held by another program")
        self.backend = self._cap.getBackendName()
        self._cond = threading.Condition()
        self._latest: TimedFrame | None = None
        self._given = -1  # index of the last frame read
        self._problem: Exception | None = None
        self._thread = None
        if self.live:
            self._thread = threading.Thread(target=self._grab_all, name="labkit-camera", daemon=True)
            self._thread.start()

    def _grab(self) -> TimedFrame | None:
        """The stream's next frame, stamped at its capture (None at its end)."""
        name = str(self.device)
        try:
            if not self._cap.grab():
                return None
            t = time.monotonic()  # the frame is captured once grab returns; retrieve only decodes it
            msec = self._cap.get(cv2.CAP_PROP_POS_MSEC)
            ok, image = self._cap.retrieve()
        except cv2.error as exc:
            raise FrameError(f"camera {name}: OpenCV failed on frame {self._index}: {exc}") from None
        if not ok:
            raise FrameError(f"camera {name}: frame {self._index} was grabbed but cannot be decoded")
        frame = TimedFrame(_grey(image, f"camera {name}"), t, self._index, "camera", name,
                           msec / 1e3 if msec >= 0 else math.nan)
        self._index += 1
        return frame

    def _grab_all(self) -> None:
        """The live thread: grab every frame as it comes, keep the newest."""
        try:
            while not self._closed:
                frame = self._grab()
                with self._cond:
                    if frame is None:
                        self._problem = FrameError(f"camera {self.device}: the stream stopped delivering frames")
                        self._cond.notify_all()
                        return
                    self._latest = frame
                    self._cond.notify_all()
        except FrameError as exc:
            with self._cond:
                self._problem = exc
                self._cond.notify_all()

    def _read(self) -> TimedFrame:
        if not self.live:
            frame = self._grab()
            if frame is None:
                raise FramesEnded(f"the stream {self.device!r} has no more frames")
            return frame
        with self._cond:
            new = self._cond.wait_for(lambda: (self._latest is not None and self._latest.index > self._given)
                                      or self._problem is not None or self._closed, self.timeout)
            if self._latest is not None and self._latest.index > self._given:
                self._given = self._latest.index
                return self._latest
            if self._problem is not None:
                raise self._problem
            if not new:
                raise FrameError(f"camera {self.device}: no new frame within {self.timeout:g} s")
            raise FrameError(f"the camera source {self.device} is closed")

    def _release(self) -> None:
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(self.timeout + 1.0)
            if self._thread.is_alive():
                return  # a grab that hangs: the capture is not released under it (the thread is a daemon)
        self._cap.release()

    def describe(self) -> dict:
        """The device, the backend and how it is read.

        Returns
        -------
        dict
        """
        return {"kind": "camera", "device": self.device, "backend": self.backend, "live": self.live,
                "clock": "time.monotonic, read right after grab()"}

    def __repr__(self) -> str:
        return f"CameraFrames({self.device!r}, live={self.live})"


def _pattern(pattern) -> str:
    pattern = _checks.text("pattern", pattern)
    separators = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    if not pattern or any(s in pattern for s in separators) or ".." in pattern or "\x00" in pattern:
        raise ValueError(f"pattern must be a pattern of file names inside the folder (no separators, no '..'), "
                         f"got {pattern!r}")
    return pattern


class FolderFrames(FrameSource):
    """Recorded images in a folder, in name order.

    Parameters
    ----------
    path : str or os.PathLike
        The folder.
    pattern : str
        Which files are frames: a glob pattern of names (no separators), such as
        ``"*.png"``; files that match it and resolve (symbolic links followed) outside
        the folder are refused.
    rate : float
        Frames per second of the recording, from 0 to :data:`MAX_RATE`: frame ``i`` is
        stamped ``i / rate`` after the first.
    clock : callable, optional
        A clock, s (an arm's ``now``). Given one, the folder plays as a camera would
        deliver it on that clock from the first :meth:`read`: each read returns the
        newest frame due by then (a read sooner than the next frame returns the same
        one again, older), and its stamp is when it was due. Without one, each read
        returns the next frame, stamped on the recording's own clock.

    Attributes
    ----------
    files : list of pathlib.Path
        The frames, in order.

    Raises
    ------
    TypeError
        If ``path`` is not a path, ``pattern`` not a string, ``rate`` not a number or
        ``clock`` not callable.
    ValueError
        If ``pattern`` holds a separator or ``..``, or ``rate`` is out of range.
    FrameError
        If the folder does not exist, holds no file that matches (or more than
        :data:`MAX_FILES`), or a match leads outside it. A file that is not an image
        is found when it is read: :meth:`read` raises FrameError naming it.
    """

    kind = "folder"

    def __init__(self, path, pattern: str = "*.png", rate: float = DEFAULT_RATE, *, clock=None):
        super().__init__()
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"path must be a folder (str or os.PathLike), got {_checks._got(path)}")
        self.pattern = _pattern(pattern)
        self.rate = _checks.number("rate", rate, minimum=0.0, strict=True, maximum=MAX_RATE, unit="frames/s")
        self.clock = _clock(clock)
        self.path = Path(path)
        if not self.path.is_dir():
            raise FrameError(f"{self.path} is not a folder of images")
        root = self.path.resolve()
        files = []
        for p in self.path.glob(self.pattern):
            if len(files) >= MAX_FILES:
                raise FrameError(f"{self.path} holds more than {MAX_FILES} files matching {self.pattern!r}")
            if not p.is_file():
                continue
            if root not in p.resolve().parents:
                raise FrameError(f"{p.name} in {self.path} leads outside the folder (a symbolic link); "
                                 "frames are read from inside the folder given only")
            files.append(p)
        if not files:
            raise FrameError(f"{self.path} holds no file matching {self.pattern!r}: an empty folder has no frames")
        self.files = sorted(files, key=lambda p: p.name)
        self._start = None  # the clock's time of the first read
        self._cached = (-1, None)

    def _image(self, i: int) -> np.ndarray:
        """Frame ``i``'s pixels, decoded from its file's bytes (a FrameError naming it if it is no image)."""
        if self._cached[0] == i:
            return self._cached[1]
        p, image = self.files[i], None
        try:
            size = p.stat().st_size
            data = p.read_bytes() if size <= MAX_FILE_BYTES else b""
        except OSError as exc:
            raise FrameError(f"{p.name} in {self.path} cannot be read: {exc.strerror or exc}") from None
        with _quiet_opencv():
            try:
                image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE) if data else None
            except (cv2.error, MemoryError):  # a header OpenCV refuses, or one claiming a huge image
                image = None
        if image is None or image.ndim != 2 or image.size == 0:
            raise FrameError(f"{p.name} in {self.path} is not an image OpenCV can read (or is over "
                             f"{MAX_FILE_BYTES} bytes)")
        self._cached = (i, image)
        return image

    def _read(self) -> TimedFrame:
        n = len(self.files)
        if self.clock is None:
            i, t = self._index, self._index / self.rate
            if i >= n:
                raise FramesEnded(f"the {n} frames of {self.path} are used up")
            self._index += 1
        else:
            now = float(self.clock())
            if self._start is None:
                self._start = now
            i = int(math.floor((now - self._start) * self.rate + 1e-9))  # 1e-9: a frame due now is due
            if i >= n:
                raise FramesEnded(f"the {n} frames of {self.path} ({n / self.rate:g} s at {self.rate:g} "
                                  f"frames/s) are played")
            t = self._start + i / self.rate
        return TimedFrame(self._image(i), t, i, "folder", self.files[i].name)

    def describe(self) -> dict:
        """The folder, its frames and their rate.

        Returns
        -------
        dict
        """
        return {"kind": "folder", "path": str(self.path), "pattern": self.pattern, "frames": len(self.files),
                "rate": self.rate, "clock": "played on the reader's clock" if self.clock else "the recording's"}

    def __len__(self) -> int:
        return len(self.files)

    def __repr__(self) -> str:
        return f"FolderFrames({str(self.path)!r}, {self.pattern!r}, rate={self.rate:g})"


class RenderedFrames(FrameSource):
    """Synthetic frames: :func:`labkit.vision.render` of a target at the pose a callable gives.

    Parameters
    ----------
    camera : labkit.vision.Camera
        The camera that sees.
    target : labkit.vision.DotTarget
        What it sees.
    pose_of : callable
        ``pose_of(t) -> ᶜH_o``, shape (4, 4): the target's pose at the capture time
        ``t`` (s on ``clock``). In the loop, :class:`labkit.loop_vision.LoopScene` is
        one, which the loop shows the object's position relative to the camera.
    clock : callable, optional
        The clock of the stamps, s (default ``time.monotonic``; an arm's ``now`` in a
        loop on that arm).
    noise, blur : float
        The image noise, grey levels, and the optics' blur, px (see :func:`~labkit.vision.render`).
    rng : numpy.random.Generator, optional
        The noise's source (needed when ``noise > 0``).

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``pose_of`` or ``clock`` is not
        callable, a number is not one, or noise is asked for without ``rng``.
    ValueError
        If ``noise`` or ``blur`` is out of :func:`~labkit.vision.render`'s range.
    """

    kind = "renderer"

    def __init__(self, camera, target, pose_of, *, clock=None, noise: float = 0.0, blur: float = 0.0, rng=None):
        from labkit.vision.camera import Camera
        from labkit.vision.render import MAX_BLUR, MAX_NOISE
        from labkit.vision.target import DotTarget

        super().__init__()
        self.camera = _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
        self.target = _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget")
        if not callable(pose_of):
            raise TypeError(f"pose_of must be callable (t -> a 4x4 pose), got {_checks._got(pose_of)}")
        self.pose_of = pose_of
        self.clock = time.monotonic if clock is None else _clock(clock)
        self.noise = _checks.number("noise", noise, minimum=0.0, maximum=MAX_NOISE, unit="grey levels")
        self.blur = _checks.number("blur", blur, minimum=0.0, maximum=MAX_BLUR, unit="px")
        self.rng = _checks.instance("rng", rng, np.random.Generator, "a numpy.random.Generator", allow_none=True)
        if self.noise > 0 and rng is None:
            raise TypeError("noise > 0 needs rng, a numpy.random.Generator")

    def _read(self) -> TimedFrame:
        from labkit.vision.render import render

        t = float(self.clock())  # the capture instant: the pose is the one at t
        frame = render(self.camera, self.target, self.pose_of(t), rng=self.rng, noise=self.noise, blur=self.blur)
        index, self._index = self._index, self._index + 1
        return TimedFrame(frame.image, t, index, "renderer")

    def describe(self) -> dict:
        """The camera, the target, the image's noise and blur, and the scene (synthetic images).

        Returns
        -------
        dict
        """
        c = self.camera
        scene = getattr(self.pose_of, "describe", None)
        return {"kind": "renderer", "synthetic": True,
                "camera": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "width": c.width, "height": c.height},
                "target": {"spots": self.target.n, "diameters": self.target.diameters.tolist()[:25]},
                "noise": self.noise, "blur": self.blur, "scene": scene() if callable(scene) else repr(self.pose_of)}

    def __repr__(self) -> str:
        return f"RenderedFrames({self.camera.width}x{self.camera.height}, {self.target.n} spots)"


def parse_source(spec) -> tuple:
    """What a SOURCE of ``python -m labkit run --camera SOURCE`` names.

    Parameters
    ----------
    spec : str
        ``"render"`` (the renderer), ``"camera:N"`` or a bare integer (device index
        N), ``"camera:URL"`` or a URL with ``://`` (a stream), or the path of a folder
        of images.

    Returns
    -------
    tuple
        ``("renderer", None)``, ``("camera", int or str)`` or ``("folder", pathlib.Path)``.

    Raises
    ------
    TypeError
        If ``spec`` is not a string.
    ValueError
        If it is empty, ``camera:`` names nothing, or it is none of these (a path that
        is not a folder).
    """
    spec = _checks.text("spec", spec).strip()
    if not spec:
        raise ValueError("spec must name a source (render, a folder, camera:N or a URL), got an empty string")
    if spec in ("render", "renderer"):
        return "renderer", None
    device = spec[len("camera:"):] if spec.startswith("camera:") else spec
    if device.isdigit():
        return "camera", int(device)
    if spec.startswith("camera:") or "://" in spec:
        if not device:
            raise ValueError("spec camera: names no device: give camera:0, camera:URL or camera:FILE")
        return "camera", device
    if Path(spec).is_dir():
        return "folder", Path(spec)
    raise ValueError(f"spec must be render, a folder of images, camera:N, an index or a URL; {spec!r} is none "
                     "of them (no such folder)")
