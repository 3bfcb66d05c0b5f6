"""Blocks with events used by tests/test_substeps.py (importable, so the numba loop can bind them)."""

from __future__ import annotations

from runner.block import Block, BlockParams, Event, Port, param, register


@register("_test_drop")
class Drop(Block):
    """h'' = -g; at h = 0 (falling) v := -e v: a ball, with the impact count and time as modes."""

    class Params(BlockParams):
        g: float = param(9.81, "m/s^2", "gravity", gt=0)
        e: float = param(0.8, "-", "restitution", ge=0, le=1)
        h0: float = param(1.0, "m", "drop height", gt=0)

    outputs = (Port("h", unit="m"), Port("v", unit="m/s"), Port("n", unit="-"), Port("t_hit", unit="s"))
    states = ("h", "v")
    discrete_states = ("n", "t_hit")
    feedthrough = {}
    events = (Event("impact", direction=-1),)

    def initial_state(self, p):
        return (p.h0, 0.0)

    def initial_discrete_state(self, p):
        return (0.0, -1.0)

    def output(self, t, x, u, p):
        return (x[0], x[1], x[2], x[3])

    def derivatives(self, t, x, u, p):
        return (x[1], -p.g)

    def event(self, t, x, u, p):
        return (x[0],)

    def reset(self, t, x, u, p, i):
        return (x[0], -p.e * x[1], x[2] + 1.0, t)


@register("_test_blowup")
class Blowup(Block):
    """x' = x^2 from x0: x = x0 / (1 - x0 t), infinite at t = 1 / x0."""

    class Params(BlockParams):
        x0: float = param(1.0, "-", "initial value", gt=0)

    outputs = (Port("x", unit="-"),)
    states = ("x",)
    state_outputs = {"x": "x"}
    feedthrough = {}

    def initial_state(self, p):
        return (p.x0,)

    def output(self, t, x, u, p):
        return (x[0],)

    def derivatives(self, t, x, u, p):
        return (x[0] * x[0],)


@register("_test_sliding")
class Sliding(Block):
    """x' = -m, m = sign of x held as a mode and flipped at x = 0: an ideal relay loop (chatters)."""

    class Params(BlockParams):
        x0: float = param(1.0, "-", "initial value", gt=0)

    outputs = (Port("x", unit="-"), Port("m", unit="-"))
    states = ("x",)
    discrete_states = ("m",)
    feedthrough = {}
    events = (Event("zero", direction=0),)

    def initial_state(self, p):
        return (p.x0,)

    def initial_discrete_state(self, p):
        return (1.0,)

    def output(self, t, x, u, p):
        return (x[0], x[1])

    def derivatives(self, t, x, u, p):
        return (-x[1],)

    def event(self, t, x, u, p):
        return (x[0],)

    def reset(self, t, x, u, p, i):
        return (x[0], -x[1])


@register("_test_fall")
class Fall(Block):
    """h'' = -g from h0, stopping the run when h reaches 0 (a terminal event)."""

    class Params(BlockParams):
        g: float = param(9.81, "m/s^2", "gravity", gt=0)
        h0: float = param(1.0, "m", "drop height", gt=0)

    outputs = (Port("h", unit="m"),)
    states = ("h", "v")
    feedthrough = {}
    events = (Event("ground", direction=-1, terminal=True),)

    def initial_state(self, p):
        return (p.h0, 0.0)

    def output(self, t, x, u, p):
        return (x[0],)

    def derivatives(self, t, x, u, p):
        return (x[1], -p.g)

    def event(self, t, x, u, p):
        return (x[0],)
