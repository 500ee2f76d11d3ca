"""Summary figures of a study: histogram, decay against each varied parameter, width trade-off.

Computing is kept apart from plotting: :func:`figure_data` turns rows into arrays (numpy only),
and each ``plot_*`` function draws one figure from those arrays. Plotting uses matplotlib's
object API (:class:`matplotlib.figure.Figure` rendered by the Agg canvas), never ``pyplot``,
so no GUI backend is touched, no global figure list grows, and each figure is released as soon
as it is saved.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from synth.errors import ProblemFileError
from synth.studies.results import atomic_write, lagged_rows, read_metadata, read_results

__all__ = [
    "FigureData",
    "figure_data",
    "plot_against",
    "plot_histogram",
    "plot_tradeoff",
    "write_figures",
]

_GOOD = ("certified", "limited")
_LABELS = {
    "M": "mass M (kg)", "g": "gravity g (m/s^2)", "l": "COM height l (m)",
    "J1": "link inertia J1 (kg m^2)", "J2": "foot inertia J2 (kg m^2)",
    "K_min": "K_min (N m/rad)", "K_max": "K_max (N m/rad)",
    "K_centre": "interval centre (N m/rad)", "K_width": "interval width K_max - K_min (N m/rad)",
    "period": "sampling period (s)", "delay": "delay (s)",
    "ta": "actuator lag time constant ta (s)", "ts": "sensor low-pass time constant ts (s)",
}


@dataclass(frozen=True)
class FigureData:
    """Arrays behind the figures, one entry per row.

    Parameters
    ----------
    name : str
        Study name.
    mode : str
        ``"synthesize"`` or ``"evaluate"``.
    method : str
        ``"grid"`` or ``"monte_carlo"``.
    varied : tuple of str
        Varied parameters.
    params : dict of str to numpy.ndarray
        Value of each varied parameter (and ``K_width``), in its unit.
    decay : numpy.ndarray
        Certified decay rate, 1/s (NaN where none).
    bound : numpy.ndarray
        ``w(K_min) = sqrt((K_min - Mgl)/J)``, 1/s, computed from the inputs (NaN where
        ``K_min <= Mgl``, and for a case with an actuator or sensor lag, whose loop it does not
        bound: see :func:`~synth.studies.results.lagged_rows`).
    ok : numpy.ndarray of bool
        Rows with status ``certified`` or ``limited``.
    status : tuple of str
        Status of each row.
    """

    name: str
    mode: str
    method: str
    varied: tuple[str, ...]
    params: dict[str, np.ndarray]
    decay: np.ndarray
    bound: np.ndarray
    ok: np.ndarray
    status: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.decay.size)


def _col(table: pa.Table, name: str) -> np.ndarray:
    x = np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)
    return np.where(np.isfinite(x), x, np.nan)  # no study writes inf; never plot it


def figure_data(table: pa.Table, metadata: dict[str, Any]) -> FigureData:
    """Arrays for the figures.

    Parameters
    ----------
    table : pyarrow.Table
        Rows (columns of :data:`~synth.studies.results.SCHEMA`).
    metadata : dict
        The study's ``study.json``.

    Returns
    -------
    FigureData
        The arrays.
    """
    varied = tuple(metadata.get("varied", ()))
    names = dict.fromkeys((*varied, "K_width"))
    params = {n: _col(table, n) for n in names}
    K_min, Mgl = _col(table, "K_min"), _col(table, "Mgl")
    J = _col(table, "J1") + _col(table, "J2")
    with np.errstate(invalid="ignore"):
        bound = np.where((K_min > Mgl) & ~lagged_rows(table, metadata),
                         np.sqrt(np.maximum(K_min - Mgl, 0.0) / J), np.nan)
    status = tuple(table.column("status").to_pylist())
    return FigureData(
        name=str(metadata.get("name", "study")), mode=str(metadata.get("mode", "")),
        method=str(metadata.get("method", "")), varied=varied, params=params,
        decay=_col(table, "certified_decay_rate"), bound=bound,
        ok=np.array([s in _GOOD for s in status], dtype=bool), status=status,
    )


def _curve(data: FigureData, name: str) -> bool:
    """Whether ``name`` is the only parameter that changes on a grid: then draw a curve."""
    if data.method != "grid":
        return False
    x = data.params[name]
    others = [n for n in data.params if n != name and n not in ("K_width", "K_centre")]
    if name not in ("K_width", "K_centre"):
        others += ["K_width", "K_centre"]
    return np.unique(x).size == x.size and all(
        np.unique(data.params[n]).size <= 1 for n in others if n in data.params)


def _figure(width: float = 6.4, height: float = 4.2) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from synth.report.layout import GridLayout

    # the report's layout engine: constrained layout's placement, measured cheaply
    fig = Figure(figsize=(width, height), dpi=120, layout=GridLayout())
    FigureCanvasAgg(fig)
    return fig


def _write_png(fig: Any, path: Path) -> None:
    """One draw and the Agg buffer as drawn (``savefig`` draws twice under a layout engine)."""
    from matplotlib.image import imsave

    fig.canvas.draw()
    imsave(path, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=fig.dpi,
           metadata={"Software": None})


def _save(fig: Any, path: Path) -> Path:
    """Write ``fig`` as PNG, atomically (a reader never sees half a file)."""
    try:
        with warnings.catch_warnings():  # e.g. a glyph of the name missing from the font
            warnings.simplefilter("ignore")
            atomic_write(path, lambda p: _write_png(fig, p))
    finally:
        fig.clear()
    return path


def _title(ax: Any, text: str) -> None:
    """A title that is plain text: a study name is never read as mathtext (``$...$``)."""
    ax.set_title(text, fontsize="medium", parse_math=False)


def plot_histogram(data: FigureData, path: str | Path) -> Path:
    """Histogram of the certified decay rate, with the bound ``w(K_min)`` of the same rows.

    Parameters
    ----------
    data : FigureData
        From :func:`figure_data`.
    path : str or pathlib.Path
        PNG file to write.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    fig = _figure()
    ax = fig.add_subplot()
    decay = data.decay[np.isfinite(data.decay)]
    bound = data.bound[np.isfinite(data.bound) & np.isfinite(data.decay)]
    if decay.size:
        lo = float(min(decay.min(), bound.min() if bound.size else decay.min()))
        hi = float(max(decay.max(), bound.max() if bound.size else decay.max()))
        bins = np.linspace(lo, hi if hi > lo else lo + 1.0, min(60, max(10, decay.size // 10)))
        ax.hist(decay, bins=bins, color="tab:blue", alpha=0.8, label="certified decay rate")
        if bound.size:
            ax.hist(bound, bins=bins, histtype="step", color="tab:red", linewidth=1.5,
                    label="bound w(K_min)")
        ax.axvline(float(np.median(decay)), color="k", linestyle="--", linewidth=1,
                   label=f"median {np.median(decay):.4g} 1/s")
        if decay.min() <= 0.0:
            ax.axvline(0.0, color="tab:gray", linewidth=1)
        ax.legend(fontsize="small")
    else:
        ax.text(0.5, 0.5, "no certified decay rates", ha="center", transform=ax.transAxes)
    ax.set_xlabel("decay rate (1/s)")
    ax.set_ylabel("cases")
    _title(ax, f"{data.name}: certified decay rate ({int(np.isfinite(data.decay).sum())} of "
               f"{data.n} cases)")
    return _save(fig, Path(path))


def plot_against(data: FigureData, name: str, path: str | Path) -> Path:
    """Certified decay rate against one varied parameter; failed cases marked at zero.

    Parameters
    ----------
    data : FigureData
        From :func:`figure_data`.
    name : str
        A key of ``data.params``.
    path : str or pathlib.Path
        PNG file to write.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    x = data.params[name]
    fig = _figure()
    ax = fig.add_subplot()
    has = np.isfinite(data.decay)
    line = _curve(data, name)
    dot = 3 if data.n > 100 else 6
    style: dict[str, Any] = ({"marker": "o", "markersize": 3, "linestyle": "-"} if line
                             else {"marker": ".", "markersize": dot, "linestyle": "none"})
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], data.decay[order]
    keep = has[order]
    ax.plot(xs[keep], ys[keep], color="tab:blue", label="certified decay rate", **style)
    bound_ok = np.isfinite(data.bound[order])
    if bound_ok.any():
        ax.plot(xs[bound_ok], data.bound[order][bound_ok], color="tab:red", alpha=0.6,
                label="bound w(K_min)", **{**style, "marker": ".", "markersize": dot - 1})
    bad = ~has
    if bad.any():
        ax.plot(x[bad], np.zeros(int(bad.sum())), "x", color="k",
                label=f"no certified gains ({int(bad.sum())})")
    if np.nanmin(np.append(data.decay, np.inf)) <= 0.0 or bad.any():
        ax.axhline(0.0, color="tab:gray", linewidth=0.8)
    ax.set_xlabel(_LABELS.get(name, name))
    ax.set_ylabel("decay rate (1/s)")
    _title(ax, f"{data.name}: decay rate against {name}")
    ax.legend(fontsize="small")
    return _save(fig, Path(path))


def plot_tradeoff(data: FigureData, path: str | Path) -> Path | None:
    """Robust decay rate against interval width, with the bound ``w(K_min)`` beside it.

    Parameters
    ----------
    data : FigureData
        From :func:`figure_data`.
    path : str or pathlib.Path
        PNG file to write.

    Returns
    -------
    pathlib.Path or None
        ``path``, or None (nothing written) if the study has a single interval width.
    """
    w = data.params["K_width"]
    valid = np.isfinite(w) & (w >= 0.0)  # K_min > K_max rows have no interval to plot
    if np.unique(w[valid]).size < 2:
        return None
    fig = _figure()
    ax = fig.add_subplot()
    order = np.argsort(w, kind="stable")
    order = order[valid[order]]
    ws, ds, bs = w[order], data.decay[order], data.bound[order]
    line = _curve(data, "K_width")
    style: dict[str, Any] = ({"marker": "o", "markersize": 3, "linestyle": "-"} if line
                             else {"marker": ".", "markersize": 3, "linestyle": "none"})
    ok = np.isfinite(ds)
    ax.plot(ws[ok], ds[ok], color="tab:blue", label="certified robust decay rate", **style)
    okb = np.isfinite(bs)
    if okb.any():
        ax.plot(ws[okb], bs[okb], color="tab:red", label="upper bound w(K_min)",
                **{**style, "linestyle": "--" if line else "none"})
    if okb.any() and ok.any():
        both = ok & okb
        gap = float(np.median((bs[both] - ds[both]) / bs[both])) if both.any() else float("nan")
        ax.text(0.98, 0.95, f"median gap to bound {100 * gap:.2g} %", ha="right", va="top",
                transform=ax.transAxes, fontsize="small")
    ax.set_xlabel(_LABELS["K_width"])
    ax.set_ylabel("decay rate (1/s)")
    ax.set_ylim(bottom=min(0.0, float(np.nanmin(np.append(ds, 0.0)))))
    _title(ax, f"{data.name}: trade-off against interval width")
    ax.legend(fontsize="small", loc="lower left")
    return _save(fig, Path(path))


def write_figures(out_dir: str | Path, *, table: pa.Table | None = None,
                  metadata: dict[str, Any] | None = None, into: str | Path | None = None,
                  prefix: str = "") -> tuple[Path, ...]:
    """Draw every summary figure of a study into ``out_dir/figures`` (or ``into``).

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The results directory.
    table : pyarrow.Table, optional
        Rows; read from ``out_dir`` if omitted.
    metadata : dict, optional
        ``study.json``; read from ``out_dir`` if omitted.
    into : str or pathlib.Path, optional
        An existing folder to draw into instead of ``out_dir/figures`` (``synth report``
        draws a study's figures into its own folder and leaves the study's folder alone).
    prefix : str, optional
        Put before each file name; letters, digits, ``.``, ``_`` and ``-`` only (see
        :func:`~synth.studies.results.safe_name`).

    Returns
    -------
    tuple of pathlib.Path
        ``decay_histogram.png``, one ``decay_vs_<parameter>.png`` per varied parameter and,
        when the interval width varies, ``tradeoff_width.png``. Each is written atomically.

    Raises
    ------
    ProblemFileError
        If ``out_dir/figures`` is a symbolic link or not a folder (synth writes only inside
        the results folder), or ``prefix`` holds other characters.
    ExecutionError
        If a figure cannot be written.
    """
    import re

    if not re.fullmatch(r"([A-Za-z0-9_-][A-Za-z0-9._-]*)?", prefix):
        raise ProblemFileError(f"figure prefix {prefix!r} is not a plain file name part.")
    out = Path(out_dir)
    meta = read_metadata(out) if metadata is None else metadata
    data = figure_data(read_results(out) if table is None else table, meta)
    if into is None:
        figs = out / "figures"
        if figs.is_symlink() or (figs.exists() and not figs.is_dir()):
            raise ProblemFileError(
                f"{str(figs)!r} is {'a symbolic link' if figs.is_symlink() else 'not a folder'}"
                "; synth writes figures only into a folder of its own inside the results "
                "folder. Remove it, or use --no-figures."
            )
        try:
            figs.mkdir(exist_ok=True)
        except OSError as exc:
            from synth.errors import ExecutionError

            raise ExecutionError(f"cannot create {str(figs)!r}: {exc.strerror or exc}. Check "
                                 "the permissions, or use --no-figures.") from None
    else:
        figs = Path(into)
    try:
        paths = [plot_histogram(data, figs / f"{prefix}decay_histogram.png")]
        paths += [plot_against(data, name, figs / f"{prefix}decay_vs_{name}.png")
                  for name in data.varied if np.unique(data.params[name]).size > 1]
        trade = plot_tradeoff(data, figs / f"{prefix}tradeoff_width.png")
    except (ValueError, ArithmeticError) as exc:  # numbers no study run writes (inf, 1e308)
        raise ProblemFileError(
            f"cannot draw the figures of {str(out)!r} from its rows ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:200]}); they hold numbers synth does not write. "
            "Delete the folder and run the study again, or use --no-figures."
        ) from None
    if trade is not None:
        paths.append(trade)
    return tuple(paths)
