"""YAML text in, with source locations out: safe parsing, line numbers of YAML paths, and the one
translator from pydantic's validation errors to :class:`~runner.errors.DiagramError`."""

from __future__ import annotations

import contextlib
import contextvars
import difflib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from .. import yamlio
from ..errors import DiagramError
from ..yamlio import LineMap
from .models import DiagramSpec

__all__ = [
    "YamlLines",
    "format_path",
    "parse_path",
    "read_text",
    "parse",
    "parse_data",
    "validate_spec",
    "InputLimits",
    "input_limits",
    "plain_data",
    "Wording",
    "translate",
    "from_validation",
    "parse_value",
]


def format_path(loc) -> str:
    """``("blocks", "eso", "params", "b0")`` -> ``"blocks.eso.params.b0"``; indices as ``[3]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def parse_path(path: str | list) -> list:
    """The inverse of :func:`format_path`: ``"connections[3].to"`` -> ``["connections", 3, "to"]``."""
    loc: list = []
    for seg in str(path).replace("]", "").split("."):
        if "[" in seg:
            head, *idx = seg.split("[")
            if head:
                loc.append(head)
            loc.extend(int(i) for i in idx)
        elif seg:
            loc.append(seg)
    return loc


class YamlLines:
    """YAML path -> line number (1-based), from the composed node tree of one parse.

    Built from a :class:`runner.yamlio.LineMap` (the tree of the parse that read the file, so the
    text is parsed once) or, for compatibility, from a text (parsed here).
    """

    def __init__(self, text: "str | LineMap | None" = None):
        if isinstance(text, LineMap):
            self._map = text
        elif text is None:
            self._map = LineMap(None)
        else:
            self._map = LineMap.from_text(text)

    @property
    def root(self):
        return self._map.root

    def line(self, loc) -> int | None:
        """The line of the deepest node of ``loc`` that exists (1-based), or None."""
        return self._map.line(loc)


@dataclass
class InputLimits:
    """The input bounds of one load: the largest file (bytes) and the most YAML nodes per file."""

    max_bytes: int = yamlio.MAX_BYTES
    max_nodes: int = yamlio.MAX_NODES

    @classmethod
    def from_mib(cls, mib: float | None) -> "InputLimits":
        """``--max-input MB``: the file size limit, and the node limit scaled with it."""
        if mib is None:
            return cls()
        max_bytes = int(mib * 1024 * 1024)
        return cls(max_bytes, max(1000, int(yamlio.MAX_NODES * max_bytes / yamlio.MAX_BYTES)))


_LIMITS: contextvars.ContextVar[InputLimits] = contextvars.ContextVar("blockrun_input_limits")


@contextlib.contextmanager
def input_limits(limits: InputLimits | None):
    """Apply ``limits`` to every file read and parsed in the ``with`` block."""
    token = _LIMITS.set(limits or InputLimits())
    try:
        yield
    finally:
        _LIMITS.reset(token)


def _limits() -> InputLimits:
    return _LIMITS.get(InputLimits())


def read_text(path: Path, label: str, *, at: dict | None = None) -> str:
    """The file's text (a regular UTF-8 file below the size limit); problems reported at ``at``
    (the parent's ``file:`` key) when given."""
    return yamlio.read_text(path, label, at=at, max_bytes=_limits().max_bytes)


def parse_data(text: str, label: str) -> tuple[Any, YamlLines]:
    """YAML text -> (data, line index), parsed once (duplicate keys, node bound, safe tags)."""
    parsed = yamlio.parse(text, label, max_nodes=_limits().max_nodes)
    return parsed.data, YamlLines(parsed.lines)


def parse(text: str, label: str) -> tuple[DiagramSpec, str, YamlLines]:
    """YAML text -> (validated spec, text, line index); every problem one DiagramError."""
    data, lines = parse_data(text, label)
    return validate_spec(data, label, lines), text, lines


def validate_spec(data: Any, label: str, lines: YamlLines) -> DiagramSpec:
    """The parsed data of a diagram file as a :class:`DiagramSpec`."""
    if not isinstance(data, dict):
        raise DiagramError(
            "a diagram must be a mapping with `name`, `blocks` and `connections`",
            file=label,
            suggestion="see diagrams/ for examples",
        )
    try:
        return DiagramSpec.model_validate(data)
    except ValidationError as e:
        raise from_validation(e, data, file=label, lines=lines) from None
    except RecursionError:
        raise DiagramError(
            "the diagram is nested too deeply",
            file=label,
            suggestion="a diagram needs only a few levels of nesting",
        ) from None


def parse_value(text: str) -> Any:
    """A ``--set`` value: YAML scalars and lists (``1e-3``, ``[1, 2]``, ``true``), safely."""
    try:
        return yamlio.parse(text, "<command line>", max_nodes=10_000).data
    except DiagramError:
        return text


def plain_data(v: Any, depth: int = 0) -> Any:
    """numpy scalars and arrays in a dict diagram to plain Python (what YAML can hold)."""
    if depth > 200:
        raise RecursionError
    if isinstance(v, dict):
        return {(plain_data(k, depth + 1)): plain_data(e, depth + 1) for k, e in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain_data(e, depth + 1) for e in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    return v


# ---------------------------------------------------------------------------------------------
# pydantic errors -> DiagramError (the one translator)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Wording:
    """How a section names its keys in messages.

    ``noun`` names a key ("key", "parameter"), ``owner`` follows it ("in recording:", "for block
    type gain"), ``model`` lists the known keys for a did-you-mean, ``hints`` gives per-key advice
    for a bad value and ``value_hint`` the advice otherwise.
    """

    noun: str = "key"
    owner: str = ""
    known_label: str = "known keys"
    model: type[BaseModel] | None = None
    value_hint: str = "fix the value"
    missing_hint: str = "add it"
    hints: tuple[tuple[str, str], ...] = ()


PLAIN = Wording()


def _document_loc(raw_loc: tuple, data: Any) -> tuple:
    """pydantic's error location with its union-member tags removed: only keys in the document."""
    out: list = []
    node = data
    for i, part in enumerate(raw_loc):
        last = i == len(raw_loc) - 1
        if part == "[key]":
            if out and not isinstance(out[-1], str):
                out[-1] = str(out[-1])  # a mapping key that YAML read as a number
            continue
        if isinstance(node, dict):
            if part in node:
                out.append(part)
                node = node[part]
            elif last:
                out.append(part)  # a missing key
            continue
        if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            out.append(part)
            node = node[part]
    return tuple(out)


def _pick(e: ValidationError) -> dict:
    """A union reports one error per member: the deepest one is the informative one."""
    errs = e.errors()
    return max(errs, key=lambda x: (len(x["loc"]), -errs.index(x)))


def translate(e: ValidationError, data: Any, wording: Wording = PLAIN) -> tuple[str, str, tuple]:
    """(message, suggestion, location in the document) of a validation error of ``data``."""
    err = _pick(e)
    loc = _document_loc(tuple(err["loc"]), data)
    key = str(loc[-1]) if loc else ""
    owner = f" {wording.owner}" if wording.owner else ""
    if err["type"] == "extra_forbidden":
        known = list(wording.model.model_fields) if wording.model is not None and len(loc) == 1 else []
        close = difflib.get_close_matches(key, known, n=1)
        sugg = (
            f"did you mean '{close[0]}'?"
            if close
            else f"{wording.known_label}: {', '.join(known) or 'none'}"
            if wording.model is not None and len(loc) == 1
            else "remove it or check its spelling"
        )
        return f"unknown {wording.noun} {key!r}{owner}", sugg, loc
    if err["type"] == "missing":
        noun = "" if wording.noun == "key" else f"{wording.noun} "
        return f"{noun}{key!r} is required{owner}", wording.missing_hint, loc
    msg = err["msg"].removeprefix("Value error, ")
    if "input" in err and not isinstance(err["input"], (dict, list)):
        msg += f" (got {err['input']!r})"
    top = str(loc[0]) if loc else ""
    return msg, dict(wording.hints).get(top, wording.value_hint), loc


def from_validation(
    e: ValidationError,
    data: Any,
    *,
    file: str,
    lines: YamlLines,
    prefix: tuple = (),
    wording: Wording = PLAIN,
) -> DiagramError:
    """The DiagramError of a validation error of ``data``, found at ``prefix`` in the file."""
    msg, sugg, loc = translate(e, data, wording)
    full = tuple(prefix) + loc
    return DiagramError(msg, file=file, path=format_path(full), line=lines.line(full), suggestion=sugg)
