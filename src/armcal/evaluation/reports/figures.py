"""Saving report figures (matplotlib, PNG, atomic) and the rules every report figure keeps.

* Every series gets its own colour (:func:`series_style`: 10 well-separated colours, then 20,
  then evenly spaced hues, each with its own marker), so no two series of a figure share one.
* No figure is larger than :data:`MAX_PIXELS` on a side (:func:`save_png` lowers the
  resolution of a tall figure instead of writing an 800 x 4000 px strip).
* :data:`FIGURE_HOOKS`: callables ``hook(fig, path)`` run on every figure before it is saved
  (the tests use one to check labels and colours of every report figure).
"""

from __future__ import annotations

import io
from pathlib import Path

from armcal.calib.io.atomic import atomic_write_bytes

#: largest width or height of a saved report picture [px]
MAX_PIXELS = 2000
#: hooks(fig, path) called on every figure before it is written (see the module docstring)
FIGURE_HOOKS: list = []
#: markers cycled with the colours (a second cue where colours are close)
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p")
#: the floor's line style on every plot that shows it
FLOOR_STYLE = {"ls": "--", "lw": 1.0}


def series_colors(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` distinct RGBA colours: tab10 up to 10, tab20 up to 20, evenly spaced hues of the
    HSV wheel (at two brightness levels) beyond."""
    import matplotlib

    if n <= 10:
        return [matplotlib.colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        cmap = matplotlib.colormaps["tab20"]
        order = list(range(0, 20, 2)) + list(range(1, 20, 2))  # dark ones first
        return [cmap(i) for i in order[:n]]
    from matplotlib.colors import hsv_to_rgb

    return [(*hsv_to_rgb((i / n, 0.85, 0.9 if i % 2 else 0.6)), 1.0) for i in range(n)]


def series_style(n: int) -> list[dict]:
    """Keyword arguments (``color``, ``marker``) for ``n`` series of one figure."""
    return [{"color": c, "marker": MARKERS[i % len(MARKERS)]}
            for i, c in enumerate(series_colors(n))]


def mark_floor(ax, x, floor, color, width: float | None = None) -> None:
    """Draw a series' floor [same unit as the plot]: a dashed line in the series' colour
    through the points ``x`` (numeric categories), or a black dash across each bar of
    ``width`` (in the bar's colour it would not show)."""
    import numpy as np

    x, floor = np.asarray(x, float), np.asarray(floor, float)
    if width is None:
        ax.plot(x, floor, color=color, **FLOOR_STYLE)
        ax._armcal_floor = "lines"
    else:
        ax.hlines(floor, x - width / 2, x + width / 2, colors="black", linestyles="--",
                  linewidth=1.5, zorder=3)
        ax._armcal_floor = "bars"


def floor_legend(ax) -> None:
    """The axes' legend, with one grey entry explaining the dashed floors (drawn with
    :func:`mark_floor`) when any is drawn."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    kind = getattr(ax, "_armcal_floor", None)
    if kind:
        handles.append(Line2D([], [], color="0.4" if kind == "lines" else "black",
                              **FLOOR_STYLE))
        labels.append("floor (dashed, same colour)" if kind == "lines" else
                      "floor of each bar (dashed)")
    ax.legend(handles, labels, fontsize=7, ncol=2 if len(labels) > 8 else 1)


def _capped_dpi(fig, dpi: int) -> float:
    """``dpi``, lowered so that the figure's larger side is at most MAX_PIXELS."""
    fig.canvas.draw()
    bbox = fig.get_tightbbox(fig.canvas.get_renderer())
    side = max(bbox.width, bbox.height) + 0.2  # inches, with the saved padding
    return min(dpi, MAX_PIXELS / side)


def save_png(fig, path: Path, dpi: int = 110) -> None:
    """Write ``fig`` to ``path`` as PNG, atomically, at most MAX_PIXELS on a side."""
    for hook in FIGURE_HOOKS:
        hook(fig, Path(path))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_capped_dpi(fig, dpi), bbox_inches="tight",
                pad_inches=0.1)
    atomic_write_bytes(path, buf.getvalue())
