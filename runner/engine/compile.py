"""Compile a :class:`~runner.diagram.System`: plan it, bind its numbers, emit and compile its loop.

One scenario runs on Python floats (batch shape ``()``, the fast path); a batch of ``B`` variants
runs the same block code on arrays of shape ``(B,)``. A sweep over structural parameters compiles
one loop per structural group (:class:`GroupedCompiled`).

A small batch runs as one float loop per scenario instead (``SCALAR_LOOPS_UP_TO``): numpy's cost
per call makes the array loop of a few scenarios cost per step about what 8-12 single runs cost,
so below that the float loops are faster. The loop's source is planned, written and compiled once
per structural group; each scenario binds its own numbers to the same code object. Every
scenario then runs exactly as its single run does, and has its own status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import CodeType
from typing import Any, Callable

import numpy as np

from ..diagram import System
from ..errors import SimulationError
from ..graph import Unit
from ..solvers import get_solver
from .emit import Source, binding_names, emit_source
from .plan import Plan, Record, plan_system, variable_step
from .substeps import initial_solver_values, stop_of
from .values import Values, bind_values

__all__ = ["Compiled", "GroupedCompiled", "compile_system", "SCALAR_LOOPS_UP_TO"]

SCALAR_LOOPS_UP_TO = 15
"""Batches of at most this many scenarios (of one structural group) run as one float loop each.

Measured with ``bench/small_batch.py`` (README, Speed): the array loop of B scenarios costs per
step about what 8 single runs cost on fig4, fig7, fig8 and fig9 and 9-12 on the peer quarter car
(small gain and sum blocks), nearly flat in B up to ~10. At B = 10 the arrays cost 0.8-0.96 of
the single runs per scenario, at 16 0.4-0.8. Arrays from 16 on keep a margin over the highest
break-even measured (peer) and the timing noise of a shared machine; the figures give up at most
~1.5x at B = 10-15, where their arrays would already win. A fixed number, so that the path (and
``Results.meta["batch_path"]``) never depends on the machine's load.
"""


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

    @property
    def meta(self) -> dict[str, Any]:
        """What :class:`~runner.results.Results.meta` says of this loop: ``batch_path``."""
        return {"batch_path": "scalar" if self.scalar else "vector"}


@dataclass
class GroupedCompiled:
    """A batch run in parts: one :class:`Compiled` per structural group, or per scenario.

    A sweep over structural parameters compiles one loop per structural group; a group of at
    most ``SCALAR_LOOPS_UP_TO`` scenarios runs as one float loop per scenario. ``run`` runs the
    parts one after the other and merges their results back into the order of the variants.
    ``records`` is the union of the parts' records (what the recorder sees).
    """

    system: System
    parts: list[tuple[tuple[int, ...], Compiled]]  # (variant indices, compiled loop)
    records: list[Record]
    scalar: bool = False
    groups: list[list[int]] | None = None  # the structural groups' variants (None: one per part)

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

    @property
    def meta(self) -> dict[str, Any]:
        """``structural_groups`` (a structural sweep) and ``batch_path``: ``scalar`` (one float
        loop per scenario), ``vector`` (array loops) or ``mixed`` (Python backend only)."""
        out: dict[str, Any] = {}
        if self.system.n_groups > 1:
            groups = self.groups if self.groups is not None else [list(c) for c, _ in self.parts]
            out["structural_groups"] = groups
        if all(isinstance(c, Compiled) for _, c in self.parts):
            paths = {"scalar" if c.scalar else "vector" for _, c in self.parts}
            out["batch_path"] = paths.pop() if len(paths) == 1 else "mixed"
        return out


def compile_system(system: System, *, scalar: bool | None = None, log: list[str] | None = None):
    """Generate and compile the step loop of ``system`` (one per structural group of a sweep).

    ``scalar``: ``None`` runs a batch of at most ``SCALAR_LOOPS_UP_TO`` scenarios (per structural
    group) as one float loop per scenario and a larger one on arrays; ``True`` runs every
    scenario on floats, ``False`` every batch on arrays (a single scenario on arrays of shape (1,)).
    A diagram with an adaptive solver or events always runs float loops, one per scenario: each
    scenario keeps its own step sizes and events.
    """
    if variable_step(system):  # each scenario its own step sizes and events: one float loop each
        scalar = True
    if system.n_groups == 1 and not _as_scalar_loops(system.batch, scalar):
        return _compile_group(system, scalar=scalar, log=log)
    parts: list[tuple[tuple[int, ...], Compiled]] = []
    groups = []
    for k in range(system.n_groups):
        sub = system.group(k)
        cols = system.groups[k].variants if system.groups else tuple(range(system.batch))
        groups.append(list(cols))
        if _as_scalar_loops(sub.batch, scalar):
            parts += _scalar_loops(sub, cols, log, k)
        else:
            parts.append((cols, _compile_group(sub, scalar=scalar, log=log, group=k)))
    for cols, c in parts:  # each part's messages name the variants by their number in the sweep
        c.variant_ids, c.batch_of = tuple(cols), system.batch
    records: dict[str, Record] = {}
    for _, c in parts:
        for r in c.records:
            records.setdefault(r.name, r)
    return GroupedCompiled(system, parts, list(records.values()), groups=groups)


def _as_scalar_loops(batch: int, scalar: bool | None) -> bool:
    """Whether a batch of ``batch`` scenarios of one structural group runs as one float loop each."""
    return batch > 1 and (scalar is True or (scalar is None and batch <= SCALAR_LOOPS_UP_TO))


def _scalar_loops(
    system: System, cols: tuple[int, ...], log: list[str] | None, group: int
) -> list[tuple[tuple[int, ...], Compiled]]:
    """One float loop per scenario of a structural group, all from one planned and compiled loop."""
    loop = _loop_of(system, log, group)
    return [((col,), _instantiate(system.scenario(i), loop, scalar=True)) for i, col in enumerate(cols)]


@dataclass(frozen=True)
class _Loop:
    """A group's loop before any numbers: its plan, its source and the source's code object."""

    plan: Plan
    source: Source
    code: CodeType


def _loop_of(system: System, log: list[str] | None, group: int) -> _Loop:
    """Plan and write the loop of a system of one structural group, and compile its source."""
    plan = plan_system(system, log=log)
    src = emit_source(plan, system, get_solver(system.sim.solver), group)
    return _Loop(plan, src, compile(src.text, f"<blockrun:{system.name}>", "exec"))


def _instantiate(system: System, loop: _Loop, scalar: bool) -> Compiled:
    """The loop bound to ``system``'s numbers: the code object run in globals of its own."""
    values = bind_values(system, loop.plan, scalar)
    bindings = _bindings(loop.plan, system, values)
    glb = {"math": math, "np": np, "_E": (), "__name__": "blockrun_loop"}
    glb.update({f"_G_{k}": v for k, v in bindings.items()})
    exec(loop.code, glb)  # noqa: S102 - our own source
    comp = Compiled(
        system=system,
        plan=loop.plan,
        values=values,
        source=loop.source.text,
        chunk_fn=glb["_chunk"],
        final_fn=glb["_final"],
        bindings=bindings,
        scalar=scalar,
        line_origin=loop.source.origin,
    )
    _dry_run(comp)
    return comp


def _compile_group(
    system: System, *, scalar: bool | None = None, log: list[str] | None = None, group: int = 0
) -> Compiled:
    """Plan, bind, emit and compile the loop of a system of one structural group (one loop)."""
    if scalar is None:
        scalar = system.batch == 1
    if scalar and system.batch != 1:
        raise ValueError("one loop on floats runs one scenario only (compile_system splits a batch)")
    return _instantiate(system, _loop_of(system, log, group), scalar)


def _bindings(plan: Plan, system: System, values: Values) -> dict[str, Any]:
    """The block functions and parameter namespaces under the names the loop reads."""
    out: dict[str, Any] = {}
    for i, n in enumerate(plan.blocks):
        b = system.blocks[n]
        out[f"F{i}"], out[f"P{i}"] = b.output, values.namespaces[n]
        if b.states:
            out[f"D{i}"] = b.derivatives
        if b.discrete_states and not b.modes:
            out[f"U{i}"] = b.update
        if b.events:
            out[f"G{i}"], out[f"Z{i}"] = b.event, b.reset
    variable = variable_step(system)
    if variable:
        out["SV"] = initial_solver_values(len(plan.events), len(plan.continuous))
        blocks = [(n, system.blocks[n]) for n in plan.blocks]

        def stop(code, block_index, event_index, time):
            raise stop_of(code, block_index, event_index, time, blocks)

        out["SF"] = stop
    assert sorted(out) == binding_names(plan, system, variable)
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
