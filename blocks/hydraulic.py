"""The electro-hydraulic active quarter car and its inner force loop (paper, section 5.1)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register

from .quarter_car import (
    MECH_OUTPUTS,
    ContactEvents,
    QuarterCarParams,
    car_ports,
    contact_accelerations,
    contact_outputs,
    contact_params,
    contact_rates,
    contact_structure,
    road_inputs,
    suspension_accelerations,
    travel_bounds,
    tyre_force,
)

__all__ = [
    "HydraulicParams",
    "ValveParams",
    "HydraulicQuarterCar",
    "HydraulicForceLoop",
    "valve_root",
    "PAPER_PS",
    "TUNED_PS",
]

PAPER_PS = 10e5  # 10 bar, the paper's supply pressure (force limit Ap Ps = 335 N), Pa
TUNED_PS = 10.3425e6  # 1500 psi, the supply pressure of the source of the hydraulic constants, Pa


def valve_root(Ps, dP, x_sp):
    """v = sign(Ps - sign(x_sp) dP) sqrt(|Ps - sign(x_sp) dP|): the valve's signed root term.

    Well defined for every sign (no NaN): beyond the supply pressure the flow reverses.
    """
    r = Ps - ops.sign(x_sp) * dP
    return ops.sign(r) * ops.sqrt(ops.abs(r))


class ValveParams(BlockParams):
    """The servo-valve and cylinder constants (paper, section 5.1), shared by the car and the force loop.

    One class, so the plant and the loop that inverts it cannot drift apart in their defaults.
    """

    alpha_h: float = param(4.515e13, "N/m^5", "4 beta_e / V_t: pressure per displaced volume", gt=0)
    beta_h: float = param(1.0, "1/s", "alpha_h C_tp: leakage rate", ge=0)
    gamma_h: float = param(
        1.545e9, "N/(m^(5/2) kg^(1/2))", "alpha_h C_d w_g sqrt(1/rho): valve flow gain", gt=0
    )
    tau: float = param(1.0 / 30.0, "s", "servo-valve time constant", gt=0)
    Kv: float = param(4e-3, "m/V", "servo-valve gain (spool travel per volt)", gt=0)
    Ap: float = param(3.35e-4, "m^2", "piston area (0: no actuator)", ge=0)
    Ps: float = param(TUNED_PS, "Pa", "supply pressure (tuned 10.3425 MPa; paper preset 10 bar)", gt=0)


VALVE_KEYS = tuple(ValveParams.model_fields)
"""alpha_h, beta_h, gamma_h, tau, Kv, Ap, Ps."""


class HydraulicParams(ValveParams, QuarterCarParams):
    """Quarter car plus the valve and cylinder constants (paper, section 5.1)."""


_HYD_OUTPUTS = MECH_OUTPUTS + (
    Port("dP", unit="Pa", description="load pressure difference X5"),
    Port("x_sp", unit="m", description="spool position X6"),
    Port("force", unit="N", description="actuator force Ap X5 (+ on the body, - on the wheel)"),
)


@register("hydraulic_quarter_car")
class HydraulicQuarterCar(ContactEvents, Block):
    """Quarter car driven by an electro-hydraulic actuator (paper, section 5.1).

    The model, with the pressure equation corrected as in paper-notes (hydraulic item)::

        X1 = zs, X2 = zs', X3 = zus, X4 = zus', X5 = dP, X6 = x_sp
        X2' = (-Ks (X1 - X3) - Cs (X2 - X4) + Ap X5) / ms
        X4' = ( Ks (X1 - X3) + Cs (X2 - X4) - Kus (X3 - zr) - Cus (X4 - zr') - Ap X5) / mus
        X5' = -beta_h X5 - alpha_h Ap (X2 - X4) + gamma_h X6 v
        X6' = (-X6 + Kv u) / tau
        v   = sign(Ps - sign(X6) X5) sqrt(|Ps - sign(X6) X5|)

    The paper prints X5' with the valve flow inside the alpha_h Ap bracket (dimensionally wrong);
    the form above is the flow balance it derives from. The actuator force Fa = Ap X5 acts on the
    body (+) and the wheel (-), as u does in the linear car. The signed root keeps v real for any
    sign of Ps - sign(X6) X5. ``u`` reaches no output directly (it moves the spool, a state).

    Step size: where |Ps - sign(X6) X5| is small (the valve held open, the pressure saturating at
    Ps) the root's slope is unbounded and the equation is stiff. With a constant 1 V on the valve,
    RK4 at dt = 1 ms settles on a spurious fixed point 21 % below Ps, at 0.2 ms 1 % below, at
    0.05 ms 0.1 %: check convergence in dt for runs that saturate (paper-notes, step-size item).

    Parameters
    ----------
    ms, mus, Ks, Cs, Kus, Cus, zr_dot_input, travel_limit
        As ``quarter_car`` (285 kg, 41 kg, 17765 N/m, 535 N s/m, 190125 N/m, 0 N s/m, 0.3 m).
    tyre_contact, bump_stops, k_stop, c_stop
        As ``quarter_car``: the unilateral tyre and the elastic bump stops (off by default), with
        the same events, state ``time_airborne``, modes and outputs (after ``force``).
    alpha_h : float, N/m^5
        4 beta_e / V_t (4.515e13).
    beta_h : float, 1/s
        Leakage term alpha_h C_tp (1).
    gamma_h : float, N/(m^(5/2) kg^(1/2))
        Valve flow gain alpha_h C_d w_g / sqrt(rho) (1.545e9).
    tau : float, s
        Servo-valve time constant (1/30).
    Kv : float, m/V
        Servo-valve gain (4e-3).
    Ap : float, m^2
        Piston area (3.35e-4). Ap = 0 leaves the passive car.
    Ps : float, Pa
        Supply pressure. Default 10.3425e6 (1500 psi, the tuned preset, force limit Ap Ps = 3465
        N); the paper preset is 10 bar = 1e6 Pa (force limit 335 N, below the body's weight).

    Ports
    -----
    inputs: ``zr`` (m), ``u`` (V) valve voltage, [``zr_dot`` (m/s) when zr_dot_input].
    outputs: those of ``quarter_car`` plus ``dP`` (Pa), ``x_sp`` (m), ``force`` = Ap dP (N).
    Feedthrough: ``zus_ddot`` and ``tire_force`` read ``zr`` (and ``zr_dot``); nothing reads ``u``.

    States
    ------
    zs (m), zs_dot (m/s), zus (m), zus_dot (m/s), dP (Pa), x_sp (m); all 0 at t = 0.

    Examples
    --------
    .. code-block:: yaml

        car: {type: hydraulic_quarter_car, params: {Ps: 1.0e6}}   # the paper's 10 bar
        # connections: {from: road.zr, to: car.zr}, {from: loop.u, to: car.u}
    """

    Params = HydraulicParams

    def output_bounds(self, params: BlockParams) -> dict[str, tuple[float, float]]:
        """The suspension travel (+-travel_limit) and the load pressure within the supply (+-Ps)."""
        return {
            "deflection": travel_bounds(params),
            "dP": (-params.Ps, params.Ps),
        }

    outputs = _HYD_OUTPUTS
    states = ("zs", "zs_dot", "zus", "zus_dot", "dP", "x_sp")
    state_outputs = {s: s for s in states}

    def configure(self, params: BlockParams) -> None:
        self.inputs = car_ports(params, (Port("u", unit="V", description="valve voltage"),))
        road = ("zr", "zr_dot") if params.zr_dot_input else ("zr",)
        self.feedthrough = {"zus_ddot": road, "tire_force": road}
        contact_structure(self, params, 6)

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        keys = ("ms", "mus", "Ks", "Cs", "Kus", "Cus") + VALVE_KEYS
        return {**{k: float(getattr(params, k)) for k in keys}, **contact_params(params)}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        zs_dot, zus_dot, dP, x_sp = x[1], x[3], x[4], x[5]
        v = valve_root(p.Ps, dP, x_sp)
        dP_dot = -p.beta_h * dP - p.alpha_h * p.Ap * (zs_dot - zus_dot) + p.gamma_h * x_sp * v
        x_sp_dot = (-x_sp + p.Kv * u[1]) / p.tau
        if len(x) > 6:  # tyre contact or bump stops: (..., time_airborne, modes)
            zs_ddot, zus_ddot, _, _ = contact_accelerations(x, zr, zr_dot, p.Ap * dP, p)
            return (zs_dot, zs_ddot, zus_dot, zus_ddot, dP_dot, x_sp_dot) + contact_rates(x)
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, p.Ap * dP, p)
        return (zs_dot, zs_ddot, zus_dot, zus_ddot, dP_dot, x_sp_dot)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zr, zr_dot = road_inputs(u)
        zs, zs_dot, zus, zus_dot, dP, x_sp = x[0], x[1], x[2], x[3], x[4], x[5]
        force = p.Ap * dP
        if len(x) > 6:
            zs_ddot, zus_ddot, tire, f_stop = contact_accelerations(x, zr, zr_dot, force, p)
            mech = (zs, zs_dot, zus, zus_dot, zs_ddot, zus_ddot, zs - zus, zs_dot - zus_dot, tire)
            return mech + (dP, x_sp, force) + contact_outputs(x, tire, f_stop, p)
        zs_ddot, zus_ddot = suspension_accelerations(x, zr, zr_dot, force, p)
        tire = tyre_force(x, zr, zr_dot, p)
        return (
            zs,
            zs_dot,
            zus,
            zus_dot,
            zs_ddot,
            zus_ddot,
            zs - zus,
            zs_dot - zus_dot,
            tire,
            dP,
            x_sp,
            force,
        )


@register("hydraulic_force_loop")
class HydraulicForceLoop(Block):
    """Inner force loop: the valve voltage that makes the hydraulic force Ap dP track F_ref.

    Paper-notes, hydraulic input item: the ADRC outputs a force command and this loop drives
    the valve (feeding the ADRC output straight to the valve is unstable).

    Law::

        e   = F_ref - Ap dP
        N   = alpha_h Ap (zs' - zus') + beta_h dP                       (load flow to make up)
        v*  = sqrt(max(|Ps - sign(N) dP|, v_floor Ps))                   (valve root at that flow)
        r   = Kf e + N / (gamma_h Kv v*)                                 (V)
        u   = (tau s + 1) / (tau_c s + 1) r                              (valve-lag compensation)

    Derivation. The pressure equation gives
    F' = Ap (-beta_h dP - alpha_h Ap (zs' - zus') + gamma_h x_sp v). A spool position
    x* = N / (gamma_h v) supplies the leakage and the flow the moving piston displaces (the
    load-flow feed-forward); adding Kv Kf e to it leaves F' = k (F_ref - F), a first-order force
    loop of rate k = Ap gamma_h v Kv Kf (666 1/s at rest with the defaults). But the spool follows
    Kv u only through the valve lag 1 / (tau s + 1), 30 rad/s: fed r directly (tau_c = tau, the
    plain law of paper-notes when Kf = 3e-5) the loop has a 27-33 rad/s mode with damping 0.02
    and the feed-forward arrives late, so the force rings and is off by kilonewtons on a bump.
    The lead (tau s + 1) / (tau_c s + 1) cancels the lag (exactly, for the nominal valve) and
    leaves x_sp = Kv r / (tau_c s + 1): the force loop becomes tau_c s^2 + s + k, damping
    1 / (2 sqrt(tau_c k)) = 0.61 (0.56 with the car attached), and with F_ref = 0 the linearised
    closed loop keeps modes near the passive car's (7.5 and 65 rad/s against 7.6 and 71,
    damping 0.10 and 0.09). v* takes the sign of the wanted flow N (the sign the spool will
    take) and a floor v_floor Ps under the root, so the feed-forward stays finite near
    |dP| = Ps. The plant constants are the car's (one class, ``ValveParams``).

    Parameters
    ----------
    Kf : float, V/N
        Force-error gain (1e-4; paper-notes' plain law uses 3e-5 with tau_c = tau).
    tau_c : float, s
        Compensated valve time constant (1e-3). Equal to ``tau``: no compensation.
    feedforward : bool
        Use the load-flow feed-forward (True).
    v_floor : float
        Floor of the root argument as a fraction of Ps (0.01).
    u_max : float or None, V
        Symmetric voltage saturation (None: off).
    alpha_h, beta_h, gamma_h, tau, Kv, Ap, Ps
        Plant constants, as ``hydraulic_quarter_car`` (defaults identical).

    Ports
    -----
    inputs: ``F_ref`` (N) force command, ``dP`` (Pa) measured load pressure, ``zs_dot`` and
    ``zus_dot`` (m/s) body and wheel velocities (measured or estimated).
    outputs: ``u`` (V) valve voltage (reads every input; only F_ref and dP without the
    feed-forward), ``error`` (N) = F_ref - Ap dP (reads
    ``F_ref`` and ``dP``).

    States
    ------
    ``z`` (V): the lead filter's state, 0 at t = 0.

    Examples
    --------
    .. code-block:: yaml

        loop: {type: hydraulic_force_loop, params: {Kf: 1.0e-4}}
        # connections: {from: adrc.u, to: loop.F_ref}, {from: car.dP, to: loop.dP},
        #   {from: car.zs_dot, to: loop.zs_dot}, {from: car.zus_dot, to: loop.zus_dot},
        #   {from: loop.u, to: car.u}
    """

    class Params(ValveParams):
        Kf: float = param(1e-4, "V/N", "force-error gain", ge=0)
        tau_c: float = param(1e-3, "s", "compensated valve time constant (tau: none)", gt=0)
        feedforward: bool = param(True, "-", "load-flow feed-forward")
        v_floor: float = param(0.01, "-", "floor of the root argument, fraction of Ps", gt=0, le=1)
        u_max: float | None = param(None, "V", "voltage saturation (None: off)", gt=0)

    inputs = (
        Port("F_ref", unit="N", description="force command"),
        Port("dP", unit="Pa", description="measured load pressure"),
        Port("zs_dot", unit="m/s", description="body velocity"),
        Port("zus_dot", unit="m/s", description="wheel velocity"),
    )
    outputs = (
        Port("u", unit="V", description="valve voltage"),
        Port("error", unit="N", description="force error F_ref - Ap dP"),
    )
    states = ("z",)

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        p = {
            k: float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
            for k, v in params.model_dump().items()
        }
        p["ff"] = 1.0 if params.feedforward else 0.0
        p["lead"] = params.tau / params.tau_c
        p["u_max"] = float(params.u_max) if params.u_max is not None else 0.0
        p["saturate"] = params.u_max is not None  # structural: u_max None or a value
        del p["feedforward"]
        return p

    def configure(self, params: BlockParams) -> None:
        reads = ("F_ref", "dP", "zs_dot", "zus_dot") if params.feedforward else ("F_ref", "dP")
        self.feedthrough = {"u": reads, "error": ("F_ref", "dP")}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        r, _ = force_command(u, p)
        return ((r - x[0]) / p.tau_c,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        r, e = force_command(u, p)
        v = p.lead * r + (1.0 - p.lead) * x[0]  # (tau s + 1) / (tau_c s + 1) r
        if p.saturate:
            v = ops.clip(v, -p.u_max, p.u_max)
        return (v, e)


def force_command(u: Signals, p: SimpleNamespace) -> tuple:
    """(r, e) of the force loop: the command before the lead filter and the force error."""
    F_ref, dP, zs_dot, zus_dot = u
    e = F_ref - p.Ap * dP
    N = p.alpha_h * p.Ap * (zs_dot - zus_dot) + p.beta_h * dP  # load flow x gamma_h v
    v = ops.sqrt(ops.maximum(ops.abs(p.Ps - ops.sign(N) * dP), p.v_floor * p.Ps))
    return p.Kf * e + p.ff * N / (p.gamma_h * p.Kv * v), e
