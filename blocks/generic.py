"""Generic blocks: sources, static maths, integrator, saturation, mux/demux, linear systems.

These carry no units (``unit=None`` ports accept any signal), like Simulink's library blocks.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Annotated, Any

import numpy as np
from pydantic import Field, field_validator, model_validator

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register
from runner.strict import check_matrix

_Y = (Port("y"),)
_U = (Port("u"),)


@register("constant")
class Constant(Block):
    """y = value."""

    class Params(BlockParams):
        value: float = param(0.0, "-", "the output value")

    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.value,)


@register("step")
class Step(Block):
    """y = before for t < t0, after for t >= t0."""

    class Params(BlockParams):
        t0: float = param(0.0, "s", "switching time", ge=0)
        before: float = param(0.0, "-", "value before t0")
        after: float = param(1.0, "-", "value from t0 on")

    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.where(t >= p.t0, p.after, p.before),)  # t0 swept: one time per variant


@register("sine")
class Sine(Block):
    """y = offset + amplitude sin(2 pi frequency_hz t + phase)."""

    class Params(BlockParams):
        amplitude: float = param(1.0, "-", "amplitude")
        frequency_hz: float = param(1.0, "Hz", "frequency", ge=0)
        phase: float = param(0.0, "rad", "phase at t = 0")
        offset: float = param(0.0, "-", "offset")

    outputs = _Y

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["w"] = 2.0 * np.pi * params.frequency_hz
        return d

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.offset + p.amplitude * ops.sin(p.w * t + p.phase),)


@register("clock")
class Clock(Block):
    """t: the simulation time."""

    outputs = (Port("t", unit="s"),)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (t,)


@register("gain")
class Gain(Block):
    """y = k u."""

    class Params(BlockParams):
        k: float = param(1.0, "-", "gain")

    inputs = _U
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.k * u[0],)


@register("sum")
class Sum(Block):
    """y = s1 u1 + s2 u2 + ... with signs from ``signs`` (e.g. "+-+": u1 - u2 + u3)."""

    class Params(BlockParams):
        signs: str = param("++", "-", "one '+' or '-' per input; the number of inputs", min_length=1)

        @field_validator(
            "signs",
            mode="before",
            json_schema_input_type=Annotated[str, Field(min_length=1, pattern=r"^[+-]+$")],
        )
        @classmethod
        def _signs(cls, v: Any) -> Any:
            if isinstance(v, str) and set(v) - {"+", "-"}:
                raise ValueError("signs must contain only '+' and '-'")
            return v

    outputs = _Y
    structural = ("signs",)  # one input per sign

    def configure(self, params: BlockParams) -> None:
        self.inputs = tuple(Port(f"u{i + 1}") for i in range(len(params.signs)))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "c": tuple(1.0 if s == "+" else -1.0 for s in params.signs),
            "plus": tuple(s == "+" for s in params.signs),
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        y = u[0] if p.plus[0] else -u[0]
        for ui, plus in zip(u[1:], p.plus[1:]):
            y = y + ui if plus else y - ui
        return (y,)


@register("product")
class Product(Block):
    """y = u1 u2."""

    inputs = (Port("u1"), Port("u2"))
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (u[0] * u[1],)


@register("integrator")
class Integrator(Block):
    """y = x, x' = u, x(0) = x0."""

    class Params(BlockParams):
        x0: float = param(0.0, "-", "initial value")

    inputs = _U
    outputs = _Y
    states = ("x",)
    feedthrough = {}
    state_outputs = {"y": "x"}

    def initial_state(self, p: SimpleNamespace) -> Signals:
        return (p.x0,)

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (u[0],)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0],)


@register("saturation")
class Saturation(Block):
    """y = min(max(u, lower), upper)."""

    class Params(BlockParams):
        lower: float = param(0.0, "-", "lower limit (-.inf: none)", allow_nonfinite=True)
        upper: float = param(1.0, "-", "upper limit (.inf: none)", allow_nonfinite=True)

        @model_validator(mode="after")
        def _order(self):
            if self.lower > self.upper:
                raise ValueError(f"lower ({self.lower}) must not exceed upper ({self.upper})")
            return self

    inputs = _U
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.clip(u[0], p.lower, p.upper),)


@register("mux")
class Mux(Block):
    """y = (u1, ..., uN): N scalars into one signal of width N."""

    class Params(BlockParams):
        n: int = param(2, "-", "number of inputs", ge=1, le=1024)

    structural = ("n",)

    def configure(self, params: BlockParams) -> None:
        self.inputs = tuple(Port(f"u{i + 1}") for i in range(params.n))
        self.outputs = (Port("y", width=params.n),)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.stack(u),)


@register("demux")
class Demux(Block):
    """(y1, ..., yN) = u: one signal of width N into N scalars."""

    class Params(BlockParams):
        n: int = param(2, "-", "width of the input", ge=1, le=1024)

    structural = ("n",)

    def configure(self, params: BlockParams) -> None:
        self.inputs = (Port("u", width=params.n),)
        self.outputs = tuple(Port(f"y{i + 1}") for i in range(params.n))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {"index": tuple(range(params.n))}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return ops.unstack(u[0], p.index)  # plain floats on the scalar path


def _matrix(v: Any, name: str) -> np.ndarray:
    if isinstance(v, (list, tuple)) and v and all(isinstance(r, (list, tuple)) for r in v):
        check_matrix(v, name)  # ragged rows: a message in our words, not numpy's
    a = np.atleast_2d(np.asarray(v, dtype=float))
    if a.ndim != 2:
        raise ValueError(f"{name} must be a matrix (a list of rows)")
    return a


class _Linear(Block):
    """Shared by state_space and transfer_function: x' = A x + B u, y = C x + D u.

    ``u`` has width m (the columns of B), ``y`` width p (the rows of C). With p > 1 the block also
    has scalar outputs ``y1..yp``, each reading ``u`` directly only if its row of D is non-zero.
    """

    def _abcd(self, params) -> tuple[np.ndarray, ...]:  # pragma: no cover - overridden
        raise NotImplementedError

    def configure(self, params: BlockParams) -> None:
        A, B, C, D = self._abcd(params)
        m, q = B.shape[1], C.shape[0]
        self.states = tuple(f"x{i + 1}" for i in range(A.shape[0]))
        self.inputs = (Port("u", width=m),)
        self.outputs = (Port("y", width=q),) + (tuple(Port(f"y{i + 1}") for i in range(q)) if q > 1 else ())
        ft = {"y": ("u",)} if np.any(D != 0) else {}
        if q > 1:
            ft.update({f"y{i + 1}": ("u",) for i in range(q) if np.any(D[i] != 0)})
        self.feedthrough = ft

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        A, B, C, D = self._abcd(params)
        x0 = getattr(params, "x0", None)
        n, m, q = A.shape[0], B.shape[1], C.shape[0]
        return {
            "AB": tuple(tuple(float(v) for v in row) for row in np.hstack([A, B])),  # rows of [A B]
            "CD": tuple(tuple(float(v) for v in row) for row in np.hstack([C, D])),  # rows of [C D]
            "zeros_n": (0.0,) * n,
            "zeros_q": (0.0,) * q,
            "u_index": tuple(range(m)),
            "x0": None if x0 is None else tuple(float(v) for v in x0),
        }

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xu = x + ops.unstack(u[0], p.u_index)
        return ops.linear_map(p.AB, xu, p.zeros_n, 0.0, 1.0)  # A x + B u, row by row

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xu = x + ops.unstack(u[0], p.u_index)
        return linear_outputs(ops.linear_map(p.CD, xu, p.zeros_q, 0.0, 1.0))  # C x + D u


def linear_outputs(ys: tuple) -> tuple:
    """The outputs of a linear block from its rows ``ys``: ``(y,)``, or ``(y, y1, ..., yp)`` when p > 1."""
    if len(ys) == 1:
        return (ys[0],)
    return (ops.stack(ys),) + ys


@register("state_space")
class StateSpace(_Linear):
    """x' = A x + B u, y = C x + D u; each output reads u directly only where its row of D is non-zero.

    ``u`` has width m and ``y`` width p (scalar when 1); with p > 1 the rows are also the scalar
    outputs ``y1..yp``, so a loop may close through a row whose D is zero.

    .. code-block:: yaml

        car: {type: state_space, params: {A: [[0, 1], [-4, -0.4]], B: [[0], [1]], C: [[1, 0]]}}
    """

    structural = ("A", "B", "C", "D")  # dimensions and feedthrough follow from them

    class Params(BlockParams):
        A: list[list[float]] = param(..., "-", "state matrix (n x n)")
        B: list[list[float]] = param(..., "-", "input matrix (n x m)")
        C: list[list[float]] = param(..., "-", "output matrix (p x n)")
        D: list[list[float]] | None = param(None, "-", "feedthrough matrix (p x m; default zeros)")
        x0: list[float] | None = param(None, "-", "initial state (default zeros)")

        @model_validator(mode="after")
        def _dims(self):
            A, B, C = (_matrix(m, k) for m, k in ((self.A, "A"), (self.B, "B"), (self.C, "C")))
            n = A.shape[0]
            if A.shape != (n, n):
                raise ValueError(f"A must be square, got {A.shape[0]}x{A.shape[1]}")
            if B.shape[0] != n:
                raise ValueError(f"B must have {n} rows (one per state), got {B.shape[0]}")
            if C.shape[1] != n:
                raise ValueError(f"C must have {n} columns (one per state), got {C.shape[1]}")
            if self.D is not None and _matrix(self.D, "D").shape != (C.shape[0], B.shape[1]):
                D = _matrix(self.D, "D")
                raise ValueError(f"D must be {C.shape[0]}x{B.shape[1]}, got {D.shape[0]}x{D.shape[1]}")
            if self.x0 is not None and len(self.x0) != n:
                raise ValueError(f"x0 must have {n} entries")
            return self

    def _abcd(self, params: BlockParams) -> tuple[np.ndarray, ...]:
        A, B, C = (_matrix(m, k) for m, k in ((params.A, "A"), (params.B, "B"), (params.C, "C")))
        D = _matrix(params.D, "D") if params.D is not None else np.zeros((C.shape[0], B.shape[1]))
        return A, B, C, D

    def initial_state(self, p: SimpleNamespace) -> Signals:
        return tuple(p.x0) if p.x0 is not None else (0.0,) * len(self.states)


@register("transfer_function")
class TransferFunction(_Linear):
    """Y(s)/U(s) = num(s) / den(s) (SISO, proper), realised in controllable canonical form.

    .. code-block:: yaml

        plant: {type: transfer_function, params: {num: [1.0], den: [1.0, 2.0, 1.0]}}
    """

    structural = ("num", "den")  # the order and the feedthrough follow from them

    class Params(BlockParams):
        num: list[float] = param(..., "-", "numerator coefficients, highest power first", min_length=1)
        den: list[float] = param(..., "-", "denominator coefficients, highest power first", min_length=1)

        @model_validator(mode="after")
        def _proper(self):
            den = np.trim_zeros(np.asarray(self.den, float), "f")
            num = np.trim_zeros(np.asarray(self.num, float), "f")
            if den.size == 0:
                raise ValueError("den must not be all zeros")
            if num.size > den.size:
                raise ValueError("the transfer function must be proper (len(num) <= len(den))")
            with np.errstate(all="ignore"):
                ok = np.all(np.isfinite(num / den[0])) and np.all(np.isfinite(den / den[0]))
            if not ok:
                raise ValueError("the coefficients divided by den[0] must be finite")
            return self

    def _abcd(self, params: BlockParams) -> tuple[np.ndarray, ...]:
        den = np.trim_zeros(np.asarray(params.den, float), "f")
        num = np.trim_zeros(np.asarray(params.num, float), "f")
        if den.size == 1:  # a pure gain
            return (
                np.zeros((0, 0)),
                np.zeros((0, 1)),
                np.zeros((1, 0)),
                np.array([[num[0] / den[0] if num.size else 0.0]]),
            )
        from scipy import signal  # here, not at import: scipy.signal takes 0.6 s to import

        A, B, C, D = signal.tf2ss(num if num.size else [0.0], den)
        return A, B, C, D


@register("zero_order_hold")
class ZeroOrderHold(Block):
    """y(t) = u(t_k) for t_k <= t < t_k + Ts: samples its input at each hit and holds it."""

    class Params(BlockParams):
        sample_time: float = param(0.01, "s", "sampling period Ts (a multiple of dt)", gt=0)

    structural = ("sample_time",)

    inputs = _U
    outputs = _Y

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (u[0],)


@register("unit_delay")
class UnitDelay(Block):
    """y[k] = u[k-1]: one sample of delay (x[k+1] = u[k], y[k] = x[k]); breaks algebraic loops."""

    class Params(BlockParams):
        sample_time: float = param(0.01, "s", "sampling period Ts (a multiple of dt)", gt=0)
        x0: float = param(0.0, "-", "output before the first sample")

    structural = ("sample_time",)

    inputs = _U
    outputs = _Y
    discrete_states = ("x",)
    feedthrough = {}

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (p.x0,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0],)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (u[0],)
