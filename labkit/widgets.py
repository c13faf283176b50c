"""Sliders that move a figure: the notebooks' interactive cells.

:func:`explore` shows controls (ipywidgets) above a matplotlib figure drawn by a
function of their values, and redraws the figure in place when one moves. The figure
is an ordinary output of the cell, so a notebook saved after running shows it even
where no widget can run (a static viewer, a fresh JupyterLab before the kernel
starts); the controls then show a line saying what they are instead of their
internals.
"""

from __future__ import annotations

from numbers import Real

__all__ = ["explore", "build", "Controls"]


def _widgets():
    import ipywidgets  # imported on first use: notebooks only

    return ipywidgets


def _control(name: str, spec):
    """An ipywidgets control from a spec: a widget, (min, max, step[, value]) or options."""
    w = _widgets()
    if isinstance(spec, w.ValueWidget):
        return spec
    if isinstance(spec, tuple) and len(spec) in (3, 4) and all(isinstance(v, Real) and not isinstance(v, bool)
                                                               for v in spec):
        lo, hi, step = spec[:3]
        value = spec[3] if len(spec) == 4 else lo
        if not lo < hi or not 0 < step <= hi - lo or not lo <= value <= hi:
            raise ValueError(f"{name} must be (min, max, step[, value]) with min < max, 0 < step <= max - min "
                             f"and min <= value <= max, got {spec!r}")
        whole = all(isinstance(v, int) for v in spec)
        kind = w.IntSlider if whole else w.FloatSlider
        return kind(value=value, min=lo, max=hi, step=step, description=name, continuous_update=False)
    if isinstance(spec, (list, tuple)) and spec:
        return w.Dropdown(options=list(spec), value=spec[0], description=name)
    raise TypeError(f"{name} must be an ipywidgets control, a (min, max, step[, value]) tuple of numbers or a "
                    f"non-empty list of options, got {spec!r}")


def build(draw, **controls):
    """The controls and the redraw of :func:`explore`, without showing them.

    Parameters
    ----------
    draw : callable
        ``draw(**values)`` draws a figure and returns it (a ``matplotlib.figure.Figure``).
    **controls
        One per argument of ``draw``: an ipywidgets control, a ``(min, max, step)`` or
        ``(min, max, step, value)`` tuple (a slider: integer if all four are integers),
        or a list of options (a drop-down, the first chosen).

    Returns
    -------
    (Controls, callable)
        The controls, and ``redraw()`` that calls ``draw`` with their present values
        and returns its figure.

    Raises
    ------
    TypeError
        If ``draw`` is not callable or a control's spec is none of the above.
    ValueError
        If no control is given or a slider's range is empty or its value outside it.
    """
    if not callable(draw):
        raise TypeError(f"draw must be callable, got {type(draw).__name__}")
    if not controls:
        raise ValueError("explore needs at least one control (name=spec)")
    made = {name: _control(name, spec) for name, spec in controls.items()}

    def redraw():
        return draw(**{name: c.value for name, c in made.items()})

    return Controls(list(made.values())), redraw


class Controls:
    """The controls of an :func:`explore` cell: a box of ipywidgets whose saved text says what it is.

    Parameters
    ----------
    children : list of ipywidgets.ValueWidget
        The controls, in order.

    Raises
    ------
    TypeError
        If a child is not an ipywidgets control.
    """

    def __init__(self, children):
        w = _widgets()
        for c in children:
            if not isinstance(c, w.ValueWidget):
                raise TypeError(f"children must be ipywidgets controls, got {type(c).__name__}")
        self.children = list(children)
        self.box = w.VBox(self.children)

    def __repr__(self) -> str:
        names = ", ".join(c.description for c in self.children)
        return f"[controls: {names}; run the cell to move them]"

    def _repr_mimebundle_(self, **kwargs):
        bundle = self.box._repr_mimebundle_(**kwargs) or {}
        bundle["text/plain"] = repr(self)  # what a viewer without widgets shows
        return bundle


def explore(draw, **controls) -> None:
    """Show controls above a figure that follows them (the notebooks' sliders).

    Parameters
    ----------
    draw : callable
        ``draw(**values)`` draws a figure and returns it; it is called once now and
        again whenever a control moves.
    **controls
        As :func:`build`.

    Raises
    ------
    TypeError, ValueError
        As :func:`build`.
    """
    import matplotlib.pyplot as plt
    from IPython.display import display

    box, redraw = build(draw, **controls)
    display(box)
    fig = redraw()
    handle = display(fig, display_id=True)
    plt.close(fig)  # shown once, by the handle: not again at the cell's end

    def update(_change):
        new = redraw()
        handle.update(new)
        plt.close(new)

    for c in box.children:
        c.observe(update, names="value")
