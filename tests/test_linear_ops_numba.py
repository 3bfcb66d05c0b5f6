"""``ops.linear_map`` and ``ops.dot`` under numba: written out term by term (no array per call),
and the same bits as the rule they implement: ``k (b_i u + sum_j A_ij x_j)`` over the non-zero
``A_ij`` in order, from ``b_i u``; ``dot`` from ``0.0``. The reference here is that rule written
as a plain loop over the entries (not ``runner.ops``), and a zero coefficient must skip an
infinite or NaN ``x_j`` (``0 * inf`` would be NaN)."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from runner import ops
from runner.backends import numba_ops
from runner.diagram import load
from runner.engine import run


def rule_map(A, x, b, u, k):
    out = []
    for i, row in enumerate(A):
        acc = b[i] * u
        for j, a in enumerate(row):
            if a != 0.0:
                acc = acc + a * x[j]
        out.append(k * acc)
    return tuple(out)


def rule_dot(c, x):
    acc = 0.0
    for ci, xi in zip(c, x):
        if ci != 0.0:
            acc = acc + ci * xi
    return acc


def _sparse(rng, n, m):
    A = rng.standard_normal((n, m)) * (rng.random((n, m)) < 0.4)
    return tuple(tuple(float(v) for v in row) for row in A)


@numba.njit
def _map(A, x, b, u, k):
    return ops.linear_map(A, x, b, u, k)


@numba.njit
def _dot(c, x):
    return ops.dot(c, x)


def _same(a, b):
    return len(a) == len(b) and all((math.isnan(p) and math.isnan(q)) or p == q for p, q in zip(a, b))


@pytest.mark.parametrize("n,m", [(1, 1), (2, 3), (5, 5), (12, 13), (33, 32)])  # the last above UNROLL_UP_TO
def test_linear_map_is_the_rule_bit_for_bit(n, m):
    assert (n * m > numba_ops.UNROLL_UP_TO) == (n == 33)
    rng = np.random.default_rng(n * 100 + m)
    for _ in range(3):
        A = _sparse(rng, n, m)
        x = tuple(float(v) for v in rng.standard_normal(m) * 10.0 ** rng.integers(-3, 4, m))
        b = tuple(float(v) for v in rng.standard_normal(n))
        u, k = float(rng.standard_normal()), float(rng.standard_normal())
        want = rule_map(A, x, b, u, k)
        assert _same(_map(A, x, b, u, k), want)
        assert _same(ops.linear_map(A, x, b, u, k), want)  # the Python float branch too


def test_zero_coefficients_skip_non_finite_inputs():
    A = ((1.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, -1.0, 0.0))
    x = (0.5, math.inf, math.nan)
    got = _map(A, x, (0.0, 1.0, 0.0), 3.0, 2.0)
    assert got[1] == 6.0  # the zero row: b u k, neither the inf nor the NaN
    assert math.isnan(got[0]) and got[2] == -math.inf
    assert _dot((0.0, 0.0, 1.5), (math.inf, math.nan, 2.0)) == 3.0


@pytest.mark.parametrize("n", [1, 4, 40])
def test_dot_is_the_rule_bit_for_bit(n):
    rng = np.random.default_rng(n)
    c = tuple(float(v) for v in rng.standard_normal(n) * (rng.random(n) < 0.5))
    x = tuple(float(v) for v in rng.standard_normal(n))
    assert _dot(c, x) == rule_dot(c, x) == ops.dot(c, x)


def _ss(n: int, D: bool) -> dict:
    rng = np.random.default_rng(7)
    A = (np.diag(-1.0 - rng.random(n)) + np.diag(rng.standard_normal(n - 1), -1)).tolist()
    B = rng.standard_normal((n, 2)).tolist()
    C = (rng.standard_normal((3, n)) * (rng.random((3, n)) < 0.6)).tolist()
    params = {"A": A, "B": B, "C": C, "x0": rng.standard_normal(n).tolist()}
    if D:
        params["D"] = [[0.0, 0.5], [0.0, 0.0], [1.0, 0.0]]
    return {
        "name": "ss",
        "sim": {"t_end": 0.3, "dt": 1e-3, "solver": "rk4"},
        "blocks": {
            "a": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 2.0}},
            "b": {"type": "sine", "params": {"amplitude": -2.0, "frequency_hz": 0.7, "phase": 0.3}},
            "mux": {"type": "mux", "params": {"n": 2}},
            "ss": {"type": "state_space", "params": params},
        },
        "connections": [
            {"from": "a.y", "to": "mux.u1"},
            {"from": "b.y", "to": "mux.u2"},
            {"from": "mux.y", "to": "ss.u"},
        ],
        "log": ["ss.y", "ss.y1", "ss.y3"],
    }


@pytest.mark.parametrize("D", [False, True])
def test_state_space_same_bits_under_both_backends_and_solves_the_system(D):
    from runner.backends import compile_with

    d = _ss(4, D)
    py = run(compile_with(load(d), "python"))
    nb = run(compile_with(load(d), "numba"))
    assert py.status == nb.status == "ok"
    for name in ("ss.y", "ss.y1", "ss.y3"):
        np.testing.assert_array_equal(py.signals[name], nb.signals[name])
    # independent: the same system solved by scipy (RK4 at dt = 1 ms is accurate to ~1e-9 here)
    from scipy.integrate import solve_ivp

    p = d["blocks"]["ss"]["params"]
    A, B, C = np.array(p["A"]), np.array(p["B"]), np.array(p["C"])
    Dm = np.array(p.get("D", np.zeros((3, 2))))

    def u(t):
        return np.array([math.sin(2 * math.pi * 2.0 * t), -2.0 * math.sin(2 * math.pi * 0.7 * t + 0.3)])

    t = py.t
    sol = solve_ivp(
        lambda t, x: A @ x + B @ u(t), (0, t[-1]), p["x0"], t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3
    )
    y = np.array([C @ sol.y[:, i] + Dm @ u(ti) for i, ti in enumerate(t)])
    np.testing.assert_allclose(py.signals["ss.y"][:, 0], y, atol=1e-7)
