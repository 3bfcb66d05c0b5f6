"""Physical bounds on signals: a run that leaves them is a failure, not "ok".

Two sources of bounds, merged by :func:`resolve_bounds`:

* **block-declared**: a block type may define ``output_bounds(params) -> {port: (low, high)}``,
  computed from its (validated) parameters, so a user sets them as parameters. The design for
  the paper's blocks (wired later, see the module notes of the report):

  - ``quarter_car`` and ``hydraulic_quarter_car``: a parameter
    ``travel_limit: float = param(0.3, "m", "suspension travel bound: |zs - zus| beyond it stops
    the run (.inf: none)", gt=0, allow_nonfinite=True)`` and
    ``output_bounds(p) = {"deflection": (-p.travel_limit, p.travel_limit)}``;
  - ``hydraulic_quarter_car`` also ``{"dP": (-p.Ps, p.Ps)}``: a valve-driven actuator's load
    pressure cannot exceed the supply pressure.

* **the diagram's** ``limits:`` section, ``{signal glob: [low, high]}`` (``-.inf`` / ``.inf``
  for one side), validated by :class:`LimitsSpec` and :func:`check_limits_section`. A diagram
  entry replaces the block's bound on every signal it matches (later entries win over earlier).

:func:`first_crossing` finds the first crossing in recorded arrays (a pure function of arrays
and bounds); :class:`LimitChecker` does the same chunk by chunk on the engine's record buffers,
so the run can stop at the crossing like a divergence. NaN is never a crossing (that is a
divergence, found by the engine's own check).
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from pydantic import RootModel, field_validator

__all__ = [
    "Bound",
    "Crossing",
    "LimitChecker",
    "LimitsSpec",
    "block_bounds",
    "check_limits_section",
    "first_crossing",
    "resolve_bounds",
]


@dataclass(frozen=True)
class Bound:
    """``low <= signal <= high``; ``low``/``high`` are floats or arrays of shape (B,) (per variant).

    ``source`` says where it came from, for the message: ``"limits: car.*"`` or
    ``"car.travel_limit"``.
    """

    low: Any
    high: Any
    source: str = ""


@dataclass(frozen=True)
class Crossing:
    """The first sample outside a bound."""

    row: int  # row of the recorded arrays
    time: float  # s
    signal: str  # block.port
    block: str
    variant: int
    component: int | None  # index in a vector signal, None for a scalar
    value: float
    side: str  # "upper" or "lower"
    bound: float
    source: str = ""

    def message(self, unit: str | None = None, batch: int = 1) -> str:
        """One line: the signal, its value and bound, the time, the block (and variant)."""
        u = f" {unit}" if unit and unit != "-" else ""
        comp = f"[{self.component}]" if self.component is not None else ""
        var = f", variant {self.variant}" if batch > 1 else ""
        word = "above its upper" if self.side == "upper" else "below its lower"
        src = f" ({self.source})" if self.source else ""
        return (
            f"limit crossed at t = {self.time:.6g} s: {self.signal}{comp} = {self.value:.6g}{u} is {word} "
            f"bound {self.bound:.6g}{u}{src} in block {self.block}{var}; results kept up to there, "
            "--no-limits runs through"
        )


# ---------------------------------------------------------------------------------------------
# The diagram's limits: section
# ---------------------------------------------------------------------------------------------


class LimitsSpec(RootModel[dict[str, tuple[float, float]]]):
    """``limits: {car.deflection: [-0.3, 0.3], car.dP: [-1.0e7, .inf]}``: low < high, no NaN."""

    @field_validator("root", mode="before")
    @classmethod
    def _no_bools(cls, v: Any) -> Any:
        if isinstance(v, dict):
            for glob, pair in v.items():
                if isinstance(pair, (list, tuple)) and any(isinstance(x, bool) for x in pair):
                    raise ValueError(f"limits of {glob!r}: true/false is not a number")
        return v

    @field_validator("root")
    @classmethod
    def _ordered(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        for glob, (low, high) in v.items():
            if math.isnan(low) or math.isnan(high):
                raise ValueError(
                    f"limits of {glob!r}: NaN is no bound; use -.inf or .inf for no bound on a side"
                )
            if not low < high:
                raise ValueError(
                    f"limits of {glob!r}: the lower bound {low:g} must be below the upper {high:g}"
                )
        return v


def check_limits_section(limits: Mapping[str, Any], names: Iterable[str]) -> list[tuple[str, str]]:
    """Problems of a validated ``limits:`` section: ``[(glob, problem)]`` (globs matching no signal)."""
    names = list(names)
    return [(g, f"limits pattern {g!r} matches no signal") for g in limits if not fnmatch.filter(names, g)]


# ---------------------------------------------------------------------------------------------
# Bounds from blocks and from the diagram
# ---------------------------------------------------------------------------------------------


def _stack(values: Sequence[float]) -> Any:
    """One float when every variant agrees, else an array of shape (B,)."""
    first = values[0]
    if all(v == first for v in values[1:]):
        return float(first)
    return np.asarray(values, dtype=float)


def block_bounds(blocks: Mapping[str, Any], block_params: Mapping[str, Sequence[Any]]) -> dict[str, Bound]:
    """``{"car.deflection": Bound(...)}`` from every block that defines ``output_bounds(params)``.

    ``blocks`` maps flat block paths to instances and ``block_params`` to their per-variant
    validated parameters (``System.blocks`` and ``System.block_params``).
    """
    out: dict[str, Bound] = {}
    for path, blk in blocks.items():
        fn = getattr(blk, "output_bounds", None)
        if fn is None:
            continue
        per_variant = [fn(p) or {} for p in block_params.get(path, [blk.params])]
        for port in per_variant[0]:
            lows = [float(b[port][0]) for b in per_variant]
            highs = [float(b[port][1]) for b in per_variant]
            if all(math.isinf(x) for x in lows + highs):
                continue  # no bound at all
            out[f"{path}.{port}"] = Bound(
                _stack(lows), _stack(highs), source=f"declared by {type(blk).__name__}"
            )
    return out


def resolve_bounds(
    names: Iterable[str],
    declared: Mapping[str, Bound] | None = None,
    limits: Mapping[str, Sequence[float]] | None = None,
) -> dict[str, Bound]:
    """The bound of each signal in ``names``: the block's, replaced by matching ``limits:`` globs."""
    names = list(names)
    out = {n: b for n, b in (declared or {}).items() if n in names}
    for glob, (low, high) in (limits or {}).items():
        for n in fnmatch.filter(names, glob):
            out[n] = Bound(float(low), float(high), source=f"limits: {glob}")
    return out


# ---------------------------------------------------------------------------------------------
# Finding the first crossing
# ---------------------------------------------------------------------------------------------


def _as_bound(b: Bound | Sequence[float]) -> Bound:
    return b if isinstance(b, Bound) else Bound(float(b[0]), float(b[1]))


def _crossing_in(a: np.ndarray, bound: Bound) -> tuple[int, int, int | None, str] | None:
    """(row, variant, component, side) of the first sample of ``a`` (T, B[, N]) outside ``bound``."""
    if a.shape[0] == 0:
        return None
    flat = _outside(a, bound).reshape(a.shape[0], -1)
    rows = np.flatnonzero(flat.any(axis=1))
    if rows.size == 0:
        return None
    row = int(rows[0])
    col = int(np.argmax(flat[row]))
    idx = np.unravel_index(col, a.shape[1:])
    variant = int(idx[0])
    component = int(idx[1]) if a.ndim > 2 else None
    side = "upper" if a[row].reshape(-1)[col] > _bound_value(bound, "upper", variant) else "lower"
    return row, variant, component, side


def _bound_value(b: Bound, side: str, variant: int) -> float:
    v = np.asarray(b.high if side == "upper" else b.low, dtype=float)
    return float(v[variant] if v.ndim else v)


def first_crossing(
    t: np.ndarray,
    signals: Mapping[str, np.ndarray],
    bounds: Mapping[str, Bound | Sequence[float]],
    *,
    row_offset: int = 0,
    block_of: Mapping[str, str] | None = None,
) -> Crossing | None:
    """The earliest sample of any signal outside its bound, or None.

    Parameters
    ----------
    t : times of the rows, shape (T,)
    signals : ``{"block.port": array}`` of shape (T, B) or (T, B, N) (``Results.signals``)
    bounds : ``{glob or name: (low, high) or Bound}``; a signal matched by several globs takes
        the last. ``low``/``high`` may be arrays of shape (B,).
    row_offset : added to the row in the result (for a chunk of a longer record)
    block_of : signal -> block (default: the part before the last dot)

    Returns
    -------
    Crossing or None
        The earliest row; among crossings in the same row, the first signal in ``signals``'
        order, then the lowest variant and component.
    """
    names = list(signals)
    per_signal: dict[str, Bound] = {}
    for glob, b in bounds.items():
        for n in (
            fnmatch.filter(names, glob)
            if any(c in glob for c in "*?[")
            else ([glob] if glob in signals else [])
        ):
            per_signal[n] = _as_bound(b)
    best: Crossing | None = None
    for n in names:
        if n not in per_signal:
            continue
        a = np.asarray(signals[n])
        if best is not None:
            a = a[: best.row - row_offset]  # only an earlier row can win
        hit = _crossing_in(a, per_signal[n])
        if hit is None:
            continue
        row, variant, component, side = hit
        b = per_signal[n]
        value = a[(row, variant) + ((component,) if component is not None else ())]
        best = Crossing(
            row=row + row_offset,
            time=float(t[row]),
            signal=n,
            block=(block_of or {}).get(n, n.rpartition(".")[0]),
            variant=variant,
            component=component,
            value=float(value),
            side=side,
            bound=_bound_value(b, side, variant),
            source=b.source,
        )
    return best


class LimitChecker:
    """:func:`first_crossing` over the engine's record buffers, one chunk of rows at a time.

    Parameters
    ----------
    records : per record buffer, ``(name, block)`` (``[(r.name, r.block) for r in comp.records]``)
    bounds : resolved bounds, ``{name: Bound}`` (:func:`resolve_bounds`)
    dt_row : the time between two recorded rows (``L * sim.dt``)
    scalar : the buffers are (T, ...) without the batch axis (the scalar fast path)
    """

    def __init__(
        self,
        records: Sequence[tuple[str, str]],
        bounds: Mapping[str, Bound],
        dt_row: float,
        scalar: bool = False,
    ):
        self.items = [
            (i, name, block, bounds[name]) for i, (name, block) in enumerate(records) if name in bounds
        ]
        self.dt_row, self.scalar = dt_row, scalar

    def __bool__(self) -> bool:
        return bool(self.items)

    def check(self, R: Sequence[np.ndarray], lo: int, hi: int) -> Crossing | None:
        """The first crossing in rows [lo, hi) of the buffers ``R``, or None."""
        if not self.items or hi <= lo:
            return None
        sigs, bnds, blocks = {}, {}, {}
        for i, name, block, b in self.items:
            seg = R[i][lo:hi]
            if self.scalar:
                seg = seg.reshape((seg.shape[0], 1) + seg.shape[1:])
            sigs[name], bnds[name], blocks[name] = seg, b, block
        t = (lo + np.arange(hi - lo)) * self.dt_row
        return first_crossing(t, sigs, bnds, row_offset=lo, block_of=blocks)

    def check_each(
        self, R: Sequence[np.ndarray], lo: int, hi: int, live: np.ndarray | None = None
    ) -> list[Crossing | None]:
        """Per scenario (column of the batch axis), its first crossing in rows [lo, hi), or None.

        Among crossings in the same row of one scenario the first signal in record order wins,
        as in :func:`first_crossing`; ``live`` (B,) bool limits the search to those scenarios.
        """
        if not self.items or hi <= lo:
            return [None] * (len(live) if live is not None else 0)
        best_row: np.ndarray | None = None
        best_item: np.ndarray | None = None
        for j, (i, _name, _block, b) in enumerate(self.items):
            seg = R[i][lo:hi]
            if self.scalar:
                seg = seg.reshape((seg.shape[0], 1) + seg.shape[1:])
            bad = _outside(seg, b).reshape(seg.shape[0], seg.shape[1], -1).any(axis=2)
            if best_row is None:
                best_row = np.full(seg.shape[1], hi - lo)
                best_item = np.full(seg.shape[1], -1)
            first = np.where(bad.any(axis=0), np.argmax(bad, axis=0), hi - lo)
            better = first < best_row
            if live is not None:
                better &= live
            best_row[better], best_item[better] = first[better], j
        out: list[Crossing | None] = []
        for v, (row, j) in enumerate(zip(best_row, best_item)):
            out.append(None if j < 0 else self._crossing(R, lo, int(row), v, int(j)))
        return out

    def _crossing(self, R, lo: int, row: int, variant: int, j: int) -> Crossing:
        """The :class:`Crossing` of scenario ``variant`` in chunk row ``row`` of item ``j``."""
        i, name, block, b = self.items[j]
        sample = np.asarray(R[i][lo + row] if self.scalar else R[i][lo + row, variant], dtype=float)
        low, high = (np.asarray(x, dtype=float) for x in (b.low, b.high))
        low, high = (x[variant] if x.ndim else x for x in (low, high))
        flat = sample.reshape(-1)
        with np.errstate(invalid="ignore"):
            out = (flat > high) | (flat < low)
        comp = int(np.argmax(out))
        side = "upper" if flat[comp] > high else "lower"
        return Crossing(
            row=lo + row,
            time=float((lo + row) * self.dt_row),
            signal=name,
            block=block,
            variant=variant,
            component=comp if sample.ndim else None,
            value=float(flat[comp]),
            side=side,
            bound=float(high if side == "upper" else low),
            source=b.source,
        )


def _outside(a: np.ndarray, bound: Bound) -> np.ndarray:
    """``a`` (rows, B, ...) outside ``bound`` (NaN never is); per-variant bounds on the batch axis."""
    low, high = np.asarray(bound.low, dtype=float), np.asarray(bound.high, dtype=float)
    extra = a.ndim - 2
    if low.ndim == 1:
        low = low.reshape((1, -1) + (1,) * extra)
    if high.ndim == 1:
        high = high.reshape((1, -1) + (1,) * extra)
    with np.errstate(invalid="ignore"):
        return (a > high) | (a < low)


# ---------------------------------------------------------------------------------------------
# Wiring: the diagram's limits: section and the engine's checker
# ---------------------------------------------------------------------------------------------


def diagram_limits(system: Any) -> dict[str, tuple[float, float]]:
    """The validated ``limits:`` section of a loaded system (``{}`` without one)."""
    spec = getattr(system, "spec", None)
    raw = getattr(spec, "limits", None) if spec is not None else None
    return dict(LimitsSpec.model_validate(raw).root) if raw else {}


def record_bounds(system: Any, records: Sequence[Any]) -> dict[str, Bound]:
    """``{record name: Bound}`` for the recorded signals of ``system`` (a structural group).

    A block's declared bound is keyed by its ``block.port``; a ``limits:`` glob matches any name
    of the signal (its public name, ``block.port`` or an alias), later entries winning.
    """
    declared = block_bounds(system.blocks, system.block_params)
    limits = diagram_limits(system)
    out: dict[str, Bound] = {}
    for r in records:
        internal = f"{r.block}.{r.port}"
        if internal in declared:
            out[r.name] = declared[internal]
        names = system.names_of(internal)
        for glob, (low, high) in limits.items():
            if any(fnmatch.fnmatchcase(n, glob) for n in names):
                out[r.name] = Bound(float(low), float(high), source=f"limits: {glob}")
    return out


def unit_of(comp: Any, block: str, signal: str) -> str | None:
    """The unit of a recorded signal, for the crossing's message."""
    for r in comp.records:
        if r.name == signal and r.block in comp.system.blocks:
            for q in comp.system.blocks[r.block].outputs:
                if q.name == r.port:
                    return q.unit
    return None


def _check_section(system: Any, lines: Any) -> None:
    """The ``limits:`` section at load: valid pairs, every glob matching a signal."""
    from pydantic import ValidationError

    from .diagram.source import from_validation
    from .errors import DiagramError

    raw = system.spec.limits if system.spec is not None else None
    if raw is None:
        return
    try:
        spec = LimitsSpec.model_validate(raw)
    except ValidationError as e:
        raise from_validation(e, raw, file=system.file, lines=lines, prefix=("limits",)) from None
    names = system.signal_names()
    for glob, problem in check_limits_section(spec.root, names):
        raise DiagramError(
            problem,
            file=system.file,
            path=f"limits.{glob}",
            line=lines.line(("limits", glob)),
            suggestion="limits keys are block.port globs of signals, e.g. car.deflection",
        )


def _register() -> None:
    from .diagram.sections import register_section

    register_section("limits", _check_section, LimitsSpec)


_register()
