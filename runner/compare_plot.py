"""The overlay of ``blockrun compare``: one rerun recording and one PNG, the runs on top of each other.

Both are laid out as the diagram's ``views:`` (as :mod:`runner.recording.writer` lays out a
run's recording and :func:`runner.report.write_views_png` its PNG), one panel per view, each
holding its signals from every run; without views, one panel per block. A run has one colour
(matplotlib's tab10, :data:`runner.recording.PALETTE`), its series are named
``<signal> <label>`` (the label says what differs: ``k.k=40``, ``seed 3``, or the folder name).

Recording layout: ``/runs/<key>/<block path>/<port>`` per signal of each run (``key``: the
label as a plain word), on the timelines ``sim_time`` (duration) and ``step`` (the run's own
steps); ``/blockrun/compare``: the report as text.
"""

from __future__ import annotations

import fnmatch
import uuid
from pathlib import Path

import numpy as np

__all__ = ["panels", "entity_of", "overlay_figure", "write_overlay_png", "write_overlay_rrd"]

RUNS_ROOT = "runs"
STYLES = ("-", "--", ":", "-.")
"""Line styles of a panel's signals (the colour is the run's)."""


def panels(runs) -> list[tuple[str, list[str]]]:
    """(name, public signal names) per panel: the diagram's views, else one per block.

    The views are the first run's that has them (from its recording's or diagram file's YAML); a
    pattern matches a signal by any of its names, as in a run's own recording.
    """
    views = next((r.views for r in runs if r.views), None)
    names = list(dict.fromkeys(n for r in runs for n in r.signals))
    known = {n: list(dict.fromkeys(a for r in runs for a in r.names.get(n, [n]))) for n in names}
    if views:
        out = []
        for title, patterns in views:
            members: list[str] = []
            for pat in patterns:
                for n in names:
                    if n not in members and any(fnmatch.fnmatchcase(k, pat) for k in known[n]):
                        members.append(n)
            out.append((title, members))
        return out
    by_block: dict[str, list[str]] = {}
    for n in names:
        by_block.setdefault(n.rsplit(".", 1)[0], []).append(n)
    return list(by_block.items())


def entity_of(run, name: str) -> str:
    """``/runs/<key>/ctrl/alpha`` for signal ``ctrl.alpha`` of ``run``."""
    from .recording.writer import entity_path  # noqa: PLC0415

    block, _, port = name.rpartition(".")
    return f"/{RUNS_ROOT}/{run.key}" + entity_path(block or port, port if block else "y")


def _series_names(run, name: str, width: int) -> list[str]:
    if width == 1:
        return [f"{name} {run.label}"]
    return [f"{name}[{j}] {run.label}" for j in range(width)]


def _blueprint(runs, rrb):
    views = []
    for title, members in panels(runs):
        contents = [entity_of(r, n) for n in members for r in runs if n in r.signals]
        views.append(rrb.TimeSeriesView(name=title, origin="/", contents=contents))
    body = rrb.Vertical(*views, name="overlay") if views else rrb.Vertical(name="overlay")
    doc = rrb.TextDocumentView(origin="/blockrun/compare", name="comparison")
    return rrb.Blueprint(
        rrb.Tabs(body, doc, active_tab=0),
        rrb.TimePanel(state="expanded", timeline="sim_time"),
        rrb.SelectionPanel(state="collapsed"),
    )


def write_overlay_rrd(runs, rep, path: str | Path) -> Path:
    """Every run's signals under ``/runs/<key>/...`` and the overlay blueprint, into ``path``."""
    import rerun as rr  # noqa: PLC0415
    import rerun.blueprint as rrb  # noqa: PLC0415

    from .compare import format_report  # noqa: PLC0415
    from .recording.writer import PALETTE  # noqa: PLC0415

    path = Path(path)
    rec = rr.RecordingStream("blockrun", recording_id=str(uuid.uuid4()))
    rec.save(str(path), default_blueprint=_blueprint(runs, rrb))
    try:
        rec.send_recording_name("compare " + " vs ".join(r.label for r in runs))
        text = format_report({**rep, "files": {}, "warnings": []})
        rec.log("blockrun/compare", rr.TextDocument(text, media_type=rr.MediaType.TEXT), static=True)
        for i, r in enumerate(runs):
            color = PALETTE[i % len(PALETTE)]
            steps = r.steps if r.steps is not None and len(r.steps) == len(r.t) else np.arange(len(r.t))
            steps = np.asarray(steps, dtype=np.int64)
            ns = np.rint(r.t * 1e9).astype("timedelta64[ns]")
            idx = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=ns)]
            for name, a in r.signals.items():
                vals = np.asarray(a, dtype=float)
                width = 1 if vals.ndim == 1 else int(np.prod(vals.shape[1:]))
                ent = entity_of(r, name)
                rec.log(
                    ent,
                    rr.SeriesLines(names=_series_names(r, name, width), colors=[color] * width),
                    static=True,
                )
                rec.send_columns(
                    ent,
                    indexes=idx,
                    columns=rr.Scalars.columns(
                        scalars=vals if width == 1 else vals.reshape(len(vals), width)
                    ),
                )
        rec.flush()
    finally:
        rec.disconnect()
    if not path.is_file() or path.stat().st_size == 0:
        raise OSError(f"{path} is missing or empty after writing")
    return path


def overlay_figure(runs, max_panels: int = 12):
    """The overlay as a matplotlib figure (Agg): one panel per view, every run's lines, a legend each."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from .report import plot_line  # noqa: PLC0415

    ps = [(t, m) for t, m in panels(runs) if m][:max_panels]
    if not ps:
        ps = [("(no signal)", [])]
    fig, axes = plt.subplots(len(ps), 1, figsize=(9, 1.9 * len(ps) + 0.8), sharex=True, squeeze=False)
    for ax, (title, members) in zip(axes[:, 0], ps):
        for j, name in enumerate(members):
            for i, r in enumerate(runs):
                if name not in r.signals:
                    continue
                a = np.asarray(r.signals[name], dtype=float).reshape(len(r.t), -1)
                labels = _series_names(r, name, a.shape[1])
                for c in range(a.shape[1]):
                    plot_line(
                        ax,
                        r.t,
                        a[:, c],
                        color=f"C{i % 10}",
                        ls=STYLES[(j + c) % len(STYLES)],
                        lw=0.8,
                        label=labels[c],
                    )
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        if members:
            ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    return fig


def write_overlay_png(runs, path: str | Path) -> Path:
    """``path``: :func:`overlay_figure`, titled with the runs' labels (:func:`runner.report.save_figure`)."""
    from .report import save_figure  # noqa: PLC0415

    fig = overlay_figure(runs)
    return save_figure(fig, "compare: " + " vs ".join(r.label for r in runs), Path(path))
