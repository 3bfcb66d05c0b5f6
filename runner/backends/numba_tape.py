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

from runner.engine.loop_plan import LoopPlan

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
    """Whether ``plan`` can run on the tape: scalar slots, float, float-tuple or constant parameters, scalar records,
    no substeps (an adaptive solver or events run on the generated loop)."""
    if plan.variable:
        return False
    if any(sl.array for sl in layout.states + layout.signals):
        return False
    if any(kind not in ("a", "s", "t") for n in plan.names for kind, _, _ in layout.param_source[n]):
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
    kernels: list[
        tuple
    ]  # per kernel number: (class, function, self, n_x, n_u, n_w, n_out, fields, source, statics)
    kernel_of: dict[int, tuple[int, int]]  # op index -> (kernel, instance)
    instances: list[list[str]]  # per kernel: the block paths of its instances, in order
    dt: float
    log_every: int


# -- kernels -------------------------------------------------------------------------------------


class NotOnTape(Exception):
    """A block the tape cannot take (a parameter it cannot hold in an array): the generated loop runs."""


def _static_spec(values: list) -> tuple[str, int]:
    """(dtype, width) of one constant parameter field over a kernel's instances, as an array.

    A bool, int or float is a column; a tuple of them of one length is a row of that width.
    Anything else (a string, an array, None, a nested tuple) raises :class:`NotOnTape`.
    """

    def kind(v) -> str | None:
        if isinstance(v, (bool, np.bool_)):
            return "b"
        if isinstance(v, (int, np.integer)):
            return "i"
        if isinstance(v, (float, np.floating)):
            return "f"
        return None

    kinds = {kind(v) for v in values}
    if len(kinds) == 1 and None not in kinds:
        return kinds.pop(), 0
    if all(isinstance(v, tuple) for v in values):
        widths = {len(v) for v in values}
        inner = {kind(e) for v in values for e in v}
        if len(widths) == 1 and len(inner) == 1 and None not in inner and widths != {0}:
            return inner.pop(), widths.pop()
    raise NotOnTape(f"a constant parameter of type {type(values[0]).__name__}")


def _kernel_code(
    j: int, cls, attr: str, self_arg: bool, n_x: int, n_u: int, n_w: int, n_out: int, fields, source, statics
) -> tuple[list[str], list[str]]:
    """Module lines (the block function and its parameter type) and the branch body of kernel ``j``.

    In the body: ``tt`` the time, ``r`` the instance, ``o`` the offset in ``io``; ``PA{j}`` the
    float parameters (B, instances, fields), ``PS{j}_{f}`` one array per constant field.
    """
    mod, qual = cls.__module__, cls.__qualname__.split(".")[0]
    head = [
        f"from {mod} import {qual} as C{j}",
        f'J{j} = numba.njit(error_model="numpy")(C{j}.{attr})',
        f"T{j} = collections.namedtuple('T{j}', {list(fields)!r})",
    ]
    args = []
    t_col = _tuple_columns(source)
    for kind, idx, n in source:
        if kind == "a":
            args.append(f"PA{j}[s, r, {idx}]")
        elif kind == "t":  # a float tuple: its n columns after the float fields
            args.append("(" + "".join(f"PA{j}[s, r, {t_col[idx] + e}], " for e in range(n)) + ")")
        else:
            _dtype, width = statics[idx]
            if width == 0:
                args.append(f"PS{j}_{idx}[r]")
            else:
                args.append("(" + "".join(f"PS{j}_{idx}[r, {e}], " for e in range(width)) + ")")
    body = [f"P = T{j}({', '.join(args)}{',' if len(args) == 1 else ''})" if args else f"P = T{j}()"]
    x = "(" + "".join(f"W[io[o + {e}]], " for e in range(n_x)) + ")"
    u = "(" + "".join(f"W[io[o + {n_x + e}]], " for e in range(n_u)) + ")"
    w = "(" + "".join(f"NZ[io[o + {n_x + n_u + e}], i, s], " for e in range(n_w)) + ")"
    me = "None, " if self_arg else ""
    noise = f", {w}" if n_w else ""
    outs = "".join(f"y{e}, " for e in range(n_out))
    body.append(f"{outs}= J{j}({me}tt, {x}, {u}, P{noise})")
    base = n_x + n_u + n_w
    body += [f"W[io[o + {base + e}]] = y{e}" for e in range(n_out)]
    return head, body


def _source_hash(text: str, classes) -> str:
    from .numba_backend import numba_version

    h = hashlib.sha256(text.encode())
    h.update(numba_version().encode())
    files = {inspect.getsourcefile(c) for c in classes} | {str(Path(__file__).with_name("numba_ops.py"))}
    for f in sorted(files):
        h.update(Path(f).read_bytes())
    h.update((Path(__file__).resolve().parent.parent / "ops.py").read_bytes())
    return h.hexdigest()[:20]


# -- the tape ------------------------------------------------------------------------------------


def build_tape(plan: LoopPlan, layout: Layout, params) -> Tape:
    """The step of ``plan`` as tape rows, in the order of the generated loops."""
    slots: dict[str, int] = {}

    def slot(var: str) -> int:
        return slots.setdefault(var, len(slots))

    for sl in layout.states + layout.signals:
        slot(sl.var)
    dummy = slot("_")
    rows: list[list[int]] = []
    io: list[int] = []
    kernels: list[tuple] = []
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
        statics = {idx: _static_spec([pdata.static[idx]]) for kind_, idx, _ in pdata.source if kind_ == "s"}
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
            tuple(sorted(statics.items())),
        )
        if key not in kernel_ids:
            kernel_ids[key] = len(kernels)
            kernels.append(key)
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


def _tuple_columns(source) -> dict[int, int]:
    """Float-tuple field ``idx`` -> its first column in ``PA``: after the float fields, in order."""
    col = sum(1 for kind, _, _ in source if kind == "a")
    out = {}
    for kind, idx, n in source:
        if kind == "t":
            out[idx] = col
            col += n
    return out


def _float_columns(pdata) -> np.ndarray:
    """``(B, columns)``: the float fields, then each float tuple's floats (:func:`_tuple_columns`)."""
    tuples = [pdata.stacked[idx] for kind, idx, _ in pdata.source if kind == "t"]
    return np.concatenate([pdata.array, *tuples], axis=1) if tuples else pdata.array


def kernel_params(tape: Tape, params) -> tuple[tuple, tuple]:
    """Per kernel: the float parameters ``(B, instances, columns)`` and one array per constant field."""
    PA, PS = [], []
    for key, names in zip(tape.kernels, tape.instances):
        PA.append(np.ascontiguousarray(np.stack([_float_columns(params[n]) for n in names], axis=1)))
        statics = dict(key[9])
        fields = []
        for idx in sorted(statics):
            dtype, _width = statics[idx]
            fields.append(
                np.array(
                    [params[n].static[idx] for n in names],
                    dtype={"b": np.bool_, "i": np.int64, "f": np.float64}[dtype],
                )
            )
        PS.append(tuple(fields))
    return tuple(PA), tuple(PS)


# -- the interpreter -----------------------------------------------------------------------------

_LOOP = """

@numba.njit(cache=True, error_model="numpy", nogil=True)
def interp(k0, k1, n, XS, SS, NZ, RB, PA, PS, rows, io, n_slots, state_slot, signal_slot,
           record_slot, rk_x, rk_y, rk_k, rk_a, rk_b, rk_c, h, L):
@UNPACK@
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
                    kid = rows[q, 1]
                    r = rows[q, 2]
                    o = rows[q, 3]
                    tt = tst[rows[q, 5]]
@DISPATCH@
                elif op == 1:  # record
                    if k % L == 0:
                        for j in range(record_slot.shape[0]):
                            RB[j, s, k // L] = W[record_slot[j]]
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
    """The interpreter module: the fixed loop, with one branch per kernel of this tape.

    The kernels' code is written into the loop (not called: a call would count references to
    every array it is passed, at each step of each block); what it holds is per kernel, so the
    module grows with the diagram's kernels, not with its blocks. The arguments' types do not
    depend on the diagram's size (its numbers are arrays), so diagrams with the same kernels
    share the compiled interpreter.
    """
    head = [
        '"""blockrun: the tape interpreter for one set of kernels (runner/backends/numba_tape.py); generated."""',
        "import collections",
        "import numba",
        "import numpy as np",
        "import runner.backends.numba_ops  # noqa: F401  (ops under numba)",
    ]
    unpack, dispatch = [], []
    ind = " " * 20
    for j, key in enumerate(tape.kernels):
        cls, attr, self_arg, n_x, n_u, n_w, n_out, fields, source, statics = key
        mod_lines, body = _kernel_code(
            j, cls, attr, self_arg, n_x, n_u, n_w, n_out, fields, source, dict(statics)
        )
        head += mod_lines
        unpack.append(f"    PA{j} = PA[{j}]")
        for f, idx in enumerate(sorted(dict(statics))):
            unpack.append(f"    PS{j}_{idx} = PS[{j}][{f}]")
        dispatch.append(f"{ind}{'if' if j == 0 else 'elif'} kid == {j}:  # {cls.__qualname__}.{attr}")
        dispatch += [f"{ind}    {line}" for line in body]
    return "\n".join(head) + _LOOP.replace("@UNPACK@", "\n".join(unpack) or "    pass").replace(
        "@DISPATCH@", "\n".join(dispatch) or f"{ind}pass"
    )


def tape_args(tape: Tape) -> tuple[Any, ...]:
    """The interpreter's arguments after ``(k0, k1, n, XS, SS, NZ, RB, PA, PS)``."""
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
    """What ``_call`` passes per kernel: ``array`` (B, instances, fields) and ``static`` arrays."""

    array: np.ndarray
    static: tuple
    stacked: tuple = ()  # the generated loop's per-scenario arrays: none on the tape


def record_buffers(B: int, T: int, n_records: int) -> list[np.ndarray]:
    """The recorded arrays as (row, scenario) views of one (record, scenario, row) block.

    The interpreter writes the block as one array (its type does not depend on the number of
    records); the run sees the per-record views, as with the generated loop.
    """
    block = np.full((n_records, B, T), np.nan)
    return [np.swapaxes(block[j], 0, 1) for j in range(n_records)]


def _record_block(R, B: int) -> np.ndarray:
    """The (record, scenario, row) array behind the scenario-major record views ``R`` (a slice of B)."""
    if not R:
        return np.zeros((0, B, 1))
    first = R[0]
    step = R[1].ctypes.data - first.ctypes.data if len(R) > 1 else first.nbytes
    block = np.lib.stride_tricks.as_strided(
        first, shape=(len(R), *first.shape), strides=(step, *first.strides)
    )
    if R[-1].ctypes.data != first.ctypes.data + (len(R) - 1) * step:  # views of one block, always
        raise RuntimeError("the tape's record views are not one block")
    return block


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
        cached,
        private_files,
    )
    from .numba_cache import light_cache_load

    tape = build_tape(plan, layout, params)
    source = interpreter_source(tape)
    key = _source_hash(source, [k[0] for k in tape.kernels])
    if only_cached and not cached(key):  # before the import: a miss costs no numba
        raise NotCached(key)
    t0 = time.perf_counter()
    mod, path = _import(source, key)
    marker = path.with_suffix(".ok")
    hit = marker.exists()
    if only_cached and not hit:
        raise NotCached(key)
    _register_helpers(plan)
    PA, PS = kernel_params(tape, params)
    args = tape_args(tape)
    interp = mod.interp

    def chunk(k0, k1, n, XS, XA, SS, SA, NZ, R, PA, PS, PV):  # PV and comp.steps: none here
        return interp(k0, k1, n, XS, SS, NZ, _record_block(R, XS.shape[0]), PA, PS, *args)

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
    comp.loop = "tape"
    with light_cache_load(interp, hit):
        XS, XA, SS, SA, _ = _fresh(comp)
        _call(comp, 0, 0, XS, XA, SS, SA, np.zeros((plan.n_noise, 1, comp.B)), _buffers(comp))
    comp.compile_time = time.perf_counter() - t0
    comp.cache_hit = hit
    if not hit:
        tmp = marker.with_name(f".{marker.name}.{os.getpid()}.tmp")
        tmp.write_text("compiled\n")
        os.replace(tmp, marker)
        private_files(path.parent, key)
    return comp
