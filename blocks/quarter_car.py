"""The linear active quarter-car model (paper, section 1), optionally with a tyre that can leave
the road and elastic bump stops (events; docs/events.md)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from pydantic import model_validator

from runner import ops
from runner.block import Block, BlockParams, Event, Port, Signals, param, register

__all__ = [
    "GRAVITY",
    "QuarterCarParams",
    "QuarterCar",
    "suspension_accelerations",
    "contact_accelerations",
    "contact_rates",
    "ContactEvents",
    "tyre_force",
    "road_inputs",
    "car_ports",
]

GRAVITY = 9.81  # m/s^2: the static tyre load (ms + mus) g of the unilateral tyre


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
        "suspension travel bound: |deflection| beyond it stops the run (.inf: none); "
        "with bump_stops, where the stops engage",
        gt=0,
        allow_nonfinite=True,
    )
    tyre_contact: bool = param(
        False, "-", "unilateral tyre: the wheel lifts off when the contact force would pull (events)"
    )
    bump_stops: bool = param(
        False, "-", "elastic stops beyond +-travel_limit (events) instead of stopping the run there"
    )
    k_stop: float = param(1.0e5, "N/m", "bump stop stiffness (bump_stops)", ge=0)
    c_stop: float = param(1.0e3, "N s/m", "bump stop damping (bump_stops)", ge=0)

    @model_validator(mode="after")
    def _tyre_damping_needs_rate(self):
        if self.Cus > 0 and not self.zr_dot_input:
            raise ValueError(
                "Cus > 0 needs the road rate: set zr_dot_input: true and connect zr_dot "
                "(bump_road has one; an ISO 8608 road has no finite rate, keep Cus = 0 there)"
            )
        return self

    @model_validator(mode="after")
    def _contact_options(self):
        if self.tyre_contact and self.Cus > 0:
            raise ValueError(
                "tyre_contact models the tyre as a spring that can leave the road: it needs Cus = 0 "
                "(a damper would pull the wheel back before it lands)"
            )
        if self.bump_stops and not self.travel_limit < float("inf"):
            raise ValueError("bump_stops engage at +-travel_limit: give a finite travel_limit")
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


def contact_accelerations(x, zr, zr_dot, f, p):
    """(zs_ddot, zus_ddot, f_t, f_stop) with the modes at the end of ``x`` (``CONTACT_MODES``).

    As :func:`suspension_accelerations`, plus the bump stops' force ``f_stop`` (between body and
    wheel, like the spring: + pushes the wheel up and the body down) while a stop is engaged, and
    the tyre force ``f_t`` = (ms + mus) g while the wheel is airborne (the road carries nothing:
    the dynamic force is minus the static load).
    """
    zs, zs_dot, zus, zus_dot = x[0], x[1], x[2], x[3]
    airborne, stop = x[-4], x[-2]
    d, d_dot = zs - zus, zs_dot - zus_dot
    f_stop = ops.where(
        stop > 0.5,
        p.k_stop * (d - p.travel_limit) + p.c_stop * d_dot,
        ops.where(stop < -0.5, p.k_stop * (d + p.travel_limit) + p.c_stop * d_dot, 0.0),
    )
    f_s = p.Ks * d + p.Cs * d_dot + f_stop  # suspension and stop force on the wheel (+ up)
    f_t = ops.where(airborne > 0.5, p.N0, tyre_force(x, zr, zr_dot, p))
    zs_ddot = (-f_s + f) / p.ms
    zus_ddot = (f_s - f_t - f) / p.mus
    return zs_ddot, zus_ddot, f_t, f_stop


class ContactEvents:
    """``event`` and ``reset`` of a car with ``tyre_contact`` or ``bump_stops`` (a mixin).

    Written without module-level helpers: the compiled backend compiles a block's event and
    reset functions from their own source. x ends with the modes (airborne, lift_offs, stop,
    stop_hits); u[0] is zr.
    """

    def event(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        """``CONTACT_EVENTS``' values: the contact force twice (lift-off, landing), d - L twice,
        d + L twice (d = zs - zus, L = travel_limit); 1.0 for an option that is off."""
        n = p.N0 - p.Kus * (x[2] - u[0]) if p.tyre_contact else 1.0
        d = x[0] - x[2]
        ext = d - p.travel_limit if p.bump_stops else 1.0
        comp = d + p.travel_limit if p.bump_stops else 1.0
        return (n, n, ext, ext, comp, comp)

    def reset(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, i: int) -> Signals:
        """The modes after event ``i``; the continuous states do not jump."""
        airborne, lift_offs, stop, hits = x[-4], x[-3], x[-2], x[-1]
        if i == 0:  # lift-off
            airborne, lift_offs = 1.0, lift_offs + 1.0
        elif i == 1:  # landing
            airborne = 0.0
        elif i == 2:  # the extension (rebound) stop engages
            stop, hits = 1.0, hits + 1.0
        elif i == 4:  # the compression (bump) stop engages
            stop, hits = -1.0, hits + 1.0
        else:  # a stop releases
            stop = 0.0
        return x[:-4] + (airborne, lift_offs, stop, hits)


CONTACT_EVENTS = (
    Event("lift_off", -1, description="tyre contact force (ms + mus) g - Kus (zus - zr) falls through 0"),
    Event("landing", 1, description="the contact force the tyre would have rises through 0"),
    Event("extension_stop", 1, description="deflection - travel_limit rises through 0"),
    Event("extension_stop_release", -1, description="deflection - travel_limit falls through 0"),
    Event("compression_stop", -1, description="deflection + travel_limit falls through 0"),
    Event("compression_stop_release", 1, description="deflection + travel_limit rises through 0"),
)
CONTACT_STATES = ("time_airborne", "time_on_stops")  # s: their derivatives are airborne and |stop|
CONTACT_MODES = ("airborne", "lift_offs", "stop", "stop_hits")
CONTACT_OUTPUTS = (
    Port("airborne", unit="-", description="1 while the wheel is off the road (tyre_contact), else 0"),
    Port("lift_offs", unit="-", description="number of lift-offs so far"),
    Port("time_airborne", unit="s", description="time spent off the road so far (a state: exact)"),
    Port("stop", unit="-", description="+1 extension stop engaged, -1 compression stop, 0 none"),
    Port("stop_hits", unit="-", description="number of times a bump stop engaged so far"),
    Port("time_on_stops", unit="s", description="time spent with a bump stop engaged so far (a state)"),
    Port("contact_force", unit="N", description="road's force on the tyre, (ms + mus) g - tire_force"),
    Port("stop_force", unit="N", description="bump stops' force on the wheel (+ up; on the body -)"),
)


def contact_structure(block, params, n_mech: int) -> None:
    """Add the contact states, modes, outputs and events to a car ``block`` when asked for.

    ``n_mech`` is the number of the car's own continuous states; the contact layout appends the
    states ``CONTACT_STATES`` and the modes ``CONTACT_MODES`` (so ``len(x)`` tells the functions
    which layout they have: compiled code prunes on it).
    """
    if not (params.tyre_contact or params.bump_stops):
        return
    road = ("zr", "zr_dot") if params.zr_dot_input else ("zr",)
    block.states = block.states + CONTACT_STATES
    block.state_outputs = {**block.state_outputs, **{s: s for s in CONTACT_STATES}}
    block.discrete_states = CONTACT_MODES
    block.outputs = block.outputs + CONTACT_OUTPUTS
    block.feedthrough = {**block.feedthrough, "contact_force": road}
    block.events = CONTACT_EVENTS
    assert len(block.states) == n_mech + len(CONTACT_STATES)


def contact_params(params) -> dict[str, Any]:
    """What the contact functions read from ``p``."""
    return {
        "tyre_contact": bool(params.tyre_contact),
        "bump_stops": bool(params.bump_stops),
        "N0": (float(params.ms) + float(params.mus)) * GRAVITY,
        "travel_limit": float(params.travel_limit),
        "k_stop": float(params.k_stop),
        "c_stop": float(params.c_stop),
    }


def contact_outputs(x, f_t, f_stop, p) -> tuple:
    """``CONTACT_OUTPUTS``: (airborne, lift_offs, time_airborne, stop, stop_hits, time_on_stops,
    contact_force, stop_force)."""
    return (x[-4], x[-3], x[-6], x[-2], x[-1], x[-5], p.N0 - f_t, f_stop)


def contact_rates(x) -> tuple:
    """The derivatives of ``CONTACT_STATES``: (airborne, |stop|)."""
    return (x[-4], ops.abs(x[-2]))


def travel_bounds(params) -> tuple[float, float]:
    """The deflection bound of runner.limits: +-travel_limit, none when the bump stops take it."""
    if params.bump_stops:
        return (-float("inf"), float("inf"))
    return (-params.travel_limit, params.travel_limit)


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
class QuarterCar(ContactEvents, Block):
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
        with status ``limit`` (``.inf``: no bound; ``--no-limits`` runs through). With
        ``bump_stops``, where the stops engage (the run goes on).
    tyre_contact, bump_stops : bool
        The unilateral tyre and the elastic bump stops (False, False; see below).
    k_stop, c_stop : float, N/m and N s/m
        Bump stop stiffness and damping (1e5, 1e3), used with ``bump_stops``.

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

    Tyre contact and bump stops (both off by default: the car above, bit for bit)
    ----------------------------------------------------------------------------
    ``tyre_contact: true`` makes the tyre unilateral. The road's force on the tyre is the static
    load plus the dynamic part, N = (ms + mus) g - Kus (zus - zr) (g = 9.81 m/s^2; needs Cus = 0);
    the event ``lift_off`` is N falling through 0: from there the wheel flies (the tyre carries
    nothing, the dynamic tyre force is -(ms + mus) g, held) until ``landing``, N rising through 0
    again (the tyre spring touches the road). ``bump_stops: true`` adds elastic stops beyond
    +-travel_limit: while |zs - zus| > travel_limit a force k_stop (|d| - travel_limit) sign(d) +
    c_stop d' acts between body and wheel, like the spring (events ``extension_stop`` /
    ``extension_stop_release`` at d = +travel_limit, ``compression_stop`` /
    ``compression_stop_release`` at d = -travel_limit); the travel limit then no longer stops the
    run. The engine locates each event inside the step (to ``sim.event_tol``) and the forces switch
    there exactly. With either option the car gains the states ``time_airborne`` and
    ``time_on_stops`` (s; their derivatives are ``airborne`` and |``stop``|: the time off the
    road and on the stops, exact) and the modes ``airborne`` (0/1), ``lift_offs``, ``stop`` (+1
    extension stop, -1 compression stop, 0 none) and ``stop_hits`` (the engagements so far), all
    outputs, plus ``contact_force`` = N (0 while airborne; reads ``zr``) and ``stop_force`` (on the
    wheel, + up). ``tire_force`` is then the dynamic force the tyre
    actually carries. A lift-off shorter than one substep (both ends in contact) is not seen: an
    adaptive solver (``dopri5``) takes small substeps where the wheel moves fast.

    Examples
    --------
    .. code-block:: yaml

        car: {type: quarter_car, params: {ms: 285.0}}
        # connections: {from: road.zr, to: car.zr}, {from: ctrl.u, to: car.u}
        hopping_car: {type: quarter_car, params: {tyre_contact: true, bump_stops: true, travel_limit: 0.08}}
    """

    Params = QuarterCarParams

    def output_bounds(self, params: BlockParams) -> dict[str, tuple[float, float]]:
        """The suspension travel: |deflection| <= travel_limit (runner.limits); none with bump_stops."""
        return {"deflection": travel_bounds(params)}

    outputs = MECH_OUTPUTS
    states = ("zs", "zs_dot", "zus", "zus_dot")
    state_outputs = {s: s for s in states}

    def configure(self, params: BlockParams) -> None:
        self.inputs = car_ports(params, (Port("u", unit="N", description="actuator force"),))
        road = ("zr", "zr_dot") if params.zr_dot_input else ("zr",)
        self.feedthrough = {"zs_ddot": ("u",), "zus_ddot": road + ("u",), "tire_force": road}
        contact_structure(self, params, 4)

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        p = {k: float(getattr(params, k)) for k in ("ms", "mus", "Ks", "Cs", "Kus", "Cus")}
        return {**p, **contact_params(params)}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        if len(x) > 4:  # tyre contact or bump stops: (..., time_airborne, modes)
            zs_ddot, zus_ddot, _, _ = contact_accelerations(x, zr, zr_dot, u[1], p)
            return (x[1], zs_ddot, x[3], zus_ddot) + contact_rates(x)
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, u[1], p)
        return (x[1], zs_ddot, x[3], zus_ddot)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        zs, zs_dot, zus, zus_dot = x[0], x[1], x[2], x[3]
        if len(x) > 4:
            zs_ddot, zus_ddot, tire, f_stop = contact_accelerations(x, zr, zr_dot, u[1], p)
            mech = (zs, zs_dot, zus, zus_dot, zs_ddot, zus_ddot, zs - zus, zs_dot - zus_dot, tire)
            return mech + contact_outputs(x, tire, f_stop, p)
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, u[1], p)
        tire = tyre_force(x, zr, zr_dot, p)
        return (zs, zs_dot, zus, zus_dot, zs_ddot, zus_ddot, zs - zus, zs_dot - zus_dot, tire)
