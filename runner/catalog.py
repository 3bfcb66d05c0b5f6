"""``blockrun view --catalog DIR``: a folder of runs served by rerun's catalog server, on 127.0.0.1.

Every ``.rrd`` below ``DIR`` (the output folders of runs, a recorded study's folder; hidden
files and folders, such as an unfinished run's staging files, are left out) is one segment of
the dataset ``runs`` of a ``rerun.server.Server`` bound to 127.0.0.1 on a free port. Each
blockrun recording carries its identity as recording properties (see
``runner/recording/writer.py``): ``blockrun`` (diagram, file, seed, batch), ``overrides`` (the
``--set`` values), ``params`` (every parameter the run sets, one value per recorded variant),
``variants`` and ``run`` (status). They are the segment table's ``property:<name>:<field>``
columns, so a catalog client finds, say, the runs with ``k.k = 20``::

    from rerun.catalog import CatalogClient
    client = CatalogClient("rerun+http://127.0.0.1:PORT")
    runs_with(client, "k.k", 20)          # the .rrd files whose params hold k.k = 20

The client needs rerun-sdk's ``[catalog]`` extra (datafusion, pandas). The server reads the
files when it starts; a file it cannot read, or whose property columns have another type than
the others' (an integer where the rest hold floats: the recorder stores every number as a float
for this reason), is left out with a warning of rerun's, and the printed count says so.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

from .errors import DiagramError
from .yamlio import printable

__all__ = [
    "DATASET",
    "LOOPBACK",
    "find_recordings",
    "start_catalog",
    "property_column",
    "runs_with",
    "cmd_catalog",
]

DATASET = "runs"
LOOPBACK = "127.0.0.1"


def find_recordings(root: str | Path) -> list[Path]:
    """Every regular ``.rrd`` file below ``root``, sorted; hidden names and symbolic links left out.

    Raises DiagramError (exit code 2) when ``root`` is no folder or holds no recording.
    """
    top = Path(root)
    if not top.is_dir():
        why = "does not exist" if not top.exists() else "is not a folder"
        raise DiagramError(
            f"{why}",
            file=str(top),
            suggestion="give a folder of runs, e.g. out/ (every .rrd below it is served)",
        )
    found = []
    for here, dirs, files in os.walk(top, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for name in sorted(files):
            p = Path(here) / name
            if name.endswith(".rrd") and not name.startswith(".") and p.is_file() and not p.is_symlink():
                found.append(p)
    if not found:
        raise DiagramError(
            "holds no recording (.rrd)",
            file=str(top),
            suggestion="run diagrams into it first, e.g. --out DIR/run1",
        )
    return found


def start_catalog(root: str | Path, port: int = 0):
    """(the started ``rerun.server.Server`` on 127.0.0.1, the recordings it serves).

    ``port`` 0: a free one (``server.url()`` says which). The caller shuts it down
    (``server.shutdown()``, or use it as a context manager).
    """
    files = find_recordings(root)
    from rerun.server import Server  # noqa: PLC0415

    server = Server(host=LOOPBACK, port=port, datasets={DATASET: [str(p.resolve()) for p in files]})
    return server, files


def property_column(schema, prop: str, field: str) -> str | None:
    """The segment-table column of recording property ``prop``'s ``field`` (``params``,
    ``k.k``), found by the column's rerun metadata (its name escapes the dots), or None."""
    for f in schema:
        md = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        if md.get("rerun:entity_path") == f"/__properties/{prop}" and md.get("rerun:component") == field:
            return f.name
    return None


def _path_of(url: str) -> Path:
    return Path(unquote(urlparse(url).path))


def runs_with(client, key: str, value: Any, prop: str = "params", dataset: str = DATASET) -> list[Path]:
    """The recordings of ``dataset`` whose property ``prop`` holds ``key = value`` (a number is
    compared as a float: the recorder stores them so), sorted; none when no run has ``key``."""
    from datafusion import col, lit  # noqa: PLC0415
    from datafusion import functions as F  # noqa: PLC0415

    ds = client.get_dataset(dataset)  # held while the frame is read (it is a view through it)
    df = ds.segment_table()
    name = property_column(df.schema(), prop, key)
    if name is None:
        return []
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = float(value)
    hits = df.filter(F.array_has(col(name), lit(value))).select(col("rerun_storage_urls"))
    out = []
    for batch in hits.collect():
        for urls in batch.column(0).to_pylist():
            out.extend(_path_of(u) for u in urls)
    return sorted(out)


def cmd_catalog(args) -> int:
    """Serve ``args.catalog``, print the address, wait for Ctrl-C (or SIGTERM), shut down. Exit 0."""
    try:
        server, files = start_catalog(args.catalog)
    except (ImportError, RuntimeError, ValueError, OSError) as e:
        print(f"error: cannot start the catalog server: {printable(e)}", file=sys.stderr)
        return 1
    try:
        url = server.url()
        n = served(server)
        count = f"{len(files)}" if n is None else f"{n} of {len(files)}"
        skipped = (
            f" ({len(files) - n} could not be read: see the warnings above)"
            if n is not None and n < len(files)
            else ""
        )
        print(
            f"catalog: {url}  dataset {DATASET!r}, {count} recordings below "
            f"{printable(args.catalog)}{skipped}  (Ctrl-C stops it)",
            flush=True,
        )
        print(
            f'  query: rerun.catalog.CatalogClient("{url}").get_dataset("{DATASET}").segment_table()',
            flush=True,
        )
        old = signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
        try:
            while server.is_running():
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
    finally:
        if server.is_running():
            server.shutdown()
    return 0


def served(server) -> int | None:
    """How many recordings the server's dataset holds (those it could read); None when no
    client can ask (rerun-sdk without its ``[catalog]`` extra)."""
    try:
        return len(server.client().get_dataset(DATASET).segment_ids())
    except Exception:  # noqa: BLE001
        return None
