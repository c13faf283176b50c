"""labkit.widgets: the controls follow their specs, the figure follows the controls,
and a saved notebook shows the figure and a plain line for the controls."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from labkit import widgets  # noqa: E402


def _draw(calls):
    def draw(K, n, law="P"):
        calls.append((K, n, law))
        fig, ax = plt.subplots()
        ax.set_title(f"K = {K}, n = {n}, {law}")
        return fig
    return draw


def test_specs_become_sliders_and_drop_downs_and_the_redraw_takes_their_values():
    import ipywidgets

    calls = []
    box, redraw = widgets.build(_draw(calls), K=(0.0, 0.2, 0.01, 0.05), n=(3, 9, 1, 5), law=["P", "PP"])
    K, n, law = box.children
    assert isinstance(K, ipywidgets.FloatSlider) and K.value == 0.05
    assert isinstance(n, ipywidgets.IntSlider) and n.value == 5
    assert isinstance(law, ipywidgets.Dropdown) and law.value == "P"
    n.value = 7
    fig = redraw()
    assert calls == [(0.05, 7, "P")] and fig.axes[0].get_title() == "K = 0.05, n = 7, P"
    plt.close(fig)
    assert repr(box) == "[controls: K, n, law; run the cell to move them]"
    assert box._repr_mimebundle_()["text/plain"] == repr(box)


def test_explore_shows_the_figure_and_redraws_it_when_a_control_moves(monkeypatch):
    import IPython.display

    shown, updates = [], []

    class Handle:
        def update(self, obj):
            updates.append(obj)

    def display(obj, display_id=None):
        shown.append(obj)
        return Handle() if display_id else None

    monkeypatch.setattr(IPython.display, "display", display)
    calls = []
    widgets.explore(_draw(calls), K=(0.0, 0.2, 0.01, 0.05), n=(3, 9, 1, 5))
    box, fig = shown
    assert isinstance(box, widgets.Controls) and isinstance(fig, matplotlib.figure.Figure)
    box.children[0].value = 0.1
    assert calls == [(0.05, 5, "P"), (0.1, 5, "P")] and len(updates) == 1
    assert not plt.get_fignums()  # every figure drawn is closed once shown


@pytest.mark.parametrize("kwargs, kind, match", [
    (dict(), ValueError, "at least one control"),
    (dict(K=(0.2, 0.0, 0.01)), ValueError, r"K must be \(min, max, step\[, value\]\) with min < max"),
    (dict(K=(0.0, 0.2, 0.01, 0.5)), ValueError, "min <= value <= max"),
    (dict(K="0.1"), TypeError, "K must be an ipywidgets control"),
    (dict(K=[]), TypeError, "K must be an ipywidgets control"),
])
def test_bad_specs_are_refused_naming_the_control(kwargs, kind, match):
    with pytest.raises(kind, match=match):
        widgets.build(_draw([]), **kwargs)


def test_draw_must_be_callable():
    with pytest.raises(TypeError, match="draw must be callable"):
        widgets.build("draw", K=(0.0, 1.0, 0.1))
