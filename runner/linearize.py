"""Linearise a diagram at an operating point into a python-control ``StateSpace``.

    blockrun linearize DIAGRAM.yaml --inputs car.zr --outputs car.zs_ddot,car.deflection
                       [--set K=V ...] [--at T] [--step H] [--no-prune] [--json FILE]

An input names either an output port (``road.y``: the signal is replaced everywhere it is read)
or an input port (``car.zr``: only that port reads the input; the rest of the diagram keeps its
own signal). An output names any signal (a subsystem's public name, ``ctrl.u``, works).

How. The diagram is evaluated by the engine's own step: :mod:`runner.engine.step` writes it
here as for a run (the same units in the same order, the same Runge-Kutta stages, noise draws at
zero), with the inputs written in place of the signals they replace. The Jacobians come from
central finite differences (no block gives an analytic Jacobian today):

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

from .engine.emit import _Writer as _EmitWriter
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
    """The diagram's step and its derivatives at a given state and input (noise = 0).

    The step is the engine's own: :mod:`runner.engine.step` writes it here as it writes the
    loop of a run (outputs, discrete updates, the fixed Runge-Kutta stages, commits), into two
    Python functions of the state, the held signals and the inputs (:class:`_Writer`): ``_step``
    (one runner step from step k, returning the recorded outputs of the step) and ``_fg`` (every
    unit's outputs at t, then the derivatives). The inputs replace signals in that source: an
    output port's signal wherever it is read, or what one input port reads.
    """

    def __init__(self, system, inputs: list[str], outputs: list[str]):
        from .engine.compile import _bindings
        from .engine.plan import plan_system
        from .engine.values import bind_values
        from .solvers import get_solver

        self.system = system
        self.plan = plan_system(system, log=[])
        values = bind_values(system, self.plan, scalar=True)
        self.layout = _Layout(self.plan, values.state_init)
        self.z_init = self.layout.flat(values.state_init)
        self.tableau = get_solver(system.sim.solver)
        self.h = system.sim.dt
        self.in_signal, self.in_port = self._resolve_inputs(inputs)
        self.out_ports = [self._output_port(o, "--outputs") for o in outputs]
        self.periods = dict(self.plan.periods)
        if self.periods and self.tableau.adaptive:
            raise DiagramError(
                f"linearize takes a sampled diagram's step at the fixed dt: solver {self.tableau.name} is adaptive",
                file=system.file or "<diagram>",
                suggestion="--set sim.solver=rk4",
            )
        self.signal_init = list(values.signal_init)
        self.bindings = _bindings(self.plan, system, values)
        self._step_fn, self._fg_fn = self._compiled()

    def _compiled(self):
        """``_step`` and ``_fg`` of :meth:`_source`, bound to the diagram's functions and numbers."""
        glb = {"math": math, "np": np, "_E": ()}
        glb.update({f"_G_{k}": v for k, v in self.bindings.items()})
        exec(compile(self._source(), "<blockrun:linearize>", "exec"), glb)  # noqa: S102 - our own source
        return glb["_step"], glb["_fg"]

    def _source(self) -> str:
        from .engine.emit import binding_names

        w = _Writer(self.plan, self.system, self.tableau, self.in_signal, self.in_port, self.out_ports)
        w.functions(binding_names(self.plan, self.system))
        return "\n".join(w.lines) + "\n"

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

    # -- the two maps -------------------------------------------------------------------------
    def _S(self, states: list[Any], held: list[Any] | None) -> list[Any]:
        return list(states) + list(held if held is not None else self.signal_init)

    def f_and_g(self, z: np.ndarray, u: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        S = self._S(self.layout.unflat(z), None)
        f, y = self._fg_fn(t, S, tuple(float(v) for v in u))
        return np.array(f, float), np.array([float(np.asarray(v)) for v in y], float)

    def step(
        self, states: list[Any], u, k: int, held: list[Any] | None
    ) -> tuple[list[Any], list[Any], np.ndarray]:
        """One runner step from step k: (states after it, the held signals, the step's outputs)."""
        S = self._S(states, held)
        y = self._step_fn(k, S, tuple(float(v) for v in u))
        n = len(states)
        return S[:n], S[n:], np.array([float(np.asarray(v)) for v in y], float)

    def period_steps(self) -> int:
        n = 1
        for p in self.periods.values():
            n = n * p // math.gcd(n, p)
        return n

    def hybrid_map(self, z: np.ndarray, u: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
        """(state after one period from step k0, outputs at the hit k0)."""
        states, held, y = self.layout.unflat(z), None, None
        for k in range(k0, k0 + self.period_steps()):  # held outputs of discrete blocks persist
            states, held, yk = self.step(states, u, k, held)
            y = yk if y is None else y
        return self.layout.flat(states), y

    def initial_inputs(self) -> np.ndarray:
        """The inputs' values at t = 0 without any override (the operating point's inputs)."""
        plain = _Evaluator.__new__(_Evaluator)
        plain.__dict__.update(self.__dict__)
        ports = list(self.in_signal) + [self.plan.drivers[p] for p in self.in_port]
        plain.in_signal, plain.in_port, plain.out_ports = {}, {}, ports
        _, fg = plain._compiled()
        _, y = fg(0.0, self._S(self.layout.unflat(self.z_init), None), ())
        u0 = np.zeros(len(self.in_signal) + len(self.in_port))
        for p, j in self.in_signal.items():
            u0[j] = float(y[ports.index(p)])
        for q, j in self.in_port.items():
            u0[j] = float(y[ports.index(self.plan.drivers[q])])
        return u0


class _Writer(_EmitWriter):
    """The engine's loop writer, with the inputs of a linearisation written into the step."""

    def __init__(self, plan, system, tableau, in_signal, in_port, out_ports):
        super().__init__(plan, system, tableau)
        self.in_signal, self.in_port, self.out_ports = in_signal, in_port, out_ports
        self.always = False  # every unit's outputs, at every step (the derivatives' pass)

    def _u(self, n: str) -> str:
        b = self.system.blocks[n]
        items = []
        for q in b.inputs:
            j = self.in_port.get((n, q.name))
            items.append(f"U[{j:d}]" if j is not None else self.plan.signals[self.plan.drivers[(n, q.name)]])
        return self._tuple(items)

    def unit(self, u, stage: int, tvar: str, ind: str) -> None:
        super().unit(u, stage, tvar, ind)
        for o in u.outputs:
            j = self.in_signal.get((u.block, o))
            if j is not None:  # the input replaces this signal wherever it is read
                self.emit(f"{ind}{self.plan.signals[(u.block, o)]} = U[{j:d}]")

    def noise(self, ind: str) -> None:
        for n in self.plan.blocks:
            b = self.system.blocks[n]
            if b.noise:
                self.emit(f"{ind}w{self.plan.index(n)} = (" + "0.0, " * len(b.noise) + ")")

    def hit(self, n: str) -> str | None:
        return None if self.always else super().hit(n)

    def _outputs_tuple(self) -> str:
        return self._tuple([self.plan.signals[p] for p in self.out_ports])

    def functions(self, bindings: list[str]) -> None:
        """``_step(k, S, U)`` and ``_fg(t, S, U)``; S holds the states, then the signals."""
        from .engine.step import write_commits, write_continuous, write_outputs, write_updates

        for signature in ("_step(k, S, U)", "_fg(t, S, U)"):
            self.emit(f"def {signature}:")
            if self.unpack:
                self.emit(f"    {self.unpack}, = S")
            for key in bindings:
                self.emit(f"    {key} = _G_{key}")
            if signature.startswith("_step"):
                self.emit(f"    t = k * {self.h!r}")
                write_outputs(self, self.lp, "    ")
                self.emit(f"    Y = {self._outputs_tuple()}")
                write_updates(self, self.lp, "    ")
                write_continuous(self, self.lp, "    ")
                write_commits(self, self.lp, "    ")
                self.save_state("    ")
                self.emit("    return Y")
            else:
                self.always = True
                write_outputs(self, self.lp, "    ")
                self.always = False
                slopes = []
                for n in self.lp.cont_blocks:
                    names = [f"k0_{v}" for v in self.lp.cont[n]]
                    self.call("D", n, 0, "t", names, "    ", note="derivatives of ")
                    slopes += names
                self.save_state("    ")
                self.emit(f"    return {self._tuple(slopes)}, {self._outputs_tuple()}")
            self.emit("")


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
    states, held = ev.layout.unflat(ev.z_init), None
    for k in range(k_end):
        states, held, _ = ev.step(states, u0, k, held)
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
