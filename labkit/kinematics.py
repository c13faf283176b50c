"""The PUMA 560's kinematics: joint angles to the gripper's pose and back (§2, §5).

The arm is Corke's model in roboticstoolbox-python (``models.DH.Puma560``: the standard
Denavit–Hartenberg parameters of the PUMA 560 and its joint limits). Frames, in the
package's convention (:mod:`labkit.geometry`): W is the robot's base frame, G the tool
flange (the gripper); :meth:`Puma560.forward` gives ᵂH_G, m.

A cartesian correction is executed as the VAL-II controller executes one: the new
gripper pose is solved for joint angles near the present ones (inverse kinematics, by
Levenberg–Marquardt from them, so that the arm keeps its configuration: shoulder, elbow
and wrist on the same sides). A correction is refused (:class:`KinematicsRefused`, with
the reason) when its solution would cross a joint limit, when it comes within
:data:`WRIST_MARGIN` of the wrist singularity (joint 5 at zero: joints 4 and 6 aligned,
one rotation lost, and their speeds unbounded near it), or when no joint angles reach it.

The six ALTER axes in world mode
--------------------------------
The low level moves six cartesian coordinates independently (§3.1): the gripper's
origin along W's ``x, y, z`` axes, m, and its rotation about axes parallel to W's
through that origin, a rotation vector, rad. The gripper's pose after the axes have
moved by ``offset`` from a start ᵂH_G(0) = (R0, p0) is ``(R(offset[3:])·R0, p0 +
offset[:3])`` (:func:`world_axes_pose`). A correction ΔH_G(W) of Fig. 5 (a motion
expressed in W, the new pose ``ΔH_G(W)·ᵂH_G``) becomes axis increments with
:func:`world_axes_step`: the displacement it gives the gripper's origin, and the change
of the rotation coordinates that takes them to the corrected orientation (from axes
that have not turned, the correction's rotation vector itself). Reading the
translation at the gripper's origin instead of W's keeps a rotation from showing on
the translation axes (about the robot's base, a 0.1 rad turn of a gripper 0.7 m away
would be a 7 cm "translation").
"""

from __future__ import annotations

import functools

import numpy as np

from labkit import geometry

__all__ = ["Puma560", "KinematicsRefused", "world_axes_pose", "world_axes_step", "WRIST_MARGIN", "IK_TOLERANCE"]

#: Smallest |q5|, rad, the wrist may come to: 5°. Near q5 = 0 a small gripper rotation
#: asks joints 4 and 6 for large opposite turns (their speeds grow as 1/sin q5).
WRIST_MARGIN = np.radians(5.0)
#: Largest residual, m and rad (the pose vector of the error), of an inverse-kinematics
#: solution: a micrometre, far below the arm's repeatability (0.1 mm).
IK_TOLERANCE = 1e-6


def world_axes_pose(start, offset) -> np.ndarray:
    """The gripper's pose after the six world-mode axes moved by ``offset`` from ``start``.

    Parameters
    ----------
    start : array_like, shape (4, 4)
        ᵂH_G where the axes' offsets are zero, m.
    offset : array_like, shape (6,)
        The axes' offsets: the origin's displacement along W's axes, m, then the
        rotation vector about W-parallel axes through it, rad.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ᵂH_G, m.

    Raises
    ------
    TypeError
        If an argument does not hold real numbers.
    ValueError
        If ``start`` is not a rigid transform or ``offset`` not six finite values.
    """
    H = geometry.as_transform("start", start)
    offset = geometry._vector("offset", offset, 6, "m and rad")
    return _axes_pose(H, offset)


def _axes_pose(H: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = geometry.from_pose_vector(offset)[:3, :3] @ H[:3, :3]
    out[:3, 3] = H[:3, 3] + offset[:3]
    return out


def world_axes_step(correction, pose, start=None) -> np.ndarray:
    """The world-mode axis increments of a correction ΔH_G(W) taken at ``pose``.

    Parameters
    ----------
    correction : array_like, shape (4, 4)
        ΔH_G(W) of Fig. 5: the gripper's motion expressed in W, the new pose being
        ``correction · pose``.
    pose : array_like, shape (4, 4)
        The gripper's present pose ᵂH_G, m.
    start : array_like, shape (4, 4), optional
        ᵂH_G where the axes' offsets are zero (default ``pose``: axes that have not
        turned since they started).

    Returns
    -------
    numpy.ndarray, shape (6,)
        The change of the six axes' coordinates (:func:`world_axes_pose` from
        ``start``) that takes the gripper from ``pose`` to ``correction · pose``
        exactly: the origin's displacement, m, then the change of the rotation
        vector, rad. About a turned axis set this is not the rotation vector of the
        correction's turn: rotation vectors add like numbers only about one axis.

    Raises
    ------
    TypeError
        If an argument does not hold real numbers.
    ValueError
        If one is not a rigid transform.
    """
    D = geometry.as_transform("correction", correction)
    H = geometry.as_transform("pose", pose)
    S = H if start is None else geometry.as_transform("start", start)
    return _axes_step(D, H, S)


def _axes_step(D: np.ndarray, H: np.ndarray, S: np.ndarray) -> np.ndarray:
    from labkit._rotations import rotation_vector  # compiled: the 6-DOF loop calls this every period

    step = np.empty(6)
    step[:3] = D[:3, :3] @ H[:3, 3] + D[:3, 3] - H[:3, 3]
    r = _rotation_coordinates(H, S)
    goal = rotation_vector(np.ascontiguousarray(D[:3, :3] @ H[:3, :3] @ S[:3, :3].T))  # the corrected R(r)
    step[3:] = _nearest_turn(goal, r) - r
    return step


def _rotation_coordinates(H: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The world-mode axes' rotation coordinates ``r`` of pose ``H`` from the start ``S``: ``R_H = R(r)·R_S``."""
    from labkit._rotations import rotation_vector

    return rotation_vector(np.ascontiguousarray(H[:3, :3] @ S[:3, :3].T))


def _nearest_turn(r: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Of the rotation vectors of one rotation (``r`` and the same axis a whole turn on),
    the one nearest ``near``: the axes do not wrap at half a turn."""
    d = r - near
    if float(d @ d) < np.pi ** 2:  # another turn is 2π away from r: farther from near than r is
        return r
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return r
    best = r
    for k in (-1, 1):
        other = r * (1 + k * 2 * np.pi / angle)
        if np.linalg.norm(other - near) < np.linalg.norm(best - near):
            best = other
    return best


def _rotation_rates(w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The rates of the rotation coordinates ``r`` (``R = R(r)·R0``) for an angular
    velocity ``w`` in W: ``ṙ = J(r)⁻¹·w``, J the left Jacobian of SO(3)."""
    angle = float(np.linalg.norm(r))
    rw = np.cross(r, w)
    rrw = np.cross(r, rw)
    if angle < 1e-6:  # the series: J⁻¹ = I − [r]/2 + [r]²/12 + O(|r|⁴)
        return w - rw / 2 + rrw / 12
    return w - rw / 2 + (1 - angle / 2 / np.tan(angle / 2)) / angle ** 2 * rrw


class KinematicsRefused(ValueError):
    """A pose or a correction the arm cannot (or must not) take.

    Parameters
    ----------
    reason : str
        Why, in words (also the exception's message and its ``reason`` attribute).
    """

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@functools.lru_cache(maxsize=1)
def _model():
    import roboticstoolbox as rtb  # imported on first use: it takes a second or two

    return rtb.models.DH.Puma560()


def _forward(q: np.ndarray) -> np.ndarray:
    """ᵂH_G of checked joint angles (the toolbox's forward kinematics)."""
    return np.array(_model().fkine(q).A, dtype=float)


class Puma560:
    """The PUMA 560 arm of the paper's laboratory (§5), its kinematics only.

    Examples
    --------
    >>> arm = Puma560()                                   # doctest: +SKIP
    >>> H = arm.forward(arm.ready)                        # doctest: +SKIP
    >>> q = arm.move(arm.ready, geometry.from_pose_vector([0.01, 0, 0, 0, 0, 0]))  # doctest: +SKIP
    """

    @property
    def joint_limits(self) -> np.ndarray:
        """The joints' limits, shape (6, 2), rad: lower and upper."""
        return np.array(_model().qlim, dtype=float).T

    @property
    def ready(self) -> np.ndarray:
        """A working configuration away from every limit and singularity, rad (the
        toolbox's nominal ``qn``: shoulder at 45°, elbow at −180°, wrist at 45°)."""
        return np.array(_model().qn, dtype=float)

    def _joints(self, name: str, q) -> np.ndarray:
        return geometry._vector(name, q, 6, "rad")

    def forward(self, q) -> np.ndarray:
        """The gripper's pose ᵂH_G for joint angles ``q``.

        Parameters
        ----------
        q : array_like, shape (6,)
            Joint angles, rad.

        Returns
        -------
        numpy.ndarray, shape (4, 4)
            ᵂH_G, translation in m.

        Raises
        ------
        TypeError
            If ``q`` does not hold real numbers.
        ValueError
            If it is not six finite values.
        """
        return _forward(self._joints("q", q))

    def link_frames(self, q) -> np.ndarray:
        """Every link's frame ᵂH_i for joint angles ``q``: the base, then links 1 to 6.

        Parameters
        ----------
        q : array_like, shape (6,)
            Joint angles, rad.

        Returns
        -------
        numpy.ndarray, shape (7, 4, 4)
            ᵂH_0 (the base, W itself) to ᵂH_6, translation in m; the last is
            :meth:`forward`'s ᵂH_G. The wrist's three origins coincide (a spherical
            wrist: frames 4, 5 and 6 share the wrist centre).

        Raises
        ------
        TypeError
            If ``q`` does not hold real numbers.
        ValueError
            If it is not six finite values.
        """
        frames = _model().fkine_all(self._joints("q", q))
        return np.array([T.A for T in frames], dtype=float)

    def check(self, q) -> None:
        """Refuse joint angles beyond a limit or too near the wrist singularity.

        Parameters
        ----------
        q : array_like, shape (6,)
            Joint angles, rad.

        Raises
        ------
        KinematicsRefused
            If a joint is beyond its limit or |q5| is below :data:`WRIST_MARGIN`.
        TypeError, ValueError
            As :meth:`forward`.
        """
        q = self._joints("q", q)
        lo, hi = self.joint_limits.T
        out = np.flatnonzero((q < lo) | (q > hi))
        if out.size:
            j = int(out[0])
            raise KinematicsRefused(f"joint {j + 1} would be at {np.degrees(q[j]):.1f} deg, beyond its limits "
                                    f"{np.degrees(lo[j]):.0f} to {np.degrees(hi[j]):.0f} deg")
        if abs(q[4]) < WRIST_MARGIN:
            raise KinematicsRefused(f"joint 5 would be at {np.degrees(q[4]):.2f} deg, within "
                                    f"{np.degrees(WRIST_MARGIN):.0f} deg of the wrist singularity (joints 4 and 6 "
                                    "aligned)")

    def inverse(self, H, near) -> np.ndarray:
        """Joint angles that put the gripper at ``H``, in the configuration of ``near``.

        Parameters
        ----------
        H : array_like, shape (4, 4)
            The wanted ᵂH_G, m.
        near : array_like, shape (6,)
            Joint angles to start from (the arm's present ones), rad.

        Returns
        -------
        numpy.ndarray, shape (6,)
            rad, checked (:meth:`check`).

        Raises
        ------
        KinematicsRefused
            If no joint angles near ``near`` reach ``H`` (out of reach), or the solution
            is beyond a limit or near the wrist singularity.
        TypeError, ValueError
            If ``H`` is not a rigid transform or ``near`` not six joint angles.
        """
        H = geometry.as_transform("H", H)
        q = self._solve(H, self._joints("near", near))
        self.check(q)
        return q

    def _solve(self, H: np.ndarray, near: np.ndarray) -> np.ndarray:
        """:meth:`inverse` on checked arguments, the solution not yet checked.

        The toolbox's solver returns a joint past its upper limit a turn lower (161° as
        −199°), which would hide a limit crossed or let a joint jump a turn at once;
        each angle is taken back within half a turn of where the joint is, so that
        :meth:`check` sees where it would go.
        """
        from spatialmath import SE3

        solution = _model().ikine_LM(SE3(H, check=False), q0=near, tol=1e-14, ilimit=200, slimit=1)
        q = np.array(solution.q, dtype=float)
        q = near + (q - near + np.pi) % (2 * np.pi) - np.pi
        miss = np.abs(geometry.pose_vector(geometry.difference(_forward(q), H))).max()
        if miss > IK_TOLERANCE:
            raise KinematicsRefused(f"the pose is out of the arm's reach from these joint angles (the nearest "
                                    f"solution misses it by {miss:.2g} m or rad)")
        return q

    def move(self, q, correction) -> np.ndarray:
        """The joint angles after a cartesian correction, as the controller executes it.

        Parameters
        ----------
        q : array_like, shape (6,)
            The present joint angles, rad.
        correction : array_like, shape (4, 4)
            The gripper's motion expressed in the world frame, ΔH_G(W) of Fig. 5: the
            new pose is ``correction · ᵂH_G``.

        Returns
        -------
        numpy.ndarray, shape (6,)
            The new joint angles, rad.

        Raises
        ------
        KinematicsRefused
            As :meth:`inverse`: the arm does not move.
        TypeError, ValueError
            If ``q`` is not six joint angles or ``correction`` not a rigid transform.
        """
        q = self._joints("q", q)
        correction = geometry.as_transform("correction", correction)
        return self.inverse(correction @ self.forward(q), q)
