"""Linearise a diagram at an operating point into a python-control ``StateSpace``.

    blockrun linearize DIAGRAM.yaml --inputs car.zr --outputs car.zs_ddot,car.deflection
                       [--set K=V ...] [--at T] [--step H] [--no-prune] [--json FILE]

An input names either an output port (``road.y``: the signal is replaced everywhere it is read)
or an input port (``car.zr``: only that port reads the input; the rest of the diagram keeps its
own signal). An output names any signal (a subsystem's public name, ``ctrl.u``, works).

How. The diagram is evaluated through its blocks' own ``output``/``derivatives``/``update``
functions in the order of the engine's :class:`~runner.engine.plan.Plan` (noise draws at zero),
and the Jacobians come from central finite differences (no block gives an analytic Jacobian
today):

* a diagram with continuous states only gives a continuous ``StateSpace``: A = df/dx,
  B = df/du, C = dg/dx, D = dg/du of x' = f(x, u), y = g(x, u);
* a diagram with discrete blocks (the Kalman filter) gives a discrete ``StateSpace`` over one
  period T of all its sample times: the map of the engine's step (outputs, discrete updates,
  the Runge-Kutta stages, exactly as the generated loop orders them) applied T / dt times with
  the input held over the period (zero-order hold); y is read at the sample hit.

The operating point is the initial state, or with ``--at T`` the state reached at time T with
the inputs held at their initial values and no noise (e.g. to let a Kalman filter's covariance
settle to its stationary gain). States that the inputs cannot reach or that reach no output
(found from the Jacobians' nonzero pattern) are dropped unless ``prune=False``.

Nonlinear blocks are linearised where they are: Han's fal (ESO, NLSEF) at e = 0 lies in its
linear zone |e| <= delta, so the result is exact for small signals; a saturation at a bound, or
alpha held by lower = upper, has zero slope.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DiagramError

__all__ = ["Linearization", "linearize", "add_subcommand", "run_subcommand"]


@dataclass
class Linearization:
    """The linear model and what its rows and columns are."""

    sys: Any  # control.StateSpace (continuous, or discrete with dt = period); its signal names have "_" for "."
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    x0: np.ndarray
    u0: np.ndarray
    dropped: list[str]
    period: float | None  # None: continuous


class _Layout:
    """The flat state vector: continuous slots, then discrete ones (arrays flattened)."""

    def __init__(self, plan, init: list[Any]):
        self.slots = list(plan.continuous) + list(plan.discrete)
        self.n_cont = len(plan.continuous)
        self.shapes = [np.shape(v) for v in init]
        self.sizes = [int(np.prod(s)) if s else 1 for s in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.n = int(self.offsets[-1])
        self.n_cont_flat = int(self.offsets[self.n_cont])

    def flat(self, values: list[Any]) -> np.ndarray:
        return np.concatenate([np.ravel(np.asarray(v, float)) for v in values]) if values else np.zeros(0)

    def unflat(self, z: np.ndarray) -> list[Any]:
        out = []
        for i, shp in enumerate(self.shapes):
            seg = z[self.offsets[i] : self.offsets[i + 1]]
            out.append(float(seg[0]) if not shp else seg.reshape(shp).copy())
        return out

    def names(self) -> list[str]:
        out = []
        for s, shp, size in zip(self.slots, self.shapes, self.sizes):
            base = f"{s.block}.{s.state}"
            out += [base] if not shp else [f"{base}[{','.join(map(str, ix))}]" for ix in np.ndindex(shp)]
        return out


class _Evaluator:
    """The diagram's functions at a given state and input, in the plan's order (noise = 0)."""

    def __init__(self, system, inputs: list[str], outputs: list[str]):
        from .engine.plan import plan_system
        from .engine.values import bind_values
        from .solvers import get_solver

        self.system = system
        self.plan = plan_system(system, log=[])
        values = bind_values(system, self.plan, scalar=True)
        self.p = values.namespaces
        self.layout = _Layout(self.plan, values.state_init)
        self.z_init = self.layout.flat(values.state_init)
        self.tableau = get_solver(system.sim.solver)
        self.h = system.sim.dt
        self.slot_of = {}  # block -> (continuous indices, discrete indices) into the slot list
        for i, s in enumerate(self.layout.slots):
            c, d = self.slot_of.setdefault(s.block, ([], []))
            (c if i < self.layout.n_cont else d).append(i)
        self.in_signal, self.in_port = self._resolve_inputs(inputs)
        self.out_ports = [self._output_port(o, "--outputs") for o in outputs]
        self.periods = dict(self.plan.periods)

    # -- names ------------------------------------------------------------------------------
    def _output_port(self, name: str, flag: str) -> tuple[str, str]:
        sysm = self.system
        internal = sysm.resolve(name)
        blk, _, port = internal.rpartition(".")
        if blk in sysm.blocks and sysm.blocks[blk].port(port) in sysm.blocks[blk].outputs:
            return blk, port
        raise DiagramError(
            f"{flag}: {name!r} is no output of the diagram",
            file="<command line>",
            suggestion="name a block.port (blockrun graph DIAGRAM lists them)",
        )

    def _resolve_inputs(self, inputs: list[str]):
        sig, port = {}, {}
        for j, name in enumerate(inputs):
            internal = self.system.resolve(name)
            blk, _, p = internal.rpartition(".")
            b = self.system.blocks.get(blk)
            if b is not None and b.port(p) is not None and b.port(p) in b.inputs:
                port[(blk, p)] = j
            else:
                sig[self._output_port(name, "--inputs")] = j
        return sig, port

    # -- one pass ---------------------------------------------------------------------------
    def _x(self, block: str, states: list[Any]) -> tuple:
        c, d = self.slot_of.get(block, ([], []))
        return tuple(states[i] for i in c + d)

    def _u(self, block: str, sig: dict, u: np.ndarray) -> tuple:
        b = self.system.blocks[block]
        out = []
        for q in b.inputs:
            j = self.in_port.get((block, q.name))
            # a port its block does not read yet holds the value of the last pass (0 at the start),
            # as the loop's local does
            out.append(float(u[j]) if j is not None else sig.get(self.plan.drivers[(block, q.name)], 0.0))
        return tuple(out)

    def _call(self, kind: str, block: str, t: float, states, sig, u):
        b = self.system.blocks[block]
        args = (t, self._x(block, states), self._u(block, sig, u), self.p[block])
        if kind == "D":
            return b.derivatives(*args)
        noise = (0.0,) * len(b.noise)
        fn = b.output if kind == "F" else b.update
        return fn(*args, noise) if b.noise else fn(*args)

    def outputs(self, t: float, states, u, sig: dict, k: int | None, stage_only: bool = False) -> None:
        """Every unit's outputs into ``sig``; discrete ones only at their hits (k None: always)."""
        for unit in self.plan.units:
            per = self.periods.get(unit.block)
            if per is not None and (stage_only or (k is not None and k % per)):
                continue
            vals = self._call("F", unit.block, t, states, sig, u)
            names = self.system.blocks[unit.block].output_names()
            for o in unit.outputs:
                port = (unit.block, o)
                j = self.in_signal.get(port)
                sig[port] = float(u[j]) if j is not None else vals[names.index(o)]

    def derivatives(self, t: float, states, u, sig) -> list[float]:
        out = [0.0] * self.layout.n_cont
        for block, (c, _) in self.slot_of.items():
            if c:
                for i, v in zip(c, self._call("D", block, t, states, sig, u)):
                    out[i] = float(v)
        return out

    # -- the two maps -------------------------------------------------------------------------
    def f_and_g(self, z: np.ndarray, u: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        states = self.layout.unflat(z)
        sig: dict = {}
        self.outputs(t, states, u, sig, None)
        f = np.array(self.derivatives(t, states, u, sig), float)
        return f, self._read(sig)

    def _read(self, sig) -> np.ndarray:
        return np.array([float(np.asarray(sig[p])) for p in self.out_ports], float)

    def step(self, states: list[Any], u, k: int, sig: dict) -> list[Any]:
        """One runner step from step k, as the generated loop does it (outputs, updates, stages)."""
        t, h, tab, nc = k * self.h, self.h, self.tableau, self.layout.n_cont
        self.outputs(t, states, u, sig, k)
        self.y_stage0 = self._read(sig)  # the outputs of the step, as the loop records them
        new = list(states)
        for block, (_, d) in self.slot_of.items():
            if d and not k % self.periods[block]:
                for i, v in zip(d, self._call("U", block, t, states, sig, u)):
                    new[i] = v
        x = np.array(states[:nc], float)
        slopes = [np.array(self.derivatives(t, states, u, sig), float)]
        for s in range(1, tab.stages):
            y = x + h * sum(tab.a[s][j] * slopes[j] for j in range(s))
            st = [float(v) for v in y] + list(states[nc:])
            self.outputs(t + tab.c[s] * h, st, u, sig, None, stage_only=True)
            slopes.append(np.array(self.derivatives(t + tab.c[s] * h, st, u, sig), float))
        x = x + h * sum(tab.b[j] * slopes[j] for j in range(tab.stages))
        new[:nc] = [float(v) for v in x]
        return new

    def period_steps(self) -> int:
        n = 1
        for p in self.periods.values():
            n = n * p // math.gcd(n, p)
        return n

    def hybrid_map(self, z: np.ndarray, u: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """(state after one period from step k0, outputs at the hit k0)."""
        states = self.layout.unflat(z)
        y = None
        sig: dict = {}  # held outputs of discrete blocks persist between steps
        for k in range(k0, k0 + self.period_steps()):
            states = self.step(states, u, k, sig)
            if y is None:
                y = self.y_stage0
        return self.layout.flat(states), y

    def initial_inputs(self) -> np.ndarray:
        """The inputs' values at t = 0 without any override (the operating point's inputs)."""
        n = len(self.in_signal) + len(self.in_port)
        saved = (self.in_signal, self.in_port)
        self.in_signal, self.in_port = {}, {}
        sig: dict = {}
        self.outputs(0.0, self.layout.unflat(self.z_init), np.zeros(0), sig, 0)
        self.in_signal, self.in_port = saved
        u0 = np.zeros(n)
        for p, j in self.in_signal.items():
            u0[j] = float(sig[p])
        for (blk, q), j in self.in_port.items():
            u0[j] = float(sig[self.plan.drivers[(blk, q)]])
        return u0


def _jacobians(fun, z0, u0, step):
    """Central differences of ``fun(z, u) -> (a, b)`` in z and u: (da/dz, da/du, db/dz, db/du)."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a perturbed covariance may leave the PSD cone
        return _central(fun, z0, u0, step)


def _central(fun, z0, u0, step):
    a0, b0 = fun(z0, u0)
    Az, Au = np.zeros((a0.size, z0.size)), np.zeros((a0.size, u0.size))
    Bz, Bu = np.zeros((b0.size, z0.size)), np.zeros((b0.size, u0.size))
    for vec, (Ja, Jb) in ((z0, (Az, Bz)), (u0, (Au, Bu))):
        for i in range(vec.size):
            hstep = step * max(1.0, abs(vec[i]))
            plus, minus = vec.copy(), vec.copy()
            plus[i] += hstep
            minus[i] -= hstep
            if vec is z0:
                (ap, bp), (am, bm) = fun(plus, u0), fun(minus, u0)
            else:
                (ap, bp), (am, bm) = fun(z0, plus), fun(z0, minus)
            Ja[:, i] = (ap - am) / (2 * hstep)
            Jb[:, i] = (bp - bm) / (2 * hstep)
    return Az, Au, Bz, Bu


def _keep(A, B, C) -> np.ndarray:
    """States reachable from the inputs AND reaching an output, from the nonzero pattern."""
    n = A.shape[0]
    nz = A != 0.0
    reach = B.any(axis=1).copy() if B.size else np.zeros(n, bool)
    obs = C.any(axis=0).copy() if C.size else np.zeros(n, bool)
    for _ in range(n):
        reach_new = reach | nz[:, reach].any(axis=1)
        obs_new = obs | nz[obs, :].any(axis=0)
        if (reach_new == reach).all() and (obs_new == obs).all():
            break
        reach, obs = reach_new, obs_new
    return reach & obs


def _settle(ev: _Evaluator, u0: np.ndarray, at: float) -> tuple[np.ndarray, int]:
    """The state at ``at`` (rounded to a period) with the inputs held at ``u0``, no noise."""
    n_per = ev.period_steps() if ev.periods else 1
    k_end = int(round(at / ev.h / n_per)) * n_per
    states = ev.layout.unflat(ev.z_init)
    sig: dict = {}
    for k in range(k_end):
        states = ev.step(states, u0, k, sig)
    return ev.layout.flat(states), k_end


def linearize(
    system, inputs: list[str], outputs: list[str], *, at: float = 0.0, step: float = 1e-6, prune: bool = True
) -> Linearization:
    """Linearise ``system`` (one scenario, no sweep) from ``inputs`` to ``outputs``; see the module doc."""
    import control

    if system.batch != 1:
        raise DiagramError(
            "linearize takes one scenario: the diagram has a sweep",
            file=system.file or "<diagram>",
            suggestion="remove sweep: (use --set for one variant)",
        )
    moving = [n for n, b in system.blocks.items() if not type(b).time_invariant_state]
    if moving:
        raise DiagramError(
            f"linearize cannot linearise {', '.join(moving)} ({system.blocks[moving[0]].type_name}): "
            "its state is a ring buffer indexed by the step, so no time-invariant map describes it",
            file=system.file or "<diagram>",
            suggestion="replace the delay by a Pade approximation (a transfer_function) to linearise",
        )
    hybrid = [n for n, b in system.blocks.items() if b.events]
    if hybrid:
        raise DiagramError(
            f"linearize cannot linearise {', '.join(hybrid)} ({system.blocks[hybrid[0]].type_name}): it "
            "declares events (modes that switch at zero crossings), and a linear model holds no switching",
            file=system.file or "<diagram>",
            suggestion="linearise the diagram with the block's events off (e.g. tyre_contact: false)",
        )
    ev = _Evaluator(system, inputs, outputs)
    u0 = ev.initial_inputs()
    z0, k0 = _settle(ev, u0, at) if at > 0 else (ev.z_init.copy(), 0)
    names = ev.layout.names()
    if ev.periods:
        A, B, C, D = _jacobians(lambda z, u: ev.hybrid_map(z, u, k0), z0, u0, step)
        period = ev.period_steps() * ev.h
    else:
        A, B, C, D = _jacobians(lambda z, u: ev.f_and_g(z, u, k0 * ev.h), z0, u0, step)
        period = None
    keep = _keep(A, B, C) if prune else np.ones(len(names), bool)
    idx = np.flatnonzero(keep)
    A, B, C = A[np.ix_(idx, idx)], B[idx], C[:, idx]
    clean = lambda names_: [
        n.replace(".", "_").replace("[", "_").replace("]", "").replace(",", "_") for n in names_
    ]  # noqa: E731
    ss = control.ss(
        A,
        B,
        C,
        D,
        period if period is not None else 0,
        inputs=clean(inputs),
        outputs=clean(outputs),
        states=clean([names[i] for i in idx]),
    )
    dropped = [names[i] for i in np.flatnonzero(~keep)]
    return Linearization(
        ss, [names[i] for i in idx], list(inputs), list(outputs), z0[idx], u0, dropped, period
    )


# -- the command ----------------------------------------------------------------------------------
def add_subcommand(subparsers):
    p = subparsers.add_parser(
        "linearize", help="linearise a diagram at its operating point (python-control StateSpace)"
    )
    p.add_argument("diagram", help="the diagram YAML file")
    p.add_argument(
        "--inputs", required=True, help="comma-separated signals (block.port outputs) or input ports"
    )
    p.add_argument("--outputs", required=True, help="comma-separated signals")
    p.add_argument(
        "--set", action="append", default=[], metavar="BLOCK.PARAM=VALUE", help="override a parameter"
    )
    p.add_argument("--dt", type=float, help="step [s] (the hybrid map's step)")
    p.add_argument(
        "--at",
        type=float,
        default=0.0,
        metavar="T",
        help="linearise at the state reached at T [s] (inputs held, no noise)",
    )
    p.add_argument(
        "--step",
        type=float,
        default=1e-6,
        metavar="H",
        help="finite-difference step (relative to max(1, |x|))",
    )
    p.add_argument(
        "--no-prune", action="store_true", help="keep states the inputs cannot reach or that reach no output"
    )
    p.add_argument("--json", metavar="FILE", help="write A, B, C, D and the names as JSON")
    p.add_argument(
        "--blocks", action="append", default=[], metavar="MODULE", help="import block types (repeatable)"
    )
    return p


def _print(lin: Linearization) -> None:
    kind = "continuous" if lin.period is None else f"discrete, dt = {lin.period:g} s (zero-order hold)"
    print(
        f"linear model: {len(lin.states)} states, {len(lin.inputs)} inputs, {len(lin.outputs)} outputs ({kind})"
    )
    print("states: " + ", ".join(lin.states))
    if lin.dropped:
        print(
            f"dropped ({len(lin.dropped)}, unreachable from the inputs or unseen at the outputs): "
            + ", ".join(lin.dropped)
        )
    np.set_printoptions(linewidth=140, precision=5, suppress=False)
    for name in "ABCD":
        print(f"{name} =\n{np.asarray(getattr(lin.sys, name))}")
    poles = lin.sys.poles()
    if lin.period is not None:
        poles = np.log(poles.astype(complex)) / lin.period
    print(
        "poles (1/s): "
        + ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in sorted(poles, key=lambda q: abs(q)))
    )


def run_subcommand(args) -> int:
    import json

    from .api import load
    from .cli import _parse_sets

    if args.step <= 0 or args.at < 0:
        raise DiagramError(
            "--step must be > 0 and --at >= 0", file="<command line>", suggestion="e.g. --step 1e-6"
        )
    system = load(args.diagram, sets=_parse_sets(args.set), dt=args.dt)
    split = lambda s: [x.strip() for x in s.split(",") if x.strip()]  # noqa: E731
    lin = linearize(
        system, split(args.inputs), split(args.outputs), at=args.at, step=args.step, prune=not args.no_prune
    )
    from .outdir import atomic_path, stdout_failed
    from .yamlio import printable

    try:
        _print(lin)
        sys.stdout.flush()
    except OSError as e:  # > /dev/full, a closed pipe: one line, no traceback at exit
        print(f"error: {stdout_failed(e)}", file=sys.stderr)
        return 1
    if args.json:
        data = {k: np.asarray(getattr(lin.sys, k)).tolist() for k in "ABCD"}
        data |= {
            "states": lin.states,
            "inputs": lin.inputs,
            "outputs": lin.outputs,
            "dt": lin.period,
            "dropped": lin.dropped,
        }
        text = json.dumps(data, indent=1)
        try:
            target = Path(args.json)
            if target.exists() and not target.is_file():  # /dev/full, a fifo: written in place
                with open(target, "w", encoding="utf-8") as f:
                    f.write(text)
            else:  # a regular file: whole or not at all
                with atomic_path(target) as tmp:
                    tmp.write_text(text, encoding="utf-8")
        except OSError as e:
            raise DiagramError(
                f"--json {printable(args.json)}: cannot be written ({printable(e.strerror or e)})",
                file="<command line>",
                suggestion="give another file",
            ) from None
        print(f"  {args.json}", file=sys.stderr)
    return 0
