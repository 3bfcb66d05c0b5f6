"""Linear Kalman filter that recovers zs and zus from two accelerometers and a potentiometer.

The paper (section 4, its equations (3)-(4), which it does not print) describes two double
integrators driven by the measured accelerations and corrected by the measured suspension
deflection. paper-notes item 15 fills the gap: the sum zs + zus is unobservable from the
deflection alone, so a pseudo-measurement zus ~ 0 is added.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from runner import ops
from runner.block import Block, BlockParams, Port, Signals, param, register

__all__ = ["KalmanFilter", "kalman_gain", "model_matrices"]


def model_matrices(
    Ts: float, sigma_acc_s: float, sigma_acc_us: float, sigma_defl: float, sigma_pseudo: float
):
    """Discrete model of the filter: ``F, G, H, Q, R`` for the state (zs, zs', zus, zus').

    x[k+1] = F x[k] + G (m1, m2)[k] + G w[k],   y[k] = H x[k] + v[k],   y = (zs - zus, zus)

    with the accelerations held over a sample (zero-order hold), ``Q = G diag(sigma_acc^2) G^T``
    (accelerometer noise entering as acceleration) and ``R = diag(sigma_defl^2, sigma_pseudo^2)``.
    """
    Ts = float(Ts)
    F = np.array([[1.0, Ts, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, Ts], [0.0, 0.0, 0.0, 1.0]])
    G = np.array([[Ts * Ts / 2.0, 0.0], [Ts, 0.0], [0.0, Ts * Ts / 2.0], [0.0, Ts]])
    H = np.array([[1.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Q = G @ np.diag([sigma_acc_s**2, sigma_acc_us**2]) @ G.T
    R = np.diag([sigma_defl**2, sigma_pseudo**2])
    return F, G, H, Q, R


def kalman_gain(P, H, R):
    """Kalman gain ``K = P H^T (H P H^T + R)^-1`` for a prior covariance ``P`` (broadcasts over ``...``)."""
    PHt = P @ np.swapaxes(H, -1, -2)
    S = H @ PHt + R
    return PHt @ np.linalg.inv(S)


def _scalar(v):
    return float(v) if np.asarray(v).ndim == 0 else v  # a plain float on the scalar path


@register("kalman_filter")
class KalmanFilter(Block):
    """Kalman filter over two double integrators: estimates zs, zs', zus, zus' (section 4).

    State x = (zs, zs', zus, zus'), inputs m1 = zs'' and m2 = zus'' (measured), measurement
    y = (m3, 0): the measured deflection zs - zus and the pseudo-measurement zus ~ 0
    (paper-notes 15)::

        x[k+1] = F x[k] + G (m1, m2)[k]          F = diag(D, D), D = [[1, Ts], [0, 1]]
        y[k]   = H x[k],  H = [[1, 0, -1, 0], [0, 0, 1, 0]]
        Q = G diag(sigma_acc_s^2, sigma_acc_us^2) G^T,   R = diag(sigma_defl^2, sigma_pseudo^2)
        P0 = p0 I, x0 = 0

    Order and timing. The discrete states hold the *prior* (x[k|k-1], P[k|k-1]) for the next
    sample instant t_k. At the sample hit t_k the runner first evaluates the outputs from the
    held x[k|k-1], then ``update`` reads m1, m2, m3 at t_k and

    1. corrects with y[k]: K = P H^T (H P H^T + R)^-1, x[k|k] = x + K (y - H x),
       P[k|k] = (I - K H) P (I - K H)^T + K R K^T (Joseph form, stays symmetric positive definite);
    2. predicts with the held accelerations: x[k+1|k] = F x[k|k] + G (m1, m2)[k],
       P[k+1|k] = F P[k|k] F^T + Q.

    So the output at t_k is the estimate of the state at t_k from the measurements up to
    t_{k-1}, held until the next hit: no output reads an input directly. The gain converges to
    the steady-state gain of the discrete Riccati equation (see :func:`kalman_gain`).

    Parameters
    ----------
    sample_time : float, s
        Filter period Ts (1 ms, paper-notes 15); a multiple of the runner step.
    sigma_acc_s, sigma_acc_us : float, m/s^2
        Accelerometer noise std per filter sample (0.05, paper-notes 16): Q.
    sigma_defl : float, m
        Potentiometer noise std (0.5 mm): R.
    sigma_pseudo : float, m
        Std of the pseudo-measurement zus ~ 0 (0.1 m).
    p0 : float, m^2 (and (m/s)^2)
        Initial covariance P0 = p0 I (1: "chosen large enough").

    Ports: in ``m1`` (m/s^2), ``m2`` (m/s^2), ``m3`` (m); out ``zs``, ``zs_dot``, ``zus``,
    ``zus_dot`` and the prior standard deviations ``zs_std``, ``zus_std`` (sqrt of P's diagonal).
    Discrete states: ``xhat`` (4,) and ``P`` (4, 4), with a leading batch axis in a batch.

    Example
    -------
    .. code-block:: yaml

        kf: {type: kalman_filter, params: {sample_time: 0.001, sigma_acc_s: 0.05, sigma_defl: 0.0005}}
        # connections: {from: acc_s.y, to: kf.m1}, {from: acc_us.y, to: kf.m2}, {from: pot.y, to: kf.m3}
    """

    class Params(BlockParams):
        sample_time: float = param(1e-3, "s", "filter period Ts (a multiple of the runner step)", gt=0)
        sigma_acc_s: float = param(0.05, "m/s^2", "sprung-mass accelerometer noise std per sample (Q)", gt=0)
        sigma_acc_us: float = param(
            0.05, "m/s^2", "unsprung-mass accelerometer noise std per sample (Q)", gt=0
        )
        sigma_defl: float = param(5e-4, "m", "potentiometer (deflection) noise std (R)", gt=0)
        sigma_pseudo: float = param(0.1, "m", "std of the pseudo-measurement zus ~ 0 (R)", gt=0)
        p0: float = param(1.0, "m^2", "initial covariance P0 = p0 I", gt=0)

    inputs = (
        Port("m1", unit="m/s^2", description="measured sprung-mass acceleration"),
        Port("m2", unit="m/s^2", description="measured unsprung-mass acceleration"),
        Port("m3", unit="m", description="measured suspension deflection zs - zus"),
    )
    outputs = (
        Port("zs", unit="m"),
        Port("zs_dot", unit="m/s"),
        Port("zus", unit="m"),
        Port("zus_dot", unit="m/s"),
        Port("zs_std", unit="m", description="prior std of zs"),
        Port("zus_std", unit="m", description="prior std of zus"),
    )
    discrete_states = ("xhat", "P")
    structural = ("sample_time",)  # the block's period
    feedthrough = {}  # every output comes from the held estimate

    def configure(self, params: BlockParams) -> None:
        self.sample_time = params.sample_time

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        F, G, H, Q, R = model_matrices(
            params.sample_time,
            params.sigma_acc_s,
            params.sigma_acc_us,
            params.sigma_defl,
            params.sigma_pseudo,
        )
        return {
            "F": F,
            "G": G,
            "H": H,
            "Q": Q,
            "R": R,
            "p0": params.p0,
            "Ft": F.T.copy(),
            "Ht": H.T.copy(),
            "I4": np.eye(4),
        }

    def initial_discrete_state(self, p: SimpleNamespace) -> Signals:
        return (np.zeros(4), p.p0 * np.eye(4))

    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xh, P = x
        return (
            _scalar(xh[..., 0]),
            _scalar(xh[..., 1]),
            _scalar(xh[..., 2]),
            _scalar(xh[..., 3]),
            _scalar(np.sqrt(P[..., 0, 0])),
            _scalar(np.sqrt(P[..., 2, 2])),
        )

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        xh, P = x
        m1, m2, m3 = u
        H, R = p.H, p.R
        # 1. correct with y = (m3, 0): K = P H^T S^-1, S = H P H^T + R (2 x 2, inverted in closed form)
        PHt = P @ p.Ht
        S = H @ PHt + R
        s00, s01, s10, s11 = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
        det = s00 * s11 - s01 * s10
        Sinv = np.stack((ops.stack((s11, -s01)), ops.stack((-s10, s00))), -2) / _col(_col(det))
        K = PHt @ Sinv
        innov_d = m3 - (xh[..., 0] - xh[..., 2])  # measured deflection minus predicted
        innov_p = -xh[..., 2]  # pseudo-measurement zus = 0
        xc = xh + K[..., 0] * _col(innov_d) + K[..., 1] * _col(innov_p)
        IKH = p.I4 - K @ H
        Pc = IKH @ P @ ops.matrix_transpose(IKH) + K @ R @ ops.matrix_transpose(K)  # Joseph form
        # 2. predict with the accelerations held over the sample
        xn = (xc[..., None, :] @ p.Ft)[..., 0, :] + p.G[..., 0] * _col(m1) + p.G[..., 1] * _col(m2)
        Pn = p.F @ Pc @ p.Ft + p.Q
        return (xn, 0.5 * (Pn + ops.matrix_transpose(Pn)))


def _col(v):
    """A scalar signal (float or (B,)) as a trailing-axis column, to scale rows of shape (..., 4)."""
    return np.asarray(v, dtype=np.float64)[..., None]
