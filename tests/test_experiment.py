"""One experiment function on every arm: the model, the emulator in-process, and their recordings."""

import math

import numpy as np
import pytest

from arms_for_tests import interrupted_as_it_starts
from labkit import motion, sim
from labkit.alter import emulator as em
from labkit.alter.arm import PORT_VARIABLE, AlterFault, ModelArm, open_arm
from labkit.alter.driver import AlterDriver, InProcessLink
from labkit.alter.limits import ACCEL, SPEED, STOPPING, Limits
from labkit.alter.serial_link import SerialLink
from labkit.alter.server import EmulatorServer
from labkit.controllers import PID
from labkit.experiment import COLUMNS, UNITS, cycle_row, visual_loop
from labkit.recording import load

T1 = 0.028
WIDE = Limits(max_speed=10.0, max_accel=1e3, lower=[-1] * 6, upper=[1] * 6)


def arms():
    return {"model": ModelArm(limits=WIDE), "emulator": open_arm(limits=WIDE)}


@pytest.mark.parametrize("kind", ["model", "emulator"])
@pytest.mark.parametrize("n, gain", [(5, 0.04), (3, 0.1), (9, 0.02)])
def test_the_loop_on_an_arm_is_the_multirate_simulator_at_the_ticks(kind, n, gain):
    # the independent reference: labkit.sim's exact multirate simulation of Fig. 3
    run = visual_loop(arms()[kind], 0.01, gain, n=n, cycles=400)
    ref = sim.simulate(motion.Step(0.01), gain, n=n, duration=401 * T1)
    assert run.source == ("simulation" if kind == "model" else "emulator")
    assert np.max(np.abs(run.x_c - ref.x_c1[1:401])) < 1e-15
    assert np.allclose(run.t, np.arange(400) * T1)


def test_a_pid_and_a_moving_object_run_the_same_as_in_the_simulator():
    pid = PID(0.05, 0.01, 0.0, dt=5 * T1)
    x_o = motion.Ramp(0.02)
    run = visual_loop(ModelArm(limits=WIDE), x_o, pid, n=5, cycles=300)
    ref = sim.simulate(x_o, PID(0.05, 0.01, 0.0, dt=5 * T1), n=5, duration=301 * T1)
    assert np.max(np.abs(run.x_c - ref.x_c1[1:301])) < 1e-14


def test_the_limits_act_on_the_loop_and_say_so():
    run = visual_loop(ModelArm(), 0.3, 0.5, n=5, cycles=60)  # asks for 0.15 m per tick
    assert np.all(np.abs(run.sent) <= 0.5 * T1 + 1e-15)
    assert np.all(np.abs(np.diff(run.sent)) <= 5.0 * T1 ** 2 + 1e-15)  # the default acceleration limit
    assert np.any(run.flags & SPEED) and np.any(run.flags & ACCEL)
    clipped = (run.flags & (SPEED | ACCEL)) == 0
    assert np.array_equal(run.sent[clipped], run.asked[clipped])  # untouched where no limit acted


def test_every_cycle_is_recorded_with_its_header_and_the_stop_s_ramp(tmp_path):
    out = tmp_path / "run.txt"
    # a step the speed limit clips: the stop at the end has a ramp to record
    run = visual_loop(open_arm(), 0.2, 0.1, n=5, cycles=20, out=out, meta={"operator": "test"})
    rec = load(out)
    assert rec.source == "emulator" and rec.meta["n"] == 5 and rec.meta["operator"] == "test"
    assert rec.meta["T1"] == T1 and rec.meta["limits"]["max_speed"] == [0.5] * 6
    assert rec.columns == COLUMNS and rec.units == UNITS
    assert len(rec) > 20 and np.all(np.diff(rec["seq"]) == 1)
    assert np.array_equal(rec["seq"][:20], run.seq) and np.array_equal(rec["sent_x"][:20], run.sent)
    ramp = rec["flags"][20:].astype(int)
    assert np.all(ramp & STOPPING) and np.all(np.isnan(rec["vision"][20:]))
    assert np.all(np.abs(np.diff(rec["sent_x"][19:])) <= 5.0 * T1 ** 2 + 1e-15)
    assert np.all(rec["vision_age"][:20] == pytest.approx([T1 * (5 + k % 5) for k in range(20)]))


def test_a_recording_is_never_overwritten(tmp_path):
    out = tmp_path / "run.txt"
    out.write_text("precious\n")
    with pytest.raises(FileExistsError):
        visual_loop(open_arm(), 0.01, 0.04, cycles=10, out=out)
    assert out.read_text() == "precious\n"


def test_nothing_moves_when_the_recording_cannot_be_made_or_its_header_would_be_rewritten(tmp_path):
    arm = open_arm()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        visual_loop(arm, 0.01, 0.04, cycles=10, out=tmp_path / "no" / "run.txt")
    with pytest.raises(ValueError, match="meta may not set T1, limits"):
        visual_loop(arm, 0.01, 0.04, cycles=10, out=tmp_path / "run.txt", meta={"T1": 1.0, "limits": "none"})
    assert arm.counters["sent"] == 0 and not (tmp_path / "run.txt").exists()


def test_the_loop_runs_twice_on_one_arm():
    arm = ModelArm(limits=WIDE)
    first = visual_loop(arm, 0.01, 0.04, cycles=200)
    second = visual_loop(arm, 0.01, 0.04, cycles=200)
    assert second.stop_reason is None and np.allclose(second.x_c - second.x_c[0], first.x_c - first.x_c[0],
                                                      atol=1e-9)


def test_the_loop_stops_the_arm_on_a_fault_and_keeps_every_cycle(tmp_path):
    out = tmp_path / "run.txt"
    arm = open_arm(emulator=em.Emulator(faults=em.Faults(restart=0.05), rng=np.random.default_rng(2)))
    with pytest.raises(AlterFault):
        visual_loop(arm, 0.01, 0.04, cycles=2000, out=out)
    rec = load(out)
    assert not arm.running and 0 < len(rec) < 2000 and np.all(np.diff(rec["seq"]) == 1)


def test_a_controlled_stop_is_reported_with_its_reason():
    arm = open_arm(emulator=em.Emulator(faults=em.Faults(stall=0.05, stall_cycles=20),
                                        rng=np.random.default_rng(1)))
    run = visual_loop(arm, 0.01, 0.04, cycles=500)
    assert run.stopped_at is not None and "missing in a row" in run.stop_reason
    assert np.all(run.sent[run.stopped_at + 5:] == 0)
    calm = visual_loop(ModelArm(), 0.01, 0.04, cycles=100)
    assert calm.stopped_at is None and calm.stop_reason is None


def test_the_loop_needs_an_arm_that_is_not_running():
    arm = ModelArm()
    with arm:
        with pytest.raises(ValueError, match="running"):
            visual_loop(arm, 0.01, 0.04, cycles=10)
    with pytest.raises(TypeError, match="arm"):
        visual_loop("robot", 0.01, 0.04)
    with pytest.raises(ValueError, match="axis"):
        visual_loop(ModelArm(), 0.01, 0.04, axis="w")
    with pytest.raises(TypeError, match="rng"):
        visual_loop(ModelArm(), 0.01, 0.04, noise_px=0.5)


def test_the_other_axes_and_the_progress_callback():
    calls = []
    run = visual_loop(ModelArm(), 0.01, 0.04, n=5, cycles=50, axis="rz", progress=lambda k, n: calls.append(k))
    ref = sim.simulate(motion.Step(0.01), 0.04, n=5, duration=51 * T1)
    assert np.max(np.abs(run.x_c - ref.x_c1[1:51])) < 1e-15
    assert calls == list(range(5, 50, 5)) + [50]


def test_open_arm_makes_each_kind_and_reaches_a_port_only_when_given_one(monkeypatch):
    assert isinstance(open_arm(model=True), ModelArm)
    with pytest.raises(ValueError, match="model"):
        open_arm("/dev/ttyS0", model=True)
    server = EmulatorServer(em.Emulator()).start()
    try:
        monkeypatch.setenv(PORT_VARIABLE, server.url)
        driver = open_arm()  # the environment names a port: still the in-process emulator
        assert isinstance(driver, AlterDriver) and isinstance(driver.link, InProcessLink)
        robot = open_arm(server.url)
        assert isinstance(robot.link, SerialLink) and robot.link.url == server.url
        with robot:
            assert robot.source == "emulator"  # the emulator says so in its answer to START
        robot.close()
    finally:
        server.close()


def test_a_cycle_row_has_a_value_per_column():
    arm = ModelArm()
    with arm:
        row = cycle_row(arm.step([1e-3, 0, 0, 0, 0, 0]), 0.002, 0.14)
    assert len(row) == len(COLUMNS) and row[COLUMNS.index("vision")] == 0.002
    assert row[COLUMNS.index("sent_x")] == 1e-3 and row[COLUMNS.index("seq")] == 1
    assert math.isnan(cycle_row(_a_cycle())[COLUMNS.index("vision")])  # no measurement given
    with pytest.raises(TypeError, match="cycle"):
        cycle_row("cycle")


def _a_cycle():
    arm = ModelArm()
    with arm:
        return arm.step(np.zeros(6))


def test_an_interrupted_run_ramps_the_arm_to_rest_and_keeps_every_cycle(tmp_path):
    # Ctrl-C in a notebook raises KeyboardInterrupt in the loop: the arm must still stop within the limits
    from labkit.recording import load as load_recording

    limits = Limits(max_accel=0.2)  # a correction of 0.8 mm per tick takes a ramp of several ticks to stop
    arm = open_arm(limits=limits)
    ran = []
    arm.observers.append(ran.append)

    def progress(done, total):
        if done >= 10:  # mid-step: the corrections are large
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        visual_loop(arm, 0.010, 0.08, 5, 300, out=tmp_path / "r.txt", progress=progress)
    assert not arm.running and arm.stopped_cleanly
    rec = load_recording(tmp_path / "r.txt")
    assert len(rec) == len(ran) > 10  # the cycles run, the stop's ramp included
    sent, dstep = rec["sent_x"], limits.max_accel[0] * arm.T1 ** 2
    assert abs(sent[9]) > 2 * dstep and abs(sent[-1]) <= dstep + 1e-12
    assert np.all(np.abs(np.diff(sent[9:])) <= dstep + 1e-12)


def test_an_interrupt_taken_as_the_arm_starts_still_stops_it():
    # the driver defers Ctrl-C during START and raises it once the arm is running
    arm = interrupted_as_it_starts(open_arm())
    with pytest.raises(KeyboardInterrupt):
        visual_loop(arm, 0.010, 0.04, 5, 50)
    assert not arm.running and arm.stopped_cleanly
