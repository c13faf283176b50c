"""labkit.alter.limits: whatever a controller asks for, what may be sent respects every limit."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.alter import limits as L

T1 = 0.028
LIMITS = L.Limits(max_speed=0.2, max_accel=2.0, lower=[-0.05] * 6, upper=[0.05] * 6, stale_after=0.3, stop_after=1.0)
STEP, DSTEP = 0.2 * T1, 2.0 * T1 ** 2
EPS = 1e-15

requests = st.one_of(
    st.lists(st.floats(-0.02, 0.02), min_size=6, max_size=6),
    st.lists(st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 1.0]), min_size=6, max_size=6),
    st.sampled_from([None, "0.001", [0.001] * 5, [True] * 6, [1j] * 6, np.zeros((2, 3)), np.array(["0.001"] * 6),
                     np.ones(6, bool)]),
)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(requests, st.floats(0.0, 2.0)), min_size=1, max_size=120))
def test_every_correction_let_through_respects_every_limit(ticks):
    lim = L.Limiter(LIMITS, T1)
    previous = np.zeros(6)
    for request, age in ticks:
        out = lim.limit(request, age)
        v = out.correction
        assert v.shape == (6,) and np.all(np.isfinite(v))
        assert np.all(np.abs(v) <= STEP + EPS)
        assert np.all(np.abs(v - previous) <= DSTEP + EPS)
        assert np.all(lim.destination >= -0.05 - EPS) and np.all(lim.destination <= 0.05 + EPS)
        previous = v


def test_an_absurd_request_is_rejected_and_a_large_one_clipped():
    lim = L.Limiter(LIMITS, T1)
    clipped = lim.limit([50 * STEP] + [0.0] * 5, 0.0)  # a large error: the limits clip it
    assert clipped.flags & L.SPEED and not clipped.flags & L.REJECTED and clipped.correction[0] > 0
    absurd = lim.limit([0.0] * 5 + [-101 * STEP], 0.0)  # a controller gone wrong: nothing of it moves
    assert absurd.flags & L.REJECTED and absurd.correction[5] == 0
    assert np.abs(absurd.correction[0] - clipped.correction[0]) <= DSTEP + EPS  # x ramps, it does not jump


def test_a_request_that_is_not_six_finite_numbers_is_rejected_not_sent():
    lim = L.Limiter(LIMITS, T1)
    for bad in ([math.nan] * 6, [0.001] * 5, "0.001", None, [True] * 6, np.array(["0.001"] * 6), np.ones(6, bool)):
        out = lim.limit(bad, 0.0)
        assert out.flags & L.REJECTED and not out.correction.any()


def test_a_stale_measurement_ramps_the_correction_to_zero_and_an_older_one_stops():
    lim = L.Limiter(LIMITS, T1)
    for _ in range(10):
        lim.limit([STEP] + [0.0] * 5, 0.0)
    out = lim.limit([STEP] + [0.0] * 5, 0.5)
    assert out.flags & L.STALE and 0 < out.correction[0] < STEP  # braking, not a jump
    for _ in range(40):
        out = lim.limit([STEP] + [0.0] * 5, 2.0)
    assert out.flags & L.STOPPING and not out.correction.any() and lim.stopped
    # a stop holds until re-armed, even when fresh measurements come back
    assert not lim.limit([STEP] + [0.0] * 5, 0.0).correction.any()
    lim.rearm()
    assert lim.limit([STEP] + [0.0] * 5, 0.0).correction[0] > 0


def test_the_workspace_box_latches_and_the_arm_stops_inside_it():
    lim = L.Limiter(LIMITS, T1)
    flags = 0
    for _ in range(200):
        out = lim.limit([STEP] + [0.0] * 5, 0.0)
        flags |= out.flags
    assert lim.latched and flags & L.WORKSPACE and not out.correction.any()
    assert 0.04 < lim.destination[0] <= 0.05  # braked to rest before the wall
    with pytest.raises(ValueError, match="at rest"):
        lim2 = L.Limiter(LIMITS, T1)
        lim2.limit([STEP] + [0.0] * 5, 0.0)
        lim2.rearm()
    lim.rearm()
    assert lim.limit([-STEP] + [0.0] * 5, 0.0).correction[0] < 0  # away from the wall again


def test_a_fast_request_is_clipped_to_the_speed_and_the_acceleration_limits():
    lim = L.Limiter(LIMITS, T1)
    out = lim.limit([0.1] + [0.0] * 5, 0.0)  # 18 times the step: large, not absurd
    assert out.flags & L.SPEED and out.flags & L.ACCEL and out.correction[0] == pytest.approx(DSTEP)


@pytest.mark.parametrize("make, exc, match", [
    (lambda: L.Limits(max_speed=0.0), ValueError, "max_speed must be > 0"),
    (lambda: L.Limits(max_accel="1"), TypeError, "max_accel must hold"),
    (lambda: L.Limits(lower=[0.1] * 6, upper=[0.0] * 6), ValueError, "box is empty"),
    (lambda: L.Limits(max_speed=[0.1] * 4), ValueError, "one value or six"),
    (lambda: L.Limits(stale_after=1.0, stop_after=0.5), ValueError, "stop_after must be >= 1"),
    (lambda: L.Limiter("limits", T1), TypeError, "limits must be"),
    (lambda: L.Limiter(LIMITS, 0.0), ValueError, "T1 must be > 0 s"),
    (lambda: L.Limiter(LIMITS, T1, start=[1.0] * 6), ValueError, "outside the workspace box"),
    (lambda: L.Limiter(LIMITS, T1).limit([0.0] * 6, -1.0), ValueError, "vision_age must be >= 0 s"),
    (lambda: L.Limiter(LIMITS, T1).limit([0.0] * 6, "0"), TypeError, "vision_age must be a number in s"),
])
def test_bad_limits_are_refused(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_the_limits_are_described_in_their_units():
    import re

    from labkit.alter.commands import describe_limits

    limits = L.Limits(max_speed=(0.05, 0.05, 0.04, 0.1, 0.1, 0.2), max_accel=2.5, lower=[-0.02] * 3 + [-0.05] * 3,
                      upper=[0.03] * 3 + [0.05] * 3, stale_after=0.4, stop_after=1.2, absurd=50)
    text = "\n".join(describe_limits(limits))
    assert "50/50/40 mm/s (x, y, z), 0.1/0.1/0.2 rad/s (rx, ry, rz)" in text
    assert "2.5 m/s² (x, y, z), 2.5 rad/s²" in text
    box = re.findall(r"(\w+) ([+-][\d.]+)\.\.([+-][\d.]+) (mm|rad)", text)
    assert [(a, float(lo), float(hi), u) for a, lo, hi, u in box] == \
        [(a, -20.0, 30.0, "mm") for a in ("x", "y", "z")] + [(a, -0.05, 0.05, "rad") for a in ("rx", "ry", "rz")]
    assert "after 0.4 s" in text and "after 1.2 s" in text and "over 50 times" in text


@pytest.mark.parametrize("gain", [0.04, 0.08])
def test_a_first_session_s_limits_let_the_live_step_through_and_hold_a_larger_one(gain):
    from labkit.alter.arm import open_arm
    from labkit.experiment import visual_loop

    def step(size):
        arm = open_arm(limits=L.FIRST_SESSION)
        try:
            return visual_loop(arm, size, gain, 5, 150)
        finally:
            arm.close()

    ten = step(0.010)
    assert not np.any(ten.flags & (L.SPEED | L.ACCEL | L.WORKSPACE)) and ten.stopped_at is None
    assert abs(ten.x_c[-1] - 0.010) < 1e-4
    far = step(0.050)  # a step past the box: the limiter latches and the arm stays inside
    assert np.any(far.flags & L.WORKSPACE) and np.max(far.x_c) <= 0.020 + 1e-9
