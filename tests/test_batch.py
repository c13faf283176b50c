"""labkit.batch: the vectorised simulator gives the single-run simulator's answers."""

import numpy as np
import pytest

from labkit import batch, controllers, motion, sim
from labkit.models import AlterLowLevel


def test_each_set_equals_a_single_run():
    gains = [0.03, 0.05, 0.08, 0.05, 0.05]
    n = [5, 5, 5, 3, 9]
    ratio = [1.0, 1.2, 0.8, 1.0, 1.0]
    delay = [0.0375, 0.0375, 0.0425, 0.0325, 0.0375]
    r = batch.simulate_batch(motion.Ramp(0.05), gains, n=n, duration=400 * 0.028, lens_gain=1000.0,
                             lens_gain_estimate=[1000.0 / q for q in ratio], delay=delay)
    assert r.size == 5 and r.source == "simulation"
    for i in range(5):
        single = sim.simulate(
            motion.Ramp(0.05), gains[i], n=n[i], duration=400 * 0.028,
            lens_gain=1000.0, lens_gain_estimate=1000.0 / ratio[i],
            low_level=AlterLowLevel(delay=delay[i]),
        )
        t2, x_c2 = r.camera(i)
        k = min(t2.size, single.t2.size)
        assert np.allclose(t2[:k], single.t2[:k])
        assert np.max(np.abs(x_c2[:k] - single.x_c2[:k])) < 1e-12


def test_difference_equation_controllers_and_speed_limit():
    c = [controllers.DifferenceEquation([0.12, -0.06], [0.4], 0.14), controllers.proportional(0.05, 0.14)]
    r = batch.simulate_batch(1.0, c, duration=300 * 0.028, speed_limit=0.3)
    for i in range(2):
        single = sim.simulate(1.0, c[i], duration=300 * 0.028, speed_limit=0.3)
        assert np.max(np.abs(r.camera(i)[1] - single.x_c2)) < 1e-12


def test_unstable_sets_are_flagged_not_hidden():
    r = batch.simulate_batch(1.0, [0.05, 0.5], duration=28.0)
    assert r.diverged.tolist() == [False, True]
    assert abs(r.final_error(1.0)[0]) < 1e-6


def test_controller_coefficients_match_transfer_function():
    c = controllers.DifferenceEquation([0.3, 0.1, -0.05], [0.5, -0.1], 0.14)
    b, a = batch.controller_coefficients([c])
    assert np.allclose(b[0], c.b) and np.allclose(a[0], c.a)


@pytest.mark.parametrize("kw, exc", [
    (dict(n=[5, 11]), ValueError),
    (dict(n=[5.5, 5]), TypeError),
    (dict(n=5.0), TypeError),
    (dict(n=["5", "5"]), TypeError),
    (dict(n=True), TypeError),
    (dict(lens_gain_estimate=[1.0, -1.0]), ValueError),
    (dict(lens_gain="1"), TypeError),
    (dict(lens_gain=[1.0, 2j]), TypeError),
    (dict(delay=[0.03, np.nan]), ValueError),
    (dict(delay="0.03"), TypeError),
    (dict(n=[5, 5, 5]), ValueError),
    (dict(duration=0), ValueError),
    (dict(duration=1e8), ValueError),
    (dict(duration="1"), TypeError),
    (dict(divergence_bound=np.nan), ValueError),
    (dict(divergence_bound=-1), ValueError),
    (dict(low_level="fast"), TypeError),
])
def test_bad_batches_are_refused(kw, exc):
    with pytest.raises(exc):
        batch.simulate_batch(1.0, [0.05, 0.06], **kw)


def test_bad_controller_in_batch():
    with pytest.raises(TypeError, match="controller"):
        batch.simulate_batch(1.0, [object()])


def test_spectral_radius_matches_python_control_closed_loop_poles():
    import control

    from labkit import models

    c = controllers.DifferenceEquation([0.12, -0.06], [0.4], 0.14)
    sets = [(3, 0.030, 1.3), (9, 0.045, 1.0), (5, 0.0375, 0.7)]
    c_n = [controllers.retimed(c, s[0] * 0.028) for s in sets]  # the same coefficients at each n
    r = batch.simulate_batch(1.0, c_n, n=[s[0] for s in sets], delay=[s[1] for s in sets],
                             lens_gain=[s[2] for s in sets], lens_gain_estimate=1.0, duration=50 * 0.028)
    rho = r.spectral_radius()
    for i, (n, d, ratio) in enumerate(sets):
        P = models.design_plant(n, exact=True, lens_gain_ratio=ratio, low_level=AlterLowLevel(delay=d))
        C = control.tf(c.to_tf().num[0][0], c.to_tf().den[0][0], n * 0.028)
        assert rho[i] == pytest.approx(np.max(np.abs(control.feedback(C * P, 1).poles())), rel=1e-9)


def test_slowly_unstable_gain_is_unstable_though_not_yet_diverged():
    # K = 0.2 at n = 5 is just past the stability limit (about 0.192): in 1,000 ticks
    # its oscillation grows but stays far below the divergence bound
    r = batch.simulate_batch(1.0, [0.05, 0.2], duration=28.0)
    assert r.stable.tolist() == [True, False]
    assert not r.diverged.any()


@pytest.mark.parametrize("gains, exc", [([], ValueError), ([True, 0.05], TypeError), (np.array([True]), TypeError)])
def test_bad_gain_lists(gains, exc):
    with pytest.raises(exc):
        batch.simulate_batch(1.0, gains)


def test_low_level_of_the_batch_is_used_whole():
    # its delay is the default delay, and its time constants enter the stability check
    ll = AlterLowLevel(delay=0.07, tau1=0.02, tau2=0.03)
    r = batch.simulate_batch(1.0, [0.05, 0.15], duration=200 * 0.028, low_level=ll)
    assert r.delay.tolist() == [0.07, 0.07]
    single = sim.simulate(1.0, 0.05, duration=200 * 0.028, low_level=ll)
    assert np.max(np.abs(r.camera(0).x_c2 - single.x_c2)) < 1e-12

    import control

    from labkit import models

    P = models.design_plant(5, exact=True, low_level=ll)
    rho = np.max(np.abs(control.feedback(0.15 * P, 1).poles()))
    assert r.spectral_radius()[1] == pytest.approx(rho, rel=1e-9)


def test_the_batch_and_the_single_run_take_the_same_argument_names():
    import inspect

    single = inspect.signature(sim.simulate).parameters
    many = inspect.signature(batch.simulate_batch).parameters
    shared = set(single) & set(many)
    assert {"x_o", "n", "duration", "lens_gain", "lens_gain_estimate", "desired", "speed_limit",
            "low_level", "divergence_bound"} <= shared
    for name in shared - {"controller"}:
        assert single[name].default == many[name].default or name == "x_o", name


def test_a_controller_designed_for_another_period_is_refused_per_set():
    with pytest.raises(ValueError, match="set 1: the controller was designed for dt = 0.1 s"):
        batch.simulate_batch(1.0, [controllers.proportional(0.05), controllers.proportional(0.05, dt=0.1)])
    with pytest.raises(ValueError, match="designed for dt = 0.14 s"):
        batch.simulate_batch(1.0, [controllers.proportional(0.05)], n=3)


def test_a_pid_with_limits_is_refused_rather_than_run_without_them():
    pid = controllers.PID(Kp=0.2, Ki=0.05, dt=0.14, u_min=-1e-4, u_max=1e-4)
    with pytest.raises(ValueError, match="linear controllers only"):
        batch.simulate_batch(0.05, [pid])
    free = controllers.PID(Kp=0.2, Ki=0.05, dt=0.14)
    r = batch.simulate_batch(0.05, [free], duration=4.2)
    assert np.max(np.abs(r.camera(0).x_c2 - sim.simulate(0.05, free, duration=4.2).x_c2)) < 1e-12


def test_too_large_a_batch_is_refused_before_any_work():
    with pytest.raises(ValueError, match="limit"):
        batch.simulate_batch(1.0, np.full(10**5, 0.05), duration=28.0 * 300)
