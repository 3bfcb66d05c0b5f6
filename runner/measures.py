"""Measures: named numbers of one run from its recorded signals, in time windows (one registry).

A measure is registered once, by the framework or by a block library, with
:func:`register_measure`: its name, the signals it reads *by role* (``signal``, ``reference``;
a library's own roles such as the quarter car's ``acc``), a function of those samples, a unit and
a label. ``blockrun study`` (and ``tune``) compute every measure through :func:`measure_values`;
a library's post-run report calls the same functions (:func:`get_measure`).

Generic measures of any diagram (roles ``signal`` and ``reference``, bound by a study's
``signals:``)::

    rms, peak, mean, max, min, std   of the signal                          (its unit)
    rms_error       RMS of signal - reference                               (its unit)
    iae             integral of |reference - signal| dt (trapezoid)         (unit s)
    overshoot       (peak past the final reference) / (size of the step)    -  (0.25 = 25 %)
    settling_time   time from the window's start until |signal - final reference| stays within
                    2 % of the step                                         s

"The step" is from the signal's value at the window's start to the reference's value at its end.

Roles that a study does not name in ``signals:`` are bound by a resolver a library registers
with :func:`register_roles` (the quarter car binds ``acc``, ``defl``, ``tyre``, ``alpha`` to the
controlled and the passive car). Named windows (``bumps``) come from :func:`register_window`.

A window ``[t0, t1]`` keeps the samples with t0 <= t <= t1; the window ``all`` is the whole
run. A value that is not finite (or a window with no samples) is None: never a number.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "MEASURES",
    "WINDOW_ALL",
    "Binding",
    "BindingError",
    "Measure",
    "ObjectiveUndefined",
    "Samples",
    "get_measure",
    "lti_filter",
    "measure_values",
    "objective",
    "register_measure",
    "register_roles",
    "register_window",
    "resolve_roles",
    "resolve_window",
    "try_objective",
]

WINDOW_ALL = "all"
GENERIC_ROLES = ("signal", "reference")
SETTLING_BAND = 0.02  # settling_time: within 2 % of the step


@dataclass
class Samples:
    """What a measure's function gets: one run's samples of its roles and the window's mask.

    ``x[role]`` is the role's samples inside the window, ``x.whole(role)`` the whole run's (a
    filter runs over the whole run from rest, then is windowed), ``x.t`` the window's times;
    ``x.cache`` is shared by every window and measure of the run (filter each signal once).
    """

    t_all: np.ndarray
    signals: dict[str, np.ndarray]
    mask: np.ndarray
    cache: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, role: str) -> np.ndarray:
        return self.signals[role][self.mask]

    def whole(self, role: str) -> np.ndarray:
        return self.signals[role]

    @property
    def t(self) -> np.ndarray:
        return self.t_all[self.mask]

    @property
    def dt(self) -> float:
        return float(self.t_all[1] - self.t_all[0]) if self.t_all.size > 1 else 1.0


@dataclass(frozen=True)
class Measure:
    """A registered measure: ``fn(Samples) -> float`` of the roles it reads."""

    name: str
    roles: tuple[str, ...]
    fn: Callable[[Samples], float]
    unit: str
    label: str
    relative: bool = True  # an objective may divide it by the passive run's value

    @property
    def role(self) -> str:
        """The first role it reads (most read one)."""
        return self.roles[0]


MEASURES: dict[str, Measure] = {}


def register_measure(
    name: str,
    roles: tuple[str, ...] | list[str],
    fn: Callable[[Samples], float],
    unit: str,
    label: str,
    *,
    relative: bool = True,
) -> Measure:
    """Register a measure under ``name`` (a plain word: it is half of a study's ``window.measure``).

    ``relative=False`` says a ratio to a passive run means nothing (e.g. the mean of alpha, which
    the passive car has not): a study's objective may then not use it.
    """
    if not name.replace("_", "").isalnum() or not name[0].isalpha():
        raise ValueError(f"measure name {name!r} must be a letter then letters, digits or '_'")
    m = Measure(name, tuple(roles), fn, unit, label, relative)
    MEASURES[name] = m
    return m


def _load_libraries() -> None:
    from .block import _ensure_entry_points

    _ensure_entry_points()


def get_measure(name: str) -> Measure | None:
    """The registered measure ``name`` (the installed block libraries loaded first), else None."""
    if name not in MEASURES:
        _load_libraries()
    return MEASURES.get(name)


def known_measures() -> list[str]:
    _load_libraries()
    return list(MEASURES)


# -- roles and windows from libraries ----------------------------------------------------------


class BindingError(ValueError):
    """A role or window a resolver cannot bind: ``key`` is the study key to name it with."""

    def __init__(self, message: str, key: str, suggestion: str):
        super().__init__(message)
        self.message, self.key, self.suggestion = message, key, suggestion


@dataclass
class Binding:
    """Role -> signal of the measured run, and of a passive run on the same road (may be empty)."""

    run: dict[str, str] = field(default_factory=dict)
    passive: dict[str, str] = field(default_factory=dict)


RoleResolver = Callable[[Any, set, dict], Binding]
_ROLES: list[tuple[tuple[str, ...], RoleResolver]] = []
_WINDOWS: list[tuple[str, Callable[[Any, str], tuple[float, float]]]] = []


def register_roles(roles: tuple[str, ...], resolver: RoleResolver) -> None:
    """Register ``resolver(system, needed_roles, hints) -> Binding`` for ``roles``.

    ``hints`` are the study's own keys (``car``, ``baseline``, ``alpha``); a resolver raises
    :class:`BindingError` when it cannot bind a needed role.
    """
    _ROLES.append((tuple(roles), resolver))


def register_window(name: str, resolver: Callable[[Any, str], tuple[float, float]]) -> None:
    """Register ``resolver(system, text) -> (t0, t1)`` for windows a study writes as text
    (``bumps: bumps``); it raises :class:`BindingError` for a text it cannot resolve."""
    _WINDOWS.append((name, resolver))


def resolve_roles(system, roles: set[str], signals: dict[str, str], hints: dict[str, Any]) -> Binding:
    """Bind every role in ``roles``: from ``signals`` (the study's), else a registered resolver."""
    _load_libraries()
    out = Binding({r: signals[r] for r in roles if r in signals})
    left = {r for r in roles if r not in signals}
    for covers, resolver in _ROLES:
        need = left & set(covers)
        if need:
            b = resolver(system, need, hints)
            out.run.update({r: s for r, s in b.run.items() if r in need})
            out.passive.update({r: s for r, s in b.passive.items() if r in roles})
            left -= need
    if left:
        role = sorted(left)[0]
        raise BindingError(
            f"no signal for the role {role!r} a measure reads",
            "signals",
            f"name it: signals: {{{role}: block.port}}",
        )
    return out


def resolve_window(system, text: str) -> tuple[float, float]:
    """A window written as text, through the registered resolvers (the first that resolves it)."""
    _load_libraries()
    last: BindingError | None = None
    for _name, resolver in _WINDOWS:
        try:
            return resolver(system, text)
        except BindingError as e:
            last = e
    raise last or BindingError(f"no window kind {text!r} is registered", "windows", "give [t0, t1] in s")


# -- generic measures --------------------------------------------------------------------------


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


def _step(x: Samples) -> tuple[float, float]:
    """(start, target) of the step: the signal at the window's start, the reference at its end."""
    return float(x["signal"][0]), float(x["reference"][-1])


def overshoot(x: Samples) -> float:
    """Largest excursion past the final reference, as a fraction of the step (0 without one)."""
    y0, r = _step(x)
    d = r - y0
    if d == 0.0:
        return math.nan
    past = (x["signal"] - r) * math.copysign(1.0, d)
    return max(0.0, float(np.max(past))) / abs(d)


def settling_time(x: Samples) -> float:
    """Time from the window's start until the signal stays within 2 % of the step around the
    final reference; NaN (no value) when it has not settled by the window's end."""
    y0, r = _step(x)
    band = SETTLING_BAND * abs(r - y0)
    y, t = x["signal"], x.t
    out = np.flatnonzero(np.abs(y - r) > band)
    if out.size == 0:
        return 0.0
    k = int(out[-1]) + 1
    return float(t[k] - t[0]) if k < t.size else math.nan


def iae(x: Samples) -> float:
    """Integral of |reference - signal| over the window (trapezoid rule), in signal units x s."""
    e, t = np.abs(x["reference"] - x["signal"]), x.t
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


for _name, _fn, _label in (
    ("rms", lambda x: _rms(x["signal"]), "RMS"),
    ("peak", lambda x: float(np.max(np.abs(x["signal"]))), "peak |.|"),
    ("mean", lambda x: float(np.mean(x["signal"])), "mean"),
    ("max", lambda x: float(np.max(x["signal"])), "max"),
    ("min", lambda x: float(np.min(x["signal"])), "min"),
    ("std", lambda x: float(np.std(x["signal"])), "standard deviation"),
):
    register_measure(_name, ("signal",), _fn, "(signal)", f"{_label} of the signal")
register_measure(
    "rms_error",
    ("signal", "reference"),
    lambda x: _rms(x["signal"] - x["reference"]),
    "(signal)",
    "RMS error",
)
register_measure("iae", ("signal", "reference"), iae, "(signal) s", "integral of the absolute error")
register_measure("overshoot", ("signal", "reference"), overshoot, "-", "overshoot (fraction of the step)")
register_measure("settling_time", ("signal", "reference"), settling_time, "s", "2 % settling time")


# -- an exact LTI filter of samples (the Wk weighting uses it) ----------------------------------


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


_MODAL_CACHE: dict[tuple, tuple] = {}
_FREE_CACHE: dict[tuple, np.ndarray] = {}
_CACHE_SIZE = 8


def _modes(sys, dt: float) -> tuple[tuple, tuple]:
    """(key, (poles, residues, D, start)) of ``sys`` discretised at ``dt`` in modal form, cached."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in sys)
    key = (A.tobytes(), B.tobytes(), C.tobytes(), D.tobytes(), A.shape, float(dt))
    if key not in _MODAL_CACHE:
        Ad, Bd, Cd, Dd, g1 = _foh(A, B, C, D, dt)
        lam, V = np.linalg.eig(Ad)
        b = np.linalg.solve(V, Bd[:, 0].astype(complex))
        c = Cd[0].astype(complex) @ V
        start = -c * np.linalg.solve(V, g1[:, 0].astype(complex))  # xi(0) = -G1 u(0): at rest
        if len(_MODAL_CACHE) >= _CACHE_SIZE:
            _MODAL_CACHE.pop(next(iter(_MODAL_CACHE)))
        _MODAL_CACHE[key] = (lam, c * b, float(Dd[0, 0]), start)
    return key, _MODAL_CACHE[key]


def _free_response(key: tuple, lam, start, n: int) -> np.ndarray:
    """sum_i Re(s_i p_i^k), k < n: the response to the start state per unit u[0] (cached per
    filter, dt and n: the same for every seed and signal of a study)."""
    fk = (key, n)
    if fk not in _FREE_CACHE:
        k = np.arange(n)
        free = np.zeros(n)
        for p_i, s_i in zip(lam, start):
            free += (s_i * p_i**k).real
        if len(_FREE_CACHE) >= _CACHE_SIZE:
            _FREE_CACHE.pop(next(iter(_FREE_CACHE)))
        _FREE_CACHE[fk] = free
    return _FREE_CACHE[fk]


NUMBA_MIN_SAMPLES = 50_000
"""From this many samples the modal recursions run compiled (numba, compiled once per process,
~1-2 s): the same operations in the same order as ``scipy.signal.lfilter``'s, the same numbers."""

_KERNEL: list = []


def _modal_kernel():
    """The compiled recursions ``out[k] += Re z_i[k]``, z_i[k+1] = p_i z_i[k] + r_i u[k] (mode by
    mode, as lfilter runs them), or None without numba."""
    if not _KERNEL:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency; lfilter stands in
            _KERNEL.append(None)
            return None

        @numba.njit(cache=False, nogil=True)
        def modal(u, lam, res, out):  # pragma: no cover - compiled
            T, N = u.shape
            for j in range(N):
                for i in range(lam.size):
                    p = lam[i]
                    r = res[i]
                    z = 0j
                    for k in range(T):
                        out[k, j] += z.real
                        z = p * z + r * u[k, j]

        _KERNEL.append(modal)
    return _KERNEL[0]


def lti_filter(sys, u: np.ndarray, dt: float) -> np.ndarray:
    """The output of the SISO system ``sys = (A, B, C, D)`` driven by samples ``u`` every ``dt`` s.

    The filter starts at rest (x(0) = 0) and the input is linear between samples (first-order
    hold, exactly what ``scipy.signal.lsim`` computes). It runs in modal form, one first-order
    recursion per eigenvalue of the discrete A (the polynomial form loses slow poles near z = 1
    at small dt), along axis 0 of ``u`` (shape (T,) or (T, N)), each column on its own. The modal
    form and the start-state response are cached per (system, dt, T).
    """
    from scipy import signal

    u = np.asarray(u, float)
    key, (lam, res, d, start) = _modes(sys, dt)
    y = d * u
    kernel = _modal_kernel() if u.size >= NUMBA_MIN_SAMPLES else None
    if kernel is not None:
        y2 = np.ascontiguousarray(y.reshape(u.shape[0], -1))
        kernel(np.ascontiguousarray(u.reshape(u.shape[0], -1)), lam.astype(complex), res.astype(complex), y2)
        y = y2.reshape(u.shape)
    else:
        for p_i, r_i in zip(lam, res):
            y = y + signal.lfilter([0.0, r_i], [1.0, -p_i], u, axis=0).real
    free = _free_response(key, lam, start, u.shape[0])
    return y + (free if u.ndim == 1 else free[:, None]) * u[0]


# -- values of one run, and the objective ------------------------------------------------------


def _mask(t: np.ndarray, w: tuple[float, float] | None) -> np.ndarray:
    if w is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= w[0] - 1e-12) & (t <= w[1] + 1e-12)


def measure_values(
    t: np.ndarray,
    signals: dict[str, np.ndarray],
    measures: list[str],
    windows: dict[str, tuple[float, float]],
) -> dict[str, float | None]:
    """``{"window.measure": value}`` of one run.

    Parameters
    ----------
    t : array, shape (T,)
        Sample times (s), equally spaced.
    signals : dict
        Role -> samples of shape (T,); a measure one of whose roles is missing is left out (the
        passive car has no alpha).
    measures : list of str
        Registered measure names.
    windows : dict
        Name -> (t0, t1); the window ``all`` (the whole run) is added.
    """
    t = np.asarray(t, float)
    wins: dict[str, tuple[float, float] | None] = dict(windows)
    wins[WINDOW_ALL] = None
    sig = {r: np.asarray(a, float) for r, a in signals.items()}
    cache: dict[str, Any] = {}
    out: dict[str, float | None] = {}
    for w, span in wins.items():
        mask = _mask(t, span)
        x = Samples(t, sig, mask, cache)
        for name in measures:
            m = get_measure(name)
            if m is None:
                raise KeyError(f"unknown measure {name!r}")
            if not all(r in sig for r in m.roles):
                continue
            if not mask.any():
                out[f"{w}.{name}"] = None
                continue
            with np.errstate(all="ignore"):
                v = float(m.fn(x))
            out[f"{w}.{name}"] = v if math.isfinite(v) else None
    return out


class ObjectiveUndefined(ValueError):
    """An objective that cannot be computed (a term with no value): never a score."""


def objective(
    values: dict[str, float | None], passive: dict[str, float | None], weights: dict[str, float]
) -> float:
    """Sum of weight x value / passive value over the terms (weight x value where the study has
    no passive run for the term).

    Raises :class:`ObjectiveUndefined` naming the first term without a value (a NaN measure, a
    window with no samples, a passive value of 0).
    """
    total = 0.0
    for key, w in weights.items():
        v = values.get(key)
        if v is None or not math.isfinite(v):
            raise ObjectiveUndefined(f"objective term {key} has no value")
        if key in passive:
            p = passive[key]
            if p is None or p == 0.0 or not math.isfinite(p):
                raise ObjectiveUndefined(f"objective term {key}: the passive run has no value to divide by")
            v = v / p
        total += w * v
    return total


def try_objective(
    values: dict[str, float | None], passive: dict[str, float | None], weights: dict[str, float]
) -> tuple[float | None, str | None]:
    """(objective, None), or (None, why it cannot be computed)."""
    try:
        return objective(values, passive, weights), None
    except ObjectiveUndefined as e:
        return None, str(e)
