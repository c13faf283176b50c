"""click_points: positions clicked on an image, or the defaults where no click can come.

Clicks are simulated under the Agg backend: a ``MouseEvent`` at the display position of
a data point, handed to the figure's canvas as matplotlib's event loop would hand it.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import MouseButton, MouseEvent  # noqa: E402

from labkit.vision.clicks import MAX_CLICKS, Clicks, _canvas_kind, click_points  # noqa: E402

IMAGE = np.zeros((288, 384), np.uint8)
DEFAULTS = np.array([[193.0, 86.8], [208.8, 85.6], [224.2, 84.5]])


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def press(clicks: Clicks, u, v, button=MouseButton.LEFT):
    """A mouse press at the image position ``(u, v)``, px, on the figure of ``clicks``."""
    fig = clicks.figure
    ax = fig.axes[0]
    fig.canvas.draw()  # (the transforms are known once drawn)
    x, y = ax.transData.transform((u, v))
    event = MouseEvent("button_press_event", fig.canvas, x, y, button=button)
    fig.canvas.callbacks.process("button_press_event", event)


def test_agg_takes_no_clicks_and_the_defaults_are_returned_with_one_line(capsys):
    before = set(plt.get_fignums())  # (figures other tests left open)
    clicks = click_points(IMAGE, 3, DEFAULTS)
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and "takes no clicks" in out and "3 default positions" in out
    assert clicks.source == "defaults" and clicks.done and clicks.figure is None
    assert np.array_equal(clicks.points, DEFAULTS)
    assert set(plt.get_fignums()) == before  # no figure of its own left to show


def test_interactive_false_uses_the_defaults_on_any_backend(capsys):
    clicks = click_points(IMAGE, 3, DEFAULTS, interactive=False)
    assert "interactive=False" in capsys.readouterr().out
    assert np.array_equal(clicks.points, DEFAULTS)


def test_clicks_on_the_image_are_returned_in_image_coordinates():
    clicks = click_points(IMAGE, 3, DEFAULTS, interactive=True, title="the three dots")
    assert clicks.source == "clicks" and not clicks.done
    wanted = [(193.4, 86.2), (10.0, 270.5), (383.0, 0.0)]
    for u, v in wanted:
        press(clicks, u, v)
    assert clicks.done
    np.testing.assert_allclose(clicks.points, wanted, atol=1e-6)
    assert clicks.figure.axes[0].get_title() == "all 3 positions clicked"


def test_a_right_click_takes_the_last_position_back_and_its_mark_goes():
    clicks = click_points(IMAGE, 2, interactive=True)
    ax = clicks.figure.axes[0]
    press(clicks, 50.0, 60.0)
    press(clicks, 70.0, 80.0, MouseButton.RIGHT)
    assert clicks.clicked == [] and not ax.lines and not ax.texts
    press(clicks, 51.0, 61.0)
    press(clicks, 52.0, 62.0)
    np.testing.assert_allclose(clicks.points, [[51.0, 61.0], [52.0, 62.0]], atol=1e-6)
    assert len(ax.lines) == 2 and [t.get_text() for t in ax.texts] == ["0", "1"]


def test_clicks_outside_the_image_or_beyond_n_are_ignored():
    clicks = click_points(IMAGE, 1, interactive=True)
    fig = clicks.figure
    event = MouseEvent("button_press_event", fig.canvas, 1.0, 1.0, button=MouseButton.LEFT)  # the figure's corner
    fig.canvas.callbacks.process("button_press_event", event)
    assert clicks.clicked == []
    press(clicks, 5.0, 6.0)
    press(clicks, 7.0, 8.0)
    press(clicks, 9.0, 9.0, MouseButton.RIGHT)  # done: nothing more changes
    np.testing.assert_allclose(clicks.points, [[5.0, 6.0]], atol=1e-6)


def test_points_before_all_are_clicked_says_how_many_are_missing():
    clicks = click_points(IMAGE, 3, interactive=True)
    press(clicks, 5.0, 6.0)
    with pytest.raises(RuntimeError, match=r"1 of the 3 positions are clicked: click the other 2"):
        clicks.points


def test_the_canvas_kinds():
    fig = plt.figure()
    assert _canvas_kind(fig.canvas) == "none"
    from matplotlib.backends.backend_webagg_core import FigureCanvasWebAggCore

    assert _canvas_kind(FigureCanvasWebAggCore(plt.figure())) == "browser"

    class Desktop(type(fig.canvas)):
        required_interactive_framework = "qt"

    assert _canvas_kind(Desktop(plt.figure())) == "desktop"


@pytest.mark.parametrize("args, kwargs, raises, match", [
    ((IMAGE.astype(float), 3, DEFAULTS), {}, TypeError, r"image must be 8-bit grey"),
    ((IMAGE[None], 3, DEFAULTS), {}, ValueError, r"image must be 2-D"),
    ((IMAGE, 3.0, DEFAULTS), {}, TypeError, r"n must be an integer in clicks, got 3.0"),
    ((IMAGE, 0, DEFAULTS), {}, ValueError, r"n must be >= 1 clicks, got 0"),
    ((IMAGE, MAX_CLICKS + 1), {}, ValueError, r"n must be <= 1000 clicks"),
    ((IMAGE, 3, [["a", 1]] * 3), {}, TypeError, r"defaults"),
    ((IMAGE, 2, DEFAULTS), {}, ValueError, r"defaults must hold n = 2 positions \(u, v\), px, one a click, got 3"),
    ((IMAGE, 3, DEFAULTS + np.nan), {}, ValueError, r"defaults"),
    ((IMAGE, 3, DEFAULTS), {"title": 5}, TypeError, r"title must be a string or None, got int"),
    ((IMAGE, 3, DEFAULTS), {"interactive": 1}, TypeError, r"interactive must be True or False"),
    ((IMAGE, 3, DEFAULTS), {"timeout": "10"}, TypeError, r"timeout must be a number in s"),
    ((IMAGE, 3, DEFAULTS), {"timeout": -1.0}, ValueError, r"timeout must be >= 0 s, got -1.0"),
    ((IMAGE, 3), {}, ValueError, r"defaults must be given when clicks cannot be taken \(matplotlib's backend"),
])
def test_wrong_arguments_are_refused_by_name(args, kwargs, raises, match):
    with pytest.raises(raises, match=match) as info:
        click_points(*args, **kwargs)
    assert type(info.value) is raises


def _send(fig, u, v):
    fig.canvas.draw()
    x, y = fig.axes[0].transData.transform((u, v))
    fig.canvas.callbacks.process("button_press_event",
                                 MouseEvent("button_press_event", fig.canvas, x, y, button=MouseButton.LEFT))


@pytest.fixture
def desktop(monkeypatch):
    """Agg's canvas dressed as a desktop window's: its event loop runs ``desktop.user(figure)``
    (the clicks a user makes while the call waits) and records how it was started and stopped."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    record = {"stopped": 0, "user": lambda fig: None}
    monkeypatch.setattr(FigureCanvasAgg, "required_interactive_framework", "qt", raising=False)
    monkeypatch.setattr(FigureCanvasAgg, "start_event_loop",
                        lambda self, timeout=0: (record.__setitem__("timeout", timeout), record["user"](self.figure)),
                        raising=False)
    monkeypatch.setattr(FigureCanvasAgg, "stop_event_loop",
                        lambda self, event=None: record.__setitem__("stopped", record["stopped"] + 1), raising=False)
    return record


@pytest.mark.filterwarnings("ignore:.*non-GUI backend:UserWarning", "ignore:.*non-interactive:UserWarning")
def test_a_desktop_window_waits_for_the_clicks_and_stops_when_all_are_in(desktop):
    wanted = [(100.0, 50.0), (120.5, 60.25)]
    desktop["user"] = lambda fig: [_send(fig, u, v) for u, v in wanted]
    clicks = click_points(IMAGE, 2, timeout=30.0)
    assert desktop["timeout"] == 30.0 and desktop["stopped"] == 1
    assert clicks.source == "clicks" and clicks.done
    np.testing.assert_allclose(clicks.points, wanted, atol=1e-6)
    _send(clicks.figure, 5.0, 5.0)  # after the call: the figure no longer listens
    assert len(clicks.clicked) == 2


@pytest.mark.filterwarnings("ignore:.*non-GUI backend:UserWarning", "ignore:.*non-interactive:UserWarning")
def test_closing_the_window_ends_the_wait_with_the_clicks_so_far(desktop):
    def user(fig):
        _send(fig, 10.0, 20.0)
        fig.canvas.callbacks.process("close_event", matplotlib.backend_bases.CloseEvent("close_event", fig.canvas))

    desktop["user"] = user
    clicks = click_points(IMAGE, 3)
    assert desktop["timeout"] == 0.0 and desktop["stopped"] == 1
    assert not clicks.done
    np.testing.assert_allclose(clicks.clicked, [(10.0, 20.0)], atol=1e-6)
