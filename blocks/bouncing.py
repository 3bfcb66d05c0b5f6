"""A ball bouncing on a floor: the textbook event-driven system (zero crossing, reset, rest).

The block shows what a block with events declares (:mod:`runner.block`, "Events"): the crossing
(``event``), what happens there (``reset``) and modes that only events change (the bounce count,
the last impact's time, whether the ball rests). See docs/events.md.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from runner import ops
from runner.block import Block, BlockParams, Event, Port, Signals, param, register

__all__ = ["BouncingBall"]


@register("bouncing_ball")
class BouncingBall(Block):
    """h'' = -g in flight; at an impact (h falling through 0) v := -e v, or rest when |v| < v_rest.

    A ball dropped from ``h0`` (upward speed ``v0``) onto a floor at h = 0. Its continuous states
    are the height h (m) and the velocity v (m/s, + up); between impacts it flies, h' = v,
    v' = -g. The event ``impact`` is h falling through 0: the engine locates it inside the step
    (to ``sim.event_tol``) and the reset puts the ball on the floor (h = 0) with v := -e v, counts
    the bounce and holds the impact's time. When the impact speed |v| is below ``v_rest`` (default
    0: never) the ball stays at rest instead (h = 0, v = 0, mode ``resting`` = 1, derivatives 0),
    so the run goes on where a ball with e < 1 would otherwise bounce infinitely often before
    T = t1 + 2 e v1 / (g (1 - e)) (the engine stops such a run as chattering, naming the block).

    The event value is h, and while the ball rises the apex height h + v^2 / (2 g): the same zero
    at the impact, but above zero just after a bounce, so a flight shorter than a step is seen
    (the engine compares the value's sign at the ends of each substep).

    Parameters
    ----------
    g : float, m/s^2
        Gravity (9.81).
    e : float, -
        Coefficient of restitution, 0 < e <= 1 (0.8).
    h0, v0 : float, m and m/s
        Initial height (> 0; 1.0) and upward velocity (0.0).
    v_rest : float, m/s
        Impact speed below which the ball comes to rest (0.0: it never does).

    Ports
    -----
    outputs: ``h`` (m), ``v`` (m/s), ``bounces`` (-) the impacts so far (the one that brings
    the ball to rest included), ``t_impact`` (s) the time of the last impact (0 before the
    first), ``resting`` (-) 1 once at rest. Outputs at a record time are those after every
    event up to it. No inputs.

    Modes (discrete states without a sample time, changed by the reset only): ``bounces``,
    ``t_impact``, ``resting``.

    Examples
    --------
    .. code-block:: yaml

        ball: {type: bouncing_ball, params: {e: 0.8, h0: 1.0, v_rest: 0.05}}
        # sim: {t_end: 5.0, dt: 0.01, solver: rk4}
    """

    class Params(BlockParams):
        g: float = param(9.81, "m/s^2", "gravity", gt=0)
        e: float = param(0.8, "-", "coefficient of restitution, in (0, 1]", gt=0, le=1)
        h0: float = param(1.0, "m", "initial height above the floor", gt=0)
        v0: float = param(0.0, "m/s", "initial velocity (+ up)")
        v_rest: float = param(0.0, "m/s", "impact speed below which the ball rests (0: never)", ge=0)

    outputs = (
        Port("h", unit="m", description="height above the floor"),
        Port("v", unit="m/s", description="velocity (+ up)"),
        Port("bounces", unit="-", description="number of impacts so far"),
        Port("t_impact", unit="s", description="time of the last impact (0 before the first)"),
        Port("resting", unit="-", description="1 once the ball rests on the floor, else 0"),
    )
    states = ("h", "v")
    discrete_states = ("bounces", "t_impact", "resting")
    state_outputs = {"h": "h", "v": "v"}
    feedthrough = {}
    events = (Event("impact", direction=-1, description="h falls through 0 (the floor)"),)

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        d = super().prepare(params, dt)
        d["half_over_g"] = 0.5 / params.g
        return d

    def initial_state(self, p: SimpleNamespace) -> Signals:
        return (p.h0, p.v0)

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (0.0, 0.0, 0.0)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0], x[1], x[2], x[3], x[4])

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        flying = 1.0 - x[4]  # 0 at rest: the ball stays on the floor
        return (flying * x[1], -flying * p.g)

    def event(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        h, v = x[0], x[1]
        rising = ops.maximum(v, 0.0)
        apex = h + rising * rising * p.half_over_g  # h while falling, the apex height while rising
        return (ops.where(x[4] > 0.5, 1.0, apex),)  # at rest: no more impacts

    def reset(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, i: int) -> Signals:
        v = x[1]
        rest = ops.where(ops.abs(v) < p.v_rest, 1.0, 0.0)
        return (0.0, (1.0 - rest) * (-p.e * v), x[2] + 1.0, t, rest)
