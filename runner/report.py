"""Reports after a run: the framework's generic one, and the domain reports registered with it.

The generic report knows nothing of any domain: a table of the recorded signals (min, max, RMS of
variant 0) and, for any diagram, a PNG of its ``views:`` (one panel per view; without views one
panel per block). A block library adds its own report with :func:`register_report`; the
quarter-car measures of the paper are such a report (``blocks/quarter_car_report.py``). When a
domain report gives a table, the summary shows it instead of the signal table.

Every PNG writer draws a line through :func:`plot_line`, which draws :func:`decimate`'s copy: at
most a few thousand points per line with every pixel column's extremes kept, so it looks the
same as the whole line. Agg simplifies a long path itself, so this saves less than one might
think (fig9's views PNG: 10-20 % of its CPU), but it bounds a figure's cost whatever the length
of the run; most of the saving is :func:`save_figure`'s fixed margins.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = [
    "ReportOutput",
    "register_report",
    "after_run",
    "signal_table",
    "write_views_png",
    "save_figure",
    "decimate",
    "plot_line",
]

MAX_PANELS = 12  # panels of the views PNG without views: (up to) the first 12 blocks
MAX_LINES = 8  # variants drawn per signal in the views PNG
PLOT_BINS = 1000
"""Bins of :func:`decimate` per plotted line: a PNG is some 800 pixels across (9 in at 90 dpi),
so 1000 bins of at most 4 points each keep every pixel column's extremes."""


@dataclass
class ReportOutput:
    """What a report gives back: a table for the summary (may be empty) and lines naming its files."""

    table: str = ""
    lines: list[str] = field(default_factory=list)


Report = Callable[..., "ReportOutput | None"]  # (system, res, out_dir, plots) -> ReportOutput | None
_REPORTS: dict[str, Report] = {}


def register_report(name: str, fn: Report) -> None:
    """Register ``fn(system, res, out_dir, plots)`` to run after every run; None when it does not apply.

    A report never raises for a run: what it cannot do it says in its returned lines.
    """
    _REPORTS[name] = fn


def signal_table(res, npz: str | Path, limit: int = 12) -> list[str]:
    """min, max and RMS of the first ``limit`` recorded signals (variant 0)."""
    lines = [f"  {'signal':32s} {'min':>11s} {'max':>11s} {'rms':>11s}"]
    shown = 0
    for name, arr in res.signals.items():
        if shown >= limit:
            lines.append(f"  ... {len(res.signals) - shown} more in {npz}")
            break
        a = arr[:, 0] if arr.ndim >= 2 else arr
        fin = a[np.isfinite(a)] if a.size else a
        if fin.size == 0:
            continue
        scale = max(1.0, float(np.max(np.abs(fin))))
        with np.errstate(all="ignore"):
            rms = float(np.sqrt(np.mean(np.square(fin / scale)))) * scale
        lines.append(f"  {name:32s} {fin.min():11.4g} {fin.max():11.4g} {rms:11.4g}")
        shown += 1
    return lines


def decimate(t: np.ndarray, y: np.ndarray, n_bins: int = PLOT_BINS) -> tuple[np.ndarray, np.ndarray]:
    """A copy of the line ``(t, y)`` to draw: at most ``4 n_bins`` points (plus one per bin holding a NaN).

    The samples are cut into ``n_bins`` runs of equal length (the last one shorter) and each run
    keeps its first, smallest, largest and last sample, in time order (M4): drawn at a width of
    at most ``n_bins`` pixels, the line covers the same pixels as the raw one, so a peak of one
    sample stays visible. A run holding a NaN (a stopped run's tail, a gap) keeps its first NaN
    as well, so the line breaks where the raw one does; NaNs are never a run's minimum or maximum.
    A line of at most ``4 n_bins`` samples comes back unchanged. ``y`` is one line, shape ``(T,)``.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(y)
    if n <= 4 * n_bins:
        return t, y
    size = -(-n // n_bins)  # samples per run: ceil, so at most n_bins runs
    runs = -(-n // size)
    pad = runs * size - n  # the last run padded with the last sample: never picked before it
    idx = np.arange(runs)[:, None] * size
    nan = np.isnan(y)
    lo = np.pad(np.where(nan, np.inf, y), (0, pad), mode="edge").reshape(runs, size)
    hi = np.pad(np.where(nan, -np.inf, y), (0, pad), mode="edge").reshape(runs, size)
    picks = [idx[:, 0], idx[:, 0] + np.argmin(lo, axis=1), idx[:, 0] + np.argmax(hi, axis=1)]
    picks.append(np.minimum(idx[:, 0] + size - 1, n - 1))
    if nan.any():
        picks.append(np.flatnonzero(nan))  # every NaN index, then keep the first per run below
        first = np.unique(picks[-1] // size, return_index=True)[1]
        picks[-1] = picks[-1][first]
    keep = np.unique(np.concatenate(picks))
    return t[keep], y[keep]


def plot_line(ax, t, y, **kw):
    """``ax.plot`` of the decimated line (:func:`decimate`): every PNG writer draws through this."""
    td, yd = decimate(t, y)
    return ax.plot(td, yd, **kw)


def save_figure(
    fig,
    title: str,
    path: Path,
    *,
    left: float = 1.0,
    right: float = 0.2,
    bottom: float = 0.5,
    top: float = 0.45,
    hgap: float = 0.15,
    wgap: float = 1.0,
) -> Path:
    """Title, lay out, write the PNG and free the figure.

    The margins and the gaps between panels are fixed, in inches (``left`` room for a tick label
    of some 8 characters and a one-line axis label; ``hgap`` for panels sharing their x axis, whose
    tick labels only the bottom one shows): ``tight_layout`` would measure every text by drawing
    the figure once more before the save draws it, 0.1-0.25 s of CPU per figure of a run here
    (``bench/warm_run.py``). The PNG is written with zlib level 1 (``compress_level``): some
    10 % larger, its encoding half the default level's time (fig9's views: 35 against 75 ms).
    """
    import matplotlib.pyplot as plt

    w, h = fig.get_size_inches()
    spec = fig.axes[0].get_subplotspec() if fig.axes else None
    rows, cols = spec.get_gridspec().get_geometry() if spec is not None else (1, 1)
    ax_h = max(0.1, (h - top - bottom - hgap * (rows - 1)) / rows)
    ax_w = max(0.1, (w - left - right - wgap * (cols - 1)) / cols)
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        bottom=bottom / h,
        top=1 - top / h,
        hspace=hgap / ax_h,
        wspace=wgap / ax_w,
    )
    fig.suptitle(title, fontsize=10, y=1 - 0.1 / h, va="top")
    fig.savefig(path, dpi=90, pil_kwargs={"compress_level": 1})
    plt.close(fig)
    return path


def _panels(system, res) -> list[tuple[str, list[str]]]:
    """(title, recorded signal names) per panel: the diagram's views, else one per block."""
    names = list(res.signals)
    if system.views:
        panels = []
        for view in system.views:
            members = []
            for pat in view.signals:
                for n in names:
                    known = system.names_of(system.resolve(n))
                    if n not in members and any(fnmatch.fnmatchcase(k, pat) for k in known):
                        members.append(n)
            panels.append((view.name, members))
        return panels
    by_block: dict[str, list[str]] = {}
    for n in names:
        by_block.setdefault(n.rsplit(".", 1)[0], []).append(n)
    return list(by_block.items())[:MAX_PANELS]


def write_views_png(system, res, out_dir: str | Path) -> Path | None:
    """``<out>/<name>_views.png``: every panel of the views stacked, variants as lines."""
    panels = [(t, m) for t, m in _panels(system, res) if m]
    if not panels or len(res.t) == 0:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.9 * len(panels) + 0.8), sharex=True, squeeze=False)
    for ax, (title, members) in zip(axes[:, 0], panels):
        for j, name in enumerate(members):
            a = np.asarray(res.signals[name], dtype=float)
            for vi in range(min(a.shape[1], MAX_LINES)):
                cols = a[:, vi].reshape(len(res.t), -1)
                for c in range(cols.shape[1]):
                    plot_line(
                        ax,
                        res.t,
                        cols[:, c],
                        color=f"C{j % 10}",
                        lw=0.8,
                        alpha=1.0 if vi == 0 else 0.5,
                        label=name if vi == 0 and c == 0 else None,
                    )
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    batch = f" (variants 0..{min(res.batch, MAX_LINES) - 1} of {res.batch})" if res.batch > 1 else ""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, f"{system.name}: {res.status}{batch}", out / f"{system.name}_views.png")


def after_run(system, res, out_dir: str | Path, npz: str | Path, plots: bool = True) -> tuple[str, list[str]]:
    """Run the generic report and every registered one: (the summary's table, lines naming files).

    Never raises: a report that fails is one line saying so.
    """
    from .block import registry

    registry()  # the block libraries' entry points register their reports
    table, lines = "", []
    if plots:
        try:
            png = write_views_png(system, res, out_dir)
            if png is not None:
                lines.append(f"plot: {png}")
        except Exception as e:  # noqa: BLE001 - a report must never end the run
            lines.append(f"views plot not written: {type(e).__name__}: {e}")
    for name, fn in _REPORTS.items():
        try:
            got = fn(system, res, out_dir, plots)
        except Exception as e:  # noqa: BLE001
            lines.append(f"report {name} failed: {type(e).__name__}: {e}")
            continue
        if got is not None:
            table = table or got.table
            lines.extend(got.lines)
    return table or "\n".join(signal_table(res, npz)), lines
