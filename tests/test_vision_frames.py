"""Frame sources: a camera through cv2.VideoCapture, a folder of images, the renderer.

No camera is attached here: the camera's source is driven by a video file written with
``cv2.VideoWriter`` (a stream VideoCapture opens as it opens a URL) and by a device
that does not exist. The folder's headline test reads ViSP's real ``cube`` sequence
(a shared data set outside the project, GPL-2.0-or-later; skipped when it is absent).
"""

import os
import time

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labkit.vision import Camera, DotGrid, render, target_pose
from labkit.vision.frames import (
    CameraFrames,
    FolderFrames,
    FrameError,
    FramesEnded,
    RenderedFrames,
    TimedFrame,
    parse_source,
)
from datasets_for_tests import dataset, needs

CUBE, CUBE_MISSING = dataset("visp-images", "cube")
needs_cube = needs("visp-images", "cube")

FPS = 25.0


def video(path, frames=12, colour=True, size=(160, 120)):
    """A video file of ``frames`` frames whose grey level is 20·i mod 250, and the levels."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, size, isColor=colour)
    assert writer.isOpened()
    levels = [(20 * i) % 250 for i in range(frames)]
    for level in levels:
        image = np.full((size[1], size[0]), level, np.uint8)
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if colour else image)
    writer.release()
    return path, levels


@pytest.mark.parametrize("colour", [True, False])
def test_a_stream_gives_grey_frames_stamped_at_their_capture(tmp_path, colour):
    path, levels = video(tmp_path / "clip.avi", colour=colour)
    before = time.monotonic()
    with CameraFrames(str(path)) as camera:
        assert not camera.live and camera.clock is time.monotonic  # a file: every frame, in order
        frames = list(camera)
    after = time.monotonic()
    assert camera.closed and len(frames) == len(levels)
    for i, (frame, level) in enumerate(zip(frames, levels)):
        assert isinstance(frame, TimedFrame) and frame.source == "camera" and frame.index == i
        assert frame.image.dtype == np.uint8 and frame.image.shape == (120, 160)
        assert abs(int(np.median(frame.image)) - level) <= 3  # MJPEG's rounding
        assert frame.device_time == pytest.approx(i / FPS)  # CAP_PROP_POS_MSEC, the file's own clock
    stamps = np.array([f.t for f in frames])
    assert before <= stamps[0] and stamps[-1] <= after and np.all(np.diff(stamps) > 0)


def test_a_stream_read_live_hands_out_the_newest_frame_then_says_it_stopped(tmp_path):
    path, levels = video(tmp_path / "clip.avi", frames=30)
    with CameraFrames(str(path), live=True, timeout=5.0) as camera:
        seen = []
        with pytest.raises(FrameError, match="stopped delivering frames"):
            while True:
                seen.append(camera.read())
    indices = [f.index for f in seen]
    assert indices and indices == sorted(set(indices)) and indices[-1] <= len(levels) - 1
    with pytest.raises(FrameError, match="closed"):
        camera.read()


def test_a_camera_that_is_not_there_is_a_clear_error(tmp_path):
    with pytest.raises(FrameError, match="cannot open the camera 97"):
        CameraFrames(97)
    with pytest.raises(OSError, match="cannot open the stream"):  # a FrameError is an OSError
        CameraFrames(str(tmp_path / "none.avi"))
    with pytest.raises(TypeError, match="device must be an integer"):
        CameraFrames(1.5)
    with pytest.raises(ValueError, match="device must be >= 0"):
        CameraFrames(-1)


@needs_cube
def test_the_real_cube_sequence_in_name_order_stamped_from_its_rate():
    with FolderFrames(CUBE, rate=FPS) as folder:
        assert len(folder) == 80
        frames = list(folder)
        with pytest.raises(FramesEnded, match="80 frames"):
            folder.read()
    assert [f.name for f in frames] == [f"image.{k:04d}.png" for k in range(80)]
    assert all(f.image.shape == (288, 384) and f.image.dtype == np.uint8 and f.source == "folder" for f in frames)
    assert np.allclose([f.t for f in frames], np.arange(80) / FPS)
    first = cv2.imread(str(CUBE / "image.0000.png"), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(frames[0].image, first)


def _pngs(folder, count, size=(64, 48)):
    folder.mkdir(exist_ok=True)
    for k in range(count):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), np.full(size[::-1], 10 * k, np.uint8))
    return folder


def test_a_folder_on_a_clock_plays_as_a_camera_would_deliver_it(tmp_path):
    now = [10.0]
    folder = FolderFrames(_pngs(tmp_path / "f", 6), rate=10.0, clock=lambda: now[0])
    got = []
    for dt in (0.0, 0.05, 0.1, 0.25, 0.5):
        now[0] = 10.0 + dt
        got.append(folder.read())
    assert [f.index for f in got] == [0, 0, 1, 2, 5]  # the newest due; a read too soon sees the same again
    assert [f.t for f in got] == pytest.approx([10.0, 10.0, 10.1, 10.2, 10.5])
    now[0] = 10.6
    with pytest.raises(FramesEnded, match="played"):
        folder.read()


def test_a_folder_is_refused_when_it_has_no_frames_or_leads_outside(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FrameError, match="no file matching"):
        FolderFrames(tmp_path / "empty")
    with pytest.raises(FrameError, match="not a folder"):
        FolderFrames(tmp_path / "nowhere")
    outside = _pngs(tmp_path / "outside", 1) / "f000.png"
    inside = _pngs(tmp_path / "inside", 2)
    os.symlink(outside, inside / "f009.png")
    with pytest.raises(FrameError, match="leads outside the folder"):
        FolderFrames(inside)
    for pattern in ("../*.png", "a/*.png", ""):
        with pytest.raises(ValueError, match="pattern must be"):
            FolderFrames(tmp_path / "outside", pattern)
    with pytest.raises(ValueError, match="rate must be > 0 frames/s"):
        FolderFrames(tmp_path / "outside", rate=0.0)
    with pytest.raises(TypeError, match="clock must be callable"):
        FolderFrames(tmp_path / "outside", clock=3.0)


def test_a_file_that_is_not_an_image_is_named_when_read(tmp_path):
    folder = _pngs(tmp_path / "f", 2)
    (folder / "f001.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    frames = FolderFrames(folder)
    assert frames.read().index == 0
    with pytest.raises(FrameError, match="f001.png in .* is not an image"):
        frames.read()


_PNG = cv2.imencode(".png", np.arange(64, dtype=np.uint8).reshape(8, 8))[1].tobytes()
_JUNK = st.one_of(st.binary(max_size=300), st.just(b""), st.just(_PNG),
                  st.binary(max_size=60).map(lambda b: _PNG[:40] + b),  # a header, then garbage
                  st.integers(1, len(_PNG) - 1).map(lambda k: _PNG[:k]))  # cut short


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(st.lists(_JUNK, min_size=1, max_size=4))
def test_garbage_files_give_frames_or_the_documented_error(tmp_path_factory, contents):
    folder = tmp_path_factory.mktemp("junk")
    for k, data in enumerate(contents):
        (folder / f"x{k}.png").write_bytes(data)
    frames = FolderFrames(folder)
    for _ in contents:
        try:
            frame = frames.read()
        except FrameError as exc:
            assert "x" in str(exc)  # it names the file
        else:
            assert frame.image.dtype == np.uint8 and frame.image.ndim == 2
    with pytest.raises(FramesEnded):
        frames.read()


def test_rendered_frames_are_the_renderer_at_the_pose_of_their_stamp():
    camera, target = Camera.pal().crop(300, 200, 160, 160), DotGrid.single_spot()
    ticks = iter(np.arange(10) * 0.028)
    asked = []

    def pose_of(t):
        asked.append(t)
        return target_pose(0.5, offset=(0.02 * t, 0.0))

    source = RenderedFrames(camera, target, pose_of, clock=lambda: next(ticks))
    frames = [source.read() for _ in range(3)]
    assert [f.t for f in frames] == pytest.approx([0.0, 0.028, 0.056]) and asked == [f.t for f in frames]
    assert [f.index for f in frames] == [0, 1, 2] and {f.source for f in frames} == {"renderer"}
    assert np.array_equal(frames[2].image, render(camera, target, pose_of(0.056)).image)
    assert source.describe()["synthetic"] is True
    with pytest.raises(TypeError, match="noise > 0 needs rng"):
        RenderedFrames(camera, target, pose_of, noise=2.0)
    with pytest.raises(TypeError, match="pose_of must be callable"):
        RenderedFrames(camera, target, "pose")


def test_a_source_spec_names_one_kind(tmp_path):
    assert parse_source("render") == ("renderer", None)
    assert parse_source("camera:0") == ("camera", 0) and parse_source("2") == ("camera", 2)
    assert parse_source("rtsp://127.0.0.1/cam") == ("camera", "rtsp://127.0.0.1/cam")
    assert parse_source("camera:/tmp/clip.avi") == ("camera", "/tmp/clip.avi")
    assert parse_source(str(tmp_path)) == ("folder", tmp_path)
    with pytest.raises(ValueError, match="none of them"):
        parse_source(str(tmp_path / "nowhere"))
    with pytest.raises(ValueError, match="names no device"):
        parse_source("camera:")
    with pytest.raises(TypeError, match="spec must be a string"):
        parse_source(0)
