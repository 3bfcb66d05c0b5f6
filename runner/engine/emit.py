"""The Python backend: write the step loop of a :class:`~runner.engine.plan.Plan` as Python source.

The loop has one local variable per state and per signal and calls each block's pure functions
directly: no graph, dict or pydantic work per step. Each block call carries a comment naming the
block's path and type, numbered like the order table of ``blockrun graph``. The source is valid
Python on its own: saved to a file and run, it rebuilds the blocks' functions and parameters with
blockrun (:func:`runner.engine.standalone.main`) and runs the loop.

No text from a user is ever part of the code: the diagram's name, file and text and the
overrides are data (``NAME = '...'``, written as Python literals by :func:`_literal`, which takes
plain data only), and names in comments are written as they are only when they are printable on
one line (else as their ``repr``). :func:`check_module` parses the finished module and refuses it
unless its top level is exactly the expected docstring, imports, literal assignments and
functions, so a name that could end a string or a comment is an error, never code.
"""

from __future__ import annotations

import ast
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..diagram import System
from ..graph import Unit
from ..solvers import Tableau
from .loop_plan import indexed
from .plan import Plan
from .step import solver_locals, write_commits, write_continuous, write_outputs, write_updates

__all__ = ["Source", "emit_source", "binding_names", "check_module", "comment_text"]

IND = " " * 12  # the body of the step loop


@dataclass
class Source:
    """The generated module and, per line number, the call it holds: (block, kind, ports)."""

    text: str
    origin: dict[int, tuple[str, str, tuple[str, ...]]] = field(default_factory=dict)


def binding_names(plan: Plan, system: System, variable: bool = False) -> list[str]:
    """The globals the loop reads: ``F<i>`` output, ``D<i>`` derivatives, ``U<i>`` update, ``P<i>``
    parameters, ``G<i>``/``Z<i>`` event values and reset; with substeps (``variable``) ``SV``, the
    solver's persistent values, and ``SF``, which raises the stop the solver asks for."""
    out = ["SV", "SF"] if variable else []
    for i, n in enumerate(plan.blocks):
        b = system.blocks[n]
        out += [f"F{i}", f"P{i}"] + ([f"D{i}"] if b.states else [])
        out += [f"U{i}"] if (b.discrete_states and not b.modes) else []
        out += [f"G{i}", f"Z{i}"] if b.events else []
    return sorted(out)


class _Writer:
    """Writes the loop line by line, remembering which call each line holds."""

    def __init__(self, plan: Plan, system: System, tableau: Tableau):
        self.plan, self.system, self.tableau = plan, system, tableau
        self.h, self.L = system.sim.dt, system.sim.log_every
        self.lines: list[str] = []
        self.origin: dict[int, tuple[str, str, tuple[str, ...]]] = {}
        self.unit_number = {u: k for k, u in enumerate(plan.units)}
        self.lp = indexed(plan, system)  # the step's description, as every loop writer reads it
        self.variable = self.lp.variable
        locals_ = [s.local for s in plan.continuous + plan.discrete] + list(plan.signals.values())
        self.unpack = ", ".join(locals_)

    def emit(self, line: str) -> None:
        self.lines.append(line)

    # -- calls ---------------------------------------------------------------------------------
    def _tuple(self, items: list[str]) -> str:
        return "(" + "".join(f"{v}, " for v in items) + ")" if items else "_E"

    def _x(self, n: str, stage: int) -> str:
        cont = self.plan.state_locals(n)
        xs = [v if stage == 0 else "y" + v[1:] for v in cont] + self.plan.state_locals(n, "discrete")
        return self._tuple(xs)

    def _u(self, n: str) -> str:
        b = self.system.blocks[n]
        return self._tuple([self.plan.signals[self.plan.drivers[(n, q.name)]] for q in b.inputs])

    def call(
        self,
        kind: str,
        n: str,
        stage: int,
        tvar: str,
        targets: list[str],
        ind: str,
        ports: tuple[str, ...] = (),
        note: str = "",
        extra: str = "",
    ) -> None:
        """``targets = <block n's output|derivatives|update|...>(...)  # number path (type)``."""
        b, i = self.system.blocks[n], self.plan.index(n)
        noise = f", w{i}" if (b.noise and kind in ("F", "U")) else ""
        self.origin[len(self.lines) + 1] = (n, kind, ports)
        self.emit(
            f"{ind}{', '.join(targets)}, = {kind}{i}({tvar}, {self._x(n, stage)}, {self._u(n)}, P{i}{noise}{extra})"
            f"  # {note}{comment_text(n)} ({comment_text(b.type_name)})"
        )

    # -- the hooks of runner.engine.step ---------------------------------------------------------
    def call_unit(self, u: Unit, stage: int, tvar: str, ind: str) -> None:
        self.unit(u, stage, tvar, ind)

    def hit(self, n: str) -> str | None:
        period = self.plan.periods.get(n)
        return None if period is None or period == 1 else f"not k % {period}"

    def noise(self, ind: str) -> None:
        for n in self.plan.blocks:
            if self.system.blocks[n].noise:
                i = self.plan.index(n)
                self.emit(f"{ind}w{i} = (" + "".join(f"{v}[i], " for v in self.plan.noise_locals(n)) + ")")

    def const(self, kind: str, s: int, j: int = 0) -> str:
        """The step constants as literals: the products the compiled loop receives as ``H``."""
        tab, h = self.tableau, self.h
        return repr(
            {"c": lambda: tab.c[s] * h, "a": lambda: tab.a[s][j] * h, "b": lambda: tab.b[s] * h}[kind]()
        )

    def unit(self, u: Unit, stage: int, tvar: str, ind: str) -> None:
        names = self.system.blocks[u.block].output_names()
        tgt = [self.plan.signals[(u.block, o)] if o in u.outputs else "_" for o in names]
        self.call("F", u.block, stage, tvar, tgt, ind, u.outputs, f"{self.unit_number[u]:d}  ")

    def log_rows(self, ind: str, row: str) -> None:
        for r_i, r in enumerate(self.plan.records):
            self.emit(f"{ind}R{r_i}[{row}] = {r.local}")

    def logging(self) -> None:
        if not self.plan.records:
            return
        if self.L == 1:
            self.log_rows(IND, "k")
            return
        self.emit(f"{IND}if not k % {self.L}:")
        self.emit(f"{IND}    j = k // {self.L}")
        self.log_rows(IND + "    ", "j")

    # -- substeps: adaptive solvers and events (runner.engine.substeps) ------------------------
    def num(self, name: str) -> str:
        """The substeps' numbers, as literals (like the step constants)."""
        lp = self.lp
        if name == "DT":
            return repr(float(self.h))
        if name == "TEND":
            return repr(float(lp.n_steps * self.h))
        value = dict(zip(("RTOL", "ATOL", "HMAX", "EVTOL", "MAXEV"), lp.solver_numbers))[name]
        return str(int(value)) if name == "MAXEV" else repr(float(value))

    def solver_stop(self, ind: str) -> None:
        self.emit(f"{ind}if stop != 0.0:")
        self.emit(f"{ind}    SF(stop, sblock, sevent, stime)")

    # -- the two functions -------------------------------------------------------------------------
    def save_state(self, ind: str) -> None:
        self.emit(f"{ind}S[:] = ({self.unpack},)" if self.unpack else f"{ind}pass")
        if self.variable:
            self.emit(f"{ind}SV[:] = [{', '.join(solver_locals(self.lp))}]")

    def preamble(self, signature: str, bindings: list[str]) -> None:
        """Unpack states, signals, noise and record buffers into locals; bind the functions."""
        self.emit(f"def {signature}:")
        if self.unpack:
            self.emit(f"    {self.unpack}, = S")
        if self.plan.noise:
            self.emit("    " + ", ".join(c.local for c in self.plan.noise) + ", = NZ")
        if self.plan.records:
            self.emit("    " + ", ".join(f"R{j}" for j in range(len(self.plan.records))) + ", = R")
        for key in bindings:
            self.emit(f"    {key} = _G_{key}")
        if self.variable:
            self.emit(f"    {', '.join(solver_locals(self.lp))}, = SV")

    def chunk(self, bindings: list[str]) -> None:
        """``_chunk(k0, k1, S, NZ, R)``: steps k0..k1-1; returns (step reached, exception or None)."""
        self.preamble("_chunk(k0, k1, S, NZ, R)", bindings)
        self.emit("    k = k0")
        self.emit("    try:")
        self.emit("        for k in range(k0, k1):")
        self.emit(f"{IND}t = k * {self.h!r}")
        if self.plan.noise:
            self.emit(f"{IND}i = k - k0")
        write_outputs(self, self.lp, IND)
        self.logging()
        write_updates(self, self.lp, IND)
        write_continuous(self, self.lp, IND)
        write_commits(self, self.lp, IND)
        self.emit("        k = k1")
        self.emit("    except BaseException as exc:")
        self.save_state("        ")
        self.emit("        return k, exc")
        self.save_state("    ")
        self.emit("    return k, None")

    def final(self, bindings: list[str]) -> None:
        """``_final(k, S, NZ, R)``: the outputs at t_end (no step after them)."""
        self.emit("")
        self.emit("")
        self.preamble("_final(k, S, NZ, R)", bindings)
        self.emit(f"    t = k * {self.h!r}")
        self.emit("    i = 0")
        write_outputs(self, self.lp, "    ")
        if self.plan.records:
            self.emit(f"    if not k % {self.L}:")
            self.log_rows("        ", f"k // {self.L}")
        self.save_state("    ")


def comment_text(text: str) -> str:
    """``text`` for a ``#`` comment of generated code: as it is when it is printable on one line,
    else its ``repr`` (which escapes every line break, U+2028 included, and every control)."""
    text = str.__str__(text)
    return text if text.isprintable() else repr(text)


def _literal(v) -> str:
    """Python source of a value of plain data, non-finite floats included (``float('inf')``).

    Only ``None``, bools, ints, floats, strings and lists, tuples and dicts of them are written
    (as ``repr`` of the plain built-in type, never a subclass's or another object's ``repr``);
    anything else is a TypeError, so no object's own text reaches the generated code.
    """
    if v is None or isinstance(v, (bool, np.bool_)):
        return repr(None if v is None else bool(v))
    if isinstance(v, (int, np.integer)):
        return int.__repr__(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return f"float({str(v)!r})" if not math.isfinite(v) else float.__repr__(v)
    if isinstance(v, str):
        return str.__repr__(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_literal(k)}: {_literal(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        inner = ", ".join(_literal(x) for x in v)
        return f"[{inner}]" if isinstance(v, list) else f"({inner}{',' if len(v) == 1 else ''})"
    raise TypeError(f"a {type(v).__name__} cannot be written into the generated loop (plain data only)")


def _header(plan: Plan, system: System, group: int) -> list[str]:
    path = os.path.abspath(system.file) if system.file and os.path.isfile(system.file) else ""
    return [
        f'"""blockrun: the generated step loop of the diagram NAME (file FILE), structural group {int(group):d}.',
        "",
        "Each block call is commented with its number in the order table, its path and its type.",
        "Saved to a file and run (python loop.py), it rebuilds the blocks' functions and parameters",
        "with blockrun and runs the loop below.",
        '"""',
        "",
        "import math  # noqa: F401 (for the blocks' inlined code)",
        "",
        "import numpy as np  # noqa: F401",
        "",
        f"NAME = {_literal(system.name)}",
        f"FILE = {_literal(system.file or '')}",
        f"DIAGRAM = {_literal(path)}",
        f"SOURCE = {_literal(system.source)}",
        f"SETS = {_literal(dict(system.sets))}",
        f"SIM = {_literal(system.sim.model_dump())}",
        f"GROUP = {int(group):d}",
        "_E = ()",
        "",
        "",
    ]


_TOP_NAMES = ("NAME", "FILE", "DIAGRAM", "SOURCE", "SETS", "SIM", "GROUP", "_E")


def _is_data(node: ast.AST) -> bool:
    """A literal of plain data (what :func:`_literal` writes), ``float('inf')`` included."""
    if isinstance(node, ast.Constant):
        return True
    if isinstance(node, (ast.List, ast.Tuple)):
        return all(_is_data(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        return all(k is not None and _is_data(k) for k in node.keys) and all(_is_data(x) for x in node.values)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return isinstance(node.operand, ast.Constant)
    return (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "float"
        and len(node.args) == 1
        and not node.keywords
        and isinstance(node.args[0], ast.Constant)
        and node.args[0].value in ("inf", "-inf", "nan")
    )


def check_module(text: str) -> None:
    """Refuse (ValueError) a generated module whose top level is not exactly what :func:`emit_source`
    writes: a docstring, ``import math``, ``import numpy as np``, the data assignments (plain
    literals), ``_chunk``, ``_final`` and the ``__main__`` guard. Text that escaped a string or
    a comment would show here as another statement."""
    body = ast.parse(text).body
    kinds = []
    for node in body:
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and not kinds:
            kinds.append("doc")
        elif isinstance(node, ast.Import) and [(a.name, a.asname) for a in node.names] in (
            [("math", None)],
            [("numpy", "np")],
        ):
            kinds.append("import")
        elif (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and node.targets[0].id in _TOP_NAMES
            and _is_data(node.value)
        ):
            kinds.append(node.targets[0].id)
        elif (
            isinstance(node, ast.FunctionDef)
            and node.name in ("_chunk", "_final")
            and not node.decorator_list
            and not any(
                isinstance(c, ast.Constant) and isinstance(c.value, (str, bytes)) for c in ast.walk(node)
            )
        ):
            kinds.append(node.name)  # the loop: names, numbers and calls, never a string
        elif isinstance(node, ast.If) and ast.unparse(node.test) == "__name__ == '__main__'":
            kinds.append("main")
        else:
            raise ValueError(f"generated loop: unexpected statement at line {node.lineno}")
    want = ["doc", "import", "import", *_TOP_NAMES, "_chunk", "_final", "main"]
    if kinds != want:
        raise ValueError(f"generated loop: top level {kinds} is not {want}")


def _footer() -> list[str]:
    return [
        "",
        "",
        'if __name__ == "__main__":',
        "    from runner.engine.standalone import main",
        "",
        "    main(globals())",
    ]


def emit_source(plan: Plan, system: System, tableau: Tableau, group: int = 0) -> Source:
    """The module text of ``plan``'s loop: ``_chunk`` and ``_final``, a header and a ``__main__``."""
    w = _Writer(plan, system, tableau)
    w.lines.extend(_header(plan, system, group))
    bindings = binding_names(plan, system, w.variable)
    w.chunk(bindings)
    w.final(bindings)
    w.lines.extend(_footer())
    text = "\n".join(w.lines) + "\n"
    check_module(text)
    return Source(text, w.origin)
