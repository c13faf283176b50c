"""The PUMA 560 in 3-D: its links, the gripper and camera frames, and the target.

Frames in the package's convention (:mod:`labkit.geometry`: ᴬH_B maps B coordinates
into A): W is the robot's base frame, whose ``x, y, z`` are the axes' coordinates, m;
G the gripper, ᵂH_G = :meth:`labkit.kinematics.Puma560.forward`; C the camera,
ᵂH_C = ᵂH_G · ᴳH_C; o the target, ᵂH_o. A frame is drawn as a triad of its unit axes
scaled to ``frame_size``: ``x`` red, ``y`` green, ``z`` blue, its name just behind its
origin (along ``−z``).

The arm is drawn as its kinematic skeleton, not its shape: straight lines between the
origins of its successive Denavit–Hartenberg link frames
(:meth:`~labkit.kinematics.Puma560.link_frames`), from the base on the floor up the
0.67 m column. The shoulder's 15 cm sideways offset shows as a short segment at the
elbow, and the last three origins coincide at the wrist centre, where G is.

Each artist drawn carries a ``gid`` naming what it is, for code that reads a figure
back: ``"links"`` (one line through the seven origins, W's first), ``"base"``,
``"frame W x"`` … ``"frame G z"``, ``"frame C x"`` …, ``"camera"`` (the frustum),
``"frame o x"`` … and ``"target"`` (the dots' centres, one marker each). A triad's
line runs from the frame's origin to the tip of its axis.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colors as mcolors
from matplotlib.ticker import MaxNLocator, MultipleLocator

from labkit import _checks, geometry
from labkit.kinematics import Puma560

__all__ = ["draw_arm", "draw_run", "MAX_CAMERA_OFFSET", "MAX_TARGET_DISTANCE", "MAX_FRAME_SIZE", "FAINT"]

#: Farthest the camera's origin may be from the gripper's (the translation of ᴳH_C), m:
#: a camera on the flange sits within centimetres; a metre is a camera not on the hand.
MAX_CAMERA_OFFSET = 1.0
#: Farthest the target's origin may be from the robot's base, m: the PUMA 560 reaches
#: under a metre, and the figure is scaled to hold the whole scene.
MAX_TARGET_DISTANCE = 10.0
#: Largest triad, m: longer than the arm's reach, a frame would hide the arm.
MAX_FRAME_SIZE = 1.0
#: Opacity of the start pose in :func:`draw_run`: seen, and behind the end pose.
FAINT = 0.3

_AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")
#: The links' default colour: dark grey, distinct from the triads' red, green and blue.
_LINK_COLOUR = "0.25"
# The camera's frustum, in units of frame_size: its depth along z_C and the half-sides
# of its far rectangle (4:3, as the PAL image).
_FRUSTUM_DEPTH, _FRUSTUM_HALF_X, _FRUSTUM_HALF_Y = 0.8, 0.4, 0.3
# The frustum's far corners, then a path through its eight edges (the apex, index 4,
# met three times: four of its vertices have an odd number of edges).
_CORNERS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
_FRUSTUM_PATH = [0, 1, 2, 3, 0, 4, 1, 2, 4, 3]


def _axes3d(ax):
    """``ax`` checked to be 3-D axes (None passes: new ones are made once all is checked)."""
    from mpl_toolkits.mplot3d import Axes3D  # (matplotlib's own 3-D toolkit)

    return _checks.instance("ax", ax, Axes3D, "3-D matplotlib axes (projection='3d')", allow_none=True)


def _new_axes():
    fig = plt.figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(projection="3d")
    # From behind the base and to its right: the arm in profile, the camera and the
    # target in front of it, not hidden behind the column.
    ax.view_init(elev=20.0, azim=-120.0)
    return ax


def _camera(camera) -> np.ndarray | None:
    """ᴳH_C checked: a rigid transform with its origin near the gripper."""
    if camera is None:
        return None
    H = geometry.as_transform("camera", camera)
    offset = float(np.linalg.norm(H[:3, 3]))
    if offset > MAX_CAMERA_OFFSET:
        raise ValueError(f"camera (ᴳH_C) must put the camera within {MAX_CAMERA_OFFSET:g} m of the gripper, "
                         f"got {offset:.6g} m")
    return H


def _target(target):
    """``target`` checked: ``(ᵂH_o, DotTarget)``; returns ᵂH_o and the dots' centres in W, m."""
    if target is None:
        return None
    from labkit.vision.target import DotTarget  # (the vision package loads OpenCV: only when asked)

    if not isinstance(target, (tuple, list)):
        raise TypeError(f"target must be a pair (ᵂH_o, labkit.vision.DotTarget), got {_checks._got(target)}")
    if len(target) != 2:
        raise ValueError(f"target must be a pair (ᵂH_o, labkit.vision.DotTarget), got {len(target)} items")
    H = geometry.as_transform("target[0] (ᵂH_o)", target[0])
    _checks.instance("target[1]", target[1], DotTarget, "a labkit.vision.DotTarget")
    distance = float(np.linalg.norm(H[:3, 3]))
    if distance > MAX_TARGET_DISTANCE:
        raise ValueError(f"target[0] (ᵂH_o) must put the target within {MAX_TARGET_DISTANCE:g} m of the base, "
                         f"got {distance:.6g} m")
    return H, geometry.apply(H, target[1].centres())


def _colour(color):
    """``color`` checked to be a matplotlib colour (the links' default for None)."""
    if color is None:
        return _LINK_COLOUR
    if not isinstance(color, (str, tuple, list, np.ndarray)):
        raise TypeError(f"color must be a matplotlib colour (a name such as 'C0' or '0.3', or an RGB(A) tuple), "
                        f"got {_checks._got(color)}")
    if not mcolors.is_color_like(color):
        raise ValueError(f"color must be a matplotlib colour (a name such as 'C0' or '0.3', or an RGB(A) tuple "
                         f"of numbers in 0…1), got {_checks._got(color)}")
    return color


def _style(alpha, frame_size) -> tuple[float, float]:
    return (_checks.number("alpha", alpha, minimum=0.0, maximum=1.0),
            _checks.number("frame_size", frame_size, minimum=0.0, maximum=MAX_FRAME_SIZE, strict=True, unit="m"))


def _triad(ax, H: np.ndarray, name: str, size: float, alpha: float) -> None:
    """Frame ``name`` at ᵂH: its three axes from its origin, and its name."""
    origin = H[:3, 3]
    for k, (axis, colour) in enumerate(zip("xyz", _AXIS_COLOURS)):
        tip = origin + size * H[:3, k]
        (line,) = ax.plot(*np.c_[origin, tip], color=colour, lw=1.6, alpha=alpha)
        line.set_gid(f"frame {name} {axis}")
    # The name behind the origin, along -z: two frames close together (G and C) keep
    # their names as far apart as their origins.
    at = origin - 0.45 * size * H[:3, 2]
    ax.text(*at, name, fontsize=9, ha="center", va="center", alpha=alpha)


def _frustum(ax, H: np.ndarray, size: float, alpha: float) -> None:
    """The camera C at ᵂH as a pyramid: apex at its origin, opening along z_C."""
    far = np.c_[_CORNERS * [_FRUSTUM_HALF_X, _FRUSTUM_HALF_Y], np.full(4, _FRUSTUM_DEPTH)] * size
    points = geometry.apply(H, np.vstack([far, np.zeros(3)]))[_FRUSTUM_PATH]
    (line,) = ax.plot(*points.T, color="0.35", lw=1.0, alpha=alpha)
    line.set_gid("camera")


def _fit(ax) -> None:
    """Equal scale on x, y and z: the limits around everything drawn, the box's sides
    as long as their spans, m."""
    data = [np.asarray(line.get_data_3d(), dtype=float) for line in ax.lines if hasattr(line, "get_data_3d")]
    points = np.concatenate(data, axis=1)
    lo, hi = points.min(axis=1), points.max(axis=1)
    # 5 % margins, and no side under half the longest: a flat scene stays a box.
    half = np.maximum(0.55 * (hi - lo), 0.55 / 2 * max(float((hi - lo).max()), 0.1))
    centre = (lo + hi) / 2
    # One tick spacing on all three axes, as the scale is one.
    step = np.diff(MaxNLocator(5).tick_values(0.0, 2 * float(half.max())))[0]
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MultipleLocator(step))
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
    ax.set_box_aspect(tuple(half / half.max()))
    ax.set_xlabel("$x_W$ (m)")
    ax.set_ylabel("$y_W$ (m)")
    ax.zaxis.set_rotate_label(False)  # (else seen from behind, as by default here, it reads upside down)
    ax.set_zlabel("$z_W$ (m)", rotation=90)


def draw_arm(q, *, ax=None, camera=None, target=None, label=None, color=None, alpha=1.0, frame_size=0.1):
    """The PUMA 560 at joint angles ``q``, with its gripper frame, camera and target, in 3-D.

    Parameters
    ----------
    q : array_like, shape (6,)
        Joint angles, rad.
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D, optional
        3-D axes to draw in (default: a new figure's). Drawing again in the same axes
        adds to it and refits the limits to everything drawn.
    camera : array_like, shape (4, 4), optional
        ᴳH_C, the camera's pose in the gripper frame (the hand-eye transform), m,
        its origin within :data:`MAX_CAMERA_OFFSET` of G's. The camera is drawn at
        ᵂH_G · ᴳH_C as its triad and a frustum opening along its optical axis ``z_C``.
    target : tuple (array_like, labkit.vision.DotTarget), optional
        ``(ᵂH_o, dots)``: the target's pose in W, m, its origin within
        :data:`MAX_TARGET_DISTANCE` of the base, and its layout. Each dot's centre is
        drawn at ᵂH_o applied to it (:meth:`~labkit.vision.DotTarget.centres`), with
        the triad of o.
    label : str, optional
        The links' entry in the axes' legend (no legend without one).
    color : matplotlib colour, optional
        The links' colour (default dark grey); the triads keep x red, y green, z blue.
    alpha : float
        Opacity of everything drawn, 0…1.
    frame_size : float
        Length of a triad's axes, m (0 < ``frame_size`` ≤ :data:`MAX_FRAME_SIZE`);
        the frustum is scaled with it.

    Returns
    -------
    mpl_toolkits.mplot3d.axes3d.Axes3D
        The axes: one scale on ``x, y, z`` of W (m), their limits a box around all
        that is drawn in them (no side shorter than half the longest).

    Raises
    ------
    TypeError
        If ``q``, ``camera`` or ``target``'s pose does not hold real numbers, ``ax`` is
        not 3-D axes, ``target`` is not a pair or its second item not a DotTarget,
        ``label`` is not a string, ``color`` not a colour's type, or ``alpha`` or
        ``frame_size`` not a number.
    ValueError
        If ``q`` is not six finite values, ``camera`` or the target's pose is not a
        rigid transform or puts its frame too far, ``target`` has other than two
        items, ``color`` names no colour, or ``alpha`` or ``frame_size`` is out of range.

    Examples
    --------
    >>> arm = Puma560()                                            # doctest: +SKIP
    >>> ax = draw_arm(arm.ready, camera=geometry.transform(None, (0.05, 0, 0)))  # doctest: +SKIP
    """
    _axes3d(ax)
    frames = Puma560().link_frames(q)
    gripper_H_cam, dots = _camera(camera), _target(target)
    _checks.text("label", label, allow_none=True)
    color = _colour(color)
    alpha, size = _style(alpha, frame_size)
    ax = _new_axes() if ax is None else ax

    (links,) = ax.plot(*frames[:, :3, 3].T, color=color, lw=3.0, marker="o", ms=4, alpha=alpha,
                       label=label if label is not None else "_links")
    links.set_gid("links")
    (base,) = ax.plot([0.0], [0.0], [0.0], marker="s", ms=9, color=color, alpha=alpha, ls="none")
    base.set_gid("base")
    _triad(ax, frames[0], "W", size, alpha)
    _triad(ax, frames[-1], "G", size, alpha)
    if gripper_H_cam is not None:
        world_H_cam = frames[-1] @ gripper_H_cam
        _frustum(ax, world_H_cam, size, alpha)
        _triad(ax, world_H_cam, "C", size, alpha)
    if dots is not None:
        world_H_target, centres = dots
        (spots,) = ax.plot(*centres.T, "o", color="k", ms=1.5, alpha=alpha, ls="none")
        spots.set_gid("target")
        _triad(ax, world_H_target, "o", size, alpha)
    _fit(ax)
    if label is not None:
        ax.legend(loc="upper left")
    return ax


def draw_run(q_start, q_end, *, ax=None, camera=None, target=None, title=None, labels=("start", "end"),
             color=None, frame_size=0.1):
    """The arm and its camera frame at the start (faint) and the end (solid) of a run.

    Parameters
    ----------
    q_start, q_end : array_like, shape (6,)
        Joint angles at the run's start and end, rad.
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D, optional
        3-D axes to draw in (default: a new figure's).
    camera : array_like, shape (4, 4), optional
        ᴳH_C, m (as :func:`draw_arm`): the camera frame is drawn at both poses.
    target : tuple (array_like, labkit.vision.DotTarget), optional
        ``(ᵂH_o, dots)`` (as :func:`draw_arm`), drawn once, solid.
    title : str, optional
        Axes title.
    labels : tuple of two str
        The legend's entries for the start and the end pose.
    color : matplotlib colour, optional
        The links' colour at both poses (default dark grey); the start is drawn at
        opacity :data:`FAINT`.
    frame_size : float
        Length of a triad's axes, m.

    Returns
    -------
    mpl_toolkits.mplot3d.axes3d.Axes3D

    Raises
    ------
    TypeError
        As :func:`draw_arm`; also if ``title`` is not a string or ``labels`` not a
        pair of strings.
    ValueError
        As :func:`draw_arm`; also if ``labels`` does not hold two items.
    """
    # Every argument checked before anything is drawn: no half-drawn figure on an error.
    _axes3d(ax)
    geometry._vector("q_start", q_start, 6, "rad")
    geometry._vector("q_end", q_end, 6, "rad")
    _camera(camera)
    _target(target)
    _checks.text("title", title, allow_none=True)
    if not isinstance(labels, (tuple, list)):
        raise TypeError(f"labels must be a pair of strings (start, end), got {_checks._got(labels)}")
    if len(labels) != 2:
        raise ValueError(f"labels must be a pair of strings (start, end), got {len(labels)} items")
    for k, text in enumerate(labels):
        _checks.text(f"labels[{k}]", text)
    _colour(color)
    _style(1.0, frame_size)
    ax = _new_axes() if ax is None else ax

    draw_arm(q_start, ax=ax, camera=camera, label=labels[0], color=color, alpha=FAINT, frame_size=frame_size)
    draw_arm(q_end, ax=ax, camera=camera, target=target, label=labels[1], color=color, frame_size=frame_size)
    if title is not None:
        ax.set_title(title)
    return ax
