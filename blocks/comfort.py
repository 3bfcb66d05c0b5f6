"""ISO 2631-1 ride comfort: the Wk frequency weighting of vertical acceleration.

ISO 2631-1:1997 Annex A (the same filter is specified in ISO 8041-1) defines every whole-body
weighting as a product of four analogue sections in p = j 2 pi f::

    H(p) = H_h(p) H_l(p) H_t(p) H_s(p)

    H_h = 1 / (1 + sqrt(2) w1 / p + (w1 / p)^2)                       band limit, high-pass
    H_l = 1 / (1 + sqrt(2) p / w2 + (p / w2)^2)                       band limit, low-pass
    H_t = (1 + p / w3) / (1 + p / (Q4 w4) + (p / w4)^2)               a-v transition
    H_s = (1 + p / (Q5 w5) + (p / w5)^2) / (1 + p / (Q6 w6) + (p / w6)^2) (w5 / w6)^2   upward step

with w_i = 2 pi f_i and, for Wk (vertical, seated), f1 = 0.4 Hz, f2 = 100 Hz (Q1 = Q2 = 1/sqrt(2)),
f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91 (ISO 2631-1 Table
A.2; ISO 8041-1 Table 3). Each section is a ratio of quadratics in p; written with
sqrt(2) = 1 / Q1 and 1 / Q2 the band limits take Q1, Q2 as parameters too.

:func:`wk_weighting` evaluates H(j 2 pi f) from these formulas; :func:`wk_filter_ss` realises the
same H(s) as one 8-state (A, B, C, D) (D = 0: the filter is strictly proper), and
:func:`apply_wk` filters a sampled signal with it. The ``wk_filter`` block runs the realisation in
a diagram.
"""

from __future__ import annotations

import math

import numpy as np

from runner import ops
from runner.block import Block, BlockParams, Port, param, register
from runner.measures import Samples, lti_filter, register_measure

__all__ = [
    "WK_PARAMETERS",
    "WkFilter",
    "apply_wk",
    "wk_filter_ss",
    "wk_sections",
    "wk_weighted",
    "wk_weighting",
]

SQRT1_2 = 1.0 / math.sqrt(2.0)

# ISO 2631-1:1997 Table A.2 / ISO 8041-1:2017 Table 3, weighting Wk (Hz and -).
WK_PARAMETERS: dict[str, float] = {
    "f1": 0.4,
    "Q1": SQRT1_2,
    "f2": 100.0,
    "Q2": SQRT1_2,
    "f3": 12.5,
    "f4": 12.5,
    "Q4": 0.63,
    "f5": 2.37,
    "Q5": 0.91,
    "f6": 3.35,
    "Q6": 0.91,
    "K": 1.0,
}


def _wk_values(**over: float) -> dict[str, float]:
    unknown = set(over) - set(WK_PARAMETERS)
    if unknown:
        raise TypeError(f"unknown Wk parameter(s) {sorted(unknown)}; use {sorted(WK_PARAMETERS)}")
    return {**WK_PARAMETERS, **{k: float(v) for k, v in over.items()}}


def wk_sections(**over: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four sections (num, den) in s, highest power first, monic denominators.

    Order: high-pass, low-pass, a-v transition, upward step; the overall gain K multiplies the
    last. Keyword arguments override :data:`WK_PARAMETERS` (f in Hz).
    """
    v = _wk_values(**over)
    w = {k: 2.0 * math.pi * v[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    w1, w2, w3, w4, w5, w6 = (w[f"f{i}"] for i in range(1, 7))
    hp = ([1.0, 0.0, 0.0], [1.0, w1 / v["Q1"], w1 * w1])  # p^2 / (p^2 + w1/Q1 p + w1^2)
    lp = ([0.0, 0.0, w2 * w2], [1.0, w2 / v["Q2"], w2 * w2])
    # (1 + p/w3) / (1 + p/(Q4 w4) + p^2/w4^2) = w4^2 (p/w3 + 1) / (p^2 + w4/Q4 p + w4^2)
    av = ([0.0, w4 * w4 / w3, w4 * w4], [1.0, w4 / v["Q4"], w4 * w4])
    # (1 + p/(Q5 w5) + p^2/w5^2) (w5/w6)^2 / (1 + p/(Q6 w6) + p^2/w6^2)
    #   = (p^2 + w5/Q5 p + w5^2) / (p^2 + w6/Q6 p + w6^2)
    step = ([v["K"], v["K"] * w5 / v["Q5"], v["K"] * w5 * w5], [1.0, w6 / v["Q6"], w6 * w6])
    return [(np.asarray(n, float), np.asarray(d, float)) for n, d in (hp, lp, av, step)]


def wk_weighting(f, **over: float) -> np.ndarray:
    """Complex Wk gain H(j 2 pi f) at frequencies ``f`` (Hz), from ISO 2631-1's formulas.

    Evaluated section by section straight from the standard's expressions (not from the
    state-space realisation), so the two can check each other.

    Parameters
    ----------
    f : array_like, Hz
        Frequencies (>= 0).
    **over : float
        Overrides of :data:`WK_PARAMETERS` (f1..f6 in Hz, Q1..Q6, K).

    Returns
    -------
    numpy.ndarray of complex
        H(j 2 pi f), the shape of ``f``. ``abs`` gives the weighting factor of ISO 2631-1 Table 3.
    """
    v = _wk_values(**over)
    p = 2j * math.pi * np.asarray(f, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * v[f"f{i}"] for i in range(1, 7))
    with np.errstate(divide="ignore", invalid="ignore"):
        hh = np.where(p == 0, 0.0, 1.0 / (1.0 + w1 / (v["Q1"] * p) + (w1 / p) ** 2))
    hl = 1.0 / (1.0 + p / (v["Q2"] * w2) + (p / w2) ** 2)
    ht = (1.0 + p / w3) / (1.0 + p / (v["Q4"] * w4) + (p / w4) ** 2)
    hs = (
        (1.0 + p / (v["Q5"] * w5) + (p / w5) ** 2)
        / (1.0 + p / (v["Q6"] * w6) + (p / w6) ** 2)
        * (w5 / w6) ** 2
    )
    return v["K"] * hh * hl * ht * hs


def _section_ss(num, den):
    """One quadratic section as (A, B, C, D) with states scaled to the size of the signal.

    scipy's controllable canonical form has states (s U, U) / den(s), of sizes ~ U / w and
    U / w^2 at the section's frequency w = sqrt(den[2]); scaled by diag(w, w^2) both are O(U).
    """
    from scipy import signal

    num = np.trim_zeros(np.asarray(num, float), "f")  # leading zeros make scipy warn
    A, B, C, D = signal.tf2ss(num, den)
    w = math.sqrt(den[2])
    S = np.diag([w, w * w])
    Si = np.diag([1.0 / w, 1.0 / (w * w)])
    return S @ A @ Si, S @ B, C @ Si, D


def _series(first, second):
    """(A, B, C, D) of ``second`` driven by the output of ``first``."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


def wk_filter_ss(**over: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space realisation (A, B, C, D) of the Wk weighting, 8 states, D = 0.

    The four sections of :func:`wk_sections`, each realised with ``scipy.signal.tf2ss`` and
    scaled (:func:`_section_ss`), connected in series: high-pass -> low-pass -> a-v transition
    -> upward step. States 1-2 belong to the high-pass, 3-4 the low-pass, 5-6 the transition,
    7-8 the step. Keyword arguments override :data:`WK_PARAMETERS`.
    """
    sections = [_section_ss(n, d) for n, d in wk_sections(**over)]
    sys = sections[0]
    for sec in sections[1:]:
        sys = _series(sys, sec)
    return sys


def apply_wk(a, dt: float, **over: float) -> np.ndarray:
    """Wk-weighted acceleration of a signal sampled every ``dt`` s, filter starting at rest.

    The filter is discretised exactly for a signal linear between samples (first-order hold, what
    ``scipy.signal.lsim`` assumes): with E = expm([[A, B, 0], [0, 0, 1/dt], [0, 0, 0]] dt),
    x[k+1] = E11 x[k] + E12 u[k] + E13 (u[k+1] - u[k]) and y[k] = C x[k].

    Parameters
    ----------
    a : array_like, shape (T,) or (T, N)
        Acceleration samples (m/s^2), time along axis 0; N independent signals.
    dt : float, s
        Sampling period.
    **over : float
        Overrides of :data:`WK_PARAMETERS`.

    Returns
    -------
    numpy.ndarray
        The weighted acceleration, the shape of ``a``.
    """
    from scipy.linalg import expm

    a = np.asarray(a, dtype=float)
    A, B, C, _ = wk_filter_ss(**over)
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[n, n + 1] = A, B[:, 0], 1.0 / dt
    E = expm(M * dt)
    phi, g0, g1 = E[:n, :n], E[:n, n : n + 1], E[:n, n + 1 : n + 2]
    u = a.reshape(a.shape[0], -1)
    du = np.diff(u, axis=0)
    x = np.zeros((n, u.shape[1]))
    y = np.empty_like(u)
    c = C[0]
    for k in range(u.shape[0]):
        y[k] = c @ x
        if k + 1 < u.shape[0]:
            x = phi @ x + g0 * u[k] + g1 * du[k]
    return y.reshape(a.shape)


def wk_weighted(a, dt: float) -> np.ndarray:
    """The Wk-weighted acceleration of samples ``a`` (shape (T,) or (T, N)) every ``dt`` s.

    The same numbers as :func:`apply_wk` (the filter at rest, input linear between samples), run
    in modal form by :func:`runner.measures.lti_filter`: a recursion per pole instead of a
    matrix product per sample, the start-state response cached per (dt, T), so a study filters
    every seed's signal for the cost of eight first-order recursions. Each column on its own.
    """
    return lti_filter(_wk_ss_default(), a, dt)


_WK_SS: list = []


def _wk_ss_default():
    if not _WK_SS:
        _WK_SS.append(wk_filter_ss())
    return _WK_SS[0]


def _rms_acc_wk(x: Samples) -> float:
    """RMS of the body acceleration through Wk: filtered over the whole run from rest, windowed."""
    if "wk:acc" not in x.cache:
        x.cache["wk:acc"] = wk_weighted(x.whole("acc"), x.dt)
    a = x.cache["wk:acc"][x.mask]
    return float(np.sqrt(np.mean(a * a)))


register_measure("rms_acc_wk", ("acc",), _rms_acc_wk, "m/s^2", "RMS Wk-weighted body acceleration")


@register("wk_filter")
class WkFilter(Block):
    """ISO 2631-1 Wk frequency weighting of vertical acceleration, as a continuous LTI filter.

    ::

        y = Wk(s) u,   Wk = H_h H_l H_t H_s        (ISO 2631-1 Annex A, ISO 8041-1)

        H_h = s^2 / (s^2 + w1/Q1 s + w1^2)              H_l = w2^2 / (s^2 + w2/Q2 s + w2^2)
        H_t = w4^2 (1 + s/w3) / (s^2 + w4/Q4 s + w4^2)  H_s = K (s^2 + w5/Q5 s + w5^2) / (s^2 + w6/Q6 s + w6^2)

    with w_i = 2 pi f_i. Defaults are Wk's: band limits 0.4 and 100 Hz (Q = 1/sqrt 2), a-v
    transition at 12.5 Hz (Q4 = 0.63), upward step 2.37 -> 3.35 Hz (Q5 = Q6 = 0.91), K = 1. The
    weighting factor |Wk| is 0.48 at 1 Hz, peaks at 1.05 near 6.3 Hz and is 0.77 at 16 Hz (ISO
    2631-1 Table 3). Realised by :func:`wk_filter_ss` (scipy, computed once in ``prepare``): 8
    states, strictly proper, so ``y`` reads the state only and the filter can sit in a loop.

    Parameters
    ----------
    f1, f2 : float, Hz
        Band-limiting high-pass and low-pass corners (0.4, 100).
    Q1, Q2 : float, -
        Their quality factors (1/sqrt(2)).
    f3, f4 : float, Hz
        a-v transition: zero and pole frequency (12.5, 12.5).
    Q4 : float, -
        a-v transition quality factor (0.63).
    f5, Q5, f6, Q6 : float, Hz and -
        Upward step: numerator (2.37 Hz, 0.91) and denominator (3.35 Hz, 0.91).
    K : float, -
        Overall gain (1).

    Ports
    -----
    inputs: ``u`` (m/s^2) acceleration. outputs: ``y`` (m/s^2) Wk-weighted acceleration (state
    only, no feedthrough).

    States
    ------
    ``x1 .. x8`` (m/s^2-scaled section states), all 0 at t = 0: the filter starts at rest, so
    discard about 2 / f1 = 5 s before taking a stationary RMS.

    Examples
    --------
    .. code-block:: yaml

        wk: {type: wk_filter}
        # connections: {from: car.zs_ddot, to: wk.u}; the RMS of wk.y is ISO 2631-1's a_w
    """

    class Params(BlockParams):
        f1: float = param(0.4, "Hz", "band-limiting high-pass corner", gt=0)
        Q1: float = param(SQRT1_2, "-", "high-pass quality factor", gt=0)
        f2: float = param(100.0, "Hz", "band-limiting low-pass corner", gt=0)
        Q2: float = param(SQRT1_2, "-", "low-pass quality factor", gt=0)
        f3: float = param(12.5, "Hz", "a-v transition zero frequency", gt=0)
        f4: float = param(12.5, "Hz", "a-v transition pole frequency", gt=0)
        Q4: float = param(0.63, "-", "a-v transition quality factor", gt=0)
        f5: float = param(2.37, "Hz", "upward step numerator frequency", gt=0)
        Q5: float = param(0.91, "-", "upward step numerator quality factor", gt=0)
        f6: float = param(3.35, "Hz", "upward step denominator frequency", gt=0)
        Q6: float = param(0.91, "-", "upward step denominator quality factor", gt=0)
        K: float = param(1.0, "-", "overall gain")

    inputs = (Port("u", unit="m/s^2", description="acceleration"),)
    outputs = (Port("y", unit="m/s^2", description="Wk-weighted acceleration"),)
    states = tuple(f"x{i + 1}" for i in range(8))
    feedthrough = {}  # strictly proper: y = C x

    # The coefficients set the realisation (A, b, c): every parameter is structural, so a sweep
    # over them runs one compiled batch per value and the loop reads constant tuples (the same
    # code under the Python and numba backends).
    structural = ("f1", "Q1", "f2", "Q2", "f3", "f4", "Q4", "f5", "Q5", "f6", "Q6", "K")

    def prepare(self, params, dt):
        A, B, C, D = wk_filter_ss(**params.model_dump())
        if np.any(D != 0.0):  # pragma: no cover - the Wk cascade is strictly proper
            raise ValueError("wk_filter: the realisation has a direct term")
        return {
            "A": tuple(tuple(float(a) for a in row) for row in A),
            "b": tuple(float(v) for v in B[:, 0]),
            "c": tuple(float(v) for v in C[0]),
        }

    def derivatives(self, t, x, u, p):
        return ops.linear_map(p.A, x, p.b, u[0], 1.0)  # x' = A x + b u (zeros skipped)

    def output(self, t, x, u, p):
        return (ops.dot(p.c, x),)  # y = c x
