"""Reporting :func:`labkit.reproduce.reproduce`: text, JSON and Fig. 4-, 7- and 8-style figures.

Nothing here simulates: every number and every curve comes from the
:class:`~labkit.reproduce.Reproduction` it is given, so the figures draw the very runs
the table reports.
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import numpy as np

from labkit import params
from labkit.design import STEP_AMPLITUDE
from labkit.reproduce import Reproduction

__all__ = ["format_text", "as_json", "check_figures_directory", "write_figures"]


def _check_reproduction(rep) -> None:
    if not isinstance(rep, Reproduction):
        raise TypeError(f"rep must be a labkit.reproduce.Reproduction, got {type(rep).__name__}")


def _coeffs(tf):
    return (np.asarray(tf.num[0][0], float).tolist(), np.asarray(tf.den[0][0], float).tolist())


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
    """The reproduction as a plain-text report, paper values beside ours.

    Parameters
    ----------
    rep : Reproduction
        What :func:`labkit.reproduce.reproduce` computed.

    Returns
    -------
    str

    Raises
    ------
    TypeError
        If ``rep`` is not a :class:`~labkit.reproduce.Reproduction`.
    """
    _check_reproduction(rep)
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
    """The reproduction as JSON-ready data (complex poles as ``[re, im]``).

    Parameters
    ----------
    rep : Reproduction
        What :func:`labkit.reproduce.reproduce` computed.

    Returns
    -------
    dict

    Raises
    ------
    TypeError
        If ``rep`` is not a :class:`~labkit.reproduce.Reproduction`.
    """
    _check_reproduction(rep)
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


def check_figures_directory(directory) -> Path:
    """``directory`` as a :class:`~pathlib.Path`, or raise if it cannot hold the figures.

    Parameters
    ----------
    directory : str or os.PathLike
        Where the figures are to go (created later if missing).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    TypeError
        If ``directory`` is not a path.
    NotADirectoryError
        If the path exists and is not a directory (for example a file).
    """
    if not isinstance(directory, (str, os.PathLike)):
        raise TypeError(f"directory must be a path (str or os.PathLike), got {type(directory).__name__}")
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

    Parameters
    ----------
    rep : Reproduction
        What :func:`labkit.reproduce.reproduce` computed; its runs are drawn as they are.
    directory : str or pathlib.Path
        Folder for the PNGs.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    TypeError
        If ``rep`` is not a :class:`~labkit.reproduce.Reproduction`.
    NotADirectoryError
        If ``directory`` exists and is not a directory.
    """
    from importlib import resources

    import matplotlib.style
    from matplotlib.figure import Figure

    _check_reproduction(rep)
    out = check_figures_directory(directory)
    out.mkdir(parents=True, exist_ok=True)
    style = resources.files("labkit") / "styles" / "labkit.mplstyle"
    written = []
    with resources.as_file(style) as sp, matplotlib.style.context(str(sp)):
        for name, draw, size in (("fig4_validation.png", _fig4, (10, 4)),
                                 ("fig7_reduced_model.png", _fig7, (8, 4.5)),
                                 ("fig8_controllers.png", _fig8, (9, 5))):
            fig = Figure(figsize=size)
            draw(fig, rep)
            written.append(out / name)
            fig.savefig(written[-1], dpi=100)
    return written


def _fig4(fig, rep: Reproduction) -> None:
    axes = fig.subplots(1, len(rep.validation), sharey=True)
    for ax, v in zip(np.atleast_1d(axes), rep.validation):
        r = v.run
        ax.plot(r.t, 1000 * r.x_c, label="multirate model $x_c(t)$")
        ax.plot(r.t2, 1000 * r.x_c2, "o", mfc="none", label="multirate, T2 samples")
        ax.plot(r.t2, 1000 * v.reduced_x_c2, "x", label="reduced model (4z+1)/(z(z-1)), z$^{-1}$")
        ax.set_title(f"P control, K = {v.K:g} ({v.source})")
        ax.set_xlabel("time (s)")
    first = np.atleast_1d(axes)[0]
    first.set_ylabel(f"camera position (mm), step of {1000 * STEP_AMPLITUDE:g} mm")
    first.legend(loc="lower right")
    fig.suptitle("Fig. 4 style: model comparison under P control, simulation only (robot traces not available)")


def _fig7(fig, rep: Reproduction) -> None:
    r = rep.open_loop
    ax = fig.subplots()
    ax.plot(r.t, 1000 * r.x_c, label="multirate chain, continuous")
    for (label, y), marker in zip(rep.open_loop_reduced.items(), ("x", "o")):
        ax.plot(r.t2, 1000 * y, marker, mfc="none", label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("camera position (mm)")
    ax.set_title(f"Fig. 7 style: reduced model at T2 = {rep.T2:g} s, increment "
                 f"{1000 * float(r.increment1[0]):g} mm/tick held from t = 0")
    ax.legend()


def _fig8(fig, rep: Reproduction) -> None:
    ax = fig.subplots()
    for i, c in enumerate(rep.controllers):
        ax.plot(c.run.t, 1000 * c.run.x_c, color=f"C{i}", label=f"{c.name} (multirate)")
        ax.plot(c.run.t2, 1000 * c.reduced_x_c2, "o", mfc="none", color=f"C{i}", ms=5)
    ax.axhline(1000 * STEP_AMPLITUDE, color="0.5", lw=0.8, ls="--")
    ax.set_xlim(0, 2.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("camera position (mm)")
    ax.set_title("Fig. 8 style: closed-loop step responses, simulation (markers: reduced model at T2)")
    ax.legend(loc="lower right")
