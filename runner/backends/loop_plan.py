"""What a compiled loop needs to know about a diagram, read off a System (an adapter).

Today's :func:`runner.engine.compile_system` decides the evaluation order, the state layout and
the stage plan inline while it writes the Python loop. This module decides the same things, by
the same rules, into one frozen :class:`LoopPlan` that the numba emitter consumes; it is the one
place to swap when the engine exposes its own plan.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from typing import Any

from runner.block import EVERY_STEP, Block
from runner.graph import Unit, schedule
from runner.solvers import Tableau, get_solver

__all__ = ["LoopPlan", "Record", "plan_loop"]


@dataclass(frozen=True)
class Record:
    """A recorded signal: its public name, signal index, port shape, block and port."""

    name: str
    signal: int
    shape: tuple[int, ...]
    block: str
    port: str


@dataclass(frozen=True)
class LoopPlan:
    """Order, layout and stage plan of one diagram (see the module docstring).

    Continuous states are numbered 0.. in block order, discrete states likewise; signals are
    numbered 0.. over every block's outputs in block order.
    """

    names: tuple[str, ...]  # block paths, in diagram order
    blocks: dict[str, Block]
    cont: dict[str, tuple[int, ...]]  # block -> its continuous state indices
    disc: dict[str, tuple[int, ...]]  # block -> its discrete state indices
    signal: dict[tuple[str, str], int]  # (block, port) -> signal index
    signal_shape: tuple[tuple[int, ...], ...]
    driver: dict[tuple[str, str], tuple[str, str]]  # (block, input) -> (block, output)
    units: tuple[Unit, ...]  # evaluation order of the output units
    later_stage_units: frozenset[Unit]  # units recomputed in solver stages 1..
    passthrough: dict[int, int]  # signal index -> continuous state index it equals
    period: dict[str, int]  # discrete block -> sample period in steps (1: every step)
    records: tuple[Record, ...]
    noise: dict[str, tuple[int, ...]]  # random block -> its noise channel indices
    tableau: Tableau
    dt: float
    n_steps: int
    log_every: int

    @property
    def cont_blocks(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if self.blocks[n].states)

    @property
    def n_cont(self) -> int:
        return sum(len(v) for v in self.cont.values())

    @property
    def n_disc(self) -> int:
        return sum(len(v) for v in self.disc.values())

    @property
    def n_noise(self) -> int:
        return sum(len(v) for v in self.noise.values())

    def inputs_of(self, name: str) -> tuple[int, ...]:
        """Signal indices read by block ``name``, in input port order."""
        return tuple(self.signal[self.driver[(name, q.name)]] for q in self.blocks[name].inputs)


def _numbered(blocks: dict[str, Block], attr: str) -> dict[str, tuple[int, ...]]:
    out, count = {}, 0
    for n, b in blocks.items():
        k = len(getattr(b, attr))
        out[n] = tuple(range(count, count + k))
        count += k
    return out


def _later_stage(plan_parts: dict[str, Any], blocks, driver, signal, cont) -> tuple[set, dict]:
    """Units the derivatives need in stages 1.. (recursively), and the ports copied from states."""
    producer = {(u.block, o): u for u in plan_parts["units"] for o in u.outputs}
    needed: set[Unit] = set()
    passthrough: dict[int, int] = {}
    todo = [driver[(n, q.name)] for n, b in blocks.items() if b.states for q in b.inputs]
    seen: set[tuple[str, str]] = set()
    while todo:
        port = todo.pop()
        if port in seen:
            continue
        seen.add(port)
        b = blocks[port[0]]
        st = b.state_outputs.get(port[1])
        if st is not None:
            passthrough[signal[port]] = cont[port[0]][b.states.index(st)]
            continue
        u = producer[port]
        if u not in needed:
            needed.add(u)
            todo.extend(driver[(u.block, i)] for i in sorted(u.feedthrough))
    return needed, dict(sorted(passthrough.items()))  # sorted: the source must not vary per run


def _records(system, signal, log) -> tuple[Record, ...]:
    """The recorded signals, under their public names (a ``log:`` pattern may match any name)."""
    patterns = log if log is not None else system.log
    out = []
    for n, b in system.blocks.items():
        for q in b.outputs:
            known_as = system.names_of(f"{n}.{q.name}")
            if patterns is None or any(fnmatch.fnmatchcase(nm, p) for nm in known_as for p in patterns):
                out.append(Record(known_as[0], signal[(n, q.name)], q.shape, n, q.name))
    return tuple(out)


def plan_loop(system, log: list[str] | None = None) -> LoopPlan:
    """The :class:`LoopPlan` of ``system`` (the same order and layout as the Python engine)."""
    blocks = dict(system.blocks)
    h = system.sim.dt
    signal, shapes = {}, []
    for n, b in blocks.items():
        for q in b.outputs:
            signal[(n, q.name)] = len(shapes)
            shapes.append(q.shape)
    driver = system.driver_of()
    cont = _numbered(blocks, "states")
    units = tuple(schedule(system))
    needed, passthrough = _later_stage({"units": units}, blocks, driver, signal, cont)
    period = {n: 1 if b.sample_time == EVERY_STEP else int(round(b.sample_time / h))
              for n, b in blocks.items() if b.sample_time is not None}
    noise, count = {}, 0
    for n, b in blocks.items():
        if b.noise:
            noise[n] = tuple(range(count, count + len(b.noise)))
            count += len(b.noise)
    return LoopPlan(names=tuple(blocks), blocks=blocks, cont=cont, disc=_numbered(blocks, "discrete_states"),
                    signal=signal, signal_shape=tuple(shapes), driver=driver, units=units,
                    later_stage_units=frozenset(needed), passthrough=passthrough, period=period,
                    records=_records(system, signal, log), noise=noise,
                    tableau=get_solver(system.sim.solver), dt=h,
                    n_steps=int(round(system.sim.t_end / h)), log_every=system.sim.log_every)
