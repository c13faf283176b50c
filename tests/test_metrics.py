"""labkit.metrics: definitions checked on responses with known answers; bad loops reported, not crashed."""

import math
import warnings

import control
import numpy as np
import pytest

from labkit import analysis as A
from labkit import controllers as C
from labkit import design as D
from labkit import metrics, models


def test_first_order_record_matches_the_closed_forms():
    # y = 1 - exp(-t/tau): rise 10-90 % = tau ln 9, 2 % settling = tau ln 50, IAE = tau
    tau, h = 0.5, 1e-4
    t = np.arange(0, 20 * tau, h)
    m = metrics.step_metrics(t, 1 - np.exp(-t / tau))
    assert m.settled and m.stable is None
    assert m.rise_time == pytest.approx(tau * math.log(9), abs=2 * h)
    assert m.settling_time == pytest.approx(tau * math.log(50), abs=2 * h)
    assert m.overshoot == 0.0
    assert m.iae == pytest.approx(tau, rel=1e-3)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-8)


def test_second_order_overshoot_formula():
    # underdamped 2nd order: overshoot = exp(-pi zeta / sqrt(1 - zeta^2))
    zeta, wn = 0.4, 3.0
    T = control.sample_system(control.tf([wn**2], [1, 2 * zeta * wn, wn**2]), 0.001)
    m = metrics.loop_step_metrics(T)
    assert m.stable and m.settled
    assert m.overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-3)


def test_discrete_first_order_settling_is_counted_in_samples():
    # (1-a)/(z-a) from rest: y_k = 1 - a^k; |e_k| = a^k > 0.02 exactly for
    # k < ln 0.02 / ln a, so the first sample inside for good is k = ceil(ln 0.02 / ln a)
    a, dt = 0.6, 0.14
    T = control.tf([1 - a], [1, -a], dt)
    m = metrics.loop_step_metrics(T)
    k = math.ceil(math.log(0.02) / math.log(a))
    assert m.settling_time == pytest.approx(k * dt)


def test_step_amplitude_and_steady_state_error_of_a_type0_loop():
    # K/(z - 0.5) in unit feedback with K = 0.5: T(1) = 0.5/(0.5 + 0.5) = 0.5
    T = control.feedback(control.tf([0.5], [1, -0.5], 0.1), 1)
    m = metrics.loop_step_metrics(T, amplitude=0.02)
    assert m.steady_state_error == pytest.approx(0.01, rel=1e-12)


@pytest.mark.parametrize("K", [0.2, 1.0])
def test_unstable_and_marginal_loops_are_reported_not_simulated(K):
    # K = 0.2 is beyond K_u ≈ 0.193; K = 1 much further
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = metrics.loop_step_metrics(control.feedback(K * models.design_plant(5), 1))
        r = metrics.loop_ramp_metrics(control.feedback(K * models.design_plant(5), 1))
    assert m == metrics.StepMetrics.unstable()
    assert not m.stable and m.settling_time is None
    assert r == metrics.RampMetrics.unstable()
    assert not A.is_stable(control.tf([1], [1, -1], 0.1))  # pole on the unit circle


def test_diverging_and_nan_records_do_not_crash():
    t = np.arange(100) * 0.14
    m = metrics.step_metrics(t, np.exp(0.3 * t) * np.sin(3 * t))
    assert not m.settled and m.settling_time is None
    y = np.ones(100)
    y[50] = np.nan
    m = metrics.step_metrics(t, y)
    assert not m.settled and m.iae is None
    assert all(v is None or math.isfinite(v) for v in m.as_dict().values() if not isinstance(v, bool))


def test_ramp_error_of_p_control_matches_the_final_value_theorem():
    # 1 - T = (z^3 - z^2)/(z^3 - z^2 + 4Kz + K): (1 - T)/(z - 1) at z = 1 is 1/(5K),
    # so e_ss = slope·dt/(5K)
    K, slope, dt = 0.05, 0.02, 0.14
    T = control.feedback(K * models.design_plant(5), 1)
    m = metrics.loop_ramp_metrics(T, slope=slope)
    assert m.steady_state_error == pytest.approx(slope * dt / (5 * K), rel=1e-9)
    assert m.settled
    # the record-based function agrees with the exact one
    t = np.arange(200) * dt
    y = control.forced_response(T, t, slope * t).outputs
    mr = metrics.ramp_metrics(t, y, slope)
    assert mr.settled and mr.steady_state_error == pytest.approx(m.steady_state_error, rel=1e-6)


def test_ramp_error_of_a_type0_loop_is_infinite():
    T = control.feedback(control.tf([0.5], [1, -0.5], 0.1), 1)
    assert metrics.loop_ramp_metrics(T).steady_state_error == math.inf


def test_bad_input():
    with pytest.raises(ValueError, match="same length"):
        metrics.step_metrics([0, 1, 2], [0, 1])
    with pytest.raises(ValueError, match="increasing"):
        metrics.step_metrics([0, 2, 1], [0, 1, 1])
    with pytest.raises(ValueError, match="discrete"):
        metrics.loop_step_metrics(control.tf([1], [1, 1]))
    with pytest.raises(TypeError):
        metrics.loop_step_metrics("loop")


def test_metrics_of_the_papers_controllers_are_in_the_expected_order():
    P = models.design_plant(5)
    mp = metrics.loop_step_metrics(A.closed_loop(C.proportional(0.05), P))
    mpp = metrics.loop_step_metrics(A.closed_loop(D.pole_placement(P, [0.1] * 5), P))
    # pole placement at 0.1 is faster than the best P (whose slowest poles have |p| ≈ 0.6)
    assert mpp.settling_time < mp.settling_time and mpp.iae < mp.iae


@pytest.mark.parametrize("kw", [dict(amplitude=math.nan), dict(amplitude=math.inf), dict(amplitude=True),
                                dict(duration=math.nan), dict(duration=-1.0), dict(duration="2")])
def test_loop_metrics_refuse_bad_scalars(kw):
    T = A.closed_loop(0.05, models.design_plant(5))
    with pytest.raises((ValueError, TypeError), match="amplitude|duration"):
        metrics.loop_step_metrics(T, **kw)


def test_ramp_and_record_metrics_refuse_bad_scalars_and_shapes():
    T = A.closed_loop(0.05, models.design_plant(5))
    with pytest.raises(ValueError, match="slope"):
        metrics.loop_ramp_metrics(T, slope=math.nan)
    t = np.arange(50) * 0.14
    with pytest.raises(ValueError, match="slope"):
        metrics.ramp_metrics(t, t, slope=math.nan)
    with pytest.raises(ValueError, match="amplitude"):
        metrics.step_metrics(t, np.ones(50), amplitude=math.nan)
    with pytest.raises(ValueError, match="1-D"):
        metrics.step_metrics(t, np.ones((50, 2)))
    with pytest.raises(ValueError, match="1-D"):
        metrics.step_metrics(t.reshape(5, 10), np.ones((5, 10)))


def test_loop_with_an_unspecified_period_is_refused():
    with pytest.raises(ValueError, match="numeric dt"):
        metrics.loop_step_metrics(control.tf([0.5], [1, -0.5], True))
    with pytest.raises(ValueError, match="numeric dt"):
        A.is_stable(control.tf([0.5], [1, -0.5], True))


def test_undershoot_of_a_response_that_first_goes_the_wrong_way():
    # T = (-0.5 z + 1.5)/z^2 from rest: y = 0, -0.5, 1, 1, ... (DC gain 1): 50 % undershoot, no overshoot
    T = control.tf([-0.5, 1.5], [1, 0, 0], 0.14)
    m = metrics.loop_step_metrics(T)
    assert m.stable and m.settled
    assert m.undershoot == pytest.approx(50.0, rel=1e-12) and m.overshoot == 0.0
    t = np.arange(20) * 0.14
    y = np.r_[0.0, -0.5, np.ones(18)]
    assert metrics.step_metrics(t, y).undershoot == pytest.approx(50.0)
    # a falling step that first rises: the same 50 %, measured the other way
    assert metrics.step_metrics(t, -y, amplitude=-1.0).undershoot == pytest.approx(50.0)
    # a monotone response does not undershoot
    assert metrics.step_metrics(t, 1 - 0.5 ** np.arange(20)).undershoot == 0.0


def test_slow_pole_placement_undershoots_without_overshoot():
    # poles at 0.35 need a controller with a negative leading coefficient (q0 < 0): the
    # camera first moves away from the object by about 43 % of the step, and never overshoots
    P = models.design_plant(5)
    m = metrics.loop_step_metrics(A.closed_loop(D.pole_placement(P, [0.35] * 5), P))
    assert m.stable and m.overshoot == pytest.approx(0.0, abs=1e-9)
    assert 40.0 < m.undershoot < 45.0
    assert metrics.loop_step_metrics(A.closed_loop(C.proportional(0.05), P)).undershoot == 0.0
    assert metrics.StepMetrics.unstable().undershoot is None
