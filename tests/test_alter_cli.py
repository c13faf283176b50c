"""``python -m labkit run`` and ``emulate`` as a user runs them: in a process of their own."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from labkit import motion, sim
from labkit.alter.limits import STOPPING, WORKSPACE
from labkit.recording import load

T1 = 0.028
MAX_ACCEL = 5.0  # the default limit, m/s²


def _default_interrupt():
    # A shell's background job starts with SIGINT ignored, and so would the child: the tests
    # that send it Ctrl-C, or look for the note on an ignored one, need the terminal's default.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def labkit(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "labkit", *args], capture_output=True, text=True, timeout=timeout,
                          preexec_fn=_default_interrupt)


class _Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def labkit_here(capsys, *args):
    """``python -m labkit ARGS`` in this process (for errors found before anything runs)."""
    from labkit.cli import main

    try:
        code = main(list(args))
    except SystemExit as exit_:  # argparse's refusals
        code = exit_.code
    out, err = capsys.readouterr()
    return _Result(code, out, err)


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "labkit", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_interrupt)


def wait_for_rows(path: Path, rows: int, proc, timeout=60.0):
    """Wait until the recording at ``path`` holds ``rows`` data lines."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.stderr.read()
        if path.exists() and sum(1 for line in path.read_text().splitlines() if line and line[0] != "#") >= rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {rows} rows")


def children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(p) for p in f.read().split()]


def test_a_run_with_faults_on_the_in_process_emulator_records_every_cycle(tmp_path):
    out = tmp_path / "run.txt"
    result = labkit("run", "--cycles", "2000", "--faults", "0.2", "--seed", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    rec = load(out)
    assert len(rec) == 2000 and np.all(np.diff(rec["seq"]) == 1) and rec.source == "emulator"
    lines = result.stdout.splitlines()
    assert lines[1].startswith("limits, enforced before anything is sent")  # before anything moves
    assert any(line.startswith("counters: sent 2000") for line in lines)
    assert "2000/2000 cycles" in result.stderr  # the progress line


def test_a_run_never_overwrites_a_recording(tmp_path, capsys):
    out = tmp_path / "run.txt"
    out.write_text("precious\n")
    result = labkit_here(capsys, "run", "--cycles", "10", "--out", str(out))
    assert result.returncode == 2 and "never overwritten" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and out.read_text() == "precious\n"


@pytest.mark.parametrize("args, message", [
    (["--n", "12"], "T2/T1 must be in 3"),
    (["--gain", "nan"], "gain"),
    (["--faults", "2"], "drop"),
    (["--cycles", "0"], "cycles"),
    (["--ramp", "2"], "--ramp: ramp must be <= 1 m/s"),
    (["--lens-ratio", "0"], "--lens-ratio: lens_ratio must be >= 0.25"),
])
def test_bad_options_are_one_line_errors(args, message, capsys):
    result = labkit_here(capsys, "run", *args)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_a_first_session_s_limits_are_printed_and_hold_a_step_past_their_box(tmp_path, capsys):
    out = tmp_path / "far.txt"
    result = labkit_here(capsys, "run", "--limits", "first-session", "--step", "0.05", "--cycles", "200",
                         "--camera", "emulated", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "x -20..+20 mm" in result.stdout and "50 mm/s (x, y, z)" in result.stdout
    rec = load(out)
    x = rec["x"] - rec["x"][0]
    assert np.max(x) <= 0.020 + 1e-9 and np.any(rec["flags"].astype(int) & WORKSPACE)  # latched: the arm stays inside


def test_a_ramp_with_a_wrong_lens_gain_estimate_runs_as_the_simulator_says(tmp_path):
    # the independent reference: labkit.sim's multirate model with the same object and K_l/K̂_l
    out = tmp_path / "ramp.txt"
    result = labkit("run", "--camera", "emulated", "--step", "0.005", "--ramp", "0.02", "--lens-ratio", "1.1",
                    "--cycles", "150", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "step 0.005 m and ramp 0.02 m/s on x, 150 cycles, K_l/K̂_l = 1.1" in result.stdout
    rec = load(out)
    assert rec.meta["ramp"] == 0.02 and rec.meta["step"] == 0.005
    assert rec.meta["lens_gain"] / rec.meta["lens_gain_estimate"] == pytest.approx(1.1, rel=1e-12)
    x_o = motion.Samples([0.0, 10.0], [0.005, 0.005 + 0.02 * 10.0])
    ref = sim.simulate(x_o, 0.04, n=5, duration=151 * T1, lens_gain=2200.0, lens_gain_estimate=2000.0)
    assert np.max(np.abs(rec["x"][:150] - ref.x_c1[1:151])) < 1e-12


def test_ctrl_c_ramps_to_zero_leaves_alter_and_keeps_the_recording(tmp_path):
    out = tmp_path / "run.txt"
    # a step the speed limit clips, so that the arm is moving fast when it is interrupted (on the emulated
    # vision: 0.3 m is outside the rendered camera's view)
    proc = start("run", "--realtime", "--cycles", "3000", "--step", "0.3", "--gain", "0.2", "--camera", "emulated",
                 "--out", str(out))
    try:
        wait_for_rows(out, 12, proc)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert "ramped to zero" in stdout
    rec = load(out)
    assert np.all(np.diff(rec["seq"]) == 1) and 12 <= len(rec) < 3000
    flags = rec["flags"].astype(int)
    ramp = np.flatnonzero(flags & STOPPING)
    assert ramp.size >= 2 and ramp[-1] == len(rec) - 1  # the recording ends with the ramp
    sent = rec["sent_x"][ramp[0] - 1:]
    assert np.all(np.abs(np.diff(sent)) <= MAX_ACCEL * T1 ** 2 + 1e-12)
    assert abs(sent[-1]) <= MAX_ACCEL * T1 ** 2 and abs(sent[0]) > abs(sent[-1])


def test_a_run_that_ignores_ctrl_c_says_how_to_stop_it(tmp_path):
    def ignore_interrupt():  # as a shell starts a background job
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen([sys.executable, "-m", "labkit", "run", "--cycles", "10", "--out", str(tmp_path / "r.txt")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=ignore_interrupt)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    note = [line for line in stdout.splitlines() if "ignores Ctrl-C" in line]
    assert note and f"kill {proc.pid}" in note[0]
    assert "ignores Ctrl-C" not in labkit("run", "--cycles", "10", "--out", str(tmp_path / "s.txt")).stdout


def test_sigterm_stops_a_run_as_ctrl_c_does(tmp_path):
    out = tmp_path / "run.txt"
    proc = start("run", "--realtime", "--cycles", "3000", "--out", str(out))
    try:
        wait_for_rows(out, 5, proc)
        proc.terminate()
        stdout, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "ramped to zero" in stdout
    assert np.all(np.diff(load(out)["seq"]) == 1)


def test_a_driver_killed_with_sigkill_leaves_a_recording_that_loads(tmp_path):
    out = tmp_path / "run.txt"
    proc = start("run", "--realtime", "--cycles", "3000", "--out", str(out))
    try:
        wait_for_rows(out, 40, proc)
        emulator = children(proc.pid)
        proc.kill()
        proc.wait(10)
    finally:
        proc.kill()
    rec = load(out)
    assert len(rec) >= 40 and np.all(np.diff(rec["seq"]) == 1)
    # the emulator it started ends with it (its standard input was the killed process's pipe)
    end = time.monotonic() + 10
    while any(os.path.exists(f"/proc/{pid}") for pid in emulator) and time.monotonic() < end:
        for pid in emulator:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass
        time.sleep(0.05)
    assert emulator and not any(_alive(pid) for pid in emulator)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_emulate_prints_its_device_first_and_serves_a_run(tmp_path):
    proc = start("emulate", "--cycles", "300")
    try:
        url = proc.stdout.readline().strip()
        assert url.startswith("/dev/")
        out = tmp_path / "run.txt"
        result = labkit("run", "--port", url, "--cycles", "60", "--out", str(out))
        assert result.returncode == 0, result.stderr
        assert load(out).source == "emulator"  # the emulator says so; its data are never robot data
        assert proc.wait(30) == 0
        assert "emulator data, not a robot" in proc.stderr.read()
    finally:
        proc.kill()


def test_emulate_on_tcp_listens_on_localhost(tmp_path):
    proc = start("emulate", "--tcp", "--cycles", "20")
    try:
        assert proc.stdout.readline().startswith("socket://127.0.0.1:")
        assert proc.wait(30) == 0
    finally:
        proc.kill()
    result = labkit("emulate", "--tcp", "--port", "70000")
    assert result.returncode == 2 and "port" in result.stderr


def test_a_run_with_the_arm_behind_the_emulator_stops_where_the_arm_refuses(tmp_path):
    # the object turned 0.9 rad about y: following it takes joint 5 from 45 deg to within 5 deg of 0
    out = tmp_path / "run.txt"
    result = labkit("run", "--arm", "puma560", "--axis", "ry", "--step", "0.9", "--gain", "0.1", "--cycles", "150",
                    "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "with the puma560 arm's kinematics behind its axes" in result.stdout.splitlines()[0]
    stop = [line for line in result.stdout.splitlines() if line.startswith("controlled stop from cycle")]
    assert len(stop) == 1 and "the arm refused the correction: joint 5 would be at 4." in stop[0]
    assert "refused 1" in result.stdout
    rec = load(out)
    assert rec.source == "emulator" and "PUMA 560" in rec.meta["emulator"]["arm"]
    assert rec.meta["emulator"]["joints"][4] == pytest.approx(np.pi / 4)
    given = labkit("run", "--arm", "puma560", "--port", "loop://")
    assert given.returncode == 2 and "--arm set the emulator" in given.stderr


def test_a_run_closes_the_loop_on_rendered_frames_and_records_their_source(tmp_path):
    out = tmp_path / "run.txt"
    result = labkit("run", "--camera", "render", "--cycles", "200", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "vision: renderer frames" in result.stdout and "0 without a measurement" in result.stdout
    rec = load(out)
    assert rec.source == "emulator" and rec.meta["vision"]["kind"] == "renderer" and rec.meta["vision"]["synthetic"]
    assert abs(rec["x"][199] - rec["x"][0] - 0.01) < 1e-4  # the 10 mm step, followed
    assert np.allclose(rec["vision_age"][5:200:5], 5 * T1)  # on the virtual clock: one T2, measured


def _rendered_pngs(folder, count):
    import cv2

    from labkit.vision import Camera, DotGrid, render, target_pose

    folder.mkdir()
    for k in range(count):
        image = render(Camera.pal(), DotGrid.single_spot(), target_pose(0.48, offset=(0.01 * 0.9 ** k, 0.0))).image
        cv2.imwrite(str(folder / f"frame{k:03d}.png"), image)
    return folder


def test_a_run_closes_the_loop_on_a_folder_of_images(tmp_path):
    folder = _rendered_pngs(tmp_path / "frames", 30)
    out = tmp_path / "run.txt"
    result = labkit("run", "--camera", str(folder), "--cycles", "100", "--out", str(out))
    assert result.returncode == 0, result.stderr
    rec = load(out)
    assert rec.meta["vision"]["kind"] == "folder" and rec.meta["vision"]["frames"] == 30
    assert len(rec) >= 100 and np.isfinite(rec["vision"][:100]).all()


def test_a_short_real_time_run_on_rendered_frames_on_a_pty(tmp_path):
    out = tmp_path / "run.txt"
    result = labkit("run", "--realtime", "--camera", "render", "--cycles", "100", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("arm: /dev/")
    rec = load(out)
    assert rec.source == "emulator" and len(rec) >= 100 and np.all(np.diff(rec["seq"]) == 1)
    first = rec["vision_age"][5:100:5]  # each measurement's age when first used: measured on the link's clock
    assert np.all(first >= 5 * T1 - 0.005) and np.all(first < 0.6), first
    assert "age at first use" in result.stdout


@pytest.mark.parametrize("args, message", [
    (["--camera", "camera:0"], "runs in real time: add --realtime"),
    (["--axis", "rz", "--camera", "render"], "give --camera emulated"),
    (["--realtime", "--camera", "camera:97"], "cannot open the camera 97"),
    (["--camera", "/nonexistent-labkit-folder"], "none of them"),
])
def test_a_source_that_cannot_be_used_is_a_one_line_error(args, message, capsys):
    result = labkit_here(capsys, "run", "--cycles", "10", *args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
