"""Reports after a run: the framework's generic one, and the domain reports registered with it.

The generic report knows nothing of any domain: a table of the recorded signals (min, max, RMS;
in a sweep one row per variant, labelled by its parameters: ``k.k=10``) and, for any diagram, a
PNG of its ``views:`` (one panel per view; without views one panel per block; a sweep's variants
in colours of viridis, named in a legend, or a colour bar of the swept value when there are many).
:func:`variant_labels` and :func:`variant_colors` are also the recording's (its series names and
colours), so the PNG and the rerun views show a variant under the same name in the same colour. A block library adds its own report with :func:`register_report`; the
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
    "signal_rows",
    "variant_labels",
    "variant_colors",
    "drawn_variants",
    "viridis",
    "views_figure",
    "write_views_png",
    "save_figure",
    "decimate",
    "plot_line",
]

MAX_PANELS = 12  # panels of the views PNG without views: (up to) the first 12 blocks
MAX_LINES = 20  # variants drawn per signal in the views PNG (an even spread of a larger batch)
LEGEND_MAX = 10  # a batch of up to this many variants is named in a legend; a larger one gets a colour bar
TABLE_ROWS = 20  # rows of a batch's signal table (a screenful); the rest is one line saying so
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


# ---------------------------------------------------------------------------------------------
# A sweep's variants: their names and colours (the PNG's and the recording's)
# ---------------------------------------------------------------------------------------------

_VIRIDIS = (  # matplotlib's viridis at 33 of its 256 entries (0, 8, ..., 255): within 2/255 of it
    (68, 1, 84), (71, 13, 96), (72, 24, 106), (72, 35, 116), (71, 45, 123), (69, 55, 129),
    (66, 64, 134), (62, 73, 137), (59, 82, 139), (55, 91, 141), (51, 99, 141), (47, 107, 142),
    (44, 114, 142), (41, 122, 142), (38, 130, 142), (35, 137, 142), (33, 145, 140), (31, 151, 139),
    (31, 159, 136), (33, 166, 133), (39, 173, 129), (49, 181, 123), (61, 188, 116), (76, 194, 108),
    (92, 200, 99), (110, 206, 88), (129, 211, 77), (149, 216, 64), (170, 220, 50), (192, 223, 37),
    (213, 226, 26), (234, 229, 26), (253, 231, 37),
)  # fmt: skip
VIRIDIS_TOP = 0.9
"""The part of viridis the variants use (0 .. 0.9): its last tenth is too pale on white."""


def viridis(x: float) -> tuple[int, int, int]:
    """viridis at ``x`` in [0, 1] (clipped) as 8-bit RGB, interpolated from :data:`_VIRIDIS`."""
    pos = np.round(np.linspace(0, 255, len(_VIRIDIS))) / 255
    a = np.asarray(_VIRIDIS, dtype=float)
    x = min(max(float(x), 0.0), 1.0)
    return tuple(int(round(float(np.interp(x, pos, a[:, c])))) for c in range(3))


def _fmt(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return str(v)
    return f"{float(v):.6g}" if isinstance(v, (float, np.floating)) else str(int(v))


def _swept_keys(variants: list[dict]) -> list[str]:
    """The parameters that differ between the variants (all of them when none does)."""
    keys: list[str] = []
    for v in variants:
        keys.extend(k for k in v if k not in keys)
    varying = [k for k in keys if len({repr(v.get(k)) for v in variants}) > 1]
    return varying or keys


def variant_labels(variants: list[dict], seeds: list[int] | None = None) -> list[str]:
    """One label per variant, from what differs between them: ``k.k=10``, ``k.k=10 c.k=0.8``,
    ``seed 5`` (a seed sweep); ``v3`` when nothing does. Unique: a repeated label gets ``(v3)``."""
    keys = _swept_keys(variants)
    seeds = list(seeds or [])
    by_seed = len(set(seeds)) > 1
    labels = []
    for i, v in enumerate(variants):
        parts = [f"{k}={_fmt(v[k])}" for k in keys if k in v]
        if by_seed and i < len(seeds):
            parts.append(f"seed {seeds[i]}")
        labels.append(" ".join(parts) or f"v{i}")
    seen: dict[str, int] = {}
    for lab in labels:
        seen[lab] = seen.get(lab, 0) + 1
    return [lab if seen[lab] == 1 else f"{lab} (v{i})" for i, lab in enumerate(labels)]


def swept_scalar(variants: list[dict]) -> tuple[str, list[float]] | None:
    """(name, value per variant) when the variants differ in exactly one numeric parameter."""
    keys = [k for k in _swept_keys(variants) if len({repr(v.get(k)) for v in variants}) > 1]
    if len(keys) != 1:
        return None
    vals = [v.get(keys[0]) for v in variants]
    if not all(
        isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in vals
    ):
        return None
    return keys[0], [float(x) for x in vals]


def _positions(variants: list[dict]) -> list[float]:
    """Each variant's place on the colour map, in [0, 1]: the rank of its swept value (a batch
    of up to :data:`LEGEND_MAX`), the value itself scaled to its range (a larger batch with one
    numeric swept parameter: what the colour bar shows), else its index."""
    n = len(variants)
    if n <= 1:
        return [0.0] * n
    one = swept_scalar(variants)
    if one is None:
        return [i / (n - 1) for i in range(n)]
    vals = np.asarray(one[1])
    if n <= LEGEND_MAX:
        ranks = np.unique(vals, return_inverse=True)[1]
        top = max(int(ranks.max()), 1)
        return [float(r) / top for r in ranks]
    lo, hi = float(vals.min()), float(vals.max())
    return [float((x - lo) / (hi - lo)) if hi > lo else 0.5 for x in vals]


def variant_colors(variants: list[dict], indices: list[int] | None = None) -> list[tuple[int, int, int]]:
    """8-bit RGB of the variants ``indices`` (default: all) from viridis (see :func:`_positions`)."""
    pos = _positions(variants)
    idx = range(len(variants)) if indices is None else indices
    return [viridis(VIRIDIS_TOP * pos[i]) for i in idx]


def drawn_variants(batch: int, limit: int = MAX_LINES) -> list[int]:
    """The variants a PNG draws: all of a batch of up to ``limit``, else an even spread."""
    if batch <= limit:
        return list(range(batch))
    return sorted({int(round(x)) for x in np.linspace(0, batch - 1, limit)})


# ---------------------------------------------------------------------------------------------
# The signal table
# ---------------------------------------------------------------------------------------------


def signal_rows(res, names: list[str] | None = None):
    """(signal, variant, min, max, RMS) over the finite samples of each signal (default: every
    one) and variant, in that order (a vector signal: over all its components); min, max and RMS
    are None for a variant without a finite sample. A generator: a table stops where it is full."""
    for name in res.signals if names is None else names:
        a = np.asarray(res.signals[name])
        cols = a.reshape(a.shape[0], 1) if a.ndim < 2 else a
        for vi in range(cols.shape[1]):
            col = np.asarray(cols[:, vi], dtype=float).ravel()
            fin = col[np.isfinite(col)]
            if fin.size == 0:
                yield name, vi, None, None, None
                continue
            scale = max(1.0, float(np.max(np.abs(fin))))
            with np.errstate(all="ignore"):
                rms = float(np.sqrt(np.mean(np.square(fin / scale)))) * scale
            yield name, vi, float(fin.min()), float(fin.max()), rms


def signal_table(res, npz: str | Path, limit: int = 12, max_rows: int = TABLE_ROWS, system=None) -> list[str]:
    """min, max and RMS of the first ``limit`` recorded signals (variant 0 of a run).

    In a batch, one row per variant labelled by its parameters (:func:`variant_labels`), whole
    signals (the views' first when ``system`` is given) while they fit in ``max_rows`` rows (the
    first signal's first ``max_rows`` variants when it alone does not), then one line naming the
    signals left out.
    """
    if res.batch <= 1:
        lines = [f"  {'signal':32s} {'min':>11s} {'max':>11s} {'rms':>11s}"]
        shown = 0
        for name in res.signals:
            if shown >= limit:
                lines.append(f"  ... {len(res.signals) - shown} more in {npz}")
                break
            _, _, lo, hi, rms = next(signal_rows(res, [name]))
            if lo is None:
                continue
            lines.append(f"  {name:32s} {lo:11.4g} {hi:11.4g} {rms:11.4g}")
            shown += 1
        return lines
    labels = variant_labels(res.variants, res.seeds)
    width = min(max(len("variant"), *(len(lab) for lab in labels)), 32)
    lines = [f"  {'signal':24s} {'variant':{width}s} {'min':>11s} {'max':>11s} {'rms':>11s}"]
    order = list(res.signals)
    if system is not None and system.views:  # the signals of the views first, in their order
        first = [n for _title, members in _panels(system, res) for n in members]
        order = list(dict.fromkeys(first + order))
    shown: list[str] = []
    for name in order:
        if len(shown) * res.batch + res.batch > max_rows and shown:
            break  # whole signals only, once one is shown
        for k, (_n, vi, lo, hi, rms) in enumerate(signal_rows(res, [name])):
            if k >= max_rows:
                lines.append(f"  ... {res.batch - k} more variants of {name}")
                break
            nums = "no finite value" if lo is None else f"{lo:11.4g} {hi:11.4g} {rms:11.4g}"
            lines.append(f"  {name if k == 0 else '':24s} {labels[vi]:{width}s} {nums}")
        shown.append(name)
    rest = [n for n in order if n not in shown]
    if rest:
        more = ", ".join(rest[:6]) + (f" and {len(rest) - 6} more" if len(rest) > 6 else "")
        lines.append(f"  ... {more}: in {npz}")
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
    full = (runs - 1) * size  # the runs of ``size`` samples; the last one holds the rest
    nan = np.isnan(y)
    has_nan = bool(nan.any())
    lo = np.where(nan, np.inf, y) if has_nan else y  # (no copies of a line without NaN)
    hi = np.where(nan, -np.inf, y) if has_nan else y
    start = np.arange(runs) * size
    low, high = np.empty(runs, dtype=np.intp), np.empty(runs, dtype=np.intp)
    low[:-1] = lo[:full].reshape(runs - 1, size).argmin(axis=1)
    high[:-1] = hi[:full].reshape(runs - 1, size).argmax(axis=1)
    low[-1], high[-1] = lo[full:].argmin(), hi[full:].argmax()
    picks = [start, start + low, start + high, np.minimum(start + size - 1, n - 1)]
    if has_nan:  # every NaN index, then the first per run
        at = np.flatnonzero(nan)
        picks.append(at[np.unique(at // size, return_index=True)[1]])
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


STYLES = ("-", "--", ":", "-.")  # in a batch, the signals of one panel (the colour is the variant's)


def views_figure(system, res):
    """The views PNG's figure and title (None when there is nothing to draw), not yet saved.

    One run: each panel's signals in tab10, named in its legend. A batch: the variants of
    :func:`drawn_variants` in their :func:`variant_colors`, a panel's signals told apart by
    their line style (named in the panel's legend); a batch of up to :data:`LEGEND_MAX` variants
    is named in the top panel's legend by :func:`variant_labels`, a larger one gets a colour bar on the right: of the swept
    value when the variants differ in one numeric parameter, else of the variant index.
    """
    panels = [(t, m) for t, m in _panels(system, res) if m]
    if not panels or len(res.t) == 0:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    batch = res.batch > 1
    drawn = drawn_variants(res.batch) if batch else [0]
    labels = variant_labels(res.variants, res.seeds) if batch else []
    colors = [tuple(c / 255 for c in rgb) for rgb in variant_colors(res.variants, drawn)] if batch else []
    legend_variants = batch and res.batch <= LEGEND_MAX
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.9 * len(panels) + 0.8), sharex=True, squeeze=False)
    for row, (ax, (title, members)) in enumerate(zip(axes[:, 0], panels)):
        handles = []
        for j, name in enumerate(members):
            a = np.asarray(res.signals[name], dtype=float)
            for k, vi in enumerate(drawn):
                cols = a[:, vi].reshape(len(res.t), -1)
                for c in range(cols.shape[1]):
                    if batch:
                        kw = {"color": colors[k], "ls": STYLES[j % len(STYLES)], "lw": 0.9}
                    else:
                        kw = {"color": f"C{j % 10}", "lw": 0.8, "label": name if c == 0 else None}
                    plot_line(ax, res.t, cols[:, c], **kw)
            if batch and len(members) > 1:
                handles.append(Line2D([], [], color="0.2", ls=STYLES[j % len(STYLES)], lw=0.9, label=name))
        if legend_variants and row == 0:  # the variants once, in the top panel
            handles += [
                Line2D([], [], color=colors[k], lw=1.5, label=labels[vi]) for k, vi in enumerate(drawn)
            ]
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        if handles:
            ax.legend(handles=handles, loc="upper right", fontsize=7, ncol=1 if len(handles) <= 5 else 2)
        elif not batch:
            ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    if batch and not legend_variants:
        _colour_bar(fig, res)
    if batch:
        keys = ", ".join(_swept_keys(res.variants)) or "seed"
        n = f"{len(drawn)} of {res.batch}" if len(drawn) < res.batch else f"{res.batch}"
        note = f" ({n} variants: {keys})"
    else:
        note = ""
    return fig, f"{system.name}: {res.status}{note}"


COLOUR_BAR_MARGIN = 1.4  # inches on the right of a views PNG with a colour bar


def _colour_bar(fig, res) -> None:
    """A colour bar right of the panels: the swept value (one numeric parameter) or the index."""
    import matplotlib as mpl

    one = swept_scalar(res.variants)
    if one is not None:
        label, lo, hi = one[0], min(one[1]), max(one[1])
    else:
        label, lo, hi = "variant", 0.0, float(res.batch - 1)
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    cmap = mpl.colors.ListedColormap(
        [tuple(c / 255 for c in viridis(VIRIDIS_TOP * x)) for x in np.linspace(0, 1, 256)]
    )
    w, h = fig.get_size_inches()
    cax = fig.add_axes(
        [1 - (COLOUR_BAR_MARGIN - 0.25) / w, 0.5 / h, 0.15 / w, 1 - 0.95 / h], label="colour bar"
    )
    fig.colorbar(mpl.cm.ScalarMappable(norm=mpl.colors.Normalize(lo, hi), cmap=cmap), cax=cax, label=label)


def write_views_png(system, res, out_dir: str | Path) -> Path | None:
    """``<out>/<name>_views.png``: every panel of the views stacked (:func:`views_figure`)."""
    got = views_figure(system, res)
    if got is None:
        return None
    fig, title = got
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    right = COLOUR_BAR_MARGIN if res.batch > LEGEND_MAX else 0.2
    return save_figure(fig, title, out / f"{system.name}_views.png", right=right)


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
    return table or "\n".join(signal_table(res, npz, system=system)), lines
