"""``python -m labkit lab``: JupyterLab on the course notebooks.

The notebooks are found beside the installed (editable) package, so the command works
from any folder. Without a robot configured everything in them runs on labkit's
simulator; nothing needs to be set. ``python3 -m labkit.start lab`` (:mod:`labkit.start`)
sets up ``.venv`` when needed and then runs this.

JupyterLab listens on localhost only, its default; an ``--ip`` option passed on changes
that.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def notebooks_dir() -> Path:
    """The project's ``notebooks/`` folder.

    Raises
    ------
    FileNotFoundError
        If labkit is not installed editable from the project folder.
    """
    path = Path(__file__).resolve().parent.parent / "notebooks"
    if not path.is_dir():
        raise FileNotFoundError(
            f"no notebooks folder at {path}: run labkit from its project folder "
            "(python3 -m labkit.start lab), which installs it editable"
        )
    return path


def command(extra: list[str] | None = None) -> list[str]:
    """The JupyterLab command line :func:`main` runs.

    Jupyter refuses to start as root unless told to; a fresh lab machine or container
    often runs as root, so the flag is added exactly then.

    Parameters
    ----------
    extra : list of str, optional
        Further JupyterLab options, appended as given (e.g. ``["--port", "8890"]``).

    Returns
    -------
    list of str
        The interpreter, ``-m jupyterlab`` and the options.

    Raises
    ------
    TypeError
        If ``extra`` is not a list or tuple of strings (a lone string would be split
        into characters).
    """
    if extra is None:
        extra = []
    if not isinstance(extra, (list, tuple)) or not all(isinstance(a, str) for a in extra):
        raise TypeError(f"extra must be a list of str, got {extra!r}")
    argv = [sys.executable, "-m", "jupyterlab", f"--ServerApp.root_dir={notebooks_dir()}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        argv.append("--ServerApp.allow_root=True")
    return argv + list(extra)


def main(extra: list[str] | None = None) -> int:
    """Replace this process with JupyterLab on the notebooks.

    Parameters
    ----------
    extra : list of str, optional
        Options passed on to JupyterLab (for example ``["--no-browser"]``).

    Returns
    -------
    int
        Never returns when JupyterLab starts (the process becomes JupyterLab).

    Raises
    ------
    TypeError
        If ``extra`` is not a list of strings.
    FileNotFoundError
        If labkit is not installed editable from the project folder.
    """
    argv = command(extra)
    print(f"labkit: JupyterLab on {notebooks_dir()} (no robot configured: simulator only)")
    # What a newcomer needs while JupyterLab's log fills the terminal.
    print("labkit: open the http://...?token=... URL printed below if no browser opens; "
          "Ctrl-C twice stops the lab", flush=True)
    os.execv(argv[0], argv)
    return 0  # pragma: no cover - execv does not return
