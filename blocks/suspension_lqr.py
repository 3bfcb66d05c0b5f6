"""The linear optimum as an anchor: full-state LQR of the quarter car on the ISO 8608 road.

Domain code, no block. The linear quarter car of :mod:`blocks.quarter_car` (its
``QuarterCarParams`` defaults: ms, mus, Ks, Cs, Kus; Cus = 0) is driven by the ``iso8608_road``
block's shaping filter (:mod:`blocks.road`)::

    zr' = -a zr + b w,   a = 2 pi n00 v,   b = 2 pi n0 sqrt(Gq v intensity)

with w unit-intensity white noise, so the plant with the road state is

    x = (zs, zs', zus, zus', zr),   x' = A x + B u + G w.

The actuator force u acts between body (+) and wheel (-), on top of the passive spring and
damper. Its performance outputs are z = (zs'', zs - zus, Kus (zus - zr)) = Cz x + Dz u, and the
LQR minimises the stationary cost (Hrovat's quarter-car problem, made dimensionless by the passive
car's RMS values on the same road)::

    J = E[zs''^2] / acc_p^2 + w_defl E[(zs - zus)^2] / defl_p^2 + w_tyre E[F_t^2] / tyre_p^2
        (+ r_force E[u^2] / tyre_p^2)

The force enters the acceleration, so R = Dz' W Dz > 0 without a force penalty. The optimal gain
is K = R^-1 (B' P + N') with P from the continuous algebraic Riccati equation (scipy), the
closed loop's stationary covariance X from A_cl X + X A_cl' + G G' = 0 (Lyapunov), and every RMS
is sqrt(c X c'). The passive car is K = 0, so LQR's cost is never above it.

:func:`lqr_wk` is the same problem with ISO 2631-1 comfort: the Wk filter of
:mod:`blocks.comfort` appended to the plant (13 states) and a_w in place of zs'' in J (it needs a
small force weight, since a_w does not read u directly).

python-control is imported only where it is used (:func:`transmissibility`): state-space systems
``control.ss`` and ``control.frequency_response`` give the Bode magnitudes of the body
acceleration, deflection, tyre force and body displacement over the road input zr.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blocks.quarter_car import QuarterCarParams
from blocks.road import Iso8608Road

__all__ = [
    "MEASURES",
    "OUTPUTS",
    "RoadFilter",
    "augmented_plant",
    "closed_loop_rms",
    "closed_loop_ss",
    "hrovat_front",
    "lqr_gain",
    "lqr_problem",
    "lqr_wk",
    "passive_rms",
    "passive_transmissibility",
    "quarter_car_ss",
    "road_filter",
    "stationary_rms",
    "transmissibility",
    "weighted_cost",
    "wk_augmented_plant",
]

OUTPUTS = ("zs_ddot", "deflection", "tire_force", "zs")
"""Outputs of :func:`quarter_car_ss` and the transmissibility functions, in order."""
MEASURES = ("rms_acc", "rms_defl", "rms_tyre")
"""RMS of body acceleration (m/s^2), suspension deflection (m), dynamic tyre force (N)."""


@dataclass(frozen=True)
class RoadFilter:
    """The ISO 8608 road of the ``iso8608_road`` block as zr' = -a zr + b w (w unit intensity)."""

    a: float  # 2 pi f0, rad/s
    b: float  # m / sqrt(s)
    Gq: float
    n0: float
    v: float
    intensity: float

    @property
    def f0(self) -> float:
        """Low-frequency corner n00 v (Hz)."""
        return self.a / (2.0 * math.pi)

    def psd(self, f):
        """One-sided PSD of zr (m^2/Hz): 2 intensity Gq n0^2 v / (f^2 + f0^2) (the road block's)."""
        f = np.asarray(f, dtype=float)
        return 2.0 * self.intensity * self.Gq * self.n0**2 * self.v / (f**2 + self.f0**2)


def road_filter(road=None) -> RoadFilter:
    """The shaping filter of an ``iso8608_road`` parameter set (default: the block's defaults).

    Parameters
    ----------
    road : Iso8608Road.Params or dict or None
        The road block's parameters (``road_class`` or ``Gq``, ``n0``, ``n00``, ``v``,
        ``intensity``); a dict is validated by the block's model.
    """
    if road is None:
        road = Iso8608Road.Params()
    elif isinstance(road, dict):
        road = Iso8608Road.Params(**road)
    a = 2.0 * math.pi * road.n00 * road.v
    if a <= 0.0:
        raise ValueError("the ISO road needs n00 > 0 for a stationary RMS (n00 = 0 is a random walk)")
    b = 2.0 * math.pi * road.n0 * math.sqrt(road.gq * road.v * road.intensity)
    return RoadFilter(a=a, b=b, Gq=road.gq, n0=road.n0, v=road.v, intensity=road.intensity)


def _car(car) -> QuarterCarParams:
    if car is None:
        car = QuarterCarParams()
    elif isinstance(car, dict):
        car = QuarterCarParams(**car)
    if car.Cus != 0.0:
        raise ValueError("the LQR anchor models Cus = 0 (the ISO road has no finite rate zr')")
    return car


def quarter_car_ss(car=None):
    """Linear quarter car (A, B, C, D): states (zs, zs', zus, zus'), inputs (zr, u), outputs OUTPUTS.

    From the paper's two equations (section 1) with Cus = 0::

        ms zs''  = -Ks (zs - zus) - Cs (zs' - zus') + u
        mus zus'' = Ks (zs - zus) + Cs (zs' - zus') - Kus (zus - zr) - u
    """
    c = _car(car)
    ms, mus, Ks, Cs, Kus = c.ms, c.mus, c.Ks, c.Cs, c.Kus
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-Ks / ms, -Cs / ms, Ks / ms, Cs / ms],
            [0.0, 0.0, 0.0, 1.0],
            [Ks / mus, Cs / mus, -(Ks + Kus) / mus, -Cs / mus],
        ]
    )
    B = np.array([[0.0, 0.0], [0.0, 1.0 / ms], [0.0, 0.0], [Kus / mus, -1.0 / mus]])
    C = np.vstack([A[1], [1.0, 0.0, -1.0, 0.0], [0.0, 0.0, Kus, 0.0], [1.0, 0.0, 0.0, 0.0]])
    D = np.array([B[1], [0.0, 0.0], [-Kus, 0.0], [0.0, 0.0]])
    return A, B, C, D


def augmented_plant(car=None, road=None):
    """Car + road filter: (A, Bu, G, Cz, Dz) with x = (zs, zs', zus, zus', zr).

    ``Cz``/``Dz`` rows are the performance outputs (zs'', zs - zus, Kus (zus - zr)) (MEASURES).
    """
    Ac, Bc, Cc, Dc = quarter_car_ss(car)
    rf = road if isinstance(road, RoadFilter) else road_filter(road)
    A = np.zeros((5, 5))
    A[:4, :4] = Ac
    A[:4, 4] = Bc[:, 0]  # zr = x5 drives the car
    A[4, 4] = -rf.a
    Bu = np.vstack([Bc[:, 1:2], [[0.0]]])
    G = np.zeros((5, 1))
    G[4, 0] = rf.b
    Cz = np.hstack([Cc[:3], Dc[:3, 0:1]])
    Dz = Dc[:3, 1:2]
    return A, Bu, G, Cz, Dz


def stationary_rms(A_cl, G, C_out) -> np.ndarray:
    """sqrt(diag(C X C')) with A_cl X + X A_cl' + G G' = 0 (the stationary covariance)."""
    from scipy.linalg import solve_continuous_lyapunov

    if np.max(np.linalg.eigvals(A_cl).real) >= 0.0:
        raise ValueError("the closed loop is not asymptotically stable: no stationary RMS")
    X = solve_continuous_lyapunov(A_cl, -G @ G.T)
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", C_out, X, C_out), 0.0))


def closed_loop_rms(K, car=None, road=None) -> dict[str, float]:
    """RMS of MEASURES and of the Wk-weighted body acceleration under u = -K x.

    ``K`` has shape (1, 5); zeros give the passive car. ``rms_acc_wk`` (m/s^2) is ISO 2631-1's
    a_w: the Wk filter of :mod:`blocks.comfort` (8 states) appended to the loop, driven by zs''.
    """
    from blocks.comfort import wk_filter_ss

    A, Bu, G, Cz, Dz = augmented_plant(car, road)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    A_cl, C_cl = A - Bu @ K, Cz - Dz @ K
    Aw, Bw, Cw, _ = wk_filter_ss()
    n, m = A.shape[0], Aw.shape[0]
    A_big = np.block([[A_cl, np.zeros((n, m))], [Bw @ C_cl[0:1], Aw]])
    G_big = np.vstack([G, np.zeros((m, 1))])
    C_big = np.vstack([np.hstack([C_cl, np.zeros((3, m))]), np.hstack([np.zeros((1, n)), Cw])])
    rms = stationary_rms(A_big, G_big, C_big)
    return dict(zip(MEASURES + ("rms_acc_wk",), (float(v) for v in rms)))


def passive_rms(car=None, road=None) -> dict[str, float]:
    """Stationary RMS body acceleration, deflection, tyre force (and Wk acceleration), passive car."""
    return closed_loop_rms(np.zeros((1, 5)), car, road)


def lqr_problem(w_defl: float, w_tyre: float = 0.0, r_force: float = 0.0, car=None, road=None):
    """(A, B, Q, R, N) of the dimensionless Hrovat cost J (module docstring) for u = -K x.

    Q = Cz' W Cz, N = Cz' W Dz, R = Dz' W Dz + r_force / tyre_p^2 with W = diag(1 / acc_p^2,
    w_defl / defl_p^2, w_tyre / tyre_p^2) and the passive RMS values on the same road.
    """
    if w_defl < 0 or w_tyre < 0 or r_force < 0:
        raise ValueError("the weights must be >= 0")
    A, Bu, _, Cz, Dz = augmented_plant(car, road)
    p = passive_rms(car, road)
    W = np.diag([1.0 / p["rms_acc"] ** 2, w_defl / p["rms_defl"] ** 2, w_tyre / p["rms_tyre"] ** 2])
    Q = Cz.T @ W @ Cz
    N = Cz.T @ W @ Dz
    R = Dz.T @ W @ Dz + r_force / p["rms_tyre"] ** 2
    return A, Bu, Q, R, N


def lqr_gain(w_defl: float, w_tyre: float = 0.0, r_force: float = 0.0, car=None, road=None):
    """Optimal full-state gain K (1 x 5), Riccati solution P and the optimal cost tr(G' P G).

    Returns
    -------
    K : numpy.ndarray, shape (1, 5)
        u = -K (zs, zs', zus, zus', zr).
    P : numpy.ndarray, shape (5, 5)
        Stabilising solution of A'P + PA - (PB + N) R^-1 (B'P + N') + Q = 0.
    cost : float
        The stationary cost J of the optimum, tr(G' P G).
    """
    from scipy.linalg import solve_continuous_are

    A, Bu, Q, R, N = lqr_problem(w_defl, w_tyre, r_force, car, road)
    P = solve_continuous_are(A, Bu, Q, R, s=N)
    K = np.linalg.solve(R, Bu.T @ P + N.T)
    G = augmented_plant(car, road)[2]
    return K, P, float((G.T @ P @ G)[0, 0])


def weighted_cost(rms: dict[str, float], w_defl: float, w_tyre: float, passive: dict[str, float]) -> float:
    """J of a set of RMS values (no force penalty), relative to ``passive`` (whose J = 1 + w's)."""
    return (
        rms["rms_acc"] ** 2 / passive["rms_acc"] ** 2
        + w_defl * rms["rms_defl"] ** 2 / passive["rms_defl"] ** 2
        + w_tyre * rms["rms_tyre"] ** 2 / passive["rms_tyre"] ** 2
    )


def hrovat_front(w_defl=None, w_tyre: float = 0.0, car=None, road=None) -> dict[str, np.ndarray]:
    """The LQR trade-off curve over the deflection weight, with the passive car's values.

    Parameters
    ----------
    w_defl : array_like or None
        Deflection weights (default 51 values, 10^-2 .. 10^3).
    w_tyre : float
        Tyre-force weight, the same for every point.

    Returns
    -------
    dict
        ``w_defl``, ``rms_acc``, ``rms_defl``, ``rms_tyre``, ``rms_acc_wk``, ``cost`` (J of each optimum) and
        ``passive_cost`` (J of the passive car at the same weights): arrays, one entry per weight;
        ``passive``: the passive RMS values (dict of floats).
    """
    w = np.logspace(-2, 3, 51) if w_defl is None else np.asarray(w_defl, dtype=float)
    rf = road if isinstance(road, RoadFilter) else road_filter(road)
    passive = passive_rms(car, rf)
    rows = []
    for wd in w:
        K, _, cost = lqr_gain(float(wd), w_tyre, 0.0, car, rf)
        rms = closed_loop_rms(K, car, rf)
        rows.append(
            (
                rms["rms_acc"],
                rms["rms_defl"],
                rms["rms_tyre"],
                rms["rms_acc_wk"],
                cost,
                weighted_cost(passive, float(wd), w_tyre, passive),
            )
        )
    arr = np.array(rows)
    return {
        "w_defl": w,
        "rms_acc": arr[:, 0],
        "rms_defl": arr[:, 1],
        "rms_tyre": arr[:, 2],
        "rms_acc_wk": arr[:, 3],
        "cost": arr[:, 4],
        "passive_cost": arr[:, 5],
        "passive": passive,
    }


def closed_loop_ss(K, car=None):
    """(A, B, C, D) from zr to OUTPUTS of the car under u = -K (zs, zs', zus, zus', zr).

    The road state of the full-state feedback is the input zr here, so the system is the car's
    four states: A - Bu Kx, B_zr - Bu Kr, C - D_u Kx, D_zr - D_u Kr.
    """
    A, B, C, D = quarter_car_ss(car)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    Kx, Kr = K[:, :4], K[:, 4:5]
    bu, du = B[:, 1:2], D[:, 1:2]
    return A - bu @ Kx, B[:, 0:1] - bu @ Kr, C - du @ Kx, D[:, 0:1] - du @ Kr


def transmissibility(A, B, C, D, f, names=OUTPUTS) -> dict[str, np.ndarray]:
    """Bode magnitude |H(j 2 pi f)| of each output over the (single) input, by python-control.

    Parameters
    ----------
    A, B, C, D : array_like
        A system with one input (zr) and one output per name.
    f : array_like, Hz
        Frequencies.
    names : sequence of str
        Output names, one per row of C.

    Returns
    -------
    dict
        name -> magnitude array (output unit per metre of road), and ``"f"``.
    """
    import control

    sys = control.ss(A, B, C, D)
    if sys.ninputs != 1 or sys.noutputs != len(names):
        raise ValueError(f"need 1 input and {len(names)} outputs, got {sys.ninputs} and {sys.noutputs}")
    f = np.asarray(f, dtype=float)
    resp = control.frequency_response(sys, 2.0 * math.pi * f)
    mag = np.asarray(resp.magnitude).reshape(len(names), f.size)
    out = {name: mag[i] for i, name in enumerate(names)}
    out["f"] = f
    return out


def passive_transmissibility(f, car=None) -> dict[str, np.ndarray]:
    """Transmissibility of the passive car (u = 0): zr -> OUTPUTS."""
    return transmissibility(*closed_loop_ss(np.zeros((1, 5)), car), f)


def wk_augmented_plant(car=None, road=None):
    """Plant + road + the Wk filter on zs'': (A, Bu, G, C) with 13 states, C rows (a_w, defl, tyre, zs'').

    The filter states are part of the state the LQR feeds back (a dynamic controller in the car's
    terms). Only the last row (unweighted zs'') reads u; its D is ``augmented_plant``'s Dz[0].
    """
    from blocks.comfort import wk_filter_ss

    A, Bu, G, Cz, Dz = augmented_plant(car, road)
    Aw, Bw, Cw, _ = wk_filter_ss()
    n, m = A.shape[0], Aw.shape[0]
    A_big = np.block([[A, np.zeros((n, m))], [Bw @ Cz[0:1], Aw]])
    B_big = np.vstack([Bu, Bw @ Dz[0:1]])
    G_big = np.vstack([G, np.zeros((m, 1))])
    C_big = np.vstack(
        [
            np.hstack([np.zeros((1, n)), Cw]),
            np.hstack([Cz[1:3], np.zeros((2, m))]),
            np.hstack([Cz[0:1], np.zeros((1, m))]),
        ]
    )
    return A_big, B_big, G_big, C_big, Dz[0:1]


def lqr_wk(w_defl: float, w_tyre: float = 0.0, r_force: float = 1e-4, car=None, road=None):
    """LQR on ISO 2631-1 comfort: J = a_w^2 / a_w,p^2 + w_defl (...) + w_tyre (...) + r_force E[u^2] / tyre_p^2.

    a_w is the Wk-weighted body acceleration (no direct term in u), so a force penalty
    ``r_force`` > 0 is needed. Returns K of shape (1, 13), the cost J without the force term,
    the RMS dict (``rms_acc_wk``, ``rms_defl``, ``rms_tyre``, ``rms_acc``, ``rms_force`` in N)
    and the problem (A, B, Q, R, P, G) for checks; tr(G' P G) is J plus the force term.
    """
    from scipy.linalg import solve_continuous_are

    if r_force <= 0 or w_defl < 0 or w_tyre < 0:
        raise ValueError("lqr_wk needs r_force > 0 and weights >= 0")
    A, B, G, C, d_acc = wk_augmented_plant(car, road)
    p = passive_rms(car, road)
    W = np.diag([1.0 / p["rms_acc_wk"] ** 2, w_defl / p["rms_defl"] ** 2, w_tyre / p["rms_tyre"] ** 2])
    Q = C[:3].T @ W @ C[:3]
    R = np.array([[r_force / p["rms_tyre"] ** 2]])
    P = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    C_cl = np.vstack([C[:3], C[3:4] - d_acc @ K, -K])  # ..., zs'' (reads u), u itself
    rms = stationary_rms(A - B @ K, G, C_cl)
    out = {
        "rms_acc_wk": float(rms[0]),
        "rms_defl": float(rms[1]),
        "rms_tyre": float(rms[2]),
        "rms_acc": float(rms[3]),
        "rms_force": float(rms[4]),
    }
    cost = (
        out["rms_acc_wk"] ** 2 / p["rms_acc_wk"] ** 2
        + w_defl * out["rms_defl"] ** 2 / p["rms_defl"] ** 2
        + w_tyre * out["rms_tyre"] ** 2 / p["rms_tyre"] ** 2
    )
    return K, cost, out, (A, B, Q, R, P, G)
