"""Write the source of the numba-compiled loop of a diagram (a module saved to the cache folder).

The module binds each block's own ``output``/``derivatives``/``update`` functions under
``numba.njit`` (``self`` is passed as ``None``: a compiled block keeps nothing on its instance),
defines one named tuple type per block for its parameters, and one ``chunk`` function under
``njit(cache=True)``: the scenario loop outside, the time loop inside, with the same statements
in the same order as :mod:`runner.engine`'s Python loop (so results agree to the last bit
wherever the floating-point operations are the same).

``chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS, PV, H, PER, L)`` advances every scenario from
step ``k0`` to ``k1`` (when ``k1 > n`` the last pass only evaluates and records the outputs at
``t = n dt``). ``XS``/``SS`` hold the scalar states/signals of each scenario as columns of
``(B, n)`` arrays, ``XA``/``SA`` the array-valued ones, ``NZ`` the standard normals
``(channel, step - k0, scenario)``, ``R`` the recorded arrays ``(scenario, row, ...)``,
``PA``/``PS``/``PV`` the parameters (see :mod:`runner.backends.numba_params`).

The source is the structure only (the cache key is its hash): the step's numbers are arguments.
``H`` holds ``dt`` and the solver's ``c_s dt``, ``a_sj dt`` and ``b_j dt`` (:func:`step_constants`,
the same products the Python loop writes as literals, so every number is bit for bit the same),
``PER`` the sample period in steps of each sample time (:func:`sample_classes`) and ``L`` the
recording stride: ``name:``, ``t_end``, ``dt``, the seeds, every non-structural number and the
recording settings change no line. No user text is written either: blocks are named by their
index, and a block class's module and name are checked to be dotted identifiers.
"""

from __future__ import annotations

import inspect
import keyword
from dataclasses import dataclass

from runner.block import EVERY_STEP
from runner.engine.emit import comment_text
from runner.engine.loop_plan import LoopPlan
from runner.engine.step import solver_locals, write_commits, write_continuous, write_outputs, write_updates
from runner.engine.substeps import SLOT

__all__ = ["Slot", "Layout", "emit_module", "step_constants", "sample_classes", "periods", "importable_name"]


@dataclass(frozen=True)
class Slot:
    """Where a state or signal local lives between chunks: a column of XS/SS or an entry of XA/SA."""

    var: str
    array: bool
    index: int


@dataclass(frozen=True)
class Layout:
    states: tuple[Slot, ...]  # continuous x0.. then discrete d0..
    signals: tuple[Slot, ...]  # s0..
    param_fields: dict[str, tuple[str, ...]]  # block -> named tuple fields
    param_source: dict[str, tuple[tuple[str, int, int], ...]]  # block -> (kind, index, length) per field


def importable_name(module: str, qualname: str) -> bool:
    """Whether ``from module import qualname`` is a statement of dotted identifiers only."""

    def ident(w: str) -> bool:
        return w.isidentifier() and not keyword.iskeyword(w) and w.isascii()

    return all(ident(w) for w in module.split(".")) and ident(qualname)


def _step_names(plan: LoopPlan) -> list[tuple[str, float]]:
    """``(local, coefficient)`` of every time constant of a step, ``dt`` first."""
    tab = plan.tableau
    out = [("HH", 1.0)]
    if not plan.cont_blocks:
        return out
    for s in range(1, tab.stages):
        out.append((f"HC{s}", tab.c[s]))
        out += [(f"HA{s}_{j}", tab.a[s][j]) for j in range(s) if tab.a[s][j] != 0.0]
    out += [(f"HB{j}", tab.b[j]) for j in range(tab.stages) if tab.b[j] != 0.0]
    return out


SOLVER_NUMBERS = ("RTOL", "ATOL", "HMAX", "EVTOL", "MAXEV")
"""The substeps' numbers after the time constants in ``H`` (:attr:`LoopPlan.solver_numbers`)."""


def _h_names(plan: LoopPlan) -> list[str]:
    return [name for name, _ in _step_names(plan)] + (list(SOLVER_NUMBERS) if plan.variable else [])


def step_constants(plan: LoopPlan) -> tuple[float, ...]:
    """``H``: ``dt`` and the products ``coefficient * dt`` (as the Python loop computes them);
    with substeps, then the solver's numbers (rtol, atol, largest step, event tolerance, events
    per step)."""
    h = plan.dt
    out = tuple(h if name == "HH" else c * h for name, c in _step_names(plan))
    return out + (tuple(plan.solver_numbers) if plan.variable else ())


def sample_classes(plan: LoopPlan) -> tuple[list[str], dict[str, int]]:
    """The sampled blocks' classes: one per distinct sample time (blocks in diagram order), and
    block -> its class. ``EVERY_STEP`` blocks are updated at every step and have none."""
    times: list = []
    cls: dict[str, int] = {}
    for n in plan.names:
        st = plan.blocks[n].sample_time
        if n not in plan.period or st == EVERY_STEP:
            continue
        if st not in times:
            times.append(st)
        cls[n] = times.index(st)
    return [f"PER{c}" for c in range(len(times))], cls


def periods(plan: LoopPlan) -> tuple[int, ...]:
    """``PER``: the period in steps of each sample class (what the step's ``dt`` makes of it)."""
    names, cls = sample_classes(plan)
    out = [0] * len(names)
    for n, c in cls.items():
        out[c] = plan.period[n]
    return tuple(out)


def _takes_self(cls, attr: str) -> bool:
    return not isinstance(inspect.getattr_static(cls, attr), staticmethod)


class _Writer:
    def __init__(self, plan: LoopPlan, layout: Layout):
        self.plan, self.layout = plan, layout
        self.lines: list[str] = []
        self.index = {n: i for i, n in enumerate(plan.names)}

    def emit(self, text: str) -> None:
        self.lines.append(text)

    # -- module head: imports, function bindings, parameter types ---------------------------
    def head(self, key: str) -> None:
        p = self.plan
        self.emit(
            f'"""blockrun: the compiled loop of one diagram structure (key {key}); generated, do not edit."""'
        )
        self.emit("import collections")
        self.emit("import math  # noqa: F401  (the substeps' error norm)")
        self.emit("import numpy as np  # noqa: F401  (a Rosenbrock substep's linear solves)")
        self.emit("import numba")
        self.emit("import runner.backends.numba_ops  # noqa: F401  (ops under numba)")
        classes: dict[type, str] = {}
        for n in p.names:
            cls = type(p.blocks[n])
            if cls not in classes:
                classes[cls] = f"C{len(classes)}"
                top = cls.__qualname__.split(".")[0]
                if not importable_name(cls.__module__, top):
                    raise ValueError(f"block class {cls.__module__!r}.{top!r} is not a dotted identifier")
                self.emit(f"from {cls.__module__} import {top} as {classes[cls]}")
        jit = 'numba.njit(error_model="numpy")'
        funcs: dict[object, str] = {}  # one dispatcher per function (sensors share theirs)
        tuples: dict[tuple, str] = {}  # one parameter type per (function set, fields)
        for n in p.names:
            b, i, c = p.blocks[n], self.index[n], classes[type(p.blocks[n])]
            self.emit(f"# block {i}: {comment_text(b.type_name)}")
            kinds = (
                [("F", "output")]
                + [("D", "derivatives")] * bool(b.states)
                + [("U", "update")] * bool(b.discrete_states and not b.modes)
                + [("G", "event"), ("Z", "reset")] * bool(b.events)
            )
            for kind, attr in kinds:
                fn = getattr(type(b), attr)
                if fn not in funcs:
                    funcs[fn] = f"J{len(funcs)}"
                    self.emit(f"{funcs[fn]} = {jit}({c}.{attr})")
                self.emit(f"{kind}{i} = {funcs[fn]}")
            key = (tuple(getattr(type(b), a) for _, a in kinds), self.layout.param_fields[n])
            if key not in tuples:
                tuples[key] = f"T{len(tuples)}"
                self.emit(f"{tuples[key]} = collections.namedtuple('{tuples[key]}', {list(key[1])!r})")
            self.emit(f"P{i}_type = {tuples[key]}")
        self.self_arg = {n: _takes_self(type(p.blocks[n]), "output") for n in p.names}
        self.per_names, self.per_class = sample_classes(p)

    def hit(self, n: str) -> str | None:
        """The condition of block ``n``'s sample hits (None: it runs at every step)."""
        c = self.per_class.get(n)
        return None if c is None else f"hit{c}"

    # -- pieces of the loop -----------------------------------------------------------------
    def xtuple(self, n: str, stage: int) -> str:
        xs = [f"{'x' if stage == 0 else 'y'}{i}" for i in self.plan.cont[n]] + [
            f"d{j}" for j in self.plan.disc[n]
        ]
        return "(" + "".join(f"{v}, " for v in xs) + ")"

    def utuple(self, n: str) -> str:
        return "(" + "".join(f"s{v}, " for v in self.plan.inputs_of(n)) + ")"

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
        b, i = self.plan.blocks[n], self.index[n]
        me = "None, " if self.self_arg[n] else ""
        noise = f", w{i}" if (b.noise and kind in ("F", "U")) else ""
        self.emit(
            f"{ind}{', '.join(targets)}, = {kind}{i}({me}{tvar}, {self.xtuple(n, stage)}, "
            f"{self.utuple(n)}, P{i}{noise}{extra})"
        )

    def call_unit(self, u, stage: int, tvar: str, ind: str) -> None:
        b = self.plan.blocks[u.block]
        sig = self.plan.signal
        tgt = [f"{'s' if o in u.outputs else '_'}{sig[(u.block, o)]}" for o in b.output_names()]
        self.call("F", u.block, stage, tvar, tgt, ind)

    def noise(self, ind: str) -> None:
        for n, chans in self.plan.noise.items():
            self.emit(f"{ind}w{self.index[n]} = (" + "".join(f"NZ[{c}, i, s], " for c in chans) + ")")

    def const(self, kind: str, s: int, j: int = 0) -> str:
        """The step constants are arguments (``H``): the source is the structure alone."""
        return {"c": f"HC{s}", "a": f"HA{s}_{j}", "b": f"HB{s}"}[kind]

    def record(self, ind: str) -> None:
        p = self.plan
        if not p.records:
            return
        self.emit(f"{ind}if k == knext:")  # every L-th step: row k // L
        for j, r in enumerate(p.records):
            self.emit(f"{ind}    R{j}[s, row] = s{r.signal}")
        self.emit(f"{ind}    row += 1")
        self.emit(f"{ind}    knext += L")

    # -- substeps: adaptive solvers and events (runner.engine.substeps) -----------------------
    def num(self, name: str) -> str:
        """The substeps' numbers are arguments too (``H``, then ``n`` steps)."""
        return {"DT": "HH", "TEND": "(n * HH)"}.get(name, name)

    def solver_stop(self, ind: str) -> None:  # the scenario stops here; Python reads SV after the chunk
        self.emit(f"{ind}if stop != 0.0:")
        self.emit(f"{ind}    sstep = k * 1.0")
        self.emit(f"{ind}    break")

    # -- the chunk function ---------------------------------------------------------------
    def unpack(self, ind: str) -> None:
        p, lay = self.plan, self.layout
        for tup, prefix, count in (
            ("R", "R", len(p.records)),
            ("PA", "PA", len(p.names)),
            ("PS", "PS", len(p.names)),
            ("PV", "PV", len(p.names)),
            ("XA", "XA", sum(s.array for s in lay.states)),
            ("SA", "SA", sum(s.array for s in lay.signals)),
        ):
            if count:
                self.emit(f"{ind}" + ", ".join(f"{prefix}{j}" for j in range(count)) + f", = {tup}")

    def load(self, ind: str) -> None:
        p, lay = self.plan, self.layout
        for n in p.names:
            i = self.index[n]
            args = [_field(i, kind, j, m) for kind, j, m in lay.param_source[n]]
            self.emit(f"{ind}P{i} = P{i}_type({', '.join(args)})")
        for slots, arr, sc in ((lay.states, "XA", "XS"), (lay.signals, "SA", "SS")):
            for sl in slots:
                src = f"{arr}{sl.index}[s].copy()" if sl.array else f"{sc}[s, {sl.index}]"
                self.emit(f"{ind}{sl.var} = {src}")

    def store(self, ind: str) -> None:
        lay = self.layout
        for slots, arr, sc in ((lay.states, "XA", "XS"), (lay.signals, "SA", "SS")):
            for sl in slots:
                dst = f"{arr}{sl.index}[s]" if sl.array else f"{sc}[s, {sl.index}]"
                self.emit(f"{ind}{dst} = {sl.var}")

    def chunk(self) -> None:
        variable = self.plan.variable
        self.emit("")
        self.emit("")
        self.emit('@numba.njit(cache=True, error_model="numpy", nogil=True)')
        self.emit(
            f"def chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS, PV, H, PER, L{', SV' if variable else ''}):"
        )
        self.emit("    " + ", ".join(_h_names(self.plan)) + ", = H")
        if self.per_names:
            self.emit("    " + ", ".join(self.per_names) + ", = PER")
        self.unpack("    ")
        self.emit("    for s in range(XS.shape[0]):")
        svars = solver_locals(self.plan)
        if variable:  # a scenario the substeps stopped stays where it stopped
            self.emit(f"        if SV[s, {SLOT['stop']:d}] != 0.0:")
            self.emit("            continue")
            for j, v in enumerate(svars):
                self.emit(f"        {v} = SV[s, {j:d}]")
        self.load(" " * 8)
        if self.plan.records:  # the next recorded step and its row
            self.emit("        row = (k0 + L - 1) // L")
            self.emit("        knext = row * L")
        for c, per in enumerate(self.per_names):  # the next sample hit of each sample time
            self.emit(f"        next{c} = (k0 + {per} - 1) // {per} * {per}")
        self.emit("        for k in range(k0, k1):")
        ind = " " * 12
        self.emit(f"{ind}t = k * HH")
        self.emit(f"{ind}i = k - k0")
        for c in range(len(self.per_names)):
            self.emit(f"{ind}hit{c} = k == next{c}")
        write_outputs(self, self.plan, ind)
        self.record(ind)
        self.emit(f"{ind}if k == n:")
        self.emit(f"{ind}    break")
        write_updates(self, self.plan, ind)
        write_continuous(self, self.plan, ind)
        write_commits(self, self.plan, ind)
        for c, per in enumerate(self.per_names):
            self.emit(f"{ind}if hit{c}:")
            self.emit(f"{ind}    next{c} += {per}")
        self.store(" " * 8)
        if variable:
            for j, v in enumerate(svars):
                self.emit(f"        SV[s, {j:d}] = {v}")
        self.emit("    return 0")


def _field(i: int, kind: str, j: int, m: int) -> str:
    """Scenario ``s``'s value of a parameter field (kinds: :mod:`runner.backends.numba_params`)."""
    if kind == "a":
        return f"PA{i}[s, {j}]"
    if kind == "v":
        return f"PV{i}[{j}][s]"
    if kind == "t":
        return "(" + "".join(f"PV{i}[{j}][s, {e}], " for e in range(m)) + ")"
    return f"PS{i}[{j}]"


def emit_module(plan: LoopPlan, layout: Layout, key: str) -> str:
    """The source of the module that holds the compiled loop of ``plan``."""
    w = _Writer(plan, layout)
    w.head(key)
    w.chunk()
    return "\n".join(w.lines) + "\n"
