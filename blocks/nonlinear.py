"""Static and discrete nonlinearities: rate limiter, dead zone, quantizer, relay, abs, min, max,
a unary math function chosen by name, and Simulink's three-input switch.

Every block runs on Python floats (one scenario), on batch arrays and compiled by numba through
the same functions. Where ``runner.ops`` has no function (log, tan, rounding), a helper here
takes the float branch for a float (plain ``math``, with numpy's answers at the domain edges:
NaN or an infinity, never an exception) and numpy for an array; compiled code, where every
signal is a float, keeps only the float branch (numba prunes an ``isinstance`` test on types).
"""

from __future__ import annotations

import math
import typing
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from runner import ops
from runner.block import EVERY_STEP, Block, BlockParams, Event, Port, Signals, param, register

__all__ = [
    "RateLimiter",
    "DeadZone",
    "Quantizer",
    "Relay",
    "Abs",
    "Min",
    "Max",
    "Math",
    "Switch",
    "MATH_FUNCTIONS",
    "round_half_away",
]

_U = (Port("u"),)
_Y = (Port("y"),)


# -- helpers: a float branch (also what numba compiles) and an array branch ---------------------
def round_half_away(v):
    """v rounded to the nearest integer, halves away from zero (MATLAB's and Simulink's round).

    ``floor(|v|)`` plus one when the remainder ``|v| - floor(|v|)`` (exact in binary) is at least
    1/2, with the sign of v; so 0.49999999999999994 rounds to 0 and 2.5 to 3. NaN and the
    infinities stay as they are.
    """
    if isinstance(v, float):
        a = abs(v)
        r = float(np.floor(a))
        if a - r >= 0.5:
            r = r + 1.0
        return math.copysign(r, v)
    return _round_half_away_array(v)


def _round_half_away_array(v):
    a = np.abs(v)
    r = np.floor(a)
    return np.copysign(np.where(a - r >= 0.5, r + 1.0, r), v)


def _log(x):
    if isinstance(x, float):
        if x > 0.0:
            return math.log(x)
        return -math.inf if x == 0.0 else math.nan  # NaN for x < 0 and for NaN
    return np.log(x)


def _log10(x):
    if isinstance(x, float):
        if x > 0.0:
            return math.log10(x)
        return -math.inf if x == 0.0 else math.nan
    return np.log10(x)


def _sin(x):
    if isinstance(x, float):
        return math.sin(x) if math.isfinite(x) else math.nan
    return np.sin(x)


def _cos(x):
    if isinstance(x, float):
        return math.cos(x) if math.isfinite(x) else math.nan
    return np.cos(x)


def _tan(x):
    if isinstance(x, float):
        return math.tan(x) if math.isfinite(x) else math.nan
    return np.tan(x)


def _reciprocal(x):
    if isinstance(x, float):
        if x == 0.0:
            return math.copysign(math.inf, x)
        return 1.0 / x
    return 1.0 / x


def _min2(a, b):
    """min(a, b); NaN if either is NaN (as numpy's minimum)."""
    return ops.where(a != a, a, ops.minimum(a, b))


def _max2(a, b):
    """max(a, b); NaN if either is NaN (as numpy's maximum)."""
    return ops.where(a != a, a, ops.maximum(a, b))


# -- blocks -------------------------------------------------------------------------------------
@register("rate_limiter")
class RateLimiter(Block):
    """y[k] = y[k-1] + clip(u[k] - y[k-1], falling dt, rising dt): u followed at a limited slope.

    The discrete rate limiter of Simulink, updated at every runner step (period dt): the output
    moves toward the input by at most ``rising`` dt up and ``falling`` dt down per step
    (``falling`` <= 0 <= ``rising``, in units of u per second), and equals u when u is within
    reach. ``initial_output`` is y[-1], the output before the first step, so
    y[0] = initial_output + clip(u[0] - initial_output, falling dt, rising dt). y reads u directly
    (an algebraic loop through it needs a delay); between steps y is held, and within a solver
    step's stages it is the value computed at the step's start.

    .. code-block:: yaml

        slew: {type: rate_limiter, params: {rising: 2.0, falling: -0.5, initial_output: 0.0}}
    """

    class Params(BlockParams):
        rising: float = param(1.0, "1/s", "largest upward slope (units of u per second)", ge=0)
        falling: float = param(-1.0, "1/s", "largest downward slope, <= 0 (units of u per second)", le=0)
        initial_output: float = param(0.0, "-", "the output before the first step, y[-1]")

    inputs = _U
    outputs = _Y
    discrete_states = ("y_prev",)
    sample_time = EVERY_STEP

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "up": float(params.rising) * dt,
            "down": float(params.falling) * dt,
            "y0": float(params.initial_output),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (p.y0,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0] + ops.clip(u[0] - x[0], p.down, p.up),)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0] + ops.clip(u[0] - x[0], p.down, p.up),)


@register("dead_zone")
class DeadZone(Block):
    """y = 0 for start <= u <= end, u - end for u > end, u - start for u < start.

    Computed as y = u - clip(u, start, end). Stateless; y reads u directly.

    .. code-block:: yaml

        backlash: {type: dead_zone, params: {start: -0.1, end: 0.1}}
    """

    class Params(BlockParams):
        start: float = param(-0.5, "-", "lower end of the dead zone (units of u)")
        end: float = param(0.5, "-", "upper end of the dead zone (units of u), >= start")

        @model_validator(mode="after")
        def _order(self):
            if self.start > self.end:
                raise ValueError(f"start ({self.start}) must not exceed end ({self.end})")
            return self

    inputs = _U
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (u[0] - ops.clip(u[0], p.start, p.end),)


@register("quantizer")
class Quantizer(Block):
    """y = q round(u / q), rounding halves away from zero (Simulink's Quantizer, MATLAB's round).

    The quotient u / q is computed in floating point and then rounded: u = 0.25 with q = 0.5 gives
    0.5 (numpy's half-to-even would give 0), u = -0.25 gives -0.5. NaN and infinities pass
    through. Stateless; y reads u directly.

    .. code-block:: yaml

        adc: {type: quantizer, params: {interval: 0.01}}
    """

    class Params(BlockParams):
        interval: float = param(0.5, "-", "quantization interval q (units of u)", gt=0)

    inputs = _U
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.interval * round_half_away(u[0] / p.interval),)


def _relay_state(u, s, p):
    """The relay's on/off state (1.0 / 0.0) after input u, from the previous state s."""
    return ops.where(u >= p.switch_on, 1.0, ops.where(u <= p.switch_off, 0.0, s))


@register("relay")
class Relay(Block):
    """y = on_value once u >= switch_on, off_value once u <= switch_off (hysteresis: held in between).

    A relay with hysteresis (Simulink's Relay): its on/off state is a discrete state updated at
    every runner step, s[k] = 1 if u[k] >= switch_on, 0 if u[k] <= switch_off, else s[k-1], and
    y[k] = on_value if s[k] else off_value. ``switch_on`` >= ``switch_off``; with equal values it
    is a threshold (u at the threshold: on). ``initial_state`` is s[-1], so a u[0] beyond either
    point decides the first output. By default switching happens at step boundaries only: the
    input is read at the start of each step and y is held until the next, so a switch lags the
    crossing by less than dt. A NaN input keeps the state. y reads u directly.

    ``exact: true`` switches at the crossing itself, located inside the step by the engine's
    events (to ``sim.event_tol``): event ``on`` is u - switch_on rising through 0, event ``off``
    u - switch_off falling through 0, and the on/off state is a mode that only they change. Then
    y reads the mode alone (no direct feedthrough: a loop through the relay is no algebraic loop),
    the plant sees the switch at its exact time, and two more outputs say when: ``switches`` (the
    number of switches so far) and ``t_switch`` (the time of the last one, 0 before the first).
    At t = 0 the state is ``initial_state``; a u(0) already beyond a switching point switches at
    the first instant after 0 (the event at t = 0+, within event_tol), which is what the default
    relay does at its first step. An event ``on`` while on (or ``off`` while off) changes nothing
    and is not counted.

    .. code-block:: yaml

        thermostat: {type: relay, params: {switch_on: 0.5, switch_off: -0.5, on_value: 3000.0}}
        exact_thermostat: {type: relay, params: {switch_on: 0.5, switch_off: -0.5, exact: true}}
    """

    class Params(BlockParams):
        switch_on: float = param(0.1, "-", "u at or above which the relay turns on (units of u)")
        switch_off: float = param(-0.1, "-", "u at or below which it turns off, <= switch_on (units of u)")
        on_value: float = param(1.0, "-", "output when on (units of y)")
        off_value: float = param(0.0, "-", "output when off (units of y)")
        initial_state: Literal["off", "on"] = param("off", "-", "the state before the first step")
        exact: bool = param(
            False, "-", "switch at the located crossing (events) instead of at step boundaries"
        )

        @model_validator(mode="after")
        def _order(self):
            if self.switch_on < self.switch_off:
                raise ValueError(
                    f"switch_on ({self.switch_on}) must be at least switch_off ({self.switch_off}): "
                    "hysteresis turns on above where it turns off"
                )
            return self

    inputs = _U
    outputs = _Y
    discrete_states = ("on",)
    sample_time = EVERY_STEP

    def configure(self, params: BlockParams) -> None:
        if params.exact:  # a mode changed by events: no sample time, y from the mode alone
            self.sample_time = None
            self.discrete_states = ("on", "switches", "t_switch")
            self.outputs = _Y + (
                Port("switches", unit="-", description="number of switches so far"),
                Port("t_switch", unit="s", description="time of the last switch (0 before the first)"),
            )
            self.feedthrough = {}
            self.events = (
                Event("off", direction=-1, description="u - switch_off falls through 0"),
                Event("on", direction=1, description="u - switch_on rises through 0"),
            )

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "switch_on": float(params.switch_on),
            "switch_off": float(params.switch_off),
            "on_value": float(params.on_value),
            "off_value": float(params.off_value),
            "s0": 1.0 if params.initial_state == "on" else 0.0,
            "exact": bool(params.exact),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (p.s0, 0.0, 0.0) if p.exact else (p.s0,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        if len(x) > 1:  # exact: the mode, switched at the located crossings
            return (ops.where(x[0] > 0.5, p.on_value, p.off_value), x[1], x[2])
        s = _relay_state(u[0], x[0], p)
        return (ops.where(s > 0.5, p.on_value, p.off_value),)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (_relay_state(u[0], x[0], p),)

    def event(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        # At t = 0 each value is on its "not yet crossed" side: a u(0) beyond a switching point
        # then crosses in the first substep and is located at t = 0+.
        started = t > 0.0
        return (ops.where(started, u[0] - p.switch_off, 1.0), ops.where(started, u[0] - p.switch_on, -1.0))

    def reset(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, i: int) -> Signals:
        s = 1.0 if i == 1 else 0.0
        changed = ops.where(x[0] == s, 0.0, 1.0)
        return (s, x[1] + changed, ops.where(changed > 0.5, t, x[2]))


@register("abs")
class Abs(Block):
    """y = |u|.

    .. code-block:: yaml

        magnitude: {type: abs}
    """

    inputs = _U
    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.abs(u[0]),)


class _Extremum(Block):
    class Params(BlockParams):
        n: int = param(2, "-", "number of inputs", ge=1, le=1024)

    outputs = _Y
    structural = ("n",)

    def configure(self, params: BlockParams) -> None:
        self.inputs = tuple(Port(f"u{i + 1}") for i in range(params.n))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {}


@register("min")
class Min(_Extremum):
    """y = min(u1, ..., un); NaN if any input is NaN.

    ``n`` (default 2) inputs ``u1..un``; stateless, y reads every input directly.

    .. code-block:: yaml

        lowest: {type: min, params: {n: 3}}
    """

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        y = u[0]
        for ui in u[1:]:
            y = _min2(y, ui)
        return (y,)


@register("max")
class Max(_Extremum):
    """y = max(u1, ..., un); NaN if any input is NaN.

    ``n`` (default 2) inputs ``u1..un``; stateless, y reads every input directly.

    .. code-block:: yaml

        highest: {type: max, params: {n: 3}}
    """

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        y = u[0]
        for ui in u[1:]:
            y = _max2(y, ui)
        return (y,)


MathFunction = Literal["exp", "square", "sin", "cos", "tanh", "tan", "sqrt", "log", "log10", "reciprocal"]
MATH_FUNCTIONS = typing.get_args(MathFunction)
"""The functions of the ``math`` block by name (defined everywhere first); the index is the code
the loop tests, so the order is fixed here once."""
_EXP, _SQUARE, _SIN, _COS, _TANH, _TAN, _SQRT, _LOG, _LOG10, _RECIPROCAL = range(len(MATH_FUNCTIONS))


@register("math")
class Math(Block):
    """y = f(u), f one of exp, square (u^2), sin, cos, tanh, tan, sqrt, log, log10, reciprocal (1/u).

    The function is chosen by name from a fixed list (no expression is ever evaluated). Outside
    a function's domain the result is numpy's, on floats as on arrays: log and log10 of a
    negative number and sqrt of a negative number are NaN, log(0) = -inf, 1/0 = inf (with the
    sign of the zero), exp overflows to inf, sin/cos/tan of an infinity are NaN. A NaN or an
    infinity in a recorded signal is then reported by the runner's non-finite check, which stops
    that scenario (status ``diverged``, naming the block). Stateless; y reads u directly.

    .. code-block:: yaml

        decay: {type: math, params: {function: exp}}
    """

    class Params(BlockParams):
        function: MathFunction = param("exp", "-", "the function applied to u")

    inputs = _U
    outputs = _Y

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {"code": MATH_FUNCTIONS.index(params.function)}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        v = u[0]
        c = p.code
        if c == _EXP:
            return (ops.exp(v),)
        if c == _SQUARE:
            return (v * v,)
        if c == _SIN:
            return (_sin(v),)
        if c == _COS:
            return (_cos(v),)
        if c == _TANH:
            return (ops.tanh(v),)
        if c == _TAN:
            return (_tan(v),)
        if c == _SQRT:
            return (ops.sqrt(v),)
        if c == _LOG:
            return (_log(v),)
        if c == _LOG10:
            return (_log10(v),)
        return (_reciprocal(v),)


SWITCH_CRITERIA = (">=", ">", "!=0")


@register("switch")
class Switch(Block):
    """y = u1 if u2 passes the criterion (u2 >= threshold, u2 > threshold or u2 != 0), else u3.

    Simulink's Switch: the middle input ``u2`` is the control. ``criterion`` is ``">="``
    (default), ``">"`` or ``"!=0"`` (the threshold is then not used). A NaN control fails ``>=``
    and ``>`` (y = u3) and passes ``!=0`` (y = u1). Stateless; y reads all three inputs directly.

    .. code-block:: yaml

        select: {type: switch, params: {criterion: ">", threshold: 0.5}}
    """

    class Params(BlockParams):
        criterion: Literal[">=", ">", "!=0"] = param(">=", "-", "the test of u2 that passes u1")
        threshold: float = param(0.0, "-", "the value u2 is compared with (units of u2)")

    inputs = (
        Port("u1", description="passed when the control passes"),
        Port("u2", description="the control"),
        Port("u3", description="passed otherwise"),
    )
    outputs = _Y

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {"code": SWITCH_CRITERIA.index(params.criterion), "threshold": float(params.threshold)}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        if p.code == 0:
            return (ops.where(u[1] >= p.threshold, u[0], u[2]),)
        if p.code == 1:
            return (ops.where(u[1] > p.threshold, u[0], u[2]),)
        return (ops.where(u[1] != 0.0, u[0], u[2]),)
