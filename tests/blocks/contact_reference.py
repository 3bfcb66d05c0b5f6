"""An event-driven reference for a passive quarter car with a unilateral tyre and bump stops.

Written here from the physics, not from the block's code: scipy's ``solve_ivp`` (DOP853,
rtol 1e-12) integrates the two masses on a (1 - cos) bump, stopping at each event
(``events=`` with ``terminal``) and restarting from the located state in the new mode, and
separately over each smooth piece of the road (its curvature jumps where the bump starts and
ends). Used by tests/blocks/test_contact.py and tests/blocks/test_contact_study.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

G = 9.81


@dataclass
class Car:
    """The paper's quarter car (kg, N/m, N s/m), stops of ``k_stop``, ``c_stop`` beyond +-``L``."""

    ms: float = 285.0
    mus: float = 41.0
    Ks: float = 17765.0
    Cs: float = 535.0
    Kus: float = 190125.0
    contact: bool = True
    stops: bool = False
    L: float = 0.3
    k_stop: float = 1.0e5
    c_stop: float = 1.0e3


@dataclass
class Bump:
    """zr = h/2 (1 - cos(2 pi (t - t1) / T)) on [t1, t1 + T], 0 elsewhere."""

    t1: float = 0.5
    T: float = 0.2
    h: float = 0.1

    def zr(self, t: float) -> float:
        if self.t1 <= t <= self.t1 + self.T:
            return 0.5 * self.h * (1.0 - math.cos(2.0 * math.pi * (t - self.t1) / self.T))
        return 0.0


@dataclass
class Reference:
    events: list[tuple[str, float]] = field(default_factory=list)  # (name, time) in order
    pieces: list = field(default_factory=list)  # (t0, t1, dense output) between restarts

    def times(self, *names: str) -> list[float]:
        return [t for n, t in self.events if n in names]

    def states(self, t: np.ndarray) -> np.ndarray:
        """(zs, zs', zus, zus') at the times ``t`` (4, len(t)), from the pieces' dense output."""
        out = np.zeros((4, len(t)))
        for k, tk in enumerate(t):
            if tk == 0.0:
                continue  # at rest
            t0, t1, sol = next(q for q in self.pieces if q[0] < tk <= q[1])
            out[:, k] = sol(tk)
        return out


def reference(car: Car, bump: Bump, t_end: float) -> Reference:
    """Every event of the run (lift, land, ext, ext_release, comp, comp_release) and the states."""
    N0 = (car.ms + car.mus) * G
    mode = {"air": False, "stop": 0}

    def rhs(t, y):
        zs, vs, zus, vus = y
        d, dd = zs - zus, vs - vus
        f_stop = 0.0
        if mode["stop"] == 1:
            f_stop = car.k_stop * (d - car.L) + car.c_stop * dd
        elif mode["stop"] == -1:
            f_stop = car.k_stop * (d + car.L) + car.c_stop * dd
        f_s = car.Ks * d + car.Cs * dd + f_stop  # on the wheel, + up; on the body -
        f_t = N0 if mode["air"] else car.Kus * (zus - bump.zr(t))  # the road carries N0 - f_t
        return [vs, -f_s / car.ms, vus, (f_s - f_t) / car.mus]

    def contact_force(t, y):
        return N0 - car.Kus * (y[2] - bump.zr(t))

    def extension(t, y):
        return y[0] - y[2] - car.L

    def compression(t, y):
        return y[0] - y[2] + car.L

    for f in (contact_force, extension, compression):
        f.terminal = True
    ref = Reference()
    y, t = np.zeros(4), 0.0
    for piece_end in (bump.t1, bump.t1 + bump.T, t_end):
        while t < piece_end:
            watch = []  # (event name, function, direction) in this mode
            if car.contact:
                watch.append(("land", contact_force, 1) if mode["air"] else ("lift", contact_force, -1))
            if car.stops:
                if mode["stop"] == 0:
                    watch += [("ext", extension, 1), ("comp", compression, -1)]
                elif mode["stop"] == 1:
                    watch.append(("ext_release", extension, -1))
                else:
                    watch.append(("comp_release", compression, 1))
            fns = []
            for _name, f, direction in watch:

                def g(t, y, f=f):
                    return f(t, y)

                g.terminal, g.direction = True, direction
                fns.append(g)
            sol = solve_ivp(
                rhs, (t, piece_end), y, method="DOP853", rtol=1e-12, atol=1e-14, events=fns, dense_output=True
            )
            assert sol.success, sol.message
            ref.pieces.append((t, float(sol.t[-1]), sol.sol))
            if sol.status == 1:  # a terminal event: restart from it in the new mode
                k = next(i for i, te in enumerate(sol.t_events) if te.size)
                name = watch[k][0]
                t, y = float(sol.t_events[k][0]), sol.y_events[k][0].copy()
                ref.events.append((name, t))
                if name in ("lift", "land"):
                    mode["air"] = name == "lift"
                else:
                    mode["stop"] = {"ext": 1, "comp": -1}.get(name, 0)
            else:
                t, y = piece_end, sol.y[:, -1].copy()
    return ref


def intervals(t: np.ndarray, integral: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of each interval where ``flag`` (a recorded mode) is 1, from ``integral``, the
    recorded time integral of the flag (exact at every sample): at the first sample t_k inside an
    interval, start = t_k - (integral(t_k) - integral before); at the first sample after it,
    end = start + (integral there - integral before). Each interval must hold a sample."""
    out, k, n, before = [], 0, len(t), 0.0
    while k < n:
        if flag[k] < 0.5:
            k += 1
            continue
        start = t[k] - (integral[k] - before)
        j = k
        while j < n and flag[j] > 0.5:
            j += 1
        assert j < n, "an interval runs to the end of the record"
        out.append((float(start), float(start + integral[j] - before)))
        before, k = integral[j], j
    return out
