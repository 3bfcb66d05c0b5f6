"""A continuous PID controller (parallel form) with setpoint weights, a filtered derivative, output
limits and anti-windup: the loop of ``diagrams/examples/pid_tf.yaml`` as one block."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Literal

from pydantic import model_validator

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = ["Pid"]


@register("pid")
class Pid(Block):
    """u = sat(Kp (b r - y) + xi + Kd N (c r - y - xd)),  xi' = Ki (r - y) [+ anti-windup],  xd' = N (c r - y - xd).

    Parallel form, as Simulink's PID Controller: the proportional term acts on ``b r - y``, the
    integral term on the error ``e = r - y``, and the derivative term D(s) = Kd s N / (s + N) on
    ``c r - y`` (a first-order filter of bandwidth N rad/s; D at t = 0 is Kd N (c r(0) - y(0))
    since xd(0) = 0, the kick of an unfiltered step's derivative). The state ``xi`` is the integral
    *term* (units of u: the integrator sits after the Ki gain), ``xi(0) = i0``. Before the limits,
    v = Kp (b r - y) + xi + Kd N (c r - y - xd); the output is u = min(max(v, u_min), u_max).

    Anti-windup (``anti_windup``):

    - ``none``: xi' = Ki e (the integral keeps winding up while u is limited).
    - ``back_calculation``: xi' = Ki e + Kb (u - v) (zero correction while u = v).
    - ``clamping``: xi' = 0 while the output is limited and the integral would drive v further
      past the limit (v > u_max and Ki e > 0, or v < u_min and Ki e < 0), else Ki e. The test
      runs at every solver stage: a step in which the mode switches mixes stages of both modes,
      so the switch costs an error of up to Ki |e| dt in xi (first order in dt, as any
      fixed-step solver without zero-crossing location), the other steps keep RK4's order.

    Parameters
    ----------
    Kp, Ki (1/s), Kd (s) : gains. N (1/s): derivative filter bandwidth (> 0; RK4 needs N dt < 2.78).
    b, c : setpoint weights of the proportional and derivative terms (1, 1: both act on e).
    u_min, u_max : output limits (-.inf, .inf: none; u_min <= u_max).
    anti_windup : ``none`` | ``back_calculation`` | ``clamping``. Kb (1/s): back-calculation gain.
    i0 : initial value of the integral term xi.

    Ports
    -----
    inputs: ``r`` setpoint, ``y`` measurement. output: ``u`` (reads r and y directly).

    States
    ------
    ``xi`` integral term, ``xd`` derivative filter state (the filtered value of c r - y).

    .. code-block:: yaml

        ctrl: {type: pid, params: {Kp: 8.0, Ki: 4.0, Kd: 1.0, N: 20.0, u_min: -5.0, u_max: 5.0}}
    """

    class Params(BlockParams):
        Kp: float = param(1.0, "-", "proportional gain")
        Ki: float = param(0.0, "1/s", "integral gain")
        Kd: float = param(0.0, "s", "derivative gain")
        N: float = param(100.0, "1/s", "derivative filter bandwidth (rad/s)", gt=0)
        b: float = param(1.0, "-", "setpoint weight of the proportional term")
        c: float = param(1.0, "-", "setpoint weight of the derivative term")
        u_min: float = param(-float("inf"), "-", "lower output limit (-.inf: none)", allow_nonfinite=True)
        u_max: float = param(float("inf"), "-", "upper output limit (.inf: none)", allow_nonfinite=True)
        anti_windup: Literal["none", "back_calculation", "clamping"] = param(
            "none", "-", "anti-windup: none, back_calculation (gain Kb) or clamping"
        )
        Kb: float = param(1.0, "1/s", "back-calculation gain", ge=0)
        i0: float = param(0.0, "-", "initial value of the integral term")

        @model_validator(mode="after")
        def _limits(self):
            if not self.u_min <= self.u_max:
                raise ValueError(f"u_min ({self.u_min}) must not exceed u_max ({self.u_max})")
            if self.u_min == float("inf") or self.u_max == -float("inf"):
                raise ValueError("u_min cannot be +inf and u_max cannot be -inf")
            return self

    inputs = (Port("r", description="setpoint"), Port("y", description="measurement"))
    outputs = (Port("u", description="controller output, limited"),)
    states = ("xi", "xd")

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["back"] = params.anti_windup == "back_calculation"
        d["clamp"] = params.anti_windup == "clamping"
        return d

    def initial_state(self, p: SimpleNamespace) -> Signals:
        return (p.i0, 0.0)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.clip(_unlimited(x, u, p), p.u_min, p.u_max),)

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        r, y = u[0], u[1]
        ed = p.c * r - y - x[1]
        ie = p.Ki * (r - y)
        if p.back:
            v = _unlimited(x, u, p)
            ie = ie + p.Kb * (ops.clip(v, p.u_min, p.u_max) - v)
        elif p.clamp:
            v = _unlimited(x, u, p)
            hold = ((v > p.u_max) & (ie > 0.0)) | ((v < p.u_min) & (ie < 0.0))
            ie = ops.where(hold, 0.0, ie)
        return (ie, p.N * ed)


def _unlimited(x: Signals, u: Signals, p: SimpleNamespace):
    """v = Kp (b r - y) + xi + Kd N (c r - y - xd): the output before the limits."""
    r, y = u[0], u[1]
    return p.Kp * (p.b * r - y) + x[0] + p.Kd * p.N * (p.c * r - y - x[1])
