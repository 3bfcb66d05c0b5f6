"""The plan of a compiled loop: state layout, signal locals, evaluation order and solver stages.

Everything here is structure, decided once from the :class:`~runner.diagram.System` and free of
numbers and of any backend: the Python backend (:mod:`runner.engine.emit`) writes its loop from a
:class:`Plan`, and another backend can write its own from the same plan.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

from ..block import EVERY_STEP
from ..diagram import System
from ..graph import Unit, schedule
from .substeps import EventSlot

__all__ = ["StateSlot", "Record", "NoiseChannel", "Plan", "plan_system", "variable_step"]

Port = tuple[str, str]  # (block path, port name)


@dataclass(frozen=True)
class StateSlot:
    """One state: its block, its declared name, the local variable that holds it in the loop."""

    block: str
    state: str
    local: str  # x3 (continuous) or d1 (discrete)


@dataclass(frozen=True)
class Record:
    """A recorded signal: its public name, its (block, port), shape per variant, loop local."""

    name: str  # the public name (a subsystem output's, else block.port)
    block: str
    port: str
    shape: tuple[int, ...]
    local: str


@dataclass(frozen=True)
class NoiseChannel:
    """One standard-normal draw per step for block ``block``'s ``index``-th noise name."""

    block: str
    index: int
    local: str  # N2


@dataclass(frozen=True)
class Plan:
    """The structure of one compiled loop (one structural group).

    Attributes
    ----------
    blocks : block paths in declaration order (their index names the block in generated code)
    units : the evaluation units in order (:func:`runner.graph.schedule`)
    continuous, discrete : the state slots, continuous first
    signals : (block, port) -> the local holding that output
    drivers : (block, input) -> the (block, output) driving it
    stage_units : units recomputed in the later solver stages (feeding some derivatives)
    passthrough : signal local -> continuous-state local it equals in a stage (``state_outputs``)
    periods : discrete block -> its sample period in steps
    records : the recorded signals
    noise : the noise channels, block by block
    events : every event of every block, numbered (:class:`runner.engine.substeps.EventSlot`)
    event_units : units an event function reads (recomputed at each evaluation point)
    event_passthrough : as ``passthrough``, for the event functions' inputs
    grid : with substeps, whether every step must end on the record grid: a diagram with sample
        times or noise changes its inputs there; else a step may cross grid points, which are
        filled from its interpolant
    """

    blocks: tuple[str, ...]
    units: tuple[Unit, ...]
    continuous: tuple[StateSlot, ...]
    discrete: tuple[StateSlot, ...]
    signals: dict[Port, str]
    drivers: dict[Port, Port]
    stage_units: frozenset[Unit]
    passthrough: dict[str, str]
    periods: dict[str, int]
    records: tuple[Record, ...]
    noise: tuple[NoiseChannel, ...]
    events: tuple[EventSlot, ...] = ()
    event_units: frozenset[Unit] = frozenset()
    event_passthrough: dict[str, str] | None = None
    grid: bool = True  # substeps end on the record grid (sample times or noise: inputs jump there)

    def state_locals(self, block: str, kind: str = "continuous") -> list[str]:
        """The locals of ``block``'s continuous (or discrete) states, in declaration order."""
        slots = self.continuous if kind == "continuous" else self.discrete
        return [s.local for s in slots if s.block == block]

    def noise_locals(self, block: str) -> list[str]:
        return [c.local for c in self.noise if c.block == block]

    def index(self, block: str) -> int:
        return self.blocks.index(block)


def _state_slots(system: System) -> tuple[tuple[StateSlot, ...], tuple[StateSlot, ...]]:
    cont = [StateSlot(n, s, "") for n, b in system.blocks.items() for s in b.states]
    disc = [StateSlot(n, s, "") for n, b in system.blocks.items() for s in b.discrete_states]
    return (
        tuple(StateSlot(s.block, s.state, f"x{i}") for i, s in enumerate(cont)),
        tuple(StateSlot(s.block, s.state, f"d{i}") for i, s in enumerate(disc)),
    )


def _stage_needs(
    system: System, units: list[Unit], signals: dict[Port, str], continuous, of_events: bool = False
) -> tuple[set, dict]:
    """What the later solver stages recompute: the units whose outputs reach a derivative directly
    (with ``of_events``: an event function).

    Starts from the inputs of the blocks with continuous states (or with events) and follows
    feedthrough back; an output declared equal to a state (``state_outputs``) is copied from the
    stage state instead.
    """
    blocks, drivers = system.blocks, system.driver_of()
    producer = {(u.block, o): u for u in units for o in u.outputs}
    state_local = {(s.block, s.state): s.local for s in continuous}
    needed: set[Unit] = set()
    passthrough: dict[str, str] = {}
    todo = [
        drivers[(n, q.name)]
        for n, b in blocks.items()
        if (b.events if of_events else b.states)
        for q in b.inputs
    ]
    seen: set[Port] = set()
    while todo:
        port = todo.pop()
        if port in seen:
            continue
        seen.add(port)
        st = blocks[port[0]].state_outputs.get(port[1])
        if st is not None:
            passthrough[signals[port]] = state_local[(port[0], st)]
            continue
        u = producer[port]
        if u not in needed:
            needed.add(u)
            todo.extend(drivers[(u.block, i)] for i in u.feedthrough)
    return needed, passthrough


def _records(system: System, signals: dict[Port, str], log: list[str] | None) -> tuple[Record, ...]:
    patterns = log if log is not None else system.log
    out = []
    for n, b in system.blocks.items():
        for q in b.outputs:
            known_as = system.names_of(f"{n}.{q.name}")
            if patterns is None or any(fnmatch.fnmatchcase(nm, p) for nm in known_as for p in patterns):
                out.append(Record(known_as[0], n, q.name, q.shape, signals[(n, q.name)]))
    return tuple(out)


def _periods(system: System) -> dict[str, int]:
    h = system.sim.dt
    return {
        n: 1 if b.sample_time == EVERY_STEP else int(round(b.sample_time / h))
        for n, b in system.blocks.items()
        if b.sample_time is not None
    }


def variable_step(system: System) -> bool:
    """Whether the continuous part of a step is taken in substeps (an adaptive solver, or events)."""
    from ..solvers import get_solver

    return get_solver(system.sim.solver).adaptive or any(b.events for b in system.blocks.values())


def plan_system(system: System, *, log: list[str] | None = None) -> Plan:
    """The :class:`Plan` of a system of one structural group (``log`` overrides ``system.log``)."""
    continuous, discrete = _state_slots(system)
    names = [(n, q.name) for n, b in system.blocks.items() for q in b.outputs]
    signals = {port: f"s{i}" for i, port in enumerate(names)}
    units = schedule(system)
    needed, passthrough = _stage_needs(system, units, signals, continuous)
    ev_needed, ev_pass = _stage_needs(system, units, signals, continuous, of_events=True)
    order = list(system.blocks)
    events = tuple(
        EventSlot(n, order.index(n), j, ev.direction, ev.terminal)
        for n, b in system.blocks.items()
        for j, ev in enumerate(b.events)
    )
    noise, k = [], 0
    for n, b in system.blocks.items():
        for j in range(len(b.noise)):
            noise.append(NoiseChannel(n, j, f"N{k}"))
            k += 1
    return Plan(
        blocks=tuple(system.blocks),
        units=tuple(units),
        continuous=continuous,
        discrete=discrete,
        signals=signals,
        drivers=system.driver_of(),
        stage_units=frozenset(needed),
        passthrough=passthrough,
        periods=_periods(system),
        records=_records(system, signals, log),
        noise=tuple(noise),
        events=events,
        event_units=frozenset(ev_needed),
        event_passthrough=dict(sorted(ev_pass.items())),
        grid=any(b.sample_time is not None or b.noise for b in system.blocks.values()),
    )
