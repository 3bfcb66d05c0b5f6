"""The numba backend: the diagram's loop compiled as a whole, with the blocks' own functions.

``compile_numba(system)`` plans the loop (:mod:`.loop_plan`), turns parameters, states and
signals into arrays (:mod:`.numba_params`), writes the loop's source (:mod:`.numba_emit`) to a
file in the user's cache folder named by a hash of that source and of the source files of every
block type, ``runner.ops`` and this backend, imports it, and compiles it under
``njit(cache=True)``: a second run of the same structure loads the machine code from numba's
on-disk cache next to that file. The source is the structure only (``name:``, ``t_end``, ``dt``,
the seeds, the numbers and the recording settings are arguments, :mod:`.numba_emit`), so none of
them recompiles. The folder is created with mode 0o700 and refused (:class:`UnsafeCacheError`)
when another user owns or can write it or this loop's files: numba's index is a pickle and the
loop a module, both run when loaded. Before the first compilation each block function is compiled
alone, so that a block that cannot be compiled is named with the reason.

``run_numba(comp)`` runs it in chunks of about ``chunk_seconds`` of wall time; between chunks
Python draws the next noise (numpy's Generator, the same streams as the Python engine), checks
for non-finite values, feeds the recorder and the progress bar, and sees Ctrl-C.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import re
import stat
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from runner.engine.loop_plan import LoopPlan, plan_loop
from runner.engine.substeps import SLOT, initial_solver_values, solver_stats, stop_of
from runner.engine.values import initial_states
from runner.errors import DiagramError
from runner.posix import make_private_dirs, owner_problem
from runner.results import Results
from runner.watch import ScenarioStop, results_of, watch_for

from .numba_cache import light_cache_load
from .numba_emit import Layout, Slot, emit_module, importable_name, periods, step_constants
from .numba_params import BlockParamsData, NotCompilable, block_params_data
from .numba_tape import NotOnTape, compile_tape, record_buffers, tape_eligible, tape_mode

__all__ = [
    "NotCached",
    "NotCompilable",
    "NumbaCompiled",
    "UnsafeCacheError",
    "cache_dir",
    "compile_numba",
    "run_numba",
]

_HERE = Path(__file__).resolve().parent

RECORDING_CHUNKS = 4
"""With a recorder, a run is cut into at least this many chunks: each chunk's rows are sent while
the next chunk runs. Few long chunks overlap best: a send costs mostly per call (one per signal),
and one that outlasts its chunk makes the loop wait (fig9 with the recording, numba: +43 % over
the run without it at 16 chunks, +27 % at 8, +22-24 % at 4; see README, Speed)."""


def cache_dir() -> Path:
    """``$BLOCKRUN_CACHE_DIR``, else ``$XDG_CACHE_HOME/blockrun/numba``, else ``~/.cache/blockrun/numba``."""
    env = os.environ.get("BLOCKRUN_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "blockrun" / "numba"


class UnsafeCacheError(DiagramError):
    """The cache folder (or a file of this loop in it) can be written by another user (exit 2).

    numba's cache index and data are pickles and the loop is a Python module: whoever can write
    them runs code in the next run that loads them.
    """


def _unsafe(path: Path, what: str, fix: str) -> UnsafeCacheError:
    return UnsafeCacheError(
        f"the numba cache {what}: its files are code and pickles that a run loads, so no other user may "
        "write them ($BLOCKRUN_CACHE_DIR)",
        file=str(path),
        suggestion=f"{fix}, or set BLOCKRUN_CACHE_DIR to a folder of your own",
    )


def _check_owned(path: Path, kind: str) -> None:
    """``path`` (a folder or a file of the cache) can be written by this user only (:func:`owner_problem`)."""
    problem = owner_problem(path)
    if problem is not None:
        raise _unsafe(path, f"{kind} {problem[0]}", problem[1])
    if kind == "folder" and not os.path.isdir(path):
        raise _unsafe(path, "folder is not a folder", "remove it")


def cache_folder() -> Path:
    """The cache folder, created private (mode 0o700) when missing and checked with its ``__pycache__``."""
    folder = cache_dir()
    for f in (folder, folder / "__pycache__"):
        if not os.path.lexists(f):
            try:
                make_private_dirs(f)
            except OSError as e:
                raise UnsafeCacheError(
                    f"cannot create the numba cache folder ($BLOCKRUN_CACHE_DIR): {e.strerror}",
                    file=str(f),
                    suggestion="set BLOCKRUN_CACHE_DIR to a folder you can write",
                ) from None
        _check_owned(f, "folder")
    return folder


def _loop_files(folder: Path, key: str) -> list[Path]:
    """The files of loop ``key``: its module, marker, and numba's index and data and Python's bytecode."""
    return sorted(folder.glob(f"loop_{key}.*")) + sorted((folder / "__pycache__").glob(f"loop_{key}.*"))


def check_cache_files(folder: Path, key: str) -> None:
    """Refuse loop ``key``'s files in ``folder`` when another user owns or can write one."""
    for f in _loop_files(folder, key):
        _check_owned(f, "file")


def private_files(folder: Path, key: str) -> None:
    """Take group and other write off loop ``key``'s files (numba writes them with the umask's mode)."""
    for f in _loop_files(folder, key):
        try:
            st = os.lstat(f)
            if not stat.S_ISLNK(st.st_mode) and st.st_mode & 0o022:
                os.chmod(f, stat.S_IMODE(st.st_mode) & ~0o022)
        except OSError:
            pass


@dataclass
class NumbaCompiled:
    """A diagram compiled by numba, with its initial data (what :func:`run_numba` needs)."""

    system: Any
    plan: LoopPlan
    source: str
    path: Path
    chunk_fn: Callable
    layout: Layout
    params: list[BlockParamsData]
    init: tuple[np.ndarray, tuple, np.ndarray, tuple]  # XS, XA, SS, SA (copied per run)
    noise_blocks: list[tuple[str, int, list[tuple[np.random.SeedSequence, list[int]]]]]
    B: int
    compile_time: float = 0.0  # s spent compiling (or loading the cache) in this process
    cache_hit: bool = False
    loop: str = "generated"  # or "tape" (runner.backends.numba_tape)
    state_labels: list[str] = field(default_factory=list)  # "block.state" per state slot
    variant_ids: tuple[int, ...] | None = None  # in a sweep's structural group: its variants' numbers
    batch_of: int | None = None  # ... and the sweep's number of variants
    threads: int = 1  # threads a chunk runs on, each on its own slice of the scenarios
    steps: tuple = ()  # (H, PER, L): the step's time constants, sample periods, recording stride

    @property
    def records(self):
        return self.plan.records

    @property
    def N(self) -> int:
        return self.plan.n_steps

    @property
    def L(self) -> int:
        return self.plan.log_every

    @property
    def scalar(self) -> bool:
        return self.B == 1

    backend = "numba"

    def run(self, *, recorder=None, progress=None, limits: bool = True) -> Results:
        """Run this loop (what :func:`runner.engine.run` calls for it)."""
        return run_numba(self, recorder=recorder, progress=progress, limits=limits)


# -- data ---------------------------------------------------------------------------------------


def _stack(values: list[Any]) -> tuple[bool, np.ndarray]:
    """Per-variant values of one slot: (is an array, stacked (B,) or (B,) + shape)."""
    arr = np.array([np.asarray(v, dtype=float) for v in values])
    return arr.ndim > 1, arr


def _layout(plan: LoopPlan, system, params: dict[str, BlockParamsData]):
    """Slots of states and signals, their initial arrays, and labels for messages."""
    B = system.batch
    cont_vals: dict[int, list] = {}
    disc_vals: dict[int, list] = {}
    labels: dict[str, str] = {}
    for n in plan.names:
        b = plan.blocks[n]
        xs, ds = initial_states(b, list(params[n].namespaces))
        for j, i in enumerate(plan.cont[n]):
            cont_vals[i] = [x[j] for x in xs]
            labels[f"x{i}"] = f"{n}.{b.states[j]}"
        for j, i in enumerate(plan.disc[n]):
            disc_vals[i] = [d[j] for d in ds]
            labels[f"d{i}"] = f"{n}.{b.discrete_states[j]}"
    state_items = [(f"x{i}", v) for i, v in sorted(cont_vals.items())] + [
        (f"d{i}", v) for i, v in sorted(disc_vals.items())
    ]
    sig_items = [
        (f"s{i}", [np.zeros(shape)] * B if shape else [0.0] * B) for i, shape in enumerate(plan.signal_shape)
    ]
    out = []
    for items in (state_items, sig_items):
        slots, scal, arrs = [], [], []
        for var, vals in items:
            is_arr, a = _stack(vals)
            slots.append(Slot(var, is_arr, len(arrs) if is_arr else len(scal)))
            (arrs if is_arr else scal).append(a)
        S = np.ascontiguousarray(np.stack(scal, axis=1)) if scal else np.zeros((B, 0))
        out.append((tuple(slots), S, tuple(np.ascontiguousarray(a) for a in arrs)))
    (st, XS, XA), (sg, SS, SA) = out
    lay = Layout(
        states=st,
        signals=sg,
        param_fields={n: params[n].fields for n in plan.names},
        param_source={n: params[n].source for n in plan.names},
    )
    return lay, (XS, XA, SS, SA), [labels[s.var] for s in st]


def _noise_blocks(system, plan: LoopPlan):
    """Per noisy block: (block, channels, [(stream seed, variant columns)]), as the Python engine's."""
    from runner.engine.values import noise_seeds

    return [(n, len(plan.noise[n]), seeds) for n, seeds in noise_seeds(system, list(plan.noise))]


# -- the module file ----------------------------------------------------------------------------


def numba_version() -> str:
    """The installed numba's version, read from its package metadata: no ``import numba`` (0.3 s)."""
    from importlib.metadata import version

    return version("numba")


def cached(key: str) -> bool:
    """Whether loop ``key`` is in the (checked) cache folder, marked whole: nothing imported."""
    folder = cache_folder()
    check_cache_files(folder, key)
    return (folder / f"loop_{key}.ok").exists()


def _key(source: str, plan: LoopPlan) -> str:
    """Hash of the loop source and of every source file its compiled code depends on.

    Files are named by their module (not their path, which differs with ``sys.path``).
    """
    files = {type(b).__module__: inspect.getsourcefile(type(b)) for b in plan.blocks.values()}
    files.update({f"runner.backends.{f}": str(_HERE / f"{f}.py") for f in ("numba_ops", "numba_emit")})
    files["runner.ops"] = str(_HERE.parent / "ops.py")
    h = hashlib.sha256(source.encode())
    h.update(numba_version().encode())
    for module, f in sorted(files.items()):
        h.update(module.encode())
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:20]


def _import(source: str, key: str):
    """Write the loop's module as ``loop_<key>.py`` in the cache folder (checked) and import it.

    Its file and module names are the key alone (hex digits): no name of the diagram's.
    """
    folder = cache_folder()
    path = folder / f"loop_{key}.py"
    check_cache_files(folder, key)
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    modname = f"blockrun_loop_{key}"
    if modname in sys.modules:
        return sys.modules[modname], path
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(modname, None)
        raise
    return mod, path


def _reason(exc: BaseException) -> str:
    """The first informative line of a numba error, and where in the block's source it is."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    skip = ("Failed in nopython mode", "During:", "- Resolution", "Rewrite", "File ", "^", "<source")
    msg = next((ln for ln in lines if not ln.startswith(skip)), type(exc).__name__)
    m = re.findall(r'File "([^"]+)", line (\d+)', text)
    where = ""
    if m:
        f, line = m[0]
        where = f" ({os.path.relpath(f) if not os.path.relpath(f).startswith('..') else f}:{line})"
    if "type none" in msg or "NoneType" in msg and "self" in text:
        msg += " - `self` is not available in compiled code (keep structure in parameters)"
    return msg[:300] + where


def _check_blocks(mod, plan: LoopPlan, params: dict[str, BlockParamsData], init, layout: Layout) -> None:
    """Compile each block function alone with the loop's argument types; name the first failure."""
    XS, XA, SS, SA = init
    value = {}
    for sl in layout.states:
        value[sl.var] = XA[sl.index][0] if sl.array else float(XS[0, sl.index])
    zeros = {i: (np.zeros(shape) if shape else 0.0) for i, shape in enumerate(plan.signal_shape)}
    for i, n in enumerate(plan.names):
        b = plan.blocks[n]
        me = (None,) if _self_arg(b) else ()
        x = tuple(value[f"x{j}"] for j in plan.cont[n]) + tuple(value[f"d{j}"] for j in plan.disc[n])
        u = tuple(zeros[s] for s in plan.inputs_of(n))
        p = params[n].first(getattr(mod, f"P{i}_type"))
        w = (tuple(0.0 for _ in b.noise),) if b.noise else ()
        for kind, what, extra in (("F", "output", w), ("D", "derivatives", ()), ("U", "update", w)):
            fn = getattr(mod, f"{kind}{i}", None)
            if fn is None:
                continue
            try:
                fn(*me, 0.0, x, u, p, *extra)
            except Exception as e:  # numba's typing and lowering errors
                raise NotCompilable(n, b.type_name, f"its {what} cannot be compiled: {_reason(e)}") from None


_SKIP_MODULES = ("numpy", "math", "numba", "runner.ops", "builtins", "cmath")


def _helpers(fn, seen: set) -> None:
    """Let compiled code call the plain functions ``fn`` calls (``register_jitable``), recursively.

    A block's step functions may call module-level helpers (``suspension_accelerations``,
    ``fal``): those are compiled from the same source, never copied.
    """
    import types as _types

    from numba.extending import register_jitable

    code = getattr(fn, "__code__", None)
    if code is None or fn in seen:
        return
    seen.add(fn)
    glb = fn.__globals__
    names = set()
    stack = [code]
    while stack:
        c = stack.pop()
        names.update(c.co_names)
        stack.extend(k for k in c.co_consts if isinstance(k, _types.CodeType))
    for name in names:
        obj = glb.get(name)
        cands = []
        if isinstance(obj, _types.FunctionType):
            cands = [obj]
        elif isinstance(obj, _types.ModuleType) and not obj.__name__.startswith(_SKIP_MODULES):
            cands = [getattr(obj, a) for a in names if isinstance(getattr(obj, a, None), _types.FunctionType)]
        for f in cands:
            if f.__module__.startswith(_SKIP_MODULES) or f in seen:
                continue
            register_jitable(f)
            _helpers(f, seen)


def _register_helpers(plan: LoopPlan) -> None:
    seen: set = set()
    for b in plan.blocks.values():
        for what in ("output", "derivatives", "update") + (("event", "reset") if b.events else ()):
            _helpers(getattr(type(b), what), seen)


def _self_arg(b) -> bool:
    return not isinstance(inspect.getattr_static(type(b), "output"), staticmethod)


def thread_limit() -> int:
    """The most threads a loop may use: numba's ``NUMBA_NUM_THREADS`` (the usable cores by default)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


class NotCached(Exception):
    """``compile_numba(..., only_cached=True)`` of a structure whose loop is not in the cache."""

    def __init__(self, key: str):
        self.key = key
        super().__init__(f"the compiled loop {key} is not in the cache")


def compile_numba(system, *, log: list[str] | None = None, threads: int = 1, only_cached: bool = False):
    """Compile ``system``'s loop with numba (raises :class:`NotCompilable` naming the block).

    A sweep over structural parameters gives one compiled loop per structural group, wrapped in
    the engine's :class:`~runner.engine.GroupedCompiled` (groups of the same structure share
    the compiled code: their differences are data). ``threads`` (1 to :func:`thread_limit`)
    splits a batch into that many slices of scenarios that the one compiled loop runs at the
    same time (it holds no GIL); a scenario's numbers do not depend on it. ``only_cached``: raise
    :class:`NotCached` instead of compiling a loop that is not in the cache (runner.backends.background).
    """
    if threads < 1 or (threads > 1 and threads > thread_limit()):  # (one thread: no numba import)
        raise ValueError(f"threads must be in [1, {thread_limit()}], not {threads}")
    if system.n_groups == 1:
        return _compile_group(system, log, threads, only_cached)
    from runner.engine import GroupedCompiled

    parts = [
        (g.variants, _compile_group(system.group(k), log, threads, only_cached))
        for k, g in enumerate(system.groups)
    ]
    for cols, c in parts:
        c.variant_ids, c.batch_of = tuple(cols), system.batch
    records: dict[str, Any] = {}
    for _, c in parts:
        for r in c.records:
            records.setdefault(r.name, r)
    grouped = GroupedCompiled(system, parts, list(records.values()))
    grouped.compile_time = sum(c.compile_time for _, c in parts)
    return grouped


def _importable(plan: LoopPlan) -> None:
    """The generated module imports each block class by module and name: say which one cannot be."""
    for n, b in plan.blocks.items():
        cls = type(b)
        if not importable_name(cls.__module__, cls.__qualname__):
            raise NotCompilable(
                n,
                b.type_name,
                f"its class {cls.__qualname__!r} in module {cls.__module__!r} is not named by dotted "
                "identifiers (define block types at module level in an importable module)",
            )
        if getattr(sys.modules.get(cls.__module__), cls.__qualname__, None) is not cls:
            raise NotCompilable(
                n,
                b.type_name,
                f"its class {cls.__qualname__} cannot be imported from "
                f"module {cls.__module__!r} (define block types at module level in a file)",
            )


def _compile_group(
    system, log: list[str] | None, threads: int = 1, only_cached: bool = False
) -> NumbaCompiled:
    plan = plan_loop(system, log)
    _importable(plan)
    h = system.sim.dt
    params: dict[str, BlockParamsData] = {}
    for n in plan.names:
        b = plan.blocks[n]
        params[n] = block_params_data(n, b, [b.prepare(pv, h) for pv in system.block_params[n]])
    layout, init, labels = _layout(plan, system, params)
    if tape_eligible(plan, layout, params):  # a large scalar diagram: no per-diagram compile
        try:
            return compile_tape(system, plan, params, layout, init, labels, threads, only_cached)
        except NotCached:
            raise
        except NotOnTape as e:  # a parameter the tape cannot hold: the generated loop
            if tape_mode() == "tape":
                raise NotCompilable("(the tape)", system.name, f"the tape cannot hold {e}") from None
        except Exception as e:  # noqa: BLE001 - the generated loop below names a block that cannot compile
            if tape_mode() == "tape":
                raise NotCompilable(
                    "(the tape)", system.name, f"the tape cannot be compiled: {_reason(e)}"
                ) from None
    source = emit_module(plan, layout, "@KEY@")
    key = _key(source, plan)
    source = source.replace("@KEY@", key)
    if only_cached and not cached(key):  # before the import: a miss costs no numba (0.3 s)
        raise NotCached(key)
    t0 = time.perf_counter()
    mod, path = _import(source, key)
    marker = path.with_suffix(".ok")
    hit = marker.exists()
    if only_cached and not hit:
        raise NotCached(key)
    _register_helpers(plan)
    comp = NumbaCompiled(
        system=system,
        plan=plan,
        source=source,
        path=path,
        chunk_fn=mod.chunk,
        layout=layout,
        params=[params[n] for n in plan.names],
        init=init,
        noise_blocks=_noise_blocks(system, plan),
        B=system.batch,
        state_labels=labels,
        threads=min(threads, system.batch),
        steps=(step_constants(plan), periods(plan), plan.log_every),
    )
    from numba.core.errors import NumbaPerformanceWarning

    with warnings.catch_warnings():  # numba's performance hints are not the user's business
        warnings.simplefilter("ignore", NumbaPerformanceWarning)
        if not hit:
            _check_blocks(mod, plan, params, init, layout)
        try:  # a run of zero steps: compiles the loop, or loads it from numba's cache
            with light_cache_load(mod.chunk, hit):
                XS, XA, SS, SA, SV = _fresh(comp)
                _call(comp, 0, 0, XS, XA, SS, SA, np.zeros((plan.n_noise, 1, comp.B)), _buffers(comp), SV)
        except Exception as e:  # numba's typing and lowering errors of the loop as a whole
            raise NotCompilable(
                "(the loop)", system.name, f"the loop cannot be compiled: {_reason(e)}"
            ) from None
    comp.compile_time = time.perf_counter() - t0
    comp.cache_hit = hit
    if not hit:  # under a temporary name first: a marker is never half-written
        tmp = marker.with_name(f".{marker.name}.{os.getpid()}.tmp")
        tmp.write_text("compiled\n")
        os.replace(tmp, marker)
        private_files(path.parent, key)
    return comp


# -- running ------------------------------------------------------------------------------------


def _fresh(comp: NumbaCompiled):
    """Copies of the initial states and signals; with substeps, the solver's values per scenario."""
    XS, XA, SS, SA = comp.init
    SV = None
    if comp.plan.variable:
        SV = np.tile(np.array(initial_solver_values(len(comp.plan.events), comp.plan.n_cont)), (comp.B, 1))
    return XS.copy(), tuple(a.copy() for a in XA), SS.copy(), tuple(a.copy() for a in SA), SV


def _buffers(comp: NumbaCompiled) -> list[np.ndarray]:
    """The recorded arrays, (row, scenario, ...) views of scenario-major memory.

    The compiled loop runs one scenario at a time, so each scenario's rows are contiguous.
    """
    T = comp.N // comp.L + 1
    if comp.loop == "tape":  # one block for all records (runner.backends.numba_tape)
        return record_buffers(comp.B, T, len(comp.records))
    return [np.swapaxes(np.full((comp.B, T) + r.shape, np.nan), 0, 1) for r in comp.records]


def _call(comp: NumbaCompiled, k0: int, k1: int, XS, XA, SS, SA, NZ, R, SV=None) -> None:
    """Run steps ``k0`` to ``k1`` of every scenario; with ``comp.threads`` > 1 in slices at once.

    Each thread calls the same compiled loop (no GIL held) on a contiguous slice of the
    scenarios: views of the state, signal, record and parameter arrays (row slices of
    scenario-major memory stay C-contiguous, so no second compilation) and a contiguous copy of
    the slice's noise. A scenario runs the same machine code whatever the thread count, so the
    results are bit-identical. (numba's ``prange`` cannot take this loop's arguments: its
    parallel kernels accept no nested tuples.)
    """
    PA = tuple(p.array for p in comp.params)
    PS = tuple(p.static for p in comp.params)
    PV = tuple(p.stacked for p in comp.params)
    scenario_major = tuple(np.swapaxes(a, 0, 1) for a in R)  # the contiguous memory behind R
    sv = () if SV is None else (SV,)
    if comp.threads == 1:
        comp.chunk_fn(k0, k1, comp.N, XS, XA, SS, SA, NZ, scenario_major, PA, PS, PV, *comp.steps, *sv)
        return

    def part(a: int, b: int) -> None:
        def cut(arrays):
            return tuple(x[a:b] for x in arrays)

        nz = np.ascontiguousarray(NZ[:, :, a:b])
        pv = tuple(cut(blk) for blk in PV)
        comp.chunk_fn(
            k0,
            k1,
            comp.N,
            XS[a:b],
            cut(XA),
            SS[a:b],
            cut(SA),
            nz,
            cut(scenario_major),
            cut(PA),
            PS,
            pv,
            *comp.steps,
            *(() if SV is None else (SV[a:b],)),
        )

    edges = np.linspace(0, comp.B, comp.threads + 1).round().astype(int)
    with ThreadPoolExecutor(comp.threads - 1, thread_name_prefix="blockrun-slice") as pool:
        others = [pool.submit(part, int(a), int(b)) for a, b in zip(edges[1:-1], edges[2:])]
        part(int(edges[0]), int(edges[1]))  # the first slice in this thread
        for f in others:
            f.result()


def _draw(comp: NumbaCompiled, gens, n_steps: int) -> np.ndarray:
    """Standard normals (channel, step, scenario), drawn as the Python engine draws them."""
    NZ = np.empty((comp.plan.n_noise, n_steps, comp.B))
    c = 0
    for (_n, nch, _groups), block_gens in zip(comp.noise_blocks, gens):
        for rng, cols in block_gens:
            z = rng.standard_normal((n_steps, nch))
            for j in range(nch):
                NZ[c + j][:, cols] = z[:, j, None]
        c += nch
    return NZ


def _bad_states(comp: NumbaCompiled, XS, XA) -> list[tuple[str, np.ndarray]]:
    """``[("block.state", (B,) bool)]`` of the states that are not finite (columns per scenario)."""
    out = []
    for sl, label in zip(comp.layout.states, comp.state_labels):
        v = XA[sl.index] if sl.array else XS[:, sl.index]
        if not np.all(np.isfinite(v)):
            out.append((label, ~np.isfinite(v.reshape(comp.B, -1)).all(axis=1)))
    return out


def _solver_stops(comp: NumbaCompiled, SV: np.ndarray, watch) -> None:
    """Scenarios the substeps stopped (chattering, step size underflow, a terminal event): stopped
    in the watch with the message the Python loop gives, at the same row."""
    blocks = [(n, comp.plan.blocks[n]) for n in comp.plan.names]
    at = SLOT
    for b in np.flatnonzero((SV[:, at["stop"]] != 0.0) & watch.live):
        stop = stop_of(*(SV[b, at[v]] for v in ("stop", "sblock", "sevent", "stime")), blocks)
        k_stop = int(SV[b, at["sstep"]])
        rows = (k_stop - 1) // comp.L + 1 if k_stop > 0 else 0
        msg = stop.message + watch._var()(b) + "; results kept up to the previous step"
        watch.stops[b] = ScenarioStop(stop.status, msg, rows, stop.time, stop.block, None)


@dataclass
class _RunState:
    """Where a run stands: the next step and the rows sent to the recorder."""

    k: int = 0
    rows_sent: int = 0


def run_numba(
    comp: NumbaCompiled,
    *,
    recorder=None,
    progress: Callable[[int, int], None] | None = None,
    chunk_seconds: float = 0.5,
    limits: bool = True,
) -> Results:
    """Run a compiled system; never raises on divergence or Ctrl-C (see ``Results.status``).

    With ``limits`` a recorded signal leaving its bound stops the run (status ``"limit"``), as
    under the Python backend (:mod:`runner.limits`).
    """
    N, L = comp.N, comp.L
    T = N // L + 1
    watch = watch_for(comp, limits, scalar=False)
    state = _fresh(comp)
    R = _buffers(comp)
    if recorder is not None:
        recorder.begin(comp, [a[:, 0] for a in R] if comp.scalar else R)
    at = _RunState()
    t_wall = time.perf_counter()
    try:
        _chunks(comp, state, R, at, recorder, progress, chunk_seconds, watch)
    except KeyboardInterrupt:
        watch.interrupt(min(at.k, N), min(T, (at.k - 1) // L + 1) if at.k else 0)
        watch.mask(R, 0, T)
    meta = {"backend": "numba", "compile_time": comp.compile_time, "cache_hit": comp.cache_hit}
    if state[4] is not None:
        meta["solver_stats"] = {
            k: int(sum(solver_stats(row)[k] for row in state[4])) for k in solver_stats(state[4][0])
        }
    res = results_of(
        comp, watch, R, wall=time.perf_counter() - t_wall, n_steps=min(at.k, N), scalar=False, meta=meta
    )
    if recorder is not None:
        recorder.end(res, at.rows_sent)
    return res


def _chunks(
    comp: NumbaCompiled, state, R, at: _RunState, recorder, progress, chunk_seconds: float, watch
) -> None:
    """The chunk loop: draw noise, run a chunk, check it, send the rows; ``at`` follows along.

    With a recorder the loop runs in a worker thread (the compiled code holds no GIL) while this
    thread sends the previous chunk's rows; chunks then stay below N / ``RECORDING_CHUNKS``.
    """
    N, L = comp.N, comp.L
    T = N // L + 1
    XS, XA, SS, SA, SV = state
    gens = [
        [(np.random.Generator(np.random.PCG64(ss)), cols) for ss, cols in groups]
        for _n, _c, groups in comp.noise_blocks
    ]
    pool = ThreadPoolExecutor(1, thread_name_prefix="blockrun-loop") if recorder is not None else None
    cap = max(64, N // RECORDING_CHUNKS) if recorder is not None else N + 1
    tail = max(64, N // (16 * RECORDING_CHUNKS))
    steps, pending, future = 64, None, None
    try:
        while at.k <= N:
            k, k1 = at.k, min(N + 1, at.k + steps)
            if recorder is not None and k < N + 1 - tail < k1:
                k1 = N + 1 - tail  # a short last chunk: its rows are all that is sent after the loop
            t0 = time.perf_counter()
            NZ = _draw(comp, gens, k1 - k)
            if pool is None:
                _call(comp, k, k1, XS, XA, SS, SA, NZ, R, SV)
            else:
                future = pool.submit(_call, comp, k, k1, XS, XA, SS, SA, NZ, R, SV)
                if pending is not None:  # rows of the previous chunk, while this one runs
                    recorder.write(*pending)
                    at.rows_sent, pending = pending[1], None
                future.result()
                future = None
            spent = time.perf_counter() - t0
            steps = int(
                min(
                    max(64, steps * chunk_seconds / max(spent, 1e-6)),
                    4 * steps + 64,
                    cap,
                    max(64, 2e7 // max(1, comp.plan.n_noise * comp.B)),
                )
            )
            hi = min(T, (min(k1, N) - 1) // L + 1) if k1 <= N else T
            lo = k // L if k else 0
            if SV is not None:
                _solver_stops(comp, SV, watch)
            watch.check(R, lo, hi, k1, lambda: _bad_states(comp, XS, XA))
            watch.mask(R, lo, hi)
            if watch.all_stopped:
                at.k = min(k1, N)
                break
            pending = (at.rows_sent, hi) if recorder is not None else None
            at.k = k1
            if progress is not None:
                progress(min(at.k, N), N)
        if pending is not None:
            recorder.write(*pending)
            at.rows_sent = pending[1]
    finally:
        if future is not None:  # Ctrl-C: the chunk in flight finishes (it cannot stop half way)
            wait([future])
        if pool is not None:
            pool.shutdown(wait=True)
