"""The engine's :class:`~runner.engine.plan.Plan` in indexed form: the one description of a step.

:func:`runner.engine.plan_system` decides the evaluation order, the state layout and the stage
plan once, for every backend; :func:`indexed` only renumbers it (locals ``x3``, ``s7`` become
indices into the state and signal arrays) and adds the solver and the step counts. Every loop
writer walks this form: the step itself is written once (:mod:`runner.engine.step`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..block import Block
from ..graph import Unit
from ..solvers import Tableau, get_solver
from .plan import Plan, plan_system
from .substeps import EventSlot, largest_step

__all__ = ["LoopPlan", "Record", "plan_loop", "indexed"]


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
    events: tuple[EventSlot, ...] = ()
    event_units: frozenset[Unit] = frozenset()
    event_passthrough: dict[int, int] | None = None
    # the substeps' numbers (arguments of the compiled loop, never in its source): rtol, atol,
    # largest step, event tolerance, events allowed per step
    solver_numbers: tuple[float, ...] = ()
    grid: bool = True  # substeps end on the record grid (runner.engine.plan.Plan.grid)

    @property
    def variable(self) -> bool:
        """The continuous part is taken in substeps (:mod:`runner.engine.substeps`)."""
        return self.tableau.adaptive or bool(self.events)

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


def _index(local: str) -> int:
    return int(local[1:])  # x3 -> 3, s12 -> 12


def _slots(slots, blocks) -> dict[str, tuple[int, ...]]:
    out: dict[str, list[int]] = {n: [] for n in blocks}
    for sl in slots:
        out[sl.block].append(_index(sl.local))
    return {n: tuple(v) for n, v in out.items()}


def plan_loop(system, log: list[str] | None = None) -> LoopPlan:
    """The :class:`LoopPlan` of a system of one structural group (the engine's plan, renumbered)."""
    return indexed(plan_system(system, log=log), system)


def indexed(plan: Plan, system) -> LoopPlan:
    """``plan`` renumbered: integer slots for states, signals and noise channels."""
    blocks = dict(system.blocks)
    signal = {port: _index(local) for port, local in plan.signals.items()}
    shapes = [()] * len(signal)
    for (n, port), i in signal.items():
        shapes[i] = blocks[n].port(port).shape
    noise: dict[str, list[int]] = {}
    for c in plan.noise:
        noise.setdefault(c.block, []).append(_index(c.local))
    records = tuple(Record(r.name, signal[(r.block, r.port)], r.shape, r.block, r.port) for r in plan.records)
    h = system.sim.dt
    sim = system.sim
    return LoopPlan(
        names=tuple(blocks),
        blocks=blocks,
        cont=_slots(plan.continuous, blocks),
        disc=_slots(plan.discrete, blocks),
        signal=signal,
        signal_shape=tuple(shapes),
        driver=plan.drivers,
        units=plan.units,
        later_stage_units=plan.stage_units,
        # sorted: the generated source (and so the cache key) must not depend on set order
        passthrough=dict(sorted((_index(s), _index(x)) for s, x in plan.passthrough.items())),
        period=dict(plan.periods),
        records=records,
        noise={n: tuple(v) for n, v in noise.items()},
        tableau=get_solver(system.sim.solver),
        dt=h,
        n_steps=int(round(system.sim.t_end / h)),
        log_every=system.sim.log_every,
        events=plan.events,
        event_units=plan.event_units,
        event_passthrough=dict(
            sorted((_index(s), _index(x)) for s, x in (plan.event_passthrough or {}).items())
        ),
        solver_numbers=(
            sim.rtol,
            sim.atol,
            largest_step(sim, plan.grid),
            sim.event_tol,
            float(sim.max_events_per_step),
        ),
        grid=plan.grid,
    )
