"""Starting the lab: the README's lab command offline, the starter's stamp, the lazy package."""

import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

import labkit
from labkit import start

ROOT = Path(__file__).resolve().parents[1]

posix_only = pytest.mark.skipif(os.name == "nt", reason="fake interpreters are shell scripts")


def readme_command(ending):
    text = (ROOT / "README.md").read_text()
    (cmd,) = [c for c in re.findall(r"```sh\n(.+?)\n```", text) if c.endswith(ending)]
    return cmd


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def group_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@posix_only
def test_readme_lab_command_starts_jupyterlab_without_the_package_index(tmp_path):
    stamp = ROOT / ".venv" / start.STAMP_NAME
    if not stamp.is_file() or stamp.read_text().strip() != start.fingerprint(ROOT):
        # A .venv made by hand, or before environment.txt changed, would need the index.
        if os.environ.get("CI"):
            pytest.fail(f"{stamp} does not match the project: the test command did not set up .venv")
        pytest.skip("run the README's test command once to set up .venv (its stamp is stale)")
    port = free_port()
    env = dict(os.environ, PIP_NO_INDEX="1", PIP_INDEX_URL="http://127.0.0.1:9/",
               JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"))
    cmd = readme_command(" lab") + f" --no-browser --port {port} --ServerApp.port_retries=0"
    log = tmp_path / "lab.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(cmd, shell=True, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    answered = False
    try:
        deadline = time.monotonic() + 120  # against a hang only
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api", timeout=2)
                answered = True
                break
            except urllib.error.HTTPError:
                answered = True  # any HTTP answer is the server
                break
            except OSError:
                time.sleep(0.5)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)  # JupyterLab shuts down on SIGTERM
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        for _ in range(50):  # the kernels and extensions of the group go too
            if not group_alive(proc.pid):
                break
            time.sleep(0.2)
    text = log.read_text(errors="replace")
    assert answered, f"JupyterLab did not answer on port {port}:\n{text}"
    assert re.search(rf"http://(localhost|127\.0\.0\.1):{port}/lab\?token=", text), text
    assert "labkit: installing" not in text, text
    assert not group_alive(proc.pid), "processes of the lab are left running"


def test_lab_command_listens_on_localhost_by_default():
    from labkit import lab

    argv = lab.command(["--no-browser"])
    assert not any(a.startswith(("--ip", "--ServerApp.ip")) for a in argv)
    assert argv[-1] == "--no-browser"


@pytest.mark.parametrize("bad", ["--no-browser", ("--port", 1), 3])
def test_lab_command_refuses_options_that_are_not_a_list_of_strings(bad):
    from labkit import lab

    with pytest.raises(TypeError, match="extra"):
        lab.command(bad)


# --- the starter, against a temporary project whose interpreter is a fake ---------------


def fake_python(path, rc=0):
    """A stand-in interpreter: records its arguments, then exits with ``rc``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'#!/bin/sh\necho "$*" >> "$(dirname "$0")/calls.log"\nexit {rc}\n')
    path.chmod(0o755)
    return path


def calls(venv):
    log = venv / "bin" / "calls.log"
    return log.read_text().splitlines() if log.exists() else []


@pytest.fixture
def project(tmp_path):
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(ROOT / "environment.txt", proj)
    shutil.copy(ROOT / "pyproject.toml", proj)
    fake_python(start.venv_python(proj / ".venv"))
    return proj


@posix_only
def test_starter_installs_once_then_again_when_environment_changes(project):
    venv = project / ".venv"
    python = start.ensure_environment(project)
    assert python == start.venv_python(venv)
    (pip,) = calls(venv)
    assert pip.startswith("-m pip install") and "-r environment.txt" in pip
    assert (venv / start.STAMP_NAME).read_text().strip() == start.fingerprint(project)

    start.ensure_environment(project)
    assert len(calls(venv)) == 1, "a matching stamp must not run pip"

    with (project / "environment.txt").open("a") as f:
        f.write("\n# a comment changes no requirement\n")
    start.ensure_environment(project)
    assert len(calls(venv)) == 1

    with (project / "environment.txt").open("a") as f:
        f.write("tqdm>=4\n")
    start.ensure_environment(project)
    assert len(calls(venv)) == 2


@posix_only
def test_starter_reinstalls_for_dependencies_not_for_pytest_options(project):
    venv = project / ".venv"
    start.ensure_environment(project)
    pyproject = project / "pyproject.toml"
    text = pyproject.read_text()
    pyproject.write_text(text.replace('"-ra",', '"-ra", "-q",'))
    start.ensure_environment(project)
    assert len(calls(venv)) == 1
    pyproject.write_text(text.replace('"pyserial>=3.5,<4",', '"pyserial>=3.5,<4", "tqdm>=4",'))
    start.ensure_environment(project)
    assert len(calls(venv)) == 2


@posix_only
def test_failed_install_leaves_no_stamp_and_says_why(project, monkeypatch, capsys):
    venv = project / ".venv"
    (venv / start.STAMP_NAME).write_text("an older install\n")
    fake_python(start.venv_python(venv), rc=1)
    monkeypatch.setattr(start, "PROJECT", project)
    monkeypatch.setattr(start.os, "execv", lambda *a: pytest.fail("nothing may start"))
    assert start.main(["lab"]) == 1
    assert not (venv / start.STAMP_NAME).exists()
    err = capsys.readouterr().err.splitlines()
    assert "installing" in err[0]  # the progress line before the install
    (why,) = err[1:]
    assert "failed" in why and "network" in why
    with pytest.raises(start.SetupError, match="network"):
        start.ensure_environment(project)


@posix_only
def test_starter_creates_a_missing_environment(project, tmp_path):
    venv = project / ".venv"
    shutil.rmtree(venv)
    # The base interpreter's `-m venv --clear DIR` makes a (fake) environment in DIR.
    base = tmp_path / "base-python"
    base.write_text('#!/bin/sh\nfor d; do :; done\nmkdir -p "$d/bin"\n'
                    f'cp "{tmp_path}/template" "$d/bin/python"\n')
    base.chmod(0o755)
    fake_python(tmp_path / "template")
    python = start.ensure_environment(project, base_python=base)
    assert python.exists()
    assert len(calls(venv)) == 1 and (venv / start.STAMP_NAME).exists()


@posix_only
def test_starter_says_so_when_no_environment_can_be_made(project, tmp_path):
    shutil.rmtree(project / ".venv")
    with pytest.raises(start.SetupError, match="venv"):
        start.ensure_environment(project, base_python=fake_python(tmp_path / "py", rc=1))


@posix_only
@pytest.mark.parametrize("cmd, ran", [
    (["lab", "--no-browser", "--port", "8890"], ["-m", "labkit", "lab", "--no-browser", "--port", "8890"]),
    (["test", "tests/test_sim.py", "-x"], ["-m", "pytest", "tests/test_sim.py", "-x"]),
])
def test_starter_runs_the_command_in_the_environment_with_its_arguments(project, monkeypatch, cmd, ran):
    monkeypatch.setattr(start, "PROJECT", project)
    execs = []
    monkeypatch.setattr(start.os, "execv", lambda path, argv: execs.append(argv))
    start.main(cmd)
    python = str(start.venv_python(project / ".venv"))
    assert execs == [[python, *ran]]


def test_starter_arguments_are_checked(tmp_path):
    with pytest.raises(TypeError, match="project"):
        start.fingerprint(3)
    with pytest.raises(ValueError, match="project"):
        start.fingerprint(tmp_path)
    with pytest.raises(TypeError, match="venv"):
        start.ensure_environment(ROOT, venv=1.5)


def test_starter_runs_with_the_standard_library_only():
    # -S leaves site-packages out: what a bare python3 sees before anything is installed.
    cmd = [sys.executable, "-S", "-c",
           "import sys, labkit.start; "
           "assert not [m for m in sys.modules if m.split('.')[0] in {'numpy', 'matplotlib', 'labkit._setup'}]"]
    subprocess.run(cmd, cwd=ROOT, check=True)
    done = subprocess.run([sys.executable, "-S", "-m", "labkit.start", "nope"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 2 and "usage: python3 -m labkit.start lab" in done.stderr


def test_readme_commands_name_the_starter():
    assert shlex.split(readme_command(" lab"))[1:] == ["-m", "labkit.start", "lab"]
    assert shlex.split(readme_command(" test"))[1:] == ["-m", "labkit.start", "test"]


# --- the package's names, resolved on first use --------------------------------------------


def test_package_names_resolve_lazily_and_are_listed():
    from labkit import _setup

    assert labkit.data_path is _setup.data_path
    assert labkit.notebook_setup is _setup.notebook_setup
    assert isinstance(labkit.__version__, str) and labkit.__version__
    assert set(labkit.__all__) == {"__version__", *labkit._LAZY}
    assert set(labkit.__all__) <= set(dir(labkit))
    for name, target in labkit._LAZY.items():
        assert re.fullmatch(r"labkit[\w.]*:\w+", target), name
    with pytest.raises(AttributeError, match="no_such_name"):
        labkit.no_such_name
    ns = {}
    exec("from labkit import *", ns)
    assert {"data_path", "notebook_setup", "__version__"} <= set(ns)
