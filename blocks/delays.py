"""Time delays: a fixed transport delay and a variable one, as ring buffers of past input samples.

Both blocks are discrete blocks updated at every runner step (``sample_time = EVERY_STEP``): at
step k (t_k = k dt) the output is computed from the samples u_0 .. u_{k-1} stored so far, then
``update`` stores u_k. The delay is at least one step, so the output never reads the input
directly: a loop closed through a delay is no algebraic loop (as Simulink's transport delay).

Buffer. The samples live in one float array of ``n = floor(max_delay / dt) + 3`` slots per
variant (shape ``(n,)``, ``(B, n)`` in a batch: the same in every variant, since ``max_delay`` is
structural and ``dt`` is the run's), sample u_j in slot ``j mod n``. The step index comes from
the time (``k = round(t / dt)``), so no counter is stored. ``update`` writes sample k into its
slot in place and returns the same array, so a step costs the same whatever the delay. Measured
on a sine into one delay (1 ms step, best of 2, load average 2.3 on 2 cores): under numba
0.075-0.086 us per step for n = 103 to 100 003, where returning a copy of the buffer (the pure
alternative) cost 0.17 us at n = 103 and 25 us at n = 100 003; under the Python backend
1.9-3.6 us against 3.0-32 us. This is safe because the slot written at step k, ``k mod n``,
holds sample k - n, which no output at step k or later reads (they read at most
``floor(max_delay / dt) + 1 < n`` samples back), and writing the same sample twice writes the
same value: an update seen by the caller is the pure function ``x[k+1] = x[k]`` with slot
``k mod n`` set to u_k.

Not for ``blockrun linearize``: its model repeats the map of one period as time-invariant, but
the slot a step writes and reads moves with t, so the linear model it builds of a diagram with
these delays is wrong (a Pade approximation as a ``transfer_function`` is the linear stand-in).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
from pydantic import model_validator

from runner import ops
from runner.block import EVERY_STEP, Block, BlockParams, Port, Signals, param, register
from runner.errors import DiagramError

__all__ = ["TransportDelay", "VariableDelay", "buffer_length"]

MAX_BUFFER = 50_000_000
"""Most samples a delay buffer may hold per variant (400 MB of floats)."""


def buffer_length(max_delay: float, dt: float) -> int:
    """Slots of the ring buffer of a delay of at most ``max_delay`` at step ``dt``."""
    return int(math.floor(max_delay / dt)) + 3


def _steps(tau: float, dt: float) -> float:
    """``tau / dt``, snapped to the nearest whole number when within 1e-9 of it (relative)."""
    s = tau / dt
    r = round(s)
    return float(r) if abs(s - r) <= 1e-9 * max(1.0, s) else s


def _check_buffer(name: str, type_name: str, max_delay: float, dt: float) -> int:
    n = buffer_length(max_delay, dt)
    if max_delay < dt * (1.0 - 1e-9):
        raise DiagramError(
            f"{type_name} {name}: max_delay = {max_delay:g} s is shorter than one step dt = {dt:g} s",
            suggestion="the shortest delay is one step: raise max_delay or lower sim.dt",
        )
    if n > MAX_BUFFER:
        raise DiagramError(
            f"{type_name} {name}: max_delay / dt = {max_delay / dt:.6g} samples, more than the "
            f"{MAX_BUFFER} a delay buffer may hold",
            suggestion="lower max_delay to the longest delay you need, or raise sim.dt",
        )
    return n


# -- helpers (compiled with the blocks under numba, where every index is an int) -------------------
def _floor(s):
    """``floor(s)`` as an int (a float, NaN giving 0), or as an int array."""
    if isinstance(s, float):
        return int(math.floor(s)) if s == s else 0
    return np.floor(np.nan_to_num(s)).astype(np.int64)


def _slot(k, back, n):
    """The slot of sample ``k - back`` (``back`` an int or an int array)."""
    return (k - back) % n


def _read(buf, j):
    """``buf``'s slot ``j`` per scenario: a float on the scalar path, ``(B,)`` in a batch."""
    if isinstance(j, int):
        if buf.ndim == 1:
            return float(buf[j])
        return buf[:, j]
    return buf[np.arange(buf.shape[0]), j]


def _write(buf, j, v):
    """``buf`` with slot ``j`` set to ``v`` (in place; ``j`` an int, the same in every scenario)."""
    if buf.ndim == 1:
        buf[j] = v
    else:
        buf[:, j] = v
    return buf


def _step_index(t, dt):
    return int(t / dt + 0.5)


_MAX_DELAY_DOC = "longest delay (s); sizes the buffer: floor(max_delay / dt) + 3 samples per variant"


@register("transport_delay")
class TransportDelay(Block):
    """y(t) = u(t - tau) for t >= tau, initial_output before; tau >= dt, at most max_delay.

    The input is sampled at every runner step into a ring buffer of past samples (one slot
    written in place per step, so the cost per step does not depend on the delay) and the output
    is updated once per step and held over it (the solver's stages see it constant): a loop
    through the delay integrates the delayed signal as piecewise constant, first order in dt
    whatever the solver.

    - tau a whole number d of steps (tau / dt within 1e-9 of one): y_k = u_{k-d} exactly, bit
      for bit.
    - otherwise (tau = (d + f) dt, 0 < f < 1): linear interpolation between the two neighbouring
      samples, y_k = (1 - f) u_{k-d} + f u_{k-d-1}.
    - t < tau: y = initial_output (the input before t = 0 is not extrapolated).
    - tau must be at least one step dt (else no sample precedes t - tau: the block would read
      its input directly); a shorter tau is an error when the run is built, naming dt.
    - ``max_delay`` bounds tau and sizes the buffer, ``floor(max_delay / dt) + 3`` samples per
      variant (1 s at dt = 1 ms: 1003 floats). It is structural, so a sweep over tau up to
      ``max_delay`` runs as one batch; the cost per step does not grow with it.
    - ``blockrun linearize`` gives no valid model through it (the buffer's slots move with t);
      a Pade approximation as a ``transfer_function`` is the linear stand-in.

    .. code-block:: yaml

        dead_time: {type: transport_delay, params: {tau: 0.3, max_delay: 1.0, initial_output: 0.0}}
    """

    time_invariant_state = False  # the buffer slot moves with the step: no linearisation

    class Params(BlockParams):
        tau: float = param(0.01, "s", "the delay (at least one runner step dt, at most max_delay)", gt=0)
        max_delay: float = param(1.0, "s", _MAX_DELAY_DOC, gt=0)
        initial_output: float = param(0.0, "-", "the output for t < tau")

        @model_validator(mode="after")
        def _bounded(self):
            if self.tau > self.max_delay:
                raise ValueError(f"tau ({self.tau:g} s) must not exceed max_delay ({self.max_delay:g} s)")
            return self

    structural = ("max_delay",)  # the buffer's length
    inputs = (Port("u"),)
    outputs = (Port("y"),)
    discrete_states = ("buffer",)
    feedthrough = {}
    sample_time = EVERY_STEP

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        n = _check_buffer(self.name, self.type_name, params.max_delay, dt)
        s = _steps(params.tau, dt)
        if s < 1.0:
            raise DiagramError(
                f"transport_delay {self.name}: tau = {params.tau:g} s is shorter than one step dt = {dt:g} s",
                suggestion="the shortest delay is one step: raise tau or lower sim.dt",
            )
        d = math.floor(s)
        return {
            "dt": float(dt),
            "n": n,
            "d": float(d),  # whole steps back (a float: it may differ across a batch)
            "f": float(s - d),  # the fraction of a step beyond them
            "first": float(math.ceil(s)),  # the first step with t_k >= tau
            "initial_output": float(params.initial_output),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (np.full(p.n, p.initial_output),)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        buf = x[0]
        k = _step_index(t, p.dt)
        d = _floor(p.d)
        a = _read(buf, _slot(k, d, p.n))  # u_{k-d}
        b = _read(buf, _slot(k, d + 1, p.n))  # u_{k-d-1}
        return (ops.where(k < p.first, p.initial_output, a + p.f * (b - a)),)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        k = _step_index(t, p.dt)
        return (_write(x[0], k % p.n, u[0]),)


@register("variable_delay")
class VariableDelay(Block):
    """y(t) = u(t - tau(t)), tau(t) the second input clamped to [dt, max_delay]; initial_output before.

    The same ring buffer and timing as ``transport_delay``: at step k the output interpolates
    linearly between the two samples that bracket t_k - tau(t_k), from the samples u_0 .. u_{k-1}
    (the current sample is never read: no direct feedthrough from ``u``; the output reads ``tau``
    directly). It is updated once per step and held over it.

    - tau below one step dt reads as dt, above ``max_delay`` as ``max_delay``; a NaN tau gives a
      NaN output (the run stops there).
    - t - tau(t) < 0: y = initial_output.
    - ``max_delay`` sizes the buffer, ``floor(max_delay / dt) + 3`` samples per variant, and is
      structural; the cost per step does not depend on it.
    - ``blockrun linearize`` gives no valid model through it (the buffer's slots move with t).

    .. code-block:: yaml

        echo: {type: variable_delay, params: {max_delay: 0.5, initial_output: 0.0}}
        # connections: {from: src.y, to: echo.u}, {from: lag.y, to: echo.tau}
    """

    time_invariant_state = False  # the buffer slot moves with the step: no linearisation

    class Params(BlockParams):
        max_delay: float = param(1.0, "s", _MAX_DELAY_DOC, gt=0)
        initial_output: float = param(0.0, "-", "the output while t - tau(t) < 0")

    structural = ("max_delay",)  # the buffer's length
    inputs = (Port("u"), Port("tau", unit="s", description="the delay, clamped to [dt, max_delay]"))
    outputs = (Port("y"),)
    discrete_states = ("buffer",)
    feedthrough = {"y": ("tau",)}
    sample_time = EVERY_STEP

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        n = _check_buffer(self.name, self.type_name, params.max_delay, dt)
        return {
            "dt": float(dt),
            "n": n,
            "smax": float(params.max_delay / dt),  # the longest delay in steps
            "initial_output": float(params.initial_output),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (np.full(p.n, p.initial_output),)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        buf = x[0]
        k = _step_index(t, p.dt)
        s = ops.clip(u[1] / p.dt, 1.0, p.smax)  # the delay in steps
        d = _floor(s)
        f = s - d
        a = _read(buf, _slot(k, d, p.n))  # u_{k-d}
        b = _read(buf, _slot(k, d + 1, p.n))  # u_{k-d-1}
        return (ops.where(k < s, p.initial_output, a + f * (b - a)),)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        k = _step_index(t, p.dt)
        return (_write(x[0], k % p.n, u[0]),)
