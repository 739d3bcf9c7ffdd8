"""Pure-NumPy rendering of live force and current traces, for ``render_mode="rgb_array"``.

:class:`TracePlot` draws straight into a ``uint8`` RGB array: no matplotlib, no pygame, no display, so it runs headless
(Gymnasium's ``RecordVideo``) in about a millisecond a frame, and importing it costs nothing beyond NumPy. Text uses a
built-in 5x7 bitmap font.

>>> import numpy as np
>>> from mr_env.rendering import TracePlot
>>> t = np.linspace(4.7, 5.0, 301)  # s
>>> frame = TracePlot().draw(t, [np.sin(40 * t), 0.9 * np.sin(40 * t)], current=0.5 + 0.4 * np.sin(40 * t))
>>> frame.shape, frame.dtype
((400, 600, 3), dtype('uint8'))
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["CURRENT_COLOUR", "FORCE_COLOURS", "MIN_HEIGHT", "MIN_WIDTH", "TracePlot", "text_mask"]

Colour = tuple[int, int, int]

FORCE_COLOURS: tuple[Colour, ...] = (
    (20, 20, 20),  # reference: near-black
    (31, 119, 180),  # actual force: blue
    (150, 150, 150),  # raw (unfiltered) reference: grey
    (44, 160, 44),  # green
    (214, 39, 40),  # red
    (148, 103, 189),  # purple
)
"""RGB colour of ``force_traces[i]`` (cycled when there are more traces than colours)."""
CURRENT_COLOUR: Colour = (255, 127, 14)
"""RGB colour of the coil-current trace (orange)."""
BACKGROUND: Colour = (255, 255, 255)
GRID_COLOUR: Colour = (226, 226, 226)
FRAME_COLOUR: Colour = (90, 90, 90)
TEXT_COLOUR: Colour = (50, 50, 50)
LEGEND_EDGE: Colour = (200, 200, 200)

MIN_WIDTH, MIN_HEIGHT = 120, 80
"""Smallest accepted image size in pixels."""

GLYPH_H, GLYPH_W = 7, 5
"""Glyph size of the built-in font in pixels (each character advances ``GLYPH_W + 1``)."""
_PX_LIMIT = 1e6  # pixel coordinates are clipped to +-this, so absurd data cannot overflow the geometry

# 5x7 font: pairs "<char> <7 rows as 2 hex digits each, bit 4 = leftmost pixel>". Unknown characters are blank.
_FONT_TABLE = """
0 0E11131519110E 1 040C040404040E 2 0E11010204081F 3 1F02040201110E 4 02060A121F0202 5 1F101E0101110E
6 0608101E11110E 7 1F010204080808 8 0E11110E11110E 9 0E11110F01020C A 0E1111111F1111 B 1E11111E11111E
C 0E11101010110E D 1C12111111121C E 1F10101E10101F F 1F10101E101010 G 0E11101711110F H 1111111F111111
I 0E04040404040E J 0702020202120C K 11121418141211 L 1010101010101F M 111B1515111111 N 11111915131111
O 0E11111111110E P 1E11111E101010 Q 0E11111115120D R 1E11111E141211 S 0F10100E01011E T 1F040404040404
U 1111111111110E V 11111111110A04 W 1111111515150A X 11110A040A1111 Y 1111110A040404 Z 1F01020408101F
a 00000E010F110F b 1010161911111E c 00000E1010110E d 01010D1311110F e 00000E111F100E f 0609081C080808
g 00000F110F010E h 10101619111111 i 04000C0404040E j 0200060202120C k 10101214181412 l 0C04040404040E
m 00001A15151111 n 00001619111111 o 00000E1111110E p 00001E111E1010 q 00000D130F0101 r 00001619101010
s 00000E100E011E t 08081C08080906 u 0000111111130D v 00001111110A04 w 0000111115150A x 0000110A040A11
y 000011110F010E z 00001F0204081F . 00000000000C0C - 0000001F000000 + 0004041F040400 : 000C0C000C0C00
= 00001F001F0000 / 00010204081000 ( 02040808080402 ) 08040202020408 , 000000000C0408 % 18190204081303
_ 0000000000001F [ 0E08080808080E ] 0E02020202020E | 04040404040404 * 0004150E150400 ' 04040800000000
< 02040810080402 > 08040201020408
"""


def _parse_font(table: str) -> tuple[dict[str, int], np.ndarray]:
    """Glyph index by character and the glyph cells, ``(n + 1, GLYPH_H, GLYPH_W + 1)`` bool; the last cell is blank."""
    tokens = table.split()
    chars, codes = tokens[0::2], tokens[1::2]
    rows = np.array([[int(code[i : i + 2], 16) for i in range(0, 2 * GLYPH_H, 2)] for code in codes], dtype=np.uint8)
    bits = ((rows[:, :, None] >> np.arange(GLYPH_W - 1, -1, -1, dtype=np.uint8)) & 1).astype(bool)
    cells = np.zeros((len(chars) + 1, GLYPH_H, GLYPH_W + 1), dtype=bool)  # + 1 column of spacing, + 1 blank cell
    cells[:-1, :, :GLYPH_W] = bits
    return {c: i for i, c in enumerate(chars)}, cells


_GLYPH_INDEX, _GLYPHS = _parse_font(_FONT_TABLE)


def text_mask(text: str, scale: int = 1) -> np.ndarray:
    """Boolean ink mask of ``text`` in the built-in font: ``(7 * scale, (6 * len(text) - 1) * scale)``.

    Characters outside the font (and ``" "``) are blank cells; ``scale`` repeats every font pixel ``scale`` times.
    """
    if not text:
        return np.zeros((GLYPH_H * scale, 0), dtype=bool)
    blank = len(_GLYPHS) - 1
    cells = _GLYPHS[[_GLYPH_INDEX.get(ch, blank) for ch in text]]
    mask = cells.transpose(1, 0, 2).reshape(GLYPH_H, -1)[:, :-1]
    if scale > 1:
        mask = mask.repeat(scale, axis=0).repeat(scale, axis=1)
    return mask


def _text_width(text: str, scale: int) -> int:
    return max(0, (GLYPH_W + 1) * len(text) - 1) * scale


def _blit(img: np.ndarray, mask: np.ndarray, x: int, y: int, colour: Colour) -> None:
    """Paint ``colour`` where ``mask`` is set, with its top-left corner at pixel ``(x, y)``; clipped to the image."""
    h, w = mask.shape
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, img.shape[1]), min(y + h, img.shape[0])
    if x0 < x1 and y0 < y1:
        _paint(img[y0:y1, x0:x1], mask[y0 - y : y1 - y, x0 - x : x1 - x], colour)


def _paint(region: np.ndarray, where: np.ndarray | tuple[np.ndarray, ...], colour: Colour) -> None:
    """``region[where] = colour`` (a bool mask or index arrays), a channel at a time: several times faster than
    broadcasting the RGB triple."""
    for channel, value in enumerate(colour):
        region[..., channel][where] = value


def _fill(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, colour: Colour) -> None:
    """Fill the rectangle ``[x0, x1) x [y0, y1)``, clipped to the image."""
    img[max(y0, 0) : max(y1, 0), max(x0, 0) : max(x1, 0)] = colour


def _outline(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, colour: Colour) -> None:
    """1 px outline just outside the rectangle ``[x0, x1) x [y0, y1)``."""
    _fill(img, x0 - 1, y0 - 1, x1 + 1, y0, colour)
    _fill(img, x0 - 1, y1, x1 + 1, y1 + 1, colour)
    _fill(img, x0 - 1, y0 - 1, x0, y1 + 1, colour)
    _fill(img, x1, y0 - 1, x1 + 1, y1 + 1, colour)


def _nice_step(raw: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= ``raw``."""
    if not (raw > 0 and math.isfinite(raw)):
        return 1.0
    power = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0):
        if raw <= m * power * (1 + 1e-9):
            return m * power
    return 10.0 * power


def _ticks(lo: float, hi: float, target: int) -> tuple[np.ndarray, float]:
    """About ``target`` nice tick values in ``[lo, hi]`` and their spacing."""
    step = _nice_step((hi - lo) / max(target, 1))
    k = np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1)
    return k * step, step


def _format_tick(value: float, step: float) -> str:
    """Tick label with as many decimals as ``step`` needs (``%.3g`` for extreme magnitudes)."""
    if max(abs(value), step) >= 1e5 or step < 1e-4:
        return f"{value:.3g}"
    decimals = 0
    while decimals < 4 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1
    value = round(value, decimals)
    return f"{(value if value != 0 else 0.0):.{decimals}f}"  # no "-0.0"


def _auto_range(traces: Sequence[np.ndarray], n_ticks: int) -> tuple[float, float]:
    """Axis limits enclosing the finite data with a 5 % margin, symmetric about zero when nearly so, rounded out to
    multiples of the tick step that ``_ticks(lo, hi, n_ticks)`` will choose ((-1, 1) without finite data)."""
    finite = [v[np.isfinite(v)] for v in traces]
    finite = [v for v in finite if v.size]
    if not finite:
        return -1.0, 1.0
    lo, hi = min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)
    pad = max(abs(lo) * 0.1, 1.0) if hi - lo <= 1e-9 * max(abs(lo), abs(hi), 1.0) else 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if lo < 0 < hi and min(-lo, hi) >= 0.5 * max(-lo, hi):
        lo, hi = -max(-lo, hi), max(-lo, hi)
    step = _nice_step((hi - lo) / n_ticks)
    lo, hi = math.floor(lo / step) * step, math.ceil(hi / step) * step
    return (lo, hi) if math.isfinite(hi - lo) and hi > lo else (-1.0, 1.0)


def _check_range(name: str, value: object) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from err
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be finite with low < high, got {value!r}")
    return lo, hi


def _check_trace(name: str, values: ArrayLike, t: np.ndarray) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != t.shape:
        raise ValueError(f"{name} has shape {arr.shape} but t has shape {t.shape}: one sample per time is needed")
    return arr


def _to_px(values: np.ndarray, lo: float, hi: float, n: int, flip: bool = False) -> np.ndarray:
    """Map ``[lo, hi]`` onto pixel centres ``[0.5, n - 1.5]`` (reversed if ``flip``) so 2 px lines stay inside."""
    with np.errstate(over="ignore", invalid="ignore"):
        frac = (hi - values) / (hi - lo) if flip else (values - lo) / (hi - lo)
        return np.clip(0.5 + frac * (n - 2), -_PX_LIMIT, _PX_LIMIT)


def _ranges(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Concatenated ``arange(starts[i], starts[i] + counts[i])`` and, per element, the ``i`` it came from."""
    owner = np.repeat(np.arange(starts.size), counts)
    return starts[owner] + np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts), owner


def _line_pixels(x: np.ndarray, y: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)`` of the 2 px polyline through the pixel points ``(x, y)`` in an ``h x w`` panel.

    NaN points are skipped and break the line. Each segment (and each isolated point) is swept with a 2x2 px pen:
    per pixel column a segment covers the y-span it has within 1 px of the column centre; the spans of all segments
    are merged per column (min/max), which for dense signals (many samples per column) is exactly their envelope.
    The work scales with samples + columns + painted pixels, never with samples x pixels.
    """
    valid = np.isfinite(x) & np.isfinite(y)
    pair = valid[:-1] & valid[1:]
    alone = valid.copy()
    alone[:-1] &= ~pair
    alone[1:] &= ~pair
    xa, xb = np.concatenate([x[:-1][pair], x[alone]]), np.concatenate([x[1:][pair], x[alone]])
    ya, yb = np.concatenate([y[:-1][pair], y[alone]]), np.concatenate([y[1:][pair], y[alone]])
    swap = xb < xa
    xa, xb = np.clip(np.where(swap, xb, xa), -2.0, w + 1.0), np.clip(np.where(swap, xa, xb), -2.0, w + 1.0)
    ya, yb = np.where(swap, yb, ya), np.where(swap, ya, yb)
    first = np.ceil(xa - 1.0).astype(np.intp)  # columns whose centre is within 1 px of the segment's x-extent
    col, seg = _ranges(first, np.ceil(xb + 1.0).astype(np.intp) - first)
    dx = xb - xa
    slope = np.divide(yb - ya, dx, out=np.zeros_like(dx), where=dx > 0)[seg]
    x_left, x_right = np.maximum(xa[seg], col - 1.0), np.minimum(xb[seg], col + 1.0)
    y_left = ya[seg] + slope * (x_left - xa[seg])
    y_right = np.where(dx[seg] > 0, ya[seg] + slope * (x_right - xa[seg]), yb[seg])  # vertical: the whole span
    keep = (col >= 0) & (col < w)
    col_lo, col_hi = np.full(w, np.inf), np.full(w, -np.inf)
    np.minimum.at(col_lo, col[keep], np.minimum(y_left, y_right)[keep])
    np.maximum.at(col_hi, col[keep], np.maximum(y_left, y_right)[keep])
    drawn = np.flatnonzero(col_lo <= col_hi)
    top = np.clip(np.ceil(col_lo[drawn] - 1.0), 0, h).astype(np.intp)  # rows within 1 px of the span
    stop = np.clip(np.ceil(col_hi[drawn] + 1.0), 0, h).astype(np.intp)
    rows, owner = _ranges(top, np.maximum(stop - top, 0))
    return rows, drawn[owner]


class TracePlot:
    """Two-panel strip chart rendered with NumPy only: force traces (N) above, coil current (A) below, over t (s).

    Parameters
    ----------
    width, height:
        Image size in pixels, at least ``MIN_WIDTH`` x ``MIN_HEIGHT`` (120 x 80). Text and margins double from about
        1000 x 660 on.
    force_range:
        Fixed force axis ``(low, high)`` in N. ``None`` auto-scales every frame to the data (5 % margin, nice limits,
        symmetric about zero when the data nearly is). Forces of 1 kN and more are labelled in kN.
    current_range:
        Current axis ``(low, high)`` in A; data outside it is clipped away.
    labels:
        Legend entries for ``force_traces[0], [1], ...``; traces beyond ``len(labels)`` go unlabelled, ``()`` draws no
        legend.

    The layout is fixed by the size alone (title row, upper panel about 70 % of the plot height, lower panel, time
    tick labels), so successive video frames do not jump. The interiors of the panels, in image pixels
    ``(x0, y0, x1, y1)`` with exclusive ends, are ``force_box`` and ``current_box``.
    """

    def __init__(
        self,
        width: int = 600,
        height: int = 400,
        force_range: tuple[float, float] | None = None,
        current_range: tuple[float, float] = (0.0, 1.0),
        labels: Sequence[str] = ("reference", "force"),
        colours: Sequence[Colour] | None = None,
    ) -> None:
        width, height = operator.index(width), operator.index(height)
        #: colour of ``force_traces[i]`` (default :data:`FORCE_COLOURS`), cycled
        self.colours: tuple[Colour, ...] = tuple(tuple(int(c) for c in col) for col in (colours or FORCE_COLOURS))
        if not self.colours or any(len(c) != 3 or min(c) < 0 or max(c) > 255 for c in self.colours):
            raise ValueError(f"colours must be RGB triples of integers in 0..255, got {colours!r}")
        if width < MIN_WIDTH or height < MIN_HEIGHT:
            raise ValueError(f"image size {width}x{height} is too small: at least {MIN_WIDTH}x{MIN_HEIGHT} px")
        self.width, self.height = width, height
        self.force_range = None if force_range is None else _check_range("force_range", force_range)
        self.current_range = _check_range("current_range", current_range)
        self.labels: tuple[str, ...] = (labels,) if isinstance(labels, str) else tuple(str(s) for s in labels)
        s = self.scale = max(1, min(width // 500, height // 330))
        top, bottom, gap = 15 * s, 15 * s, 10 * s
        left, right = 6 * (GLYPH_W + 1) * s + 8 * s, 10 * s  # room for 6-character tick labels
        area = height - top - bottom - gap
        upper = round(0.7 * area)
        self.force_box = (left, top, width - right, top + upper)
        self.current_box = (left, top + upper + gap, width - right, height - bottom)
        self._n_ticks = (
            max(2, (width - right - left) // (60 * s)),
            max(3, upper // (30 * s)),
            max(2, (area - upper) // (30 * s)),
        )

    def draw(
        self,
        t: ArrayLike,
        force_traces: Sequence[ArrayLike],
        current: ArrayLike | None = None,
        title: str = "",
    ) -> np.ndarray:
        """Render one frame and return it as a fresh ``uint8`` array of shape ``(height, width, 3)``.

        Parameters
        ----------
        t:
            Sample times in s, 1-D and increasing; the time axis spans its finite minimum to maximum.
        force_traces:
            Forces in N, each with ``t``'s shape, drawn in ``FORCE_COLOURS`` order (later traces on top).
        current:
            Coil current in A with ``t``'s shape, or ``None`` for an empty lower panel.
        title:
            Text centred above the upper panel.

        Non-finite samples (in ``t`` or a trace) are skipped and break the line; a lone finite sample is a dot; empty
        traces leave the frame, grid and labels only. Raises ``ValueError`` if ``t`` is not 1-D or a trace's shape
        differs from ``t``'s.
        """
        t_arr = np.asarray(t, dtype=float)
        if t_arr.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t_arr.shape}")
        forces = [_check_trace(f"force_traces[{i}]", v, t_arr) for i, v in enumerate(force_traces)]
        amps = None if current is None else _check_trace("current", current, t_arr)

        img = np.empty((self.height, self.width * 3), dtype=np.uint8)
        img[:] = np.tile(np.array(BACKGROUND, dtype=np.uint8), self.width)  # one row broadcast: fast
        img = img.reshape(self.height, self.width, 3)
        s = self.scale
        t_fin = t_arr[np.isfinite(t_arr)]
        t_lo, t_hi = (float(t_fin.min()), float(t_fin.max())) if t_fin.size else (0.0, 1.0)
        if t_hi <= t_lo:
            t_lo, t_hi = t_lo - 0.5, t_hi + 0.5
        f_lo, f_hi = self.force_range if self.force_range is not None else _auto_range(forces, self._n_ticks[1])
        kilo = max(abs(f_lo), abs(f_hi)) >= 1000.0
        unit = 1e3 if kilo else 1.0

        fx0, fy0, fx1, _ = self.force_box
        pw = fx1 - fx0
        t_ticks, t_step = _ticks(t_lo, t_hi, self._n_ticks[0])
        t_cols = np.round(_to_px(t_ticks, t_lo, t_hi, pw)).astype(int)
        x_px = _to_px(t_arr, t_lo, t_hi, pw)
        colours = [self.colours[i % len(self.colours)] for i in range(len(forces))]
        panel_f = (self.force_box, f_lo / unit, f_hi / unit, self._n_ticks[1])
        self._panel(img, *panel_f, t_cols, x_px, [v / unit for v in forces], colours)
        panel_c = (self.current_box, *self.current_range, self._n_ticks[2])
        self._panel(img, *panel_c, t_cols, x_px, [] if amps is None else [amps], [CURRENT_COLOUR])
        self._axis_labels(img, "F (kN)" if kilo else "F (N)", "I (A)", t_ticks, t_step, t_cols)
        self._legend(img, len(forces))
        if title:
            w = _text_width(title, s)
            _blit(img, text_mask(title, s), max(2 * s, (fx0 + fx1 - w) // 2), (fy0 - GLYPH_H * s) // 2, TEXT_COLOUR)
        return img

    def _panel(
        self,
        img: np.ndarray,
        box: tuple[int, int, int, int],
        lo: float,
        hi: float,
        n_ticks: int,
        t_cols: np.ndarray,
        x_px: np.ndarray,
        traces: Sequence[np.ndarray],
        colours: Sequence[Colour],
    ) -> None:
        """Grid, traces (in axis units, over ``[lo, hi]``), frame, y ticks and their labels of one panel."""
        s = self.scale
        x0, y0, x1, y1 = box
        ph = y1 - y0
        ticks, step = _ticks(lo, hi, n_ticks)
        rows = np.round(_to_px(ticks, lo, hi, ph, flip=True)).astype(int)
        img[y0:y1, x0 + t_cols] = GRID_COLOUR
        img[y0 + rows, x0:x1] = GRID_COLOUR
        for values, colour in zip(traces, colours, strict=False):
            _paint(img[y0:y1, x0:x1], _line_pixels(x_px, _to_px(values, lo, hi, ph, flip=True), ph, x1 - x0), colour)
        _outline(img, x0, y0, x1, y1, FRAME_COLOUR)
        free_from = -(10**9)  # first image row not taken by a tick label yet
        for value, row in sorted(zip(ticks, rows, strict=True), key=lambda tick: tick[1]):  # top down
            _fill(img, x0 - 1 - 3 * s, y0 + row, x0 - 1, y0 + row + 1, FRAME_COLOUR)
            text = _format_tick(float(value), step)
            y = y0 + row - (GLYPH_H * s) // 2
            if y > free_from:
                _blit(img, text_mask(text, s), x0 - 1 - 5 * s - _text_width(text, s), y, TEXT_COLOUR)
                free_from = y + GLYPH_H * s

    def _axis_labels(
        self, img: np.ndarray, force_unit: str, current_unit: str, ticks: np.ndarray, step: float, cols: np.ndarray
    ) -> None:
        """Unit labels inside the panels' top-left corners; time ticks and "t (s)" under the lower panel."""
        s = self.scale
        for (x0, y0, _, y1), text in ((self.force_box, force_unit), (self.current_box, current_unit)):
            if (GLYPH_H + 4) * s > (y1 - y0) // 2:
                continue  # the label would hide half the panel
            _fill(img, x0 + 2 * s, y0 + 2 * s, x0 + 5 * s + _text_width(text, s), y0 + 4 * s + GLYPH_H * s, BACKGROUND)
            _blit(img, text_mask(text, s), x0 + 3 * s, y0 + 3 * s, TEXT_COLOUR)
        x0, _, x1, y1 = self.current_box
        y = y1 + 1 + 5 * s
        axis = "t (s)"
        axis_x = x1 - _text_width(axis, s)
        _blit(img, text_mask(axis, s), axis_x, y, TEXT_COLOUR)
        last_end = -(10**9)
        for value, col in zip(ticks, cols, strict=True):
            _fill(img, x0 + col, y1 + 1, x0 + col + 1, y1 + 1 + 3 * s, FRAME_COLOUR)
            text = _format_tick(float(value), step)
            w = _text_width(text, s)
            start = x0 + col - w // 2
            if start >= last_end + 4 * s and start + w <= axis_x - 4 * s:
                _blit(img, text_mask(text, s), start, y, TEXT_COLOUR)
                last_end = start + w

    def _legend(self, img: np.ndarray, n_traces: int) -> None:
        """Legend box in the upper panel's top-right corner: a colour swatch and label per labelled force trace."""
        names = self.labels[:n_traces]
        if not names:
            return
        s = self.scale
        _, y0, x1, _ = self.force_box
        swatch, line_h = 14 * s, (GLYPH_H + 3) * s
        box_w = 3 * s + swatch + 4 * s + max(_text_width(n, s) for n in names) + 3 * s
        bx0, by0 = x1 - 3 * s - box_w, y0 + 3 * s
        bx1, by1 = bx0 + box_w, by0 + len(names) * line_h + 2 * s
        if box_w > (x1 - self.force_box[0]) // 2 or by1 - by0 > (self.force_box[3] - y0) // 2:
            return  # too small a panel: the legend would hide the data
        _fill(img, bx0, by0, bx1, by1, BACKGROUND)
        _outline(img, bx0, by0, bx1, by1, LEGEND_EDGE)
        for i, name in enumerate(names):
            y = by0 + 2 * s + i * line_h
            mid = y + (GLYPH_H * s) // 2
            _fill(img, bx0 + 3 * s, mid - s + 1, bx0 + 3 * s + swatch, mid + s + 1, self.colours[i % len(self.colours)])
            _blit(img, text_mask(name, s), bx0 + 3 * s + swatch + 4 * s, y, TEXT_COLOUR)
