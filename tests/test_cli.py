"""The command line: python -m labkit params / bench."""

import subprocess
import sys

from labkit import bench, cli


def test_params_command_prints_the_constants(capsys):
    assert cli.main(["params"]) == 0
    out = capsys.readouterr().out
    assert "T1" in out and "0.028" in out and "§3.1" in out


def test_bench_lists_and_refuses_unknown(capsys):
    assert cli.main(["bench", "--list"]) == 0
    assert "sim" in capsys.readouterr().out.split()
    assert cli.main(["bench", "no-such-bench"]) == 2
    assert "unknown benchmark" in capsys.readouterr().err


def test_measurement_line_shows_target_verdict():
    assert "NOT met" in bench.Measurement("x", 1.0, "x", ">= 2 x", False).line()
    line = bench.Measurement("x", 3.0, "x", ">= 2 x", True).line()
    assert line.rstrip().endswith("met") and "NOT" not in line


def test_module_entry_point_runs():
    out = subprocess.run([sys.executable, "-m", "labkit", "params"], capture_output=True, text=True, check=True)
    assert "ALTER_DELAY" in out.stdout


def test_benchmark_peer_builds_the_same_loop():
    # The python-control peer of `python -m labkit bench sim` must simulate the same
    # loop, or the ratio it prints compares different things.
    from labkit import sim
    from labkit.bench.sim import python_control_loop

    t2, x_c2 = python_control_loop(K=0.08, n=5, ticks=100)
    ours = sim.simulate(1.0, 0.08, n=5, duration=100 * 0.028)
    assert abs(x_c2[-1] - ours.x_c2[x_c2.size - 1]) < 1e-9
    assert abs(x_c2 - ours.x_c2[: x_c2.size]).max() < 1e-9


def test_lab_command_serves_the_notebooks_folder(monkeypatch):
    from labkit import lab

    argv = lab.command(["--port", "8890"])
    assert argv[1:3] == ["-m", "jupyterlab"]
    assert (lab.notebooks_dir() / "00-introduction.ipynb").is_file()
    assert f"--ServerApp.root_dir={lab.notebooks_dir()}" in argv
    assert argv[-2:] == ["--port", "8890"]
    monkeypatch.setattr(lab.os, "geteuid", lambda: 0)
    assert "--ServerApp.allow_root=True" in lab.command()
    monkeypatch.setattr(lab.os, "geteuid", lambda: 1000)
    assert "--ServerApp.allow_root=True" not in lab.command()


def test_unknown_options_are_refused_outside_lab(capsys):
    import pytest

    with pytest.raises(SystemExit):
        cli.main(["params", "--bogus"])
    assert "unrecognized arguments" in capsys.readouterr().err


def test_bench_exit_code_reports_missed_targets(monkeypatch, capsys):
    monkeypatch.setattr(bench, "available", lambda: ["fake"])
    monkeypatch.setitem(bench._REGISTRY, "fake", lambda: [bench.Measurement("speed", 1.0, "x", ">= 2 x", False)])
    assert cli.main(["bench", "fake"]) == 1
    assert "1 target(s) not met: speed" in capsys.readouterr().out
    monkeypatch.setitem(bench._REGISTRY, "fake", lambda: [bench.Measurement("speed", 3.0, "x", ">= 2 x", True)])
    assert cli.main(["bench", "fake"]) == 0


def test_bdsim_peer_builds_the_same_loop_when_bdsim_is_installed():
    import pytest

    pytest.importorskip("bdsim")
    from labkit import sim
    from labkit.bench.bdsim_peer import bdsim_loop

    t2, x_c2 = bdsim_loop(0.05, 5, 60)
    ours = sim.simulate(1.0, 0.05, n=5, duration=60 * 0.028)
    assert abs(x_c2 - ours.x_c2[: x_c2.size]).max() < 1e-8


def test_note_lines_carry_no_number():
    assert bench.Measurement.note("peer skipped").line() == "  peer skipped"
