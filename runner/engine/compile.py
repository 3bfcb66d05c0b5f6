"""Compile a :class:`~runner.diagram.System`: plan it, bind its numbers, emit and compile its loop.

One scenario runs on Python floats (batch shape ``()``, the fast path); a batch of ``B`` variants
runs the same block code on arrays of shape ``(B,)``. A sweep over structural parameters compiles
one loop per structural group (:class:`GroupedCompiled`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..diagram import System
from ..errors import SimulationError
from ..graph import Unit
from ..solvers import get_solver
from .emit import binding_names, emit_source
from .plan import Plan, Record, plan_system
from .values import Values, bind_values

__all__ = ["Compiled", "GroupedCompiled", "compile_system"]


@dataclass
class Compiled:
    """One compiled loop: its plan, numbers, generated source and the two functions."""

    system: System
    plan: Plan
    values: Values
    source: str
    chunk_fn: Callable
    final_fn: Callable
    bindings: dict[str, Any]  # F0, P0, ... as the loop reads them
    scalar: bool
    line_origin: dict[int, tuple[str, str, tuple[str, ...]]] = field(default_factory=dict)
    variant_ids: tuple[int, ...] | None = None  # in a sweep's structural group: its variants' numbers
    batch_of: int | None = None  # ... and the sweep's number of variants

    @property
    def B(self) -> int:
        return self.system.batch

    @property
    def N(self) -> int:
        return int(round(self.system.sim.t_end / self.system.sim.dt))

    @property
    def L(self) -> int:
        return self.system.sim.log_every

    @property
    def records(self) -> tuple[Record, ...]:
        return self.plan.records

    @property
    def units(self) -> tuple[Unit, ...]:
        return self.plan.units

    @property
    def layout(self) -> list[tuple[str, str, str]]:
        """(block, state, kind) of every state, continuous first."""
        return [(s.block, s.state, "continuous") for s in self.plan.continuous] + [
            (s.block, s.state, "discrete") for s in self.plan.discrete
        ]

    @property
    def state_init(self) -> list[Any]:
        return self.values.state_init + self.values.signal_init

    @property
    def n_states(self) -> int:
        return len(self.plan.continuous) + len(self.plan.discrete)

    @property
    def noise_blocks(self):
        return self.values.noise


@dataclass
class GroupedCompiled:
    """A sweep over structural parameters: one :class:`Compiled` per structural group.

    ``run`` runs the groups one after the other and merges their results back into the order of
    the variants. ``records`` is the union of the groups' records (what the recorder sees).
    """

    system: System
    parts: list[tuple[tuple[int, ...], Compiled]]  # (variant indices, compiled group)
    records: list[Record]
    scalar: bool = False

    @property
    def B(self) -> int:
        return self.system.batch

    @property
    def N(self) -> int:
        return self.parts[0][1].N

    @property
    def L(self) -> int:
        return self.parts[0][1].L

    @property
    def units(self) -> tuple[Unit, ...]:
        return self.parts[0][1].units

    @property
    def layout(self) -> list[tuple[str, str, str]]:
        return self.parts[0][1].layout

    @property
    def source(self) -> str:
        return self.parts[0][1].source


def compile_system(system: System, *, scalar: bool | None = None, log: list[str] | None = None):
    """Generate and compile the step loop of ``system`` (one per structural group of a sweep)."""
    if system.n_groups == 1:
        return _compile_group(system, scalar=scalar, log=log)
    if scalar:
        raise ValueError("the scalar fast path runs one scenario only")
    parts = [
        (g.variants, _compile_group(system.group(k), log=log, group=k)) for k, g in enumerate(system.groups)
    ]
    for cols, c in parts:
        c.variant_ids, c.batch_of = tuple(cols), system.batch
    records: dict[str, Record] = {}
    for _, c in parts:
        for r in c.records:
            records.setdefault(r.name, r)
    return GroupedCompiled(system, parts, list(records.values()))


def _compile_group(
    system: System, *, scalar: bool | None = None, log: list[str] | None = None, group: int = 0
) -> Compiled:
    """Plan, bind, emit and compile the loop of a system of one structural group."""
    if scalar is None:
        scalar = system.batch == 1
    if scalar and system.batch != 1:
        raise ValueError("the scalar fast path runs one scenario only")
    plan = plan_system(system, log=log)
    values = bind_values(system, plan, scalar)
    src = emit_source(plan, system, get_solver(system.sim.solver), group)
    bindings = _bindings(plan, system, values)
    glb = {"math": math, "np": np, "_E": (), "__name__": "blockrun_loop"}
    glb.update({f"_G_{k}": v for k, v in bindings.items()})
    exec(compile(src.text, f"<blockrun:{system.name}>", "exec"), glb)  # noqa: S102 - our own source
    comp = Compiled(
        system=system,
        plan=plan,
        values=values,
        source=src.text,
        chunk_fn=glb["_chunk"],
        final_fn=glb["_final"],
        bindings=bindings,
        scalar=scalar,
        line_origin=src.origin,
    )
    _dry_run(comp)
    return comp


def _bindings(plan: Plan, system: System, values: Values) -> dict[str, Any]:
    """The block functions and parameter namespaces under the names the loop reads."""
    out: dict[str, Any] = {}
    for i, n in enumerate(plan.blocks):
        b = system.blocks[n]
        out[f"F{i}"], out[f"P{i}"] = b.output, values.namespaces[n]
        if b.states:
            out[f"D{i}"] = b.derivatives
        if b.discrete_states:
            out[f"U{i}"] = b.update
    assert sorted(out) == binding_names(plan, system)
    return out


def _check_output(u: Unit, b, y, batch_shape: tuple) -> None:
    if not isinstance(y, (tuple, list)) or len(y) != len(b.outputs):
        raise SimulationError(
            f"block {u.block} ({b.type_name}): output must return a tuple of "
            f"{len(b.outputs)} values ({', '.join(b.output_names())}), got "
            f"{type(y).__name__} of length {len(y) if hasattr(y, '__len__') else '?'}"
        )
    for q, v in zip(b.outputs, y):
        want = batch_shape + q.shape
        if np.shape(v) != want and not (want == () and np.ndim(v) == 0):
            if np.broadcast_shapes(np.shape(v), want) != want:
                raise SimulationError(
                    f"block {u.block}: output {q.name} has shape {np.shape(v)}, expected {want}"
                )


def _dry_run(comp: Compiled) -> None:
    """Call every function once at t = 0 and check what it returns (lengths, shapes)."""
    system, plan = comp.system, comp.plan
    batch_shape = () if comp.scalar else (system.batch,)
    slots = plan.continuous + plan.discrete
    values = {s.local: v for s, v in zip(slots, comp.values.state_init)}
    sigval = dict(zip(plan.signals, comp.values.signal_init))
    for u in plan.units:
        b = system.blocks[u.block]
        x = tuple(values[v] for v in plan.state_locals(u.block) + plan.state_locals(u.block, "discrete"))
        uu = tuple(sigval[plan.drivers[(u.block, q.name)]] for q in b.inputs)
        args = (0.0, x, uu, comp.values.namespaces[u.block])
        if b.noise:
            args += (
                (0.0,) * len(b.noise) if not batch_shape else tuple(np.zeros(batch_shape) for _ in b.noise),
            )
        try:
            y = b.output(*args)
        except Exception as e:  # a broken block: say which
            raise SimulationError(
                f"block {u.block} ({b.type_name}): output failed at t = 0: {type(e).__name__}: {e}"
            ) from e
        _check_output(u, b, y, batch_shape)
        for q, v in zip(b.outputs, y):
            if q.name in u.outputs:
                sigval[(u.block, q.name)] = v
        if b.states:
            try:
                d = b.derivatives(*args[:4])
            except Exception as e:
                raise SimulationError(
                    f"block {u.block} ({b.type_name}): derivatives failed at t = 0: {type(e).__name__}: {e}"
                ) from e
            if len(d) != len(b.states):
                raise SimulationError(
                    f"block {u.block}: derivatives returned {len(d)} values for {len(b.states)} states"
                )
