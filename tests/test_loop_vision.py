"""The 1-DOF loop closed on frames: rendered, from a folder, and what a frame that shows nothing does."""

import cv2
import numpy as np
import pytest

from labkit.alter.arm import ModelArm, open_arm
from labkit.alter.limits import STALE, STOPPING, Limits
from labkit.experiment import visual_loop
from labkit.loop_vision import LOOP_DEPTH, LoopScene, SpotMeasure, loop_frames
from labkit.recording import load
from labkit.sim import DEFAULT_LENS_GAIN
from labkit.vision import Camera, DotGrid, render, target_pose
from labkit.vision.frames import FolderFrames, RenderedFrames
from datasets_for_tests import dataset

T1 = 0.028
WIDE = Limits(max_speed=10.0, max_accel=1e3, lower=[-1] * 6, upper=[1] * 6)

CUBE, CUBE_MISSING = dataset("visp-images", "cube")


def test_the_renderer_s_lens_gain_is_the_simulator_s():
    assert Camera.pal().lens_gain(LOOP_DEPTH) == pytest.approx(DEFAULT_LENS_GAIN)


@pytest.mark.parametrize("kind, axis", [("emulator", "x"), ("model", "y")])
def test_the_loop_on_rendered_frames_is_the_loop_on_emulated_vision(kind, axis):
    def arm():
        return open_arm(limits=WIDE) if kind == "emulator" else ModelArm(limits=WIDE)

    emulated = visual_loop(arm(), 0.01, 0.04, n=5, cycles=300, axis=axis)
    on_frames = arm()
    with loop_frames("render", on_frames, axis=axis) as frames:
        run = visual_loop(on_frames, 0.01, 0.04, n=5, cycles=300, axis=axis, frames=frames)
    assert run.vision_source == "renderer" and run.frames_missed == 0
    # a centroid within a few hundredths of a pixel, at 2000 px/m: the positions within a few µm
    assert np.max(np.abs(run.x_c - emulated.x_c)) < 10e-6
    assert np.max(np.abs(run.vision - emulated.vision)) < 20e-6
    # after the first T2 (nothing seen yet) the measured ages are the emulated ones: on the virtual clock
    # a frame's measurement is used one T2 after its capture, for one T2
    assert np.allclose(run.vision_age[5:], emulated.vision_age[5:])
    assert np.allclose(run.vision_age[:5], np.arange(5) * T1)


def test_a_run_on_frames_records_its_source_and_the_measured_ages(tmp_path):
    arm = open_arm()
    with loop_frames("render", arm) as frames:
        run = visual_loop(arm, 0.01, 0.04, cycles=100, frames=frames, out=tmp_path / "run.txt")
    rec = load(tmp_path / "run.txt")
    assert rec.source == "emulator" and rec.meta["vision"]["kind"] == "renderer"
    assert rec.meta["vision"]["synthetic"] is True and rec.meta["vision"]["scene"]["depth"] == LOOP_DEPTH
    assert np.array_equal(rec["vision_age"][:100], run.vision_age)
    emulated = load_header_of_an_emulated_run(tmp_path)
    assert emulated["vision"]["kind"] == "emulated"


def load_header_of_an_emulated_run(tmp_path):
    visual_loop(open_arm(), 0.01, 0.04, cycles=10, out=tmp_path / "emulated.txt")
    return load(tmp_path / "emulated.txt").meta


def _rendered_folder(folder, offsets_m):
    """PNGs of the single spot at 0.48 m, displaced along x by each offset."""
    folder.mkdir()
    camera, target = Camera.pal(), DotGrid.single_spot()
    for k, x in enumerate(offsets_m):
        image = render(camera, target, target_pose(LOOP_DEPTH, offset=(x, 0))).image
        cv2.imwrite(str(folder / f"frame{k:03d}.png"), image)
    return folder


def test_on_a_folder_the_measurement_is_what_the_images_show(tmp_path):
    offsets = np.linspace(0.01, 0.0, 12)  # the spot comes to the centre whatever the arm does
    folder = _rendered_folder(tmp_path / "f", offsets)
    arm = open_arm()
    frames = FolderFrames(folder, rate=1 / (5 * T1), clock=arm.now)  # one image a T2
    run = visual_loop(arm, 0.0, 0.04, n=5, cycles=60, frames=frames)
    assert run.vision_source == "folder" and run.frames_missed == 0
    measured = run.vision[5::5]  # each T2's measurement, from the frame of the T2 before
    assert np.max(np.abs(measured - offsets[:len(measured)])) < 20e-6


@pytest.mark.skipif(bool(CUBE_MISSING), reason=f"the real images are not here: {CUBE_MISSING}")
def test_the_real_cube_sequence_closes_the_loop_and_is_recorded(tmp_path):
    arm = open_arm()
    frames = FolderFrames(CUBE, clock=arm.now)
    run = visual_loop(arm, 0.0, 0.04, cycles=100, frames=frames, measure=SpotMeasure("auto"),
                      out=tmp_path / "cube.txt")
    rec = load(tmp_path / "cube.txt")
    assert rec.meta["vision"]["kind"] == "folder" and rec.meta["vision"]["frames"] == 80
    assert np.isfinite(run.vision).all() and run.frames_missed < 20


def test_frames_that_end_are_held_and_the_watchdog_stops_the_arm(tmp_path):
    arm = open_arm()
    frames = FolderFrames(_rendered_folder(tmp_path / "f", [0.002] * 3), rate=1 / (5 * T1), clock=arm.now)
    run = visual_loop(arm, 0.0, 0.04, n=5, cycles=120, frames=frames)
    assert run.frames_missed > 0
    held = run.vision[20:40]
    assert np.all(held == held[0])  # the last measurement, held
    stale = np.flatnonzero(run.flags & STALE)
    assert stale.size and run.vision_age[stale[0]] > arm.limits.stale_after
    assert run.stopped_at is not None and run.flags[run.stopped_at] & STOPPING
    assert "vision" in run.stop_reason


def test_a_frame_without_a_spot_gives_no_new_measurement():
    arm = ModelArm()
    blank = RenderedFrames(Camera.pal(), DotGrid.single_spot(), lambda t: target_pose(LOOP_DEPTH, offset=(5.0, 0)),
                           clock=arm.now)  # the spot far outside the image
    run = visual_loop(arm, 0.0, 0.04, cycles=30, frames=blank)
    assert run.frames_missed == 6 and np.all(run.vision == 0.0) and np.all(run.sent == 0.0)


def test_nothing_moves_when_the_frames_cannot_be_used(tmp_path):
    arm = ModelArm()
    with loop_frames("render", arm) as frames:
        with pytest.raises(ValueError, match="axis must be x or y on frames"):
            visual_loop(arm, 0.01, 0.04, axis="z", frames=frames)
        with pytest.raises(ValueError, match="noise_px is the emulated vision's"):
            visual_loop(arm, 0.01, 0.04, frames=frames, noise_px=0.5, rng=np.random.default_rng(0))
        with pytest.raises(TypeError, match="measure must be a labkit.loop_vision.SpotMeasure"):
            visual_loop(arm, 0.01, 0.04, frames=frames, measure="spot")
    with pytest.raises(ValueError, match="measure measures frames"):
        visual_loop(arm, 0.01, 0.04, measure=SpotMeasure())
    with pytest.raises(TypeError, match="frames must be a frame source"):
        visual_loop(arm, 0.01, 0.04, frames="render")
    unclocked = FolderFrames(_rendered_folder(tmp_path / "f", [0.0]))
    with pytest.raises(ValueError, match="frames has no clock"):
        visual_loop(arm, 0.01, 0.04, frames=unclocked)
    assert arm.counters["sent"] == 0


def test_the_spot_measure_follows_a_spot_and_finds_a_grid_s_centroid():
    camera = Camera.pal()
    grid = DotGrid()
    pose = target_pose(0.5, 0.2, offset=(0.01, -0.02))
    frame = render(camera, grid, pose)
    centroid = SpotMeasure(grid=(5, 5))(frame.image)
    assert np.allclose(centroid, frame.centres.mean(axis=0), atol=0.05)
    assert SpotMeasure(grid=(5, 5)).offset(frame.image, "y") == pytest.approx(centroid[1] - 287.5)
    bright = render(camera, DotGrid.single_spot(), target_pose(0.5, offset=(0.01, 0)), polarity="bright")
    auto = SpotMeasure("auto")
    assert auto(bright.image) == pytest.approx(bright.centres[0], abs=0.05)
    blank = np.full((100, 100), 200, np.uint8)
    assert SpotMeasure()(blank) is None
    with pytest.raises(ValueError, match="polarity must be one of"):
        SpotMeasure("grey")


def test_the_loop_scene_puts_the_target_at_the_relative_position():
    scene = LoopScene(0.5, "y")
    scene.relative = 0.003
    assert np.allclose(scene(0.0)[:3, 3], [0.0, 0.003, 0.5])
    with pytest.raises(ValueError, match="axis must be x or y"):
        LoopScene(axis="rz")
