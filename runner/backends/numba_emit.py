"""Write the source of the numba-compiled loop of a diagram (a module saved to the cache folder).

The module binds each block's own ``output``/``derivatives``/``update`` functions under
``numba.njit`` (``self`` is passed as ``None``: a compiled block keeps nothing on its instance),
defines one named tuple type per block for its parameters, and one ``chunk`` function under
``njit(cache=True)``: the scenario loop outside, the time loop inside, with the same statements
in the same order as :mod:`runner.engine`'s Python loop (so results agree to the last bit
wherever the floating-point operations are the same).

``chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS)`` advances every scenario from step ``k0`` to
``k1`` (when ``k1 > n`` the last pass only evaluates and records the outputs at ``t = n dt``).
``XS``/``SS`` hold the scalar states/signals of each scenario as columns of ``(B, n)`` arrays,
``XA``/``SA`` the array-valued ones, ``NZ`` the standard normals ``(channel, step - k0, scenario)``,
``R`` the recorded arrays ``(scenario, row, ...)``, ``PA``/``PS`` the parameters (see
:mod:`runner.backends.numba_params`).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

from .loop_plan import LoopPlan

__all__ = ["Slot", "Layout", "emit_module"]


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
    param_source: dict[str, tuple[tuple[str, int], ...]]  # block -> ("a", col) | ("s", i) per field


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
        self.emit("import numba")
        self.emit("import runner.backends.numba_ops  # noqa: F401  (ops under numba)")
        classes: dict[type, str] = {}
        for n in p.names:
            cls = type(p.blocks[n])
            if cls not in classes:
                classes[cls] = f"C{len(classes)}"
                self.emit(f"from {cls.__module__} import {cls.__qualname__.split('.')[0]} as {classes[cls]}")
        jit = 'numba.njit(error_model="numpy")'
        funcs: dict[object, str] = {}  # one dispatcher per function (sensors share theirs)
        tuples: dict[tuple, str] = {}  # one parameter type per (function set, fields)
        for n in p.names:
            b, i, c = p.blocks[n], self.index[n], classes[type(p.blocks[n])]
            self.emit(f"# {n} ({b.type_name})")
            kinds = (
                [("F", "output")]
                + [("D", "derivatives")] * bool(b.states)
                + [("U", "update")] * bool(b.discrete_states)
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

    # -- pieces of the loop -----------------------------------------------------------------
    def xtuple(self, n: str, stage: int) -> str:
        xs = [f"{'x' if stage == 0 else 'y'}{i}" for i in self.plan.cont[n]] + [
            f"d{j}" for j in self.plan.disc[n]
        ]
        return "(" + "".join(f"{v}, " for v in xs) + ")"

    def utuple(self, n: str) -> str:
        return "(" + "".join(f"s{v}, " for v in self.plan.inputs_of(n)) + ")"

    def call(self, kind: str, n: str, stage: int, tvar: str, targets: list[str], ind: str) -> None:
        b, i = self.plan.blocks[n], self.index[n]
        me = "None, " if self.self_arg[n] else ""
        noise = f", w{i}" if (b.noise and kind != "D") else ""
        self.emit(
            f"{ind}{', '.join(targets)}, = {kind}{i}({me}{tvar}, {self.xtuple(n, stage)}, "
            f"{self.utuple(n)}, P{i}{noise})"
        )

    def call_unit(self, u, stage: int, tvar: str, ind: str) -> None:
        b = self.plan.blocks[u.block]
        sig = self.plan.signal
        tgt = [f"{'s' if o in u.outputs else '_'}{sig[(u.block, o)]}" for o in b.output_names()]
        self.call("F", u.block, stage, tvar, tgt, ind)

    def stage0(self, ind: str) -> None:
        p = self.plan
        for n, chans in p.noise.items():
            self.emit(f"{ind}w{self.index[n]} = (" + "".join(f"NZ[{c}, i, s], " for c in chans) + ")")
        for u in p.units:
            per = p.period.get(u.block, 1)
            if per > 1:
                self.emit(f"{ind}if not k % {per}:")
                self.call_unit(u, 0, "t", ind + "    ")
            else:
                self.call_unit(u, 0, "t", ind)

    def record(self, ind: str) -> None:
        p = self.plan
        if not p.records:
            return
        L = p.log_every
        row = "k"
        if L > 1:
            self.emit(f"{ind}if not k % {L}:")
            ind += "    "
            row = f"k // {L}"
        for j, r in enumerate(p.records):
            self.emit(f"{ind}R{j}[s, {row}] = s{r.signal}")

    def discrete_updates(self, ind: str) -> None:
        p = self.plan
        for n in p.names:
            if not p.disc[n]:
                continue
            per = p.period[n]
            tmp = [f"e{j}" for j in p.disc[n]]
            if per == 1:
                self.call("U", n, 0, "t", tmp, ind)
            else:
                self.emit(f"{ind}if not k % {per}:")
                self.call("U", n, 0, "t", tmp, ind + "    ")

    def continuous(self, ind: str) -> None:
        p, tab, h = self.plan, self.plan.tableau, self.plan.dt
        cb = p.cont_blocks
        if not cb:
            return
        for n in cb:
            self.call("D", n, 0, "t", [f"k0_{v}" for v in p.cont[n]], ind)
        last_c = {u: 0.0 for u in p.units}
        for s in range(1, tab.stages):
            cs = tab.c[s]
            self.emit(f"{ind}t{s} = t + {cs * h!r}")
            for n in cb:
                for v in p.cont[n]:
                    terms = [f"{tab.a[s][j] * h!r} * k{j}_{v}" for j in range(s) if tab.a[s][j] != 0.0]
                    self.emit(f"{ind}y{v} = x{v}" + "".join(f" + {tm}" for tm in terms))
            for sv, xv in p.passthrough.items():
                self.emit(f"{ind}s{sv} = y{xv}")
            for u in p.units:
                if u not in p.later_stage_units or u.block in p.period:
                    continue
                if p.blocks[u.block].time_only and last_c[u] == cs:
                    continue
                last_c[u] = cs
                self.call_unit(u, s, f"t{s}", ind)
            for n in cb:
                self.call("D", n, s, f"t{s}", [f"k{s}_{v}" for v in p.cont[n]], ind)
        for n in cb:
            for v in p.cont[n]:
                terms = [f"{tab.b[j] * h!r} * k{j}_{v}" for j in range(tab.stages) if tab.b[j] != 0.0]
                self.emit(f"{ind}x{v} = x{v}" + "".join(f" + {tm}" for tm in terms))

    def commit(self, ind: str) -> None:
        p = self.plan
        for n in p.names:
            if not p.disc[n]:
                continue
            text = "; ".join(f"d{j} = e{j}" for j in p.disc[n])
            if p.period[n] == 1:
                self.emit(f"{ind}{text}")
            else:
                self.emit(f"{ind}if not k % {p.period[n]}:")
                self.emit(f"{ind}    {text}")

    # -- the chunk function ---------------------------------------------------------------
    def unpack(self, ind: str) -> None:
        p, lay = self.plan, self.layout
        for tup, prefix, count in (
            ("R", "R", len(p.records)),
            ("PA", "PA", len(p.names)),
            ("PS", "PS", len(p.names)),
            ("XA", "XA", sum(s.array for s in lay.states)),
            ("SA", "SA", sum(s.array for s in lay.signals)),
        ):
            if count:
                self.emit(f"{ind}" + ", ".join(f"{prefix}{j}" for j in range(count)) + f", = {tup}")

    def load(self, ind: str) -> None:
        p, lay = self.plan, self.layout
        for n in p.names:
            i = self.index[n]
            args = [f"PA{i}[s, {j}]" if kind == "a" else f"PS{i}[{j}]" for kind, j in lay.param_source[n]]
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
        h = self.plan.dt
        self.emit("")
        self.emit("")
        self.emit('@numba.njit(cache=True, error_model="numpy", nogil=True)')
        self.emit("def chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS):")
        self.unpack("    ")
        self.emit("    for s in range(XS.shape[0]):")
        self.load(" " * 8)
        self.emit("        for k in range(k0, k1):")
        ind = " " * 12
        self.emit(f"{ind}t = k * {h!r}")
        self.emit(f"{ind}i = k - k0")
        self.stage0(ind)
        self.record(ind)
        self.emit(f"{ind}if k == n:")
        self.emit(f"{ind}    break")
        self.discrete_updates(ind)
        self.continuous(ind)
        self.commit(ind)
        self.store(" " * 8)
        self.emit("    return 0")


def emit_module(plan: LoopPlan, layout: Layout, key: str) -> str:
    """The source of the module that holds the compiled loop of ``plan``."""
    w = _Writer(plan, layout)
    w.head(key)
    w.chunk()
    return "\n".join(w.lines) + "\n"
