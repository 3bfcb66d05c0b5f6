"""Rerun recordings of a run: every recorded port an entity, sent as columns, laid out, self-describing.

The engine hands the recorder the preallocated result arrays and tells it which rows are final;
the recorder sends those rows as columns (``send_columns``, never one call per sample), in chunks
while a long run goes on, to a ``.rrd`` file and, with ``--spawn`` / ``--serve``, to a viewer.

Layout of a recording
---------------------
* ``/<block path>/<port>``: one entity per recorded output port (subsystems nested: signal
  ``ctrl.eso.z3`` is ``/ctrl/eso/z3``), a scalar series (a width-N port: N series), on the
  timelines ``step`` (sequence: the runner step) and ``sim_time`` (duration).
* Batches: variant ``i`` under its own subtree, ``/v03/car/zs``; only a selection of the
  variants is recorded by default (``recording.max_variants``).
* ``/blockrun/diagram``: the diagram's YAML; ``/blockrun/meta``: a JSON document with the
  resolved parameters of every block and variant, the seeds, the sweep, the YAML of every
  subsystem file and the blockrun version; ``/blockrun/run``: status and wall time of the run.
  :func:`load_recorded` rebuilds the diagram from these alone.
* The blueprint (layout) travels inside the file: the diagram's ``views:`` as stacked
  time-series panels, or by default one panel per block.

The ``recording:`` section of a diagram (validated at load by :class:`RecordingConfig`)::

    recording:
      rate_hz: 500          # samples per second of simulated time, or "full"; default: automatic
      signals: ["car.*", "ctrl.eso.z3"]   # block.port globs; default: every recorded signal
      variants: [0, 5, 9]   # or "all"; default: up to max_variants, evenly spread
      max_variants: 8

Rerun itself is imported only when a recording is made: ``--no-rerun`` costs nothing.
"""

from __future__ import annotations

import atexit
import difflib
import fnmatch
import json
import math
import os
import posixpath
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Annotated, Any, Literal
from urllib.parse import quote

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import __version__
from .diagram import System, register_section
from .diagram.source import Wording, from_validation
from .errors import DiagramError

__all__ = [
    "RecordingConfig",
    "make_recorder",
    "NullRecorder",
    "RerunRecorder",
    "entity_path",
    "recording_config",
    "read_recording",
    "load_recorded",
    "rerun_binary",
    "AUTO_RATE_HZ",
]

AUTO_RATE_HZ = 500.0
"""The automatic recording rate [Hz] before the size budget (``max_values``) applies."""

META_ROOT = "blockrun"
PALETTE = (  # matplotlib's tab10, in its order: the same colours as blockrun's PNG plots
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)


# ---------------------------------------------------------------------------------------------
# The `recording:` section
# ---------------------------------------------------------------------------------------------


class RecordingConfig(BaseModel):
    """``recording:``: what goes into the .rrd and how often."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="false: no recording at all (like --no-rerun)")
    rate_hz: Annotated[float, Field(gt=0)] | Literal["full"] | None = Field(
        None, description="recorded samples per second of simulated time; 'full' = every "
        "recorded row; default: 500 Hz, lowered so that the file stays within max_values")
    max_values: int = Field(1_500_000, ge=1, description="value budget of the automatic rate "
                            "(about 26 bytes each: 1.5 M values is about 40 MB)")
    signals: list[str] | None = Field(None, description="block.port glob patterns to record "
                                      "(default: every signal the run records)")
    variants: Literal["all"] | list[Annotated[int, Field(ge=0)]] | None = Field(
        None, description="batch variants to record: indices or 'all' (default: up to "
        "max_variants, evenly spread over the batch)")
    max_variants: int = Field(8, ge=1, description="variants recorded by default in a batch")
    chunk_rows: int = Field(4096, ge=1, description="recorded rows sent per chunk during a run")


_FIELD_HINTS = {
    "rate_hz": "give a positive number of samples per second, or \"full\"",
    "variants": "give a list of variant indices or \"all\"",
    "signals": "give a list of block.port patterns, e.g. [\"car.*\"]",
}


def recording_config(system: System) -> RecordingConfig:
    """The validated ``recording:`` section of ``system`` (defaults when it has none)."""
    return RecordingConfig.model_validate(system.recording or {})


def _check_section(system: System, lines) -> None:
    """Load check of ``recording:`` (its keys, values, signal patterns and variants)."""
    if system.recording is None:
        return
    if not isinstance(system.recording, dict):
        raise DiagramError("recording: must be a mapping", file=system.file, path="recording",
                           line=lines.line(("recording",)), suggestion="e.g. recording: {rate_hz: 500}")
    wording = Wording(owner="in recording:", model=RecordingConfig, known_label="keys",
                      hints=tuple(_FIELD_HINTS.items()))
    try:
        cfg = RecordingConfig.model_validate(system.recording)
    except ValidationError as e:
        raise from_validation(e, system.recording, file=system.file, lines=lines, prefix=("recording",),
                              wording=wording) from None
    names = system.signal_names()
    for j, pat in enumerate(cfg.signals or []):
        if not fnmatch.filter(names, pat):
            close = difflib.get_close_matches(pat, names, n=1)
            raise DiagramError(f"recording.signals: pattern {pat!r} matches no signal", file=system.file,
                               path=f"recording.signals[{j}]", line=lines.line(("recording", "signals", j)),
                               suggestion=f"did you mean '{close[0]}'?" if close else
                               "patterns are block.port globs, e.g. car.*")
    for j, v in enumerate(cfg.variants if isinstance(cfg.variants, list) else []):
        if v >= system.batch:
            raise DiagramError(f"recording.variants: variant {v} does not exist (the batch has {system.batch})",
                               file=system.file, path=f"recording.variants[{j}]",
                               line=lines.line(("recording", "variants", j)),
                               suggestion=f"use indices 0..{system.batch - 1}")


register_section("recording", _check_section)


# ---------------------------------------------------------------------------------------------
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


def pick_variants(batch: int, cfg: RecordingConfig) -> list[int]:
    """The variants a recording holds: all of a small batch, else an even spread (or as asked)."""
    if batch <= 1:
        return [0]
    if cfg.variants == "all":
        return list(range(batch))
    if isinstance(cfg.variants, list):
        return sorted(set(cfg.variants))
    if batch <= cfg.max_variants:
        return list(range(batch))
    return sorted({int(round(x)) for x in np.linspace(0, batch - 1, cfg.max_variants)})


def row_stride(cfg: RecordingConfig, row_dt: float, rows: int, values_per_row: int) -> int:
    """Every how many result rows one is recorded (1 = all)."""
    if cfg.rate_hz == "full":
        return 1
    rate = AUTO_RATE_HZ if cfg.rate_hz is None else float(cfg.rate_hz)
    stride = max(1, math.ceil(1.0 / (rate * row_dt) - 1e-9))
    if cfg.rate_hz is None and values_per_row > 0:
        budget_rows = max(1, cfg.max_values // values_per_row)
        if math.ceil(rows / stride) > budget_rows:
            stride = max(stride, math.ceil(rows / budget_rows))
    return stride


def rerun_binary() -> str:
    """Path of the ``rerun`` executable shipped with rerun-sdk (not its Python wrapper)."""
    try:
        import rerun_cli  # noqa: PLC0415

        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found:
        return found
    raise FileNotFoundError("the rerun executable (installed with rerun-sdk) was not found")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def _safe_name(name: str) -> str:
    out = "".join(c if (c.isalnum() or c in "-_.") else "_" for c in name).strip(".")
    return out or "recording"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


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


@dataclass
class _Proc:
    popen: subprocess.Popen
    log: Any
    kind: str
    ports: tuple[int, ...] = ()

    def tail(self) -> str:
        try:
            self.log.seek(0)
            text = self.log.read().decode(errors="replace")
        except (OSError, ValueError):
            return ""
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if not lines:
            return ""
        return re.sub(r" at \S+\.rs:\d+:?", "", lines[-1])[-300:]  # drop Rust source locations


class RerunRecorder:
    """Writes ``<out>/<name>.rrd``; ``mode="spawn"`` also streams to a native viewer,
    ``mode="serve"`` to a web viewer on 127.0.0.1 (:attr:`address`).

    Never raises out of :meth:`begin`, :meth:`write` or :meth:`end`: a recording that cannot be
    written sets :attr:`error` (what failed and why), stops, and leaves the run alone.
    Problems with a viewer only add to :attr:`warnings` (printed to stderr as they happen
    when ``print_warnings``): the file is still written.
    """

    def __init__(self, system: System, out_dir: str | Path, mode: str = "file",
                 config: RecordingConfig | None = None, print_warnings: bool = True):
        if mode not in ("file", "spawn", "serve"):
            raise ValueError(f"unknown recording mode {mode!r} (file, spawn, serve)")
        import rerun  # noqa: F401, PLC0415 - imported here so that a run's timing excludes it
        import rerun.blueprint  # noqa: F401, PLC0415

        self.system = system
        self.mode = mode
        self.config = config if config is not None else recording_config(system)
        self.out_dir = Path(out_dir)
        self.path: Path | None = self.out_dir / f"{_safe_name(system.name)}.rrd"
        self.address: str | None = None
        self.error: str | None = None
        self.warnings: list[str] = []
        self.print_warnings = print_warnings
        self.series: list[_Series] = []
        self.variants: list[int] = []
        self.stride = 1
        self.rows_recorded = 0
        self._rec = None
        self._proc: _Proc | None = None
        self._R: list[np.ndarray] | None = None
        self._comp = None
        self._next = 0  # first result row not yet sent (a multiple of the stride)
        self._last_send = 0.0
        self._created = False

    # -- the engine's interface -------------------------------------------------------------
    def begin(self, comp, R) -> None:
        try:
            self._begin(comp, R)
        except Exception as e:  # noqa: BLE001 - a recording never stops a run
            self._fail(e)

    def write(self, lo: int, hi: int) -> None:
        if self._rec is None:
            return
        try:
            pending = (hi - self._next + self.stride - 1) // self.stride
            live = self._proc is not None and time.perf_counter() - self._last_send > 1.0
            if pending >= self.config.chunk_rows or (live and pending > 0):
                self._send(hi)
        except Exception as e:  # noqa: BLE001
            self._fail(e)

    def end(self, res, rows_sent: int) -> None:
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
    def _warn(self, msg: str) -> None:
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
            for v in (self.variants if batch else [None]):
                self.series.append(_Series(i, r.name, r.block, r.port, v, 0 if v is None else v,
                                           entity_path(*r.name.rsplit(".", 1), v, digits),
                                           q.unit if q is not None else None, q.width if q is not None else 1))
        rows = comp.N // comp.L + 1
        per_row = sum(s.width for s in self.series)
        self.stride = row_stride(cfg, comp.L * system.sim.dt, rows, per_row)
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
        rec = rr.RecordingStream("blockrun", recording_id=str(uuid.uuid4()))
        grpc = None
        if self.mode in ("spawn", "serve"):
            grpc = self._start_viewer()
        self._created = True  # from here on a failure may leave a partial file of ours
        if grpc is not None:
            rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(grpc), default_blueprint=blueprint)
        else:
            rec.save(str(self.path), default_blueprint=blueprint)
        self._rec = rec
        rec.send_recording_name(system.name)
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
                    self._warn(f"view {view.name!r} shows no recorded signal (check log: and recording.signals)")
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
        views = [rrb.TimeSeriesView(name=name, origin="/", contents=[s.entity for s in members] or [])
                 for name, members in panels]
        if self.system.views:
            body = rrb.Vertical(*views, name="signals") if views else rrb.Vertical(name="signals")
        else:
            body = rrb.Grid(*views, name="signals") if views else rrb.Grid(name="signals")
        doc = rrb.TextDocumentView(origin=f"/{META_ROOT}/diagram", name="diagram")
        return rrb.Blueprint(rrb.Tabs(body, doc, active_tab=0), rrb.TimePanel(state="expanded", timeline="sim_time"),
                             rrb.SelectionPanel(state="collapsed"))

    def _colors(self, panels) -> None:
        self._color: dict[str, list[tuple[int, int, int]]] = {}
        batch = self.system.batch > 1
        shown = {s.entity for _name, members in panels for s in members}
        rest = [s for s in self.series if s.entity not in shown]  # in no view: still styled
        for _name, members in panels + [("", rest)]:
            k = 0
            for s in members:
                if s.entity in self._color:
                    continue
                if batch:
                    c = PALETTE[self.variants.index(s.variant) % len(PALETTE)]
                    self._color[s.entity] = [c] * s.width
                else:
                    self._color[s.entity] = [PALETTE[(k + j) % len(PALETTE)] for j in range(s.width)]
                    k += s.width

    # -- self-description ---------------------------------------------------------------------
    def meta(self) -> dict[str, Any]:
        system = self.system
        comp = self._comp
        signals: dict[str, Any] = {}
        for s in self.series:
            d = signals.setdefault(s.name, {"block": s.block, "port": s.port, "unit": s.unit,
                                            "width": s.width, "entities": {}})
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
        rec.log(f"{META_ROOT}/diagram", rr.TextDocument(self.system.source, media_type=rr.MediaType.TEXT),
                static=True)
        rec.log(f"{META_ROOT}/meta", rr.TextDocument(json.dumps(meta, indent=1, default=_json_default),
                                                      media_type="application/json"), static=True)
        if self.system.batch > 1:
            keys = list(self.system.variants[0]) if self.system.variants else []
            lines = ["| variant | seed | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 2)]
            for v in self.variants:
                vals = " | ".join(repr(self.system.variants[v][k]) for k in keys)
                lines.append(f"| v{v} | {self.system.variant_seeds[v]} | {vals} |")
            rec.log(f"{META_ROOT}/variants", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN),
                    static=True)
        for s in self.series:
            label = s.name + (f" v{s.variant}" if s.variant is not None else "")
            unit = f" [{s.unit}]" if s.unit else ""
            names = [f"{label}{unit}"] if s.width == 1 else [f"{label}[{j}]{unit}" for j in range(s.width)]
            rec.log(s.entity, rr.SeriesLines(names=names, colors=self._color[s.entity]), static=True)
        rec.send_property("blockrun", rr.AnyValues(version=__version__, diagram=self.system.name,
                                                   seed=int(self.system.sim.seed), batch=int(self.system.batch)))

    def _log_run(self, res) -> None:
        import rerun as rr  # noqa: PLC0415

        info = {"status": res.status, "message": res.message, "rows": int(len(res.t)),
                "rows_recorded": self.rows_recorded, "row_stride": self.stride,
                "n_steps": int(res.n_steps), "wall_time_s": float(res.wall_time),
                "stop_time": res.stop_time, "stop_block": res.stop_block, "stop_port": res.stop_port}
        self._rec.log(f"{META_ROOT}/run", rr.TextDocument(json.dumps(info, default=_json_default),
                                                           media_type="application/json"), static=True)

    # -- viewers ------------------------------------------------------------------------------
    def _start_viewer(self) -> str | None:
        """Start a native viewer or the web-viewer server on 127.0.0.1; its gRPC URL, or None."""
        try:
            exe = rerun_binary()
        except FileNotFoundError as e:
            self._warn(f"{e}; no viewer, the recording is saved to {self.path}")
            return None
        grpc_port = _free_port()
        log = tempfile.TemporaryFile()
        if self.mode == "spawn":
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                self._warn(f"no display for the native viewer (DISPLAY is not set); open the recording "
                           f"later with `rerun {self.path}`")
                return None
            cmd = [exe, "--bind", "127.0.0.1", "--port", str(grpc_port), "--expect-data-soon"]
            popen = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                     start_new_session=True)  # the viewer outlives the run
            ports: tuple[int, ...] = (grpc_port,)
        else:
            web_port = _free_port()
            cmd = [exe, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
                   "--web-viewer-port", str(web_port)]
            popen = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log)
            ports = (grpc_port, web_port)
        proc = _Proc(popen, log, self.mode, ports)
        deadline = time.monotonic() + 20.0
        while not all(_port_open(p) for p in ports):
            if popen.poll() is not None or time.monotonic() > deadline:
                why = proc.tail() or (f"exit code {popen.returncode}" if popen.poll() is not None else "timeout")
                if popen.poll() is None:
                    popen.kill()
                    popen.wait()
                what = "native viewer" if self.mode == "spawn" else "web viewer"
                self._warn(f"the {what} did not start ({why}); the recording is saved to {self.path}")
                return None
            time.sleep(0.05)
        self._proc = proc
        grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        if self.mode == "serve":
            self.address = f"http://127.0.0.1:{ports[1]}/?url={quote(grpc_url, safe='')}"
            atexit.register(self.close)
        return grpc_url


def _rerun_version() -> str:
    try:
        import rerun as rr  # noqa: PLC0415

        return rr.__version__
    except Exception:  # noqa: BLE001
        return "?"


def make_recorder(system: System, out_dir: str | Path, mode: str = "file"):
    """The recorder the CLI hands to the engine: ``mode`` is ``file``, ``spawn``, ``serve`` or
    ``off`` (a :class:`NullRecorder`, as is ``recording: {enabled: false}``)."""
    cfg = recording_config(system)
    if mode == "off" or not cfg.enabled:
        return NullRecorder()
    return RerunRecorder(system, out_dir, mode=mode, config=cfg)


# ---------------------------------------------------------------------------------------------
# Reading a recording back
# ---------------------------------------------------------------------------------------------


@dataclass
class Recording:
    """What :func:`read_recording` returns: the stored documents and every series."""

    path: Path
    meta: dict[str, Any]
    diagram: str
    run: dict[str, Any] | None
    series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    # entity -> (step, sim_time [ns], values of shape (n,) or (n, width)), sorted by step

    def signal(self, name: str, variant: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(step, values) of a signal by its public or internal name (of ``variant`` in a batch)."""
        internal = self.meta.get("aliases", {}).get(name, name)
        public = next((k for k, d in self.meta["signals"].items()
                       if k == name or f"{d['block']}.{d['port']}" == internal), name)
        ent = self.meta["signals"][public]["entities"][str(variant)]
        steps, _t, vals = self.series[ent]
        return steps, vals


def read_recording(path: str | Path) -> Recording:
    """Read a blockrun .rrd back with rerun's own reader."""
    import pyarrow.compute as pc  # noqa: PLC0415
    from rerun.chunk import RrdReader  # noqa: PLC0415

    path = Path(path)
    docs: dict[str, str] = {}
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        names = rb.schema.names
        ent = str(ch.entity_path)
        if ch.is_static:
            if "TextDocument:text" in names:
                docs[ent] = rb.column("TextDocument:text").to_pylist()[-1][-1]
            continue
        if "Scalars:scalars" not in names or "step" not in names:
            continue
        col = rb.column("Scalars:scalars")
        lens = pc.list_value_length(col).to_numpy(zero_copy_only=False)
        vals = pc.list_flatten(col).to_numpy(zero_copy_only=False)
        steps = rb.column("step").to_numpy(zero_copy_only=False).astype(np.int64)
        t = rb.column("sim_time").cast("int64").to_numpy(zero_copy_only=False)
        width = int(lens[0]) if len(lens) else 1
        parts.setdefault(ent, []).append((steps, t, vals.reshape(-1, width) if width > 1 else vals))
    series = {}
    for ent, ps in parts.items():
        steps = np.concatenate([p[0] for p in ps])
        order = np.argsort(steps, kind="stable")
        series[ent] = (steps[order], np.concatenate([p[1] for p in ps])[order],
                       np.concatenate([p[2] for p in ps])[order])
    meta_key, diag_key, run_key = (f"/{META_ROOT}/{k}" for k in ("meta", "diagram", "run"))
    if meta_key not in docs:
        raise ValueError(f"{path} is not a blockrun recording (no /{META_ROOT}/meta)")
    return Recording(path=path, meta=json.loads(docs[meta_key]), diagram=docs.get(diag_key, ""),
                     run=json.loads(docs[run_key]) if run_key in docs else None, series=series)


def _unpack_sources(meta: dict[str, Any], root: Path) -> Path:
    """Write the stored YAML files under ``root`` keeping their relative layout; the main file."""
    labels = dict(meta["sources"])
    main = meta["file"]

    def rel(label: str) -> PurePosixPath:
        p = PurePosixPath(label.replace("\\", "/"))
        return PurePosixPath(*p.parts[1:]) if p.is_absolute() else p

    up = 0
    for lab in labels:
        parts = rel(lab).parts
        depth = 0
        for part in parts:
            depth = depth - 1 if part == ".." else depth + 1
            up = max(up, -depth)
    base = root.joinpath(*(["_"] * up))
    written = {}
    for lab, text in labels.items():
        norm = posixpath.normpath(str(rel(lab)))
        dest = base / norm
        if lab == main and not norm.endswith((".yaml", ".yml")):
            dest = base / "_main.yaml"
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(text)
        written[lab] = dest
    return written[main]


def load_recorded(path: str | Path, workdir: str | Path | None = None) -> System:
    """Rebuild the diagram of a recording from the file alone (its YAML files, the resolved
    parameters and the run settings stored in it), ready for :func:`runner.api.simulate`.

    Blocks from plugin modules (``--blocks``) must be importable as they were.
    """
    from .diagram import load  # noqa: PLC0415

    rec = read_recording(path)
    meta = rec.meta
    root = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="blockrun-recorded-"))
    main = _unpack_sources(meta, root)
    sets: dict[str, Any] = {f"sim.{k}": v for k, v in meta["sim"].items()}
    for blk, per_variant in meta["params"].items():
        swept = {k.rpartition(".")[2] for var in meta["variants"] for k in var if k.rpartition(".")[0] == blk}
        for k, v in per_variant[0].items():
            if k not in swept:
                sets[f"{blk}.{k}"] = v
    return load(main, sets=sets, label=meta["file"])
