"""Input checks shared by the detectors and the tracker."""

from __future__ import annotations

import numpy as np

POLARITIES = ("dark", "bright")


def check_image(image) -> np.ndarray:
    """The image as a C-contiguous 2-D uint8 array, or a clear error."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(
            f"image must be 8-bit grey (dtype uint8), got {image.dtype}; convert it, e.g. "
            "np.clip(img, 0, 255).astype(np.uint8), or cv2.cvtColor for a colour image"
        )
    if image.ndim != 2:
        hint = " (a colour image? convert it with cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))" if image.ndim == 3 else ""
        raise ValueError(f"image must be 2-D (height, width), got shape {image.shape}{hint}")
    if image.size == 0:
        raise ValueError(f"image is empty (shape {image.shape})")
    return np.ascontiguousarray(image)


def check_polarity(polarity: str) -> bool:
    """True for dark spots."""
    if polarity not in POLARITIES:
        raise ValueError(f"polarity must be 'dark' (black spots on white) or 'bright', got {polarity!r}")
    return polarity == "dark"


def check_shape(shape) -> tuple[int, int]:
    try:
        rows, cols = shape
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from None
    for v in (rows, cols):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"shape must hold two integers, got {shape!r}")
    if rows < 2 or cols < 2:
        raise ValueError(f"a grid needs at least 2 rows and 2 columns, got {rows}x{cols}")
    return int(rows), int(cols)
