"""Data as a source: the columns of a CSV or ``.npz`` file, interpolated in time."""

from __future__ import annotations

import re
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np
from pydantic import field_validator, model_validator

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register
from runner.diagram.datafile import DataFileError, Table, read_table

__all__ = ["FromFile"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
MAX_COLUMNS = 256


@register("from_file")
class FromFile(Block):
    """y_i(t) = column i of the file at time t: linear (or zero-order-hold) interpolation of (t_k, y_ik).

    One scalar output per name in ``columns``, read from a CSV file with a header row or a
    ``.npz`` of named 1-D arrays, over the time column ``time_column`` (strictly increasing).

    * ``linear``: y(t) = (1 - w) y_k + w y_(k+1), w = (t - t_k) / (t_(k+1) - t_k) on
      t_k <= t < t_(k+1); exactly y_k at t = t_k.
    * ``zoh``: y(t) = y_k on t_k <= t < t_(k+1) (the last sample at or before t).

    Outside the data's time range the values are never extrapolated: before the first sample the
    block gives the first row, after the last one the last row (``outside: hold``). With
    ``outside: error`` the load refuses a run that would read outside the data: the data must
    start at or before t = 0 and end at or after the run's last step.

    ``sample_time`` (None by default) makes the block discrete: the file is read at each sample
    hit (every runner step for 0, else every ``sample_time`` s, a multiple of dt) and the value
    held until the next hit, so every solver stage of a step sees the value at the step's start,
    as it sees the output of a discrete block (``iso8608_road``). Without it the file is read at
    each stage's own time (a continuous signal).

    ``file`` is resolved relative to the diagram (or subsystem) file that names it and read once
    per load (checked like a diagram file: a regular file within the input limit, ``--max-input``);
    the data reach the loop as numpy arrays and each evaluation is a binary search (its cost grows
    with log of the rows, not with them). ``units`` gives columns a unit (default: any).

    .. code-block:: yaml

        profile: {type: from_file, params: {file: data/step_profile.csv, columns: [u], interpolation: zoh}}
    """

    class Params(BlockParams):
        file: str = param(
            ..., "-", "CSV (header row) or .npz file, relative to the diagram that names it", min_length=1
        )
        columns: list[str] = param(
            ...,
            "-",
            "the columns to output, one port each (the port names)",
            min_length=1,
            max_length=MAX_COLUMNS,
        )
        time_column: str = param(
            "t", "-", "the column of the sample times (s), strictly increasing", min_length=1
        )
        interpolation: Literal["linear", "zoh"] = param(
            "linear", "-", "between samples: linear, or hold (zoh)"
        )
        outside: Literal["hold", "error"] = param(
            "hold", "-", "outside the data's time range: hold the first/last row, or refuse the run at load"
        )
        units: dict[str, str] | None = param(
            None, "-", "unit of each column that has one ({zr: m}; default any)"
        )
        sample_time: float | None = param(
            None,
            "s",
            "None: read at every solver stage; 0: at each runner step, held; Ts: every Ts s, held",
            ge=0,
        )

        @field_validator("columns")
        @classmethod
        def _names(cls, v: list[str]) -> list[str]:
            for c in v:
                if not _NAME.match(c):
                    raise ValueError(
                        f"column {c!r} is no port name (letters, digits and _, not first a digit)"
                    )
            dup = sorted({c for c in v if v.count(c) > 1})
            if dup:
                raise ValueError(f"column {dup[0]!r} is named twice")
            return v

        @model_validator(mode="after")
        def _consistent(self):
            if self.time_column in self.columns:
                raise ValueError(f"the time column {self.time_column!r} cannot also be an output column")
            extra = sorted(set(self.units or {}) - set(self.columns))
            if extra:
                raise ValueError(f"units names {extra[0]!r}, which is not in columns")
            return self

    # every parameter decides the structure or the data (one read per structural group)
    structural = ("file", "columns", "time_column")
    feedthrough = {}
    data_file_param = "file"  # runner.diagram.datafile resolves, reads and checks it at load

    def configure(self, params: BlockParams) -> None:
        units = params.units or {}
        self.outputs = tuple(
            Port(c, unit=units.get(c), description=f"column {c} of the file") for c in params.columns
        )
        self.sample_time = params.sample_time

    @classmethod
    def check_data(cls, params: BlockParams, table: Table, t_stop: float | None) -> None:
        """Raise :class:`DataFileError` if ``table`` does not serve ``params`` (``t_stop``: the run's end)."""
        what = f"data file {table.label!r}"
        have = ", ".join(table.names)
        for key, names in (("time_column", [params.time_column]), ("columns", params.columns)):
            missing = [c for c in names if c not in table.columns]
            if missing:
                raise DataFileError(
                    f"{what} has no column {missing[0]!r} (its columns: {have})",
                    key=key,
                    suggestion="name columns the file has",
                )
        t = table.columns[params.time_column]
        if len(t) < 2:
            raise DataFileError(
                f"{what} has {len(t)} row(s); interpolation needs at least 2", suggestion="add rows"
            )
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = int(bad[0])
            raise DataFileError(
                f"{what}: time column {params.time_column!r} is not strictly increasing "
                f"(data row {k + 2}: {float(t[k + 1])!r} after {float(t[k])!r})",
                key="time_column",
                suggestion="sort the rows by time and remove repeated times",
            )
        if params.outside == "error" and t_stop is not None:
            tol = 1e-12 * max(1.0, abs(t_stop))
            if t[0] > tol or t[-1] < t_stop - tol:
                raise DataFileError(
                    f"{what} covers t = {t[0]:g} to {t[-1]:g} s, the run reads t = 0 to {t_stop:g} s "
                    "(outside: error)",
                    key="outside",
                    suggestion="shorten the run (sim.t_end), extend the data, or use outside: hold",
                )

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        table = read_table(params.file)  # cached: the load has read and checked it already
        cols = tuple(params.columns)

        def arrays():
            type(self).check_data(params, table, None)
            ts = np.ascontiguousarray(table.columns[params.time_column], dtype=float)
            if len(cols) == 1:  # one column: a 1-D array, so a row is a float
                ys = np.ascontiguousarray(table.columns[cols[0]], dtype=float)
            else:  # rows of the columns: (rows, n)
                ys = np.ascontiguousarray(np.column_stack([table.columns[c] for c in cols]), dtype=float)
            return (ts, ys)

        # the same arrays for every variant (one copy per batch, under both backends)
        data = table.derived(("from_file", params.time_column, cols), arrays)
        return {"data": data, "zoh": params.interpolation == "zoh", "index": tuple(range(len(cols)))}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        ts, ys = p.data
        return ops.unstack(_sample(ts, ys, t, p.zoh), p.index)


def _sample(ts, ys, t, zoh):
    """Row of ``ys`` at time ``t``: held (``zoh``) or linearly interpolated, held outside ``ts``."""
    n = ts.shape[0]
    j = np.searchsorted(ts, t, side="right")  # how many sample times are <= t: a binary search
    if zoh:
        return ys[max(j - 1, 0)]
    k = min(max(j - 1, 0), n - 2)
    w = (t - ts[k]) / (ts[k + 1] - ts[k])
    w = min(max(w, 0.0), 1.0)
    return ys[k] * (1.0 - w) + ys[k + 1] * w
