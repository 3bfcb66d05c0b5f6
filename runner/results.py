"""What a run returns: the time base and one array per recorded signal (batch axis always present)."""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .jsonutil import json_default

HELD = 4
"""A signal whose value changes (bit for bit) at fewer than one row in ``HELD`` is deflated in
``results.npz``: a discrete block's held output, a constant, a saturated stretch."""


def _held(a: np.ndarray) -> bool:
    """True when ``a``'s rows change at fewer than one row in :data:`HELD` (compared bit for bit).

    Only decides how a member is stored, never what: an array that cannot be viewed as unsigned
    integers is compared as values (a NaN then counts as a change: stored plain, the same bytes).
    """
    if a.ndim == 0 or len(a) < 2 * HELD:
        return False
    b = np.ascontiguousarray(a).reshape(len(a), -1)
    if b.dtype.kind in "fiub" and b.dtype.itemsize in (1, 2, 4, 8):
        b = b.view(f"u{b.dtype.itemsize}")
    changes = np.count_nonzero((b[1:] != b[:-1]).any(axis=1)) if b.shape[1] else 0
    return changes * HELD < len(a)


def _write_npz(path: Path, arrays: dict[str, np.ndarray], deflate: set[str]) -> None:
    """An ``.npz`` that ``np.load`` reads as any other: one ``KEY.npy`` member per array, those
    in ``deflate`` compressed (zlib level 1), the others stored as they are (as ``np.savez``)."""
    stamp = time.localtime(time.time())[:6]
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1, allowZip64=True) as zf:
        for key, arr in arrays.items():
            member = f"{key}.npy"
            if key not in deflate:
                member = zipfile.ZipInfo(member, date_time=stamp)  # ZIP_STORED
            with zf.open(member, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)


@dataclass
class Results:
    """``t`` of shape (T,); ``signals[name]`` of shape (T, B) or (T, B, N).

    Signals are stored under their public names (a subsystem output's, ``ctrl.alpha``; else
    ``block.port``); ``aliases`` maps every other name (``ctrl.alpha_sw.y``) to the stored one, so
    lookups by either work without a second copy of the array.

    ``status`` is ``"ok"``, ``"diverged"``, ``"failed"`` or ``"interrupted"``; on anything but
    ``"ok"`` the arrays hold what was recorded up to the stop and ``message`` says where and why.
    """

    name: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    variants: list[dict[str, Any]]
    seeds: list[int]
    dt: float
    steps: np.ndarray  # the runner step index of each row
    status: str = "ok"
    message: str = ""
    stop_time: float | None = None
    stop_block: str | None = None
    stop_port: str | None = None
    wall_time: float = 0.0
    n_steps: int = 0
    aliases: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    variant_status: list[dict[str, Any]] = field(default_factory=list)

    def _resolve(self, key: str) -> str:
        return self.aliases.get(key, key)

    def __getitem__(self, key: str) -> np.ndarray:
        key = self._resolve(key)
        try:
            return self.signals[key]
        except KeyError:
            import difflib

            close = difflib.get_close_matches(key, list(self.signals), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise KeyError(f"no recorded signal {key!r}{hint}") from None

    def __contains__(self, key: str) -> bool:
        return self._resolve(key) in self.signals

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def batch(self) -> int:
        return len(self.variants)

    def variant(self, i: int) -> dict[str, np.ndarray]:
        """Signals of variant ``i`` (batch axis removed)."""
        return {k: v[:, i] for k, v in self.signals.items()}

    def to_pandas(self, signals: list[str] | None = None):
        """A wide ``pandas.DataFrame``: the table ``blockrun export`` writes, one row per recorded row.

        Columns: ``variant`` (only in a batch: the variant's index, its rows variant-major),
        ``step`` (the runner step), ``t`` [s], then one float64 column per signal under its
        public name (a width-N signal as ``name[0]`` ... ``name[N-1]``), the stored values
        unchanged. ``signals``: globs (public names or aliases) selecting the signals; default all.

        ``df.attrs``: ``units`` (column -> unit, None where unknown; a command-line run stores
        them, :func:`runner.api.simulate` does not), ``variants`` (the swept values of each
        variant), ``name``, ``dt``, ``status``. Needs pandas (``pip install 'blockrun[pandas]'``).
        """
        try:
            import pandas as pd  # noqa: PLC0415
        except ImportError:
            raise ImportError(
                "Results.to_pandas() needs pandas, which is not installed: pip install 'blockrun[pandas]' "
                "(or pandas); `blockrun export` writes CSV and parquet without it"
            ) from None
        from .export import select_signals, table_columns  # noqa: PLC0415

        cols, units = table_columns(self, select_signals(self, signals, file=self.name))
        df = pd.DataFrame(cols, copy=False)
        df.attrs.update(units=units, variants=self.variants, name=self.name, dt=self.dt, status=self.status)
        return df

    def save(self, out_dir: str | Path) -> Path:
        """``<out>/results.npz``: ``t``, ``step`` and one array per signal under its public name.

        A plain ``.npz`` (``np.load`` reads it; ``__info__`` holds the rest as JSON): every signal
        at every recorded step, as the run made it (float64: a reader compares bit for bit), once
        (an alias is a name in ``aliases``, not a second array). Stored as they are, except the
        members that compress at little cost: the time axis, the step index and every held signal
        (:func:`_held`) are deflated at zlib level 1; the signals that change at every step
        hardly compress (by some 5 % at 20 times the CPU of writing them), so they are not.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "results.npz"
        info = {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            "variants": self.variants,
            "seeds": self.seeds,
            "dt": self.dt,
            "stop_time": self.stop_time,
            "stop_block": self.stop_block,
            "stop_port": self.stop_port,
            "meta": self.meta,
            "aliases": self.aliases,
            "variant_status": self.variant_status,
        }
        arrays = {"t": self.t, "step": self.steps, **self.signals}
        arrays["__info__"] = np.array(json.dumps(info, default=json_default))
        deflate = {"t", "step"} | {k for k, v in self.signals.items() if _held(np.asarray(v))}
        _write_npz(path, arrays, deflate)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Results":
        with np.load(path, allow_pickle=False) as z:
            info = json.loads(str(z["__info__"]))
            sig = {k: z[k] for k in z.files if k not in ("t", "step", "__info__")}
            return cls(
                name=info["name"],
                t=z["t"],
                signals=sig,
                variants=info["variants"],
                seeds=info["seeds"],
                dt=info["dt"],
                steps=z["step"],
                status=info["status"],
                message=info["message"],
                stop_time=info["stop_time"],
                stop_block=info["stop_block"],
                stop_port=info["stop_port"],
                aliases=info.get("aliases", {}),
                meta=info.get("meta", {}),
                variant_status=info.get("variant_status", []),
            )
