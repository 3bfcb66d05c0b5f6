"""Lookup tables: piecewise-linear interpolation of a table over breakpoints (1-D and 2-D).

The breakpoints and table values are numbers a sweep may vary, per variant; the number of
breakpoints is structure (variants with tables of different sizes run as separate groups).
A single scenario (and compiled code) interpolates with a binary search on floats; a batch of
arrays (or a table that differs per variant) takes a vectorised path with the same formulas.
The choice is a test on the types (``isinstance(u, float)`` and the arrays' ``ndim``), which
numba resolves while compiling, so the compiled loop holds the float path only.
"""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = ["Lookup1D", "Lookup2D", "check_breakpoints"]

Extrapolation = Literal["clamp", "linear"]


def check_breakpoints(bp: list[float], name: str) -> None:
    """A clear error unless ``bp`` is finite and strictly increasing (at least two values)."""
    a = np.asarray(bp, dtype=np.float64)
    if a.size < 2:
        raise ValueError(f"{name} needs at least two values, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite numbers")
    bad = np.flatnonzero(np.diff(a) <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must be strictly increasing: {name}[{i}] = {a[i]:g} is followed by "
            f"{name}[{i + 1}] = {a[i + 1]:g}"
        )


# -- one scenario (Python floats, and compiled code) -------------------------------------------
def segment(u, bp) -> int:
    """The index k of the segment [bp[k], bp[k+1]] that interpolates at ``u`` (0 .. n-2).

    u < bp[1] (also below the table, and NaN) gives 0; u >= bp[n-2] gives n-2; otherwise
    bp[k] <= u < bp[k+1] (a binary search).
    """
    lo = 0
    hi = len(bp) - 2
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if u >= bp[mid]:
            lo = mid
        else:
            hi = mid - 1
    return lo


def fraction(u, bp, k: int, clamp: bool) -> float:
    """(u - bp[k]) / (bp[k+1] - bp[k]), limited to [0, 1] when ``clamp``."""
    f = (u - bp[k]) / (bp[k + 1] - bp[k])
    if clamp:
        if f < 0.0:
            return 0.0
        if f > 1.0:
            return 1.0
    return f


def interp1_scalar(u, bp, tab, clamp: bool) -> float:
    """y at one float ``u``: slope (u - bp[k]) + tab[k] on segment k (np.interp's formula)."""
    n = len(bp)
    if clamp:
        if u <= bp[0]:
            return float(tab[0])
        if u >= bp[n - 1]:
            return float(tab[n - 1])
    k = segment(u, bp)
    slope = (tab[k + 1] - tab[k]) / (bp[k + 1] - bp[k])
    return float(slope * (u - bp[k]) + tab[k])


def interp2_scalar(u1, u2, rb, cb, tab, clamp: bool) -> float:
    """Bilinear interpolation at one point (u1 over the rows, u2 over the columns)."""
    i = segment(u1, rb)
    j = segment(u2, cb)
    fr = fraction(u1, rb, i, clamp)
    fc = fraction(u2, cb, j, clamp)
    top = (1.0 - fc) * tab[i, j] + fc * tab[i, j + 1]
    bottom = (1.0 - fc) * tab[i + 1, j] + fc * tab[i + 1, j + 1]
    return float((1.0 - fr) * top + fr * bottom)


# -- a batch of arrays (Python backend) --------------------------------------------------------
def _segments(u: np.ndarray, bp: np.ndarray) -> np.ndarray:
    """Per element, the segment index of :func:`segment` (bp broadcast to u.shape + (n,))."""
    return np.sum(bp[..., 1:-1] <= u[..., None], axis=-1)


def _take(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    return np.take_along_axis(a, k[..., None], axis=-1)[..., 0]


def _fractions(u, bp, k, clamp: bool) -> np.ndarray:
    b0 = _take(bp, k)
    f = (u - b0) / (_take(bp, k + 1) - b0)
    return np.clip(f, 0.0, 1.0) if clamp else f


def interp1_batch(u, bp, tab, clamp: bool) -> np.ndarray:
    """:func:`interp1_scalar` elementwise: u of shape S (or a float), bp and tab (n,) or S + (n,)."""
    u = np.asarray(u, dtype=np.float64)
    bp, tab = np.asarray(bp, dtype=np.float64), np.asarray(tab, dtype=np.float64)
    shape = np.broadcast_shapes(u.shape, bp.shape[:-1], tab.shape[:-1])
    n = bp.shape[-1]
    u = np.broadcast_to(u, shape)
    bp = np.broadcast_to(bp, shape + (n,))
    tab = np.broadcast_to(tab, shape + (n,))
    k = _segments(u, bp)
    b0, t0 = _take(bp, k), _take(tab, k)
    y = (_take(tab, k + 1) - t0) / (_take(bp, k + 1) - b0) * (u - b0) + t0
    if clamp:
        y = np.where(u <= bp[..., 0], tab[..., 0], y)
        y = np.where(u >= bp[..., n - 1], tab[..., n - 1], y)
    return y


def interp2_batch(u1, u2, rb, cb, tab, clamp: bool) -> np.ndarray:
    """:func:`interp2_scalar` elementwise (tab (r, c) or S + (r, c))."""
    u1, u2 = np.asarray(u1, dtype=np.float64), np.asarray(u2, dtype=np.float64)
    rb, cb, tab = (np.asarray(a, dtype=np.float64) for a in (rb, cb, tab))
    shape = np.broadcast_shapes(u1.shape, u2.shape, rb.shape[:-1], cb.shape[:-1], tab.shape[:-2])
    r, c = rb.shape[-1], cb.shape[-1]
    u1, u2 = np.broadcast_to(u1, shape), np.broadcast_to(u2, shape)
    rb, cb = np.broadcast_to(rb, shape + (r,)), np.broadcast_to(cb, shape + (c,))
    tab = np.broadcast_to(tab, shape + (r, c))
    i, j = _segments(u1, rb), _segments(u2, cb)
    fr, fc = _fractions(u1, rb, i, clamp), _fractions(u2, cb, j, clamp)

    def row(k):  # the table row k (per element): shape + (c,)
        return np.take_along_axis(tab, k[..., None, None], axis=-2)[..., 0, :]

    top_row, bottom_row = row(i), row(i + 1)
    top = (1.0 - fc) * _take(top_row, j) + fc * _take(top_row, j + 1)
    bottom = (1.0 - fc) * _take(bottom_row, j) + fc * _take(bottom_row, j + 1)
    return (1.0 - fr) * top + fr * bottom


def interp1(u, bp, tab, clamp: bool):
    if isinstance(u, float) and bp.ndim == 1 and tab.ndim == 1:
        return interp1_scalar(u, bp, tab, clamp)
    return interp1_batch(u, bp, tab, clamp)


def interp2(u1, u2, rb, cb, tab, clamp: bool):
    if isinstance(u1, float) and isinstance(u2, float) and rb.ndim == 1 and cb.ndim == 1 and tab.ndim == 2:
        return interp2_scalar(u1, u2, rb, cb, tab, clamp)
    return interp2_batch(u1, u2, rb, cb, tab, clamp)


def _with_sizes(key: str, **sizes: int) -> str:
    """A structure key extended by table sizes (the sizes are structure, the numbers are not)."""
    return json.dumps({"params": json.loads(key), "sizes": sizes}, sort_keys=True)


@register("lookup_1d")
class Lookup1D(Block):
    """y = table[k] + (table[k+1] - table[k]) (u - bp[k]) / (bp[k+1] - bp[k]) for bp[k] <= u < bp[k+1].

    Piecewise-linear interpolation of ``table`` over ``breakpoints`` (strictly increasing, one
    table value per breakpoint, at least two). Outside the breakpoints, ``extrapolation: clamp``
    (the default) holds the end values (y = table[0] for u <= bp[0], table[-1] for u >= bp[-1]:
    ``np.interp``'s convention), ``linear`` extends the first or last segment. A NaN input gives
    NaN. Stateless; y reads u directly. The numbers may be swept; the number of breakpoints is
    structure (a sweep over tables of different sizes runs one group per size).

    .. code-block:: yaml

        curve: {type: lookup_1d, params: {breakpoints: [0.0, 1.0, 2.0], table: [0.0, 0.5, 3.0]}}
    """

    class Params(BlockParams):
        breakpoints: list[float] = param(
            [-1.0, 0.0, 1.0], "-", "input values, strictly increasing (units of u)", min_length=2
        )
        table: list[float] = param(
            [-1.0, 0.0, 2.0], "-", "output at each breakpoint (units of y)", min_length=2
        )
        extrapolation: Extrapolation = param(
            "clamp", "-", "outside the breakpoints: hold the ends, or extend"
        )

        @model_validator(mode="after")
        def _table(self):
            check_breakpoints(self.breakpoints, "breakpoints")
            if len(self.table) != len(self.breakpoints):
                raise ValueError(
                    f"table has {len(self.table)} values for {len(self.breakpoints)} breakpoints "
                    "(one value per breakpoint)"
                )
            if not np.all(np.isfinite(self.table)):
                raise ValueError("table values must be finite")
            return self

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    @classmethod
    def structure_key(cls, params: BlockParams) -> str:
        return _with_sizes(super().structure_key(params), n=len(params.breakpoints))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "bp": np.array(params.breakpoints, dtype=np.float64),
            "tab": np.array(params.table, dtype=np.float64),
            "clamp": params.extrapolation == "clamp",
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (interp1(u[0], p.bp, p.tab, p.clamp),)


@register("lookup_2d")
class Lookup2D(Block):
    """y = bilinear interpolation of table[i][j] over (row_breakpoints[i], col_breakpoints[j]) at (u1, u2).

    In the cell r[i] <= u1 < r[i+1], c[j] <= u2 < c[j+1], with a = (u1 - r[i]) / (r[i+1] - r[i])
    and b = (u2 - c[j]) / (c[j+1] - c[j]):
    y = (1-a)(1-b) T[i][j] + (1-a) b T[i][j+1] + a (1-b) T[i+1][j] + a b T[i+1][j+1].
    ``table`` has one row per row breakpoint (input ``u1``) and one column per column breakpoint
    (input ``u2``); both breakpoint lists are strictly increasing, at least two values each.
    Outside, ``clamp`` (the default) evaluates at the inputs limited to the table's range,
    ``linear`` extends the edge cell's bilinear form. A NaN input gives NaN. Stateless; y reads
    both inputs directly. The numbers may be swept; the table's size is structure.

    .. code-block:: yaml

        map: {type: lookup_2d, params: {row_breakpoints: [0, 1], col_breakpoints: [0, 10, 20],
                                        table: [[0, 1, 4], [2, 3, 8]]}}
    """

    class Params(BlockParams):
        row_breakpoints: list[float] = param(
            [0.0, 1.0], "-", "values of u1, strictly increasing", min_length=2
        )
        col_breakpoints: list[float] = param(
            [0.0, 1.0, 2.0], "-", "values of u2, strictly increasing", min_length=2
        )
        table: list[list[float]] = param(
            [[0.0, 1.0, 4.0], [2.0, 3.0, 8.0]],
            "-",
            "output values: one row per row breakpoint, one column per column breakpoint",
            min_length=2,
        )
        extrapolation: Extrapolation = param(
            "clamp", "-", "outside the breakpoints: hold the edges, or extend"
        )

        @model_validator(mode="after")
        def _table(self):
            check_breakpoints(self.row_breakpoints, "row_breakpoints")
            check_breakpoints(self.col_breakpoints, "col_breakpoints")
            r, c = len(self.row_breakpoints), len(self.col_breakpoints)
            if len(self.table) != r:
                raise ValueError(f"table has {len(self.table)} rows for {r} row_breakpoints (one row each)")
            for i, row in enumerate(self.table):
                if len(row) != c:
                    raise ValueError(
                        f"table row {i} has {len(row)} values for {c} col_breakpoints (one value each)"
                    )
            if not np.all(np.isfinite(np.asarray(self.table, dtype=np.float64))):
                raise ValueError("table values must be finite")
            return self

    inputs = (Port("u1", description="the row input"), Port("u2", description="the column input"))
    outputs = (Port("y"),)

    @classmethod
    def structure_key(cls, params: BlockParams) -> str:
        return _with_sizes(
            super().structure_key(params), rows=len(params.row_breakpoints), cols=len(params.col_breakpoints)
        )

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "rb": np.array(params.row_breakpoints, dtype=np.float64),
            "cb": np.array(params.col_breakpoints, dtype=np.float64),
            "tab": np.array(params.table, dtype=np.float64),
            "clamp": params.extrapolation == "clamp",
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (interp2(u[0], u[1], p.rb, p.cb, p.tab, p.clamp),)
