"""One vision period of the 6-DOF loop of Fig. 5: from the spots in an image to the
increments the six axes are given (§3.3).

What :meth:`Servo.error` does with the image points of one grab, in the paper's order:

1. *Extrinsic calibration*: the pose of the target, ᶜĤ_o, from the points
   (:func:`labkit.vision.estimate_pose`, refined, with the template and camera the
   servo was given: the calibrated ones, not the truth).
2. The difference from the desired pose: ΔH_C = ᶜĤ_o·H_d⁻¹, the camera's motion that
   would make the relative pose the desired one.
3. The camera–gripper transform: ΔH_G = ᴳĤ_C·ΔH_C·ᶜĤ_G (the hand-eye calibration's).
4. The correction in the stationary world frame: ΔH_G(W) = ᵂĤ_G·ΔH_G·ᴳĤ_W, with the
   gripper's pose reported by the robot for the instant of the grab, read as the six
   world-mode axes take it (:func:`labkit.kinematics.world_axes_step`): the origin's
   displacement, and the change of the axes' rotation coordinates that the turn
   needs, from where the axes started (``Servo.reset(axes_start)``). Each coordinate's error is
   then the distance of that axis from where the measured pose says it should be,
   whatever the other axes do: with exact calibrations and a still object, the six
   loops are six 1-DOF loops, limits included. (The rotation vector of the turn itself
   would do only about axes that have not turned: rotation vectors add like numbers
   about one axis alone.)

:meth:`Servo.step` then gives each of the six coordinates to its own controller (the
paper's difference equation, §3.3), whose output is the axis's increment per T1 tick.

The image-based law (Fig. 1b) replaces steps 1–2: the camera's motion is the
linearised one that brings the features onto the desired ones,
``−L̂⁺(s − s*)`` (:func:`labkit.ibvs.camera_motion`), a velocity screw that steps 3–4
map to the gripper and the world axes as screws map, the angular velocity to the rates
of the axes' rotation coordinates (to first order, so that a turn asked for beyond half
a turn is not read as one the other way); the controllers are
the same, so the two laws differ only where the paper says they do.
"""

from __future__ import annotations

import copy

import numpy as np

from labkit import _checks, geometry, kinematics
from labkit.controllers import as_controller
from labkit.vision import Camera, DotGrid, DotTarget
from labkit.vision import pose as _pose

__all__ = ["Servo", "LAWS", "AXES", "DEFAULT_GRIPPER_H_CAMERA", "N_MAX"]

#: The two laws: position-based (Fig. 1a, the paper's) and image-based (Fig. 1b).
LAWS = ("position", "image")
#: The six coordinates, in the order of every 6-vector: m, m, m, rad, rad, rad.
AXES = ("x", "y", "z", "rx", "ry", "rz")
#: Largest ``n = T2/T1``: the paper's 3…9 (§3.2), and below 3 when the vision is fast
#: enough to deliver a measurement every tick or two.
N_MAX = 9

#: ᴳH_C, the camera on the gripper: an assumption (the paper gives no mounting). The
#: optical axis along the tool's approach axis z, the camera 6 cm off the flange's
#: centre along y and 5 cm ahead of it, its axes parallel to the flange's.
DEFAULT_GRIPPER_H_CAMERA = geometry.transform(None, [0.0, -0.06, 0.05])


def _controllers(controller, T2: float) -> list:
    """Six independent controllers: one copied per axis, or six given."""
    if isinstance(controller, (list, tuple)):
        if len(controller) != 6:
            raise ValueError(f"controller must be one controller or six (one per axis {', '.join(AXES)}), "
                             f"got {len(controller)}")
        return [as_controller(c, T2) for c in controller]
    one = as_controller(controller, T2)
    return [copy.deepcopy(one) for _ in range(6)]


class Servo:
    """The vision and control of one T2 period of the 6-DOF loop (module docstring).

    Parameters
    ----------
    desired : array_like, shape (4, 4)
        H_d, the desired relative pose ᶜH_o, m.
    controller : Controller, float, or a sequence of six
        The visual-level controller of each coordinate (anything
        :func:`labkit.controllers.as_controller` takes, designed for ``T2 = n·T1``; a
        number is a proportional gain); one is copied for each of the six axes.
    n : int
        ``T2/T1``, 1 to :data:`N_MAX`.
    target : DotTarget, optional
        The template as the servo knows it (nominal or calibrated); default the
        paper's 5×5 grid.
    camera : Camera, optional
        The camera as the servo knows it (its intrinsic calibration); default
        :meth:`labkit.vision.Camera.pal`.
    gripper_H_camera : array_like, shape (4, 4), optional
        ᴳĤ_C, the hand-eye calibration (default :data:`DEFAULT_GRIPPER_H_CAMERA`).
    law : {"position", "image"}
        Position-based (the paper's) or image-based servoing.
    interaction : {"current", "desired", "mean"}
        The image-based law's interaction matrix (:func:`labkit.ibvs.camera_motion`).
        The depths are not measured: every choice takes the spots' depths at the
        desired pose, Z*, so "current" is L(s, Z*).
    correct : bool
        Refine the pose on centroids corrected for the projected-centre bias.
    T1 : float
        The low level's period, s.

    Raises
    ------
    TypeError
        For an argument of the wrong type.
    ValueError
        For a bad value: ``desired`` not a rigid transform with the target in front of
        the camera, ``n`` out of range, a controller for another period, an unknown law.
    """

    def __init__(self, desired, controller, n: int = 5, *, target: DotTarget | None = None,
                 camera: Camera | None = None, gripper_H_camera=None, law: str = "position",
                 interaction: str = "current", correct: bool = False, T1: float = 0.028):
        self.n = _checks.integer("n", n, minimum=1, maximum=N_MAX)
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        self.T2 = self.n * self.T1
        self.desired = geometry.as_transform("desired", desired)
        self.target = DotGrid() if target is None else _checks.instance(
            "target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
        self.camera = Camera.pal() if camera is None else _checks.instance(
            "camera", camera, Camera, "a labkit.vision.Camera")
        G_C = DEFAULT_GRIPPER_H_CAMERA if gripper_H_camera is None else gripper_H_camera
        self.gripper_H_camera = geometry.as_transform("gripper_H_camera", G_C)
        self._C_G = geometry.inverse(self.gripper_H_camera)
        self.law = _checks.choice("law", law, LAWS)
        self.correct = _checks.flag("correct", correct)
        self.controllers = _controllers(controller, self.T2)
        self._Hd_inv = geometry.inverse(self.desired)
        # What the desired pose looks like: the image law's goal, and the reference that
        # orders a symmetric target's spots in the first image (the rotation nearest it).
        self.desired_points = self.camera.project_object(self.target.centres(), self.desired)
        if self.law == "image":
            from labkit import ibvs

            self._ibvs = ibvs
            self.interaction = _checks.choice("interaction", interaction, ibvs.INTERACTIONS)
            self._desired_features = ibvs.features(self.desired_points, self.camera)
            self._desired_depths = ibvs.target_depths(self.desired, self.target)
        else:
            self.interaction = _checks.choice("interaction", interaction, ("current", "desired", "mean"))
        self.pose = self.axes_start = None

    def reset(self, axes_start=None) -> None:
        """Forget the controllers' past and the last pose, for a new run.

        Parameters
        ----------
        axes_start : array_like, shape (4, 4), optional
            ᵂH_G where the world-mode axes start the run (their offsets zero), m: the
            rotation coordinates are counted from it. Default: from each grab's own
            pose, which is right only while the rotation axes have not turned.

        Raises
        ------
        TypeError, ValueError
            If ``axes_start`` is not a rigid transform.
        """
        start = None if axes_start is None else geometry.as_transform("axes_start", axes_start)
        for c in self.controllers:
            c.reset()
        self.pose, self.axes_start = None, start

    def camera_correction(self, points) -> np.ndarray:
        """ΔH_C: the camera's motion, in its own frame, that the image asks for.

        Parameters
        ----------
        points : array_like, shape (n, 2)
            The spots' image points, px, in the target's order (NaN rows for spots not
            seen).

        Returns
        -------
        numpy.ndarray, shape (4, 4)
            ᶜĤ_o·H_d⁻¹ (position law), or the image law's linearised motion.

        Raises
        ------
        TypeError, ValueError
            As :func:`labkit.vision.estimate_pose` for the points.
        """
        if self.law == "image":
            return geometry.from_pose_vector(self._image_motion(points))
        self.pose = _pose.estimate_pose(points, self.target, self.camera, correct=self.correct)
        return self.pose @ self._Hd_inv

    def error(self, points, world_H_gripper) -> np.ndarray:
        """The six coordinates the controllers are given for one grab.

        Parameters
        ----------
        points : array_like, shape (n, 2)
            The spots' image points of the grab, px, in the target's order.
        world_H_gripper : array_like, shape (4, 4)
            ᵂĤ_G, the gripper's pose the robot reports for the grab's instant, m.

        Returns
        -------
        numpy.ndarray, shape (6,)
            ΔH_G(W) as world-mode axis increments: m along W's axes, then the change
            of the axes' rotation coordinates from :attr:`axes_start`, rad (:data:`AXES`).

        Raises
        ------
        TypeError, ValueError
            As :meth:`camera_correction`, and if ``world_H_gripper`` is not a rigid
            transform.
        """
        W_G = geometry.as_transform("world_H_gripper", world_H_gripper)
        S = W_G if self.axes_start is None else self.axes_start
        if self.law == "image":
            return self._twist_on_axes(self._image_motion(points), W_G, S)
        return self._on_axes(self.camera_correction(points), W_G, S)


    def _image_motion(self, points) -> np.ndarray:
        """The image law's camera motion −L̂⁺(s − s*), a 6-vector in the camera frame."""
        uv = _checks.points("points", points, count=self.target.n, allow_nan=True)
        seen = np.isfinite(uv).all(axis=1)  # the spots in view: the law needs no others
        s = self._ibvs.features(uv[seen], self.camera)
        Z = self._desired_depths[seen]
        return self._ibvs.camera_motion(s, self._desired_features[seen], Z, desired_depths=Z,
                                        interaction=self.interaction)

    def _twist_on_axes(self, twist: np.ndarray, W_G: np.ndarray, S: np.ndarray) -> np.ndarray:
        """Steps 3–4 for the image law's motion, to first order (the velocity screw's map):
        a rotation asked for beyond half a turn stays what it is, not a turn the other way."""
        R_GC, p_GC = self.gripper_H_camera[:3, :3], self.gripper_H_camera[:3, 3]
        w_G = R_GC @ twist[3:]
        v_G = R_GC @ twist[:3] + np.cross(p_GC, w_G)  # the gripper's origin, off the camera's
        R_WG = W_G[:3, :3]
        r = kinematics._rotation_coordinates(W_G, S)
        return np.concatenate([R_WG @ v_G, kinematics._rotation_rates(R_WG @ w_G, r)])

    def pose_error(self, cam_H_obj, world_H_gripper) -> np.ndarray:
        """The six coordinates for a pose measured by another estimator.

        Parameters
        ----------
        cam_H_obj : array_like, shape (4, 4)
            ᶜĤ_o, m (for instance from ``cv2.solvePnP``).
        world_H_gripper : array_like, shape (4, 4)
            ᵂĤ_G for the grab's instant, m.

        Returns
        -------
        numpy.ndarray, shape (6,)
            As :meth:`error`.

        Raises
        ------
        TypeError
            If an argument does not hold real numbers.
        ValueError
            If a pose is not a rigid transform, or the servo follows the image-based law
            (which takes no pose).
        """
        if self.law == "image":
            raise ValueError("pose_error needs the position-based law; this servo's law is 'image'")
        H = geometry.as_transform("cam_H_obj", cam_H_obj)
        W_G = geometry.as_transform("world_H_gripper", world_H_gripper)
        self.pose = H
        return self._on_axes(H @ self._Hd_inv, W_G, W_G if self.axes_start is None else self.axes_start)

    def _on_axes(self, dH_C: np.ndarray, W_G: np.ndarray, S: np.ndarray) -> np.ndarray:
        """Steps 3–4 of the module docstring: ΔH_C to the world-mode axes' coordinates."""
        dH_G = self.gripper_H_camera @ dH_C @ self._C_G
        return kinematics._axes_step(W_G @ dH_G @ geometry._inverse(W_G), W_G, S)

    def step(self, error) -> np.ndarray:
        """The six controllers' outputs for this T2 instant.

        Parameters
        ----------
        error : array_like, shape (6,)
            The coordinates of :meth:`error` (m and rad), or zeros before the first
            image has been processed.

        Returns
        -------
        numpy.ndarray, shape (6,)
            Each axis's increment per T1 tick, m/tick and rad/tick.

        Raises
        ------
        TypeError
            If a controller returns something other than a number.
        ValueError
            If ``error`` is not six finite values or a controller's output is not finite.
        """
        e = geometry._vector("error", error, 6, "m and rad")
        u = np.empty(6)
        for i, (c, ei) in enumerate(zip(self.controllers, e)):
            out = c.step(float(ei))
            if not _checks.is_number(out):
                raise TypeError(f"the {AXES[i]} controller returned {out!r}, not a number")
            u[i] = float(out)
        if not np.isfinite(u).all():
            raise ValueError(f"a controller returned a non-finite increment: {u.tolist()}")
        return u

