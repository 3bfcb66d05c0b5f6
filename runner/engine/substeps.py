"""The continuous part of a step taken in substeps: error control, dense output, events, resets.

One copy of this logic serves every backend: :func:`write_substeps` writes it as Python source
lines that both the Python loop (:mod:`runner.engine.emit`) and the numba loop
(:mod:`runner.backends.numba_emit`) place where a fixed step writes its Runge-Kutta stages. A
backend only says how to write a block call (its ``hooks``). Diagrams without events on a
fixed-step solver never come here: their loop is the plain fixed step, bit for bit as before.

The solver keeps its own point ``(taus, xs)``, which may lie ahead of the loop's time ``t``, and
its last step (the segment from ``tprev``) with an interpolant ``xo + c1 th + ... + c4 th^4``:
dopri5's own quartic continuous extension (Shampine's, as scipy's RK45), otherwise the cubic
Hermite of the segment's ends. What the step from ``t`` to ``t + dt`` does:

* **Substeps.** An explicit Runge-Kutta tableau is applied from ``(taus, xs)`` with step ``hh``.
  A fixed-step solver takes one substep to the end of the step (or, after an event, to the end
  of what remains). An adaptive one (a tableau with an embedded estimate ``e``: ``dopri5``; or
  the Rosenbrock scheme ``rodas3``) estimates the error ``err = rms_i(est_i / (atol + rtol
  max(|x_i|, |x_new,i|)))``, rejects the substep when ``err > 1`` and chooses the next one with
  Hairer's PI controller (``fac = err^(1/(q+1) - 0.75 beta) / err_old^beta``, beta = 0.04 for
  dopri5, 0 for rodas3, safety 0.9, factors clamped to [0.2, 10]), never above ``HMAX``
  (``sim.max_step``, default ``dt``). The step size carries over from step to step, per
  scenario.
* **The record grid.** When the diagram has sample times or noise (its inputs jump on the
  grid) every substep ends on the grid, so sample hits are substep boundaries and every record
  is a computed point. Otherwise, with ``sim.max_step`` above ``dt``, a step may cross grid
  points, and the states there come from the step's interpolant (the outputs are then computed
  from them, as at any step).
* **Events.** At each new point the blocks' event functions are evaluated (with the
  derivatives there). A value that crossed zero in its declared direction since the previous
  point brackets an event; the earliest crossing of any event is found by bisection on the
  segment's interpolant, to ``event_tol`` in time. Bisection rather than a secant method
  because it needs nothing of the event function but its sign, finds the earliest of several
  crossings in one pass and takes the same number of evaluations in every backend. The segment
  is cut just past the crossing; every event crossed there is reset (in block order, so
  simultaneous events all happen) once the grid points before it are filled, and the solver
  goes on from the event time. A crossing from the end of one grid-bound step to the start of
  the next (an input that jumped at a sample hit) happens at the start of the step. More than
  ``max_events_per_step`` events in one step stop the run (chattering), naming the block. A
  crossing and its return inside one substep are not seen (the sign at the ends is all the
  check has): ``sim.max_step`` bounds that, and its default ``dt`` keeps it to the record step.

The numbers the generated code reads are named, never written as user text: ``DT`` (the step),
``TEND`` (the run's end), ``RTOL``, ``ATOL``, ``HMAX``, ``EVTOL``, ``MAXEV``; the tableau's
coefficients are literals (the solver is structure). Persistent solver values live in locals
that the backend loads and stores with the states: :func:`solver_vars`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from ..solvers import Tableau

__all__ = ["EventSlot", "SOLVER_VARS", "SLOT", "solver_vars", "write_substeps", "SubstepHooks"]

SOLVER_VARS = ("hcur", "errold", "nstep", "nrej", "nfev", "nev", "stop", "sblock", "sevent", "stime", "sstep")
"""The persistent locals of the substep loop, in the order a backend stores them."""

SLOT = {name: j for j, name in enumerate(SOLVER_VARS)}
"""Where each of :data:`SOLVER_VARS` is stored (``SV[SLOT["stop"]]``): read back after a chunk."""

BETA = 0.04  # Hairer's PI controller (dopri5): beta, and the exponent 1/(q + 1) - 0.75 beta


def _control(tab: Tableau) -> tuple[float, float]:
    """(exponent, beta) of the step-size controller: Hairer's PI for an explicit pair, the
    plain controller (beta = 0) for a Rosenbrock scheme."""
    beta = 0.0 if tab.implicit else BETA
    return 1.0 / (tab.error_order + 1) - 0.75 * beta, beta


ROSENBROCK = {
    # Rodas3 (Sandu, Verwer, Blom, Spee, Carmichael, Potra 1997), increments form:
    # W = I / (gamma h) - J;  W k1 = f0 + h d1 ft;  W k2 = f0 + h d2 ft + c21 k1 / h;
    # W k3 = f(t + h, y0 + a31 k1) + (c31 k1 + c32 k2) / h;
    # W k4 = f(t + h, y0 + a31 k1 + k3) + (c41 k1 + c42 k2 + c43 k3) / h;
    # y1 = y0 + a31 k1 + k3 + k4, and k4 is the error estimate (order 3, embedded 2).
    "rodas3": {
        "gamma": 0.5,
        "d1": 0.5,
        "d2": 1.5,
        "a31": 2.0,
        "c21": 4.0,
        "c31": 1.0,
        "c32": -1.0,
        "c41": 1.0,
        "c42": -1.0,
        "c43": -8.0 / 3.0,
    }
}


@dataclass(frozen=True)
class EventSlot:
    """Event ``index`` of block ``block`` (number ``bindex`` in the loop), global number ``e``."""

    block: str
    bindex: int
    index: int
    direction: int
    terminal: bool


POINT_VARS = ("taus", "tprev", "hlast", "fresh", "after", "pend")
"""The solver's own point and its last segment, kept from step to step (it may be ahead of t)."""


def solver_vars(n_events: int, states: list[int] | int = 0) -> list[str]:
    """Every persistent local, in the order a backend stores them: :data:`SOLVER_VARS`,
    :data:`POINT_VARS`, ``go<e>`` per event, then per continuous state the solver's point
    ``xs, fs``, the last segment's start ``xo, fo`` and its interpolant's coefficients ``c1_..c4_``."""
    ids = list(range(states)) if isinstance(states, int) else list(states)
    per_state = [f"{v}{i}" for i in ids for v in ("xs", "fs", "xo", "fo", "c1_", "c2_", "c3_", "c4_")]
    return list(SOLVER_VARS) + list(POINT_VARS) + [f"go{e}" for e in range(n_events)] + per_state


class SubstepHooks(Protocol):
    """What a backend's writer supplies: how to write a block call at an evaluation point."""

    def emit(self, line: str) -> None: ...

    def eval_point(self, ind: str, tvar: str, derivs: str | None, events: bool) -> None:
        """At (tvar, y-locals): the units the derivatives (and, with ``events``, the event
        functions) need, then the derivatives into ``<derivs><i>`` (None: none), then the event
        values into ``g<e>``."""

    def reset(self, ind: str, tvar: str, ev: EventSlot) -> None:
        """Block ``ev.block``'s reset for its event ``ev.index``: into its y-locals and d-locals."""


def _crossing(ev: EventSlot, old: str, new: str) -> str:
    if ev.direction < 0:
        return f"({old} > 0.0 and {new} <= 0.0)"
    if ev.direction > 0:
        return f"({old} < 0.0 and {new} >= 0.0)"
    return f"(({old} > 0.0 and {new} <= 0.0) or ({old} < 0.0 and {new} >= 0.0))"


def _sum(terms: list[str]) -> str:
    return " + ".join(terms) if terms else "0.0"


def write_substeps(
    w: SubstepHooks,
    ind: str,
    *,
    tableau: Tableau,
    states: list[int],
    state_block: list[int],
    events: list[EventSlot],
    num: Callable[[str], str],
    grid: bool,
) -> None:
    """Write the continuous part of one step (see the module docstring) at indentation ``ind``.

    ``states`` are the continuous state numbers (locals ``x<i>``), ``state_block`` the number of
    the block that owns each, ``num(name)`` how the backend writes the run's numbers (``DT``,
    ``TEND``, ``RTOL``, ...). ``grid``: every step ends on the record grid (a diagram with sample
    times or noise, whose inputs jump there); else the solver's point runs ahead and the grid is
    filled from the last step's cubic Hermite interpolant. After it the locals ``x<i>`` and the
    modes hold the state at ``t + dt``; ``stop`` is nonzero when the run must stop (``sblock``,
    ``sevent``, ``stime`` say where).
    """
    e = w.emit
    tab, S = tableau, tableau.stages
    adaptive = tab.adaptive
    expo, beta = _control(tab)
    E = len(events)
    n = len(states)
    I1, I2, I3, I4, I5 = (ind + "    " * k for k in (1, 2, 3, 4, 5))

    def interp(i_: str, th: str, into: str = "y") -> None:
        """The last segment's interpolant at ``th`` in [0, 1]: xo + c1 th + ... + c4 th^4."""
        for i in states:
            e(f"{i_}{into}{i} = xo{i} + {th} * (c1_{i} + {th} * (c2_{i} + {th} * (c3_{i} + {th} * c4_{i})))")

    def hermite_coefficients(i_: str) -> None:
        """The cubic Hermite of the segment's ends (states and slopes) in powers of theta."""
        if not states:
            e(f"{i_}pass")  # (no continuous states: events on inputs alone)
        for i in states:
            e(f"{i_}dl = xs{i} - xo{i}")
            e(f"{i_}c1_{i} = hlast * fo{i}")
            e(f"{i_}c2_{i} = 3.0 * dl - hlast * (2.0 * fo{i} + fs{i})")
            e(f"{i_}c3_{i} = hlast * (fo{i} + fs{i}) - 2.0 * dl")
            e(f"{i_}c4_{i} = 0.0")

    def any_crossed() -> str:
        return " or ".join(_crossing(ev, f"go{k}", f"g{k}") for k, ev in enumerate(events))

    def load_point(i_: str) -> None:
        for i in states:
            e(f"{i_}y{i} = xs{i}")

    e(f"{ind}tend = t + {num('DT')}")
    e(f"{ind}nev_k = 0")
    e(f"{ind}if taus < 0.0 or {'True' if grid else 'False'}:")  # the first step, or a grid-bound one
    e(f"{I1}taus = t")
    for i in states:
        e(f"{I1}xs{i} = x{i}")
    e(f"{I1}hlast = 0.0")
    e(f"{I1}fresh = 1.0")
    e(f"{ind}while True:")
    # -- an event located at taus: its resets (unless a grid point comes first) ------------------
    if E:
        e(f"{I1}if pend != 0.0:")
        e(f"{I2}if taus > tend:")
        e(f"{I2}    break")
        load_point(I2)
        w.eval_point(I2, "taus", None, True)
        e(f"{I2}nfev += 1")
        for k, ev in enumerate(events):  # every event crossed at this point happens, in block order
            e(f"{I2}if {_crossing(ev, f'go{k}', f'g{k}')}:")
            e(f"{I3}nev += 1")
            e(f"{I3}nev_k += 1")
            if ev.terminal:
                e(f"{I3}stop = 3.0")
                e(f"{I3}sblock = {float(ev.bindex)!r}")
                e(f"{I3}sevent = {float(ev.index)!r}")
                e(f"{I3}stime = taus")
            else:
                w.reset(I3, "taus", ev)
                e(f"{I3}if nev_k > {num('MAXEV')}:")
                e(f"{I3}    stop = 1.0")
                e(f"{I3}    sblock = {float(ev.bindex)!r}")
                e(f"{I3}    sevent = {float(ev.index)!r}")
                e(f"{I3}    stime = taus")
        for i in states:
            e(f"{I2}xs{i} = y{i}")
        e(f"{I2}pend = 0.0")
        e(f"{I2}if stop != 0.0:")
        e(f"{I2}    break")
        e(f"{I2}fresh = 1.0")
        e(f"{I2}after = 1.0")
        e(f"{I2}hlast = 0.0")
    # -- the slope (and event values) at the solver's point ---------------------------------------
    e(f"{I1}if fresh != 0.0:")
    load_point(I2)
    w.eval_point(I2, "taus", "fs", bool(E))
    e(f"{I2}nfev += 1")
    e(f"{I2}fresh = 0.0")
    if tab.dense is None:  # the segment just taken ends here: its interpolant, from both slopes
        e(f"{I2}if hlast > 0.0:")
        hermite_coefficients(I3)
    if E:
        e(f"{I2}if after == 0.0 and ({any_crossed()}):")
        e(f"{I3}if hlast > 0.0:")  # the earliest crossing in (tprev, taus], by bisection
        e(f"{I4}th_a = 0.0")
        e(f"{I4}th_b = 1.0")
        e(f"{I4}while (th_b - th_a) * hlast > {num('EVTOL')}:")
        e(f"{I5}th_m = 0.5 * (th_a + th_b)")
        interp(I5, "th_m")
        e(f"{I5}tm = tprev + th_m * hlast")
        w.eval_point(I5, "tm", None, True)
        e(f"{I5}nfev += 1")
        e(f"{I5}if {any_crossed()}:")
        e(f"{I5}    th_b = th_m")
        e(f"{I5}else:")
        e(f"{I5}    th_a = th_m")
        e(f"{I4}if th_b < 1.0:")  # the segment ends just past the crossing (th_b = 1: as it was)
        interp(I5, "th_b")
        e(f"{I5}te = tprev + th_b * hlast")
        w.eval_point(I5, "te", "fs", False)
        e(f"{I5}nfev += 1")
        for i in states:  # the same interpolant over the shorter segment
            e(f"{I5}xs{i} = y{i}")
            e(f"{I5}c1_{i} = c1_{i} * th_b")
            e(f"{I5}c2_{i} = c2_{i} * th_b * th_b")
            e(f"{I5}c3_{i} = c3_{i} * th_b * th_b * th_b")
            e(f"{I5}c4_{i} = c4_{i} * th_b * th_b * th_b * th_b")
        e(f"{I5}hlast = te - tprev")
        e(f"{I5}taus = te")
        e(f"{I3}pend = 1.0")
        e(f"{I3}continue")
        for k in range(E):
            e(f"{I2}go{k} = g{k}")
        e(f"{I2}after = 0.0")
    e(f"{I1}if taus >= tend:")
    e(f"{I1}    break")
    # -- one substep from (taus, xs), slope fs ----------------------------------------------------
    if grid:
        e(f"{I1}tlim = tend")
    else:  # the run's end (never short of this step's end by a rounding)
        e(f"{I1}tlim = {num('TEND')}")
        e(f"{I1}if tlim < tend:")
        e(f"{I1}    tlim = tend")
    if adaptive:
        e(f"{I1}if hcur <= 0.0:")
        e(f"{I1}    hcur = {num('HMAX')} if {num('HMAX')} < tend - taus else tend - taus")
        e(f"{I1}hh = hcur")
        e(f"{I1}trunc = False")
        e(f"{I1}if taus + 1.0001 * hh >= tlim:")  # land on the limit, with no sliver of a step left
        e(f"{I1}    hh = tlim - taus")
        e(f"{I1}    trunc = True")
    else:
        e(f"{I1}hh = tend - taus")
    for s_ in range(1, S if not tab.implicit else 1):
        e(f"{I1}ts = taus + {tab.c[s_]!r} * hh")
        for i in states:
            terms = [
                f"{tab.a[s_][j]!r} * {'fs' if j == 0 else f'k{j}_'}{i}"
                for j in range(s_)
                if tab.a[s_][j] != 0.0
            ]
            e(f"{I1}y{i} = xs{i} + hh * ({_sum(terms)})")
        w.eval_point(I1, "ts", f"k{s_}_", False)
    if tab.implicit:
        _rosenbrock(w, I1, tab, states, bool(E), num)
    else:
        e(f"{I1}nfev += {S - 1:d}")
        if tab.fsal:
            for i in states:
                e(f"{I1}q{i} = y{i}")
        else:
            for i in states:
                terms = [
                    f"{tab.b[j]!r} * {'fs' if j == 0 else f'k{j}_'}{i}" for j in range(S) if tab.b[j] != 0.0
                ]
                e(f"{I1}q{i} = xs{i} + hh * ({_sum(terms)})")
    if adaptive:
        e(f"{I1}err = 0.0")
        e(f"{I1}worst = 0.0")
        e(f"{I1}wblock = {float(state_block[0]) if state_block else 0.0!r}")
        for i, blk in zip(states, state_block):
            if tab.implicit:
                est = f"r{i}"
            else:
                terms = [
                    f"{tab.e[j]!r} * {'fs' if j == 0 else f'k{j}_'}{i}" for j in range(S) if tab.e[j] != 0.0
                ]
                est = f"hh * ({_sum(terms)})"
            e(f"{I1}ee = {est} / ({num('ATOL')} + {num('RTOL')} * max(abs(xs{i}), abs(q{i})))")
            e(f"{I1}ee = ee * ee")
            e(f"{I1}err += ee")
            e(f"{I1}if not (ee <= worst):")
            e(f"{I1}    worst = ee")
            e(f"{I1}    wblock = {float(blk)!r}")
        e(f"{I1}err = math.sqrt(err / {float(max(n, 1))!r})")
        e(f"{I1}if not (err <= 1.0):")  # rejected (NaN too): a smaller step from the same point
        e(f"{I1}    nrej += 1")
        e(f"{I1}    fac = err ** {expo!r} / 0.9")
        e(f"{I1}    if not (fac < 5.0):")
        e(f"{I1}        fac = 5.0")
        e(f"{I1}    hcur = hh / fac")
        e(f"{I1}    if hcur < 1e-14 * max(abs(taus), {num('DT')}):")
        e(f"{I1}        stop = 2.0")
        e(f"{I1}        sblock = wblock")
        e(f"{I1}        sevent = -1.0")
        e(f"{I1}        stime = taus")
        e(f"{I1}        break")
        e(f"{I1}    continue")
        e(f"{I1}fac = err ** {expo!r} / errold ** {beta!r} / 0.9")
        e(f"{I1}if fac < 0.1:")
        e(f"{I1}    fac = 0.1")
        e(f"{I1}if fac > 5.0:")
        e(f"{I1}    fac = 5.0")
        e(f"{I1}hnew = hh / fac")
        e(f"{I1}if hnew > {num('HMAX')}:")
        e(f"{I1}    hnew = {num('HMAX')}")
        e(f"{I1}errold = err if err > 1e-4 else 1e-4")
        e(f"{I1}if not trunc or hnew < hcur:")  # a step cut short by the limit keeps its size
        e(f"{I1}    hcur = hnew")
    for i in states:
        if tab.dense is not None:  # the method's own continuous extension
            for m in range(4):
                terms = [
                    f"{tab.dense[j][m]!r} * {'fs' if j == 0 else f'k{j}_'}{i}"
                    for j in range(S)
                    if tab.dense[j][m] != 0.0
                ]
                e(f"{I1}c{m + 1}_{i} = hh * ({_sum(terms)})")
        e(f"{I1}xo{i} = xs{i}")
        e(f"{I1}fo{i} = fs{i}")
        e(f"{I1}xs{i} = q{i}")
    e(f"{I1}hlast = hh")
    e(f"{I1}tprev = taus")
    if adaptive:
        e(f"{I1}taus = tlim if trunc else taus + hh")
    else:
        e(f"{I1}taus = tend")
    e(f"{I1}nstep += 1")
    if tab.fsal and not E:
        for i in states:
            e(f"{I1}fs{i} = k{S - 1}_{i}")
    else:
        e(f"{I1}fresh = 1.0")
    # -- the state at the grid point: the solver's point, or its last segment's interpolant ------
    e(f"{ind}if taus == tend or hlast <= 0.0:")
    e(f"{I1}pass")
    for i in states:
        e(f"{I1}x{i} = xs{i}")
    e(f"{ind}else:")
    e(f"{I1}th_g = (tend - tprev) / hlast")
    interp(I1, "th_g", into="x")


def _rosenbrock(w: SubstepHooks, ind: str, tab: Tableau, states: list[int], events: bool, num) -> None:
    """The stages of a Rosenbrock substep (:data:`ROSENBROCK`): the Jacobian by forward differences
    (one evaluation per state, at the substep's start, columns in a loop so the code stays
    linear in the states), dF/dt likewise, then four linear solves with one matrix. Leaves the
    new state in ``q<i>`` and the error increments in ``r<i>``."""
    e = w.emit
    c = ROSENBROCK[tab.implicit]
    n = len(states)
    I1 = ind + "    "
    e(f"{ind}XV = np.array([{', '.join(f'xs{i}' for i in states)}])")
    e(f"{ind}FV = np.array([{', '.join(f'fs{i}' for i in states)}])")
    e(f"{ind}JAC = np.empty(({n:d}, {n:d}))")
    e(f"{ind}for jc in range({n:d}):")
    e(f"{I1}dj = 1.4901161193847656e-08 * max(1.0, abs(XV[jc]))")
    e(f"{I1}YV = XV.copy()")
    e(f"{I1}YV[jc] = YV[jc] + dj")
    for k, i in enumerate(states):
        e(f"{I1}y{i} = YV[{k:d}]")
    w.eval_point(I1, "taus", "fj", False)
    for k, i in enumerate(states):
        e(f"{I1}JAC[{k:d}, jc] = (fj{i} - fs{i}) / dj")
    e(f"{ind}dtj = 1.4901161193847656e-08 * max(1.0, abs(taus))")
    for i in states:
        e(f"{ind}y{i} = xs{i}")
    e(f"{ind}ttj = taus + dtj")
    w.eval_point(ind, "ttj", "fj", False)
    e(f"{ind}FT = np.array([{', '.join(f'(fj{i} - fs{i}) / dtj' for i in states)}])")
    e(f"{ind}nfev += {n + 1:d}")
    e(f"{ind}WM = -JAC")
    e(f"{ind}for jc in range({n:d}):")
    e(f"{I1}WM[jc, jc] = WM[jc, jc] + 1.0 / ({c['gamma']!r} * hh)")
    e(f"{ind}K1 = np.linalg.solve(WM, FV + ({c['d1']!r} * hh) * FT)")
    e(f"{ind}K2 = np.linalg.solve(WM, FV + ({c['d2']!r} * hh) * FT + ({c['c21']!r} / hh) * K1)")
    e(f"{ind}YV = XV + {c['a31']!r} * K1")
    for k, i in enumerate(states):
        e(f"{ind}y{i} = YV[{k:d}]")
    e(f"{ind}ts = taus + hh")
    w.eval_point(ind, "ts", "fj", False)
    e(f"{ind}RF3 = np.array([{', '.join(f'fj{i}' for i in states)}])")
    e(f"{ind}K3 = np.linalg.solve(WM, RF3 + ({c['c31']!r} / hh) * K1 + ({c['c32']!r} / hh) * K2)")
    e(f"{ind}YV = YV + K3")
    for k, i in enumerate(states):
        e(f"{ind}y{i} = YV[{k:d}]")
    w.eval_point(ind, "ts", "fj", False)
    e(f"{ind}RF4 = np.array([{', '.join(f'fj{i}' for i in states)}])")
    e(
        f"{ind}K4 = np.linalg.solve(WM, RF4 + ({c['c41']!r} / hh) * K1 + ({c['c42']!r} / hh) * K2"
        f" + ({c['c43']!r} / hh) * K3)"
    )
    e(f"{ind}nfev += 2")
    for k, i in enumerate(states):
        e(f"{ind}q{i} = YV[{k:d}] + K4[{k:d}]")
        e(f"{ind}r{i} = K4[{k:d}]")


class SolverStop(Exception):
    """Raised by the loop when the substeps ask to stop (``stop``: 1 chattering, 2 step size
    underflow, 3 a terminal event; :func:`stop_of`); says where and why."""

    def __init__(self, status: str, message: str, block: str | None, time: float):
        super().__init__(message)
        self.status, self.message, self.block, self.time = status, message, block, time


def initial_solver_values(n_events: int, n_states: int) -> list[float]:
    """The persistent solver values at t = 0: no step size yet, no solver point (``taus`` < 0),
    no previous event values (NaN: no crossing can be seen before the first point)."""
    base = [0.0, 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    point = [-1.0, 0.0, 0.0, 1.0, 0.0, 0.0]  # taus, tprev, hlast, fresh, after, pend
    return base + point + [float("nan")] * n_events + [0.0] * (8 * n_states)


def stop_of(code: float, block_index: float, event_index: float, time: float, blocks) -> SolverStop:
    """The :class:`SolverStop` for the values the loop left in ``stop``, ``sblock``, ``sevent``, ``stime``."""
    name = blocks[int(block_index)][0] if blocks else "?"
    b = blocks[int(block_index)][1] if blocks else None
    ev = b.events[int(event_index)].name if b is not None and 0 <= int(event_index) < len(b.events) else None
    code = int(code)
    if code == 1:
        return SolverStop(
            "failed",
            f"chattering at t = {time:.9g} s in block {name}: more than the allowed events in one step "
            f"(event {ev}); raise sim.max_events_per_step, or give the block a hysteresis or a rest state",
            name,
            time,
        )
    if code == 2:
        return SolverStop(
            "failed",
            f"step size underflow at t = {time:.9g} s: the error estimate of block {name}'s states cannot "
            "be met with a step above 1e-14 t; the model is stiff or singular here (loosen sim.rtol/atol)",
            name,
            time,
        )
    return SolverStop(
        "event", f"stopped at t = {time:.9g} s by the terminal event {ev} of block {name}", name, time
    )


def solver_stats(values) -> dict[str, int]:
    """Steps taken, rejected steps, function evaluations and events, from the persistent values
    (one scenario's list, or a ``(B, m)`` array: summed over the scenarios)."""
    v = np.atleast_2d(np.asarray(values, dtype=float))
    names = {"steps": "nstep", "rejected": "nrej", "evaluations": "nfev", "events": "nev"}
    return {k: int(v[:, SLOT[var]].sum()) for k, var in names.items()}


def largest_step(sim, grid: bool) -> float:
    """``HMAX``: ``sim.max_step``, by default ``dt``; never beyond ``dt`` when steps end on the grid.

    The default keeps an event from being missed by a step that jumps over a crossing and its
    return (events are seen by the sign at the steps' ends); a larger ``max_step`` lets a smooth
    plant take steps across several grid points (filled from the interpolant).
    """
    if sim.max_step is None:
        return sim.dt
    return min(sim.max_step, sim.dt) if grid else min(sim.max_step, sim.t_end)
