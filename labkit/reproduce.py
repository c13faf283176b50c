"""``python -m labkit reproduce``: the paper's controller results (§4) as this code reproduces them.

:func:`reproduce` computes, for ``T2 = 5·T1``:

1. the reduced model: the paper's ``(4z+1)/(z(z-1))`` beside the exact resampling;
2. the best proportional gain by :func:`labkit.controllers.best_proportional_gain`
   (and what the other criteria give);
3. the pole-placement controller of eq. (2) for ``(z - 0.1)^5``: ``q0, q1, q2, p1, p2``,
   the closed loop's characteristic polynomial and poles;
4. the step metrics of P, pole placement, P + Smith and PID + Smith, on the reduced
   model (T2 samples) and on the multirate simulator, both at its T2 samples (the same
   quadrature as the reduced model's, so those two columns compare models) and from
   the continuous camera position (which also shows what happens between samples).

The paper gives numbers only for K, the poles and the structure of eq. (2); for the
responses it gives statements (§4.2), printed beside our numbers.

Design choices that are ours, not the paper's (the paper does not say how it tuned
them): the Smith predictor's primary gain and the PID are tuned on the delay-free
model by the same criterion as the P gain (smallest IAE with at most 1 % overshoot).
On :data:`PID_GRID` the best PID has ``Ki = 0``: the "PID + Smith" is in effect a
PD + Smith, and the report says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import control
import numpy as np

from labkit import controllers as C
from labkit import metrics, models, motion, params, sim

__all__ = [
    "Check",
    "ControllerResult",
    "Reproduction",
    "reproduce",
    "format_text",
    "as_json",
    "check_figures_directory",
    "write_figures",
]

#: Step of the object position used for the responses, m. The paper does not give
#: its amplitude; without the speed limit the loop is linear, so it only scales.
STEP_AMPLITUDE = 0.05

#: Length of the simulated responses, s (every design settles within 2 s).
DURATION = 4.2

#: What counts as a significant improvement of PID + Smith over P + Smith (§4.2's
#: "no significant improvement"): settling sooner by more than one T2, an overshoot
#: lower by more than this many percentage points, or an IAE lower by more than this
#: fraction.
SIGNIFICANT_OVERSHOOT = 1.0
SIGNIFICANT_IAE = 0.10

#: PID grid for the PID + Smith design: Kp in (m/tick)/m, Ki in 1/s, Kd in s.
PID_GRID = dict(Kp=np.round(np.arange(0.05, 0.301, 0.01), 3), Ki=(0.0, 0.01, 0.02, 0.05), Kd=(0.0, 0.005, 0.01, 0.02))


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
    controller : object
        The controller itself.
    """

    name: str
    design: str
    reduced: metrics.StepMetrics
    multirate: metrics.StepMetrics
    multirate_t2: metrics.StepMetrics
    paper: str
    controller: object = field(repr=False, compare=False, default=None)


#: The three measurements each controller is checked on, as (label, ControllerResult field).
MEASUREMENTS = (("reduced", "reduced"), ("multirate, T2", "multirate_t2"), ("multirate, continuous", "multirate"))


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


def _coeffs(tf):
    return (np.asarray(tf.num[0][0], float).tolist(), np.asarray(tf.den[0][0], float).tolist())


def _exact_reduced(n):
    # the exact model without the arm's near-cancelling residual pole/zero pair
    return models.reduced_plant(n, exact=True, minimal=True)


def _pp_dict(pp) -> dict:
    return dict(q0=float(pp.q[0]), q1=float(pp.q[1]), q2=float(pp.q[2]), p1=pp.p1, p2=pp.p2)


def reproduce(n: int = params.N_EXPERIMENT) -> Reproduction:
    """Compute the §4 results for ``T2 = n·T1`` (the paper: ``n = 5``).

    Returns
    -------
    Reproduction
    """
    n = models.check_n(n)
    P = models.design_plant(n)
    G = models.reduced_plant(n)
    T2 = float(P.dt)

    sweep = C.sweep_proportional(P)
    by_crit = {c: sweep.best(c) for c in C.CRITERIA}
    K = by_crit["fastest_without_overshoot"]

    pp = C.pole_placement(P, [params.POLE_PLACEMENT_POLE] * params.POLE_PLACEMENT_MULTIPLICITY)
    chi = C.characteristic_polynomial(pp, P)
    want = np.poly([params.POLE_PLACEMENT_POLE] * params.POLE_PLACEMENT_MULTIPLICITY)
    chi_err = float(np.max(np.abs(chi - want))) if chi.shape == want.shape else math.inf

    P_exact = models.design_plant(n, exact=True, minimal=True)
    pp_exact = C.pole_placement(P_exact, [params.POLE_PLACEMENT_POLE] * params.POLE_PLACEMENT_MULTIPLICITY)
    on_exact = np.roots(C.characteristic_polynomial(pp, P_exact))

    K_s = C.best_proportional_gain(G)
    pid_primary = C.tune_pid(G, **PID_GRID)

    designs = [
        ("P (paper K)", f"K = {params.K_BEST:g} (§4.2)", C.proportional(params.K_BEST, T2),
         f"K = {params.K_BEST:g} gives the best P response"),
        ("P (our K)", f"K = {K:g}, best by {'fastest_without_overshoot'!r}", C.proportional(K, T2),
         f"K = {params.K_BEST:g} gives the best P response"),
        ("pole placement", "eq. (2), closed loop (z - 0.1)^5", pp,
         "designed for (z - 0.1)^5; compared with P in Fig. 8"),
        ("P + Smith", f"K = {K_s:g} tuned on the delay-free model, model G', delay 1 T2",
         C.smith_predictor(C.proportional(K_s, T2), G, 1),
         "reaches the reference in about the same time as pole placement; slight overshoot"),
        ("PID + Smith",
         f"Kp = {pid_primary.Kp:g}, Ki = {pid_primary.Ki:g} 1/s, Kd = {pid_primary.Kd:g} s, "
         "the grid's best on the delay-free model"
         + (f" (Ki = 0 won over Ki in {list(PID_GRID['Ki'])}: in effect PD + Smith)" if pid_primary.Ki == 0 else ""),
         C.smith_predictor(pid_primary, G, 1),
         "no significant improvement"),
    ]
    results = []
    for name, design, ctl, paper in designs:
        red = metrics.loop_step_metrics(C.closed_loop(ctl, P), amplitude=STEP_AMPLITUDE)
        r = sim.simulate(motion.step(STEP_AMPLITUDE), ctl, n=n, duration=DURATION)
        mr = metrics.step_metrics(r.t, r.x_c, amplitude=STEP_AMPLITUDE)
        m2 = metrics.step_metrics(r.t2, r.x_c2, amplitude=STEP_AMPLITUDE)
        results.append(ControllerResult(name, design, red, mr, m2, paper, ctl))

    return Reproduction(
        n=n,
        T2=T2,
        paper_plant=G,
        exact_plant=_exact_reduced(n),
        best_gain=K,
        gain_resolution=float(sweep.resolution),
        gains_by_criterion=by_crit,
        pole_placement=_pp_dict(pp),
        characteristic_polynomial=chi.tolist(),
        characteristic_error=chi_err,
        closed_loop_poles=[complex(p) for p in np.roots(chi)],
        exact_pole_placement=_pp_dict(pp_exact),
        rounded_design_on_exact_poles=[complex(p) for p in on_exact],
        smith_gain=K_s,
        pid=dict(Kp=pid_primary.Kp, Ki=pid_primary.Ki, Kd=pid_primary.Kd),
        controllers=results,
        checks=_checks({c.name: c for c in results}, T2),
    )


def _poly_str(c, var="z"):
    deg = len(c) - 1
    terms = []
    for i, v in enumerate(c):
        p = deg - i
        if abs(v) < 1e-12:
            continue
        mon = "" if p == 0 else (var if p == 1 else f"{var}^{p}")
        if p > 0 and abs(abs(v) - 1) < 1e-12:
            coef = "-" if v < 0 else ""
        else:
            coef = f"{v:.4g}"
        terms.append(f"{coef}{mon}")
    return " + ".join(terms).replace("+ -", "- ") or "0"


def _fmt(v, unit="", digits=3):
    if v is None:
        return "—"
    return f"{v:.{digits}f}{unit}"


def format_text(rep: Reproduction) -> str:
    """The reproduction as a plain-text report, paper values beside ours."""
    L = []
    L.append(f"Reproduction of §4 (T2 = {rep.n}·T1 = {rep.T2:g} s)")
    L.append("")
    L.append("Reduced model G'_robot(z) (§4.1)")
    pn, pd = _coeffs(rep.paper_plant)
    en, ed = _coeffs(rep.exact_plant)
    L.append(f"  paper : ({_poly_str(pn)}) / ({_poly_str(pd)})")
    L.append(f"  exact : ({_poly_str(en)}) / ({_poly_str(ed)})"
             "   (resampled integrator + 37.5 ms delay + G_arm, its residual pole-zero pair cancelled)")
    L.append("  design plant: vision delay z^-1 times the paper's model")
    L.append("")
    L.append("Best proportional gain (§4.2)")
    L.append(f"  paper : K = {params.K_BEST:g}")
    L.append(f"  ours  : K = {rep.best_gain:g}  (smallest IAE with <= 1 % overshoot, grid {rep.gain_resolution:g})")
    others = ", ".join(f"{c} {k:g}" for c, k in rep.gains_by_criterion.items() if c != "fastest_without_overshoot")
    L.append(f"  other criteria: {others}")
    L.append("")
    pp = rep.pole_placement
    L.append("Pole placement, eq. (2): (q0 + q1 z^-1 + q2 z^-2)/(1 + p1 z^-1 + p2 z^-2)")
    L.append("  paper : structure of eq. (2), closed-loop poles (z - 0.1)^5 (no coefficients given)")
    L.append(f"  ours  : q0 = {pp['q0']:.6g}, q1 = {pp['q1']:.6g}, q2 = {pp['q2']:.6g}, "
             f"p1 = {pp['p1']:.6g}, p2 = {pp['p2']:.6g}")
    L.append(f"  closed loop A·P + B·Q = {_poly_str(rep.characteristic_polynomial)}")
    L.append(f"  max |coefficient - (z - 0.1)^5| = {rep.characteristic_error:.2e}")
    poles = ", ".join(f"{p.real:.4f}{p.imag:+.4f}j" for p in rep.closed_loop_poles)
    L.append(f"  its roots (numerically, a 5-fold root scatters): {poles}")
    ex = rep.exact_pole_placement
    L.append(f"  same design on the exact model: q0 = {ex['q0']:.6g}, q1 = {ex['q1']:.6g}, "
             f"q2 = {ex['q2']:.6g}, p1 = {ex['p1']:.6g}, p2 = {ex['p2']:.6g}")
    r = max(abs(p) for p in rep.rounded_design_on_exact_poles)
    L.append(f"  eq. (2) from the rounded model, run on the exact model: largest pole |p| = {r:.3f} (not 0.1)")
    L.append("")
    L.append(f"Step responses (x_o step of {STEP_AMPLITUDE:g} m), three measurements:")
    L.append("  A reduced model, camera at the T2 samples")
    L.append("  B multirate model, camera at the T2 samples (same sampling and IAE sum as A: A vs B compares the models)")
    L.append("  C multirate model, continuous camera position (also sees between the samples; its IAE is the")
    L.append("    integral of the continuous error, smaller than the T2 sum of A and B for the same motion)")
    cols = f"{'rise s':>7s} {'settle s':>8s} {'OS %':>6s} {'IAE mm·s':>8s}"
    L.append(f"  {'':<15s} {'A':^32s} | {'B':^32s} | {'C':^32s}")
    L.append(f"  {'controller':<15s} {cols} | {cols} | {cols}")
    for c in rep.controllers:
        cells = []
        for m in (c.reduced, c.multirate_t2, c.multirate):
            iae = None if m.iae is None else 1000 * m.iae
            cells.append(f"{_fmt(m.rise_time):>7s} {_fmt(m.settling_time, digits=2):>8s} "
                         f"{_fmt(m.overshoot, digits=2):>6s} {_fmt(iae, digits=2):>8s}")
        L.append(f"  {c.name:<15s} " + " | ".join(cells))
    L.append("")
    L.append("What the paper says, and the design used here")
    for c in rep.controllers:
        L.append(f"  {c.name:<15s} paper: {c.paper}")
        L.append(f"  {'':<15s} ours : {c.design}")
    L.append("")
    L.append("The paper's statements, checked")
    for c in rep.checks:
        L.append(f"  [{c.verdict.upper() if c.verdict != 'agrees' else 'agrees'}] {c.statement}")
        L.append(f"           test: {c.test}")
        L.append(f"           ours: {c.evidence}")
    return "\n".join(L)


def _metrics_dict(m):
    return {k: v for k, v in asdict(m).items()}


def as_json(rep: Reproduction) -> dict:
    """The reproduction as JSON-ready data (complex poles as ``[re, im]``)."""
    return {
        "n": rep.n,
        "T2_s": rep.T2,
        "reduced_model": {
            "paper": dict(zip(("num", "den"), _coeffs(rep.paper_plant))),
            "exact": dict(zip(("num", "den"), _coeffs(rep.exact_plant))),
        },
        "best_gain": {"paper": float(params.K_BEST), "ours": rep.best_gain,
                      "criterion": "fastest_without_overshoot", "resolution": rep.gain_resolution,
                      "by_criterion": rep.gains_by_criterion},
        "pole_placement": {
            "paper": {"poles": [float(params.POLE_PLACEMENT_POLE)] * int(params.POLE_PLACEMENT_MULTIPLICITY)},
            "ours": rep.pole_placement,
            "characteristic_polynomial": rep.characteristic_polynomial,
            "characteristic_error": rep.characteristic_error,
            "closed_loop_poles": [[p.real, p.imag] for p in rep.closed_loop_poles],
            "exact_model_design": rep.exact_pole_placement,
            "rounded_design_on_exact_model_poles": [[p.real, p.imag] for p in rep.rounded_design_on_exact_poles],
        },
        "smith_gain": rep.smith_gain,
        "pid": rep.pid,
        "step_amplitude_m": STEP_AMPLITUDE,
        "controllers": [
            {"name": c.name, "design": c.design, "paper": c.paper,
             "reduced": _metrics_dict(c.reduced), "multirate_t2": _metrics_dict(c.multirate_t2),
             "multirate": _metrics_dict(c.multirate)}
            for c in rep.controllers
        ],
        "checks": [dict(asdict(c), agrees=c.agrees) for c in rep.checks],
    }


class _HeldCommand:
    """An open-loop 'controller' that returns the same increment whatever the error."""

    def __init__(self, u):
        self.u = float(u)

    def reset(self):
        pass

    def step(self, error):
        return self.u


def check_figures_directory(directory) -> Path:
    """``directory`` as a :class:`~pathlib.Path`, or raise if it cannot hold the figures.

    Raises
    ------
    NotADirectoryError
        If the path exists and is not a directory (for example a file).
    """
    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(
            f"{str(out)!r} exists and is not a directory; give a directory for the figures "
            "(it is created if missing)"
        )
    return out


def write_figures(rep: Reproduction, directory) -> list[Path]:
    """Write Fig. 4-, 7- and 8-style PNGs into ``directory`` (created if missing).

    The figures are built as :class:`matplotlib.figure.Figure` objects and saved
    without pyplot, so calling this from a notebook leaves its backend (inline plots)
    alone.

    fig4_validation.png
        P control with K = 0.04 and 0.08 (Fig. 4): the multirate model's continuous
        camera position and its T2 samples beside the reduced model's. The paper's robot
        traces are not available, so this compares the two models, not model and robot.
    fig7_reduced_model.png
        The reduced model against the chain it approximates (Fig. 7): the response to a
        held increment of 1 mm/tick, paper's ``(4z+1)/(z(z-1))``, the exact resampling
        and the continuous multirate motion.
    fig8_controllers.png
        Closed-loop step responses of the four controllers (Fig. 8), multirate model
        (lines) and reduced model (markers).

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    NotADirectoryError
        If ``directory`` exists and is not a directory.
    """
    from importlib import resources

    import matplotlib.style
    from matplotlib.figure import Figure

    out = check_figures_directory(directory)
    out.mkdir(parents=True, exist_ok=True)
    style = resources.files("labkit") / "styles" / "labkit.mplstyle"
    n, T2 = rep.n, rep.T2
    P = models.design_plant(n)
    written = []
    with resources.as_file(style) as sp, matplotlib.style.context(str(sp)):
        # Fig. 4
        fig = Figure(figsize=(10, 4))
        axes = fig.subplots(1, 2, sharey=True)
        for ax, K in zip(axes, params.K_VALIDATION):
            r = sim.simulate(motion.step(STEP_AMPLITUDE), float(K), n=n, duration=DURATION)
            T = control.feedback(float(K) * P, 1)
            y = STEP_AMPLITUDE * control.step_response(T, timepts=r.t2).outputs
            ax.plot(r.t, 1000 * r.x_c, label="multirate model $x_c(t)$")
            ax.plot(r.t2, 1000 * r.x_c2, "o", mfc="none", label="multirate, T2 samples")
            ax.plot(r.t2, 1000 * y, "x", label="reduced model (4z+1)/(z(z-1)), z$^{-1}$")
            ax.set_title(f"P control, K = {float(K):g} ({K.source})")
            ax.set_xlabel("time (s)")
        axes[0].set_ylabel(f"camera position (mm), step of {1000 * STEP_AMPLITUDE:g} mm")
        axes[0].legend(loc="lower right")
        fig.suptitle("Fig. 4 style: model comparison under P control (robot traces not available)")
        written.append(out / "fig4_validation.png")
        fig.savefig(written[-1], dpi=100)

        # Fig. 7
        u = 0.001
        r = sim.simulate(motion.step(0.0), _HeldCommand(u), n=n, duration=1.4)
        fig = Figure(figsize=(8, 4.5))
        ax = fig.subplots()
        ax.plot(r.t, 1000 * r.x_c, label="multirate chain, continuous")
        for tf, lab, mk in ((models.reduced_plant(n), "paper (4z+1)/(z(z-1))", "x"),
                            (_exact_reduced(n), "exact resampling", "o")):
            y = u * control.step_response(tf, timepts=r.t2).outputs
            ax.plot(r.t2, 1000 * y, mk, mfc="none", label=lab)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("camera position (mm)")
        ax.set_title(f"Fig. 7 style: reduced model at T2 = {T2:g} s, increment 1 mm/tick held from t = 0")
        ax.legend()
        written.append(out / "fig7_reduced_model.png")
        fig.savefig(written[-1], dpi=100)

        # Fig. 8
        fig = Figure(figsize=(9, 5))
        ax = fig.subplots()
        for i, c in enumerate(rep.controllers):
            r = sim.simulate(motion.step(STEP_AMPLITUDE), c.controller, n=n, duration=DURATION)
            y = STEP_AMPLITUDE * control.step_response(C.closed_loop(c.controller, P), timepts=r.t2).outputs
            ax.plot(r.t, 1000 * r.x_c, color=f"C{i}", label=f"{c.name} (multirate)")
            ax.plot(r.t2, 1000 * y, "o", mfc="none", color=f"C{i}", ms=5)
        ax.axhline(1000 * STEP_AMPLITUDE, color="0.5", lw=0.8, ls="--")
        ax.set_xlim(0, 2.5)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("camera position (mm)")
        ax.set_title("Fig. 8 style: closed-loop step responses (markers: reduced model at T2)")
        ax.legend(loc="lower right")
        written.append(out / "fig8_controllers.png")
        fig.savefig(written[-1], dpi=100)
    return written
