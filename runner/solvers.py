"""Fixed-step integrators, registered by name as explicit Runge-Kutta Butcher tableaux.

The runner generates the stage code from the tableau (zero coefficients skipped), so adding a
method is adding a tableau::

    register_solver(Tableau("heun", a=[[], [1.0]], b=[0.5, 0.5], c=[0.0, 1.0], order=2))
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass


@dataclass(frozen=True)
class Tableau:
    """``a`` lower-triangular rows (row i has i entries), weights ``b``, nodes ``c``."""

    name: str
    a: list[list[float]]
    b: list[float]
    c: list[float]
    order: int
    description: str = ""

    def __post_init__(self):
        s = len(self.b)
        if len(self.c) != s or len(self.a) != s or any(len(r) != i for i, r in enumerate(self.a)):
            raise ValueError(f"tableau {self.name!r}: a must be strictly lower triangular with {s} rows")
        if abs(sum(self.b) - 1.0) > 1e-12:
            raise ValueError(f"tableau {self.name!r}: weights b must sum to 1")

    @property
    def stages(self) -> int:
        return len(self.b)


_SOLVERS: dict[str, Tableau] = {}


def register_solver(tab: Tableau) -> Tableau:
    _SOLVERS[tab.name] = tab
    return tab


def get_solver(name: str) -> Tableau:
    try:
        return _SOLVERS[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(_SOLVERS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise KeyError(f"unknown solver '{name}'{hint} (known: {', '.join(_SOLVERS)})") from None


def solvers() -> dict[str, Tableau]:
    return dict(_SOLVERS)


register_solver(
    Tableau("euler", a=[[]], b=[1.0], c=[0.0], order=1, description="explicit Euler, first order")
)
register_solver(
    Tableau(
        "heun",
        a=[[], [1.0]],
        b=[0.5, 0.5],
        c=[0.0, 1.0],
        order=2,
        description="Heun's method (explicit trapezoid), second order",
    )
)
register_solver(
    Tableau(
        "rk4",
        a=[[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]],
        b=[1 / 6, 1 / 3, 1 / 3, 1 / 6],
        c=[0.0, 0.5, 0.5, 1.0],
        order=4,
        description="classical Runge-Kutta, fourth order",
    )
)
