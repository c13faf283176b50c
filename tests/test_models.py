"""labkit.models: G_arm (eq. 1), the exact ALTER low level, the reduced and design plants."""

import math

import control
import numpy as np
import pytest

from labkit import models, params

T1, D = float(params.T1), float(params.ALTER_DELAY)
TAU1, TAU2 = float(params.TAU1), float(params.TAU2)


def arm_step_response(t):
    """Closed form of the unit step response of 1/((1+τ1 s)(1+τ2 s)), t in s (0 for t < 0)."""
    t = np.asarray(t, float)
    s = 1 - (TAU2 * np.exp(-t / TAU2) - TAU1 * np.exp(-t / TAU1)) / (TAU2 - TAU1)
    return np.where(t >= 0, s, 0.0)


def response_to_held_increment(n, j, delay=D):
    """Camera position at j·T2 after one unit increment held over [0, T2): the PC adds it at
    ticks 0 … n-1 and each addition reaches the servos `delay` later (§3.1)."""
    T2 = n * T1
    return sum(arm_step_response(j * T2 - (i * T1 + delay)) for i in range(n))


def pulse_response(sys, k):
    u = np.zeros(k)
    u[0] = 1.0
    return control.forced_response(sys, T=np.arange(k) * sys.dt, U=u).outputs.ravel()


def test_G_arm_is_eq1():
    G = models.G_arm()
    assert np.allclose(G.den[0][0], [TAU1 * TAU2, TAU1 + TAU2, 1.0])
    assert np.allclose(G.num[0][0], [1.0])
    assert sorted(np.real(G.poles())) == pytest.approx([-1 / TAU1, -1 / TAU2])
    assert control.dcgain(G) == pytest.approx(1.0)


def test_arm_reaches_destination_within_the_27ms_of_section_3_1():
    # §3.1: 27 ms after the servos get the destination the robot is guaranteed there;
    # eq. (1) gives 98.4 % of the way at 27 ms (closed form above).
    t, y = control.step_response(models.G_arm(), T=np.linspace(0, 0.05, 5001))
    assert np.allclose(y, arm_step_response(t), atol=1e-9)
    assert y[np.searchsorted(t, 0.027)] > 0.98


def test_delay_split_into_whole_ticks_and_fraction():
    ll = models.AlterLowLevel()
    assert ll.m == 1
    assert ll.eps == pytest.approx(0.0095)
    assert ll.n_states == 4


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.028, 0.0325, D, 0.0425, 0.07])
def test_low_level_pulse_response_at_T1_equals_closed_form(delay):
    # one increment at tick 0: the destination steps by 1 and stays (integrator), and
    # reaches the servos `delay` later
    ll = models.AlterLowLevel(delay=delay)
    y = pulse_response(ll.discrete(), 12)
    expected = arm_step_response(np.arange(12) * T1 - delay)
    assert np.allclose(y, expected, atol=1e-12)


def test_arm_step_gives_exp_and_held_response():
    ll = models.AlterLowLevel()
    Phi, Gam = ll.arm_step(0.004)
    assert Gam[0] == pytest.approx(float(arm_step_response(0.004)), abs=1e-12)
    Phis, Gams = ll.arm_step([0.0, 0.004])
    assert np.allclose(Phis[0], np.eye(2)) and np.allclose(Gams[1], Gam)
    with pytest.raises(ValueError):
        ll.arm_step(-1.0)


def test_paper_reduced_plant_for_n5_is_4z_plus_1_over_z_z_minus_1():
    G = models.reduced_plant(5)
    assert G.dt == pytest.approx(0.14)
    assert np.allclose(G.num[0][0], [4, 1])
    assert np.allclose(G.den[0][0], [1, -1, 0])


@pytest.mark.parametrize("n", range(3, 10))
def test_paper_form_is_n_minus_1_z_plus_1(n):
    G = models.reduced_plant(n)
    assert np.allclose(G.num[0][0], [n - 1, 1]) and np.allclose(G.den[0][0], [1, -1, 0])
    assert G.dt == pytest.approx(n * T1)


@pytest.mark.parametrize("n", range(3, 10))
def test_exact_reduced_plant_matches_continuous_chain(n):
    G = models.reduced_plant(n, exact=True)
    assert G.dt == pytest.approx(n * T1)
    y = pulse_response(G, 8)
    expected = [response_to_held_increment(n, j) for j in range(8)]
    assert np.allclose(y, expected, atol=1e-10)


def test_exact_numerator_is_close_to_the_paper_rounding():
    # The pulse response at T2 is the numerator's first coefficients: the first four
    # increments arrive within the period (n-1 = 4 in the paper), the fifth after it.
    y = pulse_response(models.reduced_plant(5, exact=True), 4)
    b1 = response_to_held_increment(5, 1)
    assert y[1] == pytest.approx(b1, abs=1e-12)
    assert 3.9 < b1 < 4.0
    assert y[2] == pytest.approx(5.0, abs=1e-9)  # integrator: all five increments in
    # the exact step response of the reduced model differs from the paper's by < 0.06 m/m
    paper = pulse_response(models.reduced_plant(5), 4)
    assert np.max(np.abs(paper - y)) < 0.06


def test_design_plant_adds_vision_delay_and_lens_gain_ratio():
    P = models.design_plant(5)
    assert np.allclose(P.num[0][0], [4, 1]) and np.allclose(P.den[0][0], [1, -1, 0, 0])
    P2 = models.design_plant(5, lens_gain_ratio=1.25)
    assert np.allclose(P2.num[0][0], [5, 1.25])
    Pe = models.design_plant(5, exact=True)
    assert np.allclose(pulse_response(Pe, 6)[1:], pulse_response(models.reduced_plant(5, exact=True), 5), atol=1e-12)


@pytest.mark.parametrize("bad, exc", [(2, ValueError), (10, ValueError), (5.0, TypeError), ("5", TypeError), (True, TypeError), (None, TypeError)])
def test_bad_n_is_refused(bad, exc):
    with pytest.raises(exc, match="n = T2/T1"):
        models.reduced_plant(bad)
    with pytest.raises(exc):
        models.design_plant(bad, exact=True)


@pytest.mark.parametrize("ratio", [0, -1, math.nan, math.inf])
def test_bad_lens_gain_ratio_is_refused(ratio):
    with pytest.raises(ValueError, match="lens_gain_ratio"):
        models.design_plant(5, lens_gain_ratio=ratio)


@pytest.mark.parametrize("kw", [dict(delay=-0.01), dict(delay=math.nan), dict(T1=0), dict(tau1=-1), dict(tau2=math.inf)])
def test_bad_low_level_parameters_are_refused(kw):
    with pytest.raises(ValueError):
        models.AlterLowLevel(**kw)


def test_low_level_tf_has_no_round_off_terms():
    G = models.AlterLowLevel().tf()
    num = np.asarray(G.num[0][0])
    assert num[0] == pytest.approx(0.9413, abs=1e-4)  # 94 % of an increment by the next tick
    assert np.allclose(pulse_response(G, 10), pulse_response(models.AlterLowLevel().discrete(), 10), atol=1e-12)


@pytest.mark.parametrize("n", range(3, 10))
def test_minimal_exact_model_drops_only_the_arm_residual(n):
    G = models.reduced_plant(n, exact=True)
    Gm = models.reduced_plant(n, exact=True, minimal=True)
    # integrator times two increments: (b1 z + (n - b1)) / (z (z - 1)), b1 from the chain
    assert np.allclose(Gm.den[0][0], [1, -1, 0])
    b1, b0 = Gm.num[0][0]
    assert b1 == pytest.approx(response_to_held_increment(n, 1), abs=1e-6 * n)
    assert b1 + b0 == pytest.approx(n, abs=1e-12)
    assert np.max(np.abs(pulse_response(G, 30) - pulse_response(Gm, 30))) < 1e-6 * n


def test_minimal_model_with_a_long_delay_keeps_the_whole_pulse_response():
    ll = models.AlterLowLevel(delay=0.2)  # longer than T2 = 84 ms at n = 3
    G = models.reduced_plant(3, exact=True, low_level=ll)
    Gm = models.reduced_plant(3, exact=True, low_level=ll, minimal=True)
    assert np.max(np.abs(pulse_response(G, 30) - pulse_response(Gm, 30))) < 3e-6
    assert pulse_response(Gm, 3).tolist() == [0.0, 0.0, 0.0]  # first arrival at 200 ms, after 168 ms
    with pytest.raises(ValueError, match="exact=True"):
        models.reduced_plant(5, minimal=True)
    with pytest.raises(TypeError, match="minimal"):
        models.reduced_plant(5, exact=True, minimal="yes")
    with pytest.raises(TypeError, match="exact"):
        models.reduced_plant(5, exact="no")
