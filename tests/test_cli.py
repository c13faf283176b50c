"""The command line: python -m labkit params / bench / reproduce, and its failures.

Each failure of the real command (run in a subprocess) must be one line on stderr and
an exit status, never a traceback or an "Exception ignored" message at exit.
"""

import os
import subprocess
import sys
import tempfile

import pytest

from labkit import bench, cli

PROG = [sys.executable, "-m", "labkit"]


def run_cli(*args, stdout=subprocess.PIPE, env=None, timeout=120):
    """Run ``python -m labkit ARGS``; returns the CompletedProcess (text stderr)."""
    return subprocess.run([*PROG, *args], stdout=stdout, stderr=subprocess.PIPE, text=True,
                          env=env, timeout=timeout)


def one_error_line(proc, command):
    """The single line ``proc`` wrote on stderr, checked to be a labkit error."""
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"python -m labkit {command}: error: "), lines[0]
    return lines[0]


def test_params_command_prints_the_constants(capsys):
    assert cli.main(["params"]) == 0
    out = capsys.readouterr().out
    assert "T1" in out and "0.028" in out and "§3.1" in out


def test_bench_lists_and_refuses_unknown(capsys):
    assert cli.main(["bench", "--list"]) == 0
    assert "sim" in capsys.readouterr().out.split()
    assert cli.main(["bench", "no-such-bench"]) == 2
    assert "unknown benchmark(s) 'no-such-bench'" in capsys.readouterr().err


def test_unknown_benchmark_is_one_line_and_status_2():
    proc = run_cli("bench", "no-such-bench", "--check")
    assert proc.returncode == 2
    line = one_error_line(proc, "bench")
    assert "'no-such-bench'" in line and "sim" in line
    assert proc.stdout == ""  # refused before any benchmark ran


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


def test_bench_targets_are_information_unless_checked(monkeypatch, capsys):
    monkeypatch.setattr(bench, "available", lambda: ["fake"])
    monkeypatch.setitem(bench._REGISTRY, "fake", lambda: [bench.Measurement("speed", 1.0, "x", ">= 2 x", False)])
    # a slower machine is not a failure: the missed target is printed, the status is 0
    assert cli.main(["bench", "fake"]) == 0
    out = capsys.readouterr().out
    assert "NOT met" in out and "1 target(s) not met on this machine" in out and "speed" in out
    # asked to check, the same run fails
    assert cli.main(["bench", "fake", "--check"]) == 1
    assert "1 target(s) not met: speed" in capsys.readouterr().out
    monkeypatch.setitem(bench._REGISTRY, "fake", lambda: [bench.Measurement("speed", 3.0, "x", ">= 2 x", True)])
    assert cli.main(["bench", "fake", "--check"]) == 0
    assert "not met" not in capsys.readouterr().out


def test_bench_help_says_targets_are_information(capsys):
    with pytest.raises(SystemExit):
        cli.main(["bench", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--check" in text and "targets are information" in text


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


# --- output that cannot be written ------------------------------------------------


def test_a_pipe_closed_by_its_reader_stops_quietly_with_status_141():
    # `python -m labkit params | head -1`, with the reader gone before the first write
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = run_cli("params", stdout=write_end)
    finally:
        os.close(write_end)
    assert proc.returncode == 141 == cli.EXIT_BROKEN_PIPE
    assert proc.stderr == ""  # no message, no "Exception ignored" at exit


@pytest.mark.skipif(not os.path.exists("/bin/sh"), reason="needs a POSIX shell")
def test_closed_standard_output_is_one_line_and_status_3():
    proc = subprocess.run(["/bin/sh", "-c", 'exec "$0" -m labkit params >&-', sys.executable],
                          stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 3 == cli.EXIT_OUTPUT
    assert "standard output is closed" in one_error_line(proc, "params")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_is_one_line_and_status_3():
    with open("/dev/full", "w") as full:
        proc = run_cli("params", stdout=full)
    assert proc.returncode == 3
    assert "cannot write to standard output: No space left on device" in one_error_line(proc, "params")
    with open("/dev/full", "w") as full:  # argparse alone would ignore the failed --help
        proc = run_cli("--help", stdout=full)
    assert proc.returncode == 3
    assert proc.stderr == "python -m labkit: error: cannot write to standard output: No space left on device\n"


def test_an_encoding_that_cannot_print_the_text_is_one_line_and_status_3():
    env = dict(os.environ, PYTHONIOENCODING="ascii")  # params prints "§"
    proc = run_cli("params", env=env)
    assert proc.returncode == 3
    assert "PYTHONIOENCODING=utf-8" in one_error_line(proc, "params")


# --- reproduce --figures: checked before any work ------------------------------------


def _refuses_new_files(directory) -> bool:
    try:
        with tempfile.TemporaryFile(dir=directory):
            return False
    except PermissionError:
        return True


def _read_only_directory(tmp_path):
    """A directory no file can be created in, or None if there is none here."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if _refuses_new_files(locked):
        return str(locked)
    # root is not bound by permissions; sysfs refuses new files to everyone
    if os.path.isdir("/sys") and _refuses_new_files("/sys"):
        return "/sys"
    return None


@pytest.mark.parametrize("case, expected", [
    ("empty", "empty string"),
    ("long", "File name too long"),
    ("parent-is-a-file", "is a file, not a directory"),
    ("is-a-file", "exists and is not a directory"),
    ("no-permission", "cannot be created or written into"),
])
def test_a_bad_figures_directory_is_refused_before_any_output(tmp_path, case, expected):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    directory = {
        "empty": "",
        "long": str(tmp_path / ("f" * 300)),
        "parent-is-a-file": str(a_file / "figures"),
        "is-a-file": str(a_file),
        "no-permission": None,
    }[case]
    if case == "no-permission":
        locked = _read_only_directory(tmp_path)
        if locked is None:
            pytest.skip("no directory here refuses new files")
        directory = str(locked)
    proc = run_cli("reproduce", "--figures", directory)
    assert proc.returncode == 2
    assert expected in one_error_line(proc, "reproduce")
    assert proc.stdout == ""  # nothing of the report was computed or printed


def test_figures_directory_is_created_and_tested_before_the_report(tmp_path, monkeypatch, capsys):
    from labkit import report, reproduce

    target = tmp_path / "new" / "figures"
    calls = []

    def fake_reproduce():
        # the work starts only once the directory exists and holds no test file
        assert target.is_dir() and list(target.iterdir()) == []
        calls.append("reproduce")
        return "REP"

    def fake_write(rep, directory):
        calls.append(("write", rep, str(directory)))
        path = directory / "fig.png"
        path.write_bytes(b"png")
        return [path]

    monkeypatch.setattr(reproduce, "reproduce", fake_reproduce)
    monkeypatch.setattr(report, "format_text", lambda rep: f"report of {rep}")
    monkeypatch.setattr(report, "write_figures", fake_write)
    assert cli.main(["reproduce", "--figures", str(target)]) == 0
    assert calls == ["reproduce", ("write", "REP", str(target))]
    captured = capsys.readouterr()
    assert captured.out == "report of REP\n"
    assert f"wrote {target / 'fig.png'}" in captured.err


def test_figures_that_cannot_be_saved_are_one_line_and_status_3(tmp_path, monkeypatch, capsys):
    from labkit import report, reproduce

    def disk_full(rep, directory):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(reproduce, "reproduce", lambda: "REP")
    monkeypatch.setattr(report, "format_text", lambda rep: "report")
    monkeypatch.setattr(report, "write_figures", disk_full)
    assert cli.main(["reproduce", "--figures", str(tmp_path)]) == 3
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].endswith("No space left on device")
