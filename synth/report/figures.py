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
from typing import TYPE_CHECKING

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
from synth.analysis.certificate import certify_interval
from synth.analysis.root_locus import RootLocus, closed_loop_locus, zero_dynamics_locus
from synth.errors import ParameterError
from synth.model.parameters import Gains, Robot, StiffnessInterval
from synth.problem import Problem

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "AreaMapData",
    "DecayKData",
    "KSweep",
    "MapMark",
    "area_map_data",
    "closed_loop_loci_data",
    "decay_vs_K_data",
    "plot_area_map",
    "plot_closed_loop_loci",
    "plot_decay_vs_K",
    "plot_decay_vs_k",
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


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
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
    p = Path(path)
    try:
        fig.savefig(p, metadata={"Software": None} if p.suffix == ".png" else None)
    finally:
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
    """

    robot: Robot
    full: AreaMap
    zoom: AreaMap
    inset: AreaMap
    lines: tuple[BoundaryCurve, ...]
    angles: tuple[BoundaryCurve, ...]
    representatives: dict[str, AreaPoint]
    marks: tuple[MapMark, ...]


def area_map_data(
    robot: Robot,
    representatives: dict[str, AreaPoint],
    *,
    K: Sequence[float] = (math.inf,),
    marks: Sequence[MapMark] = (),
    n: int = 400,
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
                       angle_boundaries(robot, f2), dict(representatives), tuple(marks))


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
    text = f"{name}*" if name in RECOMMENDED else name
    ax.text(x, y, text, ha="center", va="center", fontsize=9, weight="bold",
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
            gid=f"area:{name}")


def _inside(grid: AreaMap, x: float, y: float) -> bool:
    return (min(grid.f2[0], grid.f2[-1]) <= x <= max(grid.f2[0], grid.f2[-1])
            and min(grid.y[0], grid.y[-1]) <= y <= max(grid.y[0], grid.y[-1]))


def plot_area_map(data: AreaMapData) -> Figure:
    """Draw the Fig. 6 map: areas filled and labelled, boundaries a-e and the A1-A4 curves.

    The left panel is the whole map on log axes. The right panel zooms on the meeting point of
    b, c, d and e in sheared coordinates (height ``f1 - sqrt(Mgl/J) f2`` above line c), where
    the thin areas C, E and F become readable. Recommended areas carry a star.

    Parameters
    ----------
    data : AreaMapData
        From :func:`area_map_data`.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes; each boundary line has ``gid`` ``"boundary:<name>"`` and each area label
        ``gid`` ``"area:<name>"``.
    """
    fig = _new_figure(13.0, 5.8)
    ax_full, ax_zoom = fig.subplots(1, 2, width_ratios=(1.15, 1.0))
    _fill(ax_full, data.full)
    _draw_curves(ax_full, data, sheared=False, legend=True)
    ax_full.set_xscale("log")
    ax_full.set_yscale("log")
    ax_full.set_xlim(data.full.f2[0], data.full.f2[-1])
    ax_full.set_ylim(data.full.y[0], data.full.y[-1])
    ax_full.set_xlabel("f2  [N m s/rad]")
    ax_full.set_ylabel("f1  [N m/rad]")
    ax_full.set_title("Root-locus areas of the zero dynamics (Fig. 6)")
    _fill(ax_zoom, data.zoom)
    _draw_curves(ax_zoom, data, sheared=True, legend=False)
    ax_zoom.set_xlim(data.zoom.f2[0], data.zoom.f2[-1])
    ax_zoom.set_ylim(data.zoom.y[0], data.zoom.y[-1])
    ax_zoom.set_xlabel("f2  [N m s/rad]")
    ax_zoom.set_ylabel("f1 - sqrt(Mgl/J) f2  [N m/rad]  (height above line c)")
    ax_zoom.set_title("Zoom where b, c, d and e meet (sheared axes)")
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
    for m in data.marks:
        for ax, y in ((ax_full, m.f1), (ax_zoom, m.f1 - r * m.f2)):
            ax.plot([m.f2], [y], marker=m.marker, color=m.colour, ms=13 if m.marker == "*" else 9,
                    ls="none", mec="black", mew=0.8, label=m.label if ax is ax_full else None,
                    gid=f"mark:{m.label}", zorder=5)
    _draw_inset(ax_zoom, data)
    ax_full.legend(loc="upper left", fontsize=7.5, framealpha=0.9)
    return fig


def _draw_inset(ax_zoom: Axes, data: AreaMapData) -> None:
    """Inset of the zoom panel: the meeting point itself, every area in it labelled."""
    from scipy.ndimage import distance_transform_edt

    grid = data.inset
    ax = ax_zoom.inset_axes((0.50, 0.035, 0.48, 0.42))
    _fill(ax, grid)
    _draw_curves(ax, data, sheared=True, legend=False)
    r = math.sqrt(data.robot.Mgl / data.robot.J)
    for m in data.marks:
        ax.plot([m.f2], [m.f1 - r * m.f2], marker=m.marker, color=m.colour,
                ms=10 if m.marker == "*" else 7, ls="none", mec="black", mew=0.6, zorder=5)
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
    ax.tick_params(labelsize=6.5)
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


def _view(points: np.ndarray, pad: float = 0.35) -> tuple[tuple[float, float],
                                                           tuple[float, float]]:
    re, im = points.real, points.imag
    span = max(re.max() - re.min(), 2.0 * np.abs(im).max(), 1e-3)
    cx = 0.5 * (re.max() + re.min())
    half = 0.5 * span * (1.0 + 2.0 * pad)
    y_half = max(0.6 * half, 1.15 * float(np.abs(im).max()))
    return (cx - half, cx + half), (-y_half, y_half)


def _draw_locus(ax: Axes, locus: RootLocus, *, pole_label: str, zero_label: str,
                inset: bool = False) -> None:
    ends = np.concatenate([locus.poles, locus.zeros])
    for m in locus.marks:
        ends = np.concatenate([ends, m.roots[np.abs(m.roots) < 10 * np.abs(ends).max()]])
    (x0, x1), (y0, y1) = _view(ends)
    for j in range(locus.n_branches):
        ax.plot(locus.loci[:, j].real, locus.loci[:, j].imag, lw=1.3, gid=f"branch:{j}")
    ax.plot(locus.poles.real, locus.poles.imag, "x", color="black", ms=8, mew=1.6,
            label=pole_label, gid="poles")
    ax.plot(locus.zeros.real, locus.zeros.imag, "o", mfc="none", color="black", ms=8, mew=1.4,
            label=zero_label, gid="zeros")
    for m in locus.marks:
        marker = "^" if m.name == "eq30" else "D"
        ax.plot(m.roots.real, m.roots.imag, marker, color="#d62728", ms=6, ls="none",
                label=m.label, gid=f"mark:{m.name}")
    ax.axvline(0.0, color="#999999", lw=0.6)
    ax.axhline(0.0, color="#999999", lw=0.6)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("Re s  [1/s]", fontsize=8)
    ax.set_ylabel("Im s  [1/s]", fontsize=8)
    ax.tick_params(labelsize=7)
    if inset:
        box = _cluster(np.concatenate([locus.poles, locus.zeros]), x1 - x0)
        if box is not None:
            _locus_inset(ax, locus, box)


def _cluster(points: np.ndarray, span: float) -> tuple[float, float, float, float] | None:
    """Bounding box of the largest group of end points closer than 2.5 % of the view, padded."""
    pts = np.asarray(points, complex)
    near = np.abs(pts[:, None] - pts[None, :]) < 0.025 * span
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
            todo.extend(int(q) for q in np.nonzero(near[j])[0] if q not in seen)
        if len(group) > len(best):
            best = group
    if len(best) < 2:
        return None
    g = pts[best]
    w = max(g.real.max() - g.real.min(), np.abs(g.imag).max() * 2.0, 1e-6 * span)
    cx = 0.5 * (g.real.max() + g.real.min())
    half = 0.9 * w
    return cx - half, cx + half, -0.6 * half, 0.6 * half


def _locus_inset(ax: Axes, locus: RootLocus, box: tuple[float, float, float, float]) -> None:
    x0, x1, y0, y1 = box
    (ax0, ax1), (ay0, ay1) = ax.get_xlim(), ax.get_ylim()
    pts = np.concatenate([locus.loci.ravel(), locus.zeros, locus.poles])
    u = (pts.real - ax0) / (ax1 - ax0)
    v = (pts.imag - ay0) / (ay1 - ay0)
    corners = ((0.13, 0.56), (0.53, 0.56), (0.13, 0.04), (0.53, 0.04))
    w, h = 0.44, 0.38

    def crowd(c: tuple[float, float]) -> int:
        return int(np.sum((u > c[0] - 0.1) & (u < c[0] + w) & (v > c[1] - 0.05)
                          & (v < c[1] + h + 0.05)))

    cx, cy = min(corners, key=crowd)
    ins = ax.inset_axes((cx, cy, w, h))
    for j in range(locus.n_branches):
        ins.plot(locus.loci[:, j].real, locus.loci[:, j].imag, lw=1.1)
    ins.plot(locus.poles.real, locus.poles.imag, "x", color="black", ms=7, mew=1.4)
    ins.plot(locus.zeros.real, locus.zeros.imag, "o", mfc="none", color="black", ms=7, mew=1.2)
    for m in locus.marks:
        ins.plot(m.roots.real, m.roots.imag, "^" if m.name == "eq30" else "D",
                 color="#d62728", ms=5, ls="none")
    ins.axhline(0.0, color="#999999", lw=0.5)
    ins.set_xlim(x0, x1)
    ins.set_ylim(y0, y1)
    ins.tick_params(labelsize=5.5, length=2, pad=1)
    ins.locator_params(nbins=3)
    ax.indicate_inset_zoom(ins, edgecolor="#555555")


def plot_zero_dynamics_loci(loci: dict[str, RootLocus], points: dict[str, AreaPoint]) -> Figure:
    """Fig. 5-style loci: one panel per area, K from 0 (x, Eq. 22) to infinity (o, Eq. 23).

    Parameters
    ----------
    loci : dict
        Area name -> :class:`RootLocus` from :func:`zero_dynamics_loci_data`.
    points : dict
        Area name -> :class:`AreaPoint` (for the panel titles).

    Returns
    -------
    matplotlib.figure.Figure
        One axes per area, titled with the area; each branch line has ``gid`` ``"branch:<j>"``.
        The Eq. 30 stiffness is marked with red triangles. Where end points crowd together an
        inset zooms on them.
    """
    names = list(loci)
    cols = 5
    rows = max(1, math.ceil(len(names) / cols))
    fig = _new_figure(3.1 * cols, 3.0 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, name in zip(axes, names, strict=False):
        p = points[name]
        _draw_locus(ax, loci[name], pole_label="K -> 0 (Eq. 22)",
                    zero_label="K -> inf (Eq. 23)", inset=True)
        star = " (recommended)" if name in RECOMMENDED else ""
        ax.set_title(f"{name}{star}\nf1 = {p.f1:.5g}, f2 = {p.f2:.5g}", fontsize=8.5,
                     gid=f"area:{name}")
    for ax in axes[len(names):]:
        ax.set_visible(False)
    handles, _ = axes[0].get_legend_handles_labels()
    fig.legend(handles[-3:], ["K -> 0 (Eq. 22)", "K -> inf (Eq. 23)", "Eq. 30 stiffness"],
               loc="outside lower center", ncols=3, fontsize=8.5)
    fig.suptitle("Zero-dynamics root locus over the sole stiffness K (Fig. 5), one point "
                 "per area; one branch leaves to -inf", fontsize=10)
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


def plot_closed_loop_loci(loci: Sequence[RootLocus]) -> Figure:
    """Fig. 7-style loci: k from 0 (x, Eq. 32) to infinity (o, the zero dynamics at K).

    Parameters
    ----------
    loci : sequence of RootLocus
        From :func:`closed_loop_loci_data`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per stiffness; the chosen k is marked with red diamonds.
    """
    if not loci:
        raise ParameterError("plot_closed_loop_loci needs at least one locus.")
    fig = _new_figure(4.3 * len(loci), 4.4)
    axes = np.atleast_1d(fig.subplots(1, len(loci))).ravel()
    for ax, locus in zip(axes, loci, strict=True):
        _draw_locus(ax, locus, pole_label="k -> 0 (Eq. 32)",
                    zero_label="k -> inf (zero dynamics)")
        ax.set_title(locus.title, fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Closed-loop root locus over the ZMP gain k (Fig. 7), synthesized f1, f2",
                 fontsize=10)
    return fig


@dataclass(frozen=True, slots=True)
class DecayKData:
    """Decay rate of fixed gains against the stiffness K.

    Parameters
    ----------
    gains : Gains
        The gains.
    K : numpy.ndarray
        Stiffness values, N m/rad.
    rate : numpy.ndarray
        Certified decay rate at each single K (``certify_interval`` on ``[K, K]``), 1/s.
    bound : numpy.ndarray
        Foot-mode frequency ``w(K)``, the best any gains reach at that K, 1/s.
    interval : StiffnessInterval
        The problem's interval.
    robust_rate : float
        Certified worst-case rate over the interval, 1/s.
    worst_case_K : float
        Where it binds, N m/rad.
    """

    gains: Gains
    K: np.ndarray
    rate: np.ndarray
    bound: np.ndarray
    interval: StiffnessInterval
    robust_rate: float
    worst_case_K: float


def decay_vs_K_data(problem: Problem, gains: Gains, *, n: int = 160) -> DecayKData:
    """Certified decay rate at each K of (a neighbourhood of) the interval.

    Parameters
    ----------
    problem : Problem
        Robot and interval.
    gains : Gains
        The gains.
    n : int, optional
        Stiffness samples (default 160), log-spaced over the interval (over
        ``K [1/1.5, 1.5]`` for a nominal interval), plus the worst-case K.

    Returns
    -------
    DecayKData
        The curve, the bound ``w(K)`` and the certified robust rate with its worst-case K.
    """
    robot, iv = problem.robot, problem.interval
    cert = certify_interval(robot, gains, iv)
    if iv.nominal:
        lo = max(iv.K_min / 1.5, robot.Mgl * (1.0 + 1e-3))
        K = np.geomspace(lo, iv.K_max * 1.5, n)
    else:
        K = np.geomspace(iv.K_min, iv.K_max, n)
    K = np.unique(np.append(K, cert.worst_case_K))
    rate = np.array([certify_interval(robot, gains, StiffnessInterval(Ki, Ki)).decay_rate
                     for Ki in K])
    bound = np.sqrt((K - robot.Mgl) / robot.J)
    return DecayKData(gains, K, rate, bound, iv, cert.decay_rate, cert.worst_case_K)


def plot_decay_vs_K(data: DecayKData) -> Figure:
    """Decay rate against K for the synthesized gains, with the worst-case K marked.

    Parameters
    ----------
    data : DecayKData
        From :func:`decay_vs_K_data`.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (log K): the rates, and each K's excess over the robust rate.
    """
    fig = _new_figure(7.5, 5.6)
    ax, ax_gap = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 0.55))
    ax.plot(data.K, data.rate, color="#1f77b4", lw=1.8, label="certified decay rate at each K",
            gid="rate")
    ax.plot(data.K, data.bound, color="#7f7f7f", ls="--", lw=1.0,
            label="w(K) = sqrt((K - Mgl)/J): no gains do better", gid="bound")
    ax.axhline(data.robust_rate, color="#2ca02c", lw=1.0, ls="-.",
               label=f"certified robust rate {data.robust_rate:.6g} 1/s", gid="robust")
    ax.plot([data.worst_case_K], [data.robust_rate], "v", color="#d62728", ms=10,
            label=f"worst-case K = {data.worst_case_K:.6g} N m/rad", gid="worst")
    for a in (ax, ax_gap):
        a.axvspan(data.interval.K_min, data.interval.K_max, color="#2ca02c", alpha=0.07,
                  label="problem interval" if a is ax else None)
    ax.set_xscale("log")
    top = max(float(np.nanmax(data.rate)), float(np.nanmax(data.bound)))
    ax.set_ylim(min(0.0, float(np.nanmin(data.rate))) - 0.05 * top, 1.08 * top)
    ax.set_ylabel("decay rate  [1/s]")
    g = data.gains
    ax.set_title(f"Decay rate against K, gains f1 = {g.f1:.6g}, f2 = {g.f2:.6g}, k = {g.k:.4g}",
                 fontsize=9.5)
    ax.legend(fontsize=8, loc="upper left", framealpha=0.9)
    excess = data.rate - data.robust_rate
    ax_gap.plot(data.K, excess, color="#1f77b4", lw=1.4, gid="excess")
    ax_gap.plot([data.worst_case_K], [0.0], "v", color="#d62728", ms=9)
    ax_gap.axhline(0.0, color="#2ca02c", lw=1.0, ls="-.")
    ax_gap.set_ylabel("rate - robust rate\n[1/s]", fontsize=8.5)
    ax_gap.set_xlabel("sole stiffness K  [N m/rad]")
    ax_gap.tick_params(labelsize=7.5)
    ax_gap.set_title("zoom: how far each K is above the worst case", fontsize=8.5)
    return fig


@dataclass(frozen=True, slots=True)
class KSweep:
    """Certified robust decay rate against k for fixed (f1, f2).

    Parameters
    ----------
    label : str
        Legend text.
    k : numpy.ndarray
        ZMP gains, rad/(N m s^2).
    rate : numpy.ndarray
        Certified robust decay rate over the interval at each k, 1/s.
    chosen_k : float
        The k used in the report, rad/(N m s^2).
    chosen_rate : float
        Its certified rate, 1/s.
    """

    label: str
    k: np.ndarray
    rate: np.ndarray
    chosen_k: float
    chosen_rate: float


def plot_decay_vs_k(sweeps: Sequence[KSweep], *, upper_bound: float,
                    k_max: float = math.inf) -> Figure:
    """Certified robust decay rate against k: where "k as big as possible" stops paying.

    Parameters
    ----------
    sweeps : sequence of KSweep
        One curve each (the synthesized (f1, f2) first).
    upper_bound : float
        ``w(K_min)``, 1/s, drawn as a line.
    k_max : float, optional
        The problem's bound on k, rad/(N m s^2), drawn as a vertical line when finite.

    Returns
    -------
    matplotlib.figure.Figure
        One axes (log k); each curve has ``gid`` ``"sweep:<label>"``.
    """
    if not sweeps:
        raise ParameterError("plot_decay_vs_k needs at least one sweep.")
    fig = _new_figure(7.5, 4.5)
    ax = fig.subplots()
    for i, s in enumerate(sweeps):
        lw = 2.0 if i == 0 else 1.1
        (line,) = ax.plot(s.k, s.rate, lw=lw, label=s.label, gid=f"sweep:{s.label}")
        ax.plot([s.chosen_k], [s.chosen_rate], "o", color=line.get_color(), ms=7, mec="black")
    ax.axhline(upper_bound, color="#7f7f7f", ls="--", lw=1.0,
               label=f"upper bound w(K_min) = {upper_bound:.6g} 1/s")
    ax.axhline(0.0, color="#999999", lw=0.6)
    if math.isfinite(k_max):
        ax.axvline(k_max, color="#d62728", ls=":", lw=1.2, label=f"k_max = {k_max:.4g} (bound)",
                   gid="k_max")
    ax.set_xscale("log")
    rates = np.concatenate([s.rate for s in sweeps])
    lo = max(float(np.nanmin(rates)), -0.5 * upper_bound)
    ax.set_ylim(lo - 0.05 * upper_bound, 1.25 * upper_bound)
    ax.set_xlabel("ZMP gain k  [rad/(N m s^2)]")
    ax.set_ylabel("certified robust decay rate  [1/s]")
    ax.set_title("Robust decay rate against k for fixed (f1, f2); dots: the k used", fontsize=9.5)
    ax.legend(fontsize=7.5, loc="upper right", framealpha=0.95)
    return fig
