"""The compiled loop of a large diagram, as a short chunk function calling bounded compiled pieces.

numba compiles one function in a time that grows faster than its length: its SSA
reconstruction, type inference and lowering of a loop body with thousands of locals are
superlinear (a chain of 100 generic blocks: 24 s of CPU, 301 blocks: 198 s, 1000 did not finish
in 320 s; ``bench/compile_scaling.py``). This module writes the same step as
:mod:`.numba_emit` - the same statements, in the same order, computing the same floating-point
operations - but cut into *segments* of at most :data:`SEGMENT_CALLS` block calls, each its own
small ``njit`` function; the chunk function only loops over scenarios and steps and calls the
segments in order. Each segment costs a bounded time to compile, so the whole compile grows
linearly with the diagram.

Between segments the locals live in one float array ``W`` (a slot per state, signal, stage
value and stage derivative; written by the segment that computes a value, read by the segments
that use it). A float64 stored and loaded is the same float64, so the results are bit for bit
those of the one-function loop (and of the Python backend): ``tests/test_compile_scaling.py``.

What goes where is found from the statements themselves (Python's ``ast``: the names each one
assigns and reads), not from the names' spelling: module-level names (the block functions and
parameter types) stay globals; the loop's indices ``t``, ``i``, ``k``, ``s``, the noise ``NZ``,
the recorded arrays ``R*`` and the parameter tuples ``P*`` are passed in; a noise tuple ``w*`` is
rebuilt in each segment that reads it (from ``NZ``); every other name is a slot of ``W``.

Used for diagrams of more than :data:`SEGMENTED_ABOVE` units whose states and signals are all
scalars (array-valued ones, the Kalman filter's matrices, keep the one-function loop); smaller
diagrams keep the one-function loop, which compiles quickly at that size and runs fastest.
"""

from __future__ import annotations

import ast
import os
import re

from .loop_plan import LoopPlan
from .numba_emit import Layout, _Writer

__all__ = ["SEGMENT_CALLS", "SEGMENTED_ABOVE", "emit_segmented", "segmented"]

SEGMENT_CALLS = 24
"""Block calls per compiled segment (bench/compile_scaling.py: the compile time per call is
flat from 8 to 32; fewer cost more calls per step, more cost a superlinear compile)."""

SEGMENTED_ABOVE = 40
"""Units above which the loop is segmented (fig9 has 22: it keeps the one-function loop)."""

_PASSED = re.compile(r"^(t|i|k|s|NZ|R\d+|P\d+)$")
_NOISE = re.compile(r"^w\d+$")


def _arg_order(name: str) -> tuple:
    """t, i, k, s, NZ, then R0, R1, ..., then P0, P1, ... (numbers in order)."""
    fixed = ("t", "i", "k", "s", "NZ")
    if name in fixed:
        return (0, fixed.index(name), 0)
    return (1, name[0], int(name[1:]))


def segmented(plan: LoopPlan, layout: Layout) -> bool:
    """Whether ``plan``'s loop is written in segments (large, every slot a scalar)."""
    scalar = not any(sl.array for sl in layout.states + layout.signals)
    force = os.environ.get("BLOCKRUN_SEGMENTED", "").strip()
    if force in ("0", "1"):  # benchmarks and tests: the one-function loop, or segments at any size
        return scalar and force == "1"
    return scalar and len(plan.units) > SEGMENTED_ABOVE


class _Stmt:
    """One top-level statement of the step (an ``if`` with its body is one): text, names, calls."""

    def __init__(self, lines: list[str]):
        self.text = "\n".join(lines)
        tree = ast.parse(self.text)
        self.defs: list[str] = []
        self.uses: list[str] = []
        self.calls = 0
        self.conditional = isinstance(tree.body[0], ast.If)
        for node in ast.walk(tree):
            if isinstance(node, ast.Name):
                (self.defs if isinstance(node.ctx, ast.Store) else self.uses).append(node.id)
            elif isinstance(node, ast.Call):
                self.calls += 1


def _statements(lines: list[str]) -> list[_Stmt]:
    groups: list[list[str]] = []
    for line in lines:
        if line.startswith((" ", "\t")) and groups:
            groups[-1].append(line)
        else:
            groups.append([line])
    return [_Stmt(g) for g in groups]


def _cut(stmts: list[_Stmt]) -> list[list[_Stmt]]:
    segs: list[list[_Stmt]] = []
    cur: list[_Stmt] = []
    calls = 0
    for st in stmts:
        if cur and calls + st.calls > SEGMENT_CALLS:
            segs.append(cur)
            cur, calls = [], 0
        cur.append(st)
        calls += st.calls
    if cur:
        segs.append(cur)
    return segs


def emit_segmented(plan: LoopPlan, layout: Layout, key: str) -> str:
    """The source of the module that holds the segmented compiled loop of ``plan``."""
    w = _Writer(plan, layout)
    w.head(key)
    head = list(w.lines)
    module_names = {
        t.id
        for node in ast.parse("\n".join(head)).body
        for t in (
            node.targets
            if isinstance(node, ast.Assign)
            else [ast.Name(id=a.asname or a.name.split(".")[0]) for a in getattr(node, "names", [])]
        )
        if isinstance(t, ast.Name)
    }
    parts: list[list[_Stmt]] = []
    for pieces in ((w.stage0, w.record), (w.discrete_updates, w.continuous, w.commit)):
        w.lines = []
        for piece in pieces:
            piece("")
        parts.append(_statements(w.lines))
    noise_def = {st.defs[0]: st for part in parts for st in part if st.defs and _NOISE.match(st.defs[0])}
    carried = {sl.var for sl in layout.states + layout.signals}

    def kind(name: str) -> str:
        if name in module_names:
            return "global"
        if _PASSED.match(name):
            return "arg"
        if name in noise_def:
            return "noise"
        if name.startswith("_"):
            return "dropped"
        return "slot"

    segs = [
        seg
        for part in parts
        for seg in _cut([st for st in part if not (st.defs and st.defs[0] in noise_def)])
    ]
    slot_names = sorted(
        {n for part in parts for st in part for n in st.defs + st.uses if kind(n) == "slot"} | carried,
        key=lambda v: (re.sub(r"\d+", "", v), [int(d) for d in re.findall(r"\d+", v)]),
    )
    slot = {v: j for j, v in enumerate(slot_names)}
    uses_of = [{n for st in seg for n in st.uses} for seg in segs]

    lines = [*head, "import numpy as np"]
    calls: list[str] = []
    for j, seg in enumerate(segs):
        live_in: list[str] = []
        defined: set[str] = set()
        for st in seg:
            for n in st.uses:
                if kind(n) == "slot" and n not in defined and n not in live_in:
                    live_in.append(n)
            for n in st.defs:
                if kind(n) != "slot":
                    continue
                if st.conditional and n not in defined and n not in live_in:
                    live_in.append(n)  # kept as it was when the condition is false
                defined.add(n)
        elsewhere = set().union(*(u for m, u in enumerate(uses_of) if m != j)) if len(segs) > 1 else set()
        live_out = [n for n in sorted(defined, key=slot.__getitem__) if n in carried or n in elsewhere]
        noise = sorted({n for st in seg for n in st.uses if kind(n) == "noise"})
        args = sorted(
            {n for st in seg for n in st.uses if kind(n) == "arg"} | ({"NZ", "i", "s"} if noise else set()),
            key=_arg_order,
        )
        lines += ["", "", '@numba.njit(error_model="numpy", nogil=True)']
        lines.append(f"def seg{j}(W, {', '.join(args)}):" if args else f"def seg{j}(W):")
        lines += [f"    {n} = W[{slot[n]}]" for n in live_in]
        lines += ["    " + noise_def[n].text for n in noise]
        for st in seg:
            lines += ["    " + ln for ln in st.text.split("\n")]
        lines += [f"    W[{slot[n]}] = {n}" for n in live_out]
        lines.append("    return 0")
        calls.append(f"seg{j}(W, {', '.join(args)})" if args else f"seg{j}(W)")
    n_pre = len(_cut([st for st in parts[0] if not (st.defs and st.defs[0] in noise_def)]))

    h = plan.dt
    lines += ["", "", '@numba.njit(cache=True, error_model="numpy", nogil=True)']
    lines.append("def chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS):")
    w.lines = []
    w.unpack("    ")
    lines += w.lines
    lines.append(f"    W = np.empty({max(1, len(slot))})")
    lines.append("    for s in range(XS.shape[0]):")
    w.lines = []
    w.load(" " * 8)  # the parameter tuples, then the states and signals into W
    for ln in w.lines:
        m = re.match(r"^(\s*)(\w+) = ((?:XS|SS)\[s, \d+\])$", ln)
        lines.append(f"{m.group(1)}W[{slot[m.group(2)]}] = {m.group(3)}" if m else ln)
    ind = " " * 12
    lines.append("        for k in range(k0, k1):")
    lines.append(f"{ind}t = k * {h!r}")
    lines.append(f"{ind}i = k - k0")
    lines += [ind + c for c in calls[:n_pre]]
    lines += [f"{ind}if k == n:", f"{ind}    break"]
    lines += [ind + c for c in calls[n_pre:]]
    for sl in layout.states + layout.signals:
        dst = "XS" if sl in layout.states else "SS"
        lines.append(f"        {dst}[s, {sl.index}] = W[{slot[sl.var]}]")
    # A second call site of every segment, never taken (k1 >= 0): LLVM inlines a function with a
    # single call site whatever its size, which would make the chunk one huge function again.
    lines.append("        if k1 < 0:")
    lines.append("            t = 0.0")
    lines.append("            i = 0")
    lines.append("            k = 0")
    lines += ["            " + c for c in calls]
    lines.append("    return 0")
    return "\n".join(lines) + "\n"
