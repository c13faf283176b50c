"""The one setup call of every notebook, and where labkit's data lives."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np

from labkit._checks import _got, integer

__all__ = ["DEFAULT_SEED", "notebook_setup", "data_folder", "datasets_folder", "data_path"]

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
    TypeError
        If ``seed`` is not an integer (a bool or a float such as ``1.0`` is refused).
    ValueError
        If ``seed`` is negative.
    RuntimeError
        If the plot style cannot be loaded or matplotlib cannot render figures.
    """
    seed = integer("seed", seed, minimum=0)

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
    return np.random.default_rng(seed)


#: Environment variable naming labkit's data folder (default: ``data/`` in the project).
DATA_ENV = "LABKIT_DATA"
#: Environment variable naming the folder of shared data sets (default: ``datasets/`` in
#: the ``shared/`` folder beside the project, ``<project>/../shared/datasets``).
DATASETS_ENV = "LABKIT_DATASETS"

_PROJECT = Path(__file__).resolve().parent.parent


def data_folder() -> Path:
    """The project's ``data/`` folder, or the one named by ``LABKIT_DATA`` (may not exist)."""
    return Path(os.environ.get(DATA_ENV) or _PROJECT / "data")


def datasets_folder() -> Path:
    """The shared data sets' folder, or the one named by ``LABKIT_DATASETS`` (may not exist).

    By default ``<project>/../shared/datasets``, beside the project rather than in it:
    the data sets there (such as ViSP's real images, ``visp-images``) are not part of
    labkit and keep their own licences.
    """
    return Path(os.environ.get(DATASETS_ENV) or _PROJECT.parent / "shared" / "datasets")


def _check_parts(parts: tuple) -> None:
    """Each part must be one file or folder name: a non-empty string, no separator,
    not ``.`` or ``..``."""
    separators = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    for k, part in enumerate(parts, start=1):
        what = f"data_path part {k}"
        if not isinstance(part, str):
            raise TypeError(f"{what} must be a file or folder name (a string), got {_got(part)}")
        if part == "":
            raise ValueError(f"{what} must be a file or folder name, got an empty string")
        # one name, no separator, also rules out an absolute path (and a Windows drive)
        one_name = not any(sep in part for sep in separators) and not Path(part).drive
        if part in (".", "..") or not one_name or "\x00" in part:
            raise ValueError(
                f"{what} must be one file or folder name inside the data folder, got {part!r} "
                "(no absolute paths, no '..', no separators: give data_path('a', 'b'), not 'a/b')"
            )


def _inside(root: Path, parts: tuple) -> Path:
    """``root`` joined with ``parts``, refused if it resolves (symlinks followed) outside
    ``root``."""
    path = root.joinpath(*parts)
    resolved, base = path.resolve(), root.resolve()
    if resolved != base and base not in resolved.parents:
        raise ValueError(
            f"data_path{tuple(parts)!r} leads outside {root}: {path} resolves to {resolved} "
            "(a symbolic link out of the folder)"
        )
    return path


def _listing(folder: Path, limit: int = 12) -> str:
    names = sorted(p.name for p in folder.iterdir())
    shown = ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "")
    return shown or "nothing"


def _nearest_listing(root: Path, parts: tuple) -> str:
    """What the deepest existing folder on the way to ``root/parts`` holds."""
    folder = root
    for part in parts[:-1]:
        if not (folder / part).is_dir():
            break
        folder = folder / part
    return f"{folder} holds: {_listing(folder)}"


def data_path(*parts: str) -> Path:
    """Path of a file or folder of labkit's data: the ``data/`` folder, then the shared
    data sets.

    ``parts`` are looked up first in the project's ``data/`` folder (or the one named by
    the environment variable ``LABKIT_DATA``), then in the folder of shared data sets,
    ``<project>/../shared/datasets`` (or the one named by ``LABKIT_DATASETS``). The
    shared folder holds data that is not part of labkit, such as ViSP's real images::

        labkit.data_path("visp-images", "calibration", "grid36-01.png")

    Parameters
    ----------
    *parts : str
        File and folder names below the data folder, one name each (``"a", "b"``, not
        ``"a/b"``); none gives the ``data/`` folder itself.

    Returns
    -------
    pathlib.Path
        The existing file or folder.

    Raises
    ------
    TypeError
        If a part is not a string.
    ValueError
        If a part is empty, absolute, ``.`` or ``..``, or holds a path separator, or if
        the path leads outside its folder through a symbolic link.
    FileNotFoundError
        If the file does not exist (or, without ``parts``, the data folder): the message
        says where it looked, what is there and which environment variable sets the
        folder. A test that needs an optional data set skips on this error.
    """
    _check_parts(parts)
    data, datasets = data_folder(), datasets_folder()
    if not parts:
        if not data.is_dir():
            raise FileNotFoundError(
                f"labkit's data folder {data} does not exist; install labkit editable from the "
                f"project folder (pip install -r environment.txt) or set {DATA_ENV}"
            )
        return data
    looked = []
    for root, env in ((data, DATA_ENV), (datasets, DATASETS_ENV)):
        if not root.is_dir():
            looked.append(f"{root} ({env}) does not exist")
            continue
        path = _inside(root, parts)
        if path.exists():
            return path
        looked.append(f"not in {root} ({env}); {_nearest_listing(root, parts)}")
    raise FileNotFoundError(
        f"{Path(*parts)} is not in labkit's data: {'; '.join(looked)}. Set {DATA_ENV} to the data "
        f"folder, or {DATASETS_ENV} to the folder holding the shared data sets (such as visp-images)"
    )
