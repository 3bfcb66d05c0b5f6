"""Discrete-time linear systems: a transfer function in z and a state-space model, sampled every Ts.

Both follow Simulink's discrete blocks: at each sample hit t_k = k Ts the output is computed from
the state before the update (y[k] = C x[k] + D u[k], with u sampled at t_k), then the state is
updated (x[k+1] = A x[k] + B u[k]); between hits the output is held. The state starts at x0
(zero unless given), so the first output, at t = 0, is C x0 + D u(0). ``sample_time`` must be a
whole number of runner steps (checked when the run is built).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from runner import ops
from runner.block import BlockParams, Signals, param, register

from .generic import StateSpace, TransferFunction, _Linear, linear_outputs

__all__ = ["DiscreteStateSpace", "DiscreteTransferFunction"]

_TS_DOC = "sampling period Ts (a multiple of the runner step dt)"


class _DiscreteLinear(_Linear):
    """x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k]: ``_Linear``'s ports and feedthrough,
    its states as discrete states updated every ``sample_time``."""

    def configure(self, params: BlockParams) -> None:
        super().configure(params)
        self.discrete_states, self.states = self.states, ()
        self.sample_time = params.sample_time

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return tuple(p.x0) if p.x0 is not None else (0.0,) * len(self.discrete_states)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xu = x + ops.unstack(u[0], p.u_index)
        return linear_outputs(ops.linear_map(p.CD, xu, p.zeros_q, 0.0, 1.0))  # C x + D u

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xu = x + ops.unstack(u[0], p.u_index)
        return ops.linear_map(p.AB, xu, p.zeros_n, 0.0, 1.0)  # A x + B u, row by row


@register("discrete_transfer_function")
class DiscreteTransferFunction(_DiscreteLinear):
    """Y(z)/U(z) = num(z) / den(z) (SISO, proper, descending powers of z), sampled every sample_time.

    Realised in controllable canonical form (``scipy.signal.tf2ss``), zero initial state. At
    each hit the output is computed from the state before the update (Simulink's order) and held
    until the next hit; ``y`` reads ``u`` directly only when len(num) = len(den) (after leading
    zeros are dropped), i.e. when the direct term num[0] / den[0] is not zero. So
    ``num: [1], den: [1, 0]`` (1 / z) is a one-sample delay, and ``num: [0.1], den: [1, -0.9]``
    is y[k+1] = 0.9 y[k] + 0.1 u[k].

    .. code-block:: yaml

        pi: {type: discrete_transfer_function, params: {num: [1.05, -1.0], den: [1.0, -1.0], sample_time: 0.05}}
    """

    structural = ("num", "den", "sample_time")  # the order, feedthrough and period follow from them

    class Params(TransferFunction.Params):
        num: list[float] = param([0.1], "-", "numerator coefficients, highest power of z first", min_length=1)
        den: list[float] = param(
            [1.0, -0.9], "-", "denominator coefficients, highest power of z first", min_length=1
        )
        sample_time: float = param(0.01, "s", _TS_DOC, gt=0)

    def _abcd(self, params: BlockParams) -> tuple[np.ndarray, ...]:
        return TransferFunction._abcd(self, params)


@register("discrete_state_space")
class DiscreteStateSpace(_DiscreteLinear):
    """x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k], sampled every sample_time; x[0] = x0.

    ``u`` has width m (the columns of B) and ``y`` width p (the rows of C; scalar when 1); with
    p > 1 the rows are also the scalar outputs ``y1..yp``, each reading ``u`` directly only if
    its row of D is non-zero (so a loop may close through a row whose D is zero). At each hit the
    output is computed from the state before the update and held until the next hit.

    .. code-block:: yaml

        ctrl: {type: discrete_state_space, params: {A: [[1, 0.01], [0, 1]], B: [[0], [0.01]], C: [[1, 0]], sample_time: 0.01}}
    """

    structural = ("A", "B", "C", "D", "sample_time")  # dimensions, feedthrough and period

    class Params(StateSpace.Params):
        A: list[list[float]] = param([[0.9]], "-", "state matrix (n x n)")
        B: list[list[float]] = param([[0.1]], "-", "input matrix (n x m)")
        C: list[list[float]] = param([[1.0]], "-", "output matrix (p x n)")
        sample_time: float = param(0.01, "s", _TS_DOC, gt=0)

    def _abcd(self, params: BlockParams) -> tuple[np.ndarray, ...]:
        return StateSpace._abcd(self, params)
