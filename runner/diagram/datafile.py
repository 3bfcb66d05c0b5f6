"""Data files named by blocks (``from_file``): resolved, checked and read once per load.

A block type opts in by naming the parameter that holds a path (``data_file_param = "file"``) and
by a classmethod ``check_data(params, table, t_stop)`` that raises :class:`DataFileError` (its
``key``: the parameter to blame) if the table does not serve the block. After the parameters are
validated, :func:`resolve_data_files` (called by :func:`runner.diagram.load`) does, per block and
variant (once per distinct file and structure):

* resolve the path relative to the file that set it: the diagram or subsystem file that names
  it, the parent file for a subsystem override (``params: {src.file: ...}``), the top diagram
  for a swept value, the current directory for ``--set`` (and for a diagram given as a dict or
  text, like its subsystems' ``file:``); symlinks resolved;
* read it like a diagram file: a regular file (no folder, FIFO or device; stat'ed before it is
  opened, opened non-blocking and read-only), at most the load's input limit (``--max-input``,
  default 16 MiB; for ``.npz`` also its uncompressed size), readable;
* parse it into a :class:`Table` of named float columns: CSV with a header row, or ``.npz`` with
  named 1-D numeric arrays (``allow_pickle=False``), every value finite;
* let the block check it (columns present, time strictly increasing, the run's time range);
* write the resolved absolute path into the validated parameters, so ``prepare`` finds it.

Every problem is one :class:`~runner.errors.DiagramError` naming the data file, located at the
YAML key that set the value. The path text is only ever passed to ``os.stat``/``os.open``
(read-only); it never reaches a shell or generated code. Tables are cached per process by the
file's identity (device, inode, size, modification time), so a sweep, a study chunk or a block
``prepare`` after the load reuse one read.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import threading
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DiagramError
from ..yamlio import UnreadableFile, printable, read_bounded
from .source import _LIMITS, InputLimits, parse_path

__all__ = [
    "DataFileError",
    "Table",
    "read_table",
    "resolve_data_files",
    "absolute_data_paths",
    "data_digests",
]

_CACHE_SIZE = 4
_cache: OrderedDict[tuple, "Table"] = OrderedDict()
_lock = threading.Lock()
_accepted: dict[str, int] = {}  # path -> the largest input limit a load read it under


class DataFileError(ValueError):
    """A data file that cannot serve: the message names the file; ``key`` the parameter to blame."""

    def __init__(self, message: str, key: str | None = None, suggestion: str = "", *, path: bool = False):
        super().__init__(message)
        self.message, self.key, self.suggestion = message, key, suggestion
        self.path = path  # a problem of the path (missing, a folder ...), not of the content


@dataclass(eq=False)
class Table:
    """Named float64 columns of equal length, read from one file (shared: never written to)."""

    path: str
    label: str  # how messages name the file (the path as written)
    columns: dict[str, np.ndarray]
    digest: str = ""  # sha256 of the file's bytes
    _derived: dict = field(default_factory=dict, repr=False)

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    @property
    def rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def derived(self, key: tuple, make) -> Any:
        """``make()`` computed once per ``key`` (the same arrays for every variant of a batch)."""
        with _lock:
            if key not in self._derived:
                self._derived[key] = make()
            return self._derived[key]


# ---------------------------------------------------------------------------------------------
# Reading: regular, bounded, never blocking (as runner.yamlio reads diagram files)
# ---------------------------------------------------------------------------------------------


def _mib(n: int) -> str:
    return f"{n / 2**20:.3g} MiB"


_HINTS = {
    "path": "check the path and its permissions",
    "kind": "give the path of a CSV or .npz file",
    "size": "raise the input limit (--max-input MB) if the data really are that large",
}


def _too_big(what: str, size: int, max_bytes: int) -> None:
    raise DataFileError(
        f"{what} is {_mib(size)}, more than the limit of {_mib(max_bytes)}", suggestion=_HINTS["size"]
    )


def _read_bytes(path: str, what: str, max_bytes: int) -> tuple[bytes, tuple]:
    """(the bytes, the file's identity) of a regular file of at most ``max_bytes``: read as a
    diagram file is (:func:`runner.yamlio.read_bounded`)."""
    try:
        return read_bounded(path, what, max_bytes)
    except UnreadableFile as e:
        raise DataFileError(e.message, suggestion=_HINTS[e.reason], path=e.reason != "size") from None


# ---------------------------------------------------------------------------------------------
# Parsing: CSV with a header row, or .npz of named 1-D arrays
# ---------------------------------------------------------------------------------------------


def _number(cell: str, what: str, line: int, name: str) -> float:
    try:
        v = float(cell)
    except ValueError:
        raise DataFileError(
            f"{what} line {line}, column {printable(name)!r}: {printable(cell.strip()[:40])!r} is not a number",
            suggestion="every cell below the header must be a number",
        ) from None
    if not np.isfinite(v):
        raise DataFileError(
            f"{what} line {line}, column {printable(name)!r}: {printable(cell.strip())!r} is not finite",
            suggestion="give finite numbers",
        )
    return v


def _parse_csv(raw: bytes, what: str) -> dict[str, np.ndarray]:
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise DataFileError(
            f"{what} is not UTF-8 text (byte {e.start})", suggestion="save it as UTF-8 CSV"
        ) from None
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        header: list[str] | None = None
        cols: list[list[float]] = []
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue  # blank lines
            if header is None:
                header = [c.strip() for c in row]
                if any(not h for h in header):
                    raise DataFileError(
                        f"{what}: the header row has an empty column name", suggestion="name every column"
                    )
                dup = sorted({h for h in header if header.count(h) > 1})
                if dup:
                    raise DataFileError(
                        f"{what}: the header names column {printable(dup[0])!r} twice",
                        suggestion="name each column once",
                    )
                cols = [[] for _ in header]
                continue
            line = reader.line_num
            if len(row) != len(header):
                raise DataFileError(
                    f"{what} line {line} has {len(row)} cells, the header {len(header)}",
                    suggestion="give every row one value per column",
                )
            for c, cell, name in zip(cols, row, header):
                c.append(_number(cell, what, line, name))
    except csv.Error as e:
        raise DataFileError(f"{what} is not valid CSV ({e})", suggestion="save it as plain CSV") from None
    if header is None:
        raise DataFileError(f"{what} is empty", suggestion="give a header row and rows of numbers")
    return {h: np.array(c, dtype=float) for h, c in zip(header, cols)}


def _parse_npz(raw: bytes, what: str, max_bytes: int) -> dict[str, np.ndarray]:
    buf = io.BytesIO(raw)
    try:
        with zipfile.ZipFile(buf) as z:  # the uncompressed size, before anything is inflated
            size = sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, OSError, ValueError):
        raise DataFileError(f"{what} is not a .npz archive", suggestion="save it with numpy.savez") from None
    if size > max_bytes:
        raise DataFileError(
            f"{what} holds {_mib(size)} uncompressed, more than the limit of {_mib(max_bytes)}",
            suggestion="raise the input limit (--max-input MB) if the data really are that large",
        )
    out: dict[str, np.ndarray] = {}
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            for name in z.files:
                a = z[name]
                if a.ndim != 1 or a.dtype.kind not in "fiu":
                    raise DataFileError(
                        f"{what}: array {printable(name)!r} is not a 1-D array of numbers "
                        f"(shape {a.shape}, dtype {a.dtype})",
                        suggestion="save one 1-D numeric array per column",
                    )
                out[name] = np.array(a, dtype=float)
    except DataFileError:
        raise
    except Exception as e:  # numpy's errors for a corrupt archive or an object array
        raise DataFileError(
            f"{what} cannot be read as .npz ({type(e).__name__})", suggestion="save it with numpy.savez"
        ) from None
    if not out:
        raise DataFileError(f"{what} holds no arrays", suggestion="save one 1-D array per column")
    lengths = {n: len(a) for n, a in out.items()}
    if len(set(lengths.values())) != 1:
        raise DataFileError(
            f"{what}: the arrays have different lengths ({', '.join(f'{printable(n)}: {k}' for n, k in lengths.items())})",
            suggestion="give every column the same number of rows",
        )
    for n, a in out.items():
        if not np.all(np.isfinite(a)):
            k = int(np.argmin(np.isfinite(a)))
            raise DataFileError(
                f"{what}: array {printable(n)!r} is not finite at row {k}", suggestion="give finite numbers"
            )
    return out


def read_table(path: str | Path, label: str | None = None, max_bytes: int | None = None) -> Table:
    """The :class:`Table` of a ``.csv`` or ``.npz`` file, checked and cached by file identity.

    ``max_bytes`` defaults to the input limit of the load in progress (``--max-input``); outside
    a load (a block's ``prepare`` after it), to the largest limit a load accepted this file under
    (so a file read under ``--max-input 100`` is not refused when it is read again), else 16 MiB.
    Raises :class:`DataFileError` (a ``ValueError``) naming the file as ``label``.
    """
    path = str(path)
    label = path if label is None else label
    what = f"data file {printable(label)!r}"
    active = _LIMITS.get(None)  # the limits of the load in progress, if any
    given = int(max_bytes) if max_bytes is not None else (active.max_bytes if active is not None else None)
    limit = given if given is not None else max(InputLimits().max_bytes, _accepted.get(path, 0))
    # the format is the one the name as written says (a symlink's target may have another name)
    suffix = Path(label).suffix.lower()
    if suffix not in (".csv", ".npz"):
        suffix = Path(path).suffix.lower()
    try:
        st = os.stat(path)
        ident = (path, suffix, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    except (OSError, ValueError):
        ident = None
    with _lock:
        hit = _cache.get(ident) if ident is not None else None
        if hit is not None:
            _cache.move_to_end(ident)
    if hit is not None:  # the same arrays, named as this caller wrote the path
        if given is not None and st.st_size > given:
            _too_big(what, st.st_size, given)
        return hit if hit.label == label else Table(hit.path, label, hit.columns, hit.digest, hit._derived)
    raw, real = _read_bytes(path, what, limit)  # not a regular file, too large: refused here
    if suffix not in (".csv", ".npz"):
        raise DataFileError(
            f"{what} is neither .csv nor .npz", suggestion="give a CSV file with a header row, or a .npz"
        )
    cols = _parse_csv(raw, what) if suffix == ".csv" else _parse_npz(raw, what, limit)
    table = Table(path, label, cols, hashlib.sha256(raw).hexdigest())
    with _lock:
        if active is not None or max_bytes is not None:
            _accepted[path] = max(_accepted.get(path, 0), limit)
        _cache[(path, suffix, *real)] = table
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return table


# ---------------------------------------------------------------------------------------------
# The loader's step: every data file resolved, read and checked
# ---------------------------------------------------------------------------------------------


def _where(flat, fb, key: str, vi: int, variants, from_cli, files: dict[str, Path], lbl: str, lines):
    """(the folder a relative path in ``key`` is relative to, where ``key`` was set, a note)."""
    swept = f"{fb.path}.{key}"
    if variants and swept in variants[vi]:
        where = {"file": lbl, "path": f"sweep.params.{swept}", "line": lines.line(("sweep", "params", swept))}
        return files[lbl].parent, where, f" (sweep variant {vi})" if len(variants) > 1 else ""
    if (fb.path, key) in from_cli:
        where = {"file": fb.file, "path": f"{fb.yaml_path}.params.{key}", "line": fb.line}
        return Path.cwd(), where, f" (from --set {fb.path}.{key})"
    if key in fb.origins:  # a parent's override of a subsystem's block
        where = fb.origins[key]
        return files.get(where["file"], files[lbl]).parent, where, ""
    loc = parse_path(fb.yaml_path) + ["params", key]
    where = {
        "file": fb.file,
        "path": f"{fb.yaml_path}.params.{key}",
        "line": flat.line_in(fb, loc) or fb.line,
    }
    return files.get(fb.file, files[lbl]).parent, where, ""


def resolve_data_files(flat, validated, variants, from_cli, top_file: Path, lbl: str, lines, sim) -> None:
    """Resolve, read and check the data file of every block that names one (see the module doc).

    ``validated.block_params`` is updated in place: each such parameter holds the absolute path.
    """
    files = {lbl: Path(top_file), **getattr(flat, "files", {})}
    t_stop = round(sim.t_end / sim.dt) * sim.dt  # the last time the run reads
    for fpath, cls in validated.classes.items():
        key = getattr(cls, "data_file_param", None)
        if key is None:
            continue
        fb = flat.blocks[fpath]
        per = validated.block_params[fpath]
        checked: dict[tuple, str] = {}
        for vi, params in enumerate(per):
            written = getattr(params, key)
            base, where, note = _where(flat, fb, key, vi, variants, from_cli, files, lbl, lines)
            try:
                resolved = (base / written).resolve()
            except (OSError, RuntimeError, ValueError) as e:  # a NUL byte, a symlink loop
                raise DiagramError(
                    f"{fpath}: cannot resolve data file {printable(written)!r} ({e})",
                    suggestion="give a plain path",
                    **where,
                ) from None
            once = (str(resolved), cls.structure_key(params))
            if once in checked:  # the variants of a sweep share one read and one check
                per[vi] = params.model_copy(update={key: checked[once]})
                continue
            try:
                table = read_table(resolved, written)
                cls.check_data(params, table, t_stop)
            except DataFileError as e:
                at = where
                if e.key is not None and e.key != key:
                    _, at, note = _where(flat, fb, e.key, vi, variants, from_cli, files, lbl, lines)
                hint = e.suggestion or "fix the data file"
                if e.path and not Path(written).is_absolute():
                    rel = "the current folder" if base == Path.cwd() else f"the folder of {at['file']}"
                    hint += f" (a relative path is relative to {rel}: {printable(resolved)})"
                raise DiagramError(f"{fpath}: {e.message}{note}", suggestion=hint, **at) from None
            checked[once] = str(resolved)
            per[vi] = params.model_copy(update={key: str(resolved)})


def absolute_data_paths(data: dict, base: Path, relative_to: Path | None = None) -> None:
    """In a diagram held as data, every data-file parameter of its own blocks made absolute.

    For callers that load a file's content as a dict (a study's chunks), which would otherwise
    resolve relative paths against the current folder: ``base`` is the folder of the file the
    data came from. With ``relative_to``, the paths are written relative to that folder instead
    (a preset written elsewhere). Overrides of a subsystem's blocks (``params: {src.file: ...}``)
    are not rewritten: give those as absolute paths in such diagrams.
    """
    from ..block import get_block_class

    for b in (data.get("blocks") or {}).values():
        if not isinstance(b, dict) or not isinstance(b.get("type"), str) or b["type"] == "subsystem":
            continue
        try:
            key = getattr(get_block_class(b["type"]), "data_file_param", None)
        except KeyError:
            continue
        params = b.get("params")
        if key and isinstance(params, dict) and isinstance(params.get(key), str):
            full = (Path(base) / params[key]).resolve()
            params[key] = str(full) if relative_to is None else os.path.relpath(full, relative_to)


def data_digests(system) -> list[str]:
    """The sha256 of every data file a loaded system reads, sorted (fingerprints of saved results)."""
    out = set()
    for name, per in system.block_params.items():
        key = getattr(type(system.blocks.get(name)), "data_file_param", None)
        for params in per if key else ():
            out.add(read_table(getattr(params, key)).digest)
    return sorted(out)
