"""lookup_1d against numpy's interp (clamp) and the straight-line formula (linear extrapolation),
lookup_2d against scipy's RegularGridInterpolator; floats and batch arrays; sweeps over the
table numbers (also tables of different sizes); the load-time checks of the breakpoints.
Both backends run these blocks in tests/blocks/test_nonlinear.py (one diagram, one compile)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.interpolate import RegularGridInterpolator

from runner.api import load, simulate
from runner.errors import DiagramError
from runner.testing import make, out

BP = [-2.0, -0.5, 0.0, 1.25, 3.0]
TAB = [1.0, -1.5, 0.25, 2.0, -0.75]
# points outside, on every breakpoint, and inside every segment
U = np.concatenate([[-7.0, -2.0000001], BP, np.linspace(-3.5, 4.5, 81), [3.0000001, 11.0]])


def _floats(b, u):
    return np.array([out(b, 0.0, (), (float(v),))[0] for v in u])


def _linear_extrapolation(u, bp, tab):
    """np.interp inside; beyond each end, the straight line through the two end points."""
    bp, tab = np.asarray(bp), np.asarray(tab)
    y = np.interp(u, bp, tab)
    lo, hi = u < bp[0], u > bp[-1]
    y[lo] = tab[0] + (tab[1] - tab[0]) / (bp[1] - bp[0]) * (u[lo] - bp[0])
    y[hi] = tab[-1] + (tab[-1] - tab[-2]) / (bp[-1] - bp[-2]) * (u[hi] - bp[-1])
    return y


def test_lookup_1d_clamp_is_np_interp_on_floats_and_batches():
    b = make("lookup_1d", breakpoints=BP, table=TAB)
    want = np.interp(U, BP, TAB)
    yf = _floats(b, U)
    yb = out(b, 0.0, (), (U.copy(),))[0]
    assert all(type(out(b, 0.0, (), (float(v),))[0]) is float for v in U[:5])  # the float path stays float
    np.testing.assert_allclose(yf, want, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(yb, want, rtol=1e-14, atol=1e-15)
    assert yf[0] == TAB[0] and yf[-1] == TAB[-1]  # held ends
    np.testing.assert_array_equal(_floats(b, BP), TAB)  # exact at every breakpoint


def test_lookup_1d_linear_extrapolation_is_the_end_lines():
    b = make("lookup_1d", breakpoints=BP, table=TAB, extrapolation="linear")
    want = _linear_extrapolation(U, BP, TAB)
    np.testing.assert_allclose(_floats(b, U), want, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(out(b, 0.0, (), (U.copy(),))[0], want, rtol=1e-13, atol=1e-14)
    # far out, by hand: slope of the last segment (-0.75 - 2) / (3 - 1.25) from (3, -0.75)
    assert out(b, 0.0, (), (10.0,))[0] == pytest.approx(-0.75 + (-2.75 / 1.75) * 7.0, rel=1e-14)


def test_lookup_1d_nan_input_gives_nan():
    for extrapolation in ("clamp", "linear"):
        b = make("lookup_1d", breakpoints=BP, table=TAB, extrapolation=extrapolation)
        assert np.isnan(out(b, 0.0, (), (float("nan"),))[0])
        assert np.isnan(out(b, 0.0, (), (np.array([np.nan, 0.0]),))[0][0])


RB = [-1.0, 0.0, 0.5, 2.0]
CB = [0.0, 1.0, 3.0]
TAB2 = [[0.0, 1.0, -2.0], [3.0, 0.5, 1.0], [-1.0, 4.0, 2.5], [2.0, -3.0, 0.0]]


def _grid_points():
    r = np.concatenate([[-3.0], RB, np.linspace(-1.5, 2.7, 15), [4.0]])
    c = np.concatenate([[-2.0], CB, np.linspace(-0.4, 3.6, 11), [5.0]])
    g1, g2 = np.meshgrid(r, c, indexing="ij")
    return g1.ravel(), g2.ravel()


@pytest.mark.parametrize("extrapolation", ["clamp", "linear"])
def test_lookup_2d_matches_scipy_regular_grid_interpolator(extrapolation):
    b = make("lookup_2d", row_breakpoints=RB, col_breakpoints=CB, table=TAB2, extrapolation=extrapolation)
    u1, u2 = _grid_points()
    rgi = RegularGridInterpolator(
        (RB, CB), np.array(TAB2), method="linear", bounds_error=False, fill_value=None
    )
    if extrapolation == "clamp":  # clamp: the interpolant at the inputs limited to the table's range
        want = rgi(np.column_stack([np.clip(u1, RB[0], RB[-1]), np.clip(u2, CB[0], CB[-1])]))
    else:  # fill_value=None: scipy extends the edge cells' interpolant
        want = rgi(np.column_stack([u1, u2]))
    yf = np.array([out(b, 0.0, (), (float(a), float(c)))[0] for a, c in zip(u1, u2)])
    yb = out(b, 0.0, (), (u1.copy(), u2.copy()))[0]
    np.testing.assert_allclose(yf, want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(yb, want, rtol=1e-13, atol=1e-13)
    at_nodes = [out(b, 0.0, (), (r, c))[0] for r in RB for c in CB]
    np.testing.assert_allclose(at_nodes, np.ravel(TAB2), rtol=0, atol=1e-15)


def test_lookup_2d_batch_with_per_variant_tables():
    """Arrays of tables, one per element (a swept table on the array path), row by row."""
    b = make("lookup_2d", row_breakpoints=RB, col_breakpoints=CB, table=TAB2, extrapolation="linear")
    p = b.prepare(b.params, 1e-3)
    rng = np.random.default_rng(4)
    tabs = np.stack([np.array(TAB2) * (1.0 + 0.3 * k) for k in range(3)])
    rbs = np.stack([np.array(RB) * (1.0 + 0.1 * k) for k in range(3)])
    u1, u2 = rng.uniform(-2, 3, size=3), rng.uniform(-1, 4, size=3)
    from types import SimpleNamespace

    y = b.output(0.0, (), (u1, u2), SimpleNamespace(**{**p, "tab": tabs, "rb": rbs}))[0]
    for k in range(3):
        rgi = RegularGridInterpolator((rbs[k], CB), tabs[k], bounds_error=False, fill_value=None)
        assert y[k] == pytest.approx(float(rgi([[u1[k], u2[k]]])[0]), rel=1e-13, abs=1e-13)


def _diagram(lookup_params, sweep=None):
    d = {
        "name": "lookup",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {
            "src": {"type": "sine", "params": {"amplitude": 3.0, "frequency_hz": 1.0, "offset": 0.5}},
            "tab": {"type": "lookup_1d", "params": lookup_params},
        },
        "connections": [{"from": "src.y", "to": "tab.u"}],
    }
    if sweep:
        d["sweep"] = sweep
    return d


def test_lookup_1d_in_a_diagram_and_a_sweep_of_its_numbers():
    """Three variants of the table and breakpoints: each is np.interp of the input, as its single run."""
    variants = [(BP, TAB), ([v * 1.1 for v in BP], [v * 0.5 for v in TAB]), ([-4.0, -1, 0, 1, 2.0], TAB)]
    sweep = {
        "mode": "zip",
        "params": {"tab.breakpoints": [v[0] for v in variants], "tab.table": [v[1] for v in variants]},
    }
    d = _diagram({"breakpoints": BP, "table": TAB}, sweep)
    floats = simulate(d)  # a small batch: one float loop per scenario
    arrays = simulate(d, scalar=False)  # the same batch on arrays of shape (3,)
    assert floats.ok and arrays.ok
    u = 0.5 + 3.0 * np.sin(2 * np.pi * floats.t)
    for i, (bp, tab) in enumerate(variants):
        want = np.interp(u, bp, tab)
        single = simulate(_diagram({"breakpoints": bp, "table": tab}))
        np.testing.assert_allclose(single["tab.y"][:, 0], want, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(floats["tab.y"][:, i], single["tab.y"][:, 0], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(arrays["tab.y"][:, i], single["tab.y"][:, 0], rtol=1e-12, atol=1e-13)


def test_tables_of_different_sizes_sweep_as_separate_groups():
    """The number of breakpoints is structure: a sweep over 3- and 5-point tables runs two groups."""
    variants = [([-1.0, 0.0, 1.0], [2.0, 0.0, 1.0]), (BP, TAB)]
    sweep = {
        "mode": "zip",
        "params": {"tab.breakpoints": [v[0] for v in variants], "tab.table": [v[1] for v in variants]},
    }
    d = _diagram({"breakpoints": BP, "table": TAB}, sweep)
    system = load(d)
    assert system.batch == 2
    res = simulate(d, scalar=False)
    assert res.ok, res.message
    u = 0.5 + 3.0 * np.sin(2 * np.pi * res.t)
    for i, (bp, tab) in enumerate(variants):
        np.testing.assert_allclose(res["tab.y"][:, i], np.interp(u, bp, tab), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize(
    ("type_name", "params", "words"),
    [
        ("lookup_1d", {"breakpoints": [0.0, 1.0, 1.0], "table": [0, 1, 2]}, "strictly increasing"),
        ("lookup_1d", {"breakpoints": [0.0, 2.0, 1.0], "table": [0, 1, 2]}, "breakpoints[1] = 2"),
        ("lookup_1d", {"breakpoints": [0.0, 1.0, 2.0], "table": [0, 1]}, "one value per breakpoint"),
        ("lookup_1d", {"breakpoints": [0.0], "table": [0.0]}, "at least 2"),
        ("lookup_1d", {"breakpoints": [0.0, 1.0], "table": [0, 1], "extrapolation": "nearest"}, "clamp"),
        (
            "lookup_2d",
            {"row_breakpoints": [1.0, 0.0], "col_breakpoints": [0, 1], "table": [[0, 1], [2, 3]]},
            "row_breakpoints must be strictly increasing",
        ),
        (
            "lookup_2d",
            {"row_breakpoints": [0.0, 1.0], "col_breakpoints": [0, 1], "table": [[0, 1, 2], [3, 4, 5]]},
            "table row 0 has 3 values for 2 col_breakpoints",
        ),
        (
            "lookup_2d",
            {"row_breakpoints": [0.0, 1.0, 2.0], "col_breakpoints": [0, 1], "table": [[0, 1], [2, 3]]},
            "2 rows for 3",
        ),
    ],
)
def test_bad_tables_are_clear_validation_errors(type_name, params, words):
    with pytest.raises(ValidationError, match=re.escape(words)):
        make(type_name, **params)


def test_a_bad_table_in_a_diagram_is_reported_at_load():
    with pytest.raises(DiagramError, match="strictly increasing"):
        load(_diagram({"breakpoints": [0.0, 1.0, 0.5], "table": [0.0, 1.0, 2.0]}))
