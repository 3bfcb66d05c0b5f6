"""The four parts of Han's active disturbance rejection controller (the paper, section 3).

ADRC treats the plant as ``y'' = b0 u + f`` with ``f`` the total disturbance. The tracking
differentiator (TD) smooths the reference, the extended state observer (ESO) estimates ``y``,
``y'`` and ``f``, the nonlinear state error feedback (NLSEF) acts on the estimated errors, and the
disturbance rejection scheme (DRS) cancels the estimated ``f``.

Where the paper's printed equations are ill-posed (a diverging ESO sign, a discontinuous
``f_nl``, non-Lipschitz powers) the defaults follow the resolution in paper-notes items 1-5 and
the literal forms stay available as options.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Literal

from runner import ops
from runner.block import EVERY_STEP, Block, BlockParams, Port, Signals, param, register

__all__ = [
    "fal",
    "fal_slope",
    "fhan",
    "TrackingDifferentiator",
    "ExtendedStateObserver",
    "NLSEF",
    "DisturbanceRejection",
]

# Tuned defaults (paper-notes items 3 and 6); the paper prints b0 = 0.15, w = 0.5 rad/s.
B0_TUNED = 0.0279  # 1/ms + 1/mus, in 1/kg: the input gain of y'' = b0 u + f with u in N
W_TUNED = 2.0


def fal_slope(delta: float, a: float) -> float:
    """Slope ``delta**(a - 1)`` of :func:`fal` inside its linear zone (0 when ``delta`` = 0).

    With ``delta`` = 0 the linear zone is the single point ``e = 0`` where ``fal`` is 0 for any
    slope, so 0 is returned instead of an infinite slope.
    """
    return float(delta) ** (a - 1.0) if delta > 0.0 else 0.0


def fal(e, a, delta, slope):
    """Han's continuous power law: ``e * slope`` for ``|e| <= delta``, ``|e|**a sign(e)`` beyond.

    ``slope`` is :func:`fal_slope` ``(delta, a)`` (precomputed once per run) so that the two
    pieces meet at ``|e| = delta``. Passing another slope gives the paper's discontinuous form.
    """
    ae = ops.abs(e)
    return ops.where(ae <= delta, e * slope, ops.power(ae, a) * ops.sign(e))


def fhan(x1, x2, r, h0):
    """Han's time-optimal synthesis function for the discrete double integrator.

    Returns the acceleration (bounded by ``r`` in magnitude) that brings ``x1`` (position error)
    and ``x2`` (velocity) to zero in the fewest steps of length ``h0``; ``d = r h0**2``
    (paper-notes item 4: the printing ``d = h0 r**2`` overshoots and never settles).
    """
    d = r * h0 * h0
    a0 = h0 * x2
    y = x1 + a0
    a1 = ops.sqrt(d * (d + 8.0 * ops.abs(y)))
    a2 = a0 + ops.sign(y) * (a1 - d) / 2.0
    sy = (ops.sign(y + d) - ops.sign(y - d)) / 2.0  # 1 inside |y| < d, else 0
    a = (a0 + y - a2) * sy + a2
    sa = (ops.sign(a + d) - ops.sign(a - d)) / 2.0
    return -r * (a / d - ops.sign(a)) * sa - r * ops.sign(a)


@register("tracking_differentiator")
class TrackingDifferentiator(Block):
    """Tracking differentiator: v1 follows v0 as fast as the acceleration limit r allows (section 3).

    Default ``form: fhan`` is Han's discrete time-optimal TD, advanced every ``h`` seconds::

        v1[k+1] = v1[k] + h v2[k]
        v2[k+1] = v2[k] + h fhan(v1[k] - v0[k], v2[k], r, h0)        d = r h0^2

    It reaches a step without overshoot in about ``2 sqrt(step / r)`` and ``|v2[k+1] - v2[k]|
    <= h r``. ``form: sign`` is the paper's continuous law (it chatters around the target, since
    the sign switches at every step of a fixed-step solver)::

        v1' = v2,   v2' = -r sign(v1 - v0 + v2 |v2| / (2 r))

    With the paper's reference v0 = 0 the TD outputs zero; it only keeps the ADRC form.

    Parameters
    ----------
    r : float, 1/s^2 (units of v0 per s^2)
        Acceleration limit (the paper's r1, not given there; default 100).
    h : float or None, s
        Step of the discrete TD; None = the runner step ``dt`` (sample time every step).
    h0 : float or None, s
        Filter factor of fhan (h0 >= h smooths noise); None = ``h``.
    form : "fhan" | "sign"

    Ports: in ``v0``; out ``v1`` (tracking signal), ``v2`` (its derivative).
    States: discrete ``v1, v2`` (fhan) or continuous ``v1, v2`` (sign). No direct feedthrough.

    Example
    -------
    .. code-block:: yaml

        td:  {type: tracking_differentiator, params: {r: 100.0, h: 0.001}}
        # connections: {from: ref.y, to: td.v0}, {from: td.v1, to: nlsef.v1}, {from: td.v2, to: nlsef.v2}
    """

    class Params(BlockParams):
        r: float = param(100.0, "1/s^2", "acceleration limit r1 (not given in the paper)", gt=0)
        h: float | None = param(None, "s", "step of the discrete TD; None = runner step dt", gt=0)
        h0: float | None = param(None, "s", "fhan filter factor; None = h", gt=0)
        form: Literal["fhan", "sign"] = param(
            "fhan", "-", "fhan: Han's discrete time-optimal TD; sign: the paper's continuous law (chatters)"
        )

    inputs = (Port("v0", description="reference"),)
    outputs = (Port("v1", description="tracking signal"), Port("v2", description="derivative of v1"))
    feedthrough = {}  # both outputs read the state only

    def configure(self, params: BlockParams) -> None:
        if params.form == "fhan":
            self.discrete_states = ("v1", "v2")
            self.states = ()
            self.sample_time = EVERY_STEP if params.h is None else params.h
        else:
            self.states = ("v1", "v2")
            self.discrete_states = ()
            self.sample_time = None

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        h = float(dt) if params.h is None else params.h
        return {"r": params.r, "h": h, "h0": h if params.h0 is None else params.h0}

    def initial_state(self, p: SimpleNamespace) -> Signals:
        return (0.0, 0.0) if self.states else ()

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (0.0, 0.0) if self.discrete_states else ()

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0], x[1])

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:  # form: sign
        v1, v2 = x
        s = ops.sign(v1 - u[0] + v2 * ops.abs(v2) / (2.0 * p.r))
        return (v2, -p.r * s)

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:  # form: fhan
        v1, v2 = x
        return (v1 + p.h * v2, v2 + p.h * fhan(v1 - u[0], v2, p.r, p.h0))


@register("extended_state_observer")
class ExtendedStateObserver(Block):
    """Extended state observer for y'' = b0 u + f: z1 ~ y, z2 ~ y', z3 ~ f (section 3).

    Default (Han's nonlinear form, with the sign fixed and fal's linear zone, paper-notes 1-2)::

        e   = z1 - y
        z1' = z2 - beta1 e
        z2' = z3 - beta2 fal(e, 1/2, delta) + b0 u
        z3' =    - beta3 fal(e, 1/4, delta)

    fal(e, a, delta) = e / delta^(1-a) for |e| <= delta, |e|^a sign(e) beyond; ``delta = 0`` gives
    the paper's pure powers |e|^a sign(e) (non-Lipschitz at e = 0). Gains from ``w`` as in the
    paper (its alpha1..3): beta1 = 30 w, beta2 = 15 w^2, beta3 = 85 w^3.

    ``form: linear`` is Gao's bandwidth-parameterised linear ESO (fal replaced by e; gains
    beta1 = 3 w, beta2 = 3 w^2, beta3 = w^3, i.e. the observer poles all at s = -w). Its estimate
    of f is f filtered by (w / (s + w))^3. ``sign: printed`` uses the paper's printed signs
    (+beta_i): the observer then feeds the error back positively and diverges.

    Parameters
    ----------
    w : float, rad/s
        Observer frequency that sets the gains (paper 0.5; tuned default 2, paper-notes 6).
    beta1, beta2, beta3 : float or None, 1/s, 1/s^2, 1/s^3 (times the power-law units)
        Gains given directly (None = from ``w``).
    b0 : float, 1/kg (units of y'' per unit of u)
        Estimated input gain (paper 0.15; tuned 1/ms + 1/mus = 0.0279).
    delta : float, units of y
        Linear zone of fal (0 = the paper's pure powers).
    form : "nonlinear" | "linear"
    sign : "han" | "printed"

    Ports: in ``y`` (m), ``u`` (N); out ``z1`` (m), ``z2`` (m/s), ``z3`` (m/s^2, the estimate of f),
    ``z3_dot`` (m/s^3, z3', which reads ``y`` directly: the only feedthrough).
    States: ``z1, z2, z3`` (continuous, initially 0).

    Example
    -------
    .. code-block:: yaml

        eso: {type: extended_state_observer, params: {w: 2.0, b0: 0.0279, delta: 0.01}}
        # connections: {from: y.y, to: eso.y}, {from: drs.u, to: eso.u}
    """

    class Params(BlockParams):
        w: float = param(W_TUNED, "rad/s", "observer frequency setting the gains (paper: 0.5)", gt=0)
        beta1: float | None = param(
            None, "1/s", "gain on e in z1' (paper alpha1); None = 30w (linear: 3w)", gt=0
        )
        beta2: float | None = param(
            None, "1/s^2", "gain in z2' (paper alpha2); None = 15w^2 (linear: 3w^2)", gt=0
        )
        beta3: float | None = param(
            None, "1/s^3", "gain in z3' (paper alpha3); None = 85w^3 (linear: w^3)", gt=0
        )
        b0: float = param(B0_TUNED, "1/kg", "estimated input gain (paper: 0.15; tuned 1/ms + 1/mus)", gt=0)
        delta: float = param(0.01, "m", "linear zone of fal; 0 = the paper's pure powers", ge=0)
        form: Literal["nonlinear", "linear"] = param(
            "nonlinear", "-", "Han's fal observer or Gao's linear ESO"
        )
        sign: Literal["han", "printed"] = param(
            "han", "-", "han: -beta_i e (stable); printed: the paper's +beta_i e (diverges)"
        )

    inputs = (
        Port("y", unit="m", description="measured output"),
        Port("u", unit="N", description="control input"),
    )
    outputs = (
        Port("z1", unit="m", description="estimate of y"),
        Port("z2", unit="m/s", description="estimate of y'"),
        Port("z3", unit="m/s^2", description="estimate of the total disturbance f"),
        Port("z3_dot", unit="m/s^3", description="z3', an estimate of f'"),
    )
    states = ("z1", "z2", "z3")
    feedthrough = {"z3_dot": ("y",)}
    state_outputs = {"z1": "z1", "z2": "z2", "z3": "z3"}

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        w = params.w
        linear = params.form == "linear"  # structural: one compiled batch per form
        if linear:
            g = (3.0 * w, 3.0 * w**2, w**3)
        else:
            g = (30.0 * w, 15.0 * w**2, 85.0 * w**3)
        given = (params.beta1, params.beta2, params.beta3)
        b1, b2, b3 = (gi if bi is None else bi for gi, bi in zip(g, given))
        return {
            "beta1": b1,
            "beta2": b2,
            "beta3": b3,
            "b0": params.b0,
            "delta": params.delta,
            "s": -1.0 if params.sign == "han" else 1.0,
            "k2": fal_slope(params.delta, 0.5),
            "k3": fal_slope(params.delta, 0.25),
            "linear": linear,
        }

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        z1, z2, z3 = x
        y, uc = u
        e = z1 - y
        g2, g3 = eso_laws(e, p)
        return (
            z2 + p.s * p.beta1 * e,  # z1' = z2 - beta1 e
            z3 + p.s * p.beta2 * g2 + p.b0 * uc,  # z2' = z3 - beta2 fal(e, 1/2, delta) + b0 u
            p.s * p.beta3 * g3,  # z3' = -beta3 fal(e, 1/4, delta)
        )

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        z1, z2, z3 = x
        _, g3 = eso_laws(z1 - u[0], p)
        return (z1, z2, z3, p.s * p.beta3 * g3)


def eso_laws(e, p: SimpleNamespace) -> tuple:
    """The error laws in z2' and z3': fal(e, 1/2, delta), fal(e, 1/4, delta), or e, e (linear)."""
    if p.linear:
        return e, e
    return fal(e, 0.5, p.delta, p.k2), fal(e, 0.25, p.delta, p.k3)


@register("nlsef")
class NLSEF(Block):
    """Nonlinear state error feedback: a PD law on power-law errors (section 3, eq. 2).

    ::

        e1 = v1 - z1,   e2 = v2 - z2
        u0 = kp fal(e1, gamma1, eta) + kd fal(e2, gamma2, eta)

    with Han's continuous fal (e / eta^(1-gamma) for |e| <= eta, |e|^gamma sign(e) beyond;
    paper-notes 3). gamma1 = gamma2 = 1 is the linear PD law u0 = kp e1 + kd e2. The paper's
    gains (its beta1, beta2) are kp = w^2, kd = 2 w. ``form: literal`` uses the printed
    e / eta^(gamma-1) inside the zone, which jumps at |e| = eta unless gamma = 1.

    Parameters
    ----------
    w : float, rad/s
        Controller frequency (paper 0.5; tuned 2): kp = w^2, kd = 2 w.
    kp, kd : float or None, 1/s^2, 1/s
        Gains given directly (None = from ``w``).
    gamma1, gamma2 : float, -
        Exponents of the position and velocity errors (not in the paper; 0.75, 1.5).
    eta : float, units of the error
        Linear zone (not in the paper; 0.01). 0 = pure powers.
    form : "fal" | "literal"

    Ports: in ``v1`` (m), ``v2`` (m/s), ``z1`` (m), ``z2`` (m/s); out ``u0`` (m/s^2), which
    reads all four inputs directly. No states.

    Example
    -------
    .. code-block:: yaml

        nlsef: {type: nlsef, params: {w: 2.0, gamma1: 0.75, gamma2: 1.5, eta: 0.01}}
    """

    class Params(BlockParams):
        w: float = param(W_TUNED, "rad/s", "controller frequency: kp = w^2, kd = 2w (paper: 0.5)", gt=0)
        kp: float | None = param(None, "1/s^2", "proportional gain (paper beta1 = Kp); None = w^2", gt=0)
        kd: float | None = param(None, "1/s", "derivative gain (paper beta2 = Kd); None = 2w", gt=0)
        gamma1: float = param(0.75, "-", "exponent of e1 (not in the paper)", gt=0)
        gamma2: float = param(1.5, "-", "exponent of e2 (not in the paper)", gt=0)
        eta: float = param(0.01, "m", "linear zone of fal (not in the paper); 0 = pure powers", ge=0)
        form: Literal["fal", "literal"] = param(
            "fal", "-", "fal: Han's continuous law; literal: the paper's e / eta^(gamma-1), discontinuous"
        )

    inputs = (
        Port("v1", unit="m", description="reference (TD tracking signal)"),
        Port("v2", unit="m/s", description="reference derivative"),
        Port("z1", unit="m", description="ESO estimate of y"),
        Port("z2", unit="m/s", description="ESO estimate of y'"),
    )
    outputs = (Port("u0", unit="m/s^2", description="virtual control (desired y'')"),)
    feedthrough = None  # u0 reads every input

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        g1, g2, eta = params.gamma1, params.gamma2, params.eta
        if params.form == "fal":
            s1, s2 = fal_slope(eta, g1), fal_slope(eta, g2)
        else:  # the printed e / eta^(gamma - 1) = e * eta^(1 - gamma)
            s1, s2 = fal_slope(eta, 2.0 - g1), fal_slope(eta, 2.0 - g2)
        return {
            "kp": params.w**2 if params.kp is None else params.kp,
            "kd": 2.0 * params.w if params.kd is None else params.kd,
            "gamma1": g1,
            "gamma2": g2,
            "eta": eta,
            "s1": s1,
            "s2": s2,
        }

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        v1, v2, z1, z2 = u
        e1, e2 = v1 - z1, v2 - z2
        return (p.kp * fal(e1, p.gamma1, p.eta, p.s1) + p.kd * fal(e2, p.gamma2, p.eta, p.s2),)


@register("disturbance_rejection")
class DisturbanceRejection(Block):
    """Disturbance rejection scheme: u = (u0 - z3) / b0 (section 3, last line of eq. 2).

    Cancels the ESO's estimate z3 of the total disturbance and inverts the input gain, so that
    the plant y'' = b0 u + f behaves as y'' ~ u0.

    Parameters
    ----------
    b0 : float, 1/kg
        Estimated input gain (paper 0.15; tuned 1/ms + 1/mus = 0.0279, paper-notes 6). Use the
        same value as the ESO.

    Ports: in ``u0`` (m/s^2), ``z3`` (m/s^2); out ``u`` (N), reading both directly. No states.

    Example
    -------
    .. code-block:: yaml

        drs: {type: disturbance_rejection, params: {b0: 0.0279}}
        # connections: {from: nlsef.u0, to: drs.u0}, {from: eso.z3, to: drs.z3}, {from: drs.u, to: car.u}
    """

    class Params(BlockParams):
        b0: float = param(B0_TUNED, "1/kg", "estimated input gain (paper: 0.15; tuned 1/ms + 1/mus)", gt=0)

    inputs = (Port("u0", unit="m/s^2"), Port("z3", unit="m/s^2"))
    outputs = (Port("u", unit="N", description="control input to the plant"),)
    feedthrough = None

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return ((u[0] - u[1]) / p.b0,)
