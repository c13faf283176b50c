"""labkit.alter.driver against the in-process emulator: limited, counted, and always stopped."""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.alter import emulator as em
from labkit.alter import protocol as p
from labkit.alter.driver import MISSED, AlterDriver, AlterFault, InProcessLink
from labkit.alter.limits import REJECTED, Limits
from labkit.models import AlterLowLevel

T1 = 0.028
LIMITS = Limits(max_speed=0.2, max_accel=2.0, lower=[-0.2] * 6, upper=[0.2] * 6)
STEP, DSTEP = 0.2 * T1, 2.0 * T1 ** 2


def rig(**emulator_options):
    e = em.Emulator(**emulator_options)
    return e, AlterDriver(InProcessLink(e), limits=LIMITS)


def test_a_run_follows_the_model_and_leaves_alter_at_the_end():
    e, d = rig()
    u = 1e-4 * np.sin(np.arange(150) / 10)
    with d:
        assert e.state == em.ALTER
        positions = [d.step([uk, 0, 0, 0, 0, 0]).position[0] for uk in u]
    assert e.state == em.IDLE and not d.running
    assert d.counters["missing"] == 0 and d.counters["acked"] == d.counters["sent"]
    y = control.forced_response(AlterLowLevel().discrete(), T=np.arange(151) * T1, U=np.append(u, 0)).outputs
    assert np.max(np.abs(np.array(positions) - y[1:])) < 1e-15  # the acked position is the model's


def test_an_exception_in_the_block_still_ramps_to_zero_and_leaves_alter():
    e, d = rig()
    with pytest.raises(ZeroDivisionError):
        with d:
            for _ in range(20):  # 20 ticks: 0.1 m, well inside the box
                d.step([STEP] + [0.0] * 5)
            1 / 0
    assert e.state == em.IDLE and not d.running
    # the ramp: from a full step down within the acceleration limit; the last step to
    # zero is not sent, because a tick without a correction adds nothing
    assert len(e.applied) == 20 + math.ceil(STEP / DSTEP) - 1
    for _ in range(20):
        e.exchange()
    assert e.position[0] == pytest.approx(e.destination[0], abs=1e-12)


def test_a_command_that_is_not_finite_is_never_sent():
    e, d = rig()
    with d:
        for bad in ([math.nan] * 6, [math.inf] + [0.0] * 5, "0.001", None):
            c = d.step(bad)
            assert c.flags & REJECTED and not c.sent.any()
    assert not e.destination.any()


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


def test_with_faults_at_20_percent_every_correction_is_applied_once_in_order():
    rng = np.random.default_rng(11)
    faults = em.Faults(drop=0.2, duplicate=0.2, corrupt=0.2, delay=0.2)
    e, d = rig(faults=faults, rng=np.random.default_rng(3))
    d.max_missed = 10**6  # count, do not stop
    seqs, total = [], 0.0
    with d:
        for _ in range(2000):
            c = d.step([float(rng.normal(0, 1e-4))] + [0.0] * 5)
            seqs.append(c.seq)
            total += c.sent[0]
    # each once, in the order sent (the faults are on the answers; the stop's ramp follows)
    assert e.applied[:2000] == [s % 256 for s in seqs] and len(e.applied) == d.counters["sent"]
    assert np.all(np.diff(seqs) == 1)  # the cycle numbers rise by one, past the wire's 255
    assert e.destination[0] == pytest.approx(total, abs=1e-12)
    c = d.counters
    assert c["missing"] > 0 and c["duplicate"] > 0 and c["late"] > 0 and c["bad_frames"] > 0
    assert c["acked"] <= c["sent"]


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
    link = d.link
    with d:
        d.step([1e-4] + [0.0] * 5)
        link._in += p.pack(p.Fault(7, "emergency stop"), 0)
        d.step([1e-4] + [0.0] * 5)  # the fault is read in this cycle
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
