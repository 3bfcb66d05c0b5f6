"""The linear active quarter-car model (paper, section 1)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from pydantic import model_validator

from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = [
    "QuarterCarParams",
    "QuarterCar",
    "suspension_accelerations",
    "tyre_force",
    "road_inputs",
    "car_ports",
]


class QuarterCarParams(BlockParams):
    """Masses, spring and damper of the quarter car (paper, section 1, values after its ref. 17)."""

    ms: float = param(285.0, "kg", "sprung mass", gt=0)
    mus: float = param(41.0, "kg", "unsprung mass", gt=0)
    Ks: float = param(17765.0, "N/m", "suspension spring stiffness", gt=0)
    Cs: float = param(535.0, "N s/m", "suspension damping", ge=0)
    Kus: float = param(190125.0, "N/m", "tyre stiffness", gt=0)
    Cus: float = param(0.0, "N s/m", "tyre damping (needs zr_dot_input when > 0)", ge=0)
    zr_dot_input: bool = param(False, "-", "add an input zr_dot for the tyre damping Cus")
    travel_limit: float = param(
        0.3,
        "m",
        "suspension travel bound: |deflection| beyond it stops the run (.inf: none)",
        gt=0,
        allow_nonfinite=True,
    )

    @model_validator(mode="after")
    def _tyre_damping_needs_rate(self):
        if self.Cus > 0 and not self.zr_dot_input:
            raise ValueError(
                "Cus > 0 needs the road rate: set zr_dot_input: true and connect zr_dot "
                "(bump_road has one; an ISO 8608 road has no finite rate, keep Cus = 0 there)"
            )
        return self


def suspension_accelerations(x, zr, zr_dot, f, p):
    """(zs_ddot, zus_ddot) of the two masses under an actuator force ``f`` (+ on the body).

    x = (zs, zs_dot, zus, zus_dot, ...); ``zr_dot`` None means no tyre damping term (Cus = 0).
    Shared by the linear and the hydraulic car.
    """
    zs, zs_dot, zus, zus_dot = x[0], x[1], x[2], x[3]
    f_s = p.Ks * (zs - zus) + p.Cs * (zs_dot - zus_dot)  # suspension force on the wheel (+ up)
    f_t = tyre_force(x, zr, zr_dot, p)
    zs_ddot = (-f_s + f) / p.ms  # QCM, section 1, first equation
    zus_ddot = (f_s - f_t - f) / p.mus  # QCM, section 1, second equation
    return zs_ddot, zus_ddot


def tyre_force(x, zr, zr_dot, p):
    """Kus (zus - zr) + Cus (zus_dot - zr_dot); ``zr_dot`` None: the spring alone (Cus = 0)."""
    f_t = p.Kus * (x[2] - zr)  # tyre spring
    if zr_dot is not None:  # tyre damping, only wired when asked for (Cus > 0 needs it)
        f_t = f_t + p.Cus * (x[3] - zr_dot)
    return f_t


def road_inputs(u):
    """(zr, zr_dot) of a car's inputs (zr, actuator, [zr_dot]); zr_dot None when not wired.

    The input count is the structure: ``len(u)`` is fixed at build (compiled code prunes on it).
    """
    return u[0], (u[2] if len(u) > 2 else None)


def car_ports(params, extra_inputs_after=()):
    """Inputs of a car: zr, the actuator input(s), then zr_dot when asked for."""
    ins = (Port("zr", unit="m", description="road height"),) + tuple(extra_inputs_after)
    if params.zr_dot_input:
        ins = ins + (Port("zr_dot", unit="m/s", description="road height rate (tyre damping)"),)
    return ins


MECH_OUTPUTS = (
    Port("zs", unit="m", description="sprung mass (body) displacement"),
    Port("zs_dot", unit="m/s", description="body velocity"),
    Port("zus", unit="m", description="unsprung mass (wheel) displacement"),
    Port("zus_dot", unit="m/s", description="wheel velocity"),
    Port("zs_ddot", unit="m/s^2", description="body acceleration"),
    Port("zus_ddot", unit="m/s^2", description="wheel acceleration"),
    Port("deflection", unit="m", description="suspension deflection zs - zus"),
    Port("deflection_rate", unit="m/s", description="zs_dot - zus_dot"),
    Port("tire_force", unit="N", description="dynamic tyre force Kus (zus - zr) + Cus (zus_dot - zr_dot)"),
)


@register("quarter_car")
class QuarterCar(Block):
    """Linear active quarter-car model (paper, section 1).

    ms zs''  = -Ks (zs - zus) - Cs (zs' - zus') + u
    mus zus'' = Ks (zs - zus) + Cs (zs' - zus') - Kus (zus - zr) - Cus (zus' - zr') - u

    Displacements are measured from static equilibrium (gravity does not appear). ``u`` is the
    actuator force between body (+) and wheel (-). The tyre damping Cus (0 in the paper) needs the
    road rate zr'; an ISO 8608 road has none (its rate is white noise), so Cus > 0 requires
    ``zr_dot_input: true``, which adds a third input ``zr_dot`` (bump_road provides one).

    Parameters
    ----------
    ms, mus : float, kg
        Sprung and unsprung mass (285, 41).
    Ks, Cs : float, N/m and N s/m
        Suspension spring and damper (17765, 535).
    Kus, Cus : float, N/m and N s/m
        Tyre stiffness and damping (190125, 0).
    zr_dot_input : bool
        Add the input ``zr_dot`` (needed when Cus > 0).
    travel_limit : float, m
        Suspension travel bound (0.3): a run whose ``deflection`` leaves +-travel_limit stops
        with status ``limit`` (``.inf``: no bound; ``--no-limits`` runs through).

    Ports
    -----
    inputs: ``zr`` (m) road height, ``u`` (N) actuator force, [``zr_dot`` (m/s)].
    outputs: ``zs``, ``zs_dot``, ``zus``, ``zus_dot``, ``zs_ddot``, ``zus_ddot``, ``deflection``
    = zs - zus, ``deflection_rate`` = zs' - zus', ``tire_force`` = Kus (zus - zr) + Cus (zus' - zr').

    Feedthrough: positions, velocities and deflection read only the state; ``zs_ddot`` reads ``u``;
    ``zus_ddot`` reads ``zr``, ``u`` (and ``zr_dot``); ``tire_force`` reads ``zr`` (and ``zr_dot``).

    States
    ------
    zs (m), zs_dot (m/s), zus (m), zus_dot (m/s), all 0 at t = 0 (static equilibrium).

    Examples
    --------
    .. code-block:: yaml

        car: {type: quarter_car, params: {ms: 285.0}}
        # connections: {from: road.zr, to: car.zr}, {from: ctrl.u, to: car.u}
    """

    Params = QuarterCarParams

    def output_bounds(self, params: BlockParams) -> dict[str, tuple[float, float]]:
        """The suspension travel: |deflection| <= travel_limit (runner.limits)."""
        return {"deflection": (-params.travel_limit, params.travel_limit)}

    outputs = MECH_OUTPUTS
    states = ("zs", "zs_dot", "zus", "zus_dot")
    state_outputs = {s: s for s in states}

    def configure(self, params: BlockParams) -> None:
        self.inputs = car_ports(params, (Port("u", unit="N", description="actuator force"),))
        road = ("zr", "zr_dot") if params.zr_dot_input else ("zr",)
        self.feedthrough = {"zs_ddot": ("u",), "zus_ddot": road + ("u",), "tire_force": road}

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        return {k: float(getattr(params, k)) for k in ("ms", "mus", "Ks", "Cs", "Kus", "Cus")}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, u[1], p)
        return (x[1], zs_ddot, x[3], zus_ddot)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        zs, zs_dot, zus, zus_dot = x
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, u[1], p)
        tire = tyre_force(x, zr, zr_dot, p)
        return (zs, zs_dot, zus, zus_dot, zs_ddot, zus_ddot, zs - zus, zs_dot - zus_dot, tire)
