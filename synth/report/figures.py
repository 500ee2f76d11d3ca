"""Figures of the paper's analysis for one problem: the area map (Fig. 6), zero-dynamics loci
(Fig. 5), closed-loop loci (Fig. 7) and decay-rate curves.

Each figure has a ``*_data`` function (numbers only) and a ``plot_*`` function that draws those
numbers on a new :class:`matplotlib.figure.Figure` with the Agg canvas. No figure is registered
with ``pyplot``; :func:`save_figure` writes a figure and clears it, so nothing stays open.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from synth.analysis.areas import (
    AREAS,
    RECOMMENDED,
    AreaMap,
    AreaPoint,
    BoundaryCurve,
    angle_boundaries,
    area_map,
    line_boundaries,
    meeting_point,
)
from synth.analysis.root_locus import RootLocus, closed_loop_locus, zero_dynamics_locus
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "AreaMapData",
    "LociRow",
    "MapMark",
    "area_map_data",
    "closed_loop_loci_data",
    "figure_texts",
    "gain_colours",
    "plot_area_map",
    "plot_closed_loop_loci",
    "plot_decay_vs_K",
    "plot_decay_vs_k",
    "plot_margins",
    "plot_period",
    "plot_push_responses",
    "plot_zero_dynamics_loci",
    "save_figure",
    "zero_dynamics_loci_data",
]

_NAMES = (*AREAS, "H")
_COLOURS = ("#cfe2f3", "#d9c7e8", "#ccebc5", "#8dd3c7", "#fdcdac", "#f4a6c6", "#fff2ae",
            "#9fb8d8", "#fdb462", "#e0e0e0", "#f0f0f0")
_OUTSIDE = "#ffffff"
_LINE_STYLE = {"a": ("black", "-"), "b": ("#08519c", "-"), "c": ("#a50f15", "--"),
               "d": ("#54278f", "-."), "e": ("#006d2c", ":")}
_ANGLE_COLOUR = "#525252"
_GAIN_PALETTE = {"synthesized": "#000000", "guideline A4": "#009E73", "guideline B": "#E69F00",
                 "guideline D": "#0072B2", "guideline F": "#CC79A7"}
_EXTRA_PALETTE = ("#56B4E9", "#D55E00", "#F0E442", "#999999")
_STAR = "#FFD700"
_TITLE = {"y": 1.0}
"""Axes titles at a fixed height (``set_title(..., **_TITLE)``): left to itself, matplotlib
lays out each titled axes' y axis a second time at every draw, to lift the title over top tick
labels or an offset text; these figures have neither. Not for an axes with an inset (see
plot_area_map)."""


def gain_colours(labels: Sequence[str]) -> dict[str, str]:
    """One colour per set of gains, the same in every figure (Okabe-Ito, colour-blind safe).

    Parameters
    ----------
    labels : sequence of str
        ``"synthesized"``, ``"guideline A4"``, ...

    Returns
    -------
    dict
        Label -> matplotlib colour.
    """
    out, extra = {}, iter(_EXTRA_PALETTE * (1 + len(labels)))
    for label in labels:
        out[label] = _GAIN_PALETTE.get(label) or next(extra)
    return out


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from synth.report.layout import GridLayout

    fig = Figure(figsize=(width, height), dpi=110, layout=GridLayout())
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write a figure (format from the suffix, e.g. ``.png``) and clear it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; it is cleared afterwards, even if writing fails.
    path : str or pathlib.Path
        Output file; its folder must exist.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    p = Path(path)
    try:
        if p.suffix == ".png" and isinstance(fig.canvas, FigureCanvasAgg):
            # One draw (the layout engine runs inside it) and the Agg buffer written as it is:
            # the same pixels as ``savefig``, which draws the figure twice when a layout
            # engine is set (a first draw to lay it out, then the real one).
            from matplotlib.image import imsave

            fig.canvas.draw()
            imsave(p, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=fig.dpi,
                   metadata={"Software": None})
        else:
            fig.savefig(p, metadata={"Software": None} if p.suffix == ".png" else None)
    finally:
        # the axes removed first: Figure.clear clears each axes before removing it, which
        # rebuilds its ticks and spines (a second or so for the larger figures)
        for ax in list(fig.axes):
            fig.delaxes(ax)
        fig.clear()
    return p


@dataclass(frozen=True, slots=True)
class MapMark:
    """A gain point to mark on the area map.

    Parameters
    ----------
    label : str
        Legend text.
    f1 : float
        Angle gain, N m/rad.
    f2 : float
        Rate gain, N m s/rad.
    marker : str
        Matplotlib marker.
    colour : str
        Matplotlib colour.
    """

    label: str
    f1: float
    f2: float
    marker: str = "*"
    colour: str = "black"


@dataclass(frozen=True, slots=True)
class AreaMapData:
    """Everything the Fig. 6 map draws.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    full : AreaMap
        Log grid of the whole map.
    zoom : AreaMap
        Sheared grid around the meeting point of lines b, c, d and e.
    inset : AreaMap
        Finer sheared grid right at the meeting point (the inset of the zoom panel).
    lines : tuple of BoundaryCurve
        Boundaries a-e on a fine f2 grid.
    angles : tuple of BoundaryCurve
        Boundaries between A1-A4 on the same grid.
    representatives : dict
        Area name -> :class:`AreaPoint` used for the labels.
    marks : tuple of MapMark
        Gain points to mark.
    title : str, optional
        The figure's title (its conclusion).
    """

    robot: Robot
    full: AreaMap
    zoom: AreaMap
    inset: AreaMap
    lines: tuple[BoundaryCurve, ...]
    angles: tuple[BoundaryCurve, ...]
    representatives: dict[str, AreaPoint]
    marks: tuple[MapMark, ...]
    title: str = ""


def area_map_data(
    robot: Robot,
    representatives: dict[str, AreaPoint],
    *,
    K: Sequence[float] = (math.inf,),
    marks: Sequence[MapMark] = (),
    n: int = 400,
    title: str = "",
) -> AreaMapData:
    """Compute the grids and curves of the area map.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    representatives : dict
        Area name -> :class:`AreaPoint` (see :func:`synth.analysis.areas.representative_points`).
    K : sequence of float, optional
        Stiffness values for boundary a, N m/rad (default only K -> infinity).
    marks : sequence of MapMark, optional
        Gain points to mark.
    n : int, optional
        Grid size per axis (default 400).
    title : str, optional
        The figure's title (its conclusion).

    Returns
    -------
    AreaMapData
        The numbers to plot.
    """
    full = area_map(robot, n=n)
    zoom = area_map(robot, kind="sheared", n=n)
    f2_star, _ = meeting_point(robot)
    h_e = robot.Mgl * robot.J2 / robot.J
    inset = area_map(robot, kind="sheared", f2=f2_star * np.linspace(0.96, 1.02, n),
                     y=np.linspace(0.75 * h_e, 1.2 * h_e, n))
    f2 = np.unique(np.concatenate([np.geomspace(full.f2[0], full.f2[-1], 1500),
                                   np.linspace(zoom.f2[0], zoom.f2[-1], 1500),
                                   np.linspace(inset.f2[0], inset.f2[-1], 600)]))
    return AreaMapData(robot, full, zoom, inset, line_boundaries(robot, f2, K=K),
                       angle_boundaries(robot, f2), dict(representatives), tuple(marks), title)


def _fill(ax: Axes, grid: AreaMap) -> None:
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap([_OUTSIDE, _OUTSIDE, *_COLOURS])
    ax.pcolormesh(grid.f2, grid.y, grid.codes + 2, cmap=cmap, vmin=-0.5, vmax=len(_COLOURS) + 1.5,
                  shading="nearest", rasterized=True)


def _curve_y(curve: BoundaryCurve, data: AreaMapData, sheared: bool) -> np.ndarray:
    if not sheared:
        return curve.f1
    return curve.f1 - math.sqrt(data.robot.Mgl / data.robot.J) * curve.f2


def _draw_curves(ax: Axes, data: AreaMapData, *, sheared: bool, legend: bool) -> None:
    for c in data.lines:
        colour, style = _LINE_STYLE[c.name[0]]
        if c.name.startswith("a("):
            colour, style = "#e6550d", (0, (6, 2, 1, 2))
        lw = 1.2 if c.name.startswith("a") else 1.4
        ax.plot(c.f2, _curve_y(c, data, sheared), color=colour, ls=style, lw=lw,
                label=c.label if legend else None, gid=f"boundary:{c.name}")
    for i, c in enumerate(data.angles):
        ax.plot(c.f2, _curve_y(c, data, sheared), color=_ANGLE_COLOUR, lw=0.9, ls=(0, (4, 2)),
                label=("A1-A4 boundaries (Eq. 29 angle 0/90/180 deg)" if legend and i == 0
                       else None), gid=f"boundary:{c.name}")


def _label(ax: Axes, name: str, x: float, y: float) -> None:
    """Area label at (x, y); one too close to an edge is moved inside, with an arrow."""
    text = f"{name}*" if name in RECOMMENDED else name
    box = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8}
    u, v = ax.transAxes.inverted().transform(ax.transData.transform((x, y)))
    uu, vv = min(max(u, 0.05), 0.95), min(max(v, 0.06), 0.94)
    if (uu, vv) == (u, v):
        ax.text(x, y, text, ha="center", va="center", fontsize=9, weight="bold", bbox=box,
                gid=f"area:{name}")
        return
    ax.annotate(text, (x, y), xytext=(uu, vv + (0.04 if v < 0.5 else -0.04)),
                textcoords="axes fraction", ha="center", va="center", fontsize=9,
                weight="bold", bbox=box, gid=f"area:{name}",
                arrowprops={"arrowstyle": "-", "color": "#333333", "lw": 0.8})


def _inside(grid: AreaMap, x: float, y: float) -> bool:
    return (min(grid.f2[0], grid.f2[-1]) <= x <= max(grid.f2[0], grid.f2[-1])
            and min(grid.y[0], grid.y[-1]) <= y <= max(grid.y[0], grid.y[-1]))


def _shade_unstable(ax: Axes, data: AreaMapData, *, sheared: bool) -> None:
    """Hatch the side of the finite-K line a where the zero dynamics are unstable (Eq. 24)."""
    for c in data.lines:
        if not c.name.startswith("a("):
            continue
        y = _curve_y(c, data, sheared)
        bottom = np.full(y.shape, ax.get_ylim()[0])
        ax.fill_between(c.f2, bottom, y, facecolor="none", edgecolor="#8c8c8c", hatch="//",
                        lw=0.0, zorder=1.5, alpha=0.7, gid=f"unstable:{c.name}",
                        label=(f"unstable zero dynamics at K = {float(c.name[4:-1]):g} "
                               "(below line a, Eq. 24)") if not sheared else None)
        break


def _label_lines(ax: Axes, data: AreaMapData, *, sheared: bool) -> None:
    """Write each boundary's letter on the plot, at a visible point of the curve."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    logx = ax.get_xscale() == "log"
    spots = {"a": 0.93, "b": 0.62, "c": 0.12 if sheared else 0.9, "d": 0.8, "e": 0.97}
    for c in data.lines:
        letter = c.name[0]
        y = _curve_y(c, data, sheared)
        ok = np.isfinite(y) & (c.f2 > x0) & (c.f2 < x1) & (y > y0) & (y < y1)
        if not ok.any():
            continue
        xs, ys = c.f2[ok], y[ok]
        target = spots.get(letter, 0.8)
        if c.name.startswith("a("):
            target = 0.08
        xt = (x0 * (x1 / x0) ** target) if logx else x0 + target * (x1 - x0)
        i = int(np.argmin(np.abs((np.log(xs) if logx else xs) - (np.log(xt) if logx else xt))))
        lo, hi = int(0.1 * (xs.size - 1)), int(0.9 * (xs.size - 1))
        i = min(max(i, lo), hi)
        if c.name.startswith("a(") and sheared:
            i = int(np.argmin(np.abs(ys - (y0 + 0.62 * (y1 - y0)))))
        colour, _ = _LINE_STYLE[letter]
        text = letter
        if c.name.startswith("a("):
            colour, text = "#e6550d", f"a (K = {c.name[4:-1]})"
        v = ax.transAxes.inverted().transform(ax.transData.transform((xs[i], ys[i])))[1]
        ax.annotate(text, (xs[i], ys[i]), xytext=(3, 3 if v < 0.9 else -14),
                    textcoords="offset points",
                    fontsize=10, weight="bold", color=colour, gid=f"line:{c.name}",
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": colour,
                          "lw": 0.6, "alpha": 0.85})


def _draw_marks(ax: Axes, data: AreaMapData, *, sheared: bool, scale: float = 1.0,
                legend: bool = False) -> None:
    """Gain marks; the synthesized star last and on top, so that no marker hides it."""
    r = math.sqrt(data.robot.Mgl / data.robot.J)
    marks = sorted(data.marks, key=lambda m: m.marker == "*")
    for m in marks:
        star = m.marker == "*"
        y = m.f1 - r * m.f2 if sheared else m.f1
        ax.plot([m.f2], [y], marker=m.marker, color=_STAR if star else m.colour,
                ms=(17 if star else 10) * scale, ls="none", mec="black",
                mew=(1.2 if star else 0.9) * scale, label=m.label if legend else None,
                gid=f"mark:{m.label}", zorder=7 if star else 6, alpha=1.0 if star else 0.9)


def plot_area_map(data: AreaMapData) -> Figure:
    """Draw the Fig. 6 map: areas filled and labelled, boundaries a-e and the A1-A4 curves.

    The left panel is the whole map on log axes. The right panel zooms on the meeting point of
    b, c, d and e in sheared coordinates (height ``f1 - sqrt(Mgl/J) f2`` above line c), where
    the thin areas C, E and F become readable. Recommended areas carry a star; the side of
    line a at a finite K where the zero dynamics are unstable is hatched; each line carries its
    letter. One legend below both panels serves both.

    Parameters
    ----------
    data : AreaMapData
        From :func:`area_map_data`.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes; each boundary line has ``gid`` ``"boundary:<name>"``, each area label
        ``gid`` ``"area:<name>"`` and each line letter ``gid`` ``"line:<name>"``.
    """
    fig = _new_figure(13.0, 6.8)
    ax_full, ax_zoom = fig.subplots(1, 2, width_ratios=(1.15, 1.0))
    _fill(ax_full, data.full)
    _draw_curves(ax_full, data, sheared=False, legend=True)
    ax_full.set_xscale("log")
    ax_full.set_yscale("log")
    ax_full.set_xlim(data.full.f2[0], data.full.f2[-1])
    ax_full.set_ylim(data.full.y[0], data.full.y[-1])
    ax_full.set_xlabel("f2  [N m s/rad]")
    ax_full.set_ylabel("f1  [N m/rad]")
    ax_full.set_title("Root-locus areas of the zero dynamics (Fig. 6)", **_TITLE)
    _fill(ax_zoom, data.zoom)
    _draw_curves(ax_zoom, data, sheared=True, legend=False)
    ax_zoom.set_xlim(data.zoom.f2[0], data.zoom.f2[-1])
    ax_zoom.set_ylim(data.zoom.y[0], data.zoom.y[-1])
    ax_zoom.set_xlabel("f2  [N m s/rad]")
    ax_zoom.set_ylabel("f1 - sqrt(Mgl/J) f2  [N m/rad]  (height above line c)")
    # (automatic title height here: placing it first places the inset, whose zoom connectors
    # are drawn before the inset itself)
    ax_zoom.set_title("Zoom where b, c, d and e meet (sheared axes)")
    for ax, sheared in ((ax_full, False), (ax_zoom, True)):
        _shade_unstable(ax, data, sheared=sheared)
    r = math.sqrt(data.robot.Mgl / data.robot.J)
    # Rectangle of the zoom window on the full map (its f1 extent).
    x0, x1 = data.zoom.f2[0], data.zoom.f2[-1]
    y0 = data.zoom.y[0] + r * x0
    y1 = data.zoom.y[-1] + r * x1
    ax_full.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="#444444", lw=0.8,
                 gid="zoom-window")
    ax_full.annotate("zoom (right)", (x0, y1), xytext=(0, 4), textcoords="offset points",
                     fontsize=8, ha="right")
    big = ("A1", "A2", "A3", "A4", "B", "D", "G", "H")
    for name, p in data.representatives.items():
        h = p.f1 - r * p.f2
        if name in big and _inside(data.full, p.f2, p.f1) and not _inside(data.zoom, p.f2, h):
            _label(ax_full, name, p.f2, p.f1)
        if _inside(data.zoom, p.f2, h):
            _label(ax_zoom, name, p.f2, h)
    # Large areas also get a label on the full map far from the crowded corner.
    for name, (fx, fy) in _far_label_spots(data).items():
        _label(ax_full, name, fx, fy)
    _label_lines(ax_full, data, sheared=False)
    _label_lines(ax_zoom, data, sheared=True)
    _draw_marks(ax_full, data, sheared=False, legend=True)
    _draw_marks(ax_zoom, data, sheared=True)
    _point_off_panel(ax_zoom, data)
    _draw_inset(ax_zoom, data)
    if data.title:
        fig.suptitle(data.title, fontsize=11.5)
    handles, labels = ax_full.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8,
               framealpha=0.95)
    return fig


def _point_off_panel(ax: Axes, data: AreaMapData) -> None:
    """An arrow at the edge of the zoom panel towards each mark that lies outside it."""
    r = math.sqrt(data.robot.Mgl / data.robot.J)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for m in data.marks:
        if m.marker != "*":
            continue
        x, y = m.f2, m.f1 - r * m.f2
        if x0 <= x <= x1 and y0 <= y <= y1:
            continue
        u = min(max((x - x0) / (x1 - x0), 0.04), 0.96)
        v = min(max((y - y0) / (y1 - y0), 0.04), 0.96)
        below = "below" if y < y0 else "above" if y > y1 else "beside"
        ax.annotate(f"{m.label}: f2 = {m.f2:.4g}, {abs(y):.4g} N m/rad {below} line c",
                    (u, v), xytext=(0.5 if below != "beside" else u, 0.16 if y < y0 else 0.84),
                    xycoords="axes fraction", textcoords="axes fraction", ha="center",
                    fontsize=8.5, gid=f"offpanel:{m.label}",
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "#333333"},
                    arrowprops={"arrowstyle": "->", "color": "#333333", "lw": 1.0})


def _draw_inset(ax_zoom: Axes, data: AreaMapData) -> None:
    """Inset of the zoom panel: the meeting point itself, every area in it labelled."""
    from scipy.ndimage import distance_transform_edt

    grid = data.inset
    ax = ax_zoom.inset_axes((0.50, 0.035, 0.48, 0.42))
    _fill(ax, grid)
    _draw_curves(ax, data, sheared=True, legend=False)
    _draw_marks(ax, data, sheared=True, scale=0.75)
    for code in np.unique(grid.codes):
        if code < 0:
            continue
        mask = np.pad(grid.codes == code, 1, constant_values=False)
        depth = distance_transform_edt(mask)[1:-1, 1:-1]
        i, j = np.unravel_index(int(np.argmax(depth)), depth.shape)
        if depth[i, j] >= 3:
            name = _NAMES[code]
            ax.text(grid.f2[j], grid.y[i], f"{name}*" if name in RECOMMENDED else name,
                    ha="center", va="center", fontsize=7.5, weight="bold", gid=f"inset:{name}")
    ax.set_xlim(grid.f2[0], grid.f2[-1])
    ax.set_ylim(grid.y[0], grid.y[-1])
    ax.tick_params(labelsize=7)
    ax_zoom.indicate_inset_zoom(ax, edgecolor="#333333")


def _far_label_spots(data: AreaMapData) -> dict[str, tuple[float, float]]:
    """A label position for each big area whose representative sits in the zoom window."""
    from scipy.ndimage import distance_transform_edt

    out = {}
    r = math.sqrt(data.robot.Mgl / data.robot.J)
    grid = data.full
    for name in ("B", "D", "G", "A2", "A3", "A4"):
        p = data.representatives.get(name)
        if p is None or not _inside(data.zoom, p.f2, p.f1 - r * p.f2):
            continue
        code = _NAMES.index(name)
        mask = np.pad(grid.codes == code, 1, constant_values=False)
        if not mask.any():
            continue
        depth = distance_transform_edt(mask)[1:-1, 1:-1]
        if depth.max() < 4:
            continue
        i, j = np.unravel_index(int(np.argmax(depth)), depth.shape)
        out[name] = (float(grid.f2[j]), float(grid.y[i]))
    return out


def zero_dynamics_loci_data(
    robot: Robot, representatives: dict[str, AreaPoint]
) -> dict[str, RootLocus]:
    """Zero-dynamics loci (Eq. 21) at one representative point of each area.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    representatives : dict
        Area name -> :class:`AreaPoint`.

    Returns
    -------
    dict
        Area name -> :class:`RootLocus`, same order.
    """
    return {name: zero_dynamics_locus(robot, p.f1, p.f2) for name, p in representatives.items()}


def _view(ends: np.ndarray, loci: np.ndarray, extra: np.ndarray
          ) -> tuple[tuple[float, float], tuple[float, float], np.ndarray]:
    """Axis limits that show every finite end point and the locus branches between them.

    A branch that leaves to infinity is shown only near the end points. An end point much
    farther out than the rest (more than six times the second farthest, and than the median's
    own size, from the median end) is left off scale and returned, to be annotated.
    """
    ends = np.asarray(ends, complex)
    c = complex(float(np.median(ends.real)), 0.0)
    d = np.abs(ends - c)
    second = float(np.sort(d)[-2]) if d.size > 1 else 0.0
    limit = 6.0 * max(second, 0.5 * abs(c), 1e-9)
    core, off = ends[d <= limit], ends[d > limit]
    extra = np.asarray(extra, complex)
    core = np.concatenate([core, extra[np.abs(extra - c) <= limit]])
    bx0, bx1 = float(core.real.min()), float(core.real.max())
    by = float(np.abs(core.imag).max())
    grow = 0.25 * max(bx1 - bx0, 2.0 * by, 1e-3)
    pts = [core]
    far = 20.0 * max(float(np.abs(core).max()), 1e-3)
    for j in range(loci.shape[1]):
        z = loci[:, j]
        if abs(z[-1]) > far:  # the asymptote branch
            z = z[(z.real >= bx0 - grow) & (z.real <= bx1 + grow)
                  & (np.abs(z.imag) <= by + grow)]
        pts.append(z)
    pts = np.concatenate(pts)
    x0, x1 = float(pts.real.min()), float(pts.real.max())
    y_half = float(np.abs(pts.imag).max())
    span = max(x1 - x0, 1e-3)
    y_half = max(y_half, 0.2 * span, 1e-3)
    if x1 - x0 < 0.5 * y_half:
        mid = 0.5 * (x0 + x1)
        x0, x1 = mid - 0.25 * y_half, mid + 0.25 * y_half
    pad = 0.08 * (x1 - x0)
    return (x0 - pad, x1 + pad), (-1.12 * y_half, 1.12 * y_half), off


def _arrows(ax: Axes, z: np.ndarray, colour: str, box: tuple[float, float, float, float],
            *, at: Sequence[float] = (0.3, 0.7)) -> None:
    """Arrowheads along one branch, pointing towards increasing gain."""
    x0, x1, y0, y1 = box
    inside = (z.real > x0) & (z.real < x1) & (z.imag > y0) & (z.imag < y1)
    idx = np.nonzero(inside)[0]
    if idx.size < 3:
        return
    seg = z[idx]
    step = np.abs(np.diff(seg))
    arc = np.concatenate([[0.0], np.cumsum(step)])
    scale = max(x1 - x0, y1 - y0)
    if arc[-1] < 0.03 * scale:
        return
    for f in at:
        i = int(np.searchsorted(arc, f * arc[-1]))
        j = int(np.searchsorted(arc, arc[i] + 0.02 * scale))
        if j >= seg.size or i >= seg.size - 1:
            continue
        ax.annotate("", xy=(seg[j].real, seg[j].imag), xytext=(seg[i].real, seg[i].imag),
                    arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.3,
                                "mutation_scale": 13, "shrinkA": 0, "shrinkB": 0},
                    gid="arrow")


_BRANCH_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")


_DESIGN = {"marker": "D", "mfc": "white", "mec": "black", "mew": 1.1, "ms": 7}
"""The roots at the gain used: white diamonds edged in black, visible on every branch."""


def _draw_locus(ax: Axes, locus: RootLocus, *, label_size: float = 9.0) -> tuple[float, ...]:
    """One locus on ``ax``: branches with arrows, end points, marks; returns the view box."""
    ends = np.concatenate([locus.poles, locus.zeros])
    marked = np.concatenate([np.empty(0, complex), *(m.roots for m in locus.marks)])
    (x0, x1), (y0, y1), off = _view(ends, locus.loci, marked)
    for j in range(locus.n_branches):
        colour = _BRANCH_COLOURS[j % len(_BRANCH_COLOURS)]
        ax.plot(locus.loci[:, j].real, locus.loci[:, j].imag, lw=1.4, color=colour,
                gid=f"branch:{j}")
        _arrows(ax, locus.loci[:, j], colour, (x0, x1, y0, y1))
    ax.plot(locus.poles.real, locus.poles.imag, "x", color="black", ms=8, mew=1.6, gid="poles")
    ax.plot(locus.zeros.real, locus.zeros.imag, "o", mfc="none", color="black", ms=8, mew=1.4,
            gid="zeros")
    for m in locus.marks:
        if m.name == "eq30":
            ax.plot(m.roots.real, m.roots.imag, "^", color="#d62728", ms=6, ls="none",
                    mec="black", mew=0.5, gid=f"mark:{m.name}", zorder=5)
        else:
            ax.plot(m.roots.real, m.roots.imag, ls="none", gid=f"mark:{m.name}", zorder=6,
                    **_DESIGN)
    ax.axvline(0.0, color="#999999", lw=0.6)
    ax.axhline(0.0, color="#999999", lw=0.6)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    for z in off:
        left = z.real < x0
        ax.annotate(f"{'<- ' if left else ''}off scale: {_short(z)}{'' if left else ' ->'}",
                    (0.02 if left else 0.98, 0.5 + 0.45 * z.imag / (y1 - y0)),
                    xycoords="axes fraction", ha="left" if left else "right", va="bottom",
                    fontsize=label_size - 1, color="#333333", gid="offscale")
    ax.set_xlabel("Re s  [1/s]", fontsize=label_size)
    ax.set_ylabel("Im s  [1/s]", fontsize=label_size)
    ax.tick_params(labelsize=label_size - 1)
    return (x0, x1, y0, y1)


def _short(z: complex) -> str:
    if abs(z.imag) < 1e-12 * max(1.0, abs(z.real)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4g}i"


def _cluster(points: np.ndarray, span: float, *, near: float = 0.025
             ) -> tuple[float, float, float, float] | None:
    """Bounding box of the largest group of points closer than ``near`` of the view, padded."""
    pts = np.asarray(points, complex)
    close = np.abs(pts[:, None] - pts[None, :]) < near * span
    best: list[int] = []
    seen: set[int] = set()
    for i in range(pts.size):
        if i in seen:
            continue
        group, todo = [], [i]
        while todo:
            j = todo.pop()
            if j in seen:
                continue
            seen.add(j)
            group.append(j)
            todo.extend(int(q) for q in np.nonzero(close[j])[0] if q not in seen)
        g = pts[group]
        # A group of coincident points (the double pole at s = 0) needs no zoom.
        if np.ptp(g.real) + np.ptp(g.imag) >= 1e-4 * span and len(group) > len(best):
            best = group
    if len(best) < 2:
        return None
    g = pts[best]
    w = max(g.real.max() - g.real.min(), np.abs(g.imag).max() * 2.0, 1e-6 * span)
    cx = 0.5 * (g.real.max() + g.real.min())
    half = 0.9 * w
    return cx - half, cx + half, -0.6 * half, 0.6 * half


def _draw_zoom(ax: Axes, main: Axes, locus: RootLocus, box: tuple[float, float, float, float],
               *, label_size: float = 9.0) -> None:
    """The zoom panel beside a locus; the zoomed rectangle is drawn on the main panel."""
    from matplotlib.patches import Rectangle

    x0, x1, y0, y1 = box
    pts_all = locus.loci.ravel()
    near = pts_all[(pts_all.real > x0) & (pts_all.real < x1)]
    if near.size:
        # Keep a complex pair that leaves the real axis inside the box visible.
        y_ext = float(np.abs(near.imag).max())
        if y_ext < 2.5 * y1:
            y1 = max(y1, 1.15 * y_ext)
            y0 = -y1
    for j in range(locus.n_branches):
        colour = _BRANCH_COLOURS[j % len(_BRANCH_COLOURS)]
        ax.plot(locus.loci[:, j].real, locus.loci[:, j].imag, lw=1.2, color=colour)
        _arrows(ax, locus.loci[:, j], colour, (x0, x1, y0, y1), at=(0.5,))
    ax.plot(locus.poles.real, locus.poles.imag, "x", color="black", ms=7, mew=1.4)
    ax.plot(locus.zeros.real, locus.zeros.imag, "o", mfc="none", color="black", ms=7, mew=1.2)
    for m in locus.marks:
        if m.name == "eq30":
            ax.plot(m.roots.real, m.roots.imag, "^", color="#d62728", ms=5, ls="none",
                    mec="black", mew=0.4)
        else:
            ax.plot(m.roots.real, m.roots.imag, ls="none", **{**_DESIGN, "ms": 6})
    ax.axhline(0.0, color="#999999", lw=0.5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.tick_params(labelsize=label_size - 1.5, length=2, pad=1)
    ax.locator_params(nbins=3)
    ax.set_title("zoom on the grey box", fontsize=label_size - 1, color="#555555", **_TITLE)
    main.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="#555555", lw=0.9,
                             ls="--", gid="zoom-box", zorder=7))


def _locus_pair(main: Axes, zoom: Axes, locus: RootLocus, *, near: float,
                label_size: float = 9.0) -> tuple[float, ...]:
    x0, x1, y0, y1 = _draw_locus(main, locus, label_size=label_size)
    pts = [locus.poles, locus.zeros] + [m.roots for m in locus.marks if m.name == "design"]
    box = _cluster(np.concatenate(pts), x1 - x0, near=near)
    if box is None:
        zoom.set_visible(False)
    else:
        _draw_zoom(zoom, main, locus, box, label_size=label_size)
    return (x0, x1, y0, y1)


def _locus_legend(fig: Figure, n_branches: int, *, gain: str, pole_label: str,
                  zero_label: str, mark_label: str, mark: str,
                  extra: Sequence[tuple[Any, str]] = ()) -> None:
    from matplotlib.lines import Line2D

    if mark == "^":
        mh = Line2D([], [], color="#d62728", marker="^", ls="none", ms=7, mec="black")
    else:
        mh = Line2D([], [], ls="none", **_DESIGN)
    handles = [Line2D([], [], color="black", marker="x", ls="none", ms=8, mew=1.6),
               Line2D([], [], color="black", marker="o", mfc="none", ls="none", ms=8, mew=1.4),
               mh]
    labels = [pole_label, zero_label, mark_label]
    for h, lab in extra:
        handles.append(h)
        labels.append(lab)
    for j in range(n_branches):
        handles.append(Line2D([], [], color=_BRANCH_COLOURS[j % len(_BRANCH_COLOURS)], lw=2))
        labels.append(f"root {j + 1}")
    fig.legend(handles, labels, loc="outside lower center",
               ncols=min(len(labels), 3 + n_branches if not extra else 4), fontsize=9,
               title=f"One colour per root: its path as {gain} grows (arrows), from an x to an "
                     "o or off to -inf", title_fontsize=9)


def plot_zero_dynamics_loci(loci: dict[str, RootLocus], points: dict[str, AreaPoint], *,
                            title: str = "") -> Figure:
    """Fig. 5-style loci: one panel per area, K from 0 (x, Eq. 22) to infinity (o, Eq. 23).

    Parameters
    ----------
    loci : dict
        Area name -> :class:`RootLocus` from :func:`zero_dynamics_loci_data`.
    points : dict
        Area name -> :class:`AreaPoint` (for the panel titles).
    title : str, optional
        The figure's title (default: a description).

    Returns
    -------
    matplotlib.figure.Figure
        For each area a locus panel (titled with the area) and beside it a zoom panel on the
        crowded end points (hidden when there are none); each branch line has ``gid``
        ``"branch:<j>"``, arrowheads point towards increasing K, the Eq. 30 stiffness is
        marked with red triangles, and an end point far out is written at the edge.
    """
    names = list(loci)
    cols = 2
    rows = max(1, math.ceil(len(names) / cols))
    fig = _new_figure(13.0, 3.1 * rows + 1.4)
    axes = np.atleast_2d(fig.subplots(rows, 2 * cols, width_ratios=(2.2, 1.0) * cols,
                                      squeeze=False))
    for i, name in enumerate(names):
        r, c = divmod(i, cols)
        main, zoom = axes[r, 2 * c], axes[r, 2 * c + 1]
        p = points[name]
        _locus_pair(main, zoom, loci[name], near=0.025)
        star = " (recommended)" if name in RECOMMENDED else ""
        main.set_title(f"{name}{star}: f1 = {p.f1:.5g}, f2 = {p.f2:.5g}", fontsize=10.5,
                       gid=f"area:{name}", **_TITLE)
    for i in range(len(names), rows * cols):
        r, c = divmod(i, cols)
        axes[r, 2 * c].set_visible(False)
        axes[r, 2 * c + 1].set_visible(False)
    n_b = max((lc.n_branches for lc in loci.values()), default=3)
    _locus_legend(fig, n_b, gain="K", pole_label="K -> 0 (Eq. 22)",
                  zero_label="K -> inf (Eq. 23)", mark_label="Eq. 30 stiffness", mark="^")
    fig.suptitle(title or "Zero-dynamics root locus over the sole stiffness K (Fig. 5), one "
                 "point per area", fontsize=11.5)
    return fig


def closed_loop_loci_data(robot: Robot, gains: Gains, K: Sequence[float]
                          ) -> tuple[RootLocus, ...]:
    """Closed-loop loci (Eq. 31) over k for fixed (f1, f2) at several stiffness values.

    Parameters
    ----------
    robot : Robot
        Robot parameters.
    gains : Gains
        Gains; f1 and f2 are held, k is marked.
    K : sequence of float
        Stiffness values, N m/rad.

    Returns
    -------
    tuple of RootLocus
        One per K.
    """
    return tuple(closed_loop_locus(robot, gains.f1, gains.f2, Ki, k=gains.k) for Ki in K)


@dataclass(frozen=True, slots=True)
class LociRow:
    """One row of the closed-loop loci figure.

    Parameters
    ----------
    label : str
        Which gains.
    loci : tuple of RootLocus
        One per stiffness (the paper's continuous-time loop).
    decay : float or None, optional
        Certified decay rate to draw as the line ``Re s = -decay``, 1/s.
    damping : float or None, optional
        Certified worst damping ratio to draw as the rays ``-Re s / |s| = damping``.
    running : tuple of numpy.ndarray, optional
        Roots of the loop that runs at the gain used, one array per stiffness (drawn when it
        is not the paper's continuous loop: sampled data, lags).
    running_label : str, optional
        Legend text of ``running``.
    """

    label: str
    loci: tuple[RootLocus, ...]
    decay: float | None = None
    damping: float | None = None
    running: tuple[np.ndarray, ...] = ()
    running_label: str = ""


def plot_closed_loop_loci(rows: Sequence[Any], *, title: str = "",
                          decay_label: str = "certified decay rate",
                          damping_label: str = "certified worst damping") -> Figure:
    """Fig. 7-style loci: k from 0 (x, Eq. 32) to infinity (o, the zero dynamics at K).

    One row per set of gains (the synthesized gains and, typically, the best guideline), one
    locus panel per stiffness with a zoom panel beside it. The certificate is drawn on the
    loci: the line ``Re s = -rate`` and the damping rays, and the roots of the loop that runs
    where it differs from the paper's loop.

    Parameters
    ----------
    rows : sequence of LociRow or (str, sequence of RootLocus)
        The rows (a plain ``(label, loci)`` pair draws no certificate).
    title : str, optional
        The figure's title (its conclusion).
    decay_label : str, optional
        Legend text of the decay line.
    damping_label : str, optional
        Legend text of the damping rays.

    Returns
    -------
    matplotlib.figure.Figure
        The chosen k is marked with white diamonds, arrowheads point towards increasing k.
    """
    from matplotlib.lines import Line2D

    rows = [r if isinstance(r, LociRow) else LociRow(r[0], tuple(r[1])) for r in rows]
    if not rows or not all(r.loci for r in rows):
        raise ParameterError("plot_closed_loop_loci needs at least one row of loci.")
    n_cols = max(len(r.loci) for r in rows)
    fig = _new_figure(7.2 * n_cols, 4.0 * len(rows) + 1.6)
    axes = np.atleast_2d(fig.subplots(len(rows), 2 * n_cols, width_ratios=(2.3, 1.0) * n_cols,
                                      squeeze=False))
    extra: list[tuple[Any, str]] = []
    for r, row in enumerate(rows):
        for c in range(n_cols):
            main, zoom = axes[r, 2 * c], axes[r, 2 * c + 1]
            if c >= len(row.loci):
                main.set_visible(False)
                zoom.set_visible(False)
                continue
            locus = row.loci[c]
            x0, x1, y0, y1 = _locus_pair(main, zoom, locus, near=0.12)
            for ax in (main, zoom) if zoom.get_visible() else (main,):
                if row.decay is not None and math.isfinite(row.decay):
                    ax.axvline(-row.decay, color="#d62728", lw=1.1, ls=(0, (5, 2)),
                               gid="decay-line", zorder=4)
                if row.damping is not None and 0.0 < row.damping < 1.0:
                    slope = math.sqrt(1.0 - row.damping**2) / row.damping
                    far = 4.0 * max(abs(x0), abs(x1), abs(y0), abs(y1))
                    for sgn in (1.0, -1.0):
                        ax.plot([0.0, -far], [0.0, sgn * slope * far], color="#7b3294",
                                lw=1.0, ls=(0, (1, 1.5)), gid="damping-ray", zorder=4)
                    ax.set_xlim(*(main.get_xlim() if ax is main else ax.get_xlim()))
                if c < len(row.running) and row.running[c] is not None:
                    z = np.asarray(row.running[c])
                    z = z[np.isfinite(z.real)]
                    ax.plot(z.real, z.imag, "*", color=_STAR, mec="black", mew=0.7, ms=11,
                            ls="none", gid="running", zorder=8)
            main.set_xlim(x0, x1)
            main.set_ylim(y0, y1)
            k = locus.mark("design")
            main.set_title(f"{row.label}: {locus.title}" + (f", k = {k.gain:.4g}" if k else ""),
                           fontsize=9.5, **_TITLE)
        if row.decay is not None and not any("decay" in lab for _, lab in extra):
            extra.append((Line2D([], [], color="#d62728", lw=1.1, ls=(0, (5, 2))),
                          decay_label))
        if row.damping is not None and not any("damping" in lab for _, lab in extra):
            extra.append((Line2D([], [], color="#7b3294", lw=1.0, ls=(0, (1, 1.5))),
                          damping_label))
        if row.running and not any(lab == row.running_label for _, lab in extra):
            extra.append((Line2D([], [], marker="*", color=_STAR, mec="black", ls="none",
                                 ms=11), row.running_label))
    _locus_legend(fig, 4, gain="k", pole_label="k -> 0 (Eq. 32)",
                  zero_label="k -> inf (zero dynamics)", mark_label="the k used", mark="D",
                  extra=extra)
    fig.suptitle(title or "Closed-loop root locus over the ZMP gain k (Fig. 7), f1 and f2 held",
                 fontsize=11.5)
    return fig


def _log_ticks(ax: Axes, axis: str = "x") -> None:
    """Log axis with ticks at 1, 2 and 5 times each power of ten, plainly labelled."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(1, 10))))
    target.set_minor_formatter(NullFormatter())


def plot_decay_vs_K(data: Any, outside: Sequence[Any] = (), *,
                    colours: dict[str, str] | None = None, title: str = "") -> Figure:
    """Decay rate against K on the loop that runs: inside the interval and beyond it.

    Parameters
    ----------
    data : synth.report.data.DecayKData
        The synthesized gains' rate at each K of the interval (certified at each K, or gridded
        eigenvalues: ``data.certified_each`` says which), the headline rate and its scope.
    outside : sequence of synth.analysis.roots.OutsideCurve, optional
        Gridded decay rates from 0.5 K_min to 2 K_max, the synthesized gains first.
    colours : dict, optional
        Label -> colour (see :func:`gain_colours`).
    title : str, optional
        The figure's title (its conclusion).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (log K): the rates with the design interval shaded, the headline rate, and
        w(K) where it is a proven bound; and each K's rate above the headline.
    """
    colours = colours or {}
    fig = _new_figure(8.4, 7.0)
    ax, ax_gap = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 0.5))
    iv = data.interval
    for a in (ax, ax_gap):
        a.axvspan(iv.K_min, iv.K_max, color="#2ca02c", alpha=0.09, lw=0,
                  label="design interval" if a is ax else None)
    tops = [float(np.nanmax(data.rate))]
    for i, c in enumerate(outside):
        colour = colours.get(c.label, None)
        ax.plot(c.K, c.rate, lw=2.2 if i == 0 else 1.3, color=colour,
                ls="-" if i == 0 else (0, (5, 1.5)), label=f"{c.label} (gridded)",
                gid=f"outside:{c.label}", zorder=3 if i == 0 else 2)
        tops.append(float(np.nanmax(c.rate)))
    each = "certified at each K" if data.certified_each else "eigenvalues at each K"
    who = "synthesized" if data.nominal_rate is None else "synthesized, nominal gains"
    ax.plot(data.K, data.rate, color="#7f7f7f", lw=4.0, alpha=0.45, zorder=1,
            label=f"{who}, {each}", gid="rate")
    ax.axhline(data.robust_rate, color="#d62728", lw=1.3, ls=(0, (6, 3)), zorder=4,
               label=f"certified {data.robust_rate:.4f} 1/s", gid="robust")
    if data.worst_case_K is not None and math.isfinite(data.worst_case_K):
        ax.plot([data.worst_case_K], [data.robust_rate], "v", color="#d62728", ms=10, zorder=5,
                mec="black", label=f"worst-case K = {data.worst_case_K:.6g} N m/rad",
                gid="worst")
    top = 1.3 * max(tops)
    if data.bound is not None:
        K_line = np.geomspace(float(min(data.K.min(), *(c.K.min() for c in outside)))
                              if outside else float(data.K.min()),
                              float(max(data.K.max(), *(c.K.max() for c in outside)))
                              if outside else float(data.K.max()), 300)
        # w(K) from the same formula as the data's bound (sqrt((K - Mgl)/J))
        # w(K)^2 = (K - Mgl)/J is affine in K: extend the data's bound beyond the interval
        slope = np.polyfit(np.asarray(data.K), np.asarray(data.bound) ** 2, 1)
        bound = np.sqrt(np.maximum(np.polyval(slope, K_line), 0.0))
        ax.plot(K_line, bound, color="#555555", ls=":", lw=1.2, zorder=1,
                label="w(K) = sqrt((K - Mgl)/J): no gains do better", gid="bound")
    ax.set_xscale("log")
    low = min(0.0, *(float(np.nanmin(c.rate)) for c in outside), float(np.nanmin(data.rate)))
    ax.set_ylim(max(low, -0.6 * top) - 0.04 * top, top)
    ax.set_ylabel("decay rate  [1/s]")
    ax.set_title(title or "Decay rate against the sole stiffness K", fontsize=9.5, **_TITLE)
    excess = data.rate - data.robust_rate
    ax_gap.plot(data.K, excess, color="#1f77b4", lw=1.4, gid="excess")
    if data.worst_case_K is not None and math.isfinite(data.worst_case_K):
        ax_gap.plot([data.worst_case_K], [0.0], "v", color="#d62728", ms=9, mec="black")
    ax_gap.axhline(0.0, color="#d62728", lw=1.0, ls=(0, (6, 3)))
    ax_gap.set_ylabel("rate at K\n- certified rate [1/s]", fontsize=8.5)
    ax_gap.set_xlabel("sole stiffness K  [N m/rad]")
    ax_gap.tick_params(labelsize=7.5)
    ax_gap.set_title("inside the interval: how far each K is above the certified rate "
                     "(synthesized)", fontsize=8.5, **_TITLE)
    _log_ticks(ax_gap)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=7.5,
               framealpha=0.95)
    return fig


_SWEEP_STYLES = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)), (0, (3, 1, 1, 1, 1, 1)))


def plot_decay_vs_k(sweeps: Sequence[Any], *, upper_bound: float | None,
                    k_max: float = math.inf, headline: float | None = None,
                    headline_label: str = "", title: str = "",
                    rate_label: str = "certified robust\ndecay rate  [1/s]") -> Figure:
    """Robust decay rate against k: where "k as big as possible" stops paying.

    Parameters
    ----------
    sweeps : sequence of synth.report.data.KSweep
        One curve each (the synthesized (f1, f2) first).
    upper_bound : float or None
        ``w(K_min)``, 1/s, drawn as a line where it is a proven bound (None: not drawn).
    k_max : float, optional
        The problem's bound on k, rad/(N m s^2), drawn as a vertical line when finite.
    headline : float, optional
        The headline certified rate, drawn as a line when it differs from the synthesized dot
        (a gain box: the box rate lies below the nominal gains' curve), 1/s.
    headline_label : str, optional
        Its legend text.
    title : str, optional
        The figure's title (its conclusion).
    rate_label : str, optional
        Label of the rate axis.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (log k): the rates on a linear scale, and the same positive rates on a log
        scale, where curves close to zero (areas B and F) separate. Each curve has ``gid``
        ``"sweep:<label>"`` and its own line style and marker.
    """
    if not sweeps:
        raise ParameterError("plot_decay_vs_k needs at least one sweep.")
    fig = _new_figure(8.4, 7.4)
    ax, ax_log = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 0.8))
    markers = ("o", "s", "^", "v", "P")
    for i, s in enumerate(sweeps):
        style = {"lw": 2.2 if i == 0 else 1.4, "ls": _SWEEP_STYLES[i % len(_SWEEP_STYLES)],
                 "color": s.colour}
        (line,) = ax.plot(s.k, s.rate, label=s.label, gid=f"sweep:{s.label}", **style)
        style["color"] = line.get_color()
        mk = markers[i % len(markers)]
        ax.plot([s.chosen_k], [s.chosen_rate], mk, color=line.get_color(), ms=8, mec="black",
                zorder=5)
        pos = s.rate > 0.0
        ax_log.plot(s.k[pos], s.rate[pos], gid=f"sweep-log:{s.label}", **style)
        if s.chosen_rate > 0.0:
            ax_log.plot([s.chosen_k], [s.chosen_rate], mk, color=line.get_color(), ms=8,
                        mec="black", zorder=5)
    scale = max(float(np.nanmax(np.concatenate([s.rate for s in sweeps]))), 1e-9)
    for a in (ax, ax_log):
        if upper_bound is not None:
            a.axhline(upper_bound, color="#7f7f7f", ls="--", lw=1.0,
                      label=f"upper bound w(K_min) = {upper_bound:.4f} 1/s" if a is ax else None)
        if headline is not None:
            a.axhline(headline, color="#d62728", ls=(0, (6, 3)), lw=1.1, gid="headline",
                      label=headline_label if a is ax else None)
        if math.isfinite(k_max):
            a.axvline(k_max, color="#d62728", ls=":", lw=1.2, gid="k_max",
                      label=f"k_max = {k_max:.4g} (bound)" if a is ax else None)
    ax.axhline(0.0, color="#999999", lw=0.6)
    ax.set_xscale("log")
    ref = upper_bound if upper_bound is not None else scale
    rates = np.concatenate([s.rate for s in sweeps])
    lo = max(float(np.nanmin(rates)), -0.5 * ref)
    ax.set_ylim(lo - 0.05 * ref, 1.25 * ref)
    ax.set_ylabel(rate_label)
    ax.set_title(title or "Robust decay rate against k for fixed (f1, f2); markers: the k used",
                 fontsize=9.5, **_TITLE)
    ax_log.set_yscale("log")
    pos = rates[rates > 0.0]
    if pos.size:
        ax_log.set_ylim(0.5 * float(pos.min()), 2.0 * ref)
    ax_log.set_ylabel("same, log scale  [1/s]")
    ax_log.set_xlabel("ZMP gain k  [rad/(N m s^2)]")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=7.5,
               framealpha=0.95)
    return fig


def plot_push_responses(runs: Sequence[Any], *, colours: dict[str, str] | None = None,
                        foot: Any = None, focus: Sequence[str] | None = None,
                        title: str = "") -> Figure:
    """Push responses of theta and the ZMP, one column per stiffness (and the binding case).

    Parameters
    ----------
    runs : sequence of synth.report.data.PushRun
        The responses (label, K, model, push, response with ``t``, ``theta`` and ``zmp``).
    colours : dict, optional
        Label -> colour (see :func:`gain_colours`).
    foot : synth.problem.foot.Foot, optional
        When given, the sole's edges are drawn on the ZMP panels.
    focus : sequence of str, optional
        Labels whose responses set the axis limits (default all). The others are drawn but may
        leave the axes; each panel then says which.
    title : str, optional
        The figure's title (its conclusion).

    Returns
    -------
    matplotlib.figure.Figure
        Two rows (theta in mrad, ZMP in mm) and one column per (case, stiffness); solid lines
        for the linear model, dashed for the nonlinear one (each panel says how far apart they
        are). Each line has ``gid`` ``"push:<label>:<K>:<model>"``.
    """
    if not runs:
        raise ParameterError("plot_push_responses needs at least one run.")
    from matplotlib.lines import Line2D

    colours = colours or {}
    cols = sorted({(r.case != "push", r.K, r.push) for r in runs})
    fig = _new_figure(4.4 * len(cols) + 1.0, 6.6)
    axes = np.atleast_2d(fig.subplots(2, len(cols), sharex=True, squeeze=False))
    gap = {c: 0.0 for c in cols}
    for r in runs:
        c = cols.index((r.case != "push", r.K, r.push))
        resp = r.response
        style = {"color": colours.get(r.label), "lw": 1.8 if r.label == "synthesized" else 1.2,
                 "ls": "-" if r.model == "linear" else (0, (4, 2)),
                 "zorder": 3 if r.label == "synthesized" else 2}
        lab = r.label if (r.model == "linear" and c == 0) else None
        axes[0, c].plot(resp.t, 1e3 * np.asarray(resp.theta), label=lab,
                        gid=f"push:{r.label}:{r.K:g}:{r.model}", **style)
        axes[1, c].plot(resp.t, 1e3 * np.asarray(resp.zmp), **style)
    for key in cols:
        lin = {r.label: r for r in runs if (r.case != "push", r.K, r.push) == key
               and r.model == "linear"}
        for r in runs:
            if (r.case != "push", r.K, r.push) == key and r.model == "nonlinear" \
                    and r.label in lin and (focus is None or r.label in focus):
                a, b = np.asarray(lin[r.label].response.zmp), np.asarray(r.response.zmp)
                if a.shape == b.shape:
                    gap[key] = max(gap[key], float(np.max(np.abs(a - b))))
    if focus is not None:
        keep = [r for r in runs if r.label in focus] or list(runs)
        out = sorted({r.label for r in runs} - {r.label for r in keep})
        for c, key in enumerate(cols):
            for row, q in ((0, "theta"), (1, "zmp")):
                vals = np.concatenate([1e3 * np.asarray(getattr(r.response, q))
                                       for r in keep if (r.case != "push", r.K, r.push) == key])
                if foot is not None and row == 1:
                    vals = np.concatenate([vals, [1e3 * foot.toe, -1e3 * foot.heel]])
                lo, hi = float(vals.min()), float(vals.max())
                pad = 0.12 * max(hi - lo, 1e-9)
                axes[row, c].set_ylim(lo - pad, hi + pad)
            if out:
                axes[0, c].annotate(f"{', '.join(out)}: off the axes (see the table)",
                                    (0.98, 0.96), xycoords="axes fraction", ha="right",
                                    va="top", fontsize=7.5, color="#444444", gid="offaxes")
    for c, (binding, K, push) in enumerate(cols):
        what = "binding push" if binding else "push"
        axes[0, c].set_title(f"{what} {push:+.4g} rad/s at K = {K:.6g} N m/rad", fontsize=9.5,
                             **_TITLE)
        axes[0, c].axhline(0.0, color="#999999", lw=0.6)
        axes[1, c].axhline(0.0, color="#999999", lw=0.6)
        axes[1, c].set_xlabel("time  [s]")
        axes[1, c].annotate(f"nonlinear - linear ZMP: at most {1e3 * gap[(binding, K, push)]:.2g}"
                            " mm (dashes on the solid lines)", (0.98, 0.04),
                            xycoords="axes fraction", ha="right", va="bottom", fontsize=7,
                            color="#444444", gid="model-gap")
        if foot is not None:
            for edge, name in ((1e3 * foot.toe, "toe"), (-1e3 * foot.heel, "heel")):
                axes[1, c].axhline(edge, color="#d62728", lw=1.0, ls=":")
                axes[1, c].annotate(name, (1.0, edge), xycoords=("axes fraction", "data"),
                                    ha="right", va="bottom", fontsize=8, color="#d62728")
    axes[0, 0].set_ylabel("body angle theta  [mrad]")
    axes[1, 0].set_ylabel("ZMP p = -tau/(M g)  [mm]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles += [Line2D([], [], color="#888888", ls="-", lw=1.5),
                Line2D([], [], color="#888888", ls=(0, (4, 2)), lw=1.5)]
    labels += ["line style: linear model", "line style: nonlinear model"]
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4),
               fontsize=8.5)
    fig.suptitle(title or "Response to a push (initial body rate)", fontsize=11)
    return fig


def plot_margins(margins: dict[str, Any], *, colours: dict[str, str] | None = None,
                 title: str = "") -> Figure:
    """Phase and delay margins of the loop that runs against K (gridded).

    Parameters
    ----------
    margins : dict
        Label -> :class:`synth.analysis.margins.LoopMargins`, the synthesized gains first.
    colours : dict, optional
        Label -> colour.
    title : str, optional
        The figure's title (its conclusion).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (log K): the phase margin in degrees and the delay margin in ms.
    """
    colours = colours or {}
    fig = _new_figure(8.4, 6.4)
    ax_p, ax_d = fig.subplots(2, 1, sharex=True)
    for i, (label, m) in enumerate(margins.items()):
        style = {"color": colours.get(label), "lw": 2.0 if i == 0 else 1.1,
                 "ls": "-" if i == 0 else _SWEEP_STYLES[i % len(_SWEEP_STYLES)],
                 "marker": None if i == 0 else ".", "ms": 4}
        ax_p.plot(m.K, m.phase_margin, label=label, gid=f"pm:{label}", **style)
        ax_d.plot(m.K, 1e3 * m.delay_margin, gid=f"dm:{label}", **style)
    for a in (ax_p, ax_d):
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.25)
        a.axhline(0.0, color="#999999", lw=0.6)
    ax_p.set_ylabel("phase margin  [deg]")
    ax_d.set_ylabel("delay margin  [ms]")
    ax_d.set_xlabel("sole stiffness K  [N m/rad]")
    _log_ticks(ax_d)
    ax_p.set_title(title or "Margins at the actuator against K", fontsize=9.5, **_TITLE)
    handles, labels = ax_p.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8)
    return fig


def plot_period(view: Any, *, title: str = "") -> Figure:
    """Decay rate against the control period, the design period marked.

    Parameters
    ----------
    view : synth.report.data.PeriodView
        The curves (gridded), the certified rates at the design period and the largest stable
        period.
    title : str, optional
        The figure's title (its conclusion).

    Returns
    -------
    matplotlib.figure.Figure
        One axes, period in ms on a log scale.
    """
    fig = _new_figure(8.4, 5.4)
    ax = fig.subplots(1, 1)
    ms = 1e3 * np.asarray(view.periods)
    ax.plot(ms, view.gains_rate, color="#000000", lw=2.0, gid="period:gains",
            label="recommended gains (gridded)")
    ax.plot(ms, view.continuous_rate_curve, color="#0072B2", lw=1.4, ls=(0, (5, 2)),
            gid="period:continuous", label="continuous design run at period T (gridded)")
    T = 1e3 * view.design_period
    ax.plot([T], [view.certified], "o", color="#000000", ms=9, mec="black", mfc="#FFD700",
            zorder=6, gid="period:certified",
            label=f"certified at T = {T:.4g} ms: {view.certified:.4f} 1/s")
    ax.plot([T], [view.continuous_design_rate], "s", color="#0072B2", ms=8, mec="black",
            zorder=6, label=f"continuous design certified at T: "
                            f"{view.continuous_design_rate:.4f} 1/s")
    ax.axvline(T, color="#555555", lw=0.9, ls=":", gid="design-period")
    if view.max_stable_period > 0.0:
        ax.axvline(1e3 * view.max_stable_period, color="#d62728", lw=1.1, ls=(0, (6, 3)),
                   label=f"largest period certified stable: {1e3 * view.max_stable_period:.4g}"
                         " ms")
    ax.axhline(view.continuous_time_rate, color="#7f7f7f", lw=1.0, ls="--",
               label=f"continuous design in continuous time: {view.continuous_time_rate:.4f}"
                     " 1/s")
    ax.axhline(0.0, color="#999999", lw=0.6)
    for P, a, b in view.table:
        ax.plot([1e3 * P], [a], ".", color="#000000", ms=6)
        ax.plot([1e3 * P], [b], ".", color="#0072B2", ms=6)
    ax.set_xscale("log")
    _log_ticks(ax)
    top = max(float(np.nanmax(view.gains_rate)), float(np.nanmax(view.continuous_rate_curve)),
              view.continuous_time_rate)
    low = max(min(float(np.nanmin(view.gains_rate)), 0.0), -0.5 * top)
    ax.set_ylim(low - 0.05 * top, 1.15 * top)
    ax.set_xlabel("control period T  [ms]  (delay = "
                  f"{view.delay_ratio:.3g} T, zero-order hold)")
    ax.set_ylabel("decay rate  [1/s]")
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title(title or "Decay rate against the control period", fontsize=9.5, **_TITLE)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=7.5)
    return fig


def figure_texts(fig: Figure) -> list[str]:
    """Every text a figure draws: titles, labels, legend entries and annotations.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (before :func:`save_figure` clears it).

    Returns
    -------
    list of str
        Non-empty texts, in drawing order.
    """
    out: list[str] = []

    def add(t: Any) -> None:
        s = t.get_text() if hasattr(t, "get_text") else str(t)
        if s:
            out.append(s)

    if fig._suptitle is not None:
        add(fig._suptitle)
    for leg in fig.legends:
        for t in leg.get_texts():
            add(t)
        if leg.get_title() is not None:
            add(leg.get_title())
    for ax in fig.axes:
        for t in (ax.title, ax._left_title, ax._right_title):
            add(t)
        add(ax.xaxis.label)
        add(ax.yaxis.label)
        for t in ax.texts:
            add(t)
        leg = ax.get_legend()
        if leg is not None:
            for t in leg.get_texts():
                add(t)
    return out
