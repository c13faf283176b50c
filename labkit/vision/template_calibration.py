"""Template calibration (§2.2): the spots' positions P_wi from several views, by bundle
adjustment.

The pose estimate takes the template's spot positions P_wi as exactly known; the paper
asks that they "must be accurately known" and that "a template calibration procedure is
also needed" (§2.2). A printed template is never exactly nominal. From several views of
it, :func:`calibrate_template` estimates the spots' positions in the template's own
frame together with each view's pose ᶜH_o and, optionally, the camera's intrinsics, by
*bundle adjustment*: one least-squares fit of all of them to the pixel reprojection
error of every spot in every view, lens distortion included. The fit is
``scipy.optimize.least_squares`` (trust-region reflective), started from the nominal
positions and each view's pose from :func:`labkit.vision.estimate_pose`; its
finite-difference Jacobian is evaluated a group of columns at a time from the
problem's sparsity (``jac_sparsity``): a residual depends only on its own view's pose,
its own spot and the camera.

The gauge
---------
Views fix the spots only up to a *similarity*: shift, turn or scale the template frame,
every view's pose with it, and every image stays the same. The result is given in one
frame, chosen here: **the calibrated template laid as closely as possible over the
nominal one** — the similarity that best maps the calibrated spots ``p_i`` onto the
nominal ones ``q_i`` in least squares (Umeyama's fit) is the identity. To first order
in the displacements ``d_i = p_i - q_i``, that is:

* no net shift, ``Σ d_i = 0``: the spots' centroid is the nominal one;
* no net turn, ``Σ q_i × d_i = 0``;
* no net growth, ``Σ q_i · d_i = 0``: the template's size is the nominal one, on the
  average. A print scaled as a whole cannot be told from the images: measure one long
  distance on it with a rule if that matters.

With the spots held on the plane (``planar=True``) these are four conditions (the shift
along x and y, the turn about z, the scale); with relief seven, the shift along z and
the turns about x and y placing the spots' best-fitting plane on z = 0.

The fit itself holds two spots (and with relief a third's height) at their nominal
places, which takes the gauge's freedoms out of it; its result is then moved into the
gauge above by that best similarity. The standard deviations are the fit's
``σ² (JᵀJ)⁻¹`` (``J`` the Jacobian, ``σ²`` the residuals' sum of squares over the
redundancy: coordinates seen less unknowns), carried into the gauge: each displacement
``δ`` of the spots becomes ``P δ``, with the small similarity added that restores the
conditions (``P = I - G (D G)⁻¹ D``, ``G`` the similarity's displacements, ``D`` the
conditions' derivatives), then turned and scaled with the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

from labkit import _checks, geometry
from labkit.vision import _lens
from labkit.vision.calibration import _INTRINSIC_NAMES, MIN_PLANE_SPREAD, _plane_spread
from labkit.vision.camera import Camera
from labkit.vision.pose import estimate_pose
from labkit.vision.target import DotTarget

__all__ = ["TemplateCalibration", "calibrate_template", "MIN_VIEWS", "MAX_VIEWS", "MIN_POINTS",
           "MIN_SIGHTINGS", "MAX_UNKNOWNS", "LOSSES", "MIN_TILT_SPREAD", "RANK_TOLERANCE"]

#: Fewest views. Two views of a plane with a known camera fix its spots in principle
#: (each spot's two rays cross), but with no redundancy between the views to check
#: them and a two-fold ambiguity of the plane's homography; a third leaves both
#: behind, and is also what refining the intrinsics needs (Zhang: three planes).
MIN_VIEWS = 3
#: Most views taken at once: a bound on the work (the covariance is a dense matrix of
#: the unknowns, :data:`MAX_UNKNOWNS`).
MAX_VIEWS = 200
#: Fewest spots a view must show: a pose from the planar nominal template needs four
#: (:func:`labkit.vision.estimate_pose`).
MIN_POINTS = 4
#: Fewest views a spot must be seen in: a spot seen once is placed where its one ray
#: meets the plane, with nothing to check it (and off the plane not placed at all).
MIN_SIGHTINGS = 2
#: Most unknowns (6 per view, 2 or 3 per spot, the intrinsics): their dense normal
#: matrix, 3000², is 72 MB.
MAX_UNKNOWNS = 3000
#: scipy's robust losses (``least_squares``'s ``loss``): "linear" is plain least squares.
LOSSES = ("linear", "huber", "soft_l1", "cauchy", "arctan")
#: Smallest angle, rad, between the template's planes in two of the views: below it for
#: every pair the template's tilt cannot be told from its shape (one view seen again and
#: again); the intrinsic calibration's bound, :data:`labkit.vision.calibration.MIN_PLANE_SPREAD`.
MIN_TILT_SPREAD = MIN_PLANE_SPREAD
#: Smallest ratio of the least to the largest eigenvalue of the gauge-fixed normal
#: matrix (columns scaled to unit norm): below it the views do not determine the
#: unknowns (a finite-difference Jacobian resolves about 1e-8 of a column, 1e-16 squared).
RANK_TOLERANCE = 1e-12
# The fit's stopping rule: changes of the cost, the step and the gradient below 1e-12
# of their scale; exact points then fit to 1e-13 px, in about eight evaluations.
_TOLERANCE = 1e-12
_MAX_EVALUATIONS = 200
# Each step's linear least squares (lsmr) solved to 1e-12, not lsmr's 1e-6: with the
# intrinsics refined, the inexact steps crept along their weak directions (k1 to k3)
# and 200 evaluations did not converge, where 20 do; without them 6 do, not 25.
_LSMR = {"atol": 1e-12, "btol": 1e-12}
# Depth below which a point counts as at the camera, m: keeps a trial step that puts a
# spot behind the camera finite (the fit then rejects it).
_MIN_DEPTH = 1e-9
# Lens coefficients refined with the intrinsics: OpenCV's first five (k1, k2, p1, p2,
# k3); a rational model's k4 to k6 are held.
_REFINED_COEFFICIENTS = 5


@dataclass(frozen=True)
class TemplateCalibration:
    """A template calibration: the spots' positions, the views' poses, the fit's quality.

    Attributes
    ----------
    target : DotTarget
        The calibrated template: the estimated ``(x, y)`` of each spot, the nominal
        diameters. A DotTarget holds positions on its plane only: with relief
        (``planar=False``) the heights are in :attr:`positions`.
    positions : numpy.ndarray, shape (n, 3)
        The estimated spot positions P_wi in the template frame, m, in the target's
        order, in the gauge of the module docstring (z = 0 with ``planar=True``).
    std : numpy.ndarray, shape (n, 3)
        The standard deviation of each coordinate, m, in that gauge; z's is 0 when planar.
    poses : tuple of numpy.ndarray
        Each view's pose ᶜH_o, 4×4, translation in m, in the same gauge.
    camera : Camera
        The camera: refined with ``intrinsics=True``, else the one given.
    camera_std : dict
        The standard deviation of each intrinsic (``"fx"``, ``"fy"``, ``"cx"``,
        ``"cy"``: px; ``"k1"`` … ``"k3"``: dimensionless); 0 for one held.
    rms_before : float
        Root-mean-square reprojection distance over every spot seen, px, with the
        nominal positions, the given camera and each view's pose fitted to them.
    rms_after : float
        The same at the solution, px.
    view_errors : numpy.ndarray, shape (n_views,)
        Each view's rms reprojection distance at the solution, px.
    sigma : float
        The residuals' standard deviation per image coordinate, px (σ above).
    planar : bool
        Whether the spots were held on the plane z = 0.
    """

    target: DotTarget
    positions: np.ndarray
    std: np.ndarray
    poses: tuple
    camera: Camera
    camera_std: dict
    rms_before: float
    rms_after: float
    view_errors: np.ndarray
    sigma: float
    planar: bool


@dataclass(frozen=True)
class _Problem:
    """The fixed parts of the fit: who sees what, the starting rotations, the camera, and
    which spot coordinates the fit moves."""

    view: np.ndarray  # (m,) view of each observation
    spot: np.ndarray  # (m,) spot of each observation
    uv: np.ndarray  # (m, 2) observed image points, px
    R0: np.ndarray  # (V, 3, 3) starting rotations; the fit moves each by a rotation vector
    nominal: np.ndarray  # (n, 3) nominal positions, m: the held coordinates keep them
    free: np.ndarray  # (n, dim) bool: the coordinates the fit moves
    camera: Camera
    n_intrinsics: int  # 0, or 4 + the coefficients refined

    @property
    def n_views(self) -> int:
        return len(self.R0)

    @property
    def dim(self) -> int:
        return self.free.shape[1]


def _held(nominal: np.ndarray, dim: int) -> np.ndarray:
    """The coordinates held during the fit, to take the gauge's freedoms out of it.

    Two spots far apart are held (their shift, turn and distance fix the plane's
    similarity); with relief also a third's height, the spot farthest off their line
    (the turn about it). Every solution has a similar copy with these coordinates at
    their nominal values, so holding them loses nothing; the result is then moved into
    the gauge of the module docstring.
    """
    a = int(np.argmax(np.linalg.norm(nominal - nominal.mean(axis=0), axis=1)))
    b = int(np.argmax(np.linalg.norm(nominal - nominal[a], axis=1)))
    free = np.ones((len(nominal), dim), dtype=bool)
    free[[a, b]] = False
    if dim == 3:
        axis = (nominal[b] - nominal[a]) / np.linalg.norm(nominal[b] - nominal[a])
        off = nominal - nominal[a]
        free[int(np.argmax(np.linalg.norm(off - np.outer(off @ axis, axis), axis=1))), 2] = False
    return free


def _views(views, target: DotTarget) -> list:
    """Every view's points, (n, 2) px each, checked."""
    if isinstance(views, (str, bytes, np.ndarray)) or not hasattr(views, "__len__"):
        raise TypeError(f"views must be a list of point arrays, (n, 2) px each, got {type(views).__name__}")
    if not MIN_VIEWS <= len(views) <= MAX_VIEWS:
        raise ValueError(f"views must hold {MIN_VIEWS} to {MAX_VIEWS} views, got {len(views)}: each spot must be "
                         "seen from several directions, with views to spare to check them")
    return [_checks.points(f"views[{k}]", v, count=target.n, allow_nan=True) for k, v in enumerate(views)]


def _observations(points: list):
    """The (view, spot, uv) of every spot seen, after the counts are checked."""
    seen = np.array([np.isfinite(uv).all(axis=1) for uv in points])
    for k, row in enumerate(seen):
        if row.sum() < MIN_POINTS:
            raise ValueError(f"views[{k}] shows {int(row.sum())} spots; a view needs at least {MIN_POINTS} "
                             "(for its pose)")
    sightings = seen.sum(axis=0)
    if sightings.min() < MIN_SIGHTINGS:
        i = int(np.argmin(sightings))
        raise ValueError(f"spot {i} is seen in {int(sightings[i])} view(s); every spot must be seen in at least "
                         f"{MIN_SIGHTINGS} to be placed (drop it from the target, or add views that show it)")
    view, spot = np.nonzero(seen)
    uv = np.array([points[k][i] for k, i in zip(view, spot)])
    return view, spot, uv


def _start(points: list, target: DotTarget, camera: Camera) -> list:
    """Each view's pose on the nominal template."""
    poses = []
    for k, uv in enumerate(points):
        try:
            poses.append(estimate_pose(uv, target, camera))
        except ValueError as exc:  # the spots it shows lie on a line, say
            raise ValueError(f"views[{k}]: no pose on the nominal template: {exc}") from None
    return poses


def _intrinsics(camera: Camera) -> np.ndarray:
    """fx, fy, cx, cy and the lens coefficients refined, as one vector."""
    return np.array([camera.fx, camera.fy, camera.cx, camera.cy, *camera.dist[:_REFINED_COEFFICIENTS]])


def _unpack(x: np.ndarray, problem: _Problem):
    """Rotations (V, 3, 3), translations (V, 3), spots (n, 3), the intrinsics vector."""
    V, n_free = problem.n_views, int(problem.free.sum())
    pose = x[: 6 * V].reshape(V, 6)
    R = Rotation.from_rotvec(pose[:, :3]).as_matrix() @ problem.R0
    spots = problem.nominal.copy()
    spots[:, : problem.dim][problem.free] = x[6 * V: 6 * V + n_free]
    intrinsics = x[6 * V + n_free:] if problem.n_intrinsics else _intrinsics(problem.camera)
    return R, pose[:, 3:], spots, intrinsics


def _residuals(x: np.ndarray, problem: _Problem) -> np.ndarray:
    """Projected minus observed image points, px, (u, v) of each observation in turn."""
    R, t, spots, f = _unpack(x, problem)
    Pc = np.einsum("kij,kj->ki", R[problem.view], spots[problem.spot]) + t[problem.view]
    xy = np.ascontiguousarray(Pc[:, :2] / np.maximum(Pc[:, 2:], _MIN_DEPTH))
    coefficients = _lens.coefficients(problem.camera.dist)
    coefficients[: len(f) - 4] = f[4:]
    xy = _lens.distort(xy, coefficients)
    uv = xy * f[:2] + f[2:4]
    return (uv - problem.uv).ravel()


def _sparsity(problem: _Problem, size: int) -> lil_matrix:
    """Which unknowns each residual depends on: its view's pose, its spot, the camera."""
    m, V = len(problem.view), problem.n_views
    column = np.full(problem.free.shape, -1)  # each free spot coordinate's column
    column[problem.free] = 6 * V + np.arange(int(problem.free.sum()))
    S = lil_matrix((2 * m, size), dtype=np.int8)
    rows = np.arange(m)
    for axis in range(2):
        r = 2 * rows + axis
        for j in range(6):
            S[r, 6 * problem.view + j] = 1
        for j in range(problem.dim):
            c = column[problem.spot, j]
            S[r[c >= 0], c[c >= 0]] = 1
        for j in range(problem.n_intrinsics):
            S[r, size - problem.n_intrinsics + j] = 1
    return S


def _similarity(p: np.ndarray, q: np.ndarray):
    """``s, R, t`` with ``s R p + t`` closest to ``q`` in least squares (Umeyama)."""
    pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
    rotation, _ = Rotation.align_vectors(qc, pc)
    R = rotation.as_matrix()
    s = float(np.sum(qc * (pc @ R.T)) / np.sum(pc * pc))
    return s, R, q.mean(axis=0) - s * R @ p.mean(axis=0)


def _gauge_matrices(p: np.ndarray, q: np.ndarray, dim: int):
    """The gauge's freedoms and conditions, to first order, for spots ``p`` and nominal ``q``.

    ``G`` (n dim, g): the spot displacements of a small shift, turn and growth
    (``t``, ``ω × p_i``, ``λ p_i``). ``D`` (g, n dim): the derivatives by ``p_i`` of the
    conditions, the gradient of ``Σ |S(p_i) - q_i|²`` over the similarities S at the
    identity (shift ``Σ (p_i - q_i)``, turn ``Σ q_i × p_i``, growth
    ``Σ p_i · (p_i - q_i)``): ``I``, ``[q_i]×`` and ``2 p_i - q_i``.
    """
    keep = [0, 1, 5, 6] if dim == 2 else list(range(7))  # in the plane: x, y, the turn about z, growth
    G, D = [], []
    for pi, qi in zip(p, q):
        G.append(np.hstack([np.eye(3), -_skew(pi), pi[:, None]])[:dim, keep])
        D.append(np.vstack([np.eye(3), _skew(qi), 2 * pi - qi])[keep, :dim])
    return np.vstack(G), np.hstack(D)


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]×``: ``[v]× w = v × w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _covariance(J, cost: float, problem: _Problem, G: np.ndarray, D: np.ndarray, redundancy: int):
    """σ, the spots' covariance in the gauge (n dim square) and the intrinsics'."""
    M = J.T @ J
    scale = np.sqrt(np.diag(M))
    eigen = np.linalg.eigvalsh(M / np.outer(scale, scale))
    if not eigen[0] > RANK_TOLERANCE * eigen[-1]:
        raise ValueError("views: they do not determine the spots' positions (the fit's normal matrix is singular, "
                         f"eigenvalue ratio {max(eigen[0], 0.0) / eigen[-1]:.1e}): view the template from "
                         "directions further apart, tilted differently")
    # least_squares' cost is half the sum of squares (of the robust loss, outliers bounded).
    sigma2 = 2 * float(cost) / redundancy
    C = sigma2 * np.linalg.inv(M)
    V6, k = 6 * problem.n_views, problem.n_intrinsics
    free = np.flatnonzero(problem.free.ravel())
    C_held = np.zeros((problem.free.size, problem.free.size))
    C_held[np.ix_(free, free)] = C[V6: V6 + len(free), V6: V6 + len(free)]
    # From the held coordinates' gauge to the stated one: each displacement plus the
    # similarity that restores the conditions, P = I - G (D G)⁻¹ D.
    P = np.eye(len(G)) - G @ np.linalg.solve(D @ G, D)
    return np.sqrt(sigma2), P @ C_held @ P.T, C[len(C) - k:, len(C) - k:]


def _rms(r: np.ndarray) -> float:
    """The rms distance, px, of residuals given as (u, v) pairs."""
    return float(np.sqrt(np.sum(r * r) / (r.size / 2))) if r.size else 0.0


def _options(camera, target, intrinsics, planar, loss, loss_scale):
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    if target.n < MIN_POINTS:
        raise ValueError(f"target must have at least {MIN_POINTS} spots to calibrate, got {target.n}")
    return (_checks.flag("intrinsics", intrinsics), _checks.flag("planar", planar),
            _checks.choice("loss", loss, LOSSES),
            _checks.number("loss_scale", loss_scale, minimum=0.0, strict=True, maximum=1e6, unit="px"))


def _check_spread(poses: list) -> None:
    """Refuse views whose template planes are all nearly parallel."""
    spread = _plane_spread(poses)
    if spread < MIN_TILT_SPREAD:
        raise ValueError(f"views: the template's planes are all within {np.degrees(spread):.1f} deg of parallel "
                         f"(less than {np.degrees(MIN_TILT_SPREAD):.0f} deg apart); its tilt cannot be told from "
                         "its shape: tilt the template differently between views")


def _problem(points, target, camera, intrinsics, planar):
    """The fit's fixed parts, its starting vector and its redundancy."""
    view, spot, uv = _observations(points)
    poses = _start(points, target, camera)
    _check_spread(poses)
    dim = 2 if planar else 3
    nominal = target.centres()
    free = _held(nominal, dim)
    problem = _Problem(view, spot, uv, np.array([H[:3, :3] for H in poses]), nominal, free, camera,
                       len(_intrinsics(camera)) if intrinsics else 0)
    x0 = np.concatenate([np.concatenate([np.zeros((len(poses), 3)), [H[:3, 3] for H in poses]], axis=1).ravel(),
                         nominal[:, :dim][free], _intrinsics(camera) if intrinsics else []])
    _checks.work("calibrate_template", len(x0), MAX_UNKNOWNS, "unknowns", "use fewer views")
    redundancy = 2 * len(view) - len(x0)
    if redundancy <= 0:
        raise ValueError(f"views: {len(view)} spots seen give {2 * len(view)} image coordinates, not more than the "
                         f"{len(x0)} unknowns; add views, or hold the intrinsics")
    return problem, x0, redundancy


def _camera(camera: Camera, f: np.ndarray) -> Camera:
    dist = list(camera.dist)
    dist[: len(f) - 4] = f[4:]
    return Camera(f[0], f[1], f[2], f[3], camera.width, camera.height, tuple(dist))


def calibrate_template(views, target, camera, *, intrinsics: bool = False, planar: bool = True,
                       loss: str = "linear", loss_scale: float = 1.0) -> TemplateCalibration:
    """Calibrate a template's spot positions from several views of it (bundle adjustment).

    Parameters
    ----------
    views : list of array_like
        Each view's image points, (n, 2) px, in the target's order; a row of NaN for a
        spot not seen. The same spot must carry the same number in every view (a
        target that looks the same turned may be numbered differently by detection:
        the rms shows it). :data:`MIN_VIEWS` to :data:`MAX_VIEWS` views.
    target : DotTarget
        The nominal template: the starting positions, and the gauge (module docstring).
    camera : Camera
        The camera, lens distortion included; the starting intrinsics with
        ``intrinsics=True``.
    intrinsics : bool
        Refine the camera too: fx, fy, cx, cy and OpenCV's first five lens
        coefficients (as many as the camera has).
    planar : bool
        Hold the spots on the plane z = 0 (True), or estimate their heights too.
    loss : {"linear", "huber", "soft_l1", "cauchy", "arctan"}
        scipy's loss on the residuals: "linear" is least squares, the others give
        less weight to outliers (the deviations are then approximate). "soft_l1" is
        the smooth one; the kink in "huber"'s curvature slows the fit.
    loss_scale : float
        Residual beyond which a robust loss counts a point as an outlier, px.

    Returns
    -------
    TemplateCalibration

    Raises
    ------
    TypeError
        If ``views`` is not a list of arrays or holds other than numbers, ``target`` or
        ``camera`` is not labkit's, ``intrinsics`` or ``planar`` is not a bool,
        ``loss`` not a string or ``loss_scale`` not a number.
    ValueError
        If there are fewer than :data:`MIN_VIEWS` views or more than ``MAX_VIEWS``, a
        view is not one row per spot or shows fewer than :data:`MIN_POINTS` spots (or
        none on a line), a spot is seen in fewer than :data:`MIN_SIGHTINGS` views, the
        target has fewer than ``MIN_POINTS`` spots, the unknowns are more than
        :data:`MAX_UNKNOWNS` or not fewer than the coordinates seen, the views do not
        determine them (all from one direction, say), ``loss`` is unknown or
        ``loss_scale`` not positive.
    """
    intrinsics, planar, loss, loss_scale = _options(camera, target, intrinsics, planar, loss, loss_scale)
    points = _views(views, target)
    problem, x0, redundancy = _problem(points, target, camera, intrinsics, planar)
    fit = least_squares(_residuals, x0, jac_sparsity=_sparsity(problem, len(x0)), method="trf", x_scale="jac",
                        loss=loss, f_scale=loss_scale, ftol=_TOLERANCE, xtol=_TOLERANCE, gtol=_TOLERANCE,
                        max_nfev=_MAX_EVALUATIONS, args=(problem,), tr_options=_LSMR)
    return _result(fit, problem, x0, redundancy, target, intrinsics)


def _result(fit, problem: _Problem, x0: np.ndarray, redundancy: int, target: DotTarget,
            intrinsics: bool) -> TemplateCalibration:
    """The fit's solution moved into the gauge, with its deviations."""
    R, t, spots, f = _unpack(fit.x, problem)
    s, Rg, tg = _similarity(spots, problem.nominal)
    # The deviations are taken where the fit ended, the gauge's conditions stated against
    # the nominal spots carried back there; the similarity then carries both over.
    G, D = _gauge_matrices(spots, (problem.nominal - tg) @ Rg / s, problem.dim)
    J = fit.jac.toarray() if hasattr(fit.jac, "toarray") else fit.jac
    sigma, C, C_camera = _covariance(J, fit.cost, problem, G, D, redundancy)
    n, d = target.n, problem.dim
    T = np.kron(np.eye(n), s * Rg[:d, :d])
    std = np.zeros((n, 3))
    std[:, :d] = np.sqrt(np.clip(np.diag(T @ C @ T.T), 0.0, None)).reshape(n, d)
    positions = spots @ (s * Rg).T + tg
    if d == 2:
        positions[:, 2] = 0.0  # the turn is about z: zero but for rounding
    poses = tuple(geometry.transform(Rk @ Rg.T, s * tk - Rk @ Rg.T @ tg) for Rk, tk in zip(R, t))
    r = _residuals(fit.x, problem).reshape(-1, 2)
    view_errors = np.array([_rms(r[problem.view == k]) for k in range(problem.n_views)])
    camera_std = dict.fromkeys(_INTRINSIC_NAMES, 0.0)
    camera_std.update(zip(_INTRINSIC_NAMES, np.sqrt(np.clip(np.diag(C_camera), 0.0, None)).tolist()))
    camera = _camera(problem.camera, f) if intrinsics else problem.camera
    return TemplateCalibration(DotTarget(positions[:, :2], target.diameters), positions, std, poses, camera,
                               camera_std, _rms(_residuals(x0, problem)), _rms(r), view_errors, sigma, d == 2)
