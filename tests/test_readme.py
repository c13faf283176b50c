"""The README's two commands, and .ci/run running the test command verbatim."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```sh\n(.+?)\n```", text)


LAB = "python3 -m labkit.start lab"
TEST = "python3 -m labkit.start test"


def test_readme_gives_the_lab_and_the_test_command():
    # Each is a plain command for a bare Python 3.11: the starter it names sets up .venv.
    cmds = commands()
    assert cmds.count(LAB) == 1 and cmds.count(TEST) == 1
    assert (ROOT / "labkit" / "start.py").is_file()


def test_ci_runs_the_readme_test_command_verbatim():
    test = next(c for c in commands() if c == TEST)
    lines = [l for l in (ROOT / ".ci" / "run").read_text().splitlines() if l and not l.startswith("#")]
    assert lines[-1] == test
    assert "set -euo pipefail" in lines


def test_environment_installs_labkit_and_the_tools():
    req = (ROOT / "environment.txt").read_text()
    for pkg in ["jupyterlab", "numpy", "scipy", "control", "matplotlib", "opencv-python-headless",
                "ipywidgets", "pyserial", "pytest", "nbval", "hypothesis"]:
        assert re.search(rf"^{re.escape(pkg)}[><=~]", req, re.M), pkg
    assert re.search(r"^-e \.$", req, re.M)


def test_readme_course_table_lists_exactly_the_notebooks():
    text = (ROOT / "README.md").read_text()
    listed = set(re.findall(r"^\| `(\d\d-[a-z0-9-]+)` \|", text, re.M))
    present = {p.stem for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert listed == present
