"""The PUMA 560's 3-D figure: what is drawn is where the kinematics and the frames put it,
read back from the figure's lines."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from labkit import geometry, vision  # noqa: E402
from labkit.arm_plot import FAINT, draw_arm, draw_run  # noqa: E402
from labkit.kinematics import Puma560  # noqa: E402

ARM = Puma560()
# The hand-eye transform of notebook 09: ᴳH_C, the camera a few centimetres off the flange.
GRIPPER_H_CAM = geometry.inverse(geometry.from_pose_vector([0.02, -0.07, 0.03, 0.1, -0.2, 1.5]))
WORLD_H_TARGET = ARM.forward(ARM.ready) @ GRIPPER_H_CAM @ vision.target_pose(0.25, 0.2)
GRID = vision.DotGrid()
Q_NEAR = ARM.ready + np.array([0.05, -0.04, 0.03, 0.1, -0.05, 0.2])


@pytest.fixture
def ax():
    fig = plt.figure()
    axes = fig.add_subplot(projection="3d")
    yield axes
    plt.close(fig)


def _lines(axes, gid):
    return [line for line in axes.lines if line.get_gid() == gid]


def _vertices(line):
    return np.asarray(line.get_data_3d(), dtype=float).T


def test_the_links_run_through_the_link_frames_origins(ax):
    draw_arm(Q_NEAR, ax=ax)
    (links,) = _lines(ax, "links")
    np.testing.assert_allclose(_vertices(links), ARM.link_frames(Q_NEAR)[:, :3, 3], atol=1e-12)
    # The polyline ends at the gripper, where G's triad starts.
    np.testing.assert_allclose(_vertices(_lines(ax, "frame G x")[0])[0], ARM.forward(Q_NEAR)[:3, 3], atol=1e-12)
    np.testing.assert_allclose(_vertices(_lines(ax, "base")[0]), [[0.0, 0.0, 0.0]])


def test_the_camera_frame_is_at_the_gripper_pose_times_the_hand_eye_transform(ax):
    draw_arm(ARM.ready, ax=ax, camera=GRIPPER_H_CAM, frame_size=0.05)
    world_H_cam = ARM.forward(ARM.ready) @ GRIPPER_H_CAM
    for k, (axis, colour) in enumerate(zip("xyz", ("tab:red", "tab:green", "tab:blue"))):
        (line,) = _lines(ax, f"frame C {axis}")
        origin, tip = _vertices(line)
        np.testing.assert_allclose(origin, world_H_cam[:3, 3], atol=1e-12)
        np.testing.assert_allclose(tip, world_H_cam[:3, 3] + 0.05 * world_H_cam[:3, k], atol=1e-12)
        assert mcolors.same_color(line.get_color(), colour)
    # The frustum's apex is the camera's origin, and it opens along z_C.
    frustum = _vertices(_lines(ax, "camera")[0])
    np.testing.assert_allclose(frustum[5], world_H_cam[:3, 3], atol=1e-12)
    depth = (frustum - world_H_cam[:3, 3]) @ world_H_cam[:3, 2]
    assert depth.min() == pytest.approx(0.0, abs=1e-12) and depth.max() > 0


def test_the_target_dots_are_at_the_target_pose_applied_to_its_points(ax):
    draw_arm(ARM.ready, ax=ax, target=(WORLD_H_TARGET, GRID))
    (dots,) = _lines(ax, "target")
    np.testing.assert_allclose(_vertices(dots), geometry.apply(WORLD_H_TARGET, GRID.centres()), atol=1e-12)
    np.testing.assert_allclose(_vertices(_lines(ax, "frame o x")[0])[0], WORLD_H_TARGET[:3, 3], atol=1e-12)
    assert not _lines(ax, "camera")  # no camera asked for, none drawn


def test_the_axes_are_in_metres_at_one_scale_and_hold_everything(ax):
    draw_arm(ARM.ready, ax=ax, camera=GRIPPER_H_CAM, target=(WORLD_H_TARGET, GRID))
    for label in (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()):
        assert "(m)" in label
    spans = np.array([np.diff(ax.get_xlim3d())[0], np.diff(ax.get_ylim3d())[0], np.diff(ax.get_zlim3d())[0]])
    np.testing.assert_allclose(ax.get_box_aspect() / ax.get_box_aspect().max(), spans / spans.max(), rtol=1e-9)
    everything = np.vstack([_vertices(line) for line in ax.lines])
    for k, limits in enumerate((ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d())):
        assert limits[0] < everything[:, k].min() and everything[:, k].max() < limits[1]


def test_a_new_figure_has_3d_axes_and_a_legend_only_with_a_label():
    axes = draw_arm(ARM.ready)
    try:
        assert axes.name == "3d"
        assert axes.get_legend() is None
        draw_arm(Q_NEAR, ax=axes, label="moved", color="C1", alpha=0.5)
        assert [t.get_text() for t in axes.get_legend().get_texts()] == ["moved"]
        moved = _lines(axes, "links")[1]
        assert mcolors.same_color(moved.get_color(), "C1") and moved.get_alpha() == 0.5
    finally:
        plt.close(axes.figure)


def test_a_run_draws_the_start_faint_and_the_end_solid(ax):
    out = draw_run(Q_NEAR, ARM.ready, ax=ax, camera=GRIPPER_H_CAM, target=(WORLD_H_TARGET, GRID), title="a run")
    assert out is ax and ax.get_title() == "a run"
    start, end = _lines(ax, "links")
    np.testing.assert_allclose(_vertices(start), ARM.link_frames(Q_NEAR)[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(_vertices(end), ARM.link_frames(ARM.ready)[:, :3, 3], atol=1e-12)
    assert start.get_alpha() == FAINT and end.get_alpha() == 1.0
    assert [c.get_alpha() for c in _lines(ax, "frame C z")] == [FAINT, 1.0]
    assert len(_lines(ax, "target")) == 1
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["start", "end"]


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(q="q"), TypeError, r"q must hold numbers \(a number in rad\)"),
    (dict(q=[0.0] * 5), ValueError, r"q must hold 6 values \(rad\)"),
    (dict(camera="H"), TypeError, r"camera must hold numbers"),
    (dict(camera=np.eye(3)), ValueError, r"camera must be a 4x4"),
    (dict(camera=geometry.transform(None, (2.0, 0, 0))), ValueError, r"camera \(ᴳH_C\) must put the camera within 1 m"),
    (dict(target=np.eye(4)), TypeError, r"target must be a pair"),
    (dict(target=(np.eye(4),)), ValueError, r"target must be a pair .* got 1 items"),
    (dict(target=(np.eye(4), "grid")), TypeError, r"target\[1\] must be a labkit.vision.DotTarget"),
    (dict(target=(2 * np.eye(4), GRID)), ValueError, r"target\[0\] \(ᵂH_o\) must have the last row"),
    (dict(target=(geometry.transform(None, (0, 0, 20.0)), GRID)), ValueError, r"within 10 m of the base"),
    (dict(label=3), TypeError, r"label must be a string"),
    (dict(color=3), TypeError, r"color must be a matplotlib colour"),
    (dict(color="no such colour"), ValueError, r"color must be a matplotlib colour"),
    (dict(alpha="1"), TypeError, r"alpha must be a number"),
    (dict(alpha=1.5), ValueError, r"alpha must be <= 1"),
    (dict(frame_size=0.0), ValueError, r"frame_size must be > 0 m"),
    (dict(frame_size=5.0), ValueError, r"frame_size must be <= 1 m"),
])
def test_bad_arguments_are_refused_by_name(ax, kwargs, error, match):
    kwargs = {"q": ARM.ready, "ax": ax, **kwargs}
    with pytest.raises(error, match=match):
        draw_arm(kwargs.pop("q"), **kwargs)
    assert not ax.lines  # refused before anything is drawn


def test_a_refusal_leaves_no_new_figure_open():
    before = plt.get_fignums()
    with pytest.raises(ValueError, match="frame_size"):
        draw_arm(ARM.ready, frame_size=-1.0)
    with pytest.raises(TypeError, match="title"):
        draw_run(ARM.ready, ARM.ready, title=1)
    assert plt.get_fignums() == before


def test_two_dimensional_axes_are_refused():
    fig, flat = plt.subplots()
    try:
        with pytest.raises(TypeError, match=r"ax must be 3-D matplotlib axes \(projection='3d'\)"):
            draw_arm(ARM.ready, ax=flat)
    finally:
        plt.close(fig)


@pytest.mark.parametrize("args, kwargs, error, match", [
    ((ARM.ready, [0.0] * 7), {}, ValueError, r"q_end must hold 6 values \(rad\)"),
    (("q", ARM.ready), {}, TypeError, r"q_start must hold numbers"),
    ((ARM.ready, ARM.ready), dict(title=5), TypeError, r"title must be a string"),
    ((ARM.ready, ARM.ready), dict(labels="start"), TypeError, r"labels must be a pair of strings"),
    ((ARM.ready, ARM.ready), dict(labels=("a", "b", "c")), ValueError, r"labels must be a pair .* got 3 items"),
    ((ARM.ready, ARM.ready), dict(labels=("a", 2)), TypeError, r"labels\[1\] must be a string"),
    ((ARM.ready, ARM.ready), dict(camera=np.zeros((4, 4))), ValueError, r"camera must have the last row"),
])
def test_a_run_with_a_bad_argument_draws_nothing(ax, args, kwargs, error, match):
    with pytest.raises(error, match=match):
        draw_run(*args, ax=ax, **kwargs)
    assert not ax.lines
