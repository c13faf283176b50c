"""labkit.diagrams: the boxes, junctions, arrows and labels drawn, at the size asked for (Agg)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Circle, FancyBboxPatch, Rectangle  # noqa: E402

from labkit.diagrams import KINDS, Block, Junction, block_diagram  # noqa: E402

# The course's three diagrams: Fig. 1a (a loop on one row), Fig. 2 (an open chain with
# notes and a legend), Fig. 3 (a loop folded onto two rows, a side input to a junction).
FIG1A = dict(items=[Junction(), "controller\n(cartesian)", Block("robot", note="hand-eye and\nrobot calibrations"),
                    Block("camera", side="object"), "feature\nextraction", "pose\nestimation"],
             signals=["desired\npose", "pose\nerror", "correction", "camera\npose", "image", "spot\ncentroids"],
             output="estimated object–camera pose", loop=True, title="(a) position-based")
FIG2 = dict(items=[Block("speed limit", "T1", note="PC, every $T_1$"), Block("integrator\n$z/(z-1)$", "T1"),
                   Block("transport delay\n37.5 ms", "continuous", note="VAL II"),
                   Block("arm $G_\\mathrm{arm}(s)$", "continuous")],
            signals=["increment $u_k$", "", "destination $p_k$", ""], output="camera $x_c(t)$", legend=True)
FIG3 = dict(items=[Junction(), Block("(1) lens gain\n$K_l$", "T2"), Block("vision delay", "T2"),
                   Block("(2) estimate\n$1/\\hat K_l$", "T2"), Junction(side="desired", sign="-"),
                   Block("controller", "T2"), Block("hold $n$ ticks", "T1"), Block("speed limit", "T1"),
                   Block("integrator", "T1"), Block("transport delay", "continuous"), Block("arm", "continuous")],
            signals=["$x_o$", "", "px", "", "", "$\\Delta x_c$", "$u$", "", "", "dest.", ""],
            output="camera position $x_c(t)$", loop=True, fold=6, legend=True)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _texts(fig):
    ax = fig.axes[0]
    return [t for t in ax.texts if t.get_text()]


def _boxes(fig):
    return [p for p in fig.axes[0].patches if isinstance(p, FancyBboxPatch)]


def _circles(fig):
    return [p for p in fig.axes[0].patches if isinstance(p, Circle)]


@pytest.mark.parametrize("spec", [FIG1A, FIG2, FIG3], ids=["fig1a", "fig2", "fig3"])
def test_every_block_junction_and_label_is_drawn(spec):
    fig = block_diagram(**spec)
    items = [Block(b) if isinstance(b, str) else b for b in spec["items"]]
    blocks = [b if isinstance(b, Block) else Block(b) for b in items if not isinstance(b, Junction)]
    assert len(_boxes(fig)) == len(blocks)
    assert len(_circles(fig)) == sum(isinstance(b, Junction) for b in items)
    shown = [t.get_text() for t in _texts(fig)]
    wanted = [b.label for b in blocks] + [b.note for b in blocks if b.note] + [s for s in spec["signals"] if s]
    wanted += [b.side for b in items if b.side] + [spec["output"]] + ([spec["title"]] if "title" in spec else [])
    for text in wanted:
        assert text in shown, f"{text!r} not drawn"
    # one arrow into every item, one out of the last (or into the first junction), one per side input
    arrows = [t for t in fig.axes[0].texts if getattr(t, "arrow_patch", None) is not None]
    assert len(arrows) == len(items) + 1 + sum(bool(b.side) for b in items)


@pytest.mark.parametrize("spec", [FIG1A, FIG2, FIG3], ids=["fig1a", "fig2", "fig3"])
def test_labels_are_readable_inside_the_figure_and_do_not_overlap(spec):
    fig = block_diagram(**spec)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = fig.bbox
    boxes = []
    for t in _texts(fig):
        assert t.get_fontsize() >= 9.0, f"{t.get_text()!r} at {t.get_fontsize()} pt"
        box = t.get_window_extent(renderer)
        assert frame.x0 - 1 <= box.x0 and box.x1 <= frame.x1 + 1 and frame.y0 - 1 <= box.y0 and box.y1 <= frame.y1 + 1
        boxes.append((t.get_text(), box))
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1:]:
            assert not box_a.overlaps(box_b), f"{a!r} overlaps {b!r}"


def test_the_course_diagrams_fit_a_notebook_page_at_10_pt():
    for spec in (FIG1A, FIG2, FIG3):
        width, height = block_diagram(**spec).get_size_inches()
        assert width <= 10.5 and height <= 4.0


def test_a_larger_font_makes_a_larger_figure_not_smaller_letters():
    small = block_diagram(**FIG2).get_size_inches()
    large_fig = block_diagram(**FIG2, fontsize=20.0)
    large = large_fig.get_size_inches()
    assert large[0] == pytest.approx(2 * small[0], rel=0.15)
    labels = {t.get_text(): t.get_fontsize() for t in _texts(large_fig)}
    assert labels["speed limit"] == 20.0


def test_box_fill_follows_the_kind_and_the_legend_names_only_the_kinds_used():
    fig = block_diagram(**FIG2)
    fills = {matplotlib.colors.to_hex(p.get_facecolor()) for p in _boxes(fig)}
    assert fills == {KINDS["T1"][0], KINDS["continuous"][0]}
    shown = [t.get_text() for t in _texts(fig)]
    assert KINDS["T1"][1] in shown and KINDS["continuous"][1] in shown and KINDS["T2"][1] not in shown
    assert sum(isinstance(p, Rectangle) and not isinstance(p, FancyBboxPatch) for p in fig.axes[0].patches) == 2
    assert KINDS["T1"][1] not in [t.get_text() for t in _texts(block_diagram(**{**FIG2, "legend": False}))]


def test_a_loop_returns_into_its_first_junction_with_a_minus_sign():
    for spec in (FIG1A, FIG3):
        fig = block_diagram(**spec)
        junction = _circles(fig)[0]
        cx, cy = junction.center
        ends = [t.xy for t in fig.axes[0].texts if getattr(t, "arrow_patch", None) is not None]
        assert any(abs(x - cx) < 1e-9 and abs(y - (cy - junction.radius)) < 1e-9 for x, y in ends)
        assert "\N{MINUS SIGN}" in [t.get_text() for t in _texts(fig)]


def test_a_folded_chain_puts_the_rest_on_a_second_row_right_to_left():
    fig = block_diagram(**FIG3)
    boxes = _boxes(fig)
    top = [b for b in boxes if b.get_y() > boxes[-1].get_y() + 0.5]
    bottom = [b for b in boxes if b not in top]
    assert len(top) == 4 and len(bottom) == 5  # the two junctions are on the top row too
    xs = [b.get_x() for b in bottom]
    assert xs == sorted(xs, reverse=True)  # hold, speed limit, ... drawn right to left


def test_strings_are_plain_blocks_and_the_signs_normalise():
    assert Junction(sign="-").sign == "\N{MINUS SIGN}" and Junction(sign="+").sign == "+"
    fig = block_diagram(["a", "b"], ["in", "between"], output="out")
    assert len(_boxes(fig)) == 2 and {"a", "b", "in", "between", "out"} <= {t.get_text() for t in _texts(fig)}


@pytest.mark.parametrize("kwargs, raises, match", [
    (dict(items="abc"), TypeError, r"items must be a list"),
    (dict(items=[]), ValueError, r"items must hold 1 to"),
    (dict(items=["a", 3]), TypeError, r"items\[1\] must be a Block"),
    (dict(items=["a", "b"], signals=["x"]), ValueError, r"signals must hold one label per item"),
    (dict(items=["a", "b"], signals=["x", 1]), TypeError, r"signals\[1\] must be a string"),
    (dict(items=["a", "b"], loop=True), ValueError, r"a loop must start with a Junction"),
    (dict(items=["a", "b"], fold=2), ValueError, r"fold must be <= 1"),
    (dict(items=["a"], fold=1), ValueError, r"fold needs 2 items"),
    (dict(items=["a", "b"], fontsize=3.0), ValueError, r"fontsize must be >= 6 pt"),
    (dict(items=["a", "b"], legend="yes"), TypeError, r"legend must be True or False"),
])
def test_bad_arguments_are_refused_by_name(kwargs, raises, match):
    with pytest.raises(raises, match=match):
        block_diagram(**kwargs)


def test_blocks_and_junctions_check_their_fields():
    with pytest.raises(ValueError, match=r"kind must be one of"):
        Block("a", kind="T3")
    with pytest.raises(ValueError, match=r"label must be a non-empty text"):
        Block("  ")
    with pytest.raises(TypeError, match=r"note must be a string"):
        Block("a", note=1)
    with pytest.raises(ValueError, match=r"sign must be '\+' or '-'"):
        Junction(sign="*")
