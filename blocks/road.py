"""Road profiles: the ISO 8608 random road and a train of (1 - cos) bumps (paper, section 5.2).

Both are source blocks: they have no input and drive a car's ``zr`` input.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from runner.block import EVERY_STEP, Block, BlockParams, Port, Signals, param, register
from runner.strict import SEED_LIMIT

__all__ = ["ISO8608_CLASSES", "PAPER_GQ", "Iso8608Road", "Bump", "BumpRoad", "iso8608_gq"]

# ISO 8608 road classes: geometric mean of the displacement PSD Gd(n0) at n0 = 0.1 cycles/m
# (m^3). Each class spans a factor 4 (A: 16e-6, B: 64e-6, ...; bounds at 2x and x/2).
ISO8608_CLASSES: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}

# The paper's "class C" value (section 5.2). It is the C/D class boundary in ISO 8608, not the
# class C geometric mean (256e-6); see paper-notes, road item.
PAPER_GQ = 512e-6


def iso8608_gq(road_class: str) -> float:
    """Geometric-mean Gd(n0) of an ISO 8608 class 'A'..'H' (m^3)."""
    try:
        return ISO8608_CLASSES[road_class.upper()]
    except KeyError:
        raise ValueError(f"unknown ISO 8608 road class {road_class!r}; use one of A-H") from None


@register("iso8608_road")
class Iso8608Road(Block):
    """ISO 8608 random road as a first-order filtered white noise (paper, section 5.2).

    q' = -2 pi f0 q + 2 pi n0 sqrt(Gq(n0) v) sqrt(intensity) w(t),    zr = q,    f0 = n00 v

    ``w`` is unit-intensity white noise. The road is stepped exactly (an Ornstein-Uhlenbeck step,
    one standard-normal draw per runner step, never one per solver stage)::

        q[k+1] = phi q[k] + sigma_d w[k],   phi = exp(-a dt),   sigma_d = b sqrt((1 - phi^2) / (2 a))

    with a = 2 pi f0, b = 2 pi n0 sqrt(Gq v intensity) (sigma_d = b sqrt(dt) when f0 = 0). The
    one-sided time-domain PSD of zr is 2 intensity Gq n0^2 v / (f^2 + f0^2) (m^2/Hz): above f0 it is
    2 intensity x ISO's Gd(n0) (n/n0)^-2 seen at speed v (n = f / v), so ``intensity = 0.5`` matches
    ISO 8608. The stationary variance is pi intensity Gq n0^2 v / f0 (m^2).

    Parameters
    ----------
    road_class : str or None
        ISO 8608 class 'A'..'H'; Gq is then the class geometric mean Gd(n0) = 16e-6 x 4^i m^3
        (A 16e-6, B 64e-6, C 256e-6, D 1024e-6, ...).
    Gq : float or None, m^3
        Roughness Gd(n0) given directly (exclusive with ``road_class``). If neither is given, the
        paper's value 512e-6 (which the paper calls class C; it is the C/D boundary).
    n0 : float, cycles/m
        Reference spatial frequency (0.1).
    n00 : float, cycles/m
        Low-frequency corner, f0 = n00 v (0.011, the lower end of the ISO 8608 range; 0 gives a
        random walk).
    v : float, m/s
        Vehicle speed (15 m/s = 54 km/h, paper).
    intensity : float
        Two-sided PSD of ``w``. Default 0.5 (the tuned preset: matches ISO 8608's PSD); the paper
        preset is 1 (twice ISO's PSD).
    seed : int or None
        Seed of this block's noise stream (None: derived from the diagram's ``sim.seed``).

    Ports
    -----
    outputs: ``zr`` (m), road height under the tyre. No inputs.

    States
    ------
    discrete ``q`` (m), updated every runner step (``sample_time = EVERY_STEP``); q(0) = 0, so the
    road settles to stationarity within a few 1 / (2 pi f0) (about 1 s at 54 km/h).

    Examples
    --------
    .. code-block:: yaml

        road: {type: iso8608_road, params: {road_class: C, v: 15.0, seed: 3}}
    """

    class Params(BlockParams):
        road_class: Literal["A", "B", "C", "D", "E", "F", "G", "H"] | None = param(
            None, "-", "ISO 8608 class A-H (Gq = class geometric mean)"
        )
        Gq: float | None = param(
            None, "m^3", "roughness Gd(n0), exclusive with road_class (neither: the paper's 512e-6)", gt=0
        )
        n0: float = param(0.1, "cycles/m", "reference spatial frequency", gt=0)
        n00: float = param(0.011, "cycles/m", "low-frequency corner (f0 = n00 v)", ge=0)
        v: float = param(15.0, "m/s", "vehicle speed (54 km/h)", gt=0)
        intensity: float = param(0.5, "-", "two-sided PSD of w (0.5 matches ISO; paper preset 1)", ge=0)
        seed: int | None = param(
            None, "-", "seed of this block's noise stream, in [0, 2^63)", ge=0, lt=SEED_LIMIT
        )

        @field_validator(
            "road_class",
            mode="before",
            json_schema_input_type=Literal[
                "A", "B", "C", "D", "E", "F", "G", "H", "a", "b", "c", "d", "e", "f", "g", "h"
            ]
            | None,
        )
        @classmethod
        def _upper(cls, v):
            return v.upper() if isinstance(v, str) else v

        @model_validator(mode="after")
        def _one_roughness(self):
            if self.road_class is not None and self.Gq is not None:
                raise ValueError("give either road_class or Gq, not both")
            return self

        @property
        def gq(self) -> float:
            """The roughness Gd(n0) in use (m^3)."""
            if self.Gq is not None:
                return self.Gq
            if self.road_class is not None:
                return ISO8608_CLASSES[self.road_class]
            return PAPER_GQ

    outputs = (Port("zr", unit="m", description="road height"),)
    discrete_states = ("q",)
    noise = ("w",)
    feedthrough = {}  # zr is the held state
    sample_time = EVERY_STEP

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        a = 2.0 * math.pi * params.n00 * params.v  # 2 pi f0, rad/s
        b = 2.0 * math.pi * params.n0 * math.sqrt(params.gq * params.v * params.intensity)
        if a > 0.0:
            phi = math.exp(-a * dt)
            sigma_d = b * math.sqrt(-math.expm1(-2.0 * a * dt) / (2.0 * a))
            var = b * b / (2.0 * a)
        else:  # f0 = 0: a random walk, no stationary variance
            phi, sigma_d, var = 1.0, b * math.sqrt(dt), math.inf
        return {
            "a": a,
            "b": b,
            "phi": phi,
            "sigma_d": sigma_d,
            "variance": var,
            "Gq": params.gq,
            "n0": params.n0,
            "n00": params.n00,
            "v": params.v,
            "intensity": params.intensity,
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, w: Signals) -> Signals:
        return (x[0],)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, w: Signals) -> Signals:
        return (p.phi * x[0] + p.sigma_d * w[0],)  # exact OU step


class Bump(BlockParams):
    """One (1 - cos) bump: start time ``t1`` and either a ``length`` (m) or a ``duration`` (s)."""

    t1: float = param(..., "s", "start time", ge=0)
    length: float | None = param(None, "m", "bump length along the road (default: the block's)", gt=0)
    duration: float | None = param(None, "s", "bump duration, exclusive with length", gt=0)
    h: float | None = param(None, "m", "height (default: the block's h)")

    @model_validator(mode="after")
    def _one_extent(self):
        if self.length is not None and self.duration is not None:
            raise ValueError("give a bump either a length or a duration, not both")
        return self


_T1 = Annotated[float, Field(ge=0)]  # a bump given by its start time alone (s)


@register("bump_road")
class BumpRoad(Block):
    """A train of (1 - cos) bumps, the paper's road shock (paper, section 5.2).

    zr = 0.5 h (1 - cos(wb (t - t1)))  for t1 <= t <= t2,  0 otherwise,  wb = 2 pi / (t2 - t1)

    summed over the bumps (overlapping bumps add), with t2 = t1 + length / v or t1 + duration.
    The paper prints the shock as the noise input w_d and gives no length; here it is the road
    profile (paper-notes, bump item), 5 m long by default (1/3 s at 54 km/h). zr and its slope are
    continuous at t1 and t2; the curvature jumps there.

    Parameters
    ----------
    bumps : list
        Bumps, each a start time t1 (s) or a mapping {t1, length (m) | duration (s), h (m)}.
        Default: one bump at t1 = 1 s.
    h : float, m
        Height of bumps that give none (0.1 m, paper). Negative: a pothole.
    length : float, m
        Length of bumps that give neither length nor duration (5 m).
    v : float, m/s
        Vehicle speed, converts lengths to durations (15 m/s = 54 km/h).

    Ports
    -----
    outputs: ``zr`` (m), ``zr_dot`` (m/s) = 0.5 h wb sin(wb (t - t1)) on each bump. No inputs,
    no states.

    Examples
    --------
    .. code-block:: yaml

        bumps: {type: bump_road, params: {bumps: [2.0, 4.0, {t1: 6.0, length: 3.0, h: 0.05}]}}
    """

    class Params(BlockParams):
        bumps: list[Bump] = param([Bump(t1=1.0)], "-", "bumps: start times or {t1, length|duration, h}")
        h: float = param(0.1, "m", "default bump height")
        length: float = param(5.0, "m", "default bump length", gt=0)
        v: float = param(15.0, "m/s", "vehicle speed", gt=0)

        # the schema (`blockrun schema`) shows the shorthand this validator accepts
        @field_validator("bumps", mode="before", json_schema_input_type=_T1 | list[_T1 | Bump])
        @classmethod
        def _times(cls, v):
            if isinstance(v, (int, float)):
                v = [v]
            if isinstance(v, (list, tuple)):
                return [
                    {"t1": b} if isinstance(b, (int, float)) and not isinstance(b, bool) else b for b in v
                ]
            return v

    outputs = (
        Port("zr", unit="m", description="road height"),
        Port("zr_dot", unit="m/s", description="road height rate"),
    )
    feedthrough = {}
    # the bumps become one constant tuple per compiled batch; h, length and v enter it
    structural = ("bumps", "h", "length", "v")

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        bumps = []
        for b in params.bumps:
            length = b.length if b.length is not None else params.length
            dur = b.duration if b.duration is not None else length / params.v
            h = b.h if b.h is not None else params.h
            bumps.append((float(b.t1), float(b.t1) + dur, float(h), 2.0 * math.pi / dur))
        return {"bumps": tuple(bumps)}  # (t1, t2, h, wb) per bump

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr = 0.0
        zr_dot = 0.0
        for t1, t2, h, wb in p.bumps:  # only the active bumps cost
            if t1 <= t <= t2:
                ph = wb * (t - t1)
                zr += 0.5 * h * (1.0 - math.cos(ph))  # paper, section 5.2
                zr_dot += 0.5 * h * wb * math.sin(ph)
        return (zr, zr_dot)
