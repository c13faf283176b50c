"""Hand-eye calibration ᶜH_G, the camera–gripper transform of an eye-in-hand camera (§2,
*hand-eye calibration*; module (3) of Fig. 5, §3.3).

The transform found
-------------------
ᶜH_G takes coordinates in the gripper frame G to the camera frame C (the package's
convention, :mod:`labkit.geometry`): ``p_C = ᶜH_G · p_G``; its last column is the
gripper's origin in the camera frame, m. It is the ᶜĤ_G of §3.3, which turns a camera
motion into a gripper motion, ΔH_G = ᴳĤ_C · ΔH_C · ᶜĤ_G; its inverse ᴳH_C is what
OpenCV calls ``cam2gripper``.

The data
--------
At each *station* k the robot holds the gripper still at ᵂH_G,k (gripper to world, the
robot's base; from the controller) while the camera sees a template fixed in the world
at ᶜH_o,k (template to camera; from :func:`labkit.vision.estimate_pose`). The chain
closes through the fixed template:

    ᶜH_o,k = ᶜH_G · (ᵂH_G,k)⁻¹ · ᵂH_o,

so for two stations i, j the gripper's motion A = (ᵂH_G,i)⁻¹ · ᵂH_G,j = ᴳⁱH_Gʲ and the
camera's B = ᶜH_o,i · (ᶜH_o,j)⁻¹ = ᶜⁱH_Cʲ satisfy A·X = X·B with X = ᴳH_C.

OpenCV's ``calibrateHandEye`` solves it (every pair of stations) by the methods of
:data:`METHODS`. It takes ``R_gripper2base, t_gripper2base`` (ᵂH_G) and
``R_target2cam, t_target2cam`` (ᶜH_o) and returns ``R_cam2gripper, t_cam2gripper``
(ᴳH_C), which is inverted here into ᶜH_G. The result's residuals are those of A·X = X·B
for every pair, and ᵂH_o is the mean of ᵂH_G,k · ᴳH_C · ᶜH_o,k over the stations.

Motions that cannot determine X are refused, with what to do: a rotation about one
axis leaves X free to turn about that axis and to slide along it, and small rotations
leave the axes to the noise (Tsai and Lenz, 1989: the errors grow as the inverse of the
rotation angles and of the sine of the angle between the axes). See
:data:`MIN_ROTATION` and :data:`MIN_AXIS_SPREAD`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from labkit import _checks
from labkit.geometry import as_transform, average, compose, inverse, transform, transform_error
from labkit.vision.poses import MAX_DISTANCE

__all__ = ["HandEye", "HandEyeComparison", "HandEyeStations", "calibrate_hand_eye", "compare_hand_eye",
           "hand_eye_stations", "METHODS", "DEFAULT_METHOD", "MIN_STATIONS", "MAX_STATIONS", "MIN_ROTATION",
           "MIN_AXIS_SPREAD", "TSAI_MIN_ANGLE", "RESULT_TOLERANCE", "MAX_STATION_ANGLE"]

#: OpenCV's hand-eye methods, by name: Tsai–Lenz 1989, Park–Martin 1994, Horaud–Dornaika
#: 1995 (rotation first, then translation), Andreff et al. 1999 and Daniilidis 1999 (both
#: at once).
METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
#: The method used unless another is asked for: Park's least squares on the rotations'
#: logarithms, among the most accurate on the tests' poses and never refused by OpenCV
#: for small rotations (as Tsai's is, :data:`TSAI_MIN_ANGLE`).
DEFAULT_METHOD = "park"
#: Fewest stations: two motions with different axes, from three stations.
MIN_STATIONS = 3
#: Most stations: OpenCV builds equations for every pair, n(n-1)/2 of them, twelve rows
#: each for Andreff's method; 200 stations make 19,900 pairs (a 238,800 x 12 system).
MAX_STATIONS = 200
#: Smallest rotation, rad, that a motion between two stations must reach for its axis
#: to count (5°): with the template's pose noise of about 0.1°, a 5° turn's axis is
#: known to about 1°. Stations turned by up to ±2° about random axes (10 stations
#: at 0.2 m, poses from spots with 0.1 px noise, Park's method, median of 20 seeded
#: sets) gave errors of 1.2° and 9 mm; by up to ±30°, 0.07° and 0.25 mm.
MIN_ROTATION = math.radians(5.0)
#: Smallest spread, rad, of the motions' rotation axes (5°). The spread is
#: 2·atan √(λ₂/λ₁) of the eigenvalues λ₁ ≥ λ₂ of Σ θ² a·aᵀ over the motions that reach
#: :data:`MIN_ROTATION` (a: unit axis, θ: angle): for two motions of one size it is the
#: angle between their axes, and it is small when all axes lie within a few degrees of
#: one another. The error about the common axis grows as 1/sin(spread): with the
#: stations above, axes spread by 4.4° gave translation errors of 2.2 to 3.6 mm (the
#: five methods' medians), spread by 40°, 0.3 to 0.4 mm: ten times less.
MIN_AXIS_SPREAD = math.radians(5.0)
#: OpenCV's Tsai method leaves out every pair of stations whose rotation's quaternion
#: part 2·sin(θ/2) is below 0.3, θ < 17.25°, and with fewer than two pairs left returns
#: the identity with a logged error: refused here instead.
TSAI_MIN_ANGLE = 2.0 * math.asin(0.15)
#: Largest deviation of an OpenCV rotation from orthonormal (|RᵀR - I|, any element)
#: taken as a solution: on well-spread stations with noisy poses every method returns
#: one within 1e-14; a matrix further off comes from equations that did not determine it.
RESULT_TOLERANCE = 1e-3
#: Largest rotation of a generated station from the facing pose, rad (60°): further, the
#: template's spots are foreshortened to under half their width.
MAX_STATION_ANGLE = math.radians(60.0)


@dataclass(frozen=True)
class HandEye:
    """A hand-eye calibration and how well its stations agree with it.

    Attributes
    ----------
    cam_H_gripper : numpy.ndarray, shape (4, 4)
        ᶜH_G: gripper coordinates to camera coordinates, translation in m.
    method : str
        The method (a key of :data:`METHODS`).
    pairs : numpy.ndarray, shape (m, 2)
        The station indices ``(i, j)``, i < j, of every motion pair.
    rotation_residuals : numpy.ndarray, shape (m,)
        For each pair, the angle of (A·X)⁻¹·(X·B), deg, with X = ᴳH_C (module docstring).
    translation_residuals : numpy.ndarray, shape (m,)
        For each pair, the distance between the translations of A·X and X·B, mm.
    world_H_target : numpy.ndarray, shape (4, 4)
        ᵂH_o: the template in the world frame, the mean over the stations of
        ᵂH_G · ᴳH_C · ᶜH_o, translation in m.
    largest_rotation : float
        The largest rotation between two stations' grippers, deg.
    axis_spread : float
        The spread of the motions' rotation axes, deg (:data:`MIN_AXIS_SPREAD`).
    """

    cam_H_gripper: np.ndarray
    method: str
    pairs: np.ndarray
    rotation_residuals: np.ndarray
    translation_residuals: np.ndarray
    world_H_target: np.ndarray
    largest_rotation: float
    axis_spread: float

    @property
    def gripper_H_cam(self) -> np.ndarray:
        """ᴳH_C, the inverse of :attr:`cam_H_gripper` (OpenCV's ``cam2gripper``)."""
        return inverse(self.cam_H_gripper)

    @property
    def rotation_rms(self) -> float:
        """Root mean square of :attr:`rotation_residuals`, deg."""
        return float(np.sqrt(np.mean(self.rotation_residuals ** 2)))

    @property
    def translation_rms(self) -> float:
        """Root mean square of :attr:`translation_residuals`, mm."""
        return float(np.sqrt(np.mean(self.translation_residuals ** 2)))


def _transform_error(H, reference) -> tuple[float, float]:
    """The rotation, deg, and translation, mm, between two transforms of the same frames."""
    angle, distance = transform_error(H, reference)
    return math.degrees(angle), 1e3 * distance


@dataclass(frozen=True)
class HandEyeComparison:
    """Every method of :data:`METHODS` on the same stations.

    Attributes
    ----------
    results : dict
        Method name → :class:`HandEye`, for each method that found a solution.
    failures : dict
        Method name → the reason, for each method that did not.
    best : str
        The method whose residuals are smallest: the lowest root-mean-square
        translation residual (which a rotation error also raises, through the
        stations' lever arms).
    """

    results: dict
    failures: dict
    best: str

    def table(self, reference=None) -> dict:
        """The comparison as columns, one row per method, in the order of :data:`METHODS`.

        Parameters
        ----------
        reference : array_like, shape (4, 4), optional
            A known ᶜH_G (synthetic data's truth): adds each result's rotation error,
            deg, and translation error, mm, from it.

        Returns
        -------
        dict
            ``"method"``, ``"rotation_rms_deg"``, ``"translation_rms_mm"``,
            ``"rotation_max_deg"``, ``"translation_max_mm"`` (with ``reference``,
            ``"rotation_error_deg"`` and ``"translation_error_mm"`` too) and
            ``"failure"`` (the reason, or ""): lists, NaN where a method failed; ready
            for ``pandas.DataFrame``.

        Raises
        ------
        TypeError, ValueError
            As :func:`labkit.geometry.as_transform`, for ``reference``.
        """
        ref = None if reference is None else as_transform("reference", reference)
        columns = {k: [] for k in ("method", "rotation_rms_deg", "translation_rms_mm", "rotation_max_deg",
                                   "translation_max_mm")}
        if ref is not None:
            columns.update(rotation_error_deg=[], translation_error_mm=[])
        columns["failure"] = []
        for name in METHODS:
            r = self.results.get(name)
            columns["method"].append(name)
            columns["failure"].append(self.failures.get(name, ""))
            values = [math.nan] * 4 if r is None else [r.rotation_rms, r.translation_rms,
                                                        float(r.rotation_residuals.max()),
                                                        float(r.translation_residuals.max())]
            if ref is not None:
                values += [math.nan] * 2 if r is None else list(_transform_error(r.cam_H_gripper, ref))
            for key, value in zip([k for k in columns if k not in ("method", "failure")], values):
                columns[key].append(value)
        return columns

    def __str__(self) -> str:
        lines = [f"{'method':<11}{'rot rms deg':>12}{'trans rms mm':>14}"]
        for name in METHODS:
            r = self.results.get(name)
            if r is None:
                lines.append(f"{name:<11}  failed: {self.failures[name]}")
            else:
                mark = "  (best)" if name == self.best else ""
                lines.append(f"{name:<11}{r.rotation_rms:>12.4f}{r.translation_rms:>14.4f}{mark}")
        return "\n".join(lines)


@dataclass(frozen=True)
class HandEyeStations:
    """Synthetic stations for a hand-eye calibration (:func:`hand_eye_stations`).

    Attributes
    ----------
    world_H_gripper : numpy.ndarray, shape (n, 4, 4)
        ᵂH_G at each station, translation in m.
    cam_H_target : numpy.ndarray, shape (n, 4, 4)
        ᶜH_o at each station, exact, translation in m.
    """

    world_H_gripper: np.ndarray
    cam_H_target: np.ndarray


def _stations(name: str, value) -> np.ndarray:
    """``value`` as an (n, 4, 4) stack of rigid transforms, each checked, or raise."""
    count = len(value) if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim) else 0
    if count > MAX_STATIONS:
        raise ValueError(f"{name} may hold at most {MAX_STATIONS} stations, got {count}")
    T = _checks.real_values(name, value, unit="m", max_size=16 * MAX_STATIONS)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"{name} must hold one 4x4 transform per station, shape (n, 4, 4), m, got shape {T.shape}")
    for k in range(len(T)):
        as_transform(f"{name}[{k}]", T[k])
    far = np.abs(T[:, :3, 3]).max(axis=1) > MAX_DISTANCE if len(T) else np.zeros(0, bool)
    if far.any():
        k = int(np.flatnonzero(far)[0])
        raise ValueError(f"{name}[{k}]'s translation must lie within ±{MAX_DISTANCE:g} m, got "
                         f"{np.round(T[k, :3, 3], 3).tolist()}")
    return T


def _inputs(world_H_gripper, cam_H_target) -> tuple[np.ndarray, np.ndarray]:
    W = _stations("world_H_gripper", world_H_gripper)
    C = _stations("cam_H_target", cam_H_target)
    if len(W) != len(C):
        raise ValueError(f"world_H_gripper holds {len(W)} stations and cam_H_target {len(C)}: "
                         "one robot pose and one template pose per station")
    if len(W) < MIN_STATIONS:
        raise ValueError(f"world_H_gripper and cam_H_target must hold at least {MIN_STATIONS} stations, got "
                         f"{len(W)}: a hand-eye calibration needs two motions about different axes")
    return W, C


def _inverse_stack(H: np.ndarray) -> np.ndarray:
    out = np.zeros_like(H)
    Rt = H[:, :3, :3].transpose(0, 2, 1)
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("kab,kb->ka", Rt, H[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def _motions(W: np.ndarray, C: np.ndarray):
    """The pairs (i, j), i < j, and their motions A = ᴳⁱH_Gʲ, B = ᶜⁱH_Cʲ."""
    i, j = np.triu_indices(len(W), 1)
    A = _inverse_stack(W)[i] @ W[j]
    B = C[i] @ _inverse_stack(C)[j]
    return np.stack([i, j], axis=1), A, B


def _spread(A: np.ndarray) -> tuple[float, float]:
    """The largest rotation of the motions and the spread of their axes, rad."""
    rv = Rotation.from_matrix(A[:, :3, :3]).as_rotvec()
    angles = np.linalg.norm(rv, axis=1)
    big = rv[angles >= MIN_ROTATION]
    if len(big) == 0:
        return float(angles.max()), 0.0
    # (the squared angles weigh each axis: a small motion's axis is the noise's)
    lam = np.sort(np.linalg.eigvalsh(big.T @ big))[::-1]
    return float(angles.max()), float(2.0 * math.atan(math.sqrt(max(lam[1], 0.0) / lam[0])))


def _check_motions(largest: float, spread: float) -> None:
    if largest < MIN_ROTATION:
        raise ValueError(
            f"world_H_gripper: the gripper's rotations between stations are all tiny (the largest "
            f"{math.degrees(largest):.2f} deg, less than {math.degrees(MIN_ROTATION):.0f} deg): their axes are lost "
            "in the noise and the hand-eye transform is not determined; rotate the gripper by tens of degrees "
            "between stations, about different axes")
    if spread < MIN_AXIS_SPREAD:
        raise ValueError(
            f"world_H_gripper: the rotation axes of the gripper's motions are nearly parallel (spread "
            f"{math.degrees(spread):.2f} deg, less than {math.degrees(MIN_AXIS_SPREAD):.0f} deg): the hand-eye "
            "transform's rotation about that axis and its translation along it are not determined; rotate the "
            "gripper about different axes between stations (at least two, far from parallel)")


def _tsai_pairs(A: np.ndarray) -> None:
    angles = np.linalg.norm(Rotation.from_matrix(A[:, :3, :3]).as_rotvec(), axis=1)
    kept = int((angles >= TSAI_MIN_ANGLE).sum())
    if kept < 2:
        raise ValueError(
            f"method 'tsai': OpenCV's Tsai method leaves out the motions that turn by less than "
            f"{math.degrees(TSAI_MIN_ANGLE):.2f} deg and {kept} of {len(A)} reach it, fewer than 2; "
            "rotate the gripper further between stations, or use another method")


_HINT = (" (is each robot pose ᵂH_G, gripper to world, and each template pose ᶜH_o, template to camera, "
         "in the same station order?)")


def _solve(W: np.ndarray, C: np.ndarray, method: str) -> np.ndarray:
    """ᴳH_C by OpenCV's method, checked to be a rigid transform."""
    try:
        R, t = cv2.calibrateHandEye([H[:3, :3] for H in W], [H[:3, 3] for H in W],
                                    [H[:3, :3] for H in C], [H[:3, 3] for H in C], method=METHODS[method])
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1].split("error: ", 1)[-1]
        raise ValueError(f"method {method!r}: OpenCV found no solution ({reason}); the stations' motions do not "
                         f"determine one hand-eye transform, or no rigid one fits them{_HINT}") from None
    R, t = np.asarray(R, float), np.asarray(t, float).ravel()
    ok = np.isfinite(R).all() and np.isfinite(t).all()
    off = float(np.abs(R.T @ R - np.eye(3)).max()) if ok else math.inf
    det = float(np.linalg.det(R)) if ok else math.nan
    if not (off <= RESULT_TOLERANCE and det > 0):
        raise ValueError(f"method {method!r}: OpenCV's answer is not a rotation (|RᵀR - I| = {off:.3g}, det R = "
                         f"{det:.3g}): the stations' motions do not determine one hand-eye transform, or no rigid one "
                         f"fits them{_HINT}")
    if method == "tsai" and np.array_equal(R, np.eye(3)) and not t.any():
        raise ValueError("method 'tsai': OpenCV's Tsai method found too few motions larger than "
                         f"{math.degrees(TSAI_MIN_ANGLE):.2f} deg; rotate further, or use another method")
    u, _, vt = np.linalg.svd(R)  # the nearest rotation: OpenCV's is orthonormal only to rounding
    return transform(u @ vt, t)


def _residuals(A: np.ndarray, B: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    AX, XB = A @ X, X @ B
    D = AX[:, :3, :3].transpose(0, 2, 1) @ XB[:, :3, :3]
    rotation = np.degrees(np.linalg.norm(Rotation.from_matrix(D).as_rotvec(), axis=1))
    return rotation, 1e3 * np.linalg.norm(AX[:, :3, 3] - XB[:, :3, 3], axis=1)


def _calibrate(W, C, pairs, A, B, method, largest, spread) -> HandEye:
    if method == "tsai":
        _tsai_pairs(A)
    X = _solve(W, C, method)
    rotation, translation = _residuals(A, B, X)
    arrays = _read_only(inverse(X), pairs.copy(), rotation, translation, average(W @ X @ C))
    return HandEye(*arrays[:1], method, *arrays[1:], math.degrees(largest), math.degrees(spread))


def _read_only(*arrays):
    # A result is a record: its arrays cannot be changed in place behind it.
    for a in arrays:
        a.setflags(write=False)
    return arrays


def calibrate_hand_eye(world_H_gripper, cam_H_target, method: str = DEFAULT_METHOD) -> HandEye:
    """The camera–gripper transform ᶜH_G of an eye-in-hand camera.

    Parameters
    ----------
    world_H_gripper : array_like, shape (n, 4, 4)
        ᵂH_G at each station: gripper to world (the robot's base), translation in m;
        ``MIN_STATIONS`` to ``MAX_STATIONS`` of them.
    cam_H_target : array_like, shape (n, 4, 4)
        ᶜH_o at each station, in the same order: template to camera, translation in m
        (:func:`labkit.vision.estimate_pose`). The template stays put in the world.
    method : {"park", "tsai", "horaud", "andreff", "daniilidis"}
        OpenCV's method (:data:`METHODS`).

    Returns
    -------
    HandEye
        ᶜH_G (gripper to camera), the residuals of every motion pair and ᵂH_o.
        Residuals far above the poses' own noise mean that no rigid transform fits:
        a pose given in the wrong direction (ᴳH_W for ᵂH_G), stations out of order,
        or a template that moved.

    Raises
    ------
    TypeError
        If a pose does not hold real numbers, or ``method`` is not a string.
    ValueError
        If a pose is not a rigid 4×4 transform (the message names it) or its
        translation is beyond ±``labkit.vision.poses.MAX_DISTANCE``, the two hold
        different numbers of stations, fewer than ``MIN_STATIONS`` or more than
        ``MAX_STATIONS``, ``method`` is unknown, the gripper's motions are all smaller
        than :data:`MIN_ROTATION` or their axes spread less than
        :data:`MIN_AXIS_SPREAD`, or OpenCV's method finds no solution (Tsai's: fewer
        than two motions of :data:`TSAI_MIN_ANGLE`).
    """
    method = _checks.choice("method", method, tuple(METHODS))
    W, C = _inputs(world_H_gripper, cam_H_target)
    pairs, A, B = _motions(W, C)
    largest, spread = _spread(A)
    _check_motions(largest, spread)
    return _calibrate(W, C, pairs, A, B, method, largest, spread)


def compare_hand_eye(world_H_gripper, cam_H_target) -> HandEyeComparison:
    """Every method of :data:`METHODS` on the same stations.

    Parameters
    ----------
    world_H_gripper : array_like, shape (n, 4, 4)
        ᵂH_G at each station, m (:func:`calibrate_hand_eye`).
    cam_H_target : array_like, shape (n, 4, 4)
        ᶜH_o at each station, m.

    Returns
    -------
    HandEyeComparison
        Each method's :class:`HandEye`, or the reason it found none, and the method
        whose residuals are smallest; ``table()`` gives the numbers as columns.

    Raises
    ------
    TypeError, ValueError
        As :func:`calibrate_hand_eye` for the poses and their motions; ValueError if no
        method finds a solution.
    """
    W, C = _inputs(world_H_gripper, cam_H_target)
    pairs, A, B = _motions(W, C)
    largest, spread = _spread(A)
    _check_motions(largest, spread)
    results, failures = {}, {}
    for name in METHODS:
        try:
            results[name] = _calibrate(W, C, pairs, A, B, name, largest, spread)
        except ValueError as exc:
            failures[name] = str(exc)
    if not results:
        raise ValueError(f"no hand-eye method found a solution: {failures}")
    best = min(results, key=lambda name: (results[name].translation_rms, results[name].rotation_rms))
    return HandEyeComparison(results, failures, best)


def hand_eye_stations(rng: np.random.Generator, cam_H_gripper, world_H_target, n: int = 10, *,
                      distance: float = 0.25, max_angle: float = math.radians(30.0),
                      max_offset: float = 0.02) -> HandEyeStations:
    """Synthetic stations around a template: the camera faces it from a distance, turned
    about a random axis (uniform on the sphere) by up to ``max_angle`` each time.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.
    cam_H_gripper : array_like, shape (4, 4)
        ᶜH_G, the hand-eye transform to simulate, m.
    world_H_target : array_like, shape (4, 4)
        ᵂH_o, where the template is, m.
    n : int
        Stations, ``MIN_STATIONS`` to ``MAX_STATIONS``.
    distance : float
        Depth of the template's origin in the camera frame, m, in (0, 10].
    max_angle : float
        Largest rotation of the template from facing the camera, rad, at most
        :data:`MAX_STATION_ANGLE`.
    max_offset : float
        Largest offset of the template's origin across the image (``x`` and ``y``), m,
        at most ``distance``.

    Returns
    -------
    HandEyeStations
        ᵂH_G = ᵂH_o · (ᶜH_o)⁻¹ · ᶜH_G and the exact ᶜH_o at each station.

    Raises
    ------
    TypeError
        If ``rng`` is not a numpy Generator, a pose does not hold real numbers, ``n`` is
        not an integer or a size is not a real number.
    ValueError
        If a pose is not a rigid transform, a number is out of range, or the stations
        drawn would be refused by :func:`calibrate_hand_eye` (``max_angle`` too small).
    """
    _checks.instance("rng", rng, np.random.Generator, "a numpy.random.Generator")
    cam_H_gripper = as_transform("cam_H_gripper", cam_H_gripper)
    world_H_target = as_transform("world_H_target", world_H_target)
    n = _checks.integer("n", n, minimum=MIN_STATIONS, maximum=MAX_STATIONS, unit="stations")
    distance = _checks.number("distance", distance, minimum=0.0, strict=True, maximum=10.0, unit="m")
    max_angle = _checks.number("max_angle", max_angle, minimum=0.0, maximum=MAX_STATION_ANGLE, unit="rad")
    max_offset = _checks.number("max_offset", max_offset, minimum=0.0, maximum=distance, unit="m")
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turns = Rotation.from_rotvec(axes * rng.uniform(-max_angle, max_angle, size=(n, 1)))
    offsets = rng.uniform(-max_offset, max_offset, size=(n, 2))
    cam_H_target = np.array([transform(turns[k], [offsets[k, 0], offsets[k, 1], distance]) for k in range(n)])
    world_H_gripper = np.array([compose(world_H_target, inverse(c), cam_H_gripper) for c in cam_H_target])
    _check_motions(*_spread(_motions(world_H_gripper, cam_H_target)[1]))
    return HandEyeStations(*_read_only(world_H_gripper, cam_H_target))
