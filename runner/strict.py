"""Strict parameter values: a boolean is no number, NaN and infinity only where declared.

Pydantic's lax mode turns ``k: true`` into ``1.0`` and lets ``.nan`` through a ``float`` field
(and reports ``gt=0`` for it, not the NaN). :class:`StrictParams` is a base model whose two
field validators (``"*"``: every field of every subclass) refuse, before pydantic's coercion:

* a boolean where the field takes numbers but not booleans (also inside lists);
* NaN or +-inf in any number, unless the field declares ``allow_nonfinite=True`` in its
  ``json_schema_extra`` (what ``param(..., allow_nonfinite=True)`` will write);
* a ragged matrix in a ``list[list[...]]`` field (rows of different lengths);

and check again after coercion (``"nan"`` as a string becomes NaN there). The messages are in the
project's words; the loader adds the YAML path and the value.

Also here: the seed range (:data:`SEED_LIMIT`, :data:`Seed`, :func:`check_seed`,
:func:`seed_arg`), ``--set`` parsing (:func:`parse_set`) and the check that a file run as a
diagram is not a subsystem (:func:`refuse_subsystem`).
"""

from __future__ import annotations

import argparse
import math
import types
import typing
from typing import Annotated, Any

from pydantic import BaseModel, Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from .errors import DiagramError

__all__ = [
    "SEED_LIMIT",
    "Seed",
    "StrictParams",
    "check_finite",
    "check_matrix",
    "check_no_bool",
    "check_seed",
    "field_allows_nonfinite",
    "nonfinite_extra",
    "parse_set",
    "refuse_subsystem",
    "seed_arg",
]

SEED_LIMIT = 2**63
"""Seeds lie in [0, 2^63): they are stored as int64 (results.npz, the recording)."""


# ---------------------------------------------------------------------------------------------
# What an annotation accepts
# ---------------------------------------------------------------------------------------------


def _members(ann: Any) -> list[Any]:
    """The members of a union (``float | None`` -> [float, NoneType]); Annotated unwrapped."""
    origin = typing.get_origin(ann)
    if origin is Annotated:
        return _members(typing.get_args(ann)[0])
    if origin is typing.Union or origin is types.UnionType:
        out = []
        for a in typing.get_args(ann):
            out.extend(_members(a))
        return out
    return [ann]


def _takes(ann: Any, kind: type) -> bool:
    return any(m is kind for m in _members(ann))


def _takes_number(ann: Any) -> bool:
    return any(m in (float, int) for m in _members(ann))


def _list_item(ann: Any) -> Any | None:
    """The item annotation of a ``list[X]`` / ``tuple[X, ...]`` member, or None."""
    for m in _members(ann):
        if typing.get_origin(m) in (list, tuple, set, frozenset):
            args = [a for a in typing.get_args(m) if a is not Ellipsis]
            return args[0] if args else Any
    return None


def _is_matrix(ann: Any) -> bool:
    item = _list_item(ann)
    return item is not None and _list_item(item) is not None


# ---------------------------------------------------------------------------------------------
# The checks (plain functions, usable outside pydantic)
# ---------------------------------------------------------------------------------------------


def check_no_bool(value: Any, ann: Any) -> None:
    """Raise if ``value`` holds a boolean where ``ann`` takes a number but no boolean.

    ``ann`` is a field annotation: ``float``, ``int``, ``float | None``, ``list[float]``,
    ``list[list[float]]`` ... A field that also takes ``bool`` (``bool | float``) accepts them.

    Raises
    ------
    pydantic_core.PydanticCustomError
        ``bool_not_number``: "true/false is not a number".
    """
    if isinstance(value, bool):
        if _takes_number(ann) and not _takes(ann, bool) and not _takes(ann, Any):
            raise PydanticCustomError(
                "bool_not_number", "true/false is not a number; write the number (1.0 or 0.0)"
            )
        return
    if isinstance(value, (list, tuple)):
        item = _list_item(ann)
        if item is not None:
            for v in value:
                check_no_bool(v, item)


def _nonfinite_in(value: Any, depth: int = 0) -> float | None:
    """The first NaN or infinity in a number or (nested) list, or None."""
    if depth > 64:
        return None
    if isinstance(value, bool):
        return None
    if isinstance(value, (float, int)):
        return None if isinstance(value, int) or math.isfinite(value) else value
    if isinstance(value, (list, tuple)):
        for v in value:
            bad = _nonfinite_in(v, depth + 1)
            if bad is not None:
                return bad
        return None
    try:  # numpy scalars and arrays
        import numpy as np

        if isinstance(value, (np.ndarray, np.generic)) and np.issubdtype(
            np.asarray(value).dtype, np.floating
        ):
            a = np.asarray(value)
            bad = a[~np.isfinite(a)]
            return float(bad.flat[0]) if bad.size else None
    except ImportError:  # pragma: no cover
        pass
    return None


def check_finite(value: Any) -> None:
    """Raise if ``value`` (a number or nested list) holds NaN or +-inf.

    Raises
    ------
    pydantic_core.PydanticCustomError
        ``not_finite``: "must be a finite number".
    """
    bad = _nonfinite_in(value)
    if bad is not None:
        raise PydanticCustomError(
            "not_finite",
            "must be a finite number, not {bad}; this parameter takes no NaN or infinity",
            {"bad": _show(bad)},
        )


def _show(x: float) -> str:
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


def _check_text_number(value: Any, ann: Any) -> None:
    """A string that a number field would read as NaN or inf ("nan", "-inf") is refused too."""
    if isinstance(value, str) and _takes_number(ann) and not _takes(ann, str):
        try:
            x = float(value.strip())
        except ValueError:
            return
        if not math.isfinite(x):
            check_finite(x)


def check_matrix(value: Any, name: str = "the matrix") -> list[list[Any]]:
    """``value`` if it is a list of rows of equal length; else ValueError in the project's words.

    Parameters
    ----------
    value : a list of lists
    name : how the message names it (``"A"``)
    """
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{name} must be a matrix: a non-empty list of rows, e.g. [[1, 0], [0, 1]]")
    for i, row in enumerate(value):
        if not isinstance(row, (list, tuple)):
            raise ValueError(
                f"{name} must be a matrix (a list of rows): row {i + 1} is not a list; write [[1, 0], [0, 1]]"
            )
    n0 = len(value[0])
    for i, row in enumerate(value[1:], start=2):
        if len(row) != n0:
            raise ValueError(
                f"{name} is ragged: row {i} has {len(row)} entries, row 1 has {n0}; "
                "every row needs the same number of entries"
            )
    return value


def field_allows_nonfinite(field: Any) -> bool:
    """True when a pydantic FieldInfo declares ``allow_nonfinite`` in its ``json_schema_extra``."""
    extra = getattr(field, "json_schema_extra", None)
    return isinstance(extra, dict) and bool(extra.get("allow_nonfinite", False))


def nonfinite_extra(unit: str, allow_nonfinite: bool = False) -> dict[str, Any]:
    """The ``json_schema_extra`` of a parameter: what ``param()`` writes.

    ``param(default, unit, description, allow_nonfinite=False, **constraints)`` becomes
    ``Field(default, description=..., json_schema_extra=nonfinite_extra(unit, allow_nonfinite))``.
    """
    extra: dict[str, Any] = {"unit": unit}
    if allow_nonfinite:
        extra["allow_nonfinite"] = True
    return extra


# ---------------------------------------------------------------------------------------------
# The base model
# ---------------------------------------------------------------------------------------------


class StrictParams(BaseModel):
    """A pydantic base model whose fields take no booleans for numbers and no NaN/inf unless declared.

    Meant as the base of ``runner.block.BlockParams`` (``class BlockParams(StrictParams)``): the
    validators below apply to every field of every subclass, defaults included when the model
    sets ``validate_default=True``.
    """

    @field_validator("*", mode="before")
    @classmethod
    def _strict_before(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name) if info.field_name else None
        if field is None:  # pragma: no cover - pydantic always names the field
            return value
        check_no_bool(value, field.annotation)
        if not field_allows_nonfinite(field):
            check_finite(value)
            _check_text_number(value, field.annotation)
        if (
            _is_matrix(field.annotation)
            and isinstance(value, (list, tuple))
            and value
            and all(isinstance(r, (list, tuple)) for r in value)
        ):
            try:
                check_matrix(value, info.field_name)
            except ValueError as e:
                raise PydanticCustomError("ragged_matrix", str(e)) from None
        return value

    @field_validator("*", mode="after")
    @classmethod
    def _strict_after(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name) if info.field_name else None
        if field is not None and not field_allows_nonfinite(field):
            check_finite(value)  # "nan" as a string became NaN in pydantic's lax float
        return value


# ---------------------------------------------------------------------------------------------
# Seeds
# ---------------------------------------------------------------------------------------------

Seed = Annotated[int, Field(ge=0, lt=SEED_LIMIT)]
"""A seed: an integer in [0, 2^63) (``seed: Seed = Field(0, description=...)``)."""


def check_seed(value: Any) -> int:
    """``value`` as a seed, or ValueError saying what a seed is.

    Booleans, floats (even ``3.0``), strings and integers outside [0, 2^63) are refused.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"a seed is a whole number in [0, 2^63), not {value!r}")
    if not 0 <= value < SEED_LIMIT:
        raise ValueError(f"seed {value} is outside [0, 2^63); use a number from 0 to {SEED_LIMIT - 1}")
    return value


def seed_arg(text: str) -> int:
    """An ``argparse`` type for ``--seed``: a whole number in [0, 2^63)."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in [0, 2^63), not {text!r}") from None
    try:
        return check_seed(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# ---------------------------------------------------------------------------------------------
# --set
# ---------------------------------------------------------------------------------------------


def parse_set(item: str) -> tuple[str, Any]:
    """``"ctrl.eso.b0=0.03"`` -> ``("ctrl.eso.b0", 0.03)``; the value is read as YAML, safely.

    Raises
    ------
    DiagramError
        Without ``=``, with an empty block or
        parameter name (``.k=1``, ``g.=1``, ``a..b=1``) or with a value YAML cannot read as one
        plain value. ``sim.dt=...`` is a valid key (the run's settings).
    """
    from .yamlio import parse, printable

    shown = printable(item)
    key, eq, text = item.partition("=")
    key = key.strip()
    where = {"file": "<command line>"}
    if not eq or not key:
        raise DiagramError(
            f"--set {shown!r} is not of the form block.param=value",
            suggestion="e.g. --set ctrl.b0=0.028",
            **where,
        )
    parts = key.split(".")  # no dot: a parameter the diagram declares (the loader checks it)
    if any(not p.strip() for p in parts):
        raise DiagramError(
            f"--set {shown!r}: {printable(key)!r} has an empty name between its dots",
            suggestion="write block.param, sub.block.param or sub.param, e.g. --set ctrl.b0=0.028",
            **where,
        )
    if not all(q.strip().replace("_", "a").isalnum() for q in parts):
        raise DiagramError(
            f"--set {shown!r}: {printable(key)!r} is no dotted name of letters, digits and _",
            suggestion="write block.param, sub.block.param or sub.param, e.g. --set ctrl.b0=0.028",
            **where,
        )
    if not text.strip():
        raise DiagramError(
            f"--set {shown!r} gives no value",
            suggestion=f"e.g. --set {printable(key)}=1.0 (null for none)",
            **where,
        )
    try:
        value = parse(text, "<command line>", max_nodes=10_000).data
    except DiagramError:
        value = text  # not YAML: the plain text (a string parameter)
    if isinstance(value, dict):
        raise DiagramError(
            f"--set {shown!r}: the value is a mapping",
            suggestion="give a number, a string or a list; set the keys one by one",
            **where,
        )
    return key, value


# ---------------------------------------------------------------------------------------------
# A subsystem run as a diagram
# ---------------------------------------------------------------------------------------------


def refuse_subsystem(data: Any, label: str, lines: Any = None) -> None:
    """Raise when the top-level file is a subsystem (it declares ``inputs:`` or ``outputs:``).

    Call it in ``runner.diagram.load`` on the top-level file only (subsystem files are read by
    ``_flatten``), before the blocks are connected: otherwise the user sees "input acc_s.a is not
    connected" for a file that is fine as what it is.
    """
    if not isinstance(data, dict):
        return
    exposed = [k for k in ("inputs", "outputs") if data.get(k)]
    if not exposed:
        return
    key = exposed[0]
    line = lines.line((key,)) if lines is not None else None
    raise DiagramError(
        f"this is a subsystem (it declares {key}:); it cannot run on its own",
        file=label,
        path=key,
        line=line,
        suggestion="use it from a diagram: blocks: {ctrl: {type: subsystem, file: "
        "<this file>}}, and connect its inputs there",
    )
