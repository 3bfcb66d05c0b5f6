"""Parameters a diagram or subsystem file declares (``params:``) and its blocks use as ``$name``.

A subsystem file says once what its blocks share::

    params:
      b0: {default: 0.0279, unit: 1/kg, bounds: [0, null], description: input gain of the ESO and the DRS}
    blocks:
      eso: {type: extended_state_observer, params: {b0: $b0}}
      drs: {type: disturbance_rejection, params: {b0: $b0}}

Where the subsystem is used, ``params: {b0: 0.15}`` (or ``--set ctrl.b0=0.15``, a sweep or a study
over ``ctrl.b0``) sets the one value that every ``$b0`` reads. A reference is the whole value of a
block parameter (or of a nested subsystem's parameter): nothing is evaluated. Setting a block
parameter that a declared parameter drives (``ctrl.eso.b0``) is an error naming the declared one,
so the two copies can never drift apart.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field
from typing import Any

from ..errors import DiagramError
from .models import PARAM_NAME, ParamSpec

__all__ = ["Declared", "reference_name", "check_bounds", "bounds_text"]

_REF = re.compile(r"^\$" + PARAM_NAME[1:])


def reference_name(v: Any) -> str | None:
    """``"b0"`` for the reference ``"$b0"``, else None (any other value is a plain value)."""
    return v[1:] if isinstance(v, str) and _REF.match(v) else None


@dataclass
class Declared:
    """One declared parameter at its flat path (``ctrl.b0``; ``b0`` in the top-level file)."""

    path: str
    spec: ParamSpec
    value: Any
    where: dict  # where the value in force was set: {file, path, line}
    file: str  # the file that declares it
    # what it drives: flat "block.param" keys, or the flat path of a nested subsystem's parameter
    targets: list[str] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        """Its declaration as plain data (``blockrun blocks FILE``, the API)."""
        return {
            "name": self.path,
            "value": self.value,
            "default": self.spec.default,
            "unit": self.spec.unit,
            "bounds": list(self.spec.bounds) if self.spec.bounds is not None else None,
            "description": self.spec.description,
        }


def check_bounds(d: Declared, value: Any, where: dict, how: str = "") -> None:
    """A DiagramError at ``where`` when ``value`` lies outside the bounds ``d`` declares."""
    if d.spec.bounds is None:
        return
    lo, hi = d.spec.bounds
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not number:
        raise DiagramError(
            f"parameter {d.path} = {value!r}{how} must be a number (it has bounds)",
            suggestion=f"give a number in {_range(lo, hi)} [{d.spec.unit}]",
            **where,
        )
    if math.isnan(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        raise DiagramError(
            f"parameter {d.path} = {value!r}{how} is outside its bounds {_range(lo, hi)}",
            suggestion=f"{d.file} declares them: give a value in {_range(lo, hi)} [{d.spec.unit}]",
            **where,
        )


def _range(lo, hi) -> str:
    return f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"


def bounds_text(bounds) -> str:
    """``[0, inf]`` for the bounds ``(0.0, None)``."""
    return _range(*bounds)


def unknown_reference(name: str, declared: dict[str, ParamSpec], label: str, where: dict) -> DiagramError:
    if declared:
        close = difflib.get_close_matches(name, list(declared), n=1)
        hint = f"did you mean '${close[0]}'?" if close else f"{label} declares: {', '.join(sorted(declared))}"
    else:
        hint = f"declare it under params: in {label}, e.g. params: {{{name}: {{default: 1.0}}}}"
    return DiagramError(f"${name} names no parameter of {label}", suggestion=hint, **where)


def driven_error(key: str, by: Declared, sets: list[str], where: dict, how: str) -> DiagramError:
    """Setting ``key``, which the declared parameter ``by`` drives (with everything in ``sets``)."""
    others = [t for t in sets if t != key]
    also = f" (with {', '.join(others)})" if others else ""
    return DiagramError(
        f"{how} {key}: the parameter {by.path} sets it{also}",
        suggestion=f"set {by.path} instead (declared in {by.file})",
        **where,
    )
