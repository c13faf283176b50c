"""The one setup call of every notebook, and where labkit's data lives."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np

#: Seed of the generator :func:`notebook_setup` returns when none is given. Any fixed
#: value makes the notebooks reproducible; this one has no other meaning.
DEFAULT_SEED = 1999

_NUMPY_PRINT = dict(precision=4, suppress=True, linewidth=100)


def notebook_setup(seed: int = DEFAULT_SEED) -> np.random.Generator:
    """Prepare a notebook: plot style, numpy printing, and a seeded random generator.

    Parameters
    ----------
    seed : int, optional
        Seed of the returned generator (default :data:`DEFAULT_SEED`). Pass the
        generator on to every function that draws random numbers; labkit uses no
        global random state.

    Returns
    -------
    numpy.random.Generator
        A PCG64 generator seeded with ``seed``.

    Raises
    ------
    ValueError
        If ``seed`` is not a non-negative integer.
    RuntimeError
        If the plot style cannot be loaded or matplotlib cannot render figures.
    """
    if seed is None or isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")

    import matplotlib
    import matplotlib.pyplot as plt

    style = resources.files("labkit") / "styles" / "labkit.mplstyle"
    try:
        with resources.as_file(style) as path:
            plt.style.use(str(path))
    except (OSError, ValueError) as exc:
        raise RuntimeError(f"labkit's plot style could not be loaded from {style}: {exc}") from exc
    # A figure must be drawable here, or every plot later fails less clearly.
    try:
        fig = plt.figure()
        fig.canvas.draw()
        plt.close(fig)
    except Exception as exc:  # noqa: BLE001 - re-raised with context
        raise RuntimeError(
            f"matplotlib cannot render with backend {matplotlib.get_backend()!r}: {exc}"
        ) from exc

    np.set_printoptions(**_NUMPY_PRINT)
    return np.random.default_rng(int(seed))


def data_path(*parts: str) -> Path:
    """Path of a file in the project's ``data/`` folder.

    The folder is the one beside the ``labkit`` package (the project's editable
    install), or the one named by the environment variable ``LABKIT_DATA``.

    Parameters
    ----------
    *parts : str
        Path components below ``data/``; none gives the folder itself.

    Returns
    -------
    pathlib.Path
        The existing file or folder.

    Raises
    ------
    FileNotFoundError
        If the data folder or the file does not exist; the message lists what is there.
    """
    root = Path(os.environ.get("LABKIT_DATA", Path(__file__).resolve().parent.parent / "data"))
    if not root.is_dir():
        raise FileNotFoundError(
            f"labkit's data folder {root} does not exist; install labkit editable from the "
            "project folder (pip install -r environment.txt) or set LABKIT_DATA"
        )
    path = root.joinpath(*parts)
    if not path.exists():
        listing = sorted(p.name for p in root.iterdir())
        raise FileNotFoundError(f"{path} does not exist; {root} holds: {', '.join(listing) or 'nothing'}")
    return path
