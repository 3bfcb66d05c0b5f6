"""One step of a diagram's loop, written once for every backend.

A step from ``t`` to ``t + dt`` is, in this order (Simulink's output-then-update order):

1. **outputs**: every unit's outputs at ``(t, x)``, in the order of the plan; a discrete block's
   only at its sample hits (held in between); a random block's with this step's draws;
2. (the backend records them);
3. **updates**: each discrete block's next state from the same inputs, at its hits, into
   temporaries ``e<j>``;
4. **the continuous part**: the Runge-Kutta stages of the fixed step (stage ``s`` at ``t + c_s
   h`` from ``y = x + h sum_j a_sj k_j``, then ``x += h sum_j b_j k_j``), or the substeps of an
   adaptive solver or of a diagram with events (:mod:`runner.engine.substeps`);
5. **commits**: the discrete states take their temporaries.

The functions below write these parts from the indexed plan (:class:`~runner.engine.loop_plan.
LoopPlan`: integer slots, locals ``x<i>`` continuous states, ``y<i>`` a stage's states, ``d<j>``
discrete states, ``s<k>`` signals, ``k<s>_<i>`` stage slopes). What differs between backends is
only how a block call is written and how the step's numbers appear (the Python loop writes them
as literals, the compiled loop reads them from its arguments so that its cache key is the
structure alone); a writer supplies that through :class:`StepHooks`. Both sets of numbers are the
same products (``a_sj * dt`` ...), so the backends agree to the last bit.
"""

from __future__ import annotations

from typing import Protocol

from ..graph import Unit
from .loop_plan import LoopPlan
from .substeps import EventSlot, solver_vars, write_substeps

__all__ = [
    "StepHooks",
    "write_outputs",
    "write_updates",
    "write_continuous",
    "write_commits",
    "write_eval_point",
    "write_reset",
    "write_variable",
    "solver_locals",
]


class StepHooks(Protocol):
    """What a backend's loop writer supplies."""

    def emit(self, line: str) -> None: ...

    def hit(self, block: str) -> str | None:
        """The condition of ``block``'s sample hits (None: every step)."""

    def noise(self, ind: str) -> None:
        """This step's draws, ``w<i> = (...)`` for each random block."""

    def call_unit(self, u: Unit, stage: int, tvar: str, ind: str) -> None:
        """``u``'s outputs into their signal locals (stage 0 reads ``x``, later stages ``y``)."""

    def call(
        self,
        kind: str,
        n: str,
        stage: int,
        tvar: str,
        targets: list[str],
        ind: str,
        note: str = "",
        extra: str = "",
    ) -> None:
        """``targets = <kind><i>(tvar, x or y, u, P<i>[, w<i>]<extra>)`` for block ``n``."""

    def const(self, kind: str, s: int, j: int = 0) -> str:
        """A step constant: ``c`` (c_s dt), ``a`` (a_sj dt), ``b`` (b_j dt)."""

    def num(self, name: str) -> str:
        """A number of the substeps: ``DT``, ``TEND``, ``RTOL``, ``ATOL``, ``HMAX``, ``EVTOL``, ``MAXEV``."""

    def solver_stop(self, ind: str) -> None:
        """What the loop does when the substeps set ``stop`` (raise, or leave the scenario)."""


def _under(w: StepHooks, cond: str | None, ind: str) -> str:
    """Open ``if cond:`` when there is a condition; the indentation of what follows."""
    if cond is None:
        return ind
    w.emit(f"{ind}if {cond}:")
    return ind + "    "


def write_outputs(w: StepHooks, p: LoopPlan, ind: str) -> None:
    """Stage 0: this step's draws, then every unit's outputs (held ones at their sample hits)."""
    w.noise(ind)
    for u in p.units:
        w.call_unit(u, 0, "t", _under(w, w.hit(u.block), ind))


def write_updates(w: StepHooks, p: LoopPlan, ind: str) -> None:
    """Discrete updates from the stage-0 inputs, into temporaries committed after the step."""
    for n in p.names:
        if not p.disc[n] or n not in p.period:  # a block's modes change at its events only
            continue
        w.call("U", n, 0, "t", [f"e{j}" for j in p.disc[n]], _under(w, w.hit(n), ind), note="update of ")


def write_commits(w: StepHooks, p: LoopPlan, ind: str) -> None:
    for n in p.names:
        if not p.disc[n] or n not in p.period:
            continue
        w.emit(_under(w, w.hit(n), ind) + "; ".join(f"d{j} = e{j}" for j in p.disc[n]))


def write_continuous(w: StepHooks, p: LoopPlan, ind: str) -> None:
    """The fixed step's Runge-Kutta stages (zero coefficients skipped), or the substeps.

    Stage ``s`` evaluates at ``t_s = t + c_s h`` from ``y = x + h sum_j a_sj k_j`` the units that
    feed a derivative (a function of t alone once per distinct ``c_s``; a state output copied
    from ``y``), then the derivatives into ``k<s>_<i>``; the step is ``x = x + h sum_j b_j k_j``.
    """
    if p.variable:
        write_variable(w, p, ind)
        return
    tab, cb = p.tableau, p.cont_blocks
    if not cb:
        return
    for n in cb:
        w.call("D", n, 0, "t", [f"k0_{v}" for v in p.cont[n]], ind, note="derivatives of ")
    last_c = {u: 0.0 for u in p.units}
    for s in range(1, tab.stages):
        cs = tab.c[s]
        w.emit(f"{ind}t{s} = t + {w.const('c', s)}")
        for n in cb:
            for v in p.cont[n]:
                terms = [f"{w.const('a', s, j)} * k{j}_{v}" for j in range(s) if tab.a[s][j] != 0.0]
                w.emit(f"{ind}y{v} = x{v}" + "".join(f" + {tm}" for tm in terms))
        for sv, xv in p.passthrough.items():
            w.emit(f"{ind}s{sv} = y{xv}")
        for u in p.units:
            if u not in p.later_stage_units or u.block in p.period:
                continue
            if p.blocks[u.block].time_only and last_c[u] == cs:
                continue  # a function of t alone, already evaluated at this t
            last_c[u] = cs
            w.call_unit(u, s, f"t{s}", ind)
        for n in cb:
            w.call("D", n, s, f"t{s}", [f"k{s}_{v}" for v in p.cont[n]], ind, note="derivatives of ")
    for n in cb:
        for v in p.cont[n]:
            terms = [f"{w.const('b', j)} * k{j}_{v}" for j in range(tab.stages) if tab.b[j] != 0.0]
            w.emit(f"{ind}x{v} = x{v}" + "".join(f" + {tm}" for tm in terms))


def state_ids(p: LoopPlan) -> list[int]:
    """The continuous states' numbers in the loop's order (locals ``x<i>``)."""
    return [i for n in p.names for i in p.cont[n]]


def solver_locals(p: LoopPlan) -> list[str]:
    """The substeps' persistent locals of ``p``, in the order a backend stores them."""
    return solver_vars(len(p.events), state_ids(p))


class _AtPoints:
    """The hooks of :func:`runner.engine.substeps.write_substeps` for one writer and plan."""

    def __init__(self, w: StepHooks, p: LoopPlan):
        self.w, self.p, self.emit = w, p, w.emit

    def eval_point(self, ind: str, tvar: str, derivs: str | None, events: bool) -> None:
        write_eval_point(self.w, self.p, ind, tvar, derivs, events)

    def reset(self, ind: str, tvar: str, ev: EventSlot) -> None:
        write_reset(self.w, self.p, ind, tvar, ev)


def write_variable(w: StepHooks, p: LoopPlan, ind: str) -> None:
    """The continuous part in substeps (:func:`runner.engine.substeps.write_substeps`), then the
    backend's reaction to a stop."""
    index = {n: k for k, n in enumerate(p.names)}
    write_substeps(
        _AtPoints(w, p),
        ind,
        tableau=p.tableau,
        states=state_ids(p),
        state_block=[index[n] for n in p.names for _ in p.cont[n]],
        events=list(p.events),
        num=w.num,
        grid=p.grid,
    )
    w.solver_stop(ind)


def write_eval_point(
    w: StepHooks, p: LoopPlan, ind: str, tvar: str, derivs: str | None, events: bool
) -> None:
    """The substeps' evaluation at (tvar, y-locals): the units the derivatives (with ``events``:
    the event functions) read, then the derivatives into ``<derivs><i>``, the event values into
    ``g<e>`` (:class:`runner.engine.substeps.SubstepHooks`)."""
    copies = dict(p.passthrough)
    if events:
        copies.update(p.event_passthrough or {})
    for sv, xv in sorted(copies.items()):
        w.emit(f"{ind}s{sv} = y{xv}")
    want = p.later_stage_units | (p.event_units if events else frozenset())
    for u in p.units:
        if u in want and u.block not in p.period:
            w.call_unit(u, 1, tvar, ind)
    if derivs is not None:
        for n in p.cont_blocks:
            w.call("D", n, 1, tvar, [f"{derivs}{v}" for v in p.cont[n]], ind, note="derivatives of ")
    if events:
        for n in p.names:
            evs = [f"g{e}" for e, ev in enumerate(p.events) if ev.block == n]
            if evs:
                w.call("G", n, 1, tvar, evs, ind, note="events of ")


def write_reset(w: StepHooks, p: LoopPlan, ind: str, tvar: str, ev: EventSlot) -> None:
    """Block ``ev.block``'s reset for its event ``ev.index``: into its y-locals and modes."""
    n = ev.block
    targets = [f"y{v}" for v in p.cont[n]] + [f"d{j}" for j in p.disc[n]]
    w.call("Z", n, 1, tvar, targets, ind, note="reset of ", extra=f", {ev.index:d}")
