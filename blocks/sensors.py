"""Noisy sensors: accelerometer and suspension-deflection potentiometer (paper-notes, sensors item).

The paper names the sensors (two accelerations and the deflection feed its Kalman filter) but
gives no noise figures; the defaults are paper-notes' choices.
"""

from __future__ import annotations

from types import SimpleNamespace

from runner.block import Block, BlockParams, Port, Signals, param, register
from runner.strict import SEED_LIMIT

__all__ = ["Accelerometer", "Potentiometer"]


class _AdditiveNoiseSensor(Block):
    """m = s + bias + std w, one standard normal w per runner step (held during the step)."""

    noise = ("w",)
    feedthrough = None  # set per class: the measurement reads the true signal directly

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, w: Signals) -> Signals:
        return (u[0] + p.bias + p.std * w[0],)


@register("accelerometer")
class Accelerometer(_AdditiveNoiseSensor):
    """Accelerometer with additive white Gaussian noise and a constant bias.

    m = a + bias + std w,   w ~ N(0, 1), drawn once per runner step

    The noise is white per sample (std per sample, not a spectral density): its std does not
    change with dt, its spectral density does (std^2 dt).

    Parameters
    ----------
    std : float, m/s^2
        Noise standard deviation per sample (0.05, paper-notes, for a 1 kHz sample).
    bias : float, m/s^2
        Constant offset (0).
    seed : int or None
        Seed of this sensor's noise stream (None: derived from the diagram's ``sim.seed``).

    Ports
    -----
    inputs: ``a`` (m/s^2) true acceleration. outputs: ``m`` (m/s^2) measurement, reads ``a``.

    Examples
    --------
    .. code-block:: yaml

        acc_s: {type: accelerometer, params: {std: 0.05, seed: 11}}
        # connections: {from: car.zs_ddot, to: acc_s.a}, {from: acc_s.m, to: kf.a_s}
    """

    class Params(BlockParams):
        std: float = param(0.05, "m/s^2", "noise standard deviation per sample", ge=0)
        bias: float = param(0.0, "m/s^2", "constant offset")
        seed: int | None = param(
            None, "-", "seed of this block's noise stream, in [0, 2^63)", ge=0, lt=SEED_LIMIT
        )

    inputs = (Port("a", unit="m/s^2", description="true acceleration"),)
    outputs = (Port("m", unit="m/s^2", description="measured acceleration"),)
    feedthrough = {"m": ("a",)}


@register("potentiometer")
class Potentiometer(_AdditiveNoiseSensor):
    """Suspension-deflection potentiometer with additive white Gaussian noise and a bias.

    m = d + bias + std w,   w ~ N(0, 1), drawn once per runner step

    Parameters
    ----------
    std : float, m
        Noise standard deviation per sample (0.5e-3, paper-notes).
    bias : float, m
        Constant offset (0).
    seed : int or None
        Seed of this sensor's noise stream (None: derived from the diagram's ``sim.seed``).

    Ports
    -----
    inputs: ``d`` (m) true deflection zs - zus. outputs: ``m`` (m) measurement, reads ``d``.

    Examples
    --------
    .. code-block:: yaml

        pot: {type: potentiometer, params: {std: 5.0e-4, seed: 12}}
        # connections: {from: car.deflection, to: pot.d}, {from: pot.m, to: kf.d}
    """

    class Params(BlockParams):
        std: float = param(0.5e-3, "m", "noise standard deviation per sample", ge=0)
        bias: float = param(0.0, "m", "constant offset")
        seed: int | None = param(
            None, "-", "seed of this block's noise stream, in [0, 2^63)", ge=0, lt=SEED_LIMIT
        )

    inputs = (Port("d", unit="m", description="true deflection"),)
    outputs = (Port("m", unit="m", description="measured deflection"),)
    feedthrough = {"m": ("d",)}
