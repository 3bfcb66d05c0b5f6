"""Study measures: numbers of one run from its recorded signals, in named time windows.

Quarter-car measures (paper, section 1; paper-notes for the tyre), of the controlled car and of
the passive car on the same road::

    rms_acc      RMS body acceleration zs''                          m/s^2   (comfort)
    rms_acc_wk   RMS of zs'' through the ISO 2631-1 Wk weighting      m/s^2   (comfort, weighted)
    rms_defl     RMS suspension deflection zs - zus                  m       (working space)
    peak_defl    max |zs - zus|                                      m
    rms_tyre     RMS dynamic tyre force (the car's ``tire_force``)   N       (road holding)
    mean_alpha   mean of alpha (controlled car only)                 -
    max_alpha    max of alpha (controlled car only)                  -

A window ``[t0, t1]`` keeps the samples with t0 <= t <= t1 (as ``runner/report.py`` does); the
window ``all`` is the whole run. The Wk filter runs over the whole signal from rest and is then
windowed. Its realisation comes from ``blocks.comfort.wk_filter_ss`` (the ``wk_filter`` block's
pure function), discretised for a signal linear between samples (first-order hold) and run
in modal form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DiagramError

__all__ = [
    "MEASURES",
    "WINDOW_ALL",
    "Measure",
    "bump_window",
    "measure_values",
    "objective",
    "wk_available",
    "wk_weighted",
]

WINDOW_ALL = "all"


@dataclass(frozen=True)
class Measure:
    role: str  # which signal: acc, defl, tyre (car ports) or alpha
    stat: str  # rms, peak, mean, max, rms_wk
    unit: str
    label: str


MEASURES: dict[str, Measure] = {
    "rms_acc": Measure("acc", "rms", "m/s^2", "RMS body acceleration"),
    "rms_acc_wk": Measure("acc", "rms_wk", "m/s^2", "RMS Wk-weighted body acceleration"),
    "rms_defl": Measure("defl", "rms", "m", "RMS deflection"),
    "peak_defl": Measure("defl", "peak", "m", "peak deflection"),
    "rms_tyre": Measure("tyre", "rms", "N", "RMS dynamic tyre force"),
    "mean_alpha": Measure("alpha", "mean", "-", "mean alpha"),
    "max_alpha": Measure("alpha", "max", "-", "max alpha"),
}

CAR_PORTS = {"acc": "zs_ddot", "defl": "deflection", "tyre": "tire_force"}


def wk_available() -> str | None:
    """None when the Wk filter can be had, else why not (one line)."""
    try:
        from blocks.comfort import wk_filter_ss  # noqa: F401
    except ImportError as e:
        return f"blocks.comfort.wk_filter_ss cannot be imported ({e})"
    return None


def _foh(A, B, C, D, dt: float):
    """Exact discretisation for an input linear between samples (what ``scipy.signal.lsim`` does).

    x[k+1] = Phi x[k] + G0 u[k] + G1 (u[k+1] - u[k]); with xi = x - G1 u this is the proper
    system xi[k+1] = Phi xi + (Phi G1 + G0 - G1) u[k], y[k] = C xi + (D + C G1) u[k].
    """
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[n, n + 1] = A, B[:, 0], 1.0 / dt
    E = expm(M * dt)
    phi, g0, g1 = E[:n, :n], E[:n, n : n + 1], E[:n, n + 1 : n + 2]
    return phi, phi @ g1 + g0 - g1, C, D + C @ g1, g1


def _wk_modes(dt: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """The Wk filter discretised at ``dt`` (input linear between samples) in modal form.

    Returns (poles p, residues r, D, start s): y[k] = sum_i z_i[k] + D u[k] with z_i[k+1] =
    p_i z_i[k] + r_i u[k], one first-order recursion per eigenvalue of the discrete A (the
    polynomial form loses the slow poles near z = 1 at small dt), z_i[0] = s_i u[0] (the filter
    at rest: x(0) = 0).
    """
    from scipy import signal

    from blocks.comfort import wk_filter_ss

    sys = wk_filter_ss()
    if hasattr(sys, "to_ss"):
        sys = sys.to_ss()
    if hasattr(sys, "A"):
        sys = (sys.A, sys.B, sys.C, sys.D)
    if len(sys) == 2:
        sys = signal.tf2ss(*sys)
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in sys)
    Ad, Bd, Cd, Dd, g1 = _foh(A, B, C, D, dt)
    lam, V = np.linalg.eig(Ad)
    b = np.linalg.solve(V, Bd[:, 0].astype(complex))
    c = Cd[0].astype(complex) @ V
    start = -c * np.linalg.solve(V, g1[:, 0].astype(complex))  # xi(0) = x(0) - G1 u(0) = -G1 u(0)
    return lam, c * b, float(Dd[0, 0]), start


def wk_weighted(a: np.ndarray, dt: float) -> np.ndarray:
    """The Wk-weighted acceleration of samples ``a`` (shape (T,) or (T, N)) every ``dt`` s.

    The filter starts at rest and runs along axis 0, each column on its own (the same numbers
    whatever else is in the batch).
    """
    from scipy import signal

    u = np.asarray(a, float)
    lam, res, d, start = _wk_modes(dt)
    k = np.arange(u.shape[0])
    free = np.zeros(u.shape[0])  # the response to the start state, per unit u[0]
    y = d * u
    for p_i, r_i, s_i in zip(lam, res, start):
        y = y + signal.lfilter([0.0, r_i], [1.0, -p_i], u, axis=0).real
        free += (s_i * p_i**k).real
    return y + (free if u.ndim == 1 else free[:, None]) * u[0]


def bump_window(params) -> tuple[float, float]:
    """(first bump start, last bump end) of a ``bump_road`` block's validated parameters."""
    spans = []
    for b in params.bumps:
        dur = (
            b.duration
            if b.duration is not None
            else (b.length if b.length is not None else params.length) / params.v
        )
        spans.append((float(b.t1), float(b.t1) + dur))
    return min(s for s, _ in spans), max(e for _, e in spans)


def _mask(t: np.ndarray, w: tuple[float, float] | None) -> np.ndarray:
    if w is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= w[0] - 1e-12) & (t <= w[1] + 1e-12)


def _stat(a: np.ndarray, stat: str) -> float | None:
    if a.size == 0:
        return None
    if stat in ("rms", "rms_wk"):
        v = float(np.sqrt(np.mean(a * a)))
    elif stat == "peak":
        v = float(np.max(np.abs(a)))
    elif stat == "mean":
        v = float(np.mean(a))
    elif stat == "max":
        v = float(np.max(a))
    else:  # pragma: no cover - MEASURES holds only the above
        raise ValueError(stat)
    return v if math.isfinite(v) else None


def measure_values(
    t: np.ndarray,
    signals: dict[str, np.ndarray],
    measures: list[str],
    windows: dict[str, tuple[float, float]],
) -> dict[str, float | None]:
    """``{"window.measure": value}`` of one run (one car).

    Parameters
    ----------
    t : array, shape (T,)
        Sample times (s), equally spaced.
    signals : dict
        Role (``acc``, ``defl``, ``tyre``, ``alpha``) -> samples of shape (T,); measures whose
        role is missing are left out (the passive car has no alpha).
    measures : list of str
        Names from :data:`MEASURES`.
    windows : dict
        Name -> (t0, t1); the window ``all`` (the whole run) is added.
    """
    t = np.asarray(t, float)
    wins = dict(windows)
    wins[WINDOW_ALL] = None
    masks = {w: _mask(t, span) for w, span in wins.items()}
    out: dict[str, float | None] = {}
    cache: dict[str, np.ndarray] = {}
    for m in measures:
        spec = MEASURES[m]
        if spec.role not in signals:
            continue
        a = np.asarray(signals[spec.role], float)
        if spec.stat == "rms_wk":
            if "acc_wk" in signals:  # filtered for the whole batch at once
                a = np.asarray(signals["acc_wk"], float)
            else:
                if "wk" not in cache:
                    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
                    cache["wk"] = wk_weighted(a, dt)
                a = cache["wk"]
        for w, mask in masks.items():
            out[f"{w}.{m}"] = _stat(a[mask], spec.stat)
    return {f"{w}.{m}": out[f"{w}.{m}"] for w in wins for m in measures if f"{w}.{m}" in out}


def objective(
    values: dict[str, float | None], passive: dict[str, float | None], weights: dict[str, float]
) -> float | None:
    """Sum of weight x value / passive value over the terms; None if any term is missing."""
    total = 0.0
    for key, w in weights.items():
        v, p = values.get(key), passive.get(key)
        if v is None or p is None or p == 0.0:
            return None
        total += w * (v / p)
    return total


def check_wk(measures: list[str], file: str, line: Any) -> None:
    """A study asking for ``rms_acc_wk`` without the Wk filter: one error line, exit 2."""
    if "rms_acc_wk" not in measures:
        return
    why = wk_available()
    if why is not None:
        raise DiagramError(
            f"measure rms_acc_wk needs the wk_filter block's filter: {why}",
            file=file,
            path="measures",
            line=line,
            suggestion="install the blockrun version with blocks/comfort.py, or remove "
            "rms_acc_wk from measures and objective",
        )
