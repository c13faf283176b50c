"""The paper's controller results (§4) as this code reproduces them: the computation.

:func:`reproduce` computes, for ``T2 = 5·T1``:

1. the reduced model: the paper's ``(4z+1)/(z(z-1))`` beside the exact resampling;
2. the best proportional gain by :func:`labkit.design.best_proportional_gain`
   (and what the other criteria give);
3. the pole-placement controller of eq. (2) for ``(z - 0.1)^5``: ``q0, q1, q2, p1, p2``,
   the closed loop's characteristic polynomial and poles;
4. the step metrics of P, pole placement, P + Smith and PID + Smith, on the reduced
   model (T2 samples) and on the multirate simulator, both at its T2 samples (the same
   quadrature as the reduced model's, so those two columns compare models) and from
   the continuous camera position (which also shows what happens between samples);
5. the runs behind the figures: P control at K = 0.04 and 0.08 (Fig. 4) and the chain's
   response to a held increment (Fig. 7).

Every design is simulated once; :mod:`labkit.report` turns the result into text, JSON
and figures without simulating again.

The paper gives numbers only for K, the poles and the structure of eq. (2); for the
responses it gives statements (§4.2), checked here against our numbers.

Design choices that are ours, not the paper's (the paper does not say how it tuned
them): the Smith predictor's primary gain and the PID are tuned on the delay-free
model by the same criterion as the P gain (smallest IAE with at most 1 % overshoot).
On :data:`labkit.design.PID_GRID` the best PID has ``Ki = 0``: the "PID + Smith" is in
effect a PD + Smith, and the report says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from labkit import analysis, design, metrics, models, motion, params, sim
from labkit.controllers import SmithPredictor, proportional
from labkit.design import DURATION, PID_GRID, STEP_AMPLITUDE

__all__ = [
    "Check",
    "ControllerResult",
    "ValidationRun",
    "Reproduction",
    "reproduce",
]

#: What counts as a significant improvement of PID + Smith over P + Smith (§4.2's
#: "no significant improvement"): settling sooner by more than one T2, an overshoot
#: lower by more than this many percentage points, or an IAE lower by more than this
#: fraction.
SIGNIFICANT_OVERSHOOT = 1.0
SIGNIFICANT_IAE = 0.10

#: Increment held in the open-loop run of Fig. 7, m/tick.
OPEN_LOOP_INCREMENT = 0.001


@dataclass(frozen=True)
class ControllerResult:
    """One controller of §4.2 and its step metrics.

    Attributes
    ----------
    name : str
    design : str
        How it was designed, in one line.
    reduced : StepMetrics
        On the paper's reduced model, T2 samples of the camera position.
    multirate : StepMetrics
        On the multirate simulator, continuous camera position (fine T1/100 grid).
    multirate_t2 : StepMetrics
        On the multirate simulator, T2 samples of the camera position: the same
        sampling (and IAE quadrature) as ``reduced``, so the difference between the two
        is the difference between the models.
    paper : str
        What §4.2 says about it.
    controller : Controller
        The controller itself.
    run : labkit.sim.SimResult
        Its multirate run (the step of :data:`~labkit.design.STEP_AMPLITUDE`).
    reduced_x_c2 : ndarray
        The reduced model's camera position at ``run.t2``, m.
    """

    name: str
    design: str
    reduced: metrics.StepMetrics
    multirate: metrics.StepMetrics
    multirate_t2: metrics.StepMetrics
    paper: str
    controller: object = field(repr=False, compare=False, default=None)
    run: sim.SimResult | None = field(repr=False, compare=False, default=None)
    reduced_x_c2: np.ndarray | None = field(repr=False, compare=False, default=None)


#: The three measurements each controller is checked on, as (label, ControllerResult field).
MEASUREMENTS = (("reduced", "reduced"), ("multirate, T2", "multirate_t2"), ("multirate, continuous", "multirate"))


@dataclass(frozen=True)
class ValidationRun:
    """P control at one of Fig. 4's gains: the multirate run and the reduced model.

    Attributes
    ----------
    K : float
        The gain, (m/tick)/m.
    source : str
        Where the gain comes from in the paper.
    run : labkit.sim.SimResult
        The multirate run (step of :data:`~labkit.design.STEP_AMPLITUDE`).
    reduced_x_c2 : ndarray
        The reduced model's camera position at ``run.t2``, m.
    """

    K: float
    source: str
    run: sim.SimResult = field(repr=False)
    reduced_x_c2: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class Check:
    """One statement of the paper and whether our numbers agree with it.

    Attributes
    ----------
    statement : str
        What the paper says (§4.2).
    test : str
        The quantitative reading of it that is tested.
    verdict : str
        ``"agrees"`` (every measurement agrees), ``"differs"`` (none does) or
        ``"mixed"`` (some metrics or models agree and others do not).
    evidence : str
        The numbers, on the reduced model and on the multirate model (T2 samples and
        continuous).
    """

    statement: str
    test: str
    verdict: str
    evidence: str

    @property
    def agrees(self) -> bool:
        """Whether the verdict is ``"agrees"``."""
        return self.verdict == "agrees"


def _verdict(oks) -> str:
    oks = list(oks)
    return "agrees" if all(oks) else ("differs" if not any(oks) else "mixed")


def _f(v, unit="", digits=2):
    return "—" if v is None else f"{v:.{digits}f}{unit}"


def _checks(res: dict, T2: float) -> list:
    pp, ps, pid = res["pole placement"], res["P + Smith"], res["PID + Smith"]
    out = []

    oks, ev = [], []
    for label, f in MEASUREMENTS:
        a, b = getattr(pp, f).settling_time, getattr(ps, f).settling_time
        oks.append(a is not None and b is not None and abs(a - b) <= 2 * T2)
        ev.append(f"{_f(a, ' s')} vs {_f(b, ' s')} ({label})")
    out.append(Check(
        "P + Smith reaches the reference after approximately the same time as pole placement",
        "2 % settling times within two T2 periods of each other",
        _verdict(oks),
        "pole placement vs P + Smith: " + "; ".join(ev),
    ))

    oks, ev = [], []
    for label, f in MEASUREMENTS:
        a, b = getattr(pp, f).overshoot, getattr(ps, f).overshoot
        oks.append(a is not None and b is not None and 0 < b <= 5 and b > a)
        ev.append(f"{_f(a, ' %')} vs {_f(b, ' %')} ({label})")
    out.append(Check(
        "a slight overshoot can be appreciated with P + Smith",
        "P + Smith overshoots by more than pole placement, and by at most 5 %",
        _verdict(oks),
        "overshoot pole placement vs P + Smith: " + "; ".join(ev),
    ))

    oks, ev = [], []
    for label, f in MEASUREMENTS:
        a, b = getattr(ps, f), getattr(pid, f)
        parts = [f"rise {_f(a.rise_time)} vs {_f(b.rise_time)} s"]
        for what, x, y, better in (
            ("settling", a.settling_time, b.settling_time, lambda x, y: y < x - T2),
            ("overshoot", a.overshoot, b.overshoot, lambda x, y: y < x - SIGNIFICANT_OVERSHOOT),
            ("IAE", a.iae, b.iae, lambda x, y: y < (1 - SIGNIFICANT_IAE) * x),
        ):
            if x is None or y is None:
                oks.append(y is None)
                parts.append(f"{what} {_f(x)} vs {_f(y)}")
                continue
            improved = better(x, y)
            oks.append(not improved)
            if what == "IAE":
                parts.append(f"IAE {1000 * x:.1f} vs {1000 * y:.1f} mm·s ({100 * (y - x) / x:+.0f} %)")
            elif what == "settling":
                parts.append(f"settling {x:.2f} vs {y:.2f} s")
            else:
                parts.append(f"overshoot {x:.1f} vs {y:.1f} %")
        ev.append(f"{label}: " + ", ".join(parts))
    out.append(Check(
        "PID + Smith: no significant improvement",
        f"on each model, PID + Smith neither settles more than one T2 sooner than P + Smith, "
        f"nor overshoots more than {SIGNIFICANT_OVERSHOOT:g} point less, nor has an IAE more "
        f"than {100 * SIGNIFICANT_IAE:g} % lower",
        _verdict(oks),
        "P + Smith vs PID + Smith: " + "; ".join(ev),
    ))
    return out


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed (see the module docstring).

    Attributes
    ----------
    n : int
    T2 : float
        s.
    paper_plant, exact_plant : control.TransferFunction
        The reduced model ``G'_robot`` at T2: the paper's, and the exact resampling
        without the arm's near-cancelling residual pole-zero pair
        (``models.reduced_plant(n, exact=True, minimal=True)``).
    best_gain : float
        By the default criterion.
    gain_resolution : float
        Sweep spacing.
    gains_by_criterion : dict
        ``criterion -> gain``.
    pole_placement : dict
        ``q0, q1, q2, p1, p2``.
    characteristic_polynomial : list of float
        ``A·P + B·Q`` of the pole-placement loop, monic.
    characteristic_error : float
        Max coefficient difference from ``(z - 0.1)^5``.
    closed_loop_poles : list of complex
        Numerical roots of that polynomial (a five-fold root is ill-conditioned: they
        scatter by about 2e-4 around 0.1 although the coefficients agree to 1e-15).
    exact_pole_placement : dict
        ``q0 … p2`` of the same design on the exact resampled model.
    rounded_design_on_exact_poles : list of complex
        Closed-loop poles when eq. (2), designed on the paper's rounded model, runs
        on the exact model: how much the rounding of ``4z + 1`` matters.
    smith_gain : float
        Primary gain of P + Smith.
    pid : dict
        ``Kp, Ki, Kd`` of PID + Smith, the best of :data:`PID_GRID` (``Ki = 0`` for
        ``n = 5``: in effect PD + Smith).
    controllers : list of ControllerResult
    checks : list of Check
        The §4.2 statements, each tested against our numbers.
    validation : list of ValidationRun
        P control at Fig. 4's gains.
    open_loop : labkit.sim.SimResult
        The chain's response to :data:`OPEN_LOOP_INCREMENT` held from t = 0 (Fig. 7).
    open_loop_reduced : dict
        ``label -> camera position at open_loop.t2`` for the paper's and the exact
        reduced model, m.
    """

    n: int
    T2: float
    paper_plant: control.TransferFunction
    exact_plant: control.TransferFunction
    best_gain: float
    gain_resolution: float
    gains_by_criterion: dict
    pole_placement: dict
    characteristic_polynomial: list
    characteristic_error: float
    closed_loop_poles: list
    exact_pole_placement: dict
    rounded_design_on_exact_poles: list
    smith_gain: float
    pid: dict
    controllers: list
    checks: list
    validation: list = field(repr=False, default_factory=list)
    open_loop: sim.SimResult | None = field(repr=False, default=None)
    open_loop_reduced: dict = field(repr=False, default_factory=dict)


def _pp_dict(pp) -> dict:
    return dict(q0=float(pp.q[0]), q1=float(pp.q[1]), q2=float(pp.q[2]), p1=pp.p1, p2=pp.p2)


def _designs(P, G, K: float, T2: float) -> list:
    """The controllers of §4.2 as ``(name, design, controller, paper)``, and the tunings."""
    poles = [params.POLE_PLACEMENT_POLE] * params.POLE_PLACEMENT_MULTIPLICITY
    pp = design.pole_placement(P, poles)
    K_s = design.best_proportional_gain(G)
    pid_primary = design.tune_pid(G, **PID_GRID)
    pd_note = f" (Ki = 0 won over Ki in {list(PID_GRID['Ki'])}: in effect PD + Smith)" if pid_primary.Ki == 0 else ""
    return [
        ("P (paper K)", f"K = {params.K_BEST:g} (§4.2)", proportional(params.K_BEST, T2),
         f"K = {params.K_BEST:g} gives the best P response"),
        ("P (our K)", f"K = {K:g}, best by {'fastest_without_overshoot'!r}", proportional(K, T2),
         f"K = {params.K_BEST:g} gives the best P response"),
        ("pole placement", "eq. (2), closed loop (z - 0.1)^5", pp,
         "designed for (z - 0.1)^5; compared with P in Fig. 8"),
        ("P + Smith", f"K = {K_s:g} tuned on the delay-free model, model G', delay 1 T2",
         SmithPredictor(proportional(K_s, T2), G, 1),
         "reaches the reference in about the same time as pole placement; slight overshoot"),
        ("PID + Smith",
         f"Kp = {pid_primary.Kp:g}, Ki = {pid_primary.Ki:g} 1/s, Kd = {pid_primary.Kd:g} s, "
         "the grid's best on the delay-free model" + pd_note,
         SmithPredictor(pid_primary, G, 1),
         "no significant improvement"),
    ]


def _step_run(controller, P, n: int):
    """The multirate run of a step and the reduced model's response at its T2 instants."""
    r = sim.simulate(motion.Step(STEP_AMPLITUDE), controller, n=n, duration=DURATION)
    y = STEP_AMPLITUDE * control.step_response(analysis.closed_loop(controller, P), timepts=r.t2).outputs
    return r, np.asarray(y, float)


def _measure(name, design_text, controller, paper, P, n) -> ControllerResult:
    red = metrics.loop_step_metrics(analysis.closed_loop(controller, P), amplitude=STEP_AMPLITUDE)
    r, y = _step_run(controller, P, n)
    mr = metrics.step_metrics(r.t, r.x_c, amplitude=STEP_AMPLITUDE)
    m2 = metrics.step_metrics(r.t2, r.x_c2, amplitude=STEP_AMPLITUDE)
    return ControllerResult(name, design_text, red, mr, m2, paper, controller, r, y)


def _open_loop(n: int):
    """The chain's response to a held increment, and the two reduced models' (Fig. 7)."""
    r = sim.open_loop(OPEN_LOOP_INCREMENT, n=n, duration=1.4)
    reduced = {}
    for label, tf in (("paper (4z+1)/(z(z-1))", models.reduced_plant(n)),
                      ("exact resampling", models.reduced_plant(n, exact=True, minimal=True))):
        reduced[label] = OPEN_LOOP_INCREMENT * np.asarray(control.step_response(tf, timepts=r.t2).outputs, float)
    return r, reduced


def reproduce(n: int = params.N_EXPERIMENT) -> Reproduction:
    """Compute the §4 results for ``T2 = n·T1`` (the paper: ``n = 5``).

    Parameters
    ----------
    n : int
        ``T2/T1``, 3…9.

    Returns
    -------
    Reproduction

    Raises
    ------
    TypeError, ValueError
        If ``n`` is not an integer in 3…9.
    """
    n = models.check_n(n)
    P = models.design_plant(n)
    G = models.reduced_plant(n)
    T2 = float(P.dt)

    sweep = design.sweep_proportional(P)
    by_crit = {c: sweep.best(c) for c in design.CRITERIA}
    K = by_crit["fastest_without_overshoot"]

    poles = [params.POLE_PLACEMENT_POLE] * params.POLE_PLACEMENT_MULTIPLICITY
    designs = _designs(P, G, K, T2)
    pp = designs[2][2]
    chi = analysis.characteristic_polynomial(pp, P)
    want = np.poly(poles)
    chi_err = float(np.max(np.abs(chi - want))) if chi.shape == want.shape else math.inf
    P_exact = models.design_plant(n, exact=True, minimal=True)
    pp_exact = design.pole_placement(P_exact, poles)
    on_exact = np.roots(analysis.characteristic_polynomial(pp, P_exact))

    results = [_measure(*d, P, n) for d in designs]
    validation = [ValidationRun(float(k), k.source, *_step_run(proportional(float(k), T2), P, n))
                  for k in params.K_VALIDATION]
    open_run, open_reduced = _open_loop(n)
    pid_primary = designs[4][2].primary
    return Reproduction(
        n=n, T2=T2, paper_plant=G, exact_plant=models.reduced_plant(n, exact=True, minimal=True),
        best_gain=K, gain_resolution=float(sweep.resolution), gains_by_criterion=by_crit,
        pole_placement=_pp_dict(pp), characteristic_polynomial=chi.tolist(), characteristic_error=chi_err,
        closed_loop_poles=[complex(p) for p in np.roots(chi)],
        exact_pole_placement=_pp_dict(pp_exact),
        rounded_design_on_exact_poles=[complex(p) for p in on_exact],
        smith_gain=float(designs[3][2].primary.b[0]),
        pid=dict(Kp=pid_primary.Kp, Ki=pid_primary.Ki, Kd=pid_primary.Kd),
        controllers=results,
        checks=_checks({c.name: c for c in results}, T2),
        validation=validation, open_loop=open_run, open_loop_reduced=open_reduced,
    )
