"""Classic test oscillators: the Van der Pol oscillator (stiff for large mu)."""

from __future__ import annotations

from types import SimpleNamespace

from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = ["VanDerPol"]


@register("van_der_pol")
class VanDerPol(Block):
    """x'' = mu (1 - x^2) x' - x: the Van der Pol oscillator, states x and v = x'.

    For mu of order 1 a smooth limit cycle (period ~6.66 s at mu = 1); for mu >> 1 a relaxation
    oscillation with slow phases and jumps lasting ~1/mu, the classic stiff test problem (the
    period grows as (3 - 2 ln 2) mu). Written in the unscaled form above, as
    ``scipy.integrate.solve_ivp`` users write it, so a run compares with it directly.

    Parameters
    ----------
    mu : float, -
        Damping nonlinearity (>= 0; 0: the harmonic oscillator x'' = -x).
    x0, v0 : float, m and m/s
        Initial state.

    Ports
    -----
    outputs: ``x`` (m), ``v`` (m/s).

    Examples
    --------
    .. code-block:: yaml

        osc: {type: van_der_pol, params: {mu: 1000.0, x0: 2.0}}
        # sim: {solver: radau5, t_end: 3000.0, dt: 1.0}
    """

    class Params(BlockParams):
        mu: float = param(1.0, "-", "nonlinear damping mu", ge=0)
        x0: float = param(2.0, "m", "initial x")
        v0: float = param(0.0, "m/s", "initial x'")

    outputs = (Port("x", unit="m", description="position"), Port("v", unit="m/s", description="velocity"))
    states = ("x", "v")
    state_outputs = {"x": "x", "v": "v"}
    feedthrough = {}

    def initial_state(self, p: SimpleNamespace) -> tuple:
        return (p.x0, p.v0)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0], x[1])

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[1], p.mu * (1.0 - x[0] * x[0]) * x[1] - x[0])
