"""``python3 -m labkit.start lab|test``: set up ``.venv`` when needed, then run.

Run from the project folder with any Python 3.11 (the folder is on ``sys.path`` for
``-m``, so nothing needs to be installed first)::

    python3 -m labkit.start lab  [JUPYTERLAB OPTIONS]   # JupyterLab on the notebooks
    python3 -m labkit.start test [PYTEST OPTIONS]       # the whole test suite

The starter

1. creates ``.venv/`` beside ``labkit/`` if it has no Python;
2. installs ``environment.txt`` into it with pip, only when the stamp
   ``.venv/labkit-install.sha256`` differs from :func:`fingerprint` (first run, a
   changed requirement in ``environment.txt``, changed install tables of
   ``pyproject.toml``, or a moved project folder); the stamp is written only after pip
   succeeded;
3. replaces itself with ``.venv/bin/python -m labkit lab …`` or ``-m pytest …``,
   passing the further arguments on.

So a complete ``.venv`` starts offline and without pip; delete the stamp to force an
install. This module uses the standard library only, and so must ``labkit/__init__.py``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

#: The project folder: the one holding ``labkit/``, ``environment.txt`` and ``.venv/``.
PROJECT = Path(__file__).resolve().parent.parent

#: The file in the virtual environment recording what was installed into it.
STAMP_NAME = "labkit-install.sha256"

#: What runs in the environment for each command; further arguments are appended.
COMMANDS = {
    "lab": ["-m", "labkit", "lab"],
    "test": ["-m", "pytest"],
}

#: The ``pyproject.toml`` tables pip's install of the project reads. Other tables (the
#: pytest options, say) change without a new install, so they leave the stamp alone.
INSTALL_TABLES = ("build-system", "project", "tool.setuptools")

USAGE = """\
usage: python3 -m labkit.start lab [JUPYTERLAB OPTIONS]
       python3 -m labkit.start test [PYTEST OPTIONS]

Creates .venv and installs environment.txt into it when that is needed (the first
time, or after environment.txt or pyproject.toml's dependencies changed), then starts
JupyterLab on the notebooks (lab) or runs the test suite (test)."""


class SetupError(RuntimeError):
    """The virtual environment could not be created or installed into."""


def _as_path(value, name: str) -> Path:
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(value).__name__}")
    return Path(value)


def venv_python(venv: str | os.PathLike) -> Path:
    """The interpreter of the virtual environment at ``venv`` (which may not exist yet).

    Parameters
    ----------
    venv : str or os.PathLike
        The environment's folder.

    Returns
    -------
    pathlib.Path
        ``venv/bin/python``, or ``venv\\Scripts\\python.exe`` on Windows.

    Raises
    ------
    TypeError
        If ``venv`` is not a path.
    """
    venv = _as_path(venv, "venv")
    return venv / "Scripts" / "python.exe" if os.name == "nt" else venv / "bin" / "python"


def fingerprint(project: str | os.PathLike = PROJECT) -> str:
    """Digest of everything an install of ``project`` depends on.

    Parameters
    ----------
    project : str or os.PathLike, optional
        The project folder (default: the one this module belongs to).

    Returns
    -------
    str
        SHA-256, in hex, of ``environment.txt`` without its comments and blank lines,
        the install tables of ``pyproject.toml`` (:data:`INSTALL_TABLES`) and the
        folder's absolute path (the editable install points at it, so a moved project
        needs a new install).

    Raises
    ------
    TypeError
        If ``project`` is not a path.
    ValueError
        If ``project`` has no ``environment.txt``.
    """
    project = _as_path(project, "project").resolve()
    requirements = project / "environment.txt"
    if not requirements.is_file():
        raise ValueError(f"project: {project} has no environment.txt")
    digest = hashlib.sha256()
    digest.update(str(project).encode() + b"\0")
    # pip's comments: a `#` starting the line or after white space. Editing one must not
    # cost an install, which needs the network.
    text = requirements.read_text(encoding="utf-8")
    lines = (re.sub(r"(^|\s)#.*", "", line).strip() for line in text.splitlines())
    digest.update("\n".join(line for line in lines if line).encode() + b"\0")
    pyproject = project / "pyproject.toml"
    if pyproject.is_file():
        raw = pyproject.read_bytes()
        try:
            import tomllib

            data = tomllib.loads(raw.decode())
        except (ImportError, UnicodeDecodeError, ValueError):
            # Unreadable here: any change then counts, and pip reports what is wrong.
            digest.update(raw)
        else:
            tables = {}
            for dotted in INSTALL_TABLES:
                table = data
                for key in dotted.split("."):
                    table = table.get(key, {}) if isinstance(table, dict) else {}
                tables[dotted] = table
            digest.update(json.dumps(tables, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def _say(message: str) -> None:
    print(f"labkit: {message}", file=sys.stderr, flush=True)


def ensure_environment(
    project: str | os.PathLike = PROJECT,
    *,
    venv: str | os.PathLike | None = None,
    base_python: str | os.PathLike = sys.executable,
) -> Path:
    """Create the virtual environment and install ``environment.txt`` when needed.

    Parameters
    ----------
    project : str or os.PathLike, optional
        The project folder, holding ``environment.txt`` (default: this module's).
    venv : str or os.PathLike, optional
        The environment's folder (default ``project/.venv``).
    base_python : str or os.PathLike, optional
        The interpreter that creates it with ``-m venv`` (default: this one).

    Returns
    -------
    pathlib.Path
        The environment's interpreter, ready to run the lab and the tests.

    Raises
    ------
    TypeError
        If an argument is not a path.
    ValueError
        If ``project`` has no ``environment.txt``.
    SetupError
        If the environment cannot be created or pip fails; the message is one line.
        A failed install leaves no stamp, so the next run tries again.
    """
    project = _as_path(project, "project").resolve()
    venv = project / ".venv" if venv is None else _as_path(venv, "venv")
    base_python = _as_path(base_python, "base_python")
    wanted = fingerprint(project)
    python = venv_python(venv)
    stamp = venv / STAMP_NAME

    if not python.exists():
        # Missing or broken (e.g. its base interpreter is gone): make it anew.
        _say(f"creating {venv} ...")
        done = subprocess.run([str(base_python), "-m", "venv", "--clear", str(venv)])
        if done.returncode != 0 or not python.exists():
            raise SetupError(
                f"creating {venv} with `{base_python} -m venv` failed (exit {done.returncode}); "
                "on Debian or Ubuntu install the python3-venv package first"
            )

    try:
        current = stamp.read_text().strip()
    except OSError:
        current = None
    if current == wanted:
        return python

    stamp.unlink(missing_ok=True)
    _say(
        f"installing environment.txt into {venv} (needs the network; "
        "about a minute the first time) ..."
    )
    try:
        done = subprocess.run(
            [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
             "-r", "environment.txt"],
            cwd=project,  # `-e .` in environment.txt means this folder
        )
    except KeyboardInterrupt:
        raise SetupError("install interrupted; the next start installs again") from None
    if done.returncode != 0:
        raise SetupError(
            f"installing environment.txt into {venv} failed (pip exit {done.returncode}): "
            "the first start, and any after environment.txt changes, needs the network "
            "to reach the package index; nothing was started"
        )
    tmp = stamp.with_name(stamp.name + ".tmp")
    tmp.write_text(wanted + "\n")
    os.replace(tmp, stamp)  # a stamp is either complete or absent
    return python


def main(argv: list[str] | None = None) -> int:
    """Set up the environment, then replace this process with the chosen command.

    Parameters
    ----------
    argv : list of str, optional
        ``["lab" | "test", further arguments...]`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Only on failure (or on Windows, the command's exit code): 2 for a usage error,
        1 when the environment could not be set up.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] in (["-h"], ["--help"]):
        print(USAGE)
        return 0
    if not args or args[0] not in COMMANDS:
        print(USAGE, file=sys.stderr)
        return 2
    if sys.version_info < (3, 11):
        _say(f"needs Python 3.11 or newer; {sys.executable} is {sys.version.split()[0]}")
        return 1
    try:
        python = ensure_environment(PROJECT)
    except SetupError as exc:
        _say(str(exc))
        return 1
    command = [str(python), *COMMANDS[args[0]], *args[1:]]
    sys.stdout.flush()
    if os.name == "nt":  # no exec there that keeps the console: wait for the child
        return subprocess.call(command)
    os.execv(command[0], command)
    return 0  # pragma: no cover - execv does not return


if __name__ == "__main__":
    raise SystemExit(main())
