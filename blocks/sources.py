"""Test-signal sources: ramp, chirp, pulse and square trains, a PRBS and band-limited white noise.

All have no inputs. ``ramp`` and ``chirp`` are functions of t, evaluated at every solver stage;
``pulse`` and ``square`` switch only at step boundaries; ``prbs`` and ``white_noise`` are discrete
blocks held for their ``sample_time``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, Literal

from pydantic import model_validator

from runner import ops
from runner.block import EVERY_STEP, Block, BlockParams, Port, Signals, param, register
from runner.strict import SEED_LIMIT

__all__ = ["PRBS_TAPS", "Chirp", "Prbs", "Pulse", "Ramp", "Square", "WhiteNoise"]

_Y = (Port("y"),)


@register("ramp")
class Ramp(Block):
    """y = offset + slope (t - t0) for t >= t0, y = offset before t0.

    The output is continuous (a kink at t0) and exact at every solver stage.

    .. code-block:: yaml

        setpoint: {type: ramp, params: {slope: 0.5, t0: 1.0, offset: 0.0}}
    """

    class Params(BlockParams):
        slope: float = param(1.0, "1/s", "rate of change from t0 on (output units per second)")
        t0: float = param(0.0, "s", "start time of the ramp")
        offset: float = param(0.0, "-", "output before t0 (and at t0)")

    outputs = _Y

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.offset + p.slope * ops.maximum(t - p.t0, 0.0),)


@register("chirp")
class Chirp(Block):
    """y = offset + amplitude sin(theta(t) + phase), instantaneous frequency f0 at t = 0 to f1 at t = t1.

    ``linear`` (Simulink's chirp): theta = 2 pi (f0 t + (f1 - f0) t^2 / (2 t1)), f(t) = f0 + (f1 - f0) t / t1.
    ``logarithmic``: theta = 2 pi f0 t1 ((f1 / f0)^(t / t1) - 1) / ln(f1 / f0), f(t) = f0 (f1 / f0)^(t / t1)
    (needs f0 > 0, f1 > 0, f0 != f1). Both are scipy.signal.chirp's sweeps (which use cos and
    a phase in degrees: y = amplitude chirp(t, f0, t1, f1, method, phi = phase in degrees - 90)).
    The sweep continues past t1 by the same law (the frequency keeps changing); y(0) =
    offset + amplitude sin(phase).

    .. code-block:: yaml

        sweep: {type: chirp, params: {amplitude: 1.0, f0: 0.1, f1: 5.0, t1: 20.0}}
    """

    class Params(BlockParams):
        amplitude: float = param(1.0, "-", "amplitude")
        f0: float = param(0.1, "Hz", "instantaneous frequency at t = 0", ge=0)
        f1: float = param(1.0, "Hz", "instantaneous frequency at t = t1", ge=0)
        t1: float = param(100.0, "s", "time at which the frequency reaches f1", gt=0)
        phase: float = param(0.0, "rad", "phase at t = 0")
        offset: float = param(0.0, "-", "offset")
        method: Literal["linear", "logarithmic"] = param(
            "linear", "-", "frequency law: linear or logarithmic"
        )

        @model_validator(mode="after")
        def _log_needs_positive(self):
            if self.method == "logarithmic" and not (self.f0 > 0 and self.f1 > 0 and self.f0 != self.f1):
                raise ValueError(
                    "a logarithmic chirp needs f0 > 0, f1 > 0 and f0 != f1 "
                    f"(got f0 = {self.f0}, f1 = {self.f1}); a constant frequency is a linear chirp"
                )
            return self

    outputs = _Y

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["log"] = params.method == "logarithmic"
        w0 = 2.0 * math.pi * params.f0
        d["w0"] = w0
        d["half_rate"] = math.pi * (params.f1 - params.f0) / params.t1  # 2 pi (f1 - f0) / (2 t1)
        if params.method == "logarithmic":
            g = math.log(params.f1 / params.f0) / params.t1  # f(t) = f0 exp(g t)
            d["g"], d["k"] = g, w0 / g
        else:
            d["g"], d["k"] = 0.0, 0.0
        return d

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        if p.log:
            theta = p.k * (ops.exp(p.g * t) - 1.0)
        else:
            theta = (p.w0 + p.half_rate * t) * t
        return (p.offset + p.amplitude * ops.sin(theta + p.phase),)


class _Train(Block):
    """Shared by pulse and square: a function of the step's midpoint, held over the step."""

    outputs = _Y
    sample_time = EVERY_STEP  # computed at the start of each step, held during it
    feedthrough = {}

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["half_dt"] = 0.5 * dt
        return d


@register("pulse")
class Pulse(_Train):
    """y = offset + amplitude while (t - delay) mod period < duty period and t >= delay, else offset.

    The pulse train switches only at step boundaries: during the step [t_k, t_k + dt) the output
    is the ideal train's value at the step's midpoint t_k + dt / 2. So every switching instant
    (delay + j period rising, delay + (j + duty) period falling) moves to the nearest step
    boundary t = n dt (an instant exactly halfway between two boundaries moves to the earlier
    one, up to floating-point rounding), each instant rounded on its own: a period that is not a
    multiple of dt does not drift. Before the first rise (t < delay) the output is ``offset``.
    duty = 0: always offset; duty = 1: offset + amplitude from t = delay on.

    .. code-block:: yaml

        pulses: {type: pulse, params: {amplitude: 2.0, period: 1.0, duty: 0.25, delay: 0.5}}
    """

    class Params(BlockParams):
        amplitude: float = param(1.0, "-", "height of the pulses above offset")
        period: float = param(1.0, "s", "period", gt=0)
        duty: float = param(0.5, "-", "fraction of the period the pulse is high, in [0, 1]", ge=0, le=1)
        delay: float = param(0.0, "s", "phase delay: time of the first rising edge", ge=0)
        offset: float = param(0.0, "-", "output between pulses")

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["on"] = params.duty * params.period
        return d

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        tau = t + p.half_dt - p.delay  # the step's midpoint, from the first rising edge
        high = (tau >= 0.0) & (tau % p.period < p.on)
        return (ops.where(high, p.offset + p.amplitude, p.offset),)


@register("square")
class Square(_Train):
    """y = offset + amplitude while (t - delay) mod period < period / 2, offset - amplitude otherwise.

    A 50 % square wave of values offset +- amplitude, periodic for all t (t < delay included: the
    delay is a phase shift; y(0) = offset - amplitude when dt / 2 < delay < (period + dt) / 2). Like
    ``pulse`` it switches only at step boundaries: during [t_k, t_k + dt) it is the ideal wave at
    the midpoint t_k + dt / 2, so each switching instant moves to the nearest boundary t = n dt.

    .. code-block:: yaml

        wave: {type: square, params: {amplitude: 1.0, period: 2.0}}
    """

    class Params(BlockParams):
        amplitude: float = param(1.0, "-", "amplitude (the values are offset +- amplitude)")
        period: float = param(1.0, "s", "period", gt=0)
        delay: float = param(0.0, "s", "phase delay: time of a rising edge", ge=0)
        offset: float = param(0.0, "-", "offset")

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["half"] = 0.5 * params.period
        return d

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        tau = t + p.half_dt - p.delay
        return (ops.where(tau % p.period < p.half, p.offset + p.amplitude, p.offset - p.amplitude),)


# Feedback taps of maximal-length Fibonacci LFSRs, x^n + x^k + ... + 1 primitive over GF(2)
# (the usual table, e.g. Xilinx XAPP052): every order's period 2^n - 1 is checked in the tests.
PRBS_TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1),
    3: (3, 2),
    4: (4, 3),
    5: (5, 3),
    6: (6, 5),
    7: (7, 6),
    8: (8, 6, 5, 4),
    9: (9, 5),
    10: (10, 7),
    11: (11, 9),
    12: (12, 11, 10, 4),
    13: (13, 12, 11, 8),
    14: (14, 13, 12, 2),
    15: (15, 14),
    16: (16, 15, 13, 4),
}


@register("prbs")
class Prbs(Block):
    """y = offset + amplitude (2 s0 - 1): a maximal-length PRBS, s0 the low bit of an n-bit LFSR.

    The register s (an integer 1 .. 2^n - 1, held as a float) steps once per ``sample_time``:
    fb = XOR over the taps k of bit (n - k) of s, s <- floor(s / 2) + 2^(n-1) fb (a Fibonacci
    LFSR with the primitive feedback polynomial of ``PRBS_TAPS[order]``). The output is computed
    at each sample hit from the register before its update and held in between, so y(0) comes
    from ``initial_register`` (its low bit). The sequence repeats every 2^n - 1 samples, holds
    2^(n-1) samples at +amplitude and 2^(n-1) - 1 at -amplitude per period, and its circular
    autocorrelation (of the +-1 values) is 2^n - 1 at lag 0 and -1 at every other lag.

    .. code-block:: yaml

        excitation: {type: prbs, params: {order: 9, amplitude: 0.5, sample_time: 0.02}}
    """

    class Params(BlockParams):
        order: int = param(7, "-", "register length n (period 2^n - 1 samples), 2 to 16", ge=2, le=16)
        amplitude: float = param(1.0, "-", "the values are offset +- amplitude")
        offset: float = param(0.0, "-", "offset")
        sample_time: float = param(0.01, "s", "duration of one bit (a multiple of dt)", gt=0)
        initial_register: int = param(1, "-", "initial register value, 1 to 2^order - 1", ge=1)

        @model_validator(mode="after")
        def _register_fits(self):
            if self.initial_register >= 2**self.order:
                raise ValueError(
                    f"initial_register ({self.initial_register}) must be below 2^order = {2**self.order}"
                )
            return self

    outputs = _Y
    discrete_states = ("s",)
    feedthrough = {}
    structural = ("order", "sample_time")

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        n = params.order
        return {
            "amplitude": float(params.amplitude),
            "offset": float(params.offset),
            "weights": tuple(float(2 ** (n - k)) for k in PRBS_TAPS[n]),  # bit (n - k) = s // w % 2
            "top": float(2 ** (n - 1)),
            "register0": float(params.initial_register),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (p.register0,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (p.offset + p.amplitude * (2.0 * (x[0] % 2.0) - 1.0),)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        s = x[0]
        fb = 0.0
        for w in p.weights:
            fb = fb + (s // w) % 2.0
        return (s // 2.0 + p.top * (fb % 2.0),)


@register("white_noise")
class WhiteNoise(Block):
    """y = mean + sqrt(psd / Ts) w,  w ~ N(0, 1) drawn at each sample hit and held for Ts.

    Band-limited white noise as Simulink's block: the samples are independent normals of
    variance psd / Ts, so the sampled sequence has a flat *two-sided* power spectral density of
    height psd (units^2/Hz, over -1/(2 Ts) .. 1/(2 Ts); the one-sided density is 2 psd): the
    discrete stand-in for continuous white noise of intensity psd (autocorrelation psd delta(tau))
    at bandwidth 1 / (2 Ts). Choose Ts well below the fastest time constant it drives. The draw
    comes from the block's own seeded stream (``seed``, else the run's ``sim.seed`` keyed by the
    block's path), one per runner step: the output uses the draw of each hit's step.

    .. code-block:: yaml

        noise: {type: white_noise, params: {psd: 1.0e-4, sample_time: 0.01, seed: 7}}
    """

    class Params(BlockParams):
        psd: float = param(0.1, "1/Hz", "two-sided PSD height (units^2/Hz): variance psd / Ts", ge=0)
        mean: float = param(0.0, "-", "mean value")
        sample_time: float = param(0.01, "s", "sample period Ts (a multiple of dt)", gt=0)
        seed: int | None = param(
            None, "-", "seed of this block's noise stream, in [0, 2^63)", ge=0, lt=SEED_LIMIT
        )

    outputs = _Y
    noise = ("w",)
    feedthrough = {}
    structural = ("sample_time",)

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {
            "mean": float(params.mean),
            "std": math.sqrt(params.psd / params.sample_time),
            "psd": float(params.psd),
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, w: Signals) -> Signals:
        return (p.mean + p.std * w[0],)
