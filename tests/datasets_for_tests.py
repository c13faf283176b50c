"""The shared real-image data sets, for the tests that read them: found, or why not.

A fresh clone has no ``../shared`` beside it; those tests skip, and say why.
"""

import pytest

import labkit


def dataset(*names):
    """``(folder, "")`` for a shared data set's folder, or ``(None or the path, why it is missing)``."""
    try:
        folder = labkit.data_path(*names)
    except FileNotFoundError as exc:
        return None, str(exc)
    return folder, "" if folder.is_dir() else f"{folder} is not a folder"


def needs(*names):
    """A pytest mark that skips a test when the data set is missing, saying why."""
    _, missing = dataset(*names)
    return pytest.mark.skipif(bool(missing), reason=f"the real images are not here: {missing}")
