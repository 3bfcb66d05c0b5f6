"""Compile a :class:`~runner.diagram.System` into one generated Python loop and run it.

Everything that can be decided once is decided here, before the loop: the evaluation order
(:func:`runner.graph.schedule`), which outputs each solver stage needs, the parameter namespaces,
the noise streams, the recording buffers. The loop itself is generated source with one local
variable per state and per signal, calling each block's pure functions directly: no graph, dict
or pydantic work per step. Print it with ``blockrun graph --code``.

One scenario runs on Python floats (batch shape ``()``, the fast path); a batch of ``B`` variants
runs the same block code on arrays of shape ``(B,)``. Results always carry the batch axis.
"""

from __future__ import annotations

import fnmatch
import math
import signal as _signal
import time
import zlib
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from .block import EVERY_STEP, Block
from .diagram import System
from .errors import SimulationError
from .graph import Unit, schedule
from .results import Results
from .solvers import get_solver

__all__ = ["compile_system", "Compiled", "run"]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    try:
        return bool(a == b)
    except Exception:
        return a is b


def _merge_params(block: Block, prepared: list[dict[str, Any]], scalar: bool) -> SimpleNamespace:
    """One namespace: values equal across variants stay as they are, others stack to (B, ...)."""
    if scalar or len(prepared) == 1:
        return SimpleNamespace(**prepared[0])
    merged = {}
    for key in prepared[0]:
        vals = [p[key] for p in prepared]
        if all(_same(vals[0], v) for v in vals[1:]):
            merged[key] = vals[0]
        else:
            try:
                merged[key] = np.asarray(vals, dtype=float)
            except (TypeError, ValueError):
                raise SimulationError(
                    f"block {block.name}: parameter {key!r} differs across the batch but is not numeric; "
                    "run those variants separately") from None
    return SimpleNamespace(**merged)


def _as_state(values: list[Any], scalar: bool) -> Any:
    if scalar:
        v = values[0]
        return float(v) if np.ndim(v) == 0 else np.array(v, dtype=float)
    return np.array([np.asarray(v, dtype=float) for v in values])


def stream_seed(run_seed: int, block_path: str, own_seed: int | None) -> np.random.SeedSequence:
    """A block's noise stream: its own seed if it has one, else the run seed keyed by its path.

    Keyed by the block's path, so adding a block never changes another block's noise.
    """
    if own_seed is not None:
        return np.random.SeedSequence(int(own_seed))
    return np.random.SeedSequence(int(run_seed), spawn_key=(zlib.crc32(block_path.encode()),))


@dataclass
class _Rec:
    name: str  # the public name (a subsystem output's, else block.port)
    var: str  # local variable in the generated code
    shape: tuple[int, ...]
    block: str
    port: str


@dataclass
class Compiled:
    system: System
    source: str
    chunk_fn: Callable
    final_fn: Callable
    state_init: list[Any]
    state_names: list[str]  # names of the leading entries of the state list (x.., d..)
    n_cont: int
    records: list[_Rec]
    scalar: bool
    B: int
    N: int
    L: int
    noise_blocks: list[tuple[str, int, list[tuple[np.random.Generator, list[int]]]]]
    units: list[Unit]
    layout: list[tuple[str, str, str]] = field(default_factory=list)  # (block, state, kind)
    line_origin: dict[int, tuple[str, str, tuple[str, ...]]] = field(default_factory=dict)


@dataclass
class GroupedCompiled:
    """A sweep over structural parameters: one :class:`Compiled` per structural group.

    ``run`` runs the groups one after the other and merges their results back into the order of
    the variants. ``records`` is the union of the groups' records (what the recorder sees).
    """

    system: System
    parts: list[tuple[tuple[int, ...], Compiled]]  # (variant indices, compiled group)
    records: list[_Rec]
    N: int
    L: int
    B: int
    scalar: bool = False

    @property
    def units(self) -> list[Unit]:
        return self.parts[0][1].units

    @property
    def layout(self) -> list[tuple[str, str, str]]:
        return self.parts[0][1].layout

    @property
    def source(self) -> str:
        return self.parts[0][1].source


def compile_system(system: System, *, scalar: bool | None = None, log: list[str] | None = None):
    """Generate and compile the step loop of ``system`` (one per structural group of a sweep)."""
    if system.n_groups > 1:
        if scalar:
            raise ValueError("the scalar fast path runs one scenario only")
        parts = []
        for k, g in enumerate(system.groups):
            parts.append((g.variants, compile_system(system.group(k), log=log)))
        records: dict[str, _Rec] = {}
        for _, c in parts:
            for r in c.records:
                records.setdefault(r.name, r)
        first = parts[0][1]
        return GroupedCompiled(system, parts, list(records.values()), first.N, first.L, system.batch)
    return _compile_group(system, scalar=scalar, log=log)


def _compile_group(system: System, *, scalar: bool | None = None, log: list[str] | None = None) -> Compiled:
    """Generate and compile the step loop of a system of one structural group."""
    sim = system.sim
    tab = get_solver(sim.solver)
    B = system.batch
    if scalar is None:
        scalar = B == 1
    if scalar and B != 1:
        raise ValueError("the scalar fast path runs one scenario only")
    h = sim.dt
    N = int(round(sim.t_end / h))
    L = sim.log_every
    blocks = system.blocks
    names = list(blocks)
    bidx = {n: i for i, n in enumerate(names)}

    # --- locals: states, signals ---------------------------------------------------------
    g: dict[str, Any] = {"math": math, "np": np}
    state_vars: list[str] = []
    state_init: list[Any] = []
    layout: list[tuple[str, str, str]] = []
    xvars: dict[str, list[str]] = {}  # block -> continuous state locals
    dvars: dict[str, list[str]] = {}
    namespaces: dict[str, SimpleNamespace] = {}
    initial: dict[str, tuple[list[tuple], list[tuple]]] = {}  # block -> per-variant (x0, xd0)
    for n in names:
        b = blocks[n]
        per_variant = [b.prepare(pv, h) for pv in system.block_params[n]]
        namespaces[n] = _merge_params(b, per_variant, scalar)
        vns = [SimpleNamespace(**p) for p in per_variant]
        xi = [b.initial_state(v) for v in vns]
        di = [b.initial_discrete_state(v) for v in vns]
        if any(len(v) != len(b.states) for v in xi):
            raise SimulationError(f"block {n}: initial_state gives {len(xi[0])} values for "
                                  f"{len(b.states)} states")
        if any(len(v) != len(b.discrete_states) for v in di):
            raise SimulationError(f"block {n}: initial_discrete_state gives {len(di[0])} values for "
                                  f"{len(b.discrete_states)} discrete states")
        initial[n] = (xi, di)
    # continuous states first (x0, x1, ...), then the discrete ones (d0, d1, ...)
    for kind, prefix, table, which in (("continuous", "x", xvars, 0), ("discrete", "d", dvars, 1)):
        count = 0
        for n in names:
            snames = blocks[n].states if which == 0 else blocks[n].discrete_states
            table[n] = []
            for j, sname in enumerate(snames):
                v = f"{prefix}{count}"
                count += 1
                table[n].append(v)
                state_vars.append(v)
                state_init.append(_as_state([x[j] for x in initial[n][which]], scalar))
                layout.append((n, sname, kind))
    n_cont = sum(len(v) for v in xvars.values())

    batch_shape: tuple[int, ...] = () if scalar else (B,)
    sig: dict[tuple[str, str], str] = {}
    sig_init: list[Any] = []
    sig_vars: list[str] = []
    for n in names:
        for q in blocks[n].outputs:
            v = f"s{len(sig_vars)}"
            sig[(n, q.name)] = v
            sig_vars.append(v)
            shape = batch_shape + q.shape
            sig_init.append(0.0 if shape == () else np.zeros(shape))
    driver = system.driver_of()

    def utuple(n: str) -> str:
        ins = [sig[driver[(n, q.name)]] for q in blocks[n].inputs]
        return "(" + "".join(f"{v}, " for v in ins) + ")" if ins else "_E"

    def xtuple(n: str, stage: int) -> str:
        xs = [v if stage == 0 else "y" + v[1:] for v in xvars[n]] + dvars[n]
        return "(" + "".join(f"{v}, " for v in xs) + ")" if xs else "_E"

    for n in names:
        i = bidx[n]
        b = blocks[n]
        g[f"F{i}"] = b.output
        g[f"P{i}"] = namespaces[n]
        if b.states:
            g[f"D{i}"] = b.derivatives
        if b.discrete_states:
            g[f"U{i}"] = b.update
    g["_E"] = ()

    # --- noise -------------------------------------------------------------------------
    noise_blocks = []
    nvar: dict[str, list[str]] = {}
    nn = 0
    for n in names:
        b = blocks[n]
        if not b.noise:
            continue
        groups: dict[tuple, list[int]] = {}
        for vi, pv in enumerate(system.block_params[n]):
            own = getattr(pv, "seed", None)
            key = (own, None if own is not None else system.variant_seeds[vi])
            groups.setdefault(key, []).append(vi)
        gens = [(np.random.Generator(np.random.PCG64(stream_seed(k[1] or 0, n, k[0]))), cols)
                for k, cols in groups.items()]
        noise_blocks.append((n, len(b.noise), gens))
        nvar[n] = [f"N{nn + j}" for j in range(len(b.noise))]
        nn += len(b.noise)

    # --- units, stages -----------------------------------------------------------------
    units = schedule(system)
    producer = {(u.block, o): u for u in units for o in u.outputs}
    cont_blocks = [n for n in names if blocks[n].states]

    def passthrough(port: tuple[str, str]) -> str | None:
        """The continuous-state local that an output equals (declared ``state_outputs``)."""
        b = blocks[port[0]]
        st = b.state_outputs.get(port[1])
        return xvars[port[0]][b.states.index(st)] if st is not None else None

    # what the later solver stages need: the ports read by the derivatives, and recursively the
    # ports their units read directly; a port that is a state is copied from the stage state
    needed: set[Unit] = set()
    needed_pt: dict[str, str] = {}  # signal local -> state local
    todo = [driver[(n, q.name)] for n in cont_blocks for q in blocks[n].inputs]
    seen: set[tuple[str, str]] = set()
    while todo:
        port = todo.pop()
        if port in seen:
            continue
        seen.add(port)
        xv = passthrough(port)
        if xv is not None:
            needed_pt[sig[port]] = xv
            continue
        u = producer[port]
        if u not in needed:
            needed.add(u)
            todo.extend(driver[(u.block, i)] for i in u.feedthrough)

    def period_of(n: str) -> int:
        st = blocks[n].sample_time
        return 1 if st == EVERY_STEP else int(round(st / h))

    def held(u: Unit) -> bool:  # a discrete block: its outputs change only at its sample hits
        return blocks[u.block].sample_time is not None

    lines: list[str] = []
    origin: dict[int, tuple[str, str, tuple[str, ...]]] = {}  # line number -> (block, kind, ports)
    emit = lines.append

    def emit_call(kind: str, n: str, stage: int, tvar: str, targets: list[str], ind: str,
                  ports: tuple[str, ...] = ()) -> None:
        """``targets = <block n's output|derivatives|update>(...)``, remembered for messages."""
        b, i = blocks[n], bidx[n]
        extra = f", w{i}" if (b.noise and kind != "D") else ""
        origin[len(lines) + 1] = (n, kind, ports)
        emit(f"{ind}{', '.join(targets)}, = {kind}{i}({tvar}, {xtuple(n, stage)}, {utuple(n)}, P{i}{extra})")

    def call_unit(u: Unit, stage: int, tvar: str, ind: str) -> None:
        b = blocks[u.block]
        tgt = [sig[(u.block, o)] if o in u.outputs else "_" for o in b.output_names()]
        emit_call("F", u.block, stage, tvar, tgt, ind, u.outputs)

    recs: list[_Rec] = []
    patterns = log if log is not None else system.log
    for n in names:
        for q in blocks[n].outputs:
            known_as = system.names_of(f"{n}.{q.name}")
            if patterns is None or any(fnmatch.fnmatchcase(nm, p) for nm in known_as for p in patterns):
                recs.append(_Rec(known_as[0], sig[(n, q.name)], q.shape, n, q.name))

    def stage0(ind: str, tvar: str, with_noise_index: bool) -> None:
        for n in names:
            if blocks[n].noise:
                idx = "i" if with_noise_index else "-1"
                emit(f"{ind}w{bidx[n]} = (" + "".join(f"{v}[{idx}], " for v in nvar[n]) + ")")
        for u in units:
            if held(u) and period_of(u.block) > 1:
                emit(f"{ind}if not k % {period_of(u.block)}:")
                call_unit(u, 0, tvar, ind + "    ")
            else:
                call_unit(u, 0, tvar, ind)

    def log_rows(ind: str, row: str) -> None:
        for r_i, r in enumerate(recs):
            emit(f"{ind}R{r_i}[{row}] = {r.var}")

    unpack = ", ".join(state_vars + sig_vars)

    def preamble(signature: str) -> None:
        """Unpack states, signals, noise and record buffers into locals; bind the functions."""
        emit(f"def {signature}:")
        if state_vars or sig_vars:
            emit(f"    {unpack}, = S")
        if nn:
            emit("    " + ", ".join(f"N{j}" for j in range(nn)) + ", = NZ")
        if recs:
            emit("    " + ", ".join(f"R{j}" for j in range(len(recs))) + ", = R")
        for key in sorted(g):
            if key[0] in "FDUP" and key[1:].isdigit():
                emit(f"    {key} = _G_{key}")

    # the chunk function
    preamble("_chunk(k0, k1, S, NZ, R)")
    emit("    k = k0")
    emit("    try:")
    emit("        for k in range(k0, k1):")
    ind = " " * 12
    emit(f"{ind}t = k * {h!r}")
    if nn:
        emit(f"{ind}i = k - k0")
    stage0(ind, "t", True)
    # logging
    if recs:
        if L == 1:
            log_rows(ind, "k")
        else:
            emit(f"{ind}if not k % {L}:")
            emit(f"{ind}    j = k // {L}")
            log_rows(ind + "    ", "j")
    # discrete updates (stage-0 inputs; committed after the continuous step)
    for n in names:
        b = blocks[n]
        if not b.discrete_states:
            continue
        period = period_of(n)
        tmp = ["e" + v[1:] for v in dvars[n]]
        if period == 1:
            emit_call("U", n, 0, "t", tmp, ind)
        else:
            emit(f"{ind}if not k % {period}:")
            emit_call("U", n, 0, "t", tmp, ind + "    ")
    # continuous stages
    s_count = tab.stages
    kv = lambda s, v: f"k{s}_{v[1:]}"  # noqa: E731
    if cont_blocks:
        for n in cont_blocks:
            emit_call("D", n, 0, "t", [kv(0, v) for v in xvars[n]], ind)
        last_c: dict[Unit, float] = {u: 0.0 for u in units}
        for s in range(1, s_count):
            cs = tab.c[s]
            tvar = f"t{s}"
            emit(f"{ind}{tvar} = t + {cs * h!r}")
            for n in cont_blocks:
                for v in xvars[n]:
                    terms = [f"{tab.a[s][j] * h!r} * {kv(j, v)}" for j in range(s) if tab.a[s][j] != 0.0]
                    emit(f"{ind}y{v[1:]} = {v}" + "".join(f" + {tm}" for tm in terms))
            for sv, xv in needed_pt.items():
                emit(f"{ind}{sv} = y{xv[1:]}")
            for u in units:
                if u not in needed or held(u):
                    continue
                if blocks[u.block].time_only and last_c[u] == cs:
                    continue
                last_c[u] = cs
                call_unit(u, s, tvar, ind)
            for n in cont_blocks:
                emit_call("D", n, s, tvar, [kv(s, v) for v in xvars[n]], ind)
        for n in cont_blocks:
            for v in xvars[n]:
                terms = [f"{tab.b[j] * h!r} * {kv(j, v)}" for j in range(s_count) if tab.b[j] != 0.0]
                emit(f"{ind}{v} = {v}" + "".join(f" + {tm}" for tm in terms))
    for n in names:  # commit the discrete updates, at the blocks' own sample hits
        if not dvars[n]:
            continue
        commit = "; ".join(f"{v} = e{v[1:]}" for v in dvars[n])
        if period_of(n) == 1:
            emit(f"{ind}{commit}")
        else:
            emit(f"{ind}if not k % {period_of(n)}:")
            emit(f"{ind}    {commit}")
    emit("        k = k1")
    emit("    except BaseException as exc:")
    emit(f"        S[:] = ({unpack},)" if (state_vars or sig_vars) else "        pass")
    emit("        return k, exc")
    emit(f"    S[:] = ({unpack},)" if (state_vars or sig_vars) else "    pass")
    emit("    return k, None")
    # the final output evaluation at t_end (no step after it)
    emit("")
    preamble("_final(k, S, NZ, R)")
    emit(f"    t = k * {h!r}")
    emit("    i = 0")
    stage0("    ", "t", True)
    if recs:
        emit(f"    if not k % {L}:")
        log_rows("        ", f"k // {L}")
    emit(f"    S[:] = ({unpack},)" if (state_vars or sig_vars) else "    pass")

    src = "\n".join(lines) + "\n"
    glb = {("_G_" + k if (k[0] in "FDUP" and k[1:].isdigit()) else k): v for k, v in g.items()}
    code = compile(src, f"<blockrun:{system.name}>", "exec")
    exec(code, glb)  # noqa: S102 - our own generated source, never text from a diagram
    comp = Compiled(system=system, source=src, chunk_fn=glb["_chunk"], final_fn=glb["_final"],
                    state_init=state_init + sig_init, state_names=state_vars, n_cont=n_cont,
                    records=recs, scalar=scalar, B=B, N=N, L=L, noise_blocks=noise_blocks,
                    units=units, layout=layout, line_origin=origin)
    _dry_run(comp, namespaces, xvars, dvars, sig, driver, batch_shape)
    return comp


def _dry_run(comp: Compiled, namespaces, xvars, dvars, sig, driver, batch_shape) -> None:
    """Call every function once at t = 0 and check what it returns (lengths, shapes)."""
    system = comp.system
    values = dict(zip(comp.state_names, comp.state_init[: len(comp.state_names)]))
    sigval = {k: comp.state_init[len(comp.state_names) + i] for i, k in enumerate(sig)}
    for u in comp.units:
        b = system.blocks[u.block]
        x = tuple(values[v] for v in xvars[u.block] + dvars[u.block])
        uu = tuple(sigval[driver[(u.block, q.name)]] for q in b.inputs)
        args = (0.0, x, uu, namespaces[u.block])
        if b.noise:
            args += ((0.0,) * len(b.noise) if not batch_shape else tuple(np.zeros(batch_shape) for _ in b.noise),)
        try:
            y = b.output(*args)
        except Exception as e:  # a broken block: say which
            raise SimulationError(f"block {u.block} ({b.type_name}): output failed at t = 0: "
                                  f"{type(e).__name__}: {e}") from e
        if not isinstance(y, (tuple, list)) or len(y) != len(b.outputs):
            raise SimulationError(f"block {u.block} ({b.type_name}): output must return a tuple of "
                                  f"{len(b.outputs)} values ({', '.join(b.output_names())}), got "
                                  f"{type(y).__name__} of length {len(y) if hasattr(y, '__len__') else '?'}")
        for q, v in zip(b.outputs, y):
            want = batch_shape + q.shape
            if np.shape(v) != want and not (want == () and np.ndim(v) == 0):
                if np.broadcast_shapes(np.shape(v), want) != want:
                    raise SimulationError(f"block {u.block}: output {q.name} has shape {np.shape(v)}, "
                                          f"expected {want}")
            if (u.block, q.name) in sig and q.name in u.outputs:
                sigval[(u.block, q.name)] = v
        if b.states:
            try:
                d = b.derivatives(*args[:4])
            except Exception as e:
                raise SimulationError(f"block {u.block} ({b.type_name}): derivatives failed at t = 0: "
                                      f"{type(e).__name__}: {e}") from e
            if len(d) != len(b.states):
                raise SimulationError(f"block {u.block}: derivatives returned {len(d)} values for "
                                      f"{len(b.states)} states")


# ---------------------------------------------------------------------------------------------


def _draw(comp: Compiled, n_steps: int) -> tuple:
    """Standard normals for the next ``n_steps`` steps: one array (or list) per noise channel."""
    out = []
    for _n, nch, gens in comp.noise_blocks:
        if comp.scalar:
            rng, _ = gens[0]
            z = rng.standard_normal((n_steps, nch))
            out.extend(z[:, c].tolist() for c in range(nch))
        else:
            z = np.empty((n_steps, nch, comp.B))
            for rng, cols in gens:
                z[:, :, cols] = rng.standard_normal((n_steps, nch))[:, :, None]
            out.extend(z[:, c, :] for c in range(nch))
    return tuple(out)


def _where_raised(comp: Compiled, exc: BaseException) -> tuple[str | None, str | None, str]:
    """(block, port, what) of an exception raised in the loop.

    The innermost frame of the generated source gives the line, and the line the call (or the
    inlined body) it belongs to: a block's output unit (its ports), derivatives or update.
    """
    tb, line = exc.__traceback__, None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.startswith("<blockrun:"):
            line = tb.tb_lineno
        tb = tb.tb_next
    if line is None or line not in comp.line_origin:
        return None, None, "the runner"
    block, kind, ports = comp.line_origin[line]
    if kind == "F":
        return block, ports[0] if ports else None, f"its output ({', '.join(ports)})"
    return block, None, "its derivatives" if kind == "D" else "its discrete update"


def _run_groups(comp: GroupedCompiled, *, recorder=None, progress=None, chunk=None) -> Results:
    """Run every structural group, then merge the results in the order of the variants."""
    system = comp.system
    parts = [(cols, run(c, progress=progress, chunk=chunk)) for cols, c in comp.parts]
    T = max(len(r.t) for _, r in parts)
    longest = max(parts, key=lambda cr: len(cr[1].t))[1]
    signals: dict[str, np.ndarray] = {}
    for rec in comp.records:
        shape = next(r[rec.name].shape for _, r in parts if rec.name in r.signals)
        merged = np.full((T, system.batch) + shape[2:], np.nan)
        for cols, r in parts:
            if rec.name in r.signals:
                a = r.signals[rec.name]
                merged[: a.shape[0], list(cols)] = a
        signals[rec.name] = merged
    bad = next((r for _, r in parts if r.status != "ok"), None)
    first = bad or parts[0][1]
    res = Results(name=system.name, t=longest.t, signals=signals, variants=system.variants,
                  seeds=system.variant_seeds, dt=system.sim.dt, steps=longest.steps, status=first.status,
                  message=first.message, stop_time=first.stop_time, stop_block=first.stop_block,
                  stop_port=first.stop_port, wall_time=sum(r.wall_time for _, r in parts),
                  n_steps=min(r.n_steps for _, r in parts), aliases=_result_aliases(system, comp.records))
    res.meta["structural_groups"] = [list(cols) for cols, _ in parts]
    if recorder is not None:
        recorder.begin(comp, [signals[r.name] for r in comp.records])
        recorder.write(0, T)
        recorder.end(res, T)
    return res


def run(comp: Compiled | GroupedCompiled, *, recorder=None, progress: Callable[[int, int], None] | None = None,
        chunk: int | None = None) -> Results:
    """Run a compiled system; never raises on divergence or Ctrl-C (see ``Results.status``)."""
    if isinstance(comp, GroupedCompiled):
        return _run_groups(comp, recorder=recorder, progress=progress, chunk=chunk)
    system = comp.system
    N, L, B = comp.N, comp.L, comp.B
    T = N // L + 1
    rec_shape = (lambda r: (T,) + (() if comp.scalar else (B,)) + r.shape)
    R = [np.full(rec_shape(r), np.nan) for r in comp.records]
    S = list(comp.state_init)
    S = [v.copy() if isinstance(v, np.ndarray) else v for v in S]
    n_noise = sum(nch for _, nch, _ in comp.noise_blocks)
    if chunk is None:
        chunk = 4096 if not n_noise else int(max(64, min(4096, 4e6 // max(1, n_noise * B))))
    status, message, stop_t, stop_b, stop_p = "ok", "", None, None, None
    rows_kept = T
    if recorder is not None:
        recorder.begin(comp, R)
    t_wall = time.perf_counter()
    k = 0
    rows_sent = 0
    old = np.seterr(all="ignore")
    try:
        while k < N:
            k1 = min(N, k + chunk)
            NZ = _draw(comp, k1 - k)
            k_stop, exc = comp.chunk_fn(k, k1, S, NZ, R)
            if exc is not None:
                rows_kept = (k_stop - 1) // L + 1 if k_stop > 0 else 0
                t_stop = k_stop * system.sim.dt
                if isinstance(exc, KeyboardInterrupt):
                    status = "interrupted"
                    message = f"interrupted at t = {t_stop:.6g} s (step {k_stop})"
                else:
                    diverged = isinstance(exc, ArithmeticError | ValueError)
                    status = "diverged" if diverged else "failed"
                    stop_b, stop_p, what = _where_raised(comp, exc)
                    port = f", port {stop_p}" if stop_p else ""
                    message = (f"{'diverged' if diverged else 'failed'} at t = {t_stop:.6g} s in block "
                               f"{stop_b or '?'}{port} ({type(exc).__name__} in {what}: {exc}); "
                               "results kept up to the previous step")
                stop_t = t_stop
                break
            bad = _first_bad(comp, R, S, k // L, (k1 - 1) // L + 1)
            if bad is not None:
                row, name, blk, port, variant = bad
                rows_kept = row
                status = "diverged"
                stop_t, stop_b, stop_p = row * L * system.sim.dt, blk, port
                var = f" (variant {variant})" if B > 1 else ""
                message = (f"diverged at t = {stop_t:.6g} s: {name} became non-finite in block {blk}"
                           f"{var}; results kept up to the last finite sample")
                if row == -1:  # only a state went bad, between records
                    rows_kept = (k1 - 1) // L + 1
                    stop_t = k1 * system.sim.dt
                    message = (f"diverged by t = {stop_t:.6g} s: state {name} of block {blk} became "
                               f"non-finite{var}")
                k = k1
                break
            if recorder is not None:
                hi = (k1 - 1) // L + 1
                recorder.write(rows_sent, hi)
                rows_sent = hi
            k = k1
            if progress is not None:
                progress(k, N)
        else:
            comp.final_fn(N, S, _draw(comp, 1), R)
            bad = _first_bad(comp, R, S, (N - 1) // L + 1, T)
            if bad is not None and bad[0] >= 0:
                rows_kept = bad[0]
                status = "diverged"
                stop_t, stop_b, stop_p = bad[0] * L * system.sim.dt, bad[2], bad[3]
                message = f"diverged at t = {stop_t:.6g} s: {bad[1]} became non-finite in block {bad[2]}"
    except KeyboardInterrupt:
        status = "interrupted"
        rows_kept = min(T, k // L + 1) if k else 0
        stop_t = k * system.sim.dt
        message = f"interrupted at t = {stop_t:.6g} s (step {k})"
    finally:
        np.seterr(**old)
    wall = time.perf_counter() - t_wall
    steps = np.arange(rows_kept) * L
    t = steps * system.sim.dt
    signals = {}
    for r, arr in zip(comp.records, R):
        a = arr[:rows_kept]
        if comp.scalar:
            a = a.reshape((rows_kept, 1) + r.shape)
        signals[r.name] = a
    res = Results(name=system.name, t=t, signals=signals, variants=system.variants,
                  seeds=system.variant_seeds, dt=system.sim.dt, steps=steps, status=status,
                  message=message, stop_time=stop_t, stop_block=stop_b, stop_port=stop_p,
                  wall_time=wall, n_steps=k if status != "ok" else N,
                  aliases=_result_aliases(system, comp.records))
    if recorder is not None:
        recorder.end(res, rows_sent)
    return res


def _result_aliases(system: System, records: list[_Rec]) -> dict[str, str]:
    """Every other name of a recorded signal -> the public name it is stored under."""
    out = {}
    for r in records:
        for other in system.names_of(f"{r.block}.{r.port}")[1:]:
            out[other] = r.name
    return out


def _first_bad(comp: Compiled, R, S, lo: int, hi: int):
    """First non-finite recorded row in [lo, hi): (row, signal, block, port, variant) or None."""
    best = None
    for r, arr in zip(comp.records, R):
        seg = arr[lo:hi]
        if seg.shape[0] == 0:
            continue
        fin = np.isfinite(seg.reshape(seg.shape[0], -1))
        ok_rows = fin.all(axis=1)
        if not ok_rows.all():
            row = lo + int(np.argmin(ok_rows))
            if best is None or row < best[0]:
                cols = fin[row - lo]
                variant = int(np.argmin(cols)) if not comp.scalar else 0
                best = (row, r.name, r.block, r.port, variant)
    if best is not None:
        return best
    for (blk, sname, _kind), v in zip(comp.layout, S[: len(comp.state_names)]):
        if not np.all(np.isfinite(v)):
            return (-1, f"{blk}.{sname}", blk, sname, 0)
    return None


def install_sigint() -> None:
    """Make Ctrl-C raise KeyboardInterrupt (the default), even under runners that change it."""
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
