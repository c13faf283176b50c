"""Positions clicked on an image: the rough starting points a spot tracker needs.

:func:`click_points` shows a grey image with matplotlib and collects ``n`` clicks
through the figure's ``button_press_event``: a left click adds a position (numbered on
the image), a right click takes the last one back, clicks outside the image or while the
toolbar's zoom or pan is on are ignored. Positions are ``(u, v)``, px, in the image's
own coordinates (the centre of pixel ``image[v, u]`` is at ``(u, v)``), as
:func:`labkit.vision.detect_spots` and :class:`labkit.vision.SpotTracker` use them.

What happens depends on matplotlib's backend:

* a desktop window (Qt, Tk, GTK, wx, macOS): the call waits until the ``n`` clicks are
  in (or the window is closed, or ``timeout`` passes);
* JupyterLab's clickable figures (``%matplotlib widget``, the ``ipympl`` package) or
  the classic notebook's ``%matplotlib notebook``: the cell cannot wait for clicks that
  arrive only once it has finished, so the call returns at once; click in the figure,
  then read :attr:`Clicks.points` in the next cell;
* a backend that draws images but takes no clicks (``inline``, ``Agg``: CI, nbval):
  the call returns the ``defaults`` it was given and says so in one line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labkit import _checks

__all__ = ["Clicks", "click_points", "MAX_CLICKS", "MAX_TIMEOUT"]

#: Most clicks one call collects: a tracker started by hand follows a few dozen spots.
MAX_CLICKS = 1000
#: Longest wait for the clicks in a desktop window, s (an hour).
MAX_TIMEOUT = 3600.0

# How a canvas is told apart (_canvas_kind): those of matplotlib's desktop backends name
# the GUI toolkit whose event loop they run; those of the browser backends (nbagg, ipympl,
# webagg) derive from FigureCanvasWebAggCore; the others (Agg, inline) take no events.


@dataclass
class Clicks:
    """The positions collected by :func:`click_points` (it makes this record).

    Attributes
    ----------
    n : int
        Positions wanted.
    source : str
        ``"clicks"`` (collected from the figure) or ``"defaults"`` (no clicks could be
        taken, or ``interactive=False``: the defaults given were used).
    clicked : list of (float, float)
        The positions so far, ``(u, v)``, px, in the order given; a figure still taking
        clicks adds to it.
    figure : matplotlib.figure.Figure or None
        The figure that takes the clicks (None with the defaults).
    """

    n: int
    source: str
    clicked: list = field(default_factory=list)
    figure: object = None

    @property
    def done(self) -> bool:
        """Whether all ``n`` positions are in."""
        return len(self.clicked) >= self.n

    @property
    def points(self) -> np.ndarray:
        """The ``n`` positions, shape (n, 2), px; a RuntimeError saying how many are
        missing while the figure still waits for clicks."""
        if not self.done:
            raise RuntimeError(f"{len(self.clicked)} of the {self.n} positions are clicked: click the other "
                               f"{self.n - len(self.clicked)} in the figure first (a right click takes the last "
                               "one back)")
        return np.array(self.clicked[:self.n], dtype=float).reshape(self.n, 2)


def _canvas_kind(canvas) -> str:
    """``"desktop"``, ``"browser"`` or ``"none"``: how a canvas takes clicks."""
    try:
        from matplotlib.backends.backend_webagg_core import FigureCanvasWebAggCore
    except ImportError:  # (its server, tornado, is missing: no browser backend can run)
        FigureCanvasWebAggCore = ()
    if FigureCanvasWebAggCore and isinstance(canvas, FigureCanvasWebAggCore):
        return "browser"
    return "desktop" if getattr(type(canvas), "required_interactive_framework", None) else "none"


def _checked(image, n, defaults, title, interactive, timeout):
    image = _checks.image(image)
    n = _checks.integer("n", n, minimum=1, maximum=MAX_CLICKS, unit="clicks")
    if defaults is not None:
        defaults = _checks.points("defaults", defaults, max_count=MAX_CLICKS)
        if len(defaults) != n:
            raise ValueError(f"defaults must hold n = {n} positions (u, v), px, one a click, got {len(defaults)}")
    if title is not None and not isinstance(title, str):
        raise TypeError(f"title must be a string or None, got {type(title).__name__}")
    if interactive is not None:
        interactive = _checks.flag("interactive", interactive)
    timeout = _checks.number("timeout", timeout, minimum=0.0, maximum=MAX_TIMEOUT, unit="s")
    return image, n, defaults, title, interactive, timeout


def _on_press(clicks: Clicks, ax, marks: list, event) -> None:
    """One mouse press on the figure: add a position (left), take one back (right)."""
    canvas = ax.figure.canvas
    toolbar = getattr(canvas, "toolbar", None)
    if event.inaxes is not ax or event.xdata is None or (toolbar is not None and getattr(toolbar, "mode", "")):
        return
    if event.button == 3 and clicks.clicked and not clicks.done:
        clicks.clicked.pop()
        for artist in marks.pop():
            artist.remove()
    elif event.button == 1 and not clicks.done:
        u, v = float(event.xdata), float(event.ydata)
        clicks.clicked.append((u, v))
        k = len(clicks.clicked) - 1  # (numbered from 0, as the points' rows)
        marks.append((ax.plot(u, v, "+", color="tab:red", ms=10)[0],
                      ax.annotate(str(k), (u, v), xytext=(4, -4), textcoords="offset points", color="tab:red")))
    else:
        return
    ax.set_title(_progress(clicks))
    if clicks.done:
        canvas.stop_event_loop()
    canvas.draw_idle()


def _progress(clicks: Clicks) -> str:
    if clicks.done:
        return f"all {clicks.n} positions clicked"
    return f"{len(clicks.clicked)} of {clicks.n} positions clicked (a right click takes the last back)"


def click_points(image, n, defaults=None, *, title=None, interactive=None, timeout=0.0) -> Clicks:
    """Show ``image`` and collect ``n`` clicked positions on it.

    A left click adds a position, a right click takes the last one back; see the
    module's docstring for what each matplotlib backend does. The figure is made with
    :mod:`matplotlib.pyplot`, so with the backend in force.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image to click on.
    n : int
        Positions to collect, 1 to :data:`MAX_CLICKS`.
    defaults : array_like, shape (n, 2), optional
        Positions ``(u, v)``, px, to use when the backend takes no clicks.
    title : str, optional
        What to click, shown above the image (the figure's title says how many are in).
    interactive : bool, optional
        Whether to take clicks: by default, when the backend can; True takes them on any
        canvas (events a program sends, as the tests do), False uses ``defaults``.
    timeout : float
        Longest wait for the clicks in a desktop window, s, 0 (no limit) to
        :data:`MAX_TIMEOUT`; the browser backends do not wait.

    Returns
    -------
    Clicks
        Complete (``clicks.points`` ready) with the defaults or from a desktop window
        once all are clicked; from a browser figure, filling as the clicks come.

    Raises
    ------
    TypeError
        If ``image`` is not a uint8 numpy array, ``n`` not an integer, ``defaults`` not
        real numbers, ``title`` not a string, ``interactive`` not a bool or ``timeout``
        not a number.
    ValueError
        If ``image`` is not 2-D or is empty, ``n`` is out of range, ``defaults`` is not
        of shape (n, 2) or not finite, ``timeout`` is out of range, or clicks cannot be
        taken (a backend without them, or ``interactive=False``) and no ``defaults``
        were given.
    """
    image, n, defaults, title, interactive, timeout = _checked(image, n, defaults, title, interactive, timeout)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    kind = _canvas_kind(fig.canvas)
    take = kind != "none" if interactive is None else interactive
    if not take:
        plt.close(fig)
        why = "interactive=False" if interactive is False else \
            f"matplotlib's backend ({plt.get_backend()}) takes no clicks"
        if defaults is None:
            raise ValueError(f"defaults must be given when clicks cannot be taken ({why}); or use a backend that "
                             "takes them, e.g. %matplotlib widget in JupyterLab")
        print(f"{why}: using the {n} default positions given")
        return Clicks(n, "defaults", [tuple(map(float, p)) for p in defaults])
    clicks = Clicks(n, "clicks", [], fig)
    ax.imshow(image, cmap="gray", vmin=0, vmax=255)
    ax.set_autoscale_on(False)  # (the marks must not move the image's limits)
    ax.set(xlabel="u (px)", ylabel="v (px)", title=_progress(clicks))
    if title:
        fig.suptitle(title)
    marks: list = []
    cid = fig.canvas.mpl_connect("button_press_event", lambda event: _on_press(clicks, ax, marks, event))
    if kind == "desktop":
        fig.canvas.mpl_connect("close_event", lambda event: fig.canvas.stop_event_loop())
        plt.show(block=False)
        fig.canvas.start_event_loop(timeout)  # (0: no limit)
        fig.canvas.mpl_disconnect(cid)
    elif kind == "browser":
        plt.show()
    return clicks
