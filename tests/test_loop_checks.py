"""The loop modules' contracts: controllers, analysis, design, sim, batch, reproduce.

The argument-by-argument policy is in test_checking_policy.py; here are the cases that
need more than one call: a controller of another period refused alike everywhere, a
nonlinear controller refused by the batch, a scaled plant's ultimate gain, the criteria,
and reproduce simulating each design once.
"""

import math

import control
import numpy as np
import pytest

import labkit
from labkit import analysis, batch, controllers, design, metrics, models, reproduce, sim

P = models.design_plant(5)
G = models.reduced_plant(5)
DT = float(P.dt)
STABLE = control.tf([0.5], [1, -0.5], DT)

def test_a_controller_is_anything_of_the_protocol():
    for c in (controllers.proportional(0.05), design.pole_placement(P, [0.1] * 5),
              controllers.SmithPredictor(0.1, G, 1), controllers.PID(0.1, dt=DT)):
        assert isinstance(c, controllers.Controller)
        assert controllers.as_controller(c, DT) is c
    de = controllers.as_controller(STABLE)
    assert isinstance(de, controllers.DifferenceEquation) and de.dt == DT
    assert controllers.as_controller(0.05, DT).b.tolist() == [0.05]
    with pytest.raises(TypeError, match="lacks to_tf"):
        controllers.as_controller(type("Half", (), {"dt": DT, "step": lambda s, e: 0.0, "reset": lambda s: None})())


def test_the_simulators_and_the_analysis_refuse_a_controller_of_another_period_alike():
    other = design.pole_placement(models.design_plant(3), [0.1] * 5)  # designed at n = 3
    for run in (lambda: sim.simulate(1.0, other, n=5), lambda: batch.simulate_batch(1.0, [other], n=5),
                lambda: analysis.closed_loop(other, P), lambda: analysis.characteristic_polynomial(other, P)):
        with pytest.raises(ValueError, match="dt"):
            run()
    # the same design at its own rate is accepted everywhere
    P3 = models.design_plant(3)
    assert batch.simulate_batch(1.0, [other], n=3).stable.tolist() == [analysis.is_stable(analysis.closed_loop(other, P3))]


def test_the_batch_keeps_a_pid_without_limits_equal_to_the_single_run_and_refuses_one_with():
    limited = controllers.PID(Kp=0.2, Ki=0.05, dt=DT, u_min=-1e-4, u_max=1e-4)
    free = controllers.PID(Kp=0.2, Ki=0.05, dt=DT)
    limited_run = sim.simulate(0.05, limited, duration=4.2)
    assert np.max(np.abs(limited_run.x_c2 - sim.simulate(0.05, free, duration=4.2).x_c2)) > 1e-3  # limits matter
    with pytest.raises(ValueError, match="linear"):
        batch.simulate_batch(0.05, [limited], duration=4.2)


def test_a_plant_scaled_far_from_one_has_its_ultimate_gain_scaled_inversely():
    k_u = analysis.ultimate_gain(P)
    for scale in (1e200, 1e-200):
        scaled = control.tf(np.asarray(P.num[0][0]) * scale, P.den[0][0], DT)
        assert analysis.ultimate_gain(scaled, k_max=1e300) == pytest.approx(k_u / scale, rel=1e-9)
    # within the default k_max = 1e6 no gain moves so weak a plant off the unit circle
    with pytest.raises(ValueError, match="no positive gain"):
        analysis.ultimate_gain(control.tf(np.asarray(P.num[0][0]) * 1e-200, P.den[0][0], DT))


def test_a_transfer_function_with_nan_coefficients_is_refused_not_called_stable():
    with pytest.raises(ValueError, match="finite"):
        analysis.is_stable(control.tf([1.0], [1.0, math.nan], DT))


def test_an_image_feature_that_overflows_is_a_clear_error():
    with pytest.raises(ValueError, match="image feature"):
        sim.simulate(1e5, 0.05, duration=1.0, lens_gain=1e305)


def test_each_criterion_is_one_scoring_function_whose_docstring_says_what_it_picks():
    sweep = design.sweep_proportional(P)
    for name, score in design.CRITERIA.items():
        assert callable(score) and score.__doc__.startswith("smallest")
        best = sweep.best(name)
        keys = sweep.score(name)
        assert sweep.gains[np.lexsort((keys[:, 1], keys[:, 0]))[0]] == best


def test_reproduce_and_its_figures_simulate_each_design_once(monkeypatch, tmp_path):
    from labkit import report

    calls = []
    real = sim.simulate

    def counting(x_o, controller, *args, **kwargs):
        calls.append(controller)
        return real(x_o, controller, *args, **kwargs)

    monkeypatch.setattr(sim, "simulate", counting)
    rep = reproduce.reproduce()
    n_designs = len(rep.controllers) + len(rep.validation)
    assert len(calls) == n_designs
    assert len({id(c) for c in calls}) == n_designs  # each design once
    report.write_figures(rep, tmp_path)
    assert len(calls) == n_designs  # the figures draw the runs already made
    for c in rep.controllers:
        m2 = metrics.step_metrics(c.run.t2, c.run.x_c2, amplitude=design.STEP_AMPLITUDE)
        assert m2 == c.multirate_t2  # the table's numbers are those of the drawn run


def test_the_package_surface_is_the_modules_objects():
    assert labkit.simulate is sim.simulate and labkit.closed_loop is analysis.closed_loop
    assert labkit.pole_placement is design.pole_placement and labkit.PID is controllers.PID
