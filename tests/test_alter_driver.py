"""labkit.alter.driver against the in-process emulator: limited, counted, and always stopped.

What the driver and the emulator must do on every transport is in test_alter_link.py;
this file holds what needs the in-process link: hypothesis on the commands and on the
bytes that come back, and faults staged cycle by cycle.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.alter import emulator as em
from labkit.alter import protocol as p
from labkit.alter.driver import MISSED, AlterDriver, AlterFault, InProcessLink
from labkit.alter.limits import Limits

T1 = 0.028
LIMITS = Limits(max_speed=0.2, max_accel=2.0, lower=[-0.2] * 6, upper=[0.2] * 6)
STEP, DSTEP = 0.2 * T1, 2.0 * T1 ** 2


def rig(**emulator_options):
    e = em.Emulator(**emulator_options)
    return e, AlterDriver(InProcessLink(e), limits=LIMITS)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.one_of(st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6),
                          st.lists(st.sampled_from([math.nan, math.inf, 1e308, -1e308, 0.0]), min_size=6, max_size=6)),
                min_size=1, max_size=60))
def test_random_controller_outputs_never_break_a_limit_on_the_wire(commands):
    e, d = rig()
    previous = np.zeros(6)
    with d:
        for c in commands:
            sent = d.step(c).sent
            assert np.all(np.abs(sent) <= STEP + 1e-15) and np.all(np.abs(sent - previous) <= DSTEP + 1e-15)
            previous = sent
    assert np.all(np.abs(e.destination) <= 0.2 + 1e-12)


class NoisyLink(InProcessLink):
    """The emulator's answers with garbage bytes around them, as a noisy serial line gives."""

    def __init__(self, emulator, garbage):
        super().__init__(emulator)
        self.garbage = list(garbage)

    def tick(self, expect=None):
        noise = self.garbage.pop() if self.garbage else b""
        return super().tick(lambda data: expect(noise[: len(noise) // 2] + data + noise[len(noise) // 2:]))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.binary(max_size=80), min_size=1, max_size=40))
def test_garbage_on_the_line_is_counted_never_an_error(garbage):
    e = em.Emulator()
    d = AlterDriver(NoisyLink(e, garbage), limits=LIMITS, max_missed=10**6)
    with d:
        cycles = [d.step([1e-4] + [0.0] * 5) for _ in range(len(garbage) + 5)]
    assert [c.seq % 256 for c in cycles] == e.applied[:len(cycles)]
    assert e.state == em.IDLE and d.counters["sent"] == len(cycles)
    assert d.counters["acked"] <= d.counters["sent"]


def test_missing_acks_in_a_row_start_a_controlled_stop():
    e, d = rig()
    with d:
        for _ in range(20):
            d.step([STEP] + [0.0] * 5)
        e.faults = em.Faults(drop=1.0)  # the link goes quiet
        e._rng = np.random.default_rng(0)
        cycles = [d.step([STEP] + [0.0] * 5) for _ in range(30)]
    assert all(c.flags & MISSED for c in cycles)
    assert cycles[-1].sent[0] == 0 and cycles[5].sent[0] < cycles[4].sent[0] == STEP  # the ramp after 5 misses


def test_a_controller_fault_stops_the_driver_until_rearmed():
    e, d = rig()
    exchange = e.exchange
    with d:
        d.step([1e-4] + [0.0] * 5)
        e.exchange = lambda data: exchange(data) + p.pack(p.Fault(7, "emergency stop"), 0)
        d.step([1e-4] + [0.0] * 5)  # the fault is read in this cycle
        e.exchange = exchange
        with pytest.raises(AlterFault, match="emergency stop"):
            d.step([1e-4] + [0.0] * 5)
    assert e.state == em.IDLE  # still left ALTER
    d.rearm()
    with d:
        assert d.step([0.0] * 6).seq > 0


def test_no_answer_to_start_is_a_fault():
    e = em.Emulator(faults=em.Faults(drop=1.0), rng=np.random.default_rng(0))
    d = AlterDriver(InProcessLink(e), limits=LIMITS)
    with pytest.raises(AlterFault, match="no answer to START"):
        d.start()
    with pytest.raises(AlterFault, match="not running|fault"):
        d.step([0.0] * 6)


@pytest.mark.parametrize("make, exc, match", [
    (lambda: AlterDriver(object()), TypeError, "link must have"),
    (lambda: AlterDriver(InProcessLink(em.Emulator()), limits=0.1), TypeError, "limits must be"),
    (lambda: AlterDriver(InProcessLink(em.Emulator()), max_missed=0), ValueError, "max_missed must be >= 1"),
    (lambda: InProcessLink("emulator"), TypeError, "emulator must be"),
])
def test_bad_arguments(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


class Refusing(em.Emulator):
    """A controller that refuses every correction towards -x (a NAK): sent, never applied."""

    def _handle(self, seq, message, answers, newest):
        if isinstance(message, p.Correction) and message.delta[0] < 0 and self.state == em.ALTER:
            answers.append(p.Nak(seq, em.OUT_OF_ORDER))
            return newest
        return super()._handle(seq, message, answers, newest)


def test_the_box_holds_for_what_the_controller_applied_not_only_for_what_was_sent():
    # Back and forth: the sum sent stays near zero, the sum applied only grows. The box
    # must hold for what the controller applied.
    e = Refusing()
    quick = Limits(max_speed=0.2, max_accel=1e3, lower=[-0.2] * 6, upper=[0.2] * 6)  # sent as asked
    d = AlterDriver(InProcessLink(e), limits=quick, max_missed=10**6)  # a refusal is no acknowledgement
    with d:
        for k in range(400):
            d.step([STEP * (1 if k % 2 else -1)] + [0.0] * 5)
            assert e.offset[0] <= 0.2 + 1e-12
    assert d.limiter.latched and e.offset[0] > 0.15  # it went as far as the box allows, and stopped


def test_stalls_do_not_break_the_box_either():
    e, d = rig(faults=em.Faults(stall=0.05, stall_cycles=8), rng=np.random.default_rng(4))
    d.max_missed = 10**6  # count, do not stop
    with d:
        for k in range(1500):
            d.step([STEP * (1.0 if k % 3 else -0.9)] + [0.0] * 5)  # outward, with steps back
            assert -0.2 - 1e-12 <= e.offset[0] <= 0.2 + 1e-12
    assert d.limiter.latched


def test_an_arm_starts_again_after_a_clean_stop_but_not_after_a_controlled_one():
    e, d = rig()
    for _ in range(2):
        with d:
            assert d.step([1e-4] + [0.0] * 5).sent[0] > 0
        assert d.stopped_cleanly and e.state == em.IDLE
    d.start()
    d.limiter.begin_stop("the vision measurement was too old")
    d.stop()
    with pytest.raises(AlterFault, match="too old.*rearm"):
        d.start()
    d.rearm()
    with d:
        assert d.step([1e-4] + [0.0] * 5).sent[0] > 0


def test_a_start_whose_answers_are_lost_leaves_the_controller_out_of_alter():
    e = em.Emulator(faults=em.Faults(drop=1.0), rng=np.random.default_rng(0))
    d = AlterDriver(InProcessLink(e), limits=LIMITS)
    with pytest.raises(AlterFault, match="no answer to START"):
        d.start()
    assert e.state == em.IDLE  # it heard START and, after it, STOP


def test_a_stop_the_controller_does_not_confirm_is_not_clean():
    e, d = rig()
    d.start()
    d.step([1e-4] + [0.0] * 5)
    e.faults = em.Faults(drop=1.0)
    e._rng = np.random.default_rng(0)
    d.stop()
    assert d.stopped_cleanly is False


# --- a correction the arm cannot take ----------------------------------------------------------

from labkit.alter.arm import REFUSED, open_arm  # noqa: E402
from labkit.alter.driver import KINEMATICS_REASON  # noqa: E402
from labkit.alter.limits import STOPPING  # noqa: E402
from labkit.experiment import visual_loop  # noqa: E402
from labkit.kinematics import Puma560  # noqa: E402

ARM = Puma560()


def near_the_wrist_singularity(link=InProcessLink):
    """The arm with joint 5 at 8 deg; turning the gripper about +y (W) turns joint 5 towards 0."""
    q0 = ARM.ready.copy()
    q0[4] = np.radians(8.0)
    e = em.Emulator(arm=ARM, joints=q0)
    return e, AlterDriver(link(e))


def test_a_refused_correction_stops_the_loop_with_the_reason():
    e, d = near_the_wrist_singularity()
    run = visual_loop(d, 0.1, 0.04, 5, 200, axis="ry")  # the object turned 0.1 rad: the loop follows it
    k = int(np.flatnonzero(run.flags & REFUSED)[0])
    assert np.count_nonzero(run.flags & REFUSED) == 1 and not run.flags[k] & MISSED  # answered, by a NAK
    assert run.stop_reason.startswith("the arm refused the correction: joint 5 would be at 4.")
    assert run.stop_reason.endswith("within 5 deg of the wrist singularity (joints 4 and 6 aligned)")
    assert d.refusal in run.stop_reason and d.counters["refused"] == 1 and d.counters["missing"] == 0
    # nothing after it: no ramp of what the controller refused, only zeros, flagged as the stop
    assert run.sent[k] > 0 and not run.sent[k + 1:].any() and np.all(run.flags[k + 1:] & STOPPING)
    assert run.stopped_at == k + 1 and d.stopped_cleanly and e.state == em.IDLE
    assert len(e.refused) == 1 and e.applied[-1] != e.refused[0][0]
    assert np.degrees(e.joints[4]) >= 5.0  # the arm held where it was allowed to be
    with pytest.raises(AlterFault, match="held \\(the arm refused the correction: joint 5"):
        d.start()
    d.rearm()
    with d:
        assert d.step([0.0, 0.0, 0.0, 0.0, -1e-3, 0.0]).flags & REFUSED == 0  # away from it is taken
    assert d.refusal is None and d.stopped_cleanly


class Terse(InProcessLink):
    """A link that carries the NAK's code only, as the serial line does."""

    refusal = None


def test_a_link_that_carries_only_the_code_still_stops_with_what_it_means():
    e, d = near_the_wrist_singularity(Terse)
    with d:
        cycles = [d.step([0.0, 0.0, 0.0, 0.0, 0.004, 0.0]) for _ in range(20)]
    assert any(c.flags & REFUSED for c in cycles)
    assert d.limiter.reason == f"the arm refused the correction: {KINEMATICS_REASON}" and d.refusal == KINEMATICS_REASON


def test_the_in_process_link_tells_why_and_the_arm_is_reachable_through_it():
    d = open_arm(arm=ARM)
    emulator = d.link.emulator
    assert emulator.arm is ARM and d.link.refusal(3) is None
    with d:
        d.step([1e-3, 0.0, 0.0, 0.0, 0.0, 0.0])
        for _ in range(60):
            d.step([0.0] * 6)
    assert d.source == "emulator"
    H = ARM.forward(emulator.joints)  # the protocol carries no joints: read in-process
    assert np.allclose(H[:3, 3] - ARM.forward(ARM.ready)[:3, 3], [1e-3, 0, 0], atol=1e-6)
    emulator.refused.append((7, "joint 1 would be at 161.0 deg"))
    assert d.link.refusal(7) == "joint 1 would be at 161.0 deg"


@pytest.mark.parametrize("make, exc, match", [
    (lambda: open_arm(arm="puma560"), TypeError, "arm must be a labkit.kinematics.Puma560"),
    (lambda: open_arm(arm=ARM, emulator=em.Emulator()), ValueError, "arm is the default emulator's"),
    (lambda: open_arm("loop://", arm=ARM), ValueError, "arm is the default emulator's: got Puma560 with a port"),
    (lambda: open_arm(model=True, arm=ARM), ValueError, "no arm"),
    (lambda: InProcessLink(em.Emulator()).refusal("3"), TypeError, "seq must be an integer"),
    (lambda: InProcessLink(em.Emulator()).refusal(256), ValueError, "seq must be <= 255"),
])
def test_bad_arm_arguments(make, exc, match):
    with pytest.raises(exc, match=match):
        make()
