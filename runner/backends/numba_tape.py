"""The compiled loop as a tape: per-kernel compiled code, reused by every diagram; the diagram is data.

numba compiles one function in a time that grows faster than its length (its SSA
reconstruction, type inference, lowering and LLVM passes over a loop body with thousands of
locals): a chain of 100 generic blocks took 24 s of CPU as one function, 301 blocks 198 s, and
1000 did not finish (``bench/compile_scaling.py``). Here nothing of that size is compiled:

* A **kernel** is one block function (``output``, ``derivatives`` or ``update``) for one calling
  shape: the numbers of states, inputs, noise channels and outputs and the parameter tuple's
  fields. It reads its arguments from a float array ``W`` at slot indices the tape gives, calls
  the block's own function (compiled by numba as always) and writes the results back. Each
  kernel is a module of its own in the cache folder, named by a hash of its source and of the
  block's source file, compiled once with ``cache=True``: every instance of the type, in every
  diagram, uses the same machine code.
* The **tape** is the step as rows of integers (call kernel j on instance r with the slots at
  offset o; record; stop after the outputs of the last step; advance the Runge-Kutta stage s;
  copy a state; commit the discrete states), built from the engine's plan in the order the
  generated loops use (:mod:`.numba_emit`, :mod:`runner.engine.emit`), with every constant
  (``dt``, the tableau times ``dt``) given as data.
* The **interpreter** walks the tape for every scenario and step. It is the same source for
  every diagram but for one generated function, the dispatch from kernel number to kernel: its
  size is the number of kernels the diagram uses (its block types and calling shapes), not of
  its blocks. Diagrams with the same kernels share it, compiled and cached once.

The tape calls the same functions with the same arguments in the same order as the generated
loops, and a float64 stored in ``W`` and read back is the same float64: the results are bit
for bit those of the other loops (``tests/test_compile_scaling.py``). The price is per step: the
dispatch and the loads and stores of ``W`` that a generated loop keeps in registers.

Used for diagrams of more than :data:`TAPE_ABOVE` units whose states, signals and parameters
are all scalars or constants (array-valued ones, the Kalman filter's matrices, keep the
generated loop), or for any such diagram with ``$BLOCKRUN_LOOP=tape`` (``=generated`` forces
the generated loop).
"""

from __future__ import annotations

import hashlib
import inspect
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .loop_plan import LoopPlan
from .numba_emit import Layout, _takes_self

__all__ = ["TAPE_ABOVE", "Tape", "build_tape", "tape_eligible", "tape_mode"]

TAPE_ABOVE = 40
"""Units above which a scalar diagram runs on the tape (fig9 has 22 and matrix states)."""

OP_CALL, OP_RECORD, OP_BREAK, OP_TSTAGE, OP_RK, OP_PASS, OP_FINAL, OP_COMMIT = range(8)
ROW = 6  # opcode and five integer fields


def tape_mode() -> str:
    """``$BLOCKRUN_LOOP``: ``tape``, ``generated``, or ``""`` (by size)."""
    v = os.environ.get("BLOCKRUN_LOOP", "").strip().lower()
    return v if v in ("tape", "generated") else ""


def tape_eligible(plan: LoopPlan, layout: Layout, params) -> bool:
    """Whether ``plan`` can run on the tape: scalar slots, float or constant parameters, scalar records."""
    if any(sl.array for sl in layout.states + layout.signals):
        return False
    if any(kind not in ("a", "s") for n in plan.names for kind, _ in layout.param_source[n]):
        return False
    if any(r.shape for r in plan.records):
        return False
    mode = tape_mode()
    if mode:
        return mode == "tape"
    return len(plan.units) > TAPE_ABOVE


@dataclass
class Tape:
    """The step as data, and the kernels it calls."""

    rows: np.ndarray  # (n_ops, ROW) int64
    io: np.ndarray  # slot and channel indices the rows point into
    n_slots: int
    state_slot: np.ndarray  # XS column -> W slot
    signal_slot: np.ndarray  # SS column -> W slot
    record_slot: np.ndarray  # record j -> W slot
    rk_x: np.ndarray  # continuous state v -> slot of x_v
    rk_y: np.ndarray  # continuous state v -> slot of y_v
    rk_k: np.ndarray  # (stage, v) -> slot of k_stage_v
    rk_a: np.ndarray  # (stage, stage) a[s][j] * dt, 0 where the tableau has 0
    rk_b: np.ndarray  # b[j] * dt
    rk_c: np.ndarray  # c[s] * dt
    kernels: list[tuple[str, str]]  # (module name, source) per kernel number
    kernel_of: dict[int, tuple[int, int]]  # op index -> (kernel, instance)
    instances: list[list[str]]  # per kernel: the block paths of its instances, in order
    dt: float
    log_every: int


# -- kernels -------------------------------------------------------------------------------------


def _kernel_source(
    cls, attr: str, self_arg: bool, n_x: int, n_u: int, n_w: int, n_out: int, fields, source
) -> str:
    """The module of one kernel: load the arguments from W, call the block's function, store."""
    mod, qual = cls.__module__, cls.__qualname__.split(".")[0]
    lines = [
        '"""blockrun: one kernel of the tape interpreter (runner/backends/numba_tape.py); generated."""',
        "import collections",
        "import numba",
        "import runner.backends.numba_ops  # noqa: F401",
        f"from {mod} import {qual} as C",
        f'J = numba.njit(error_model="numpy")(C.{attr})',
        f"T = collections.namedtuple('T', {list(fields)!r})",
        "",
        "",
        '@numba.njit(error_model="numpy", nogil=True, inline="always")',
        "def run(t, W, io, o, PA, PS, r, s, NZ, i):",
    ]
    args = [f"PA[s, r, {j}]" if kind == "a" else f"PS[r][{j}]" for kind, j in source]
    lines.append(f"    P = T({', '.join(args)}{',' if len(args) == 1 else ''})" if args else "    P = T()")
    x = "(" + "".join(f"W[io[o + {j}]], " for j in range(n_x)) + ")"
    u = "(" + "".join(f"W[io[o + {n_x + j}]], " for j in range(n_u)) + ")"
    w = "(" + "".join(f"NZ[io[o + {n_x + n_u + j}], i, s], " for j in range(n_w)) + ")"
    me = "None, " if self_arg else ""
    noise = f", {w}" if n_w else ""
    outs = [f"y{j}" for j in range(n_out)]
    lines.append(f"    {''.join(o + ', ' for o in outs)}= J({me}t, {x}, {u}, P{noise})")
    base = n_x + n_u + n_w
    lines += [f"    W[io[o + {base + j}]] = y{j}" for j in range(n_out)]
    lines.append("    return 0")
    return "\n".join(lines) + "\n"


def _source_hash(text: str, cls) -> str:
    import numba

    h = hashlib.sha256(text.encode())
    h.update(numba.__version__.encode())
    for f in (inspect.getsourcefile(cls), str(Path(__file__).with_name("numba_ops.py"))):
        h.update(Path(f).read_bytes())
    h.update((Path(__file__).resolve().parent.parent / "ops.py").read_bytes())
    return h.hexdigest()[:20]


# -- the tape ------------------------------------------------------------------------------------


def build_tape(plan: LoopPlan, layout: Layout, params) -> Tape:
    """The step of ``plan`` as tape rows, in the order of the generated loops."""
    import numba

    slots: dict[str, int] = {}

    def slot(var: str) -> int:
        return slots.setdefault(var, len(slots))

    for sl in layout.states + layout.signals:
        slot(sl.var)
    dummy = slot("_")
    rows: list[list[int]] = []
    io: list[int] = []
    kernels: list[tuple[str, str]] = []
    kernel_ids: dict[tuple, int] = {}
    instances: list[list[str]] = []
    inst_of: dict[tuple[int, str], int] = {}
    kernel_of: dict[int, tuple[int, int]] = {}
    tab = plan.tableau

    def xvars(n: str, stage: int) -> list[str]:
        return [f"{'x' if stage == 0 else 'y'}{v}" for v in plan.cont[n]] + [f"d{j}" for j in plan.disc[n]]

    def call(kind: str, n: str, stage: int, tidx: int, targets: list[str], period: int) -> None:
        b = plan.blocks[n]
        attr = {"F": "output", "D": "derivatives", "U": "update"}[kind]
        cls = type(b)
        chans = list(plan.noise.get(n, ())) if (b.noise and kind != "D") else []
        xs, us = xvars(n, stage), [f"s{v}" for v in plan.inputs_of(n)]
        pdata = params[n]
        key = (
            cls,
            attr,
            _takes_self(cls, attr),
            len(xs),
            len(us),
            len(chans),
            len(targets),
            pdata.fields,
            pdata.source,
            str(numba.typeof(pdata.static)),
        )
        if key not in kernel_ids:
            src = _kernel_source(
                cls, attr, key[2], len(xs), len(us), len(chans), len(targets), pdata.fields, pdata.source
            )
            kernel_ids[key] = len(kernels)
            kernels.append((f"blockrun_kern_{_source_hash(src, cls)}", src))
            instances.append([])
        kid = kernel_ids[key]
        if (kid, n) not in inst_of:
            inst_of[(kid, n)] = len(instances[kid])
            instances[kid].append(n)
        o = len(io)
        io.extend(slot(v) for v in xs)
        io.extend(slot(v) for v in us)
        io.extend(chans)
        io.extend(dummy if tg.startswith("_") else slot(tg) for tg in targets)
        kernel_of[len(rows)] = (kid, inst_of[(kid, n)])
        rows.append([OP_CALL, kid, inst_of[(kid, n)], o, period, tidx])

    def unit(u, stage: int, tidx: int, period: int) -> None:
        b = plan.blocks[u.block]
        tg = [f"{'s' if o in u.outputs else '_'}{plan.signal[(u.block, o)]}" for o in b.output_names()]
        call("F", u.block, stage, tidx, tg, period)

    # stage 0: every unit (a discrete block's on its sample hits), the records
    for u in plan.units:
        unit(u, 0, 0, plan.period.get(u.block, 1))
    rows.append([OP_RECORD, 0, 0, 0, 0, 0])
    rows.append([OP_BREAK, 0, 0, 0, 0, 0])
    for n in plan.names:  # discrete updates into e (committed after the continuous step)
        if plan.disc[n]:
            call("U", n, 0, 0, [f"e{j}" for j in plan.disc[n]], plan.period[n])
    cb = plan.cont_blocks
    nv = plan.n_cont
    if cb:
        for n in cb:
            call("D", n, 0, 0, [f"k0_{v}" for v in plan.cont[n]], 1)
        last_c = {u: 0.0 for u in plan.units}
        for s in range(1, tab.stages):
            cs = tab.c[s]
            rows.append([OP_TSTAGE, s, 0, 0, 0, 0])
            rows.append([OP_RK, s, 0, 0, 0, 0])
            for sv, xv in plan.passthrough.items():
                rows.append([OP_PASS, slot(f"s{sv}"), slot(f"y{xv}"), 0, 0, 0])
            for u in plan.units:
                if u not in plan.later_stage_units or u.block in plan.period:
                    continue
                if plan.blocks[u.block].time_only and last_c[u] == cs:
                    continue
                last_c[u] = cs
                unit(u, s, s, 1)
            for n in cb:
                call("D", n, s, s, [f"k{s}_{v}" for v in plan.cont[n]], 1)
        rows.append([OP_FINAL, 0, 0, 0, 0, 0])
    for n in plan.names:
        if plan.disc[n]:
            o = len(io)
            for j in plan.disc[n]:
                io.extend((slot(f"e{j}"), slot(f"d{j}")))
            rows.append([OP_COMMIT, plan.period[n], o, len(plan.disc[n]), 0, 0])
    S = max(1, tab.stages)
    rk_x = np.array([slot(f"x{v}") for v in range(nv)], dtype=np.int64)
    rk_y = np.array([slot(f"y{v}") for v in range(nv)], dtype=np.int64)
    rk_k = np.array([[slot(f"k{s}_{v}") for v in range(nv)] for s in range(S)], dtype=np.int64).reshape(S, nv)
    h = plan.dt
    rk_a = np.array([[tab.a[s][j] * h if j < s else 0.0 for j in range(S)] for s in range(S)])
    rk_b = np.array([tab.b[j] * h for j in range(S)])
    rk_c = np.array([tab.c[s] * h for s in range(S)])
    state_slot = np.array([slots[sl.var] for sl in layout.states], dtype=np.int64)
    signal_slot = np.array([slots[sl.var] for sl in layout.signals], dtype=np.int64)
    record_slot = np.array([slots[f"s{r.signal}"] for r in plan.records], dtype=np.int64)
    return Tape(
        rows=np.array(rows, dtype=np.int64).reshape(-1, ROW),
        io=np.array(io or [0], dtype=np.int64),
        n_slots=len(slots),
        state_slot=state_slot,
        signal_slot=signal_slot,
        record_slot=record_slot,
        rk_x=rk_x,
        rk_y=rk_y,
        rk_k=rk_k,
        rk_a=rk_a,
        rk_b=rk_b,
        rk_c=rk_c,
        kernels=kernels,
        kernel_of=kernel_of,
        instances=instances,
        dt=h,
        log_every=plan.log_every,
    )


def kernel_params(tape: Tape, params) -> tuple[tuple, tuple]:
    """Per kernel: the float parameters ``(B, instances, fields)`` and the instances' constants."""
    PA, PS = [], []
    for names in tape.instances:
        arrays = [params[n].array for n in names]
        PA.append(np.ascontiguousarray(np.stack(arrays, axis=1)))
        PS.append(tuple(params[n].static for n in names))
    return tuple(PA), tuple(PS)


# -- the interpreter -----------------------------------------------------------------------------

_INTERPRETER = """

@numba.njit(cache=True, error_model="numpy", nogil=True)
def interp(k0, k1, n, XS, SS, NZ, R, PA, PS, rows, io, n_slots, state_slot, signal_slot, record_slot,
           rk_x, rk_y, rk_k, rk_a, rk_b, rk_c, h, L):
    W = np.empty(n_slots)
    tst = np.empty(rk_c.shape[0])
    nv = rk_x.shape[0]
    S = rk_b.shape[0]
    n_ops = rows.shape[0]
    for s in range(XS.shape[0]):
        for j in range(state_slot.shape[0]):
            W[state_slot[j]] = XS[s, j]
        for j in range(signal_slot.shape[0]):
            W[signal_slot[j]] = SS[s, j]
        for k in range(k0, k1):
            t = k * h
            i = k - k0
            tst[0] = t
            last = False
            for q in range(n_ops):
                op = rows[q, 0]
                if op == 0:  # call a kernel
                    per = rows[q, 4]
                    if per > 1 and k % per != 0:
                        continue
                    dispatch(rows[q, 1], tst[rows[q, 5]], W, io, rows[q, 3], PA, PS, rows[q, 2], s, NZ, i)
                elif op == 1:  # record
                    if k % L == 0:
                        for j in range(record_slot.shape[0]):
                            R[j][s, k // L] = W[record_slot[j]]
                elif op == 2:  # the last step evaluates and records its outputs only
                    if k == n:
                        last = True
                        break
                elif op == 3:  # the time of stage st
                    st = rows[q, 1]
                    tst[st] = t + rk_c[st]
                elif op == 4:  # y = x + sum_j a[st][j] dt k_j
                    st = rows[q, 1]
                    for v in range(nv):
                        acc = W[rk_x[v]]
                        for j in range(st):
                            if rk_a[st, j] != 0.0:
                                acc = acc + rk_a[st, j] * W[rk_k[j, v]]
                        W[rk_y[v]] = acc
                elif op == 5:  # a signal that is a continuous state, at this stage
                    W[rows[q, 1]] = W[rows[q, 2]]
                elif op == 6:  # x = x + sum_j b[j] dt k_j
                    for v in range(nv):
                        acc = W[rk_x[v]]
                        for j in range(S):
                            if rk_b[j] != 0.0:
                                acc = acc + rk_b[j] * W[rk_k[j, v]]
                        W[rk_x[v]] = acc
                elif op == 7:  # commit the discrete states of one block
                    per = rows[q, 1]
                    if per > 1 and k % per != 0:
                        continue
                    o = rows[q, 2]
                    for j in range(rows[q, 3]):
                        W[io[o + 2 * j + 1]] = W[io[o + 2 * j]]
            if last:
                break
        for j in range(state_slot.shape[0]):
            XS[s, j] = W[state_slot[j]]
        for j in range(signal_slot.shape[0]):
            SS[s, j] = W[signal_slot[j]]
    return 0
"""


def interpreter_source(tape: Tape) -> str:
    """The interpreter module: the fixed loop and the dispatch over this tape's kernels."""
    lines = [
        '"""blockrun: the tape interpreter for one set of kernels (runner/backends/numba_tape.py)."""',
        "import numba",
        "import numpy as np",
    ]
    lines += [f"import {mod} as K{j}" for j, (mod, _src) in enumerate(tape.kernels)]
    lines += ["", "", '@numba.njit(error_model="numpy", nogil=True, inline="always")']
    lines.append("def dispatch(kid, t, W, io, o, PA, PS, r, s, NZ, i):")
    for j in range(len(tape.kernels)):
        word = "if" if j == 0 else "elif"
        lines.append(f"    {word} kid == {j}:")
        lines.append(f"        K{j}.run(t, W, io, o, PA[{j}], PS[{j}], r, s, NZ, i)")
    lines.append("    return 0")
    return "\n".join(lines) + _INTERPRETER


def tape_args(tape: Tape) -> tuple[Any, ...]:
    """The interpreter's arguments after ``(k0, k1, n, XS, SS, NZ, R, PA, PS)``."""
    return (
        tape.rows,
        tape.io,
        tape.n_slots,
        tape.state_slot,
        tape.signal_slot,
        tape.record_slot,
        tape.rk_x,
        tape.rk_y,
        tape.rk_k,
        tape.rk_a,
        tape.rk_b,
        tape.rk_c,
        tape.dt,
        tape.log_every,
    )


# -- compiling -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class KernelParams:
    """What ``_call`` passes a kernel: ``array`` (B, instances, fields) and ``static`` per instance."""

    array: np.ndarray
    static: tuple


def _import_kernel(name: str, source: str, folder: Path):
    import importlib.util
    import sys

    if name in sys.modules:
        return sys.modules[name]
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod


def compile_tape(
    system, plan: LoopPlan, params, layout: Layout, init, labels, threads: int, only_cached: bool
):
    """The :class:`~runner.backends.numba_backend.NumbaCompiled` of ``plan`` on the tape."""
    import time

    from .numba_backend import (
        NotCached,
        NumbaCompiled,
        _buffers,
        _call,
        _fresh,
        _import,
        _noise_blocks,
        _register_helpers,
        cache_dir,
    )
    from .numba_cache import light_cache_load

    tape = build_tape(plan, layout, params)
    source = interpreter_source(tape)
    h = hashlib.sha256(source.encode())
    h.update(Path(__file__).read_bytes())
    key = h.hexdigest()[:20]
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    t0 = time.perf_counter()
    for name, src in tape.kernels:
        _import_kernel(name, src, folder)
    mod, path = _import(source, "tape", key)
    marker = path.with_suffix(".ok")
    hit = marker.exists()
    if only_cached and not hit:
        raise NotCached(key)
    _register_helpers(plan)
    PA, PS = kernel_params(tape, params)
    args = tape_args(tape)
    interp = mod.interp

    def chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS):
        if not R:  # the interpreter indexes the records: give it one it never writes
            R = (np.zeros((XS.shape[0], 1)),)
        return interp(k0, k1, n, XS, SS, NZ, R, PA, PS, *args)

    comp = NumbaCompiled(
        system=system,
        plan=plan,
        source=source,
        path=path,
        chunk_fn=chunk,
        layout=layout,
        params=[KernelParams(a, s) for a, s in zip(PA, PS)],
        init=init,
        noise_blocks=_noise_blocks(system, plan),
        B=system.batch,
        state_labels=labels,
        threads=min(threads, system.batch),
    )
    with light_cache_load(interp, hit):
        _call(comp, 0, 0, *_fresh(comp), np.zeros((plan.n_noise, 1, comp.B)), _buffers(comp))
    comp.compile_time = time.perf_counter() - t0
    comp.cache_hit = hit
    comp.loop = "tape"
    if not hit:
        tmp = marker.with_name(f".{marker.name}.{os.getpid()}.tmp")
        tmp.write_text("compiled\n")
        os.replace(tmp, marker)
    return comp
