"""labkit: a Jupyter lab for position-based visual servoing.

The package behind the course in ``notebooks/``: the paper's constants
(:mod:`labkit.params`), the models and the multirate simulator of the 1-DOF loop, the
controllers, image processing, and the link to the ALTER controller.

Every notebook starts with one call::

    import labkit
    rng = labkit.notebook_setup()
"""

from importlib.metadata import PackageNotFoundError, version as _version

from labkit._setup import data_path, notebook_setup

try:
    __version__ = _version("labkit")
except PackageNotFoundError as exc:  # pragma: no cover - only without an install
    raise ImportError(
        "labkit is imported without being installed; run `pip install -r environment.txt` "
        "from the project folder"
    ) from exc

__all__ = ["__version__", "data_path", "notebook_setup"]
