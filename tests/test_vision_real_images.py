"""Real photographs: ViSP's four views of a 6×6 dot grid, against cv2.findCirclesGrid.

The images are a shared data set outside the project (``visp-images``, GPL-2.0-or-later,
see its LICENSE.txt), found through :func:`labkit.data_path`; a fresh clone does not
have them, and then this test skips.
"""

import cv2
import numpy as np
import pytest

import labkit
from labkit.vision import detect_grid

NAMES = [f"grid36-0{i}.png" for i in range(1, 5)]

try:
    FOLDER, MISSING = labkit.data_path("visp-images", "calibration"), ""
except FileNotFoundError as exc:
    FOLDER, MISSING = None, str(exc)

pytestmark = pytest.mark.skipif(FOLDER is None, reason=f"the real images are not here: {MISSING}")


@pytest.mark.parametrize("name", NAMES)
def test_all_36_spots_in_grid_order_within_0_3_px_of_findCirclesGrid(name):
    path = labkit.data_path("visp-images", "calibration", name)
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert image is not None, f"cannot read {path}"
    ok, ref = cv2.findCirclesGrid(image, (6, 6), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
    assert ok
    ref = ref.reshape(-1, 2)
    points = detect_grid(image, (6, 6))
    assert points.shape == (36, 2)
    # Same order as OpenCV's (both start at the top-left and go row by row here), and
    # every spot within 0.3 px of OpenCV's centre.
    assert np.linalg.norm(points - ref, axis=1).max() <= 0.3
