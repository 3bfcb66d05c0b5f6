"""Reports after a run: the framework's generic one, and the domain reports registered with it.

The generic report knows nothing of any domain: a table of the recorded signals (min, max, RMS of
variant 0) and, for any diagram, a PNG of its ``views:`` (one panel per view; without views one
panel per block). A block library adds its own report with :func:`register_report`; the
quarter-car measures of the paper are such a report (``blocks/quarter_car_report.py``). When a
domain report gives a table, the summary shows it instead of the signal table.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["ReportOutput", "register_report", "after_run", "signal_table", "write_views_png", "save_figure"]

MAX_PANELS = 12  # panels of the views PNG without views: (up to) the first 12 blocks
MAX_LINES = 8  # variants drawn per signal in the views PNG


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


def save_figure(fig, title: str, path: Path) -> Path:
    """Title, lay out, write the PNG and free the figure."""
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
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
                label = name if vi == 0 else None
                ax.plot(
                    res.t,
                    a[:, vi].reshape(len(res.t), -1),
                    color=f"C{j % 10}",
                    lw=0.8,
                    alpha=1.0 if vi == 0 else 0.5,
                    label=label,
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
