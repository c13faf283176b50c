"""Template calibration: synthetic views of a 5×5 grid printed off its nominal positions
(0.3 mm in the plane, 0.1 mm out of it), seen through a distorting lens; the spots
recovered, compared with the truth put in the same gauge by a similarity fit written
here (Umeyama's, by SVD); the reported deviations held to the actual errors; inputs that
cannot determine a template refused."""

import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, DotTarget, TemplateCalibration, calibrate_template, random_target_pose

CAMERA = Camera.pal(dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
GRID = DotGrid()
NOMINAL = GRID.centres()
#: Image noise of the synthetic points, px per coordinate; half of it for the fit with
#: relief, whose heights are three times less sure than the positions in the plane.
NOISE = 0.1
#: How far the synthetic print is off the nominal positions, m: in the plane, out of it.
PRINT_ERROR = 3e-4
RELIEF = 1e-4


def _umeyama(p, q):
    """s, R, t minimising Σ |s R p_i + t - q_i|² (Umeyama 1991, by SVD)."""
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - mp, q - mq
    U, S, Vt = np.linalg.svd(qc.T @ pc / len(p))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / (pc ** 2).sum(axis=1).mean()
    return s, R, mq - s * R @ mp


def _in_gauge(true):
    """The true positions laid as closely as possible over the nominal ones."""
    s, R, t = _umeyama(true, NOMINAL)
    return s * true @ R.T + t


def _synthetic(seed, views=12, relief=0.0, noise=NOISE, camera=CAMERA):
    """True positions, true poses and the views' image points (NaN for hidden spots)."""
    rng = np.random.default_rng(seed)
    true = NOMINAL.copy()
    true[:, :2] += rng.normal(0.0, PRINT_ERROR, (GRID.n, 2))
    true[:, 2] += rng.normal(0.0, relief, GRID.n)
    poses = [random_target_pose(rng, 0.5, np.radians(40), 0.05) for _ in range(views)]
    points = [camera.project_object(true, H) + rng.normal(0.0, noise, (GRID.n, 2)) for H in poses]
    for k in range(0, views, 3):  # a few spots missing here and there, as a tracker loses them
        points[k][rng.choice(GRID.n, 2, replace=False)] = np.nan
    return true, poses, points


@pytest.fixture(scope="module")
def planar():
    true, _, points = _synthetic(0)
    return _in_gauge(true), calibrate_template(points, GRID, CAMERA), points, NOISE


@pytest.fixture(scope="module")
def relief():
    true, _, points = _synthetic(1, relief=RELIEF, noise=NOISE / 2)
    return _in_gauge(true), calibrate_template(points, GRID, CAMERA, planar=False), points, NOISE / 2


def _errors(truth, result, dim):
    return (result.positions - truth)[:, :dim]


@pytest.mark.parametrize("case, dim", [("planar", 2), ("relief", 3)])
def test_positions_are_recovered_within_a_tenth_of_a_millimetre(case, dim, request):
    truth, result, _, _ = request.getfixturevalue(case)
    assert isinstance(result, TemplateCalibration)
    error = np.linalg.norm(result.positions - truth, axis=1)
    nominal = np.linalg.norm(NOMINAL - truth, axis=1)
    assert error.max() < 1e-4
    assert np.sqrt(np.mean(error ** 2)) < np.sqrt(np.mean(nominal ** 2)) / 5
    if dim == 2:
        assert np.all(result.positions[:, 2] == 0.0) and np.all(result.std[:, 2] == 0.0)


def test_heights_are_seen(relief):
    truth, result, _, _ = relief
    # The heights (0.1 mm rms) are measured, not left at the nominal plane.
    assert np.corrcoef(truth[:, 2], result.positions[:, 2])[0, 1] > 0.7
    assert np.abs(result.positions[:, 2] - truth[:, 2]).max() < 1e-4


@pytest.mark.parametrize("case, dim", [("planar", 2), ("relief", 3)])
def test_deviations_match_the_errors(case, dim, request):
    truth, result, _, _ = request.getfixturevalue(case)
    normalised = _errors(truth, result, dim) / result.std[:, :dim]
    assert 0.5 < np.sqrt(np.mean(normalised ** 2)) < 2.0
    # The noise over a dozen views: 0.1 px, at 960 px per 0.5 m, is 52 µm in one view.
    assert np.all((result.std[:, :2] > 2e-6) & (result.std[:, :2] < 5e-5))


@pytest.mark.parametrize("case", ["planar", "relief"])
def test_reprojection_error_drops_to_the_noise(case, request):
    _, result, points, noise = request.getfixturevalue(case)
    seen = sum(int(np.isfinite(p).all(axis=1).sum()) for p in points)
    unknowns = 6 * len(points) + (2 if case == "planar" else 3) * GRID.n - (4 if case == "planar" else 7)
    expected = noise * np.sqrt(2) * np.sqrt(1 - unknowns / (2 * seen))
    assert result.rms_before > 3 * result.rms_after
    assert result.rms_after == pytest.approx(expected, rel=0.15)
    assert result.sigma == pytest.approx(noise, rel=0.15)
    assert result.view_errors.shape == (len(points),) and result.view_errors.max() < 2 * noise


def test_poses_reproject_the_calibrated_spots(planar):
    _, result, points, _ = planar
    for H, uv in zip(result.poses, points):
        seen = np.isfinite(uv).all(axis=1)
        error = np.linalg.norm(CAMERA.project_object(result.positions, H)[seen] - uv[seen], axis=1)
        assert error.max() < 5 * NOISE


def test_the_calibrated_target_is_a_dot_target(planar):
    _, result, _, _ = planar
    assert type(result.target) is DotTarget
    np.testing.assert_array_equal(result.target.positions, result.positions[:, :2])
    np.testing.assert_array_equal(result.target.diameters, GRID.diameters)
    assert result.camera == CAMERA and all(v == 0.0 for v in result.camera_std.values())


@pytest.mark.parametrize("planar_fit, relief", [(True, 0.0), (False, RELIEF)])
def test_exact_points_give_exact_positions(planar_fit, relief):
    true, poses, points = _synthetic(2, views=8, relief=relief, noise=0.0)
    result = calibrate_template(points, GRID, CAMERA, planar=planar_fit)
    np.testing.assert_allclose(result.positions, _in_gauge(true), rtol=0, atol=1e-6)
    assert result.rms_after < 1e-6
    # The poses are the true ones carried into the gauge: ᶜH_o S⁻¹, the camera frame scaled by s.
    s, R, t = _umeyama(true, NOMINAL)
    for H, H_true in zip(result.poses, poses):
        np.testing.assert_allclose(H[:3, :3], H_true[:3, :3] @ R.T, atol=1e-6)
        np.testing.assert_allclose(H[:3, 3], s * H_true[:3, 3] - H_true[:3, :3] @ R.T @ t, atol=1e-6)


def test_intrinsics_are_refined_from_exact_points():
    true, _, points = _synthetic(3, views=10, relief=RELIEF, noise=0.0)
    start = Camera(CAMERA.fx * 1.01, CAMERA.fy * 0.99, CAMERA.cx + 4, CAMERA.cy - 3, dist=(-0.15, 0.0, 0, 0, 0))
    result = calibrate_template(points, GRID, start, planar=False, intrinsics=True)
    np.testing.assert_allclose(result.positions, _in_gauge(true), rtol=0, atol=1e-6)
    np.testing.assert_allclose([result.camera.fx, result.camera.fy, result.camera.cx, result.camera.cy],
                               [CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy], atol=1e-4)
    np.testing.assert_allclose(result.camera.dist, CAMERA.dist, atol=1e-6)


def test_intrinsics_are_refined_from_noisy_points():
    true, _, points = _synthetic(4)
    start = Camera(CAMERA.fx * 1.01, CAMERA.fy * 1.01, CAMERA.cx + 4, CAMERA.cy - 3, dist=(-0.15, 0.0, 0, 0, 0))
    result = calibrate_template(points, GRID, start, intrinsics=True)
    assert np.abs(result.positions - _in_gauge(true)).max() < 1e-4
    for name in ("fx", "fy", "cx", "cy", "k1"):
        error = getattr(result.camera, name) - getattr(CAMERA, name) if name != "k1" \
            else result.camera.dist[0] - CAMERA.dist[0]
        assert abs(error) < 4 * result.camera_std[name], name
    assert result.rms_after < 1.5 * NOISE < result.rms_before


def test_a_robust_loss_resists_an_outlier():
    true, _, points = _synthetic(5)
    points = [p.copy() for p in points]
    points[1][12] += [6.0, -4.0]  # one point 7 px off
    truth = _in_gauge(true)
    plain = calibrate_template(points, GRID, CAMERA)
    robust = calibrate_template(points, GRID, CAMERA, loss="soft_l1", loss_scale=0.3)
    assert np.linalg.norm(plain.positions[12] - truth[12]) > 1e-4
    assert np.abs(robust.positions - truth).max() < 1e-4


def test_too_few_views_are_refused(planar):
    _, _, points, _ = planar
    with pytest.raises(ValueError, match=r"views must hold 3 to 200 views, got 2"):
        calibrate_template(points[:2], GRID, CAMERA)


def test_a_spot_seen_once_is_refused(planar):
    _, _, points, _ = planar
    hidden = [p.copy() for p in points]
    for p in hidden[1:]:
        p[7] = np.nan
    with pytest.raises(ValueError, match=r"spot 7 is seen in 1 view\(s\); every spot must be seen in at least 2"):
        calibrate_template(hidden, GRID, CAMERA)


def test_a_view_with_too_few_spots_is_refused(planar):
    _, _, points, _ = planar
    sparse = [p.copy() for p in points]
    sparse[2][3:] = np.nan
    with pytest.raises(ValueError, match=r"views\[2\] shows 3 spots; a view needs at least 4"):
        calibrate_template(sparse, GRID, CAMERA)


def test_mismatched_lengths_are_refused(planar):
    _, _, points, _ = planar
    with pytest.raises(ValueError, match=r"views\[0\] must have shape \(25, 2\), got \(24, 2\)"):
        calibrate_template([points[0][:24]] + points[1:], GRID, CAMERA)
    with pytest.raises(ValueError, match=r"views\[0\] must have shape \(16, 2\), got \(25, 2\)"):
        calibrate_template(points, DotGrid(4, 4), CAMERA)


def test_views_from_one_direction_are_refused():
    rng = np.random.default_rng(6)
    H = random_target_pose(rng, 0.5, np.radians(30), 0.02)
    points = [CAMERA.project_object(NOMINAL, H) + rng.normal(0.0, NOISE, (GRID.n, 2)) for _ in range(4)]
    with pytest.raises(ValueError, match=r"views: the template's planes are all within 0.4 deg of parallel \(less than 5 deg apart\)"):
        calibrate_template(points, GRID, CAMERA)


def test_more_unknowns_than_coordinates_are_refused():
    rng = np.random.default_rng(7)
    target = DotGrid(2, 2)
    points = [CAMERA.project_object(target.centres(), random_target_pose(rng, 0.5, 0.5)) for _ in range(3)]
    with pytest.raises(ValueError, match=r"give 24 image coordinates, not more than the 31 unknowns"):
        calibrate_template(points, target, CAMERA, intrinsics=True)


@pytest.mark.parametrize("kwargs, match", [
    (dict(views="views"), r"views must be a list of point arrays"),
    (dict(target=NOMINAL), r"target must be a labkit.vision.DotTarget"),
    (dict(camera=CAMERA.K), r"camera must be a labkit.vision.Camera"),
    (dict(planar=1), r"planar must be True or False"),
    (dict(intrinsics="yes"), r"intrinsics must be True or False"),
    (dict(loss=2), r"loss must be"),
    (dict(loss_scale="1px"), r"loss_scale must be a number in px"),
])
def test_wrong_types_are_refused(planar, kwargs, match):
    _, _, points, _ = planar
    arguments = dict(views=points, target=GRID, camera=CAMERA) | kwargs
    with pytest.raises(TypeError, match=match):
        calibrate_template(**arguments)


@pytest.mark.parametrize("kwargs, match", [
    (dict(loss="l2"), r"loss must be one of"),
    (dict(loss_scale=0.0), r"loss_scale must be > 0 px"),
    (dict(target=DotTarget([[0.0, 0.0], [0.05, 0.0], [0.0, 0.05]])), r"target must have at least 4 spots"),
])
def test_wrong_values_are_refused(planar, kwargs, match):
    _, _, points, _ = planar
    arguments = dict(views=points, target=GRID, camera=CAMERA) | kwargs
    with pytest.raises(ValueError, match=match):
        calibrate_template(**arguments)
