"""Integrators, registered by name as explicit Runge-Kutta Butcher tableaux.

The runner generates the stage code from the tableau (zero coefficients skipped), so adding a
method is adding a tableau::

    register_solver(Tableau("heun", a=[[], [1.0]], b=[0.5, 0.5], c=[0.0, 1.0], order=2))

A tableau with an embedded error estimate ``e`` (the weights ``b - b_hat`` of the lower-order
solution) is *adaptive*: the runner takes as many error-controlled steps inside each ``sim.dt``
as ``sim.rtol``/``sim.atol`` need (:mod:`runner.engine.substeps`).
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
    e: list[float] | None = None  # b - b_hat: the embedded error estimate (None: fixed step)
    fsal: bool = False  # the last stage is the slope at the new state (first same as last)
    error_order: int = 0  # order of the lower-order solution (the step-size control's exponent)
    # A linearly implicit (Rosenbrock) scheme written by the substeps themselves, by name; its
    # a, b, c above are then only its nodes (see runner.engine.substeps.ROSENBROCK).
    implicit: str | None = None
    # Dense output: y(t + theta h) = y + h sum_j k_j (d_j1 theta + d_j2 theta^2 + d_j3 theta^3 +
    # d_j4 theta^4), one row of four per stage (None: the cubic Hermite of the step's ends)
    dense: list[list[float]] | None = None

    def __post_init__(self):
        s = len(self.b)
        if len(self.c) != s or len(self.a) != s or any(len(r) != i for i, r in enumerate(self.a)):
            raise ValueError(f"tableau {self.name!r}: a must be strictly lower triangular with {s} rows")
        if abs(sum(self.b) - 1.0) > 1e-12:
            raise ValueError(f"tableau {self.name!r}: weights b must sum to 1")

    @property
    def stages(self) -> int:
        return len(self.b)

    @property
    def adaptive(self) -> bool:
        return self.e is not None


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
register_solver(
    Tableau(
        "dopri5",
        a=[
            [],
            [1 / 5],
            [3 / 40, 9 / 40],
            [44 / 45, -56 / 15, 32 / 9],
            [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
            [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
            [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
        ],
        b=[35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0],
        c=[0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0],
        order=5,
        description="Dormand-Prince 5(4), error-controlled (sim.rtol, sim.atol, sim.max_step)",
        e=[
            71 / 57600,
            0.0,
            -71 / 16695,
            71 / 1920,
            -17253 / 339200,
            22 / 525,
            -1 / 40,
        ],
        fsal=True,
        error_order=4,
        # Shampine's quartic continuous extension of Dormand-Prince (as scipy's RK45 uses it)
        dense=[
            [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
            [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
            [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
            [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
            [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
        ],
    )
)
register_solver(
    Tableau(
        "rodas3",
        a=[[], [0.0], [1.0, 0.0], [1.0, 0.0, 0.0]],
        b=[0.0, 0.0, 0.0, 1.0],
        c=[0.0, 0.0, 1.0, 1.0],
        order=3,
        description="Rosenbrock Rodas3 (Sandu et al. 1997), L-stable and stiffly accurate, error-controlled; "
        "for stiff plants (Jacobian by finite differences)",
        e=[0.0, 0.0, 0.0, 1.0],
        error_order=2,
        implicit="rodas3",
    )
)
