"""Parameters, states and signals of a diagram as data a numba-compiled loop can take.

A block's prepared parameters (``Block.prepare``, per variant) reach its functions as one named
tuple per scenario: the fields that are floats in every variant come from a ``(B, n)`` float
array (one row per variant, so a sweep never recompiles), every other field (an int, a bool, a
string, a tuple, an array, ``None``) must be equal across the batch and comes from a tuple of
constants. Lists become tuples (numba has no reflected lists in named tuples).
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
    """One block's parameter fields: ``source[i]`` is ``("a", column)`` or ``("s", index)``."""

    fields: tuple[str, ...]
    source: tuple[tuple[str, int], ...]
    array: np.ndarray  # (B, number of float fields)
    static: tuple
    namespaces: tuple[SimpleNamespace, ...]  # per variant, for initial_state in Python

    def first(self, cls) -> Any:
        """The named tuple ``cls`` of variant 0 (what the loop builds for scenario 0)."""
        return cls(*(self.array[0, i] if kind == "a" else self.static[i] for kind, i in self.source))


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


def block_params_data(name: str, block, per_variant: list[dict[str, Any]]) -> BlockParamsData:
    """Split the prepared parameters of ``block`` (one dict per variant) into array and constants."""
    keys = tuple(per_variant[0])
    bad = [k for k in keys if not k.isidentifier() or keyword.iskeyword(k) or k.startswith("_")]
    if bad:
        raise NotCompilable(name, block.type_name, f"prepared parameter name {bad[0]!r} is not a field name")
    source, columns, static = [], [], []
    for k in keys:
        vals = [p[k] for p in per_variant]
        if all(_is_float(v) for v in vals):
            source.append(("a", len(columns)))
            columns.append([float(v) for v in vals])
            static.append(None)
            continue
        if not all(same_value(vals[0], v) for v in vals[1:]):
            raise NotCompilable(
                name,
                block.type_name,
                f"parameter {k!r} differs across the batch and is "
                "not a float in every variant; run those variants as separate groups",
            )
        try:
            static.append(numba_value(vals[0], f"parameter {k!r}"))
        except TypeError as e:
            raise NotCompilable(name, block.type_name, str(e)) from None
        source.append(("s", len(static) - 1))
    array = np.array(columns, dtype=float).T.copy() if columns else np.zeros((len(per_variant), 0))
    return BlockParamsData(
        fields=keys,
        source=tuple(source),
        array=np.ascontiguousarray(array),
        static=tuple(static),
        namespaces=tuple(SimpleNamespace(**p) for p in per_variant),
    )
