"""The recorder: the engine's result rows sent to a rerun ``.rrd`` file (and a viewer) as columns.

The engine hands the recorder the preallocated result arrays and tells it which rows are final;
the recorder sends those rows with ``send_columns`` (never one call per sample), in chunks while a
long run goes on. Every recorded signal is an entity under its public name (``ctrl.alpha`` is
``/ctrl/alpha``), its legend that name; the diagram, its parameters and sources travel along.

A run's identity is in the recording itself: its name says the diagram and what differs from it
(``fig9 ctrl.b0=0.028``, ``fig9 seed 3``, plain ``fig9``: :func:`recording_name`), its
application id is the diagram's (``blockrun-fig9``: :func:`application_id`; the viewer keeps one
blueprint per application id), and the ``--set`` overrides, the parameters of every recorded
variant, the seeds and the run's status are recording properties (``/__properties/...``), which
rerun's catalog can query (``blockrun view --catalog DIR``). In a sweep each variant's series is
named by its parameters (``x.y k.k=10``) and coloured from viridis, as in the views PNG
(:func:`runner.report.variant_labels`, :func:`runner.report.variant_colors`).
"""

from __future__ import annotations

import atexit
import errno
import fnmatch
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..diagram import System
from ..jsonutil import json_default
from .config import RecordingConfig, pick_variants, recording_config, row_stride
from .viewer import _Proc, start_viewer

__all__ = [
    "NullRecorder",
    "RerunRecorder",
    "make_recorder",
    "entity_path",
    "recording_name",
    "application_id",
    "PALETTE",
    "META_ROOT",
]

META_ROOT = "blockrun"
PALETTE = (  # matplotlib's tab10, in its order: the same colours as blockrun's PNG plots
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)


# Helpers
# ---------------------------------------------------------------------------------------------


def entity_path(block: str, port: str, variant: int | None = None, digits: int = 1) -> str:
    """``"ctrl.eso", "z3"`` -> ``"/ctrl/eso/z3"``; with a variant: ``"/v03/ctrl/eso/z3"``."""
    parts = block.split(".") + [port]
    if variant is not None:
        parts.insert(0, f"v{variant:0{digits}d}")
    return "/" + "/".join(_escape(p) for p in parts)


def _escape(part: str) -> str:
    if part.replace("_", "a").replace("-", "a").isalnum():
        return part
    import rerun as rr  # noqa: PLC0415

    return rr.escape_entity_path_part(part)


def _safe_name(name: str) -> str:
    out = "".join(c if (c.isalnum() or c in "-_.") else "_" for c in name).strip(".")
    return out or "recording"


def _value_text(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def recording_name(system: System) -> str:
    """The diagram's name and what this run changes in it: every ``--set`` (``ctrl.b0=0.028``),
    then a seed, end time or step given otherwise (``seed 3``, ``t_end 2``, ``dt 0.0005``)."""
    parts = [system.name]
    parts += [f"{k}={_value_text(v)}" for k, v in system.sets.items()]
    spec_sim = getattr(system.spec, "sim", None)
    if spec_sim is not None:
        for key, word in (("seed", "seed"), ("t_end", "t_end"), ("dt", "dt")):
            value = getattr(system.sim, key)
            if f"sim.{key}" not in system.sets and value != getattr(spec_sim, key):
                parts.append(f"{word} {_value_text(value)}")
    return " ".join(parts)


def application_id(system: System) -> str:
    """``blockrun-<diagram name>``: one per diagram, so the viewer keeps a blueprint per diagram.

    rerun (0.41 to 0.47) takes letters, digits, ``-`` and ``_`` (an id with any other character, such as
    ``blockrun/fig9``, is replaced by a hashed one and warned about), so others become ``_``."""
    return "blockrun-" + "".join(
        c if (c.isascii() and c.isalnum()) or c in "-_" else "_" for c in system.name
    )


def property_value(v: Any) -> Any:
    """A property value the catalog can compare across runs: a number as a float (so that
    ``k.k=20`` and ``k.k=20.0`` meet in one column), a bool or string as it is, else its text."""
    if isinstance(v, bool) or isinstance(v, str):
        return v
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return str(v)


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    msg = str(e).strip() or type(e).__name__
    return msg.splitlines()[0]


# ---------------------------------------------------------------------------------------------
# Recorders
# ---------------------------------------------------------------------------------------------


class NullRecorder:
    """Records nothing and imports nothing: what ``recording: {enabled: false}`` gives."""

    path = None
    address = None
    error = None
    warnings: list[str] = []

    def begin(self, comp, R) -> None:
        pass

    def write(self, lo: int, hi: int) -> None:
        pass

    def end(self, res, rows_sent: int) -> None:
        pass

    def wait(self) -> None:
        pass

    def close(self) -> None:
        pass


@dataclass
class _Series:
    rec_index: int  # index into comp.records / R
    name: str  # the public name (ctrl.alpha), also the entity path and the legend
    block: str
    port: str
    variant: int | None  # None: single scenario (no variant subtree)
    column: int  # batch column in R (0 on the scalar path)
    entity: str
    unit: str | None
    width: int


class RerunRecorder:
    """Writes ``<out>/<name>.rrd``; ``mode="spawn"`` also streams to a native viewer,
    ``mode="serve"`` to a web viewer on 127.0.0.1 (:attr:`address`).

    Never raises out of :meth:`begin`, :meth:`write` or :meth:`end`: a recording that cannot be
    written sets :attr:`error` (what failed and why), stops, and leaves the run alone.
    Problems with a viewer only add to :attr:`warnings` (printed to stderr as they happen
    when ``print_warnings``): the file is still written.
    """

    def __init__(
        self,
        system: System,
        out_dir: str | Path,
        mode: str = "file",
        config: RecordingConfig | None = None,
        print_warnings: bool = True,
        background: bool = False,
    ):
        if mode not in ("file", "spawn", "serve"):
            raise ValueError(f"unknown recording mode {mode!r} (file, spawn, serve)")
        self.background = background and mode == "file"
        if not self.background:
            import rerun  # noqa: F401, PLC0415 - imported here so that a run's timing excludes it
            import rerun.blueprint  # noqa: F401, PLC0415
        elif importlib.util.find_spec("rerun") is None:  # the same error as the import's, early
            raise ModuleNotFoundError("No module named 'rerun'", name="rerun")

        self.system = system
        self.mode = mode
        self.config = config if config is not None else recording_config(system)
        self.out_dir = Path(out_dir)
        self.path: Path | None = self.out_dir / f"{_safe_name(system.name)}.rrd"
        self.address: str | None = None
        self.error: str | None = None
        self.disk_error: OSError | None = None  # the file's device is full: the run's save fails
        self.warnings: list[str] = []
        self.print_warnings = print_warnings
        self.series: list[_Series] = []
        self.variants: list[int] = []
        self.stride = 1
        self._send_rows = self.config.chunk_rows
        self.rows_recorded = 0
        self._rec = None
        self._proc: _Proc | None = None
        self._R: list[np.ndarray] | None = None
        self._comp = None
        self._next = 0  # first result row not yet sent (a multiple of the stride)
        self._last_send = 0.0
        self._created = False
        self._setup: threading.Thread | None = None  # the set-up running beside a compiled loop

    # -- the engine's interface -------------------------------------------------------------
    def begin(self, comp, R) -> None:
        """Set the recording up: import rerun, open the file, send the layout and the documents.

        With ``background`` and a loop that runs without the GIL (the numba backend runs its
        chunks in a worker thread), this runs in a thread of its own while the first chunks
        run: :meth:`write` leaves the finished rows in ``R`` until it is done, the next
        :meth:`write` (or :meth:`end`) sends them, so the recording holds the same rows in the
        same order. Under the Python backend, whose loop holds the GIL, it runs here.
        """
        if self.background and getattr(comp, "backend", None) == "numba":
            self._setup = threading.Thread(
                target=self._begin_or_fail, args=(comp, R), name="blockrun-recorder-setup", daemon=True
            )
            self._setup.start()
            return
        self._begin_or_fail(comp, R)

    def _begin_or_fail(self, comp, R) -> None:
        try:
            self._begin(comp, R)
        except Exception as e:  # noqa: BLE001 - a recording never stops a run
            self._fail(e)

    def _set_up(self, wait: bool) -> bool:
        """True once the set-up is done (``wait``: after waiting for it)."""
        t = self._setup
        if t is None:
            return True
        if not wait and t.is_alive():
            return False
        t.join()
        self._setup = None
        return True

    def write(self, lo: int, hi: int) -> None:
        if not self._set_up(wait=False) or self._rec is None:
            return  # rows stay in R: the first write after the set-up sends them
        try:
            pending = (hi - self._next + self.stride - 1) // self.stride
            live = self._proc is not None and time.perf_counter() - self._last_send > 1.0
            if pending >= self._send_rows or (live and pending > 0):
                self._send(hi)
        except Exception as e:  # noqa: BLE001
            self._fail(e)

    def end(self, res, rows_sent: int) -> None:
        self._set_up(wait=True)
        if self._rec is None:
            return
        try:
            self._send(len(res.t))
            self._log_run(res)
            self._rec.flush()
            self._rec.disconnect()
            self._rec = None
            if not self.path.is_file() or self.path.stat().st_size == 0:
                raise OSError(f"{self.path} is missing or empty after the run")
        except Exception as e:  # noqa: BLE001
            self._fail(e)

    def wait(self) -> None:
        """``serve``: keep the web viewer up until Ctrl-C; otherwise return at once."""
        p = self._proc
        if p is None or p.kind != "serve" or p.popen.poll() is not None:
            return
        print(f"serving the web viewer at {self.address} (Ctrl-C to stop)", file=sys.stderr, flush=True)
        try:
            while p.popen.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def close(self) -> None:
        """Stop the web-viewer server (a spawned native viewer stays open) and release the stream."""
        self._set_up(wait=True)
        if self._rec is not None:
            try:
                self._rec.disconnect()
            except Exception:  # noqa: BLE001
                pass
            self._rec = None
        p, self._proc = self._proc, None
        if p is not None and p.kind == "serve" and p.popen.poll() is None:
            p.popen.terminate()
            try:
                p.popen.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait(timeout=5)

    # -- internals ----------------------------------------------------------------------------
    # where the user finds the file after the run (the CLI writes into a staging folder first)
    shown_dir: Path | None = None

    def _warn(self, msg: str) -> None:
        if self.shown_dir is not None:
            msg = msg.replace(str(self.out_dir), str(self.shown_dir))
        self.warnings.append(msg)
        if self.print_warnings:
            print(f"warning: {msg}", file=sys.stderr, flush=True)

    def _fail(self, e: BaseException) -> None:
        reason = _reason(e)
        if "shut down prematurely" in reason or "Failed to write" in reason:
            reason = self._probe_disk(reason)
        self.error = f"cannot write {self.path}: {reason}"
        rec, self._rec = self._rec, None
        if rec is not None:
            try:
                rec.disconnect()
            except Exception:  # noqa: BLE001
                pass
        if self._proc is not None and self._proc.kind == "serve":  # nothing left to serve
            self.close()
            self.address = None
        # a truncated file is worse than none (rerun cannot load it whole)
        try:
            if self._created and self.path is not None and self.path.is_file() and not self.path.is_symlink():
                self.path.unlink()
                self.error += " (partial file removed)"
        except OSError:
            pass

    def _probe_disk(self, reason: str) -> str:
        """The file writer died: find out why with a write of our own next to the file."""
        try:
            with tempfile.TemporaryFile(dir=self.path.parent) as f:
                f.write(b"\0" * 65536)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            if e.errno in (errno.ENOSPC, errno.EDQUOT):
                self.disk_error = OSError(e.errno, os.strerror(e.errno), str(self.path))
            return e.strerror or reason
        return reason

    def _begin(self, comp, R) -> None:
        import rerun as rr  # noqa: PLC0415

        system, cfg = self.system, self.config
        self._comp, self._R = comp, R
        B = comp.B
        batch = system.batch > 1
        self.variants = pick_variants(system.batch, cfg)
        digits = len(str(max(system.batch - 1, 0)))
        records = [(i, r) for i, r in enumerate(comp.records) if self._selected(r.name)]
        if not records:
            self._warn("recording.signals selects none of the recorded signals: the recording has no series")
        for i, r in records:
            q = system.blocks[r.block].port(r.port)
            for v in self.variants if batch else [None]:
                self.series.append(
                    _Series(
                        i,
                        r.name,
                        r.block,
                        r.port,
                        v,
                        0 if v is None else v,
                        entity_path(*r.name.rsplit(".", 1), v, digits),
                        q.unit if q is not None else None,
                        q.width if q is not None else 1,
                    )
                )
        rows = comp.N // comp.L + 1
        per_row = sum(s.width for s in self.series)
        self.stride = row_stride(cfg, comp.L * system.sim.dt, rows, per_row)
        # rows per send: the configured chunk, but at least ~8 sends over the run, so that a
        # compiled loop's rows go out while its next chunks run rather than all at the end
        self._send_rows = max(1, min(cfg.chunk_rows, -(-rows // (8 * self.stride))))
        if not comp.scalar and B != system.batch:  # pragma: no cover - engine invariant
            raise RuntimeError("batch size mismatch between the compiled system and the diagram")

        # where it goes
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OSError(e.errno, f"cannot create the folder {self.out_dir} ({e.strerror})") from None
        if self.path.is_dir():
            raise IsADirectoryError(21, "Is a directory (a folder is where the file should go)")
        blueprint = self._blueprint(rr)
        rec = rr.RecordingStream(application_id(system), recording_id=str(uuid.uuid4()))
        grpc = None
        if self.mode in ("spawn", "serve"):
            grpc = self._start_viewer()
        self._created = True  # from here on a failure may leave a partial file of ours
        if grpc is not None:
            rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(grpc), default_blueprint=blueprint)
        else:
            rec.save(str(self.path), default_blueprint=blueprint)
        self._rec = rec
        rec.send_recording_name(recording_name(system))
        self._log_static(rr)
        self._last_send = time.perf_counter()

    def _selected(self, name: str) -> bool:
        pats = self.config.signals
        if pats is None:
            return True
        names = self.system.names_of(self.system.resolve(name))
        return any(fnmatch.fnmatchcase(n, p) for p in pats for n in names)

    def _send(self, hi: int) -> None:
        import rerun as rr  # noqa: PLC0415

        if hi <= self._next or not self.series:
            self._next = max(self._next, -(-hi // self.stride) * self.stride)
            return
        rows = np.arange(self._next, hi, self.stride, dtype=np.int64)
        self._next = int(rows[-1]) + self.stride
        comp = self._comp
        steps = rows * comp.L
        t = steps * self.system.sim.dt  # the engine's formula for Results.t
        ns = np.rint(t * 1e9).astype("timedelta64[ns]")  # to the nearest ns (rerun would truncate)
        idx = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=ns)]
        rec = self._rec
        for s in self.series:
            a = self._R[s.rec_index]
            vals = a[rows] if comp.scalar else a[rows, s.column]
            rec.send_columns(s.entity, indexes=idx, columns=rr.Scalars.columns(scalars=vals))
        # no flush here: rerun's batcher and file writer run on their own threads, beside the
        # simulation; a write error surfaces at the next call or at the flush in end()
        self.rows_recorded += len(rows)
        self._last_send = time.perf_counter()

    # -- layout -----------------------------------------------------------------------------
    def _panels(self) -> list[tuple[str, list[_Series]]]:
        """(name, series) per panel: the diagram's views, else one panel per block."""
        system = self.system
        if system.views:
            panels = []
            for view in system.views:
                members: list[_Series] = []  # in the order of the view's patterns
                for pat in view.signals:
                    for s in self.series:
                        names = self.system.names_of(f"{s.block}.{s.port}")
                        if s not in members and any(fnmatch.fnmatchcase(n, pat) for n in names):
                            members.append(s)
                if not members:
                    self._warn(
                        f"view {view.name!r} shows no recorded signal (check log: and recording.signals)"
                    )
                panels.append((view.name, members))
            return panels
        by_block: dict[str, list[_Series]] = {}
        for s in self.series:
            by_block.setdefault(s.block, []).append(s)
        return list(by_block.items())

    def _blueprint(self, rr):
        import rerun.blueprint as rrb  # noqa: PLC0415

        panels = self._panels()
        self._colors(panels)
        views = [
            rrb.TimeSeriesView(name=name, origin="/", contents=[s.entity for s in members] or [])
            for name, members in panels
        ]
        if self.system.views:
            body = rrb.Vertical(*views, name="signals") if views else rrb.Vertical(name="signals")
        else:
            body = rrb.Grid(*views, name="signals") if views else rrb.Grid(name="signals")
        doc = rrb.TextDocumentView(origin=f"/{META_ROOT}/diagram", name="diagram")
        from ..draw import graph_view  # noqa: PLC0415

        return rrb.Blueprint(
            rrb.Tabs(body, graph_view(), doc, active_tab=0),
            rrb.TimePanel(state="expanded", timeline="sim_time"),
            rrb.SelectionPanel(state="collapsed"),
        )

    def _colors(self, panels) -> None:
        from ..report import variant_colors  # noqa: PLC0415 - the views PNG's colours

        self._color: dict[str, list[tuple[int, int, int]]] = {}
        batch = self.system.batch > 1
        by_variant = dict(zip(self.variants, variant_colors(self.system.variants, self.variants)))
        shown = {s.entity for _name, members in panels for s in members}
        rest = [s for s in self.series if s.entity not in shown]  # in no view: still styled
        for _name, members in panels + [("", rest)]:
            k = 0
            for s in members:
                if s.entity in self._color:
                    continue
                if batch:
                    self._color[s.entity] = [by_variant[s.variant]] * s.width
                else:
                    self._color[s.entity] = [PALETTE[(k + j) % len(PALETTE)] for j in range(s.width)]
                    k += s.width

    # -- self-description ---------------------------------------------------------------------
    def meta(self) -> dict[str, Any]:
        system = self.system
        comp = self._comp
        signals: dict[str, Any] = {}
        for s in self.series:
            d = signals.setdefault(
                s.name, {"block": s.block, "port": s.port, "unit": s.unit, "width": s.width, "entities": {}}
            )
            d["entities"][str(s.variant if s.variant is not None else 0)] = s.entity
        row_dt = comp.L * system.sim.dt
        return {
            "format": 1,
            "blockrun_version": __version__,
            "rerun_sdk_version": _rerun_version(),
            "name": system.name,
            "file": system.file,
            "sim": system.sim.model_dump(mode="json"),
            "seed": system.sim.seed,
            "variant_seeds": list(system.variant_seeds),
            "variants": system.variants,
            "recorded_variants": self.variants,
            "batch": system.batch,
            "block_types": {n: b.type_name for n, b in system.blocks.items()},
            "params": {n: [p.model_dump(mode="json") for p in ps] for n, ps in system.block_params.items()},
            "aliases": dict(system.aliases),
            "sources": dict(system.sources),
            "row_stride": self.stride,
            "rate_hz": 1.0 / (self.stride * row_dt),
            "log_every": comp.L,
            "recording": self.config.model_dump(mode="json"),
            "signals": signals,
            "timelines": {"step": "runner step (sequence)", "sim_time": "simulated time (duration)"},
        }

    def _log_static(self, rr) -> None:
        rec = self._rec
        meta = self.meta()
        rec.log(
            f"{META_ROOT}/diagram",
            rr.TextDocument(self.system.source, media_type=rr.MediaType.TEXT),
            static=True,
        )
        rec.log(
            f"{META_ROOT}/meta",
            rr.TextDocument(json.dumps(meta, indent=1, default=json_default), media_type="application/json"),
            static=True,
        )
        from ..draw import log_graph  # noqa: PLC0415  (the structure, beside the timelines)

        log_graph(rec, self.system)
        if self.system.batch > 1:
            keys = list(self.system.variants[0]) if self.system.variants else []
            lines = ["| variant | seed | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 2)]
            for v in self.variants:
                vals = " | ".join(repr(self.system.variants[v][k]) for k in keys)
                lines.append(f"| v{v} | {self.system.variant_seeds[v]} | {vals} |")
            rec.log(
                f"{META_ROOT}/variants",
                rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN),
                static=True,
            )
        from ..report import variant_labels  # noqa: PLC0415 - the views PNG's legend

        labels = variant_labels(self.system.variants, self.system.variant_seeds)
        for s in self.series:
            label = s.name + (f" {labels[s.variant]}" if s.variant is not None else "")
            unit = f" [{s.unit}]" if s.unit else ""
            names = [f"{label}{unit}"] if s.width == 1 else [f"{label}[{j}]{unit}" for j in range(s.width)]
            rec.log(s.entity, rr.SeriesLines(names=names, colors=self._color[s.entity]), static=True)
        self._send_identity(rr)

    def _send_identity(self, rr) -> None:
        """The recording properties: who made it (``blockrun``), the ``--set`` values
        (``overrides``), every parameter this run sets, per recorded variant (``params``: a list
        over ``variants.index``), and a batch's variants (index, seed, label)."""
        from ..report import variant_labels  # noqa: PLC0415

        system, rec = self.system, self._rec
        rec.send_property(
            "blockrun",
            rr.AnyValues(
                version=__version__,
                diagram=system.name,
                file=str(system.file),
                name=recording_name(system),
                seed=int(system.sim.seed),
                batch=int(system.batch),
            ),
        )
        if system.sets:
            rec.send_property(
                "overrides", rr.AnyValues(**{k: property_value(v) for k, v in system.sets.items()})
            )
        params: dict[str, list[Any]] = {}
        for v in self.variants:
            here = {k: x for k, x in system.sets.items() if not k.startswith("sim.")}
            here.update(system.variants[v] if v < len(system.variants) else {})
            for k, x in here.items():
                params.setdefault(k, []).append(property_value(x))
        params = {k: xs for k, xs in params.items() if len(xs) == len(self.variants)}
        if params:
            rec.send_property("params", rr.AnyValues(**params))
        if system.batch > 1:
            labels = variant_labels(system.variants, system.variant_seeds)
            rec.send_property(
                "variants",
                rr.AnyValues(
                    index=[int(v) for v in self.variants],
                    seed=[int(system.variant_seeds[v]) for v in self.variants],
                    label=[labels[v] for v in self.variants],
                ),
            )

    def _log_run(self, res) -> None:
        import rerun as rr  # noqa: PLC0415

        info = {
            "status": res.status,
            "message": res.message,
            "rows": int(len(res.t)),
            "rows_recorded": self.rows_recorded,
            "row_stride": self.stride,
            "n_steps": int(res.n_steps),
            "wall_time_s": float(res.wall_time),
            "stop_time": res.stop_time,
            "stop_block": res.stop_block,
            "stop_port": res.stop_port,
        }
        self._rec.log(
            f"{META_ROOT}/run",
            rr.TextDocument(json.dumps(info, default=json_default), media_type="application/json"),
            static=True,
        )
        run = {"status": res.status, "message": res.message, "rows": int(len(res.t))}
        if self.system.batch > 1:
            per = res.variant_status or []
            run["variant_status"] = [
                str(per[v].get("status", "ok")) if v < len(per) else res.status for v in self.variants
            ]
        self._rec.send_property("run", rr.AnyValues(**run))

    # -- viewers ------------------------------------------------------------------------------
    def _start_viewer(self) -> str | None:
        """Start the viewer of ``mode`` (spawn or serve); its gRPC URL, or None (warned)."""
        viewer = start_viewer(self.mode, self.path, self._warn)
        if viewer is None:
            return None
        self._proc = viewer.proc
        if viewer.address is not None:
            self.address = viewer.address
            atexit.register(self.close)
            # before the first step, so the run can be watched live (it streams while running)
            print(f"web viewer: {self.address} (streaming while the run goes)", file=sys.stderr, flush=True)
        return viewer.grpc_url


def _rerun_version() -> str:
    try:
        import rerun as rr  # noqa: PLC0415

        return rr.__version__
    except Exception:  # noqa: BLE001
        return "?"


def make_recorder(
    system: System,
    out_dir: str | Path,
    mode: str = "file",
    background: bool = False,
    shown_dir: Path | None = None,
):
    """The recorder the CLI hands to the engine: ``mode`` is ``file``, ``spawn``, ``serve`` or
    ``off`` (a :class:`NullRecorder`, as is ``recording: {enabled: false}``).

    ``background`` (the CLI's choice, ``file`` mode only): rerun is imported and the recording
    set up beside the first chunks of a compiled loop instead of before them (see
    :meth:`RerunRecorder.begin`); the recording is the same. ``shown_dir``: the folder that
    ``out_dir``'s files end up in, which warnings name instead of ``out_dir``.
    """
    cfg = recording_config(system)
    if mode == "off" or not cfg.enabled:
        return NullRecorder()
    rec = RerunRecorder(system, out_dir, mode=mode, config=cfg, background=background)
    rec.shown_dir = shown_dir
    return rec


# ---------------------------------------------------------------------------------------------
