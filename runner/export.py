"""``blockrun export RUN --format csv|parquet``: a run's results.npz as one table.

    blockrun export out/msd --format parquet                  # out/msd/export-parquet/msd.parquet
    blockrun export out/fig4 --format csv --signals 'ctrl.*' --out tables/

``RUN`` is a folder a run wrote (``blockrun DIAGRAM --out DIR``: it holds ``results.npz``) or that
``results.npz`` itself. The table holds what results.npz holds: every recorded row (every step at
``dt``, or every ``sim.log_every``-th step when the diagram sets it), never the thinned copy a
recording or a PNG draws (``recording.rate_hz``, the plots' decimation).

The table (the same columns as :meth:`runner.results.Results.to_pandas`, see :func:`table_columns`):

* ``variant`` (only in a batch, a sweep): the variant's index, the rows of variant 0 first; the
  swept values of each variant are in the manifest (``variants``) and, for parquet, the schema
  metadata;
* ``step`` (the runner step of the row) and ``t`` [s];
* one float64 column per signal under its public name (``ctrl.alpha``); a width-N signal as N
  columns ``name[0]`` ... ``name[N-1]``.

Units: in parquet each column's field metadata (``unit``) and the schema metadata ``blockrun``
(JSON: name, dt, status, variants, units); for both formats in the output folder's
``manifest.json`` (``units``, ``variants``, ``source`` with the sha256 of the results.npz read).

CSV numbers are pyarrow's shortest round-trip decimals (the digits of Python's ``repr``, at times
in another notation: ``0.00001`` for ``1e-05``): ``float(cell)`` gives back the stored float64 bit
for bit; NaN and infinities are written ``nan``, ``inf``, ``-inf``.

The output folder (default ``RUN/export-csv`` or ``RUN/export-parquet``) is written through
:mod:`runner.outdir` (preflight, lock, temporaries, one commit with manifest.json): it holds the
last export into it (an earlier export's table is removed, as a run's stale files are). The run
folder itself, or any folder holding a results.npz, is refused as ``--out`` (that commit would
clear the run's files).
"""

from __future__ import annotations

import fnmatch
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import DiagramError
from .outdir import sha256_of
from .yamlio import printable

if TYPE_CHECKING:  # pragma: no cover
    from .results import Results

FORMATS = ("csv", "parquet")
DEFAULT_SUBDIR = "export"

__all__ = ["FORMATS", "add_subcommand", "export_run", "run_subcommand", "select_signals", "table_columns"]


# ---------------------------------------------------------------------------------------------
# The table
# ---------------------------------------------------------------------------------------------


def select_signals(res: "Results", patterns: list[str] | None, *, file: str = "<results>") -> list[str]:
    """The public names of the signals ``patterns`` (globs, ``fnmatch``) select, in stored order.

    A pattern may match a public name or any other name of a signal (``res.aliases``); each
    signal is taken once. No patterns: every signal. A pattern matching nothing is a
    :class:`DiagramError` naming it.
    """
    names = list(res.signals)
    if not patterns:
        return names
    chosen: set[str] = set()
    for pat in patterns:
        hit = {n for n in names if fnmatch.fnmatchcase(n, pat)}
        hit |= {
            res.aliases[a] for a in res.aliases if fnmatch.fnmatchcase(a, pat) and res.aliases[a] in names
        }
        if not hit:
            shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
            raise DiagramError(
                f"--signals {pat!r} matches none of the recorded signals ({shown})",
                file=file,
                suggestion="give a glob over the public names, e.g. 'car.*'",
            )
        chosen |= hit
    return [n for n in names if n in chosen]


def _parts(name: str, shape: tuple[int, ...]) -> list[tuple[str, tuple[int, ...]]]:
    """Column names and element indices of a signal of element shape ``shape``."""
    if not shape:
        return [(name, ())]
    return [(f"{name}[{','.join(map(str, ix))}]", ix) for ix in np.ndindex(*shape)]


def table_columns(
    res: "Results", names: list[str] | None = None
) -> tuple[dict[str, np.ndarray], dict[str, str | None]]:
    """(columns, units): the export's columns as 1-D arrays, in order, and each column's unit.

    A batch (more than one variant) has a ``variant`` column and its rows are variant-major
    (variant 0's rows, then variant 1's). The signal columns are views or copies of the stored
    float64 values, never converted. Units come from ``res.meta["units"]`` (a run of the
    command line stores them), else are ``None``; ``t`` is in s, ``step`` and ``variant`` are
    ``None`` (counts).
    """
    names = list(res.signals) if names is None else names
    T = len(res.t)
    B = max(res.batch, 1)
    batch = B > 1
    sig_units = res.meta.get("units") or {}
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str | None] = {}
    if batch:
        cols["variant"] = np.repeat(np.arange(B, dtype=np.int64), T)
        units["variant"] = None
    cols["step"] = np.tile(np.asarray(res.steps, dtype=np.int64), B)
    cols["t"] = np.tile(np.asarray(res.t), B)
    units["step"], units["t"] = None, "s"
    for name in names:
        a = np.asarray(res.signals[name])  # (T, B) or (T, B, ...)
        if a.shape[:2] != (T, B):
            raise ValueError(f"{name}: shape {a.shape} is not ({T}, {B}, ...)")
        by_variant = np.moveaxis(a, 1, 0)  # (B, T, ...)
        for col, ix in _parts(name, a.shape[2:]):
            cols[col] = by_variant[(slice(None), slice(None), *ix)].reshape(B * T)
            units[col] = sig_units.get(name)
    return cols, units


def signal_units(system: Any, records) -> dict[str, str | None]:
    """Public name -> unit of each recorded signal (``comp.records``; None: the port takes any)."""
    out: dict[str, str | None] = {}
    for r in records:
        blk = system.blocks.get(r.block)
        q = next((q for q in getattr(blk, "outputs", ()) if q.name == r.port), None)
        out[r.name] = q.unit if q is not None else None
    return out


def _arrow_table(cols: dict[str, np.ndarray], units: dict[str, str | None], meta: dict[str, Any]):
    import pyarrow as pa  # noqa: PLC0415

    fields, arrays = [], []
    for name, arr in cols.items():
        a = pa.array(arr)
        md = {b"unit": units[name].encode()} if units.get(name) is not None else None
        fields.append(pa.field(name, a.type, nullable=False, metadata=md))
        arrays.append(a)
    schema = pa.schema(fields, metadata={b"blockrun": json.dumps(meta).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


# ---------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------


def _bad(message: str, file: str, suggestion: str = "") -> DiagramError:
    return DiagramError(message, file=file, suggestion=suggestion)


def _find_results(run: str) -> tuple[Path, Path]:
    """(run folder, results.npz) of ``run`` (a folder or the results.npz in it)."""
    p = Path(run)
    how = "give a folder a run wrote (blockrun DIAGRAM --out DIR), or its results.npz"
    if not p.exists():
        raise _bad("no such run folder", run, how)
    if p.is_dir():
        npz = p / "results.npz"
        if not npz.is_file():
            raise _bad("holds no results.npz: not the folder of a run", run, how)
        return p, npz
    if p.is_file() and p.suffix == ".npz":
        return p.parent, p
    raise _bad("is neither a run folder nor a results.npz", run, how)


def _load_results(npz: Path) -> "Results":
    from .results import Results  # noqa: PLC0415

    try:
        return Results.load(npz)
    except OSError as e:
        from .outdir import os_error_message  # noqa: PLC0415

        raise _bad(f"cannot read it: {os_error_message(e, npz)}", str(npz)) from None
    except Exception as e:  # a truncated or foreign .npz: one line, no traceback
        raise _bad(
            f"is not a readable blockrun results.npz ({type(e).__name__}: {e})",
            str(npz),
            "run the diagram again to rewrite it",
        ) from None


def export_run(
    run: str | Path,
    fmt: str,
    *,
    signals: list[str] | None = None,
    out: str | Path | None = None,
    command: list[str] | None = None,
) -> Path:
    """Write RUN's results as ``<out>/<name>.<fmt>`` (see the module docstring); its path.

    Raises :class:`DiagramError` (exit code 2) on bad input: no such run, an unknown format, a
    glob matching nothing, an output folder that is the run folder or unusable.
    """
    from . import __version__  # noqa: PLC0415
    from .outdir import OutputFolder, check_name  # noqa: PLC0415

    if fmt not in FORMATS:
        raise _bad(f"unknown format {fmt!r}", "--format", f"give one of {', '.join(FORMATS)}")
    folder, npz = _find_results(str(run))
    res = _load_results(npz)
    names = select_signals(res, signals, file=str(npz))
    out_dir = Path(out) if out is not None else folder / f"{DEFAULT_SUBDIR}-{fmt}"
    if (out_dir / "results.npz").exists() or os.path.realpath(out_dir) == os.path.realpath(folder):
        raise _bad(
            "is a run's folder (it holds results.npz): the export's commit would remove the run's files",
            str(out_dir),
            f"give another --out (the default is RUN/{DEFAULT_SUBDIR}-FORMAT)",
        )
    try:
        check_name(res.name)
        stem = res.name
    except ValueError:
        stem = "results"
    try:
        cols, units = table_columns(res, names)
    except ValueError as e:  # arrays that do not fit the time axis: a damaged file
        raise _bad(f"is not a consistent results.npz ({e})", str(npz), "run the diagram again") from None
    meta = {
        "name": res.name,
        "dt": res.dt,
        "status": res.status,
        "variants": res.variants,
        "seeds": res.seeds,
        "units": units,
    }
    file_name = f"{stem}.{fmt}"
    with OutputFolder(out_dir, command=command, version=__version__) as of:
        with of.atomic(file_name) as tmp:
            table = _arrow_table(cols, units, meta)
            if fmt == "parquet":
                import pyarrow.parquet as pq  # noqa: PLC0415

                pq.write_table(table, tmp)
            else:
                import pyarrow.csv as pcsv  # noqa: PLC0415

                pcsv.write_csv(table, tmp)
        of.commit(
            status="ok",
            format=fmt,
            source={"path": str(npz), "sha256": sha256_of(npz)},
            run_status=res.status,
            rows=len(cols["t"]),
            columns=list(cols),
            units=units,
            variants=res.variants,
        )
    return out_dir / file_name


def add_subcommand(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="write a run's results.npz as a CSV or parquet table (every recorded row)"
    )
    p.add_argument("run", help="the run's folder (blockrun DIAGRAM --out DIR) or its results.npz")
    p.add_argument("--format", default="csv", metavar="csv|parquet", help="the table's format (default csv)")
    p.add_argument(
        "--signals",
        action="append",
        default=[],
        metavar="GLOB",
        help="only the signals whose name matches (repeatable; default every signal)",
    )
    p.add_argument("--out", help=f"output folder (default RUN/{DEFAULT_SUBDIR}-FORMAT)")


def run_subcommand(args) -> int:
    path = export_run(args.run, args.format, signals=args.signals, out=args.out, command=list(sys.argv))
    print(f"export: {printable(path)}")
    return 0
