"""LQG controller of the linear quarter car: a steady-state Kalman predictor on the three noisy sensors
and the LQR gain of :mod:`blocks.suspension_lqr`, both discretised at the sensors' sample time.

The design (:func:`lqg_design`) is domain code; :class:`Lqg` is the discrete block that runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from runner.block import Block, BlockParams, Port, Signals, param, register
from runner.errors import DiagramError

from .quarter_car import QuarterCarParams

# the design model's car defaults: the linear quarter car's own, one copy of each number
_CAR = {k: f.default for k, f in QuarterCarParams.model_fields.items()}

__all__ = ["Lqg", "LqgDesign", "lqg_design", "van_loan_cost", "van_loan_noise"]

N_STATE = 5  # (zs, zs', zus, zus', zr)
N_MEAS = 3  # (zs'', zus'', zs - zus), measured


@dataclass(frozen=True)
class LqgDesign:
    """The sampled plant, the two Riccati solutions and the controller's matrices (period ``T``).

    Plant (state x = (zs, zs', zus, zus', zr), force u held over [t_k, t_k + T))::

        x[k+1] = Ad x[k] + Bd u[k] + w[k],   E[w w'] = Qw
        y[k]   = Cm x[k] + Dm u[k] + v[k],   E[v v'] = Rv = diag(sigma^2),   y = (zs'', zus'', zs - zus)

    Controller: u[k] = -K xhat[k], xhat[k+1] = Ad xhat + Bd u + L (y - Cm xhat - Dm u), i.e.
    xhat[k+1] = E (xhat[k], y[k]) with E = [Ad - Bd K - L (Cm - Dm K) | L].
    """

    T: float
    A: np.ndarray  # continuous (5, 5), blocks.suspension_lqr.augmented_plant
    Bu: np.ndarray  # (5, 1)
    G: np.ndarray  # (5, 1), road white noise input
    Ad: np.ndarray  # (5, 5)
    Bd: np.ndarray  # (5, 1)
    Qw: np.ndarray  # (5, 5) process noise over one period
    Cm: np.ndarray  # (3, 5)
    Dm: np.ndarray  # (3, 1)
    Rv: np.ndarray  # (3, 3)
    Qd: np.ndarray  # (5, 5) sampled cost on x
    Nd: np.ndarray  # (5, 1) sampled cross term
    Rd: np.ndarray  # (1, 1) sampled cost on u
    K: np.ndarray  # (1, 5) LQR gain, u = -K x
    P: np.ndarray  # (5, 5) LQR Riccati solution
    L: np.ndarray  # (5, 3) predictor gain (= Ad Lc)
    Lc: np.ndarray  # (5, 3) filter gain S Cm' (Cm S Cm' + Rv)^-1
    S: np.ndarray  # (5, 5) prior error covariance (Kalman Riccati solution)
    E: np.ndarray  # (5, 8) controller update


def van_loan_noise(A, G, T):
    """(Ad, Qw): expm(A T) and int_0^T e^{A s} G G' e^{A' s} ds (Van Loan, 1978)."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = G @ G.T
    M[n:, n:] = A.T
    F = expm(M * T)
    Ad = F[n:, n:].T
    return Ad, Ad @ F[:n, n:]


def van_loan_cost(A, B, Q, R, N, T):
    """(Ad, Bd, Qd, Rd, Nd): the ZOH sampling of x' = A x + B u and of the cost int z'Wz dt.

    With Fz = [[A, B], [0, 0]] and Mc = [[Q, N], [N', R]], the cost of one period from (x, u)
    held is (x, u)' Md (x, u) with Md = int_0^T e^{Fz' s} Mc e^{Fz s} ds (Van Loan, 1978).
    """
    from scipy.linalg import expm

    n, m = B.shape
    k = n + m
    Fz = np.zeros((k, k))
    Fz[:n, :n], Fz[:n, n:] = A, B
    Mc = np.block([[Q, N], [N.T, R]])
    H = np.zeros((2 * k, 2 * k))
    H[:k, :k] = -Fz.T
    H[:k, k:] = Mc
    H[k:, k:] = Fz
    E = expm(H * T)
    Phi = E[k:, k:]  # expm(Fz T) = [[Ad, Bd], [0, I]]
    Md = Phi.T @ E[:k, k:]
    Md = 0.5 * (Md + Md.T)
    return Phi[:n, :n], Phi[:n, n:], Md[:n, :n], Md[n:, n:], Md[:n, n:]


def _refine_dare(A, B, Q, R, N, P, steps: int = 3):
    """Newton (Hewer) steps on A'PA - P - (A'PB + N)(R + B'PB)^-1(B'PA + N') + Q = 0 from ``P``.

    Each step solves the Lyapunov equation of the loop closed by the current gain. With Ts = 1 ms
    the loop has eigenvalues within 1e-3 of 1 and scipy's ``solve_discrete_are`` leaves a
    relative residual of ~1e-5 (the road gain off by ~1e-6); two steps bring it to rounding.
    """
    from scipy.linalg import solve_discrete_lyapunov

    for _ in range(steps):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + N.T)
        Ak = A - B @ K
        P = solve_discrete_lyapunov(Ak.T, Q - N @ K - K.T @ N.T + K.T @ R @ K)
        P = 0.5 * (P + P.T)
    return P


def lqg_design(
    w_defl: float = 1.0,
    w_tyre: float = 1.0,
    r_force: float = 0.0,
    car=None,
    road=None,
    sigma=(0.05, 0.05, 5e-4),
    T: float = 1e-3,
) -> LqgDesign:
    """The discrete LQG of the quarter car on the ISO 8608 road (:class:`Lqg`'s docstring).

    ``car`` and ``road`` are what :func:`blocks.suspension_lqr.lqr_problem` takes (None: the
    quarter car's and the road block's defaults); ``sigma`` the noise std per sample of
    (zs'', zus'', zs - zus).
    """
    from scipy.linalg import solve_discrete_are

    from blocks.suspension_lqr import augmented_plant, lqr_problem

    A, Bu, G, Cz, Dz = augmented_plant(car, road)
    _, _, Q, R, N = lqr_problem(w_defl, w_tyre, r_force, car, road)
    Ad, Bd, Qd, Rd, Nd = van_loan_cost(A, Bu, Q, R, N, T)
    Ad_w, Qw = van_loan_noise(A, G, T)
    Qw = 0.5 * (Qw + Qw.T)
    # measurements: the car's zs'' and zus'' rows (zr = x5 drives the wheel) and the deflection
    Cm = np.vstack([A[1], A[3], Cz[1]])
    Dm = np.array([[Bu[1, 0]], [Bu[3, 0]], [0.0]])
    Rv = np.diag(np.asarray(sigma, dtype=float) ** 2)
    P = _refine_dare(Ad, Bd, Qd, Rd, Nd, solve_discrete_are(Ad, Bd, Qd, Rd, s=Nd))
    K = np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)
    zero = np.zeros((N_STATE, N_MEAS))
    S = _refine_dare(Ad.T, Cm.T, Qw, Rv, zero, solve_discrete_are(Ad.T, Cm.T, Qw, Rv))  # prior covariance
    Lc = S @ Cm.T @ np.linalg.inv(Cm @ S @ Cm.T + Rv)
    L = Ad @ Lc
    E = np.hstack([Ad - Bd @ K - L @ (Cm - Dm @ K), L])
    return LqgDesign(
        T=float(T), A=A, Bu=Bu, G=G, Ad=Ad, Bd=Bd, Qw=Qw, Cm=Cm, Dm=Dm, Rv=Rv,
        Qd=Qd, Nd=Nd, Rd=Rd, K=K, P=P, L=L, Lc=Lc, S=S, E=E,
    )  # fmt: skip


def _radius(M) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _scalar(v):
    return float(v) if np.asarray(v).ndim == 0 else v  # a plain float on the scalar path


def _row(M, i, v, n):
    """sum_j M[..., i, j] v[j] over j < n (M (rows, n) or a batch of them)."""
    acc = M[..., i, 0] * v[0]
    for j in range(1, n):
        acc = acc + M[..., i, j] * v[j]
    return acc


@register("lqg")
class Lqg(Block):
    """u[k] = -K xhat[k|k-1]: steady-state Kalman predictor on zs'', zus'', zs - zus and the LQR gain, sampled every Ts.

    The linear quarter car (ms, mus, Ks, Cs, Kus; Cus = 0) with the road as a state,
    x = (zs, zs', zus, zus', zr) (:func:`blocks.suspension_lqr.augmented_plant`). The road is the
    ``iso8608_road`` block's shaping filter, zr' = -a zr + b w with w unit-intensity white noise,
    a = 2 pi n00 v, b = 2 pi n0 sqrt(Gq v intensity): first-order filtered white noise (the road
    velocity is white noise above the corner f0 = n00 v; n00 > 0 keeps zr stationary, which the
    LQR's cost needs). Everything is designed once per variant in ``prepare``
    (:func:`lqg_design`), at the period Ts:

    - plant: x[k+1] = Ad x + Bd u + w, Ad = e^{A Ts}, u held over the period (ZOH);
      E[w w'] = Qw = int_0^Ts e^{A s} G G' e^{A' s} ds (the road's white noise, Van Loan);
    - sensors: y = (zs'', zus'', zs - zus) = Cm x + Dm u + v, v white per sample with std
      (sigma_acc_s, sigma_acc_us, sigma_defl) (the ``accelerometer`` / ``potentiometer`` blocks);
    - LQR: the cost of :func:`blocks.suspension_lqr.lqr_problem`, J = E[zs''^2] / acc_p^2 +
      w_defl E[defl^2] / defl_p^2 + w_tyre E[F_t^2] / tyre_p^2 + r_force E[u^2] / tyre_p^2,
      sampled exactly over the hold (its integral over one period: Qd, Rd and the cross term Nd,
      Van Loan), K = (Rd + Bd' P Bd)^-1 (Bd' P Ad + Nd') with P from the discrete Riccati equation
      (scipy, refined by Newton steps to rounding);
    - Kalman predictor: S from the discrete Riccati equation of (Ad', Cm', Qw, Rv),
      L = Ad S Cm' (Cm S Cm' + Rv)^-1.

    At each sample hit t_k the output u[k] = -K xhat[k] is computed from the held estimate (the
    prediction of x(t_k) from the measurements up to t_{k-1}), so no output reads an input (the
    body acceleration reads u: the loop closes through the held state). Then the update reads
    y[k] and xhat[k+1] = Ad xhat + Bd u[k] + L (y[k] - Cm xhat - Dm u[k]). Between hits u is
    held. xhat[0] = 0. This is the optimal controller for the sampled model when u[k] may use
    the measurements up to t_{k-1} (separation principle).

    Parameters
    ----------
    w_defl, w_tyre : float
        LQR weights on deflection and tyre force (1, 1), as in ``suspension_lqr.lqr_problem``.
    r_force : float
        Force weight (0: none needed, u enters zs'').
    ms, mus, Ks, Cs, Kus : float
        The car the design assumes (the ``quarter_car`` defaults).
    sigma_acc_s, sigma_acc_us : float, m/s^2
        Accelerometer noise std per sample (0.05). sigma_defl : float, m (5e-4).
    Gq, n0, n00, v, intensity : float
        The road model (the ``iso8608_road`` defaults: 512e-6 m^3, 0.1, 0.011 cycles/m, 15 m/s, 0.5).
    sample_time : float, s
        Ts (1e-3), a multiple of the runner step.

    Ports
    -----
    inputs: ``zs_ddot`` (m/s^2), ``zus_ddot`` (m/s^2), ``deflection`` (m), the measurements.
    outputs: ``u`` (N) force; the estimates ``zs``, ``zs_dot``, ``zus``, ``zus_dot``, ``zr``
    (xhat[k], held). No output reads an input.

    Example
    -------
    .. code-block:: yaml

        ctrl: {type: lqg, params: {w_defl: 1.0, w_tyre: 1.0, sample_time: 0.001}}
        # connections: {from: acc_s.m, to: ctrl.zs_ddot}, {from: acc_us.m, to: ctrl.zus_ddot},
        #              {from: pot.m, to: ctrl.deflection}, {from: ctrl.u, to: car.u}
    """

    class Params(BlockParams):
        w_defl: float = param(1.0, "-", "LQR weight on the deflection (relative to passive)", ge=0)
        w_tyre: float = param(1.0, "-", "LQR weight on the tyre force (relative to passive)", ge=0)
        r_force: float = param(0.0, "-", "LQR weight on the force (relative to passive tyre force)", ge=0)
        ms: float = param(_CAR["ms"], "kg", "sprung mass of the design model", gt=0)
        mus: float = param(_CAR["mus"], "kg", "unsprung mass of the design model", gt=0)
        Ks: float = param(_CAR["Ks"], "N/m", "suspension spring of the design model", gt=0)
        Cs: float = param(_CAR["Cs"], "N s/m", "suspension damping of the design model", ge=0)
        Kus: float = param(_CAR["Kus"], "N/m", "tyre stiffness of the design model", gt=0)
        sigma_acc_s: float = param(0.05, "m/s^2", "body accelerometer noise std per sample", gt=0)
        sigma_acc_us: float = param(0.05, "m/s^2", "wheel accelerometer noise std per sample", gt=0)
        sigma_defl: float = param(5e-4, "m", "deflection sensor noise std per sample", gt=0)
        Gq: float = param(512e-6, "m^3", "road roughness Gd(n0) of the road model", gt=0)
        n0: float = param(0.1, "cycles/m", "reference spatial frequency of the road model", gt=0)
        n00: float = param(0.011, "cycles/m", "low-frequency corner of the road model (> 0)", gt=0)
        v: float = param(15.0, "m/s", "vehicle speed of the road model", gt=0)
        intensity: float = param(0.5, "-", "two-sided PSD of the road model's white noise", gt=0)
        sample_time: float = param(1e-3, "s", "controller period Ts (a multiple of the runner step)", gt=0)

    inputs = (
        Port("zs_ddot", unit="m/s^2", description="measured body acceleration"),
        Port("zus_ddot", unit="m/s^2", description="measured wheel acceleration"),
        Port("deflection", unit="m", description="measured suspension deflection zs - zus"),
    )
    outputs = (
        Port("u", unit="N", description="actuator force (held between samples)"),
        Port("zs", unit="m", description="estimate of zs"),
        Port("zs_dot", unit="m/s", description="estimate of zs'"),
        Port("zus", unit="m", description="estimate of zus"),
        Port("zus_dot", unit="m/s", description="estimate of zus'"),
        Port("zr", unit="m", description="estimate of the road height"),
    )
    discrete_states = ("zs", "zs_dot", "zus", "zus_dot", "zr")
    structural = ("sample_time",)
    feedthrough = {}  # every output comes from the held estimate

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    @staticmethod
    def design(params: BlockParams) -> LqgDesign:
        """The :class:`LqgDesign` of a parameter set."""
        car = {k: getattr(params, k) for k in ("ms", "mus", "Ks", "Cs", "Kus")}
        road = {k: getattr(params, k) for k in ("Gq", "n0", "n00", "v", "intensity")}
        return lqg_design(
            params.w_defl,
            params.w_tyre,
            params.r_force,
            car,
            road,
            (params.sigma_acc_s, params.sigma_acc_us, params.sigma_defl),
            params.sample_time,
        )

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        import warnings

        from scipy.linalg import LinAlgWarning

        why = ""
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LinAlgWarning)  # the result is judged below
                warnings.simplefilter("ignore", RuntimeWarning)
                d = self.design(params)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            why = str(e) or type(e).__name__
        else:
            if not (np.all(np.isfinite(d.K)) and np.all(np.isfinite(d.E))):
                why = "the gains are not finite"
            elif max(_radius(d.Ad - d.Bd @ d.K), _radius(d.Ad - d.L @ d.Cm)) >= 1.0:
                why = "the regulator or the predictor is not stable"
        if why:
            raise DiagramError(
                f"lqg {self.name}: no LQG design for these parameters ({why})",
                suggestion="check the car (ms, mus, Ks, Cs, Kus), road and noise numbers and the weights",
            )
        return {"k": np.ascontiguousarray(-d.K[0]), "E": np.ascontiguousarray(d.E)}

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        k = p.k
        f = k[..., 0] * x[0] + k[..., 1] * x[1] + k[..., 2] * x[2] + k[..., 3] * x[3] + k[..., 4] * x[4]
        return (_scalar(f), x[0], x[1], x[2], x[3], x[4])

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        v = (x[0], x[1], x[2], x[3], x[4], u[0], u[1], u[2])
        E = p.E
        return (
            _scalar(_row(E, 0, v, 8)),
            _scalar(_row(E, 1, v, 8)),
            _scalar(_row(E, 2, v, 8)),
            _scalar(_row(E, 3, v, 8)),
            _scalar(_row(E, 4, v, 8)),
        )
