"""Pole placement by the Diophantine equation (eq. 2), checked independently."""

import warnings

import control
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from labkit import analysis as A
from labkit import design as D
from labkit import metrics, models
from labkit.polynomials import CommonFactorError, poly_from_roots, solve_diophantine, sylvester_matrix


def test_eq2_coefficients_match_the_hand_derivation():
    # (z^3 - z^2)(z^2 + p1 z + p2) + (4z + 1)(q0 z^2 + q1 z + q2) = (z - 0.1)^5
    #   = z^5 - 0.5 z^4 + 0.1 z^3 - 0.01 z^2 + 0.0005 z - 0.00001
    # z^0: q2 = -1e-5;  z^1: q1 + 4 q2 = 5e-4 -> q1 = 5.4e-4;  z^4: p1 - 1 = -0.5
    # z^3: p2 - p1 + 4 q0 = 0.1;  z^2: -p2 + q0 + 4 q1 = -0.01 -> p2 = q0 + 0.01216,
    # so 5 q0 = 0.58784.
    pp = D.pole_placement(models.design_plant(5), [0.1] * 5)
    q0 = 0.58784 / 5
    np.testing.assert_allclose(pp.q, [q0, 5.4e-4, -1e-5], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(pp.p, [1.0, 0.5, q0 + 0.01216], rtol=1e-12)
    assert (pp.p1, pp.p2) == pytest.approx((0.5, q0 + 0.01216), rel=1e-12)


def test_eq2_structure_and_closed_loop_polynomial():
    P = models.design_plant(5)
    tf = D.pole_placement(P, [0.1] * 5).to_tf()
    num, den = np.asarray(tf.num[0][0]), np.asarray(tf.den[0][0])
    assert len(num) == 3 and len(den) == 3 and den[0] == 1.0  # (q0 + q1 z^-1 + q2 z^-2)/(1 + p1 z^-1 + p2 z^-2)
    chi = A.characteristic_polynomial(tf, P)
    np.testing.assert_allclose(chi, np.poly([0.1] * 5), rtol=0, atol=1e-9)


def test_sylvester_solve_matches_a_symbolic_solve():
    z = sp.symbols("z")
    p1, p2, q0, q1, q2 = sp.symbols("p1 p2 q0 q1 q2")
    A, B = z**3 - z**2, 4 * z + 1
    Acl = (z - sp.Rational(1, 10)) ** 5
    eqs = sp.Poly(sp.expand(A * (z**2 + p1 * z + p2) + B * (q0 * z**2 + q1 * z + q2) - Acl), z).all_coeffs()
    sol = sp.solve(eqs, [p1, p2, q0, q1, q2], dict=True)[0]
    num = solve_diophantine([1, -1, 0, 0], [4, 1], np.poly([0.1] * 5), 2, 2)
    np.testing.assert_allclose(num.x, [1.0, float(sol[p1]), float(sol[p2])], rtol=1e-12)
    np.testing.assert_allclose(num.y, [float(sol[q0]), float(sol[q1]), float(sol[q2])], rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("seed", range(3))
def test_sylvester_matrix_is_the_product_map(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=4), rng.normal(size=3)
    x, y = rng.normal(size=3), rng.normal(size=4)
    M = sylvester_matrix(a, b, 2, 3)
    np.testing.assert_allclose(M @ np.concatenate([x, y]), np.polyadd(np.polymul(a, x), np.polymul(b, y)), atol=1e-12)


def _roots(draw, k, lo=-0.95, hi=0.95):
    """k real roots, or conjugate pairs, inside (lo, hi) × (lo, hi)."""
    out = []
    while len(out) < k:
        if k - len(out) >= 2 and draw(st.booleans()):
            re = draw(st.floats(lo, hi))
            im = draw(st.floats(0.05, 0.6))
            out += [complex(re, im), complex(re, -im)]
        else:
            out.append(complex(draw(st.floats(lo, hi)), 0))
    return out


@st.composite
def plant_and_poles(draw):
    n = draw(st.integers(1, 4))
    # biproper plants (deg B = deg A) on purpose, besides strictly proper ones
    m = draw(st.integers(0, n))
    # plant poles may be unstable or integrating; zeros may be non-minimum-phase
    a_roots = _roots(draw, n, -1.5, 1.5)
    b_roots = _roots(draw, m, -2.0, 2.0)
    # keep zeros away from poles, or the problem is (nearly) the common-factor case
    assume(all(abs(zb - za) >= 0.2 for zb in b_roots for za in a_roots))
    gain = draw(st.floats(0.2, 5.0)) * draw(st.sampled_from([-1, 1]))
    integral = draw(st.booleans())
    extra = draw(st.integers(0, 1))
    k = 2 * n - 1 + int(integral) + extra
    poles = _roots(draw, k, -0.9, 0.9)
    if draw(st.booleans()):
        # repeated poles on purpose: one pole (or conjugate pair) repeated to fill the list
        base = poles[:2] if abs(poles[0].imag) > 0 else poles[:1]
        poles = (base * k)[:k]
        if len(poles) % 2 == 1 and abs(poles[-1].imag) > 0:
            poles[-1] = complex(poles[-1].real, 0)
    # closed-loop poles strictly inside the unit circle (others are refused)
    poles = [p if abs(p) < 0.95 else p * 0.9 / abs(p) for p in poles]
    A = np.real(np.poly(a_roots))
    B = gain * np.real(np.poly(b_roots)) if b_roots else np.array([gain])
    return control.tf(B, A, 0.14), poles, integral


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(plant_and_poles())
def test_property_closed_loop_polynomial_is_the_requested_one(case):
    P, poles, integral = case
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ctl = D.pole_placement(P, poles, integral=integral)
    except ValueError as exc:
        # only the biproper algebraic-loop case (1 + C(∞)·P(∞) = 0) may be refused
        assert "biproper" in str(exc) and len(P.num[0][0]) == len(P.den[0][0])
        assume(False)
    # warned exactly when the Sylvester system is ill-conditioned
    assert any(issubclass(w.category, RuntimeWarning) for w in caught) == (ctl.condition > D.CONDITION_WARNING)
    # causal: the difference equation needs no future error; q and p in powers of
    # z^-1 with p0 = 1, so x^u_k depends on e_k … e_{k-m} and past commands only
    assert ctl.p[0] == pytest.approx(1.0) and len(ctl.q) <= len(ctl.p)
    tf = ctl.to_tf()
    num, den = np.asarray(tf.num[0][0]), np.asarray(tf.den[0][0])
    num = num[np.argmax(np.abs(num) > 0):] if np.any(num) else num
    den = den[np.argmax(np.abs(den) > 0):]
    assert len(num) <= len(den) and abs(den[0]) > 1e-12  # deg num <= deg den, untrimmed padding removed
    if integral:
        assert abs(np.polyval(den, 1.0)) < 1e-9  # the integrator is in the controller
    chi = A.characteristic_polynomial(ctl, P)
    want = poly_from_roots(poles)
    scale = max(1.0, np.max(np.abs(want)), ctl.condition * 1e-12)
    np.testing.assert_allclose(chi, want, atol=1e-8 * scale, rtol=0)


def test_integral_design_removes_the_ramp_error():
    P = models.design_plant(5)
    plain = D.pole_placement(P, [0.1] * 5)
    integ = D.pole_placement(P, [0.1] * 6, integral=True)
    m0 = metrics.loop_ramp_metrics(A.closed_loop(plain, P), slope=0.01)
    m1 = metrics.loop_ramp_metrics(A.closed_loop(integ, P), slope=0.01)
    assert m0.steady_state_error > 1e-4
    assert m1.steady_state_error == 0.0 and m1.settled


def test_more_poles_than_minimal_give_a_proper_controller():
    P = models.design_plant(5)
    ctl = D.pole_placement(P, [0.2] * 7)
    np.testing.assert_allclose(A.characteristic_polynomial(ctl, P), np.poly([0.2] * 7), atol=1e-9)


def test_biproper_plant():
    P = control.tf([1.0, -0.5], [1.0, -0.9], 0.1)
    ctl = D.pole_placement(P, [0.3])
    np.testing.assert_allclose(A.characteristic_polynomial(ctl, P), [1.0, -0.3], atol=1e-12)


def test_common_factor_is_refused_with_its_root():
    # (z - 0.5) in numerator and denominator: that mode cannot be moved
    P = control.tf(np.polymul([1, -0.5], [4, 1]), np.polymul([1, -0.5], [1, -1, 0, 0]), 0.14)
    with pytest.raises(CommonFactorError, match="share the root") as info:
        D.pole_placement(P, [0.1] * 7)
    assert np.min(np.abs(info.value.roots - 0.5)) < 1e-6


def test_diophantine_solver_detects_a_singular_sylvester_matrix():
    # a = (z - 1)(z - 0.5), b = z - 0.5: a·x + b·y always has the factor z - 0.5
    with pytest.raises(CommonFactorError, match="share a factor") as info:
        solve_diophantine([1, -1.5, 0.5], [1, -0.5], [1, 0, 0, 0], 1, 1)
    assert np.min(np.abs(info.value.roots - 0.5)) < 1e-6


@pytest.mark.parametrize(
    "poles, match",
    [([0.1] * 4, "at least 5"), ([0.1, 0.1, 0.1, 0.2 + 0.1j, 0.3], "conjugate"), ([0.1] * 4 + [np.nan], "finite")],
)
def test_ill_posed_requests(poles, match):
    with pytest.raises(ValueError, match=match):
        D.pole_placement(models.design_plant(5), poles)


def test_bad_plants():
    with pytest.raises(ValueError, match="discrete"):
        D.pole_placement(control.tf([1], [1, 1]), [0.1])
    with pytest.raises(ValueError, match="improper"):
        D.pole_placement(control.tf([1, 0, 0], [1, 0.5], 0.1), [0.1])
    with pytest.raises(TypeError):
        D.pole_placement("plant", [0.1])


def test_exact_plant_with_a_round_off_pair_is_refused_then_designed_on_the_minimal_model():
    # the exact resampled plant keeps a near-cancelling pole/zero pair; the pair must
    # be named, not silently inflate the design
    Pe = models.design_plant(5, exact=True)
    with pytest.raises(CommonFactorError, match="minimal=True"):
        D.pole_placement(Pe, [0.1] * 5)
    Pm = models.design_plant(5, exact=True, minimal=True)
    ctl = D.pole_placement(Pm, [0.1] * 5)
    np.testing.assert_allclose(A.characteristic_polynomial(ctl, Pm), np.poly([0.1] * 5), atol=1e-9)
    assert len(ctl.q) == 3 and len(ctl.p) == 3


@pytest.mark.parametrize("n", range(3, 10))
def test_minimal_exact_plant_for_every_n(n):
    Pm = models.design_plant(n, exact=True, minimal=True)
    ctl = D.pole_placement(Pm, [0.1] * 5)
    np.testing.assert_allclose(A.characteristic_polynomial(ctl, Pm), np.poly([0.1] * 5), atol=1e-9)


def test_repeated_complex_pair_and_biproper_plant():
    P = control.tf([2.0, -0.4, 0.1], [1.0, -1.5, 0.7], 0.1)  # biproper, deg 2
    pair = [0.3 + 0.2j, 0.3 - 0.2j]
    ctl = D.pole_placement(P, pair * 2 + [0.1])
    np.testing.assert_allclose(A.characteristic_polynomial(ctl, P), np.real(np.poly(pair * 2 + [0.1])), atol=1e-10)


def test_integral_flag_must_be_a_bool():
    with pytest.raises(TypeError, match="True or False"):
        D.pole_placement(models.design_plant(5), [0.1] * 6, integral="no")


@pytest.mark.parametrize("bad", [1.0, -1.2, 0.8 + 0.7j])
def test_unstable_closed_loop_poles_are_refused(bad):
    poles = [0.1] * 3 + ([bad, np.conj(bad)] if isinstance(bad, complex) else [bad, 0.1])
    with pytest.raises(ValueError, match="unstable closed loop"):
        D.pole_placement(models.design_plant(5), poles)


def test_near_common_root_warns_with_the_condition_number():
    # zero 1e-5 from the pole at 0.5: solvable, but huge gains
    P = control.tf([1.0, -0.5 + 1e-5], [1.0, -1.5, 0.5], 0.1)
    with pytest.warns(RuntimeWarning, match="ill-conditioned") as rec:
        ctl = D.pole_placement(P, [0.1] * 3)
    assert ctl.condition > D.CONDITION_WARNING and "condition number" in str(rec[0].message)
    assert np.max(np.abs(ctl.q)) > 1e3
    # the paper's design is far from the threshold: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert D.pole_placement(models.design_plant(5), [0.1] * 5).condition < 100


def test_plant_zero_at_one_clashes_with_the_requested_integrator():
    P = control.tf([1.0, -1.0], [1.0, -0.2, -0.3], 0.1)
    with pytest.raises(ValueError, match="zero at z = 1.*integrator"):
        D.pole_placement(P, [0.1] * 4, integral=True)
    D.pole_placement(P, [0.1] * 3)  # fine without the integrator


def test_error_messages_of_the_polynomial_helpers():
    from labkit.polynomials import loop_polynomial

    with pytest.raises(ValueError, match=r"conjugate 0\.2-0\.1j"):
        poly_from_roots([0.2 + 0.1j])
    # a = z^2 - 1 (deg 2), b = z (deg 1): x of degree 1 needs y of degree 1 = deg a - 1
    with pytest.raises(ValueError, match=r"deg y = deg a - 1 \(= 1\)"):
        solve_diophantine([1, 0, -1], [1, 0], [1, 0, 0, 0], 1, 2)
    np.testing.assert_allclose(solve_diophantine([1, 0, -1], [1, 0], [1, 0, 0, 0], 1, 1).x, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(loop_polynomial([2.0], [1.0], [1.0], [2.0, -1.0]), [1.0, 0.5])
