"""Smith predictor and PID: step() against to_tf(), the perfect-model property, anti-windup."""

import math

import control
import numpy as np
import pytest

from labkit import analysis as A
from labkit import controllers as C
from labkit import design as D
from labkit import metrics, models, motion, sim

DT = 0.14


def run_loop(controller, plant, r, n):
    """Discrete unit-feedback loop stepped sample by sample through ``controller.step``.

    The plant must be strictly proper (y_k depends on past inputs only), as every
    sampled plant here is. Returns the plant output y_k, k = 0..n-1.
    """
    ss = control.ss(plant)
    A, B, Cm = np.asarray(ss.A), np.asarray(ss.B).ravel(), np.asarray(ss.C).ravel()
    assert np.allclose(ss.D, 0)
    x = np.zeros(A.shape[0])
    controller.reset()
    y = np.empty(n)
    for k in range(n):
        y[k] = Cm @ x
        u = controller.step(r[k] - y[k])
        x = A @ x + B * u
    return y


def test_smith_with_a_perfect_model_is_the_primary_on_the_delay_free_plant():
    G = models.reduced_plant(5)  # delay-free part; the design plant adds the vision delay
    P = models.design_plant(5)
    n, K = 60, 0.12
    r = np.ones(n)
    with_smith = run_loop(C.SmithPredictor(C.proportional(K), G, 1), P, r, n)
    delay_free = run_loop(C.proportional(K), G, r, n)
    np.testing.assert_allclose(with_smith[1:], delay_free[:-1], atol=1e-12)
    assert with_smith[0] == 0.0


def test_smith_with_pid_primary_and_a_longer_delay():
    G = control.tf([0.3], [1, -0.8], DT)
    d = 3
    P = G * control.tf([1], [1, 0, 0, 0], DT)
    prim = C.PID(Kp=1.0, Ki=0.5, Kd=0.05, dt=DT, Tf=0.05)
    n = 80
    r = np.ones(n)
    y_s = run_loop(C.SmithPredictor(prim, G, d), P, r, n)
    y_0 = run_loop(prim, G, r, n)
    np.testing.assert_allclose(y_s[d:], y_0[:-d], atol=1e-10)


def test_smith_to_tf_matches_its_steps():
    s = C.SmithPredictor(C.proportional(0.12), models.reduced_plant(5), 1)
    e = np.random.default_rng(3).normal(size=40)
    u = [s.step(x) for x in e]
    ref = control.forced_response(s.to_tf(), np.arange(40) * DT, e).outputs
    np.testing.assert_allclose(u, ref, atol=1e-12)
    assert all(type(v) is float for v in u)


def test_smith_in_the_multirate_simulator_with_the_exact_model():
    # the simulator's T2 samples follow the exact reduced model, so a Smith predictor
    # built on that model reproduces the delay-free loop one T2 later
    G = models.reduced_plant(5, exact=True)
    res = sim.simulate(motion.Step(0.01), C.SmithPredictor(C.proportional(0.12), G, 1), n=5, duration=6.0)
    T0 = control.feedback(0.12 * G, 1)
    ref = 0.01 * control.step_response(T0, timepts=res.t2).outputs
    np.testing.assert_allclose(res.x_c2[1:], ref[:-1], atol=1e-9)


def test_smith_bad_input():
    G = models.reduced_plant(5)
    with pytest.raises(ValueError, match="strictly proper"):
        C.SmithPredictor(C.proportional(0.1), control.tf([4, 1], [1, -1], DT), 2)
    with pytest.raises(ValueError, match="delay"):
        C.SmithPredictor(C.proportional(0.1), G, 0)
    with pytest.raises(TypeError, match="delay must be an integer in samples"):
        C.SmithPredictor(C.proportional(0.1), G, 1.5)
    with pytest.raises(ValueError, match="delay must be <= 200 samples"):
        C.SmithPredictor(C.proportional(0.1), G, 10**9)
    with pytest.raises(ValueError, match="dt"):
        C.SmithPredictor(C.proportional(0.1, dt=0.1), G, 1)
    with pytest.raises(TypeError, match="step"):
        C.SmithPredictor(object(), G, 1)


def test_pid_unsaturated_matches_its_transfer_function():
    p = C.PID(Kp=0.8, Ki=0.3, Kd=0.1, dt=DT, Tf=0.07)
    e = np.random.default_rng(4).normal(size=60)
    u = [p.step(x) for x in e]
    ref = control.forced_response(p.to_tf(), np.arange(60) * DT, e).outputs
    np.testing.assert_allclose(u, ref, atol=1e-12)


def test_pid_terms_by_hand():
    # Kp=1, Ki=2, Kd=0.5, Tf=0, dt=0.1: u0 = 1 + 2*0.1*1 + 0.5*(1-0)/0.1 = 6.2,
    # u1 (e=1 again) = 1 + 0.4 + 0 = 1.4
    p = C.PID(Kp=1.0, Ki=2.0, Kd=0.5, dt=0.1)
    assert p.step(1.0) == pytest.approx(6.2)
    assert p.step(1.0) == pytest.approx(1.4)


def test_anti_windup_keeps_the_integrator_near_the_limit():
    # a pure integrator held against u_max for 100 steps: with conditional integration
    # it leaves saturation as soon as the error reverses; a wound-up one would need
    # about as many steps as it spent saturated
    p = C.PID(Kp=0.0, Ki=1.0, dt=0.1, u_max=0.1, u_min=-0.1)
    out = [p.step(1.0) for _ in range(100)]
    assert max(out) == 0.1
    # conditional integration: the integrator stopped at the limit, not beyond it
    assert p.integral_state <= 0.1 + 1e-12
    after = [p.step(-1.0) for _ in range(3)]
    assert after[0] < 0.1  # out of saturation at once when the error reverses
    free = C.PID(Kp=0.0, Ki=1.0, dt=0.1)
    for _ in range(100):
        free.step(1.0)
    assert free.step(-1.0) > 9.0  # what the limits saved it from


def test_pid_bad_input():
    with pytest.raises(ValueError, match="u_min < u_max"):
        C.PID(Kp=1, u_min=1, u_max=0)
    with pytest.raises(ValueError, match="Tf"):
        C.PID(Kp=1, Tf=-0.1)
    with pytest.raises(ValueError, match="Kd"):
        C.PID(Kp=1, Kd=math.nan)
    with pytest.raises(ValueError, match="finite"):
        C.PID(Kp=1).step(math.inf)


def test_smith_p_reaches_the_reference_about_as_fast_as_pole_placement():
    # §4.2: "the reference is reached after approximately the same time ... a slight
    # overshoot" for P + Smith against pole placement (z - 0.1)^5
    P, G = models.design_plant(5), models.reduced_plant(5)
    K = D.best_proportional_gain(G)  # the primary tuned on the delay-free model
    m_s = metrics.loop_step_metrics(A.closed_loop(C.SmithPredictor(C.proportional(K), G, 1), P))
    m_p = metrics.loop_step_metrics(A.closed_loop(D.pole_placement(P, [0.1] * 5), P))
    assert abs(m_s.settling_time - m_p.settling_time) <= 2 * DT
    assert 0 < m_s.overshoot <= 1.0 and m_p.overshoot < 1e-9


def test_tune_pid_with_only_kp_agrees_with_the_proportional_sweep():
    # two code paths (PID objects vs the gain sweep), one criterion
    G = models.reduced_plant(5)
    grid = np.round(np.arange(0.05, 0.301, 0.005), 3)
    best = D.tune_pid(G, Kp=grid)
    assert best.Ki == 0.0 and best.Kd == 0.0
    assert best.Kp == pytest.approx(D.best_proportional_gain(G, gains=grid))


def test_tune_pid_refuses_a_grid_where_nothing_qualifies():
    with pytest.raises(ValueError, match="no PID"):
        D.tune_pid(models.design_plant(5), Kp=(0.1, 0.15))


def test_transfer_functions_have_no_spurious_poles():
    # a PD has one pole (the derivative filter's); a Smith predictor on the paper's
    # integrating model has the integrator's z = 1 cancelled: C_s = K z(z-1)·z /
    # (z(z-1)·z + K(4z+1)(z-1)) = K z^2 / (z^2 + 4K z + K)
    pd = C.PID(Kp=0.2, Kd=0.01, dt=DT, Tf=0.02).to_tf()
    assert len(control.poles(pd)) == 1
    K = 0.12
    s = C.SmithPredictor(C.proportional(K), models.reduced_plant(5), 1).to_tf()
    num, den = np.asarray(s.num[0][0]), np.asarray(s.den[0][0])
    np.testing.assert_allclose(num / den[0], [K, 0, 0], atol=1e-12)
    np.testing.assert_allclose(den / den[0], [1, 4 * K, K], atol=1e-12)


def test_tune_pid_refuses_an_empty_grid():
    with pytest.raises(ValueError, match="Kp must not be empty"):
        D.tune_pid(models.reduced_plant(5), Kp=[])
    with pytest.raises(ValueError, match="Kd must not be empty"):
        D.tune_pid(models.reduced_plant(5), Kp=[0.1], Kd=())
