"""labkit.sim: the multirate simulator of Fig. 3 is exact, and refuses bad input."""

import math

import control
import numpy as np
import pytest

from labkit import controllers, models, motion, params, sim

T1, D = float(params.T1), float(params.ALTER_DELAY)


def closed_loop_T2(n, K, x_o_samples, ratio=1.0):
    """Camera position at the T2 instants from the exact reduced model in closed loop.

    With the design plant P = ratio·z^-1·G'(z) and the controller C, the camera position
    is x_c = G'·C·e and e = ratio·z^-1·x_o - P·u, so x_c/x_o = P·C/(1 + P·C).
    """
    P = models.design_plant(n, exact=True, lens_gain_ratio=ratio)
    T = control.feedback(K * P, 1)
    t = np.arange(x_o_samples.size) * n * T1
    return control.forced_response(T, t, x_o_samples).outputs


@pytest.mark.parametrize("n", range(3, 10))
def test_T2_samples_equal_the_exact_reduced_model_in_closed_loop(n):
    r = sim.simulate(motion.Step(0.1), 0.05, n=n, duration=10.0)
    expected = closed_loop_T2(n, 0.05, np.full(r.t2.size, 0.1))
    assert np.max(np.abs(r.x_c2 - expected)) < 1e-9


def test_T2_samples_with_lens_gain_error_and_a_sinusoid():
    m = motion.Sinusoid(0.05, 0.3)
    r = sim.simulate(m, 0.08, n=5, duration=15.0, lens_gain=2000, lens_gain_estimate=1600)
    expected = closed_loop_T2(5, 0.08, m(r.t2), ratio=2000 / 1600)
    assert np.max(np.abs(r.x_c2 - expected)) < 1e-9


def rk4_loop(K, n, duration, h, x_o=1.0):
    """An independent fine-step simulation of the Fig. 3 loop (RK4 on eq. 1, events at
    the ticks, the servo instants and the grabs), for comparison with the exact one."""
    s1, sd, s2 = round(T1 / h), round(D / h), round(n * T1 / h)
    tau1, tau2 = float(params.TAU1), float(params.TAU2)

    def f(x, r):
        return np.array([x[1], (r - x[0] - (tau1 + tau2) * x[1]) / (tau1 * tau2)])

    steps = round(duration / h)
    x = np.zeros(2)
    sent = {}  # fine step at which the servos take a destination -> destination
    dest = cmd = pending = 0.0
    servo = 0.0
    out = np.empty(steps)
    for i in range(steps):
        if i % s2 == 0:  # grab, and the controller acts on the previous image
            cmd = K * pending
            pending = x_o - x[0]
        if i % s1 == 0:
            dest += cmd
            sent[i + sd] = dest
        servo = sent.pop(i, servo)
        out[i] = x[0]
        k1 = f(x, servo)
        k2 = f(x + h / 2 * k1, servo)
        k3 = f(x + h / 2 * k2, servo)
        k4 = f(x + h * k3, servo)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(steps) * h, out


def test_continuous_trace_agrees_with_independent_fine_step_integration():
    h = T1 / 560  # 0.05 ms: divides T1 and the 9.5 ms fraction of the delay
    t_ref, x_ref = rk4_loop(0.08, 5, 2.8, h)
    r = sim.simulate(1.0, 0.08, n=5, duration=2.8, points_per_tick=28)
    ours = np.interp(t_ref[::20], r.t, r.x_c)
    assert np.allclose(r.t, t_ref[::20][: r.t.size])
    assert np.max(np.abs(ours - x_ref[::20])) < 1e-6
    # and the trace passes through the T1 and T2 samples
    assert np.allclose(r.x_c[::28], r.x_c1, atol=1e-12)
    assert np.allclose(r.x_c1[:: r.n], r.x_c2[: r.x_c1[:: r.n].size], atol=1e-12)


def test_result_signals_are_consistent():
    r = sim.simulate(1.0, 0.05, n=5, duration=28.0)
    assert r.t1.size == 1000 and r.t2.size == 200 and r.t.size == 28000
    assert r.T2 == pytest.approx(0.14) and r.source == "simulation"
    # the increment is the controller's command, held for the n ticks of its period
    assert np.allclose(r.increment1, np.repeat(r.command2, 5))
    assert np.allclose(r.destination1, np.cumsum(r.increment1))
    # the error reaching the controller is the previous image's estimate
    assert r.error2[0] == 0.0
    assert np.allclose(r.error2[1:], (r.x_o2 - r.x_c2)[:-1])
    assert np.allclose(r.pixels2, 2000 * (r.x_o2 - r.x_c2))
    assert r.x_c2[-1] == pytest.approx(1.0, abs=1e-6)


def test_speed_limit_clips_the_increment_and_slows_the_move():
    free = sim.simulate(1.0, 0.05, duration=10.0)
    limited = sim.simulate(1.0, 0.05, duration=10.0, speed_limit=0.25)
    assert np.max(np.abs(limited.increment1)) == pytest.approx(0.25 * T1)
    assert limited.saturated2.any() and not free.saturated2.any()
    assert np.max(np.abs(np.diff(limited.destination1))) <= 0.25 * T1 + 1e-15
    # slower: it is further from the object one second in
    i = np.searchsorted(free.t2, 1.0)
    assert abs(1 - limited.x_c2[i]) > abs(1 - free.x_c2[i])


def test_desired_relative_position_is_held():
    r = sim.simulate(0.0, 0.05, duration=20.0, desired=0.02)
    # the camera moves so that the object is 2 cm ahead of it: x_o - x_c = desired
    assert r.x_c2[-1] == pytest.approx(-0.02, abs=1e-6)


def test_controller_object_is_reset_and_used():
    # a controller with memory: without the reset the second run would start from the
    # first run's past errors and commands
    c = controllers.DifferenceEquation([0.12, -0.06], [0.4], 0.14)
    a = sim.simulate(1.0, c, duration=5.0)
    b = sim.simulate(1.0, c, duration=5.0)
    assert np.array_equal(a.x_c2, b.x_c2)
    P = models.design_plant(5, exact=True)
    T = control.feedback(c.to_tf() * P, 1)
    assert np.max(np.abs(control.forced_response(T, a.t2, np.ones(a.t2.size)).outputs - a.x_c2)) < 1e-9
    assert np.allclose(sim.simulate(1.0, controllers.proportional(0.05, 0.14), duration=5.0).x_c2,
                       sim.simulate(1.0, 0.05, duration=5.0).x_c2)


def test_pixel_noise_is_seeded():
    a = sim.simulate(1.0, 0.05, duration=3.0, noise_px=0.5, rng=np.random.default_rng(1))
    b = sim.simulate(1.0, 0.05, duration=3.0, noise_px=0.5, rng=np.random.default_rng(1))
    assert np.array_equal(a.x_c, b.x_c)
    assert not np.allclose(a.x_c2, sim.simulate(1.0, 0.05, duration=3.0).x_c2)
    with pytest.raises(TypeError, match="rng"):
        sim.simulate(1.0, 0.05, duration=3.0, noise_px=0.5)


@pytest.mark.parametrize("n, exc", [(2, ValueError), (10, ValueError), (4.5, TypeError), ("5", TypeError)])
def test_bad_n(n, exc):
    with pytest.raises(exc, match="n = T2/T1"):
        sim.simulate(1.0, 0.05, n=n)


@pytest.mark.parametrize("duration, exc", [(-1.0, ValueError), (math.nan, ValueError), (0, ValueError), ("long", TypeError)])
def test_bad_duration(duration, exc):
    with pytest.raises(exc, match="duration"):
        sim.simulate(1.0, 0.05, duration=duration)


def test_nan_in_signals_is_refused():
    with pytest.raises(ValueError, match="NaN|finite"):
        sim.simulate(motion.Samples([0, 1, 2], [0, math.nan, 1]), 0.05)
    with pytest.raises(ValueError, match="finite"):
        sim.simulate(math.nan, 0.05)
    with pytest.raises(ValueError, match="NaN|finite"):
        motion.Step(1.0)(np.array([0.0, math.nan]))


def test_non_callable_controller_is_refused():
    class NoStep:
        step = 3

        def reset(self):
            pass

    for bad in [NoStep(), "0.05", None, object()]:
        with pytest.raises(TypeError, match="controller"):
            sim.simulate(1.0, bad)


def test_controller_returning_nan_stops_the_run():
    class Broken:
        dt = 0.14

        def to_tf(self):
            raise NotImplementedError

        def reset(self):
            pass

        def step(self, e):
            return math.nan

    with pytest.raises(ValueError, match="non-finite command"):
        sim.simulate(1.0, Broken())


@pytest.mark.parametrize("kw, exc, message", [
    (dict(lens_gain=0), ValueError, "lens_gain must be > 0"),
    (dict(lens_gain_estimate=-2), ValueError, "lens_gain_estimate must be > 0"),
    (dict(speed_limit=0), ValueError, "speed_limit must be > 0"),
    (dict(desired=math.inf), ValueError, "desired must be finite"),
    (dict(noise_px=-1), ValueError, "noise_px must be >= 0"),
    (dict(points_per_tick=0), ValueError, "points_per_tick"),
    (dict(low_level="fast"), TypeError, "AlterLowLevel"),
    (dict(divergence_bound=0), ValueError, "divergence_bound"),
])
def test_bad_parameters(kw, exc, message):
    with pytest.raises(exc, match=message):
        sim.simulate(1.0, 0.05, **kw)


def test_controller_designed_for_another_n_is_refused():
    with pytest.raises(ValueError, match="designed for dt = 0.14 s"):
        sim.simulate(1.0, controllers.proportional(0.05, 0.14), n=3)


def test_controller_returning_a_non_number_is_refused():
    class Stringly:
        dt = 0.14

        def to_tf(self):
            raise NotImplementedError

        def reset(self):
            pass

        def step(self, e):
            return "0.01"

    with pytest.raises(TypeError, match="not a number"):
        sim.simulate(1.0, Stringly())


@pytest.mark.parametrize("K", [0.3, 50.0, 1000.0])
def test_unstable_gain_stops_safely_and_says_so(K):
    r = sim.simulate(1.0, K, duration=28.0)
    assert r.diverged
    assert np.all(np.abs(r.x_c2) <= 1e6) and np.all(np.isfinite(r.x_c))
    assert r.t2.size < 200 and r.t1.size <= r.t2.size * 5 and r.t.size == r.t1.size * 28
    assert not sim.simulate(1.0, 0.05, duration=28.0).diverged


def test_plot_draws_the_three_kinds_of_samples():
    import matplotlib

    matplotlib.use("Agg")
    r = sim.simulate(0.01, 0.05, duration=2.0)
    ax = r.plot(show_object=False)
    labels = [l.get_label() for l in ax.get_lines()]
    assert len(labels) == 3 and any("T1" in l for l in labels) and any("T2" in l for l in labels)
    # positions in mm, as every figure of the course
    assert ax.get_ylabel() == "position (mm)"
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), 1000 * r.x_c1)


def test_default_lens_gain_is_that_of_the_default_camera_at_48_cm():
    from labkit.vision import Camera

    assert Camera.pal().lens_gain(0.48) == pytest.approx(sim.DEFAULT_LENS_GAIN)
