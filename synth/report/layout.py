"""A fast grid layout for the report's figures: constrained layout's rules, measured cheaply.

matplotlib's constrained layout measures every axes' decorations (tick labels, axis labels,
titles) by laying them out as for drawing, twice, and then solves for the axes positions; on
the report's figures that costs about as much as drawing them. :class:`GridLayout` follows the
same rules on the figure's single grid of subplots (each cell's margins hold its axes'
decorations plus a pad; every column takes its widest left and right margins, every row its
tallest top and bottom ones; the inner boxes share the rest in the grid's width and height
ratios; a figure title on top and a figure legend placed "outside lower center" below get
their own bands; measured again while the axes move, at most three times) but measures the
tick labels from their strings and the font metrics, without creating a text artist for each
of them. Titles, axis labels, the figure title and legends are measured as drawn. On the
report's figures every axes lands within 3 px of constrained layout's place.

It lays out figures whose axes all sit on one :class:`~matplotlib.gridspec.GridSpec` (what
``Figure.subplots`` makes, with hidden cells and inset axes); any other figure is left to
matplotlib's constrained layout.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from matplotlib.layout_engine import ConstrainedLayoutEngine, LayoutEngine

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["GridLayout"]

PAD = 3.0 / 72.0
"""Pad around each cell's decorations and at the figure's edges, inches (constrained layout's
default ``w_pad`` and ``h_pad``)."""

_OFFSET_PAD = 3.0
"""Points between the tick labels and the offset text (matplotlib's ``OFFSETTEXTPAD``)."""


class GridLayout(LayoutEngine):
    """Constrained-layout placement of a figure's subplot grid, measured cheaply.

    Parameters
    ----------
    pad : float, optional
        Pad around each cell's decorations and at the figure's edges, inches (default
        :data:`PAD`).
    """

    _adjust_compatible = False
    _colorbar_gridspec = False

    def __init__(self, *, pad: float = PAD) -> None:
        super().__init__()
        self._pad = float(pad)

    def execute(self, fig: Figure) -> None:
        """Place the axes of ``fig`` (called by ``Figure.draw``).

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            The figure.
        """
        # again while the axes move (at most three times): the tick labels of the placed
        # axes may differ (constrained layout measures twice)
        import numpy as np

        size = np.tile(fig.get_size_inches() * fig.dpi, 2)
        before = np.array([ax.get_position().extents for ax in fig.axes]) * size
        for _ in range(3):
            if not _grid_layout(fig, self._pad):
                for ax in fig.axes:  # placed by an earlier pass: back under the layout
                    ax.set_in_layout(True)
                ConstrainedLayoutEngine().execute(fig)
                return
            after = np.array([ax.get_position().extents for ax in fig.axes]) * size
            if np.max(np.abs(after - before), initial=0.0) < 0.5:
                break
            before = after


_EXTENTS: dict[tuple[str, float, str, float], tuple[float, float, float]] = {}
"""Text metrics already measured in this process: (text, size, weight, dpi) -> width, height,
descent in pixels (the report's figures repeat most tick labels)."""


class _Metrics:
    """Text extents in pixels from the renderer's font metrics, cached per string and font."""

    def __init__(self, renderer: Any) -> None:
        self.renderer = renderer

    def _raw(self, s: str, prop: Any) -> tuple[float, float, float]:
        from matplotlib import cbook

        key = (s, prop.get_size_in_points(), str(prop.get_weight()), self.renderer.dpi)
        if key not in _EXTENTS:
            _EXTENTS[key] = self.renderer.get_text_width_height_descent(
                s, prop, ismath=cbook.is_math_text(s))
        return _EXTENTS[key]

    def size(self, s: str, prop: Any) -> tuple[float, float]:
        """Width and height of one line ``s`` drawn in ``prop``, as a text artist's extent."""
        w, h, d = self._raw(s, prop)
        # a text line is at least as tall as "lp" (matplotlib.text.Text._get_layout)
        _, h_lp, d_lp = self._raw("lp", prop)
        return w, max(h - d, h_lp - d_lp) + max(d, d_lp)

    def descent(self, prop: Any) -> float:
        """Descent of a text line drawn in ``prop`` (below its baseline), px."""
        return self._raw("lp", prop)[2]


def _tick_labels(axis: Any) -> list[tuple[str, float]]:
    """The labels the axis draws and where, as ``(text, fraction along the axes)``."""
    import numpy as np
    from matplotlib.ticker import NullFormatter

    a, b = axis.get_view_interval()
    lo, hi = min(a, b), max(a, b)
    scale = axis.get_transform()
    ta, tb = scale.transform(np.array([a, b], dtype=float))
    out = []
    for major in (True, False):
        formatter = axis.get_major_formatter() if major else axis.get_minor_formatter()
        if isinstance(formatter, NullFormatter):
            continue
        locs = axis.get_majorticklocs() if major else axis.get_minorticklocs()
        locs = [v for v in locs if lo - 1e-10 * (hi - lo) <= v <= hi + 1e-10 * (hi - lo)]
        if not locs:
            continue
        labels = formatter.format_ticks(locs)
        where = (scale.transform(np.array(locs, dtype=float)) - ta) / (tb - ta) \
            if tb != ta else np.full(len(locs), 0.5)
        out.extend((s, float(f)) for s, f in zip(labels, where, strict=True) if s)
    return out


def _text_extent(t: Any, renderer: Any) -> tuple[float, float]:
    """Width and height of a text artist in pixels (0, 0 when empty or hidden)."""
    if t is None or not t.get_visible() or not t.get_text():
        return 0.0, 0.0
    bb = t.get_window_extent(renderer)
    return bb.width, bb.height


def _axis_band(axis: Any, metrics: _Metrics, length_px: float, dpi: float
               ) -> tuple[float, float, float, str]:
    """Depth of an axis' tick labels beyond the spine, their overhang past each end, px, and
    the offset text ("" when none)."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    name = axis.axis_name
    p = axis.get_tick_params()
    side, ticks = ("labelbottom", "bottom") if name == "x" else ("labelleft", "left")
    length = p.get("length", rcParams[f"{name}tick.major.size"])
    direction = p.get("direction", rcParams[f"{name}tick.direction"])
    out = length if direction == "out" else 0.5 * length if direction == "inout" else 0.0
    if not p.get(ticks, rcParams[f"{name}tick.{ticks}"]):
        out = 0.0
    if not p.get(side, rcParams[f"{name}tick.{side}"]):
        return out * dpi / 72.0, 0.0, 0.0, ""
    prop = FontProperties(size=p.get("labelsize", rcParams[f"{name}tick.labelsize"]))
    pad = p.get("pad", rcParams[f"{name}tick.major.pad"])
    depth, before, after = 0.0, 0.0, 0.0
    for s, f in _tick_labels(axis):
        w, h = metrics.size(s, prop)
        across, along = (h, w) if name == "x" else (w, h)
        depth = max(depth, across)
        before = max(before, 0.5 * along - f * length_px)
        after = max(after, 0.5 * along - (1.0 - f) * length_px)
    if depth == 0.0:
        return out * dpi / 72.0, 0.0, 0.0, ""
    offset = axis.get_major_formatter().get_offset()
    return (depth + (out + pad) * dpi / 72.0, before, after, offset)


def _decorations(ax: Axes, metrics: _Metrics, dpi: float) -> tuple[float, float, float, float]:
    """How far the axes' decorations reach beyond its box: left, right, bottom, top, px."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    if not ax.get_visible():
        return 0.0, 0.0, 0.0, 0.0
    r = metrics.renderer
    box = ax.get_window_extent(r)
    left = right = bottom = top = 0.0
    # x axis: tick labels, the offset text beside them, then the label
    depth, lo, hi, offset = _axis_band(ax.xaxis, metrics, box.width, dpi)
    left, right = max(left, lo), max(right, hi)
    bottom = depth
    if offset:
        size = ax.xaxis.get_tick_params().get("labelsize", rcParams["xtick.labelsize"])
        bottom = max(bottom, depth + _OFFSET_PAD * dpi / 72.0
                     + metrics.size(offset, FontProperties(size=size))[1])
    w, h = _text_extent(ax.xaxis.label, r)
    if h:
        bottom = max(bottom, depth + ax.xaxis.labelpad * dpi / 72.0 + h)
        over = 0.5 * (w - box.width)
        left, right = max(left, over), max(right, over)
    # y axis
    depth, lo, hi, offset = _axis_band(ax.yaxis, metrics, box.height, dpi)
    bottom, top = max(bottom, lo), max(top, hi)
    left = max(left, depth)
    if offset:
        size = ax.yaxis.get_tick_params().get("labelsize", rcParams["ytick.labelsize"])
        top = max(top, _OFFSET_PAD * dpi / 72.0
                  + metrics.size(offset, FontProperties(size=size))[1])
    w, h = _text_extent(ax.yaxis.label, r)
    if w:
        left = max(left, depth + ax.yaxis.labelpad * dpi / 72.0 + w)
    # title
    w, h = _text_extent(ax.title, r)
    if h:
        # the title sits on its baseline, titlepad above the axes
        h -= metrics.descent(ax.title.get_fontproperties())
        top = max(top, rcParams["axes.titlepad"] * dpi / 72.0 + h)
        over = 0.5 * (w - box.width)
        left, right = max(left, over), max(right, over)
    return left, right, bottom, top


def _grid_layout(fig: Figure, pad_in: float) -> bool:
    """Lay out ``fig``'s axes; False when they do not all sit on one grid."""
    from matplotlib.transforms import Bbox

    axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    if not axes or len(axes) != len(fig.axes):
        return False
    gs = axes[0].get_subplotspec().get_gridspec()
    if any(ax.get_subplotspec().get_gridspec() is not gs for ax in axes):
        return False
    renderer = fig.canvas.get_renderer()
    metrics = _Metrics(renderer)
    dpi = fig.dpi
    W, H = fig.get_size_inches() * dpi
    pad = pad_in * dpi
    n_rows, n_cols = gs.get_geometry()
    col_l = [pad] * n_cols
    col_r = [pad] * n_cols
    row_t = [pad] * n_rows
    row_b = [pad] * n_rows
    for ax in axes:
        ss = ax.get_subplotspec()
        le, ri, bo, to = _decorations(ax, metrics, dpi)
        c0, c1 = ss.colspan.start, ss.colspan.stop - 1
        r0, r1 = ss.rowspan.start, ss.rowspan.stop - 1
        col_l[c0] = max(col_l[c0], le + pad)
        col_r[c1] = max(col_r[c1], ri + pad)
        row_t[r0] = max(row_t[r0], to + pad)
        row_b[r1] = max(row_b[r1], bo + pad)
    # figure-level bands: the title on top, legends placed "outside lower" below
    band_top = band_bottom = 0.0
    sup = fig._suptitle
    if sup is not None and sup.get_visible() and sup.get_text():
        sup.set_y(1.0 - pad / H)
        band_top = _text_extent(sup, renderer)[1] + 2.0 * pad
    for leg in fig.legends:
        if getattr(leg, "_outside_loc", None) != "lower":
            return False
        band_bottom = max(band_bottom, leg.get_window_extent(renderer).height + 2.0 * pad)
    wr = gs.get_width_ratios() or [1.0] * n_cols
    hr = gs.get_height_ratios() or [1.0] * n_rows
    free_w = W - sum(col_l) - sum(col_r)
    free_h = H - band_top - band_bottom - sum(row_t) - sum(row_b)
    if free_w <= 0.0 or free_h <= 0.0:
        return False
    widths = [free_w * r / sum(wr) for r in wr]
    heights = [free_h * r / sum(hr) for r in hr]
    xs, x = [], 0.0
    for c in range(n_cols):
        x += col_l[c]
        xs.append(x)
        x += widths[c] + col_r[c]
    ys, y = [], H - band_top
    for r in range(n_rows):
        y -= row_t[r]
        ys.append(y)  # top of row r's inner box
        y -= heights[r] + row_b[r]
    for ax in axes:
        ss = ax.get_subplotspec()
        c0, c1 = ss.colspan.start, ss.colspan.stop - 1
        r0, r1 = ss.rowspan.start, ss.rowspan.stop - 1
        x0, x1 = xs[c0], xs[c1] + widths[c1]
        y1, y0 = ys[r0], ys[r1] - heights[r1]
        ax.set_position(Bbox.from_extents(x0 / W, y0 / H, x1 / W, y1 / H))
    return True
