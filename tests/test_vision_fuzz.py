"""Any grey image into the detectors and the tracker: an answer or a documented error, never an internal one.

Each example draws a seed, and the seed makes a batch of images of one kind: isolated
specks, stripes, checkerboards, saturated blocks, gradients, noise, tiny images, and
random crops of the real frames in ``../shared/datasets/visp-images`` (when present).
:data:`BATCH` images per example over :data:`EXAMPLES` examples: at least 10,000 images
a run. ``detect_spots`` (both polarities) and ``detect_grid`` may only answer, raise
:class:`GridNotFound`, or refuse an image too small for their shrink factor, as their
docstrings say; a tracker only reports, whatever it is given.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labkit._setup import data_path
from labkit.vision import Camera, DotGrid, GridNotFound, GridTracker, detect_grid, detect_spots, render, target_pose

EXAMPLES = 250
BATCH = 40
KINDS = ("specks", "stripes", "checkerboard", "blocks", "gradient", "noise", "tiny", "crop", "grid_and_clutter")


def _real_frames() -> list:
    try:
        root = Path(data_path("visp-images"))
    except (FileNotFoundError, ValueError):
        return []
    frames = []
    for name in ("cube", "backgrounds"):
        for path in sorted((root / name).glob("*"))[:12]:
            image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if image is not None:
                frames.append(image)
    return frames


REAL = _real_frames()
CAM = Camera.pal()
GRID_FRAME = render(CAM, DotGrid(), target_pose(0.5, 0.3, 0.2, 0.4, (0.0, 0.0)), rng=np.random.default_rng(1),
                    noise=2.0, blur=0.8).image


def make_image(kind: str, rng: np.random.Generator) -> np.ndarray:
    """One image of ``kind``, 2-D uint8."""
    h, w = int(rng.integers(16, 140)), int(rng.integers(16, 180))
    if kind == "tiny":
        return rng.integers(0, 256, (int(rng.integers(1, 20)), int(rng.integers(1, 20))), dtype=np.uint8)
    if kind == "specks":
        image = np.full((h, w), int(rng.integers(0, 256)), np.uint8)
        for _ in range(int(rng.integers(1, 12))):
            y, x = int(rng.integers(h)), int(rng.integers(w))
            image[y:y + int(rng.integers(1, 3)), x:x + int(rng.integers(1, 3))] = rng.choice([0, 255])
        return image
    if kind == "stripes":
        period = int(rng.integers(1, 12))
        line = ((np.arange(w if rng.random() < 0.5 else h) // period) % 2 * 255).astype(np.uint8)
        return np.ascontiguousarray(np.broadcast_to(line, (h, w)) if line.size == w else
                                    np.broadcast_to(line[:, None], (h, w)))
    if kind == "checkerboard":
        c = int(rng.integers(1, 16))
        yy, xx = np.mgrid[:h, :w]
        return (((yy // c + xx // c) % 2) * 255).astype(np.uint8)
    if kind == "blocks":
        image = np.full((h, w), int(rng.integers(0, 256)), np.uint8)
        for _ in range(int(rng.integers(1, 6))):
            y, x = int(rng.integers(h)), int(rng.integers(w))
            image[y:y + int(rng.integers(1, h)), x:x + int(rng.integers(1, w))] = rng.choice([0, 255])
        return image
    if kind == "gradient":
        gx, gy = rng.uniform(-3, 3, 2)
        yy, xx = np.mgrid[:h, :w]
        return np.clip(128 + gx * xx + gy * yy, 0, 255).astype(np.uint8)
    if kind == "noise":
        return np.clip(rng.normal(rng.uniform(0, 255), rng.uniform(0, 80), (h, w)), 0, 255).astype(np.uint8)
    if kind == "crop" and REAL:
        frame = REAL[int(rng.integers(len(REAL)))]
        ch, cw = int(rng.integers(1, frame.shape[0] + 1)), int(rng.integers(1, frame.shape[1] + 1))
        y, x = int(rng.integers(frame.shape[0] - ch + 1)), int(rng.integers(frame.shape[1] - cw + 1))
        return np.ascontiguousarray(frame[y:y + ch, x:x + cw])
    # a grid with clutter pasted over part of it
    image = GRID_FRAME.copy()
    for _ in range(int(rng.integers(1, 8))):
        y, x = int(rng.integers(image.shape[0])), int(rng.integers(image.shape[1]))
        s = int(rng.integers(1, 40))
        image[y:y + s, x:x + s] = int(rng.integers(0, 256))
    return image


def _documented(call, image):
    """Call, letting through only what the docstrings promise."""
    try:
        call(image)
    except GridNotFound:
        pass
    except ValueError as exc:
        small = min(image.shape) < 16 or "too small" in str(exc)
        if not small:
            raise


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(KINDS), st.integers(0, 2**32 - 1))
def test_any_image_gives_an_answer_or_a_documented_error(kind, seed):
    rng = np.random.default_rng(seed)
    tracker = GridTracker((5, 5))
    tracker.update(GRID_FRAME)
    for _ in range(BATCH):
        image = make_image(kind, rng)
        _documented(lambda im: detect_spots(im, "dark"), image)
        _documented(lambda im: detect_spots(im, "bright"), image)
        _documented(lambda im: detect_grid(im, (5, 5)), image)
        if image.shape == GRID_FRAME.shape:
            update = tracker.update(image)  # a tracker reports a loss, it does not raise
            assert update.points.shape == (25, 2)


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_makes_2d_uint8_images(kind):
    image = make_image(kind, np.random.default_rng(0))
    assert image.dtype == np.uint8 and image.ndim == 2 and image.size > 0
