"""labkit.controllers: the difference equation, P design and its criteria (§3.3, §4.2)."""

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import lfilter

from labkit import analysis as A
from labkit import controllers as C
from labkit import design as D
from labkit import models, params


def test_step_returns_python_float_and_matches_its_transfer_function():
    rng = np.random.default_rng(1)
    de = C.DifferenceEquation([0.3, -0.1, 0.05], [0.4, -0.2], dt=0.14)
    e = rng.normal(size=50)
    u = [de.step(x) for x in e]
    assert all(type(v) is float for v in u)
    ref = control.forced_response(de.to_tf(), np.arange(50) * 0.14, e).outputs
    np.testing.assert_allclose(u, ref, atol=1e-12)


def test_reset_forgets_the_past():
    de = C.DifferenceEquation([1.0, 1.0], [0.5])
    first = [de.step(x) for x in (1.0, 0.0, 0.0)]
    de.reset()
    assert [de.step(x) for x in (1.0, 0.0, 0.0)] == first


def test_paper_sign_convention():
    # u_k = a1 u_{k-1} + b0 e_k: an impulse gives b0, a1 b0, a1^2 b0, ...
    de = C.DifferenceEquation([2.0], [0.5])
    assert [de.step(x) for x in (1.0, 0.0, 0.0)] == [2.0, 1.0, 0.5]


def test_from_tf_round_trip():
    tf = control.tf([0.2, 0.1], [1.0, -0.3, 0.02], 0.14)
    de = C.DifferenceEquation.from_tf(tf)
    # (0.2 z + 0.1)/(z^2 - 0.3 z + 0.02) = (0.2 z^-1 + 0.1 z^-2)/(1 - 0.3 z^-1 + 0.02 z^-2)
    np.testing.assert_allclose(de.b, [0.0, 0.2, 0.1])
    np.testing.assert_allclose(de.a, [0.3, -0.02])
    assert de.dt == 0.14


def test_from_tf_refuses_improper_and_continuous():
    with pytest.raises(ValueError, match="improper"):
        C.DifferenceEquation.from_tf(control.tf([1, 0, 0], [1, 0.5], 0.1))
    with pytest.raises(ValueError, match="discrete"):
        C.DifferenceEquation.from_tf(control.tf([1], [1, 1]))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_step_refuses_non_finite_error(bad):
    with pytest.raises(ValueError, match="finite"):
        C.proportional(0.05).step(bad)


def test_bad_construction():
    with pytest.raises(ValueError, match="dt"):
        C.DifferenceEquation([1.0], dt=0)
    with pytest.raises(ValueError, match="finite"):
        C.DifferenceEquation([math.nan])
    with pytest.raises(TypeError):
        C.proportional("0.05")


def test_ultimate_gain_of_the_design_plant_matches_jury():
    # (ultimate_gain stops at spectral radius 1 - 1e-9, hence rel=1e-7)
    # z^3 - z^2 + 4K z + K: Jury's |a0^2 - 1| > |a0 a2 - a1| gives 1 - K^2 > 5K,
    # so K_u = (sqrt(29) - 5)/2; for the delay-free z^2 + (4K-1) z + K, chi(-1) = 2 - 3K.
    assert A.ultimate_gain(models.design_plant(5)) == pytest.approx((math.sqrt(29) - 5) / 2, rel=1e-7)
    assert A.ultimate_gain(models.reduced_plant(5)) == pytest.approx(2 / 3, rel=1e-7)


def _overshoot_pct(K):
    """Independent step overshoot of K·P/(1+K·P), P = (4z+1)/(z^3-z^2), by lfilter."""
    y = lfilter([0, 0, 4 * K, K], [1, -1, 4 * K, K], np.ones(600))
    return 100 * (y.max() - 1)


def test_best_gain_is_the_papers_005_on_a_0005_grid():
    K = D.best_proportional_gain(models.design_plant(5), resolution=0.005)
    assert K == pytest.approx(params.K_BEST, abs=1e-12)


def test_best_gain_on_the_default_grid_is_within_its_resolution_of_005():
    sweep = D.sweep_proportional(models.design_plant(5))
    assert sweep.resolution == pytest.approx(0.001)
    assert abs(sweep.best() - params.K_BEST) <= sweep.resolution + 1e-12


def test_default_criterion_is_the_largest_grid_gain_with_at_most_1pct_overshoot():
    # IAE falls with K up to ~0.07 on this plant, so the IAE-best gain under the 1 %
    # overshoot cap is the last grid point below the K where overshoot reaches 1 %.
    K_cap = brentq(lambda K: _overshoot_pct(K) - 1.0, 0.045, 0.06)
    expected = math.floor(K_cap / 0.001) * 0.001
    assert D.best_proportional_gain(models.design_plant(5)) == pytest.approx(expected, abs=1e-9)


def test_spectral_radius_criterion_finds_the_breakaway_gain():
    # the slowest pole is fastest where two real poles meet: a double root of
    # z^3 - z^2 + 4Kz + K, i.e. a zero of the cubic's discriminant
    def disc(K):
        a, b, c, d = 1.0, -1.0, 4 * K, K
        return 18 * a * b * c * d - 4 * b**3 * d + b**2 * c**2 - 4 * a * c**3 - 27 * a**2 * d**2

    K_break = brentq(disc, 0.03, 0.06)
    K = D.best_proportional_gain(models.design_plant(5), "spectral_radius")
    assert abs(K - K_break) <= 0.001


def test_criteria_move_the_gain_the_documented_way():
    sweep = D.sweep_proportional(models.design_plant(5))
    k = {c: sweep.best(c) for c in D.CRITERIA}
    # overshoot-free and breakaway gains are the gentlest; error integrals accept overshoot
    assert k["spectral_radius"] < k["fastest_without_overshoot"] <= k["settling_time"]
    assert k["settling_time"] < k["itae"] < k["iae"] < k["ise"]
    assert _overshoot_pct(k["iae"]) > 5


def test_unknown_criterion_and_empty_feasible_set():
    with pytest.raises(ValueError, match="criterion must be one of"):
        D.best_proportional_gain(models.design_plant(5), "fastest")
    with pytest.raises(ValueError, match="no gain"):
        D.best_proportional_gain(models.design_plant(5), gains=[0.1, 0.12])


def test_sweep_reports_unstable_gains_as_unstable():
    sweep = D.sweep_proportional(models.design_plant(5), gains=[0.05, 0.3])
    assert sweep.metrics[0].stable and not sweep.metrics[1].stable
    assert sweep.metrics[1].settling_time is None
    assert sweep.spectral_radius[1] > 1


def test_closed_loop_refuses_mismatched_dt():
    with pytest.raises(ValueError, match="dt"):
        A.closed_loop(C.proportional(0.05, dt=0.1), models.design_plant(5))


def test_ultimate_gain_of_a_loop_gain_matches_the_frequency_domain_gain_margin():
    # C·P has the plant's integrator: marginal at K = 0, stable just above; the gain
    # margin python-control finds on the frequency response is the same number
    P = models.design_plant(5)
    L = D.pole_placement(P, [0.1] * 5).to_tf() * P
    assert A.ultimate_gain(L) == pytest.approx(control.stability_margins(L)[0], rel=1e-6)


def test_ultimate_gain_finds_a_narrow_stable_interval():
    # K/(z - a): the closed-loop pole is a - K, inside the unit circle only for
    # a - 1 < K < a + 1, intervals a geometric scan with a ratio 1.2 steps over
    # (the former one returned 0.0 for all three)
    for a in (50.0, 300.0, 1000.0):
        assert A.ultimate_gain(control.tf([1.0], [1.0, -a], 0.1)) == pytest.approx(a + 1, rel=1e-9)
    sweep = D.sweep_proportional(control.tf([1.0], [1.0, -300.0], 0.1), resolution=0.5)
    stable = [K for K, m in zip(sweep.gains, sweep.metrics) if m.stable]
    assert stable == [299.5, 300.0, 300.5]


def test_ultimate_gain_of_a_second_order_plant_with_a_window_of_stability():
    # (z - 0.5)/((z - 1.2)(z - 1.1)): chi = z^2 + (K - 2.3) z + 1.32 - 0.5 K. Jury:
    # |1.32 - 0.5K| < 1 -> 0.64 < K < 4.64; chi(1) = 0.02 + 0.5 K > 0; chi(-1) = 4.62 - 1.5 K > 0
    # -> K < 3.08. Stable exactly for 0.64 < K < 3.08 (a complex pair enters at 0.64).
    P = control.tf([1.0, -0.5], np.poly([1.2, 1.1]), 0.1)
    assert A.ultimate_gain(P) == pytest.approx(3.08, rel=1e-9)
    sweep = D.sweep_proportional(P, resolution=0.1)
    stable = [round(K, 6) for K, m in zip(sweep.gains, sweep.metrics) if m.stable]
    assert stable[0] == 0.7 and stable[-1] == 3.0


def test_no_positive_stabilising_gain_is_a_clear_error():
    with pytest.raises(ValueError, match="no positive gain"):
        A.ultimate_gain(-models.design_plant(5))
    with pytest.raises(ValueError, match="no positive gain"):
        D.sweep_proportional(-models.design_plant(5))
    with pytest.raises(ValueError, match="no positive gain"):
        D.best_proportional_gain(control.tf([-1.0], [1.0, -3.0], 0.1))
    # with explicit gains it is a sweep of unstable loops, not a crash
    sweep = D.sweep_proportional(-models.design_plant(5), gains=[0.01, 0.02])
    assert math.isnan(sweep.ultimate_gain) and not any(m.stable for m in sweep.metrics)


def test_resolution_is_checked():
    P = models.design_plant(5)
    with pytest.raises(ValueError, match="below the ultimate gain"):
        D.sweep_proportional(P, resolution=0.2)
    with pytest.raises(ValueError, match="either gains or resolution"):
        D.sweep_proportional(P, gains=[0.05], resolution=0.001)
    with pytest.raises(ValueError, match="resolution"):
        D.sweep_proportional(P, resolution=-0.001)


def test_closed_loop_takes_a_gain_like_the_simulator():
    P = models.design_plant(5)
    T = A.closed_loop(0.05, P)
    np.testing.assert_allclose(A.characteristic_polynomial(0.05, P), [1.0, -1.0, 0.2, 0.05], atol=1e-15)
    assert control.poles(T) == pytest.approx(control.poles(A.closed_loop(C.proportional(0.05), P)))
    with pytest.raises(TypeError, match="to_tf"):
        A.closed_loop("0.05", P)


def test_one_stability_threshold_everywhere():
    # at the ultimate gain the spectral radius is within 1e-9 of 1: every stability
    # test must call it unstable, and just below it stable
    from labkit import batch, motion

    Pe = models.design_plant(5, exact=True)
    K_u = A.ultimate_gain(Pe)
    for K, expected in ((K_u, False), (K_u * (1 - 1e-6), True)):
        res = batch.simulate_batch(motion.Step(0.01), [K], n=5, duration=50 * 0.028)
        assert res.stable.tolist() == [expected]
        assert A.is_stable(A.closed_loop(K, Pe)) is expected
        assert A.radius_is_stable(res.spectral_radius()[0]) is expected
