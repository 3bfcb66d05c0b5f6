"""The adaptation chain that steers the comfort/handling parameter alpha (the paper, section 4).

y = zs - alpha zus is the output the ADRC regulates. The ESO's disturbance estimate f (and its
derivative) pass through the low-pass filter T_{K,w}; the MIT rule turns T(f), T(f') into
alpha_dot; an envelope (a Butterworth low-pass minus a threshold, then a saturation to [0, 1])
turns alpha_dot into alpha. See paper-notes items 7-8 for why the printed rule and the literal
"integrate alpha_dot" envelope were replaced.
"""

from __future__ import annotations

from functools import lru_cache
from types import SimpleNamespace
from typing import Any, Literal

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = [
    "butterworth_realisation",
    "TradeoffOutput",
    "LowPass",
    "Butterworth",
    "MITRule",
    "Envelope",
]


# The denominator of the 1 rad/s Butterworth prototype (after its leading 1) and the numerator,
# per order, as ``scipy.signal.butter(n, 1.0, analog=True)`` gives them: a table, so that a run
# does not import scipy.signal (0.6 s) to prepare a filter. tests/blocks/test_butterworth.py
# checks the realisation against scipy's ``tf2ss`` entry by entry.
_PROTOTYPE: dict[int, tuple[tuple[float, ...], float]] = {
    1: ((1.0,), 1.0),
    2: ((1.4142135623730951, 1.0), 1.0),
    3: ((2.0, 2.0000000000000004, 1.0), 1.0),
    4: ((2.613125929752753, 3.414213562373095, 2.613125929752753, 1.0), 1.0),
    5: ((3.23606797749979, 5.23606797749979, 5.23606797749979, 3.2360679774997894, 1.0), 1.0),
    6: (
        (
            3.8637033051562737,
            7.464101615137757,
            9.141620172685645,
            7.464101615137755,
            3.8637033051562737,
            1.0,
        ),
        1.0,
    ),
    7: (
        (
            4.493959207434934,
            10.097834679044613,
            14.591793886479545,
            14.591793886479547,
            10.09783467904461,
            4.493959207434934,
            1.0,
        ),
        1.0,
    ),
    8: (
        (
            5.125830895483012,
            13.137071184544089,
            21.84615096920763,
            25.68835593146128,
            21.84615096920763,
            13.13707118454409,
            5.125830895483012,
            1.0,
        ),
        1.0,
    ),
}


@lru_cache(maxsize=None)
def butterworth_realisation(order: int) -> tuple[tuple, tuple[float, ...], tuple[float, ...]]:
    """Controllable canonical realisation of the order-``order`` Butterworth low-pass at 1 rad/s.

    Returns ``(A, b, c)`` as tuples of plain floats (``A`` a tuple of rows): x' = A x + b u,
    y = c x, H(0) = 1; the form of ``scipy.signal.tf2ss`` (first row of A the negated
    denominator, ones below the diagonal). With ``s / wc`` for ``s`` the filter at cut-off ``wc``
    is x' = wc (A x + b u), y = c x: every state then has the scale of the output whatever ``wc`` is.
    """
    den, num = _PROTOTYPE[order]
    first = tuple(-a for a in den)
    rows = (first,) + tuple(tuple(1.0 if j == i else 0.0 for j in range(order)) for i in range(order - 1))
    b = (1.0,) + (0.0,) * (order - 1)
    c = (0.0,) * (order - 1) + (num,)
    return rows, b, c


@register("tradeoff_output")
class TradeoffOutput(Block):
    """Controlled output y = zs - alpha zus (section 2, Fig. 2).

    alpha = 0 regulates the body position (comfort); alpha = 1 regulates the suspension
    deflection (handling).

    Ports: in ``zs`` (m), ``zus`` (m), ``alpha`` (-); out ``y`` (m), reading all three. No
    parameters, no states.

    Example
    -------
    .. code-block:: yaml

        y: {type: tradeoff_output}
        # connections: {from: kf.zs, to: y.zs}, {from: kf.zus, to: y.zus}, {from: alpha.y, to: y.alpha}
    """

    class Params(BlockParams):
        pass

    inputs = (Port("zs", unit="m"), Port("zus", unit="m"), Port("alpha", unit="-"))
    outputs = (Port("y", unit="m"),)
    feedthrough = None

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        zs, zus, alpha = u
        return (zs - alpha * zus,)


@register("low_pass")
class LowPass(Block):
    """First-order low-pass T_{K,w}(s) = K / (tau s + 1) (section 4; the paper's 0.1 / (0.1 s + 1)).

    ::

        y' = (K u - y) / tau,   y_dot = y'

    ``y_dot`` is the exact derivative of the output; since the filter is linear it equals the
    filter applied to u' (paper-notes 7), so one filter on f gives both T(f) and T(f').

    Parameters
    ----------
    K : float, -
        DC gain (paper 0.1).
    tau : float, s
        Time constant (paper 0.1 s; cut-off 1/tau rad/s).

    Ports: in ``u``; out ``y`` (state only), ``y_dot`` (reads ``u`` directly).
    States: ``y`` (initially 0).

    Example
    -------
    .. code-block:: yaml

        lpf: {type: low_pass, params: {K: 0.1, tau: 0.1}}
        # connections: {from: eso.z3, to: lpf.u}, {from: lpf.y, to: mit.Tf}, {from: lpf.y_dot, to: mit.Tf_dot}
    """

    class Params(BlockParams):
        K: float = param(0.1, "-", "DC gain (paper: 0.1)")
        tau: float = param(0.1, "s", "time constant (paper: 0.1 s)", gt=0)

    inputs = (Port("u"),)
    outputs = (Port("y"), Port("y_dot"))
    states = ("y",)
    feedthrough = {"y_dot": ("u",)}
    state_outputs = {"y": "y"}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return ((p.K * u[0] - x[0]) / p.tau,)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (x[0], (p.K * u[0] - x[0]) / p.tau)


@register("butterworth")
class Butterworth(Block):
    """Butterworth low-pass of order n, cut-off wc, unit DC gain.

    ::

        H(s) = 1 / B_n(s / wc),    B_2(s) = s^2 + sqrt(2) s + 1, ...

    realised as x' = wc (A x + B u), y = C x with (A, B, C) the controllable canonical form of
    the 1 rad/s prototype from ``scipy.signal.butter(n, 1, analog=True)`` (states scaled like the
    output for any wc). Used as the paper's envelope detector (section 5, paper-notes 8).

    Parameters
    ----------
    order : int, -
        Filter order n (1-8; default 2).
    wc : float, rad/s
        Cut-off (-3 dB) frequency (tuned 4 rad/s; not given in the paper).

    Ports: in ``u``; out ``y`` (state only, no feedthrough).
    States: ``x1 .. xn`` (initially 0).

    Example
    -------
    .. code-block:: yaml

        env: {type: butterworth, params: {order: 2, wc: 4.0}}
    """

    class Params(BlockParams):
        order: int = param(2, "-", "filter order n", ge=1, le=8)
        wc: float = param(4.0, "rad/s", "cut-off frequency", gt=0)

    structural = ("order",)  # one state per order
    inputs = (Port("u"),)
    outputs = (Port("y"),)
    feedthrough = {}

    def configure(self, params: BlockParams) -> None:
        self.states = tuple(f"x{i + 1}" for i in range(params.order))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        A, b, c = butterworth_realisation(params.order)
        return {"wc": params.wc, "A": A, "b": b, "c": c}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return ops.linear_map(p.A, x, p.b, u[0], p.wc)  # wc (A x + b u)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.dot(p.c, x),)


@register("mit_rule")
class MITRule(Block):
    """Adaptation law of alpha from the filtered disturbance (section 4, MIT rule).

    Default ``form: abs`` (paper-notes 7: the printed product changes sign, while the paper
    states alpha_dot >= 0)::

        alpha_dot = rho sqrt(|T(f) T(f')|)

    Other readings of the printed rule: ``signed``: alpha_dot = rho T(f) T(f') (the gradient
    itself, half of d/dt T(f)^2); ``clipped``: alpha_dot = rho sqrt(max(T(f) T(f'), 0)).

    Parameters
    ----------
    rho : float, s^(1/2)/(m/s^2) for ``abs``/``clipped`` (units of the product otherwise)
        Adaptation gain (paper 200; tuned 2, paper-notes 8).
    form : "abs" | "signed" | "clipped"

    Ports: in ``Tf`` (T(f)), ``Tf_dot`` (T(f')); out ``alpha_dot`` (1/s), reading both. No states.

    Example
    -------
    .. code-block:: yaml

        mit: {type: mit_rule, params: {rho: 2.0}}
        # connections: {from: lpf.y, to: mit.Tf}, {from: lpf.y_dot, to: mit.Tf_dot}
    """

    class Params(BlockParams):
        rho: float = param(2.0, "-", "adaptation gain (paper: 200; tuned 2)", gt=0)
        form: Literal["abs", "signed", "clipped"] = param(
            "abs", "-", "abs: rho sqrt|Tf Tf'|; signed: rho Tf Tf'; clipped: rho sqrt(max(Tf Tf', 0))"
        )

    inputs = (Port("Tf", description="T(f)"), Port("Tf_dot", description="T(f')"))
    outputs = (Port("alpha_dot", unit="1/s"),)
    feedthrough = None

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        # form is structural (one value per compiled batch); flags compile faster than strings
        return {"rho": params.rho, "abs": params.form == "abs", "signed": params.form == "signed"}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        prod = u[0] * u[1]
        if p.abs:
            return (p.rho * ops.sqrt(ops.abs(prod)),)
        if p.signed:
            return (p.rho * prod,)
        return (p.rho * ops.sqrt(ops.maximum(prod, 0.0)),)  # clipped


@register("envelope")
class Envelope(Block):
    """Envelope of alpha_dot, giving alpha before its saturation to [0, 1] (section 4-5, paper-notes 8).

    Default ``form: butterworth`` (the paper: "a Butterworth low-pass filter to get the signal
    envelope")::

        y = Butterworth_n(u; wc) - threshold         alpha = sat(y, 0, 1) downstream

    ``form: integrate`` is the literal reading "alpha is the integral of alpha_dot"::

        y = integral(u dt) - threshold

    which, with alpha_dot >= 0, only grows: alpha latches at 1 and never decays.

    Parameters
    ----------
    wc : float, rad/s
        Cut-off of the Butterworth (not in the paper; tuned 4 rad/s).
    order : int, -
        Butterworth order (2).
    threshold : float, -
        Subtracted from the filtered value (the paper's optional threshold; paper preset 0,
        tuned 1.7).
    form : "butterworth" | "integrate"

    Ports: in ``u`` (alpha_dot, 1/s); out ``y`` (alpha before saturation), state only.
    States: ``x1 .. xn`` (butterworth) or ``x1`` (integrate), initially 0.

    Example
    -------
    .. code-block:: yaml

        env:   {type: envelope, params: {wc: 4.0, threshold: 1.7}}
        alpha: {type: saturation, params: {lower: 0.0, upper: 1.0}}
        # connections: {from: mit.alpha_dot, to: env.u}, {from: env.y, to: alpha.u}
    """

    class Params(BlockParams):
        wc: float = param(4.0, "rad/s", "Butterworth cut-off (tuned 4 rad/s; not in the paper)", gt=0)
        order: int = param(2, "-", "Butterworth order", ge=1, le=8)
        threshold: float = param(1.7, "-", "subtracted from the envelope (paper: none, i.e. 0; tuned 1.7)")
        form: Literal["butterworth", "integrate"] = param(
            "butterworth", "-", "butterworth: low-pass envelope; integrate: the literal integral (latches)"
        )

    structural = ("order",)  # one state per order

    inputs = (Port("u", unit="1/s", description="alpha_dot"),)
    outputs = (Port("y", unit="-", description="alpha before saturation"),)
    feedthrough = {}

    def configure(self, params: BlockParams) -> None:
        n = 1 if params.form == "integrate" else params.order
        self.states = tuple(f"x{i + 1}" for i in range(n))

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        if params.form == "integrate":  # x' = u, y = x
            A, b, c, k = ((0.0,),), (1.0,), (1.0,), 1.0
        else:
            (A, b, c), k = butterworth_realisation(params.order), params.wc
        return {"A": A, "b": b, "c": c, "k": k, "threshold": params.threshold}

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return ops.linear_map(p.A, x, p.b, u[0], p.k)  # k (A x + b u)

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        return (ops.dot(p.c, x) - p.threshold,)
