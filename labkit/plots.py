"""Figure helpers the notebooks share (the plotting boilerplate, not the ideas)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from labkit import _checks

__all__ = ["plot_multirate"]

# What plot_multirate reads from a run: the continuous trace, the T1 samples and the
# T2 samples, each a (times, values) pair of the same length.
_TRACES = (("t", "x_c"), ("t1", "x_c1"), ("t2", "x_c2"))


def _run(result, show_object: bool) -> None:
    """Check that ``result`` has what is drawn, as a multirate run has it."""
    needed = [name for pair in _TRACES for name in pair] + ["T1", "n"] + (["x_o"] if show_object else [])
    missing = [name for name in needed if not hasattr(result, name)]
    if missing:
        raise TypeError(f"result must be a multirate run (labkit.sim.SimResult), got {type(result).__name__} "
                        f"without {', '.join(missing)}")
    pairs = _TRACES + ((("t", "x_o"),) if show_object else ())
    for t_name, x_name in pairs:
        t = _checks.real_values(f"result.{t_name}", getattr(result, t_name), unit="s", allow_nan=True,
                                allow_inf=True)
        x = _checks.real_values(f"result.{x_name}", getattr(result, x_name), unit="m", allow_nan=True,
                                allow_inf=True)
        if t.ndim != 1 or t.shape != x.shape:
            raise ValueError(f"result.{t_name} and result.{x_name} must be 1-D of the same length, got shapes "
                             f"{t.shape} and {x.shape}")
    _checks.number("result.T1", result.T1, minimum=0.0, strict=True, unit="s")
    _checks.integer("result.n", result.n, minimum=1)


def plot_multirate(result, ax=None, title: str | None = None, show_object: bool = True):
    """Continuous camera motion with its T1 and T2 samples in one axes, positions in mm.

    Parameters
    ----------
    result : labkit.sim.SimResult
        A multirate run (anything with its ``t``, ``x_c``, ``x_o``, ``t1``, ``x_c1``,
        ``t2``, ``x_c2``, ``T1`` and ``n``).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        Axes title.
    show_object : bool
        Also draw the object position ``x_o(t)``.

    Returns
    -------
    matplotlib.axes.Axes

    Raises
    ------
    TypeError
        If ``result`` lacks one of those attributes or holds other than real numbers,
        ``ax`` is not matplotlib axes, ``title`` not a string or ``show_object`` not a
        bool.
    ValueError
        If a trace's times and values differ in shape, or ``T1`` or ``n`` is out of
        range.
    """
    show_object = _checks.flag("show_object", show_object)
    _checks.instance("ax", ax, Axes, "matplotlib axes", allow_none=True)
    _checks.text("title", title, allow_none=True)
    _run(result, show_object)
    if ax is None:
        _, ax = plt.subplots()
    mm = 1000.0  # positions are drawn in mm, the course's unit for them
    if show_object:
        ax.plot(result.t, mm * np.asarray(result.x_o), color="0.6", lw=1, ls="--", label="object $x_o(t)$")
    ax.plot(result.t, mm * np.asarray(result.x_c), color="C0", lw=1.2, label="camera $x_c(t)$ (continuous)")
    ax.plot(result.t1, mm * np.asarray(result.x_c1), ".", color="C1", ms=3, label=f"T1 samples ({1000 * result.T1:g} ms)")
    ax.plot(result.t2, mm * np.asarray(result.x_c2), "o", mfc="none", color="C3", ms=6,
            label=f"T2 samples (n = {result.n})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position (mm)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best")
    return ax
