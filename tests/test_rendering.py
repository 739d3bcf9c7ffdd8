"""mr_env.rendering: the pure-NumPy trace plot behind render_mode="rgb_array"."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

from mr_env.rendering import CURRENT_COLOUR, FORCE_COLOURS, TracePlot, _auto_range, text_mask

N = 500
T = np.linspace(2.0, 2.3, N)  # s


def ink(img, colour):
    """Bool (height, width) mask of the pixels painted exactly ``colour``."""
    return np.all(img == np.array(colour, dtype=np.uint8), axis=-1)


def inside(mask, box):
    x0, y0, x1, y1 = box
    out = mask.copy()
    out[y0:y1, x0:x1] = False
    return mask[y0:y1, x0:x1], out


def test_shape_dtype_and_mostly_white_background():
    img = TracePlot().draw(T, [np.sin(30 * T), 0.8 * np.sin(30 * T)], current=0.5 + 0.3 * np.cos(30 * T), title="x")
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8
    assert ink(img, (255, 255, 255)).mean() > 0.75
    small = TracePlot(width=120, height=80).draw(T, [T])
    assert small.shape == (80, 120, 3) and small.dtype == np.uint8


@pytest.mark.parametrize(("value", "where"), [(100.0, "top"), (-100.0, "bottom"), (0.0, "middle")])
def test_constant_force_lands_in_the_expected_rows(value, where):
    plot = TracePlot(force_range=(-100.0, 100.0), labels=())
    img = plot.draw(T, [np.full(N, value)])
    x0, y0, x1, y1 = plot.force_box
    panel, elsewhere = inside(ink(img, FORCE_COLOURS[0]), plot.force_box)
    assert not elsewhere.any()
    rows = np.flatnonzero(panel.any(axis=1))
    expected = {"top": [0, 1], "bottom": [y1 - y0 - 2, y1 - y0 - 1]}.get(where)
    if expected is None:
        assert len(rows) == 2 and abs(rows.mean() - (y1 - y0 - 1) / 2) <= 1
    else:
        assert rows.tolist() == expected
    assert panel.any(axis=0).mean() > 0.9  # a line across the panel (minus the unit label's corner)


def test_each_trace_uses_its_colour():
    plot = TracePlot(force_range=(-10.0, 10.0))
    img = plot.draw(T, [np.full(N, 5.0), np.full(N, -5.0), np.full(N, 0.0)])
    _, y0, _, y1 = plot.force_box
    centre_rows = []
    for colour in FORCE_COLOURS[:3]:
        rows = np.flatnonzero(ink(img, colour)[y0 + 30 : y1].any(axis=1)) + y0 + 30  # below the legend swatches
        assert rows.size == 2
        centre_rows.append(rows.mean())
    assert centre_rows[0] < centre_rows[2] < centre_rows[1]  # +5 N above 0 N above -5 N


def test_current_is_drawn_in_the_lower_panel_in_orange():
    plot = TracePlot(current_range=(0.0, 2.0))
    img = plot.draw(T, [np.zeros(N)], current=np.full(N, 1.0))
    panel, elsewhere = inside(ink(img, CURRENT_COLOUR), plot.current_box)
    assert panel.any() and not elsewhere.any()
    rows = np.flatnonzero(panel.any(axis=1))
    h = plot.current_box[3] - plot.current_box[1]
    assert len(rows) == 2 and abs(rows.mean() - (h - 1) / 2) <= 1
    assert not ink(TracePlot().draw(T, [np.zeros(N)]), CURRENT_COLOUR).any()


def test_nan_samples_are_skipped_and_break_the_line():
    plot = TracePlot(force_range=(-1.0, 1.0), labels=())
    force = np.zeros(N)
    force[N // 4 : 3 * N // 4] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = plot.draw(T, [force, np.full(N, np.nan)], current=np.full(N, np.nan))
    x0, y0, x1, y1 = plot.force_box
    cols = ink(img, FORCE_COLOURS[0])[y0:y1, x0:x1].any(axis=0)
    pw = x1 - x0
    assert cols[: pw // 5].all() and cols[-pw // 5 :].all()
    assert not cols[int(0.3 * pw) : int(0.7 * pw)].any()
    assert not ink(img, FORCE_COLOURS[1]).any() and not ink(img, CURRENT_COLOUR).any()


def test_sparse_and_stepping_traces_stay_connected():
    plot = TracePlot(force_range=(0.0, 1.0), labels=())
    x0, y0, x1, y1 = plot.force_box
    img = plot.draw(np.array([0.0, 1.0]), [np.array([0.0, 1.0])])  # one diagonal segment
    line = ink(img, FORCE_COLOURS[0])[y0:y1, x0:x1]
    assert line.any(axis=0).all() and line.any(axis=1).all()
    step = np.where(T < T.mean(), 0.0, 1.0)
    line = ink(plot.draw(T, [step]), FORCE_COLOURS[0])[y0:y1, x0:x1]
    assert line.any(axis=1).all()  # the jump is drawn as a vertical stroke through every row
    jump = plot.draw(np.array([0.0, 0.5, 0.5, 1.0]), [np.array([np.nan, 0.0, 1.0, np.nan])])  # two at one time
    line = ink(jump, FORCE_COLOURS[0])[y0:y1, x0:x1]
    assert line.any(axis=1).all() and line.any(axis=0).sum() == 2  # a 2 px vertical stroke


def test_empty_single_sample_and_out_of_range_traces():
    plot = TracePlot(force_range=(-1.0, 1.0), labels=())
    empty = plot.draw(np.array([]), [np.array([])], current=np.array([]))
    assert not ink(empty, FORCE_COLOURS[0]).any() and not ink(empty, CURRENT_COLOUR).any()
    x0, y0, x1, _ = plot.force_box
    assert (empty[y0 - 1, x0:x1] < 128).all()  # the frame is still there
    dot = plot.draw(np.array([3.0]), [np.array([0.0])])
    assert ink(dot, FORCE_COLOURS[0]).sum() == 4  # a 2x2 px dot
    assert not ink(plot.draw(T, [np.full(N, 5.0)]), FORCE_COLOURS[0]).any()


@pytest.mark.parametrize("value", [0.0, 500.0, -2500.0])
def test_auto_range_handles_constant_and_varying_data(value):
    plot = TracePlot(labels=())
    _, y0, _, y1 = plot.force_box
    for force in (np.full(N, value), value + 50.0 * np.sin(40 * T)):
        rows = np.flatnonzero(ink(plot.draw(T, [force]), FORCE_COLOURS[0]).any(axis=1))
        assert rows.size and rows.min() >= y0 and rows.max() < y1
        if np.ptp(force) > 0:
            assert np.ptp(rows) > 0.6 * (y1 - y0)  # the y-axis is fitted to the data
        else:
            assert abs(rows.mean() - (y0 + y1) / 2) < 0.25 * (y1 - y0)


def test_auto_range_limits_are_nice_and_symmetric_when_nearly_so():
    lo, hi = _auto_range([10.0 + 100.0 * np.sin(40 * T)], 8)
    assert lo == -hi and 110.0 < hi <= 150.0
    lo, hi = _auto_range([np.array([300.0, 420.0]), np.array([np.nan, 380.0])], 8)
    assert lo == 280.0 and hi == 440.0  # 5 % margin, rounded out to the 20 N tick step
    assert _auto_range([np.full(3, np.nan)], 8) == (-1.0, 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 119}, "too small"),
        ({"height": 79}, "too small"),
        ({"force_range": (1.0, 1.0)}, "low < high"),
        ({"force_range": (0.0, np.inf)}, "finite"),
        ({"force_range": (np.nan, 1.0)}, "finite"),
        ({"current_range": (1.0, 0.0)}, "current_range must be finite with low < high"),
        ({"force_range": (1.0, 2.0, 3.0)}, "pair of numbers"),
    ],
)
def test_bad_construction_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TracePlot(**kwargs)


def test_mismatched_traces_raise():
    plot = TracePlot()
    with pytest.raises(ValueError, match=r"force_traces\[1\] has shape \(499,\) but t has shape \(500,\)"):
        plot.draw(T, [T, T[:-1]])
    with pytest.raises(ValueError, match=r"current has shape \(3,\)"):
        plot.draw(T, [T], current=np.zeros(3))
    with pytest.raises(ValueError, match="t must be 1-D"):
        plot.draw(np.zeros((2, 3)), [])


def test_output_is_deterministic():
    args = (T, [np.sin(50 * T), np.cos(50 * T)], np.abs(np.sin(20 * T)))
    a = TracePlot().draw(*args, title="same")
    b = TracePlot().draw(*args, title="same")
    assert np.array_equal(a, b)


def test_title_is_drawn_in_the_title_row_only():
    plot = TracePlot()
    blank, titled = plot.draw(T, [T]), plot.draw(T, [T], title="Force tracking 1.5 kN")
    changed = np.any(blank != titled, axis=-1)
    assert changed[: plot.force_box[1] - 1].sum() > 50
    assert not changed[plot.force_box[1] - 1 :].any()


def test_font():
    assert text_mask("kN").shape == (7, 11)
    assert text_mask("kN", scale=2).shape == (14, 22)
    assert not text_mask(" ~").any() and text_mask("0").any()
    glyphs = {c: text_mask(c).tobytes() for c in "0123456789.-+eAaZz()/:="}
    assert len(set(glyphs.values())) == len(glyphs)  # all distinct


def test_import_is_light():
    code = "import sys, mr_env.rendering; print(sorted(m for m in ('matplotlib', 'pygame') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
