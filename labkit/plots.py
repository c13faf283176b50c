"""Figure helpers the notebooks share (the plotting boilerplate, not the ideas)."""

from __future__ import annotations

import matplotlib.pyplot as plt

__all__ = ["plot_multirate"]


def plot_multirate(result, ax=None, title: str | None = None, show_object: bool = True):
    """Continuous camera motion with its T1 and T2 samples in one axes.

    Parameters
    ----------
    result : labkit.sim.SimResult
        A multirate run.
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        Axes title.
    show_object : bool
        Also draw the object position ``x_o(t)``.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if ax is None:
        _, ax = plt.subplots()
    if show_object:
        ax.plot(result.t, result.x_o, color="0.6", lw=1, ls="--", label="object $x_o(t)$")
    ax.plot(result.t, result.x_c, color="C0", lw=1.2, label="camera $x_c(t)$ (continuous)")
    ax.plot(result.t1, result.x_c1, ".", color="C1", ms=3, label=f"T1 samples ({1000 * result.T1:g} ms)")
    ax.plot(result.t2, result.x_c2, "o", mfc="none", color="C3", ms=6, label=f"T2 samples (n = {result.n})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best")
    return ax
