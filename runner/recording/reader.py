"""Reading a recording back: its series and documents (:func:`read_recording`), and the diagram
it was made from, rebuilt from the file alone (:func:`load_recorded`)."""

from __future__ import annotations

import json
import posixpath
import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from ..diagram import System
from .writer import META_ROOT

__all__ = ["Recording", "read_recording", "load_recorded"]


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
        public = next(
            (
                k
                for k, d in self.meta["signals"].items()
                if k == name or f"{d['block']}.{d['port']}" == internal
            ),
            name,
        )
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
        series[ent] = (
            steps[order],
            np.concatenate([p[1] for p in ps])[order],
            np.concatenate([p[2] for p in ps])[order],
        )
    meta_key, diag_key, run_key = (f"/{META_ROOT}/{k}" for k in ("meta", "diagram", "run"))
    if meta_key not in docs:
        raise ValueError(f"{path} is not a blockrun recording (no /{META_ROOT}/meta)")
    return Recording(
        path=path,
        meta=json.loads(docs[meta_key]),
        diagram=docs.get(diag_key, ""),
        run=json.loads(docs[run_key]) if run_key in docs else None,
        series=series,
    )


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
    from ..diagram import load  # noqa: PLC0415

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
