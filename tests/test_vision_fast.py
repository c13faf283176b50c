"""The compiled detection path gives the numpy/OpenCV reference's answers."""

import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, GridNotFound, _fast, detect_grid, detect_spots, random_target_pose, render
from labkit.vision import spots as spots_module

CAM = Camera.pal()
GRID = DotGrid()


def _frames(seed, n, **kw):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pose = random_target_pose(rng, rng.uniform(0.4, 0.8), np.radians(50), 0.04)
        out.append(render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8, **kw).image)
    return out


def _both(fn, *args, **kw):
    """``fn`` with the kernels, then without; an exception counts as the answer."""
    answers = []
    for enabled in (True, False):
        _fast.ENABLED = enabled
        try:
            answers.append(fn(*args, **kw))
        except GridNotFound as exc:
            answers.append(str(exc))
        finally:
            _fast.ENABLED = True
    return answers


def _sorted(spots):
    return spots.take(np.lexsort(spots.centroids.T))


@pytest.mark.parametrize("kw", [{}, {"polarity": "bright"}, {"downsample": 2}, {"downsample": 8},
                                {"threshold": "global"}])
def test_spots_are_the_reference_spots(kw):
    for image in _frames(3, 12, polarity=kw.get("polarity", "dark")):
        fast, ref = (_sorted(s) for s in _both(detect_spots, image, **kw))
        assert len(fast) == len(ref)
        # The same sums in float32, added in another order: the last bits differ, and
        # rarely a disc radius picked by a ceil (a thousandth of a pixel).
        np.testing.assert_allclose(fast.centroids, ref.centroids, atol=1e-3)
        for name in ("areas", "roundness", "contrast", "semi_axis"):
            np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=1e-2)
        # (The major axis of a round spot has no direction to speak of.)
        oval = ref.roundness < 0.9
        np.testing.assert_allclose(fast.angle[oval], ref.angle[oval], atol=1e-2)
        assert (fast.at_border, fast.image_contrast, fast.threshold) == (ref.at_border, ref.image_contrast,
                                                                         ref.threshold)


def test_grids_and_failures_are_the_reference_ones():
    images = _frames(4, 30)
    # Odd sizes, a spot cut by the border, a hidden spot, a blank image.
    images += [images[0][3:-5, 1:-2], images[1][:, 40:], images[2].copy(), np.full((576, 768), 200, np.uint8)]
    cv = np.rint(detect_grid(images[2])[7]).astype(int)
    images[-2][cv[1] - 12:cv[1] + 13, cv[0] - 12:cv[0] + 13] = 200
    found = 0
    for image in images:
        fast, ref = _both(detect_grid, image)
        if isinstance(ref, str):
            assert fast == ref
        else:
            found += 1
            np.testing.assert_allclose(fast, ref, atol=1e-3)
    assert found >= 25


def test_the_usual_frame_takes_the_compiled_path(monkeypatch):
    from labkit.bench.vision import frames

    calls = []
    reference = spots_module.reference_blobs
    monkeypatch.setattr(spots_module, "reference_blobs", lambda *a: calls.append(1) or reference(*a))
    for image in frames(5):
        detect_grid(image)
    assert not calls


@pytest.mark.parametrize("halvings", [0, 1, 2, 3, 4])
def test_the_compiled_shrink_is_the_reference_bit_for_bit(halvings):
    f = 1 << halvings
    image = np.random.default_rng(halvings).integers(0, 256, (581, 771), dtype=np.uint8)
    cut = image[: 576 - 576 % f, : 768 - 768 % f]  # a view into a wider image
    small, row_lo, row_hi = _fast.shrink(cut, halvings)
    np.testing.assert_array_equal(small, spots_module.shrink(cut, f))
    np.testing.assert_array_equal(row_lo, small.min(axis=1))
    np.testing.assert_array_equal(row_hi, small.max(axis=1))


def test_the_shrink_averages_the_middle_rows_of_each_block_rounding_half_up():
    image = np.zeros((8, 8), np.uint8)
    image[1:3, :4] = [[10, 10, 10, 10], [10, 10, 10, 11]]  # mean 10.125
    image[1:3, 4:] = [[10, 10, 10, 10], [11, 11, 11, 11]]  # mean 10.5: rounds up
    image[[0, 3], :] = 255  # the rows outside the middle half of a block of 4
    image[4:] = 7
    np.testing.assert_array_equal(spots_module.shrink(image, 4), [[10, 11], [7, 7]])


def test_a_frame_that_is_not_the_usual_grid_is_not_detected_twice(monkeypatch):
    from labkit.bench.vision import frames
    from labkit.vision import grid as grid_module

    image = frames(1)[0].copy()
    image[:, 380:] = 200  # half the grid gone: the compiled ordering fails
    calls = []
    for second_detection in ("first_stage", "grid_spots"):
        monkeypatch.setattr(grid_module, second_detection, lambda *a, **k: calls.append(1))
    with pytest.raises(GridNotFound, match="spots"):
        detect_grid(image)
    assert not calls


# --- the crowded spots' elliptical moments -------------------------------------------


def _ellipse_reference(image, centre, semi_major, semi_minor, angle, dark=True):
    """The elliptical-disc moments in plain numpy, written independently of the kernel
    (least squares by ``lstsq``, the first look's covariance by ``np.cov``):
    ``(u, v, mass, uu, vv, uv)``, or None where the kernel must say there is no spot."""
    from labkit.vision.moments import PLATEAU, RING

    height, width = image.shape
    cu, cv = int(round(centre[0])), int(round(centre[1]))
    h = int(np.ceil(semi_major + RING))
    c, s = np.cos(angle), np.sin(angle)
    eu = np.sqrt((semi_major * c) ** 2 + (semi_minor * s) ** 2)
    ev = np.sqrt((semi_major * s) ** 2 + (semi_minor * c) ** 2)
    if cu - eu < 0 or cv - ev < 0 or cu + eu > width - 1 or cv + ev > height - 1:
        return None
    u0, u1 = max(cu - h, 0), min(cu + h, width - 1)
    v0, v1 = max(cv - h, 0), min(cv + h, height - 1)
    win = image[v0:v1 + 1, u0:u1 + 1].astype(np.float64)
    y, x = np.mgrid[v0 - cv:v1 - cv + 1, u0 - cu:u1 - cu + 1].astype(np.float64)
    xr, yr = x * c + y * s, -x * s + y * c
    disc = (xr / semi_major) ** 2 + (yr / semi_minor) ** 2 <= 1
    ring = ~disc & ((xr / (semi_major + RING)) ** 2 + (yr / (semi_minor + RING)) ** 2 <= 1)
    A = np.stack([np.ones(ring.sum()), x[ring], y[ring]], axis=1)
    coef, *_ = np.linalg.lstsq(A, win[ring], rcond=None)
    xd, yd = x[disc], y[disc]
    plane = coef[0] + coef[1] * xd + coef[2] * yd
    sign = 1.0 if dark else -1.0
    pix = win[disc]
    w = sign * (plane - pix) * (coef[0] / plane)
    m0 = w.sum()
    mu = np.cov(np.stack([xd, yd]), aweights=np.maximum(w, 1e-9)) if m0 > 0 else np.eye(2)
    area = 4 * np.pi * np.sqrt(max(np.linalg.det(mu), 0.0))
    level = coef[0] - sign * PLATEAU * m0 / area
    w = sign * (plane - (np.maximum(pix, level) if dark else np.minimum(pix, level))) * (coef[0] / plane)
    m0 = w.sum()
    if m0 <= 0:
        return None
    dx, dy = (w * xd).sum() / m0, (w * yd).sum() / m0
    return (cu + dx, cv + dy, m0, (w * (xd - dx) ** 2).sum() / m0, (w * (yd - dy) ** 2).sum() / m0,
            (w * (xd - dx) * (yd - dy)).sum() / m0)


def _compare_ellipses(image, spots, dark, rng):
    """Kernel and reference over each spot's ellipse, and over ellipses a little off it."""
    from labkit.vision import moments

    compared = 0
    for k in range(len(spots)):
        a = spots.semi_axis[k]
        b = max(a * spots.roundness[k], 1.0)
        for j in range(3):
            centre = spots.centroids[k] + (rng.uniform(-1.5, 1.5, 2) if j else 0.0)
            grow = (1.0, 1.0) if j == 0 else rng.uniform(0.7, 1.5, 2)
            args = (centre, a * grow[0] + 1.0, b * grow[1] + 1.0, spots.angle[k] + (rng.normal(0, 0.3) if j else 0))
            ref = _ellipse_reference(image, *args, dark=dark)
            got = moments.ellipse_moments(image, *args, dark=dark)
            assert (got is None) == (ref is None), (k, args)
            if ref is None:
                continue
            compared += 1
            np.testing.assert_allclose(got.centroids[0], ref[:2], rtol=0, atol=1e-9)
            np.testing.assert_allclose(got.mass[0], ref[2], rtol=1e-9)
            np.testing.assert_allclose(got.cov[0], ref[3:], rtol=0, atol=1e-9 * max(1.0, abs(ref[3]) + abs(ref[4])))
    return compared


@pytest.mark.parametrize("polarity", ["dark", "bright"])
def test_ellipse_moments_are_the_numpy_reference_on_rendered_spots(polarity):
    rng = np.random.default_rng(11)
    compared = 0
    for distance in (0.5, 1.2):
        pose = random_target_pose(rng, distance, np.radians(60), 0.04)
        image = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8, polarity=polarity,
                       illumination=(0.2, -0.1)).image
        spots = detect_spots(image, polarity)
        assert len(spots) >= 20
        compared += _compare_ellipses(image, spots, polarity == "dark", rng)
    assert compared >= 100


def test_ellipse_moments_are_the_numpy_reference_on_real_crops():
    import cv2

    import labkit

    try:
        folder = labkit.data_path("visp-images", "calibration")
    except FileNotFoundError as exc:
        pytest.skip(f"the real images are not here: {exc}")
    rng = np.random.default_rng(12)
    compared = 0
    for name in ("grid36-01.png", "grid36-03.png"):
        image = cv2.imread(str(folder / name), cv2.IMREAD_GRAYSCALE)
        # A crop that cuts some spots at its border: ellipses reaching out of it too.
        crop = np.ascontiguousarray(image[40:-30, 25:-35])
        compared += _compare_ellipses(crop, detect_spots(crop), True, rng)
    assert compared >= 100


def test_crowded_spots_are_refined_as_one_spot_at_a_time():
    """The compiled refinement loop gives, spot by spot, the rounds of ellipse_moments."""
    from labkit.vision import moments
    from labkit.vision.blobs import refine_crowded as _refine_crowded

    rng = np.random.default_rng(13)
    image = render(CAM, GRID, random_target_pose(rng, 1.2, np.radians(40), 0.04), rng=rng, noise=2.0,
                   blur=0.8).image
    found = detect_spots(image)
    m = moments.WindowMoments(found.centroids + rng.uniform(-0.5, 0.5, found.centroids.shape), found.contrast,
                              np.stack([found.semi_axis**2 / 4 * 0.6, found.semi_axis**2 / 4 * 0.5,
                                        np.zeros(len(found))], axis=1))
    crowded = np.arange(len(found)) % 2 == 0
    got, semi, inside = _refine_crowded(image, m, found.semi_axis, crowded, 3.0, True)
    for i in range(len(found)):
        cur = moments.WindowMoments(m.centroids[i:i + 1], m.mass[i:i + 1], m.cov[i:i + 1])
        if crowded[i]:
            for _ in range(3):
                a, b = 2 * np.sqrt(np.maximum(cur.axes[0], 0.0))
                cur = moments.ellipse_moments(image, cur.centroids[0], a + 3.0, max(b, 1.0) + 3.0,
                                              float(cur.angle[0]))
                assert cur is not None
        assert inside[i]
        np.testing.assert_array_equal(got.centroids[i], cur.centroids[0])
        np.testing.assert_array_equal(got.cov[i], cur.cov[0])
        expect = 2 * np.sqrt(max(cur.axes[0, 0], 0.0)) if crowded[i] else found.semi_axis[i]
        assert semi[i] == expect
