"""Block diagrams of the paper's loops, drawn at a size that reads.

:func:`block_diagram` draws a chain of blocks and summing junctions: open, as the low
level of Fig. 2, or closed into a loop, as Figs. 1 and 3; on one row, or folded onto
two (the forward path left to right on top, the rest right to left below). Every box
is sized to its text and the figure to its boxes, in inches, so the letters keep the
size asked for (10 pt by default, the size of the notebooks' own text): a longer chain
makes a wider figure, never smaller letters.

This is drawing, not modelling: the blocks are labels. The models behind them are in
:mod:`labkit.models` and :mod:`labkit.sim`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from labkit import _checks

__all__ = ["KINDS", "Block", "Junction", "block_diagram"]

#: The kinds of block: their fill colour, and what the legend says they stand for.
KINDS = {
    "plain": ("#e8eef7", ""),
    "T2": ("#f6d5d1", "vision rate, $T_2 = n\\,T_1$"),
    "T1": ("#fbe3c4", "ALTER rate, $T_1$ = 28 ms"),
    "continuous": ("#d7e4f3", "continuous time"),
}
#: Most items one diagram holds (past that no row fits on a page).
MAX_ITEMS = 24
_INK = "0.15"
_MINUS = "\N{MINUS SIGN}"


@dataclass(frozen=True)
class Block:
    """One box of a diagram.

    Parameters
    ----------
    label : str
        The text in the box: several lines and matplotlib's mathtext allowed.
    kind : str
        Its fill colour by what it stands for, one of :data:`KINDS`: ``"plain"``,
        ``"T2"`` (the vision rate), ``"T1"`` (the ALTER rate) or ``"continuous"``.
    note : str
        Smaller text under the box (where it runs, what it needs), or ``""``.
    side : str
        The label of a second input entering the box from outside the chain (from
        above on the first row, from below on the second), or ``""`` for none.

    Raises
    ------
    TypeError
        If a field is not a string.
    ValueError
        If ``label`` is empty or ``kind`` not one of :data:`KINDS`.
    """

    label: str
    kind: str = "plain"
    note: str = ""
    side: str = ""

    def __post_init__(self):
        for name in ("label", "note", "side"):
            _checks.text(name, getattr(self, name))
        if not self.label.strip():
            raise ValueError("label must be a non-empty text, got ''")
        _checks.choice("kind", self.kind, KINDS)


@dataclass(frozen=True)
class Junction:
    """A summing junction, Σ: the chain's signal enters with +.

    In a loop the first item is a junction, and the return path enters it from below
    with −. A junction may take one more input from outside the chain.

    Parameters
    ----------
    side : str
        The label of that input (from above on the first row, from below on the
        second), or ``""`` for none.
    sign : str
        Its sign, ``"+"`` or ``"-"`` (drawn as a minus sign).

    Raises
    ------
    TypeError
        If ``side`` or ``sign`` is not a string.
    ValueError
        If ``sign`` is not ``"+"`` or ``"-"``.
    """

    side: str = ""
    sign: str = "-"

    def __post_init__(self):
        _checks.text("side", self.side)
        sign = _checks.text("sign", self.sign)
        if sign not in ("+", "-", _MINUS):
            raise ValueError(f"sign must be '+' or '-', got {sign!r}")
        object.__setattr__(self, "sign", "+" if sign == "+" else _MINUS)


def _as_items(items) -> list:
    """The items as Blocks and Junctions (a string is a plain Block), checked."""
    if isinstance(items, (str, bytes)) or not isinstance(items, (list, tuple)):
        raise TypeError(f"items must be a list of Block, Junction or str, got {_checks._got(items)}")
    if not 1 <= len(items) <= MAX_ITEMS:
        raise ValueError(f"items must hold 1 to {MAX_ITEMS} blocks and junctions, got {len(items)}")
    out = []
    for i, item in enumerate(items):
        if isinstance(item, str):
            item = Block(item)
        _checks.instance(f"items[{i}]", item, (Block, Junction), "a Block, a Junction or a str")
        out.append(item)
    return out


def _as_signals(signals, count: int) -> list[str]:
    """One label per arrow into an item: ``signals[i]`` is the signal entering ``items[i]``."""
    if signals is None:
        return [""] * count
    if isinstance(signals, (str, bytes)) or not isinstance(signals, (list, tuple)):
        raise TypeError(f"signals must be a list of str, got {_checks._got(signals)}")
    for i, s in enumerate(signals):
        _checks.text(f"signals[{i}]", s)
    if len(signals) != count:
        raise ValueError(f"signals must hold one label per item ({count}: signals[i] enters items[i]), "
                         f"got {len(signals)}")
    return list(signals)


class _Canvas:
    """An axes whose data units are inches, with the extent of what is drawn on it."""

    def __init__(self, ax, fontsize: float):
        self.ax, self.fs, self.k = ax, fontsize, fontsize / 10.0
        self.renderer = ax.figure.canvas.get_renderer()
        self.extent = [math.inf, -math.inf, math.inf, -math.inf]

    def text(self, s: str, scale: float = 1.0, **style):
        """A text artist, not placed yet, with its width and height in inches (None for "")."""
        if not s:
            return None, 0.0, 0.0
        style = {"ha": "center", "va": "center", "ma": "center", "color": _INK, **style}
        t = self.ax.text(0.0, 0.0, s, fontsize=self.fs * scale, **style)
        box = t.get_window_extent(self.renderer)
        return t, box.width / self.ax.figure.dpi, box.height / self.ax.figure.dpi

    def place(self, measured, x: float, y: float) -> None:
        t, w, h = measured
        if t is None:
            return
        t.set_position((x, y))
        left = x - w * {"left": 0.0, "center": 0.5, "right": 1.0}[t.get_ha()]
        bottom = y - h * {"bottom": 0.0, "baseline": 0.2, "center": 0.5, "center_baseline": 0.5, "top": 1.0}[t.get_va()]
        self.grow(left, left + w, bottom, bottom + h)

    def grow(self, x0: float, x1: float, y0: float, y1: float) -> None:
        e = self.extent
        self.extent = [min(e[0], x0), max(e[1], x1), min(e[2], y0), max(e[3], y1)]

    def line(self, xs, ys) -> None:
        self.ax.plot(xs, ys, color=_INK, lw=1.0, solid_capstyle="butt")
        self.grow(min(xs), max(xs), min(ys), max(ys))

    def arrow(self, start, end) -> None:
        self.ax.annotate("", xy=end, xytext=start, annotation_clip=False,
                         arrowprops=dict(arrowstyle="-|>", color=_INK, lw=1.0, shrinkA=0, shrinkB=0,
                                         mutation_scale=11 * self.k))
        self.grow(min(start[0], end[0]), max(start[0], end[0]), min(start[1], end[1]), max(start[1], end[1]))


class _Diagram:
    """The layout and drawing of one diagram, in inches (sizes scale with the font)."""

    def __init__(self, canvas: _Canvas, items, signals, output: str, loop: bool, fold: int | None):
        c, k = canvas, canvas.k
        self.c, self.items, self.loop = c, items, loop
        self.pad, self.radius, self.gap, self.space = 0.09 * k, 0.15 * k, 0.34 * k, 0.08 * k
        self.split = len(items) if fold is None else fold
        self.labels = [c.text(b.label) if isinstance(b, Block) else c.text("Σ", 0.9) for b in items]
        self.notes = [c.text(b.note, 0.9, va="top", color="0.35") if isinstance(b, Block) else c.text("")
                      for b in items]
        self.signals = [c.text(s, va="bottom") for s in signals]
        self.output = c.text(output, va="bottom")
        self.width = [2 * self.radius if isinstance(b, Junction) else w + 2 * self.pad
                      for b, (_, w, _) in zip(items, self.labels)]
        self.x = [0.0] * len(items)  # centres
        self.y = [0.0] * len(items)

    def row(self, i: int) -> int:
        return 0 if i < self.split else 1

    def half_height(self, i: int) -> float:
        """Half the height of item i's box: every box of a row is as tall as the row's tallest."""
        if isinstance(self.items[i], Junction):
            return self.radius
        same = [j for j in range(len(self.items)) if self.row(j) == self.row(i) and isinstance(self.items[j], Block)]
        return max(self.labels[j][2] for j in same) / 2 + self.pad

    def arrow_length(self, measured, target: int | None = None) -> float:
        """Length of an arrow that carries the label ``measured`` (into item ``target``: a junction needs room
        for its sign)."""
        extra = 0.1 * self.c.k if target is not None and isinstance(self.items[target], Junction) else 0.0
        return max(self.gap, measured[1] + 2 * self.space) + extra

    def layout(self) -> None:
        """Centres of every item: the first row left to right, the second right to left."""
        left = self.arrow_length(self.signals[0], 0)
        for i in range(self.split):
            if i:
                left += self.arrow_length(self.signals[i], i)
            self.x[i] = left + self.width[i] / 2
            left += self.width[i]
        if self.split == len(self.items):
            return
        below = max(self.half_height(i) + self.notes[i][2] for i in range(self.split))
        above = max([self.half_height(i) for i in range(self.split, len(self.items))]
                    + [self.signals[i][2] + 0.05 for i in range(self.split + 1, len(self.items))])
        y1 = -(below + 0.45 * self.c.k + above)
        self.turn = left + 0.3 * self.c.k
        right = self.turn - self.gap
        for i in range(self.split, len(self.items)):
            if i > self.split:
                right -= self.arrow_length(self.signals[i], i)
            self.x[i], self.y[i] = right - self.width[i] / 2, y1
            right -= self.width[i]
        if self.loop:  # the return path must reach the first junction from the right
            short = self.x[0] + self.arrow_length(self.output, 0) - right
            if short > 0:
                self.turn += short
                for i in range(self.split, len(self.items)):
                    self.x[i] += short

    def draw_items(self) -> None:
        c = self.c
        for i, item in enumerate(self.items):
            x, y, h = self.x[i], self.y[i], self.half_height(i)
            c.place(self.labels[i], x, y)
            if isinstance(item, Junction):
                from matplotlib.patches import Circle

                c.ax.add_patch(Circle((x, y), self.radius, fc="white", ec=_INK, lw=1.0))
                c.grow(x - h, x + h, y - h, y + h)
            else:
                from matplotlib.patches import FancyBboxPatch

                w, r = self.width[i], 0.04 * c.k
                c.ax.add_patch(FancyBboxPatch((x - w / 2 + r, y - h + r), w - 2 * r, 2 * h - 2 * r,
                                              boxstyle=f"round,pad={r}", fc=KINDS[item.kind][0], ec="0.3", lw=1.0))
                c.grow(x - w / 2, x + w / 2, y - h, y + h)
                c.place(self.notes[i], x, y - h - 0.05 * c.k)
            if item.side:
                self.side_input(i)

    def side_input(self, i: int) -> None:
        """The extra input of item i, from above on the first row, from below on the second."""
        c, item = self.c, self.items[i]
        x, h, up = self.x[i], self.half_height(i), 1.0 if self.row(i) == 0 else -1.0
        clear = 0.0 if up > 0 else self.notes[i][2] + 0.05 * c.k
        edge = self.y[i] + up * h
        start = edge + up * (clear + 0.38 * c.k)
        c.arrow((x, start), (x, edge))
        c.place(c.text(item.side, va="bottom" if up > 0 else "top"), x, start + up * 0.04 * c.k)
        if isinstance(item, Junction):
            self.sign(i, item.sign, dx=-1.0 if self.row(i) == 0 else 1.0, dy=up)

    def sign(self, i: int, text: str, dx: float, dy: float) -> None:
        """A sign beside junction i, in the quadrant (dx, dy) of its centre."""
        d = 1.05 * self.radius
        style = {"ha": "left" if dx > 0 else "right", "va": "bottom" if dy > 0 else "top"}
        self.c.place(self.c.text(text, **style), self.x[i] + dx * d, self.y[i] + dy * d)

    def entry(self, i: int, direction: float) -> float:
        """The x where an arrow going ``direction`` (+1 right, -1 left) enters item i."""
        return self.x[i] - direction * self.width[i] / 2

    def exit(self, i: int, direction: float) -> float:
        return self.x[i] + direction * self.width[i] / 2

    def connect(self) -> None:
        """The arrows between items, each with its signal's label above it."""
        c, n = self.c, len(self.items)
        start = self.entry(0, 1.0) - self.arrow_length(self.signals[0], 0)
        self.labelled_arrow(start, self.entry(0, 1.0), self.y[0], self.signals[0], 0)
        for i in range(1, n):
            if i == self.split:
                y0, y1 = self.y[i - 1], self.y[i]
                c.line([self.exit(i - 1, 1.0), self.turn, self.turn], [y0, y0, y1])
                c.arrow((self.turn, y1), (self.entry(i, -1.0), y1))
                if self.signals[i][0] is not None:
                    self.signals[i][0].set(ha="left", va="center")
                c.place(self.signals[i], self.turn + self.space, (y0 + y1) / 2)
                continue
            direction = 1.0 if self.row(i) == 0 else -1.0
            self.labelled_arrow(self.exit(i - 1, direction), self.entry(i, direction), self.y[i], self.signals[i], i)
        for i, item in enumerate(self.items):
            if isinstance(item, Junction) and not (i == 0 and self.loop):
                first = self.row(i) == 0
                self.sign(i, "+", dx=-1.0 if first else 1.0, dy=-1.0 if first else 1.0)
        self.close()

    def labelled_arrow(self, x0: float, x1: float, y: float, measured, target: int | None = None) -> None:
        """An arrow from x0 to x1 at height y, its label centred above it (clear of a junction's sign)."""
        self.c.arrow((x0, y), (x1, y))
        room = self.arrow_length(measured, target) - self.arrow_length(measured)
        self.c.place(measured, (x0 + x1) / 2 - math.copysign(room / 2, x1 - x0), y + 0.05 * self.c.k)

    def close(self) -> None:
        """The output: an arrow out of the last item, or the return path into the first junction."""
        c, last = self.c, len(self.items) - 1
        direction = 1.0 if self.row(last) == 0 else -1.0
        x_out, y = self.exit(last, direction), self.y[last]
        if not self.loop:
            self.labelled_arrow(x_out, x_out + direction * self.arrow_length(self.output), y, self.output)
            return
        self.sign(0, "+", dx=-1.0, dy=1.0)
        self.sign(0, _MINUS, dx=-1.0, dy=-1.0)
        bottom = self.y[0] - self.radius
        if direction < 0:  # two rows: along the second row's line, then up
            c.line([x_out, self.x[0], self.x[0]], [y, y, bottom - 0.3 * c.k])
            c.place(self.output, (x_out + self.x[0]) / 2, y + 0.05 * c.k)
            c.arrow((self.x[0], bottom - 0.3 * c.k), (self.x[0], bottom))
            return
        low = min(self.y[i] - self.half_height(i) - self.notes[i][2] for i in range(len(self.items))) - 0.3 * c.k
        note = self.notes[last][1] / 2 + self.x[last] + self.space if self.notes[last][0] is not None else x_out
        x_turn = max(x_out + self.gap * 0.6, note)
        c.line([x_out, x_turn, x_turn, self.x[0], self.x[0]], [y, y, low, low, bottom - 0.3 * c.k])
        c.arrow((self.x[0], bottom - 0.3 * c.k), (self.x[0], bottom))
        t, w, h = self.output
        if t is not None:
            t.set_va("top")
        c.place(self.output, (x_turn + self.x[0]) / 2, low - 0.06 * c.k)

    def legend(self) -> None:
        """A swatch and its meaning for each kind used, under the diagram."""
        from matplotlib.patches import Rectangle

        c = self.c
        kinds = [k for k in KINDS if k != "plain" and any(isinstance(b, Block) and b.kind == k for b in self.items)]
        x, y = c.extent[0], c.extent[2] - 0.3 * c.k
        for kind in kinds:
            c.ax.add_patch(Rectangle((x, y - 0.09 * c.k), 0.3 * c.k, 0.18 * c.k, fc=KINDS[kind][0], ec="0.3", lw=1.0))
            c.grow(x, x + 0.3 * c.k, y - 0.09 * c.k, y + 0.09 * c.k)
            measured = c.text(KINDS[kind][1], 0.9, ha="left")
            c.place(measured, x + 0.38 * c.k, y)
            x += 0.38 * c.k + measured[1] + 0.35 * c.k


def block_diagram(items, signals=None, *, output: str = "", loop: bool = False, fold: int | None = None,
                  title: str | None = None, legend: bool = False, fontsize: float = 10.0):
    """Draw a chain of blocks and junctions, open or closed into a loop, in a new figure.

    Parameters
    ----------
    items : list of Block, Junction or str
        The chain in signal order; a string is a plain :class:`Block`. In a loop the
        first item must be a :class:`Junction`.
    signals : list of str, optional
        One label per item: ``signals[i]`` labels the arrow into ``items[i]`` (the
        first is the chain's input, the reference of a loop); ``""`` for none.
    output : str
        The label of the signal leaving the last item: on its arrow in an open chain,
        on the return path in a loop.
    loop : bool
        Close the chain: the last item's output returns to the first junction, where
        it enters with −.
    fold : int, optional
        Fold the chain onto two rows: the first ``fold`` items left to right, the rest
        right to left under them (1 to ``len(items) - 1``). Default: one row.
    title : str, optional
        A title above the diagram, at its left.
    legend : bool
        Explain the colours of the kinds used (the rates, :data:`KINDS`) under it.
    fontsize : float
        Size of the labels, pt (6 to 24); boxes, arrows and the figure scale with it.

    Returns
    -------
    matplotlib.figure.Figure
        A figure as large as the diagram, in inches at ``fontsize``; its one axes holds
        the drawing in inch units, with no frame.

    Raises
    ------
    TypeError
        If ``items`` is not a list of Block, Junction or str, a signal or ``output``
        not a string, ``loop`` or ``legend`` not a bool, ``fold`` not an integer, or
        ``fontsize`` not a number.
    ValueError
        If there are no items or more than :data:`MAX_ITEMS`, ``signals`` does not
        hold one label per item, ``fold`` leaves a row empty, a loop does not start
        with a junction, or ``fontsize`` is out of range.
    """
    items = _as_items(items)
    signals = _as_signals(signals, len(items))
    output = _checks.text("output", output)
    loop, legend = _checks.flag("loop", loop), _checks.flag("legend", legend)
    if fold is not None:
        if len(items) < 2:
            raise ValueError(f"fold needs 2 items or more to fold, got {len(items)} item")
        fold = _checks.integer("fold", fold, minimum=1, maximum=len(items) - 1)
    title = _checks.text("title", title, allow_none=True)
    fontsize = _checks.number("fontsize", fontsize, minimum=6.0, maximum=24.0, unit="pt")
    if loop and not isinstance(items[0], Junction):
        raise ValueError(f"a loop must start with a Junction (where the return path enters), got "
                         f"{type(items[0]).__name__} {getattr(items[0], 'label', '')!r}")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8.0, 3.0), layout="none")
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.axis("off")
    canvas = _Canvas(ax, fontsize)
    diagram = _Diagram(canvas, items, signals, output, loop, fold)
    diagram.layout()
    diagram.draw_items()
    diagram.connect()
    if legend:
        diagram.legend()
    if title:
        canvas.place(canvas.text(title, 1.1, ha="left", va="bottom", ma="left"), canvas.extent[0],
                     canvas.extent[3] + 0.15 * canvas.k)
    margin = 0.1 * canvas.k
    x0, x1, y0, y1 = canvas.extent
    fig.set_size_inches(x1 - x0 + 2 * margin, y1 - y0 + 2 * margin)
    ax.set_xlim(x0 - margin, x1 + margin)
    ax.set_ylim(y0 - margin, y1 + margin)
    return fig
