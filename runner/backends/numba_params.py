"""Parameters, states and signals of a diagram as data a numba-compiled loop can take.

A block's prepared parameters (``Block.prepare``, per variant) reach its functions as one named
tuple per scenario, built inside the compiled loop from data, so a sweep or a tune range over any
number never recompiles and never leaves the compiled loop:

- ``"a"``: a field that is a float in every variant comes from a ``(B, n)`` float array (one row
  per variant);
- ``"v"``: a numpy array (a matrix, a vector; the Kalman filter's ``R``) is stacked to
  ``(B, *shape)`` and each scenario gets its slice (the same shape in every variant);
- ``"t"``: a tuple (or list) of floats is stacked to ``(B, n)`` and each scenario's tuple is
  rebuilt from its row (the same length in every variant);
- ``"s"``: every other field (an int, a bool, a string, a mixed or nested tuple, ``None``) must be
  equal across the batch and comes from a tuple of constants.

Which kind a field is depends on its type only, never on whether its values differ, so a single
run and a sweep of the same structure share one compiled loop. Lists become tuples (numba has no
reflected lists in named tuples).
"""

from __future__ import annotations

import keyword
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from runner.engine.values import same_value

__all__ = ["NotCompilable", "BlockParamsData", "block_params_data", "numba_value"]


class NotCompilable(Exception):
    """A block (or its parameters) uses something the compiled backend cannot take."""

    def __init__(self, block: str, type_name: str, reason: str):
        self.block, self.type_name, self.reason = block, type_name, reason
        super().__init__(f"block {block} ({type_name}): {reason}")


@dataclass(frozen=True)
class BlockParamsData:
    """One block's parameter fields: ``source[i]`` is ``(kind, index, length)`` (module docstring).

    ``"a"``: column ``index`` of ``array``; ``"s"``: ``static[index]``; ``"v"``: ``stacked[index]``
    (``(B, *shape)``) at the scenario's row; ``"t"``: the ``length`` floats of row ``s`` of
    ``stacked[index]`` (``(B, length)``) as a tuple.
    """

    fields: tuple[str, ...]
    source: tuple[tuple[str, int, int], ...]
    array: np.ndarray  # (B, number of float fields)
    static: tuple
    stacked: tuple[np.ndarray, ...]  # the "v" and "t" fields, (B, ...) each
    namespaces: tuple[SimpleNamespace, ...]  # per variant, for initial_state in Python

    def first(self, cls) -> Any:
        """The named tuple ``cls`` of variant 0 (what the loop builds for scenario 0)."""
        return cls(*(self.value(i, 0) for i in range(len(self.fields))))

    def value(self, i: int, s: int) -> Any:
        """Field ``i`` as scenario ``s``'s loop sees it."""
        kind, j, n = self.source[i]
        if kind == "a":
            return self.array[s, j]
        if kind == "v":
            return self.stacked[j][s]
        if kind == "t":
            return tuple(self.stacked[j][s, m] for m in range(n))
        return self.static[j]


def _is_float(v: Any) -> bool:
    return isinstance(v, (float, np.floating)) and not isinstance(v, bool)


def numba_value(v: Any, where: str) -> Any:
    """``v`` as a value numba types: lists to tuples, arrays to contiguous float arrays."""
    if v is None or isinstance(v, (bool, int, float, str, np.integer, np.floating, np.bool_)):
        return v
    if isinstance(v, np.ndarray):
        return np.ascontiguousarray(v, dtype=float) if v.dtype.kind in "fiub" else _unsupported(v, where)
    if isinstance(v, (list, tuple)):
        return tuple(numba_value(e, where) for e in v)
    return _unsupported(v, where)


def _unsupported(v: Any, where: str):
    raise TypeError(
        f"{where} is a {type(v).__name__}, which compiled code cannot take "
        "(use floats, ints, bools, strings, tuples or numpy arrays)"
    )


def _float_tuple(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(_is_float(e) for e in v)


def _float_array(v: Any) -> bool:
    return isinstance(v, np.ndarray) and v.ndim >= 1 and v.dtype.kind in "fiub"


def block_params_data(name: str, block, per_variant: list[dict[str, Any]]) -> BlockParamsData:
    """Split the prepared parameters of ``block`` (one dict per variant) into arrays and constants."""
    keys = tuple(per_variant[0])
    bad = [k for k in keys if not k.isidentifier() or keyword.iskeyword(k) or k.startswith("_")]
    if bad:
        raise NotCompilable(name, block.type_name, f"prepared parameter name {bad[0]!r} is not a field name")
    source: list[tuple[str, int, int]] = []
    columns: list[list[float]] = []
    static: list[Any] = []
    stacked: list[np.ndarray] = []

    def refuse(k: str, why: str):
        raise NotCompilable(name, block.type_name, f"parameter {k!r} {why}")

    for k in keys:
        vals = [p[k] for p in per_variant]
        if all(_is_float(v) for v in vals):
            source.append(("a", len(columns), 0))
            columns.append([float(v) for v in vals])
        elif _float_array(vals[0]) or _float_tuple(vals[0]):
            tup = _float_tuple(vals[0])
            kind = _float_tuple if tup else _float_array
            if not all(kind(v) for v in vals):
                refuse(k, "is an array in some variants and not in others")
            arrays = [np.asarray(v, dtype=float) for v in vals]
            if any(a.shape != arrays[0].shape for a in arrays):
                refuse(k, f"has shape {arrays[0].shape} in one variant and {_other_shape(arrays)} in another")
            source.append(("t" if tup else "v", len(stacked), len(vals[0]) if tup else 0))
            stacked.append(np.ascontiguousarray(np.stack(arrays)))
        else:
            if not all(same_value(vals[0], v) for v in vals[1:]):
                refuse(
                    k,
                    "differs across the batch and is not a number, an array or a tuple of floats in "
                    "every variant (ints, strings and flags are structure: run those variants as "
                    "separate groups)",
                )
            try:
                static.append(numba_value(vals[0], f"parameter {k!r}"))
            except TypeError as e:
                raise NotCompilable(name, block.type_name, str(e)) from None
            source.append(("s", len(static) - 1, 0))
    array = np.array(columns, dtype=float).T.copy() if columns else np.zeros((len(per_variant), 0))
    return BlockParamsData(
        fields=keys,
        source=tuple(source),
        array=np.ascontiguousarray(array),
        static=tuple(static),
        stacked=tuple(stacked),
        namespaces=tuple(SimpleNamespace(**p) for p in per_variant),
    )


def _other_shape(arrays: list[np.ndarray]) -> tuple[int, ...]:
    return next(a.shape for a in arrays if a.shape != arrays[0].shape)
