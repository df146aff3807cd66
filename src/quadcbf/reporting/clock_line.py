"""An animation's clock line ("t = 3.45 s   clearance +0.12 m   playback 1x real time") drawn fast: the fixed
words once, into the static background, and only the changing numbers on every frame.

matplotlib 3.11 lays out and rasterises a text glyph by glyph in Python, about 0.17 ms a character here: the
whole line of some 55 characters cost 10 ms a frame, 80 % of an animation's time. The line is set in a
monospaced font, where every character advances the pen by the same width, so a field's place is its
character offset times that advance, and the line drawn in pieces is the line drawn at once (tested pixel
for pixel against it).
"""

from __future__ import annotations

from collections.abc import Sequence

from matplotlib.axes import Axes
from matplotlib.font_manager import FontProperties
from matplotlib.text import Text
from matplotlib.transforms import offset_copy

FONT_SIZE_PT = 9.0
FONT = FontProperties(family="monospace", size=FONT_SIZE_PT)


def monospace_advance_px(ax: Axes) -> float:
    """The pen advance of one character of FONT on ax's canvas, in pixels, as the renderer lays it out
    (hinting included): the width of 21 characters less that of one, over 20."""
    renderer = ax.figure.canvas.get_renderer()
    one = renderer.get_text_width_height_descent("0", FONT, ismath=False)[0]
    many = renderer.get_text_width_height_descent("0" * 21, FONT, ismath=False)[0]
    return (many - one) / 20.0


class ClockLine:
    """A line of fixed words and fields of fixed widths whose top left is at (x, y) in axes coordinates.

    ``parts``: the line in order, a str for fixed words and an int for a field of that many characters.
    ``static`` is the line with its fields blank (draw it with the background), ``fields`` one artist per
    field (redraw them each frame); ``set(*values)`` fills the fields, each right-aligned to its width."""

    def __init__(self, ax: Axes, x: float, y: float, parts: Sequence[str | int]) -> None:
        self.parts = list(parts)
        self.widths = [p for p in self.parts if isinstance(p, int)]
        blank = "".join(p if isinstance(p, str) else " " * p for p in self.parts)
        # Every piece on one baseline, a font size below the top: aligned by "top", each piece would sit at its
        # own ink's height (measured: half a pixel apart).
        def at(offset_pt: float) -> dict:
            where = offset_copy(ax.transAxes, fig=ax.figure, x=offset_pt, y=-FONT_SIZE_PT, units="points")
            return {"transform": where, "va": "baseline", "ha": "left", "fontproperties": FONT}

        self.static = ax.text(x, y, blank, **at(0.0))
        advance_pt = monospace_advance_px(ax) * 72.0 / ax.figure.dpi
        self.fields: list[Text] = []
        offset = 0
        for part in self.parts:
            if isinstance(part, str):
                offset += len(part)
                continue
            self.fields.append(ax.text(x, y, " " * part, **at(offset * advance_pt)))
            offset += part

    def set(self, *values: str) -> None:
        """Fill the fields (each at most its width, right-aligned in it)."""
        if len(values) != len(self.fields):
            raise ValueError(f"the clock line has {len(self.fields)} fields, got {len(values)} values")
        for field, width, value in zip(self.fields, self.widths, values, strict=True):
            if len(value) > width:
                raise ValueError(f"{value!r} is wider than its field of {width} characters")
            field.set_text(value.rjust(width))

    def text(self) -> str:
        """The whole line as it reads on the frame."""
        values = iter(f.get_text() for f in self.fields)
        return "".join(p if isinstance(p, str) else next(values) for p in self.parts)
