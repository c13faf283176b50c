"""``python -m labkit lab``: JupyterLab on the course notebooks.

The notebooks are found beside the installed (editable) package, so the command works
from any folder. Without a robot configured everything in them runs on labkit's
simulator; nothing needs to be set.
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
            f"no notebooks folder at {path}: install labkit editable from the project "
            "folder (pip install -r environment.txt)"
        )
    return path


def command(extra: list[str] | None = None) -> list[str]:
    """The JupyterLab command line :func:`main` runs.

    Jupyter refuses to start as root unless told to; a fresh lab machine or container
    often runs as root, so the flag is added exactly then.
    """
    argv = [sys.executable, "-m", "jupyterlab", f"--ServerApp.root_dir={notebooks_dir()}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        argv.append("--ServerApp.allow_root=True")
    return argv + list(extra or [])


def main(extra: list[str] | None = None) -> int:
    """Replace this process with JupyterLab on the notebooks (options in ``extra`` pass on)."""
    argv = command(extra)
    print(f"labkit: JupyterLab on {notebooks_dir()} (no robot configured: simulator only)", flush=True)
    os.execv(argv[0], argv)
    return 0  # pragma: no cover - execv does not return
