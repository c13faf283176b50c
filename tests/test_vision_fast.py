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


@pytest.mark.parametrize("kw", [{}, {"polarity": "bright"}, {"downsample": 2}, {"downsample": 8}])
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
    reference = spots_module._detect_reference
    monkeypatch.setattr(spots_module, "_detect_reference", lambda *a: calls.append(1) or reference(*a))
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
    monkeypatch.setattr(grid_module, "detect_spots", lambda *a, **k: calls.append(1))
    with pytest.raises(GridNotFound, match="spots"):
        detect_grid(image)
    assert not calls
