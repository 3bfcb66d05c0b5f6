"""The nonlinear blocks against answers computed here independently: hand loops in plain numpy for
the rate limiter and the relay, numpy's functions for abs/min/max/math/switch and the dead zone,
Python's decimal rounding for the quantizer, and the analytic limit cycle of the relay thermostat
example. Every block (with the lookup tables) runs in one diagram under both backends and in a
sweep whose variants equal their single runs."""

from __future__ import annotations

import decimal
import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.interpolate import RegularGridInterpolator

from runner.api import load, simulate
from runner.testing import make, out

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"
NAN = float("nan")


# -- independent references ---------------------------------------------------------------------
def rate_limit_loop(u, dt, rising, falling, y_before):
    """y_k = y_{k-1} + clip(u_k - y_{k-1}, falling dt, rising dt), y_{-1} = y_before."""
    y = np.empty_like(u)
    prev = y_before
    for k, uk in enumerate(u):
        prev = prev + min(max(uk - prev, falling * dt), rising * dt)
        y[k] = prev
    return y


def relay_loop(u, on, off, on_value, off_value, start_on):
    """On once u >= on, off once u <= off, else as before; the output of each step."""
    y = np.empty_like(u)
    state = start_on
    for k, uk in enumerate(u):
        if uk >= on:
            state = True
        elif uk <= off:
            state = False
        y[k] = on_value if state else off_value
    return y


def round_half_away(v: float) -> float:
    """Decimal's ROUND_HALF_UP (halves away from zero) of the exact binary value of v."""
    return float(decimal.Decimal(v).quantize(decimal.Decimal(1), rounding=decimal.ROUND_HALF_UP))


def sine(t, amplitude=1.0, frequency_hz=1.0, phase=0.0, offset=0.0):
    return offset + amplitude * np.sin(2.0 * np.pi * frequency_hz * t + phase)


def _floats(b, *inputs):
    return np.array([out(b, 0.0, (), tuple(float(v) for v in us))[0] for us in zip(*inputs)])


def _batch(b, *inputs):
    with np.errstate(all="ignore"):  # as in the runner's loop: NaN and inf are results, not warnings
        return out(b, 0.0, (), tuple(np.array(v, dtype=float) for v in inputs))[0]


# -- rate limiter ------------------------------------------------------------------------------
def test_rate_limiter_matches_a_hand_loop_and_bounds_the_slope():
    dt = 0.01
    d = {
        "name": "rl",
        "sim": {"t_end": 3.0, "dt": dt},
        "blocks": {
            "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 2.0}},
            "rl": {"type": "rate_limiter", "params": {"rising": 3.0, "falling": -1.0, "initial_output": 0.7}},
        },
        "connections": [{"from": "src.y", "to": "rl.u"}],
    }
    res = simulate(d)
    u = sine(res.t, frequency_hz=2.0)
    y = res["rl.y"][:, 0]
    np.testing.assert_allclose(y, rate_limit_loop(u, dt, 3.0, -1.0, 0.7), rtol=0, atol=1e-12)
    assert y[0] == pytest.approx(0.7 - 1.0 * dt, abs=1e-15)  # u(0) = 0 is below: one falling step
    slope = np.diff(y) / dt
    assert slope.max() <= 3.0 + 1e-9 and slope.min() >= -1.0 - 1e-9
    assert slope.max() > 3.0 - 1e-9 and slope.min() < -1.0 + 1e-9  # both limits are reached


def test_rate_limiter_passes_a_slow_input_through():
    b = make("rate_limiter", rising=2.0, falling=-2.0)
    dt = 1e-3
    p = b.prepare(b.params, dt)
    from types import SimpleNamespace

    ns = SimpleNamespace(**p)
    assert b.output(0.0, (1.0,), (1.0015,), ns) == (1.0015,)  # within reach: y = u
    assert b.output(0.0, (1.0,), (1.5,), ns)[0] == pytest.approx(1.002, abs=1e-15)
    assert b.output(0.0, (1.0,), (0.5,), ns)[0] == pytest.approx(0.998, abs=1e-15)
    yb = b.output(0.0, (np.array([1.0, 1.0, 1.0]),), (np.array([1.0015, 1.5, 0.5]),), ns)[0]
    np.testing.assert_allclose(yb, [1.0015, 1.002, 0.998], rtol=0, atol=1e-15)


# -- dead zone, quantizer ----------------------------------------------------------------------
def test_dead_zone_is_the_piecewise_definition():
    u = np.concatenate([np.linspace(-2.0, 2.0, 161), [-0.3, 0.7, NAN]])
    want = np.select([u > 0.7, u < -0.3], [u - 0.7, u + 0.3], 0.0)
    want[-1] = NAN
    b = make("dead_zone", start=-0.3, end=0.7)
    np.testing.assert_allclose(_floats(b, u), want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(_batch(b, u), want, rtol=0, atol=1e-15)
    assert _floats(b, [-0.3, 0.0, 0.7]).tolist() == [0.0, 0.0, 0.0]


def test_quantizer_rounds_halves_away_from_zero():
    q = 0.5
    u = np.concatenate([np.arange(-12, 13) * 0.25, np.random.default_rng(5).uniform(-4, 4, 200)])
    want = np.array([q * round_half_away(v / q) for v in u])
    b = make("quantizer", interval=q)
    np.testing.assert_array_equal(_floats(b, u), want)
    np.testing.assert_array_equal(_batch(b, u), want)
    # the halves: away from zero, where numpy's half-to-even rounds 0.5 to 0 and 2.5 to 2
    assert _floats(b, [0.25, -0.25, 1.25, -1.25]).tolist() == [0.5, -0.5, 1.5, -1.5]
    assert q * np.round(0.25 / q) == 0.0 and q * np.round(1.25 / q) == 1.0
    one = make("quantizer", interval=1.0)
    edge = [0.49999999999999994, 2.0**52 + 1.0, 2.5, -2.5, math.inf, -math.inf]
    want = [0.0, 2.0**52 + 1.0, 3.0, -3.0, math.inf, -math.inf]
    assert _floats(one, edge).tolist() == want and _batch(one, edge).tolist() == want
    assert np.isnan(out(one, 0.0, (), (NAN,))[0]) and np.isnan(_batch(one, [NAN])[0])


# -- relay -------------------------------------------------------------------------------------
def _relay_diagram(params, dt=0.01, t_end=4.0):
    return {
        "name": "relay",
        "sim": {"t_end": t_end, "dt": dt},
        "blocks": {
            "slow": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 0.5}},
            "fast": {"type": "sine", "params": {"amplitude": 0.3, "frequency_hz": 7.0}},
            "u": {"type": "sum", "params": {"signs": "++"}},
            "r": {"type": "relay", "params": params},
        },
        "connections": [
            {"from": "slow.y", "to": "u.u1"},
            {"from": "fast.y", "to": "u.u2"},
            {"from": "u.y", "to": "r.u"},
        ],
    }


@pytest.mark.parametrize("initial_state", ["off", "on"])
def test_relay_matches_a_hand_loop(initial_state):
    params = {"switch_on": 0.5, "switch_off": -0.4, "on_value": 2.0, "off_value": -1.0}
    res = simulate(_relay_diagram({**params, "initial_state": initial_state}))
    u = sine(res.t, frequency_hz=0.5) + sine(res.t, 0.3, 7.0)
    want = relay_loop(u, 0.5, -0.4, 2.0, -1.0, initial_state == "on")
    np.testing.assert_array_equal(res["r.y"][:, 0], want)
    assert res["r.y"][0, 0] == (2.0 if initial_state == "on" else -1.0)  # u(0) = 0: in the band, held
    inside = (u > -0.4) & (u < 0.5)  # in the band the output is the past's: both values occur
    assert np.count_nonzero(np.diff(want)) >= 3 and set(want[inside]) == {2.0, -1.0}


def test_relay_with_equal_points_is_a_threshold():
    b = make("relay", switch_on=0.2, switch_off=0.2, on_value=1.0, off_value=0.0)
    u = np.array([0.0, 0.2, 0.19999, 0.3, 0.2, -1.0])
    from types import SimpleNamespace

    p = SimpleNamespace(**b.prepare(b.params, 0.01))
    s, ys = 0.0, []
    for v in u:
        ys.append(b.output(0.0, (s,), (float(v),), p)[0])
        s = b.update(0.0, (s,), (float(v),), p)[0]
    assert ys == [0.0, 1.0, 0.0, 1.0, 1.0, 0.0]
    assert b.output(0.0, (1.0,), (NAN,), p) == (1.0,) and b.output(0.0, (0.0,), (NAN,), p) == (0.0,)


# -- abs, min, max, math, switch ---------------------------------------------------------------
def test_abs_min_max_with_nan():
    rng = np.random.default_rng(6)
    a, b, c = (np.append(rng.normal(size=50), v) for v in (NAN, 0.0, 1.0))
    np.testing.assert_array_equal(_floats(make("abs"), a), np.abs(a))
    np.testing.assert_array_equal(_batch(make("abs"), a), np.abs(a))
    for type_name, ref in (("min", np.minimum), ("max", np.maximum)):
        three = make(type_name, n=3)
        assert [q.name for q in three.inputs] == ["u1", "u2", "u3"]
        want = ref(ref(a, b), c)
        np.testing.assert_array_equal(_floats(three, a, b, c), want)
        np.testing.assert_array_equal(_batch(three, a, b, c), want)
        for order in ((NAN, 1.0), (1.0, NAN)):  # NaN wins from either side, on floats as on arrays
            assert np.isnan(out(make(type_name), 0.0, (), order)[0])
    assert out(make("min", n=1), 0.0, (), (4.0,)) == (4.0,)


MATH_REFERENCE = {
    "exp": np.exp,
    "square": np.square,
    "sin": np.sin,
    "cos": np.cos,
    "tanh": np.tanh,
    "tan": np.tan,
    "sqrt": np.sqrt,
    "log": np.log,
    "log10": np.log10,
    "reciprocal": np.reciprocal,
}
EDGES = np.array(
    [-math.inf, -1e300, -2.5, -1.0, -0.0, 0.0, 1e-300, 0.5, 1.0, 3.0, 710.0, 1e300, math.inf, NAN]
)


@pytest.mark.parametrize("function", sorted(MATH_REFERENCE))
def test_math_is_numpy_on_floats_and_batches_also_outside_the_domain(function):
    b = make("math", function=function)
    u = np.concatenate([EDGES, np.linspace(-7.0, 7.0, 57)])
    with np.errstate(all="ignore"):
        want = MATH_REFERENCE[function](u)
    yf, yb = _floats(b, u), _batch(b, u)
    assert all(type(v) is float for v in (out(b, 0.0, (), (float(x),))[0] for x in EDGES))
    np.testing.assert_allclose(yf, want, rtol=1e-15, atol=0, equal_nan=True)
    np.testing.assert_allclose(yb, want, rtol=1e-15, atol=0, equal_nan=True)
    np.testing.assert_array_equal(np.signbit(yf[np.isinf(want)]), np.signbit(want[np.isinf(want)]))


def test_math_outside_its_domain_is_reported_by_the_non_finite_check():
    d = {
        "name": "bad_log",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {
            "src": {"type": "sine", "params": {"offset": 0.5}},
            "lg": {"type": "math", "params": {"function": "log"}},
        },
        "connections": [{"from": "src.y", "to": "lg.u"}],
    }
    res = simulate(d)
    assert res.status == "diverged" and "lg" in res.message and "non-finite" in res.message
    t_first = 7.0 / 12.0  # 0.5 + sin(2 pi t) <= 0 from t = 7/12 s (sin = -1/2 at 2 pi t = 7 pi / 6)
    assert res.t[-1] < t_first <= res.t[-1] + 0.01  # the results end at the last finite sample


@pytest.mark.parametrize(
    ("criterion", "passes"), [(">=", np.greater_equal), (">", np.greater), ("!=0", None)]
)
def test_switch_follows_its_criterion(criterion, passes):
    rng = np.random.default_rng(7)
    u1, u3 = rng.normal(size=40), rng.normal(size=40)
    u2 = np.concatenate([rng.normal(size=34), [0.25, 0.25, 0.0, -0.0, NAN, 1.0]])
    ctrl = u2 != 0.0 if passes is None else passes(u2, 0.25)
    want = np.where(ctrl, u1, u3)
    b = make("switch", criterion=criterion, threshold=0.25)
    np.testing.assert_array_equal(_floats(b, u1, u2, u3), want)
    np.testing.assert_array_equal(_batch(b, u1, u2, u3), want)


@pytest.mark.parametrize(
    ("type_name", "params", "words"),
    [
        (
            "relay",
            {"switch_on": -0.5, "switch_off": 0.5},
            "switch_on (-0.5) must be at least switch_off (0.5)",
        ),
        ("dead_zone", {"start": 1.0, "end": 0.0}, "start (1.0) must not exceed end (0.0)"),
        ("rate_limiter", {"rising": -1.0}, "greater than or equal to 0"),
        ("rate_limiter", {"falling": 2.0}, "less than or equal to 0"),
        ("quantizer", {"interval": 0.0}, "greater than 0"),
        ("math", {"function": "__import__('os')"}, "exp"),
        ("switch", {"criterion": "<"}, "'>='"),
        ("min", {"n": 0}, "greater than or equal to 1"),
        ("relay", {"initial_state": "maybe"}, "'off' or 'on'"),
    ],
)
def test_bad_parameters_are_clear_validation_errors(type_name, params, words):
    with pytest.raises(ValidationError, match=__import__("re").escape(words)):
        make(type_name, **params)


# -- every block in one diagram: both backends, a sweep ------------------------------------------
DT = 0.01
S1 = {"amplitude": 2.0, "frequency_hz": 0.7}
S2 = {"amplitude": 1.5, "frequency_hz": 1.1, "phase": 0.3}
S3 = {"amplitude": 1.0, "frequency_hz": 0.4, "offset": 0.2}
S4 = {"amplitude": 1.0, "frequency_hz": 1.0, "offset": 2.0}
L1 = {"breakpoints": [-1.0, 0.0, 0.5, 1.5], "table": [2.0, -1.0, 0.5, 3.0]}
L2 = {
    "row_breakpoints": [-1.0, 0.0, 1.0],
    "col_breakpoints": [-1.0, 1.0],
    "table": [[0.0, 1.0], [2.0, -1.0], [3.0, 5.0]],
}
BLOCKS = {
    "s1": {"type": "sine", "params": S1},
    "s2": {"type": "sine", "params": S2},
    "s3": {"type": "sine", "params": S3},
    "s4": {"type": "sine", "params": S4},
    "l1": {"type": "lookup_1d", "params": {**L1, "extrapolation": "linear"}},
    "l1c": {"type": "lookup_1d", "params": L1},
    "l2": {"type": "lookup_2d", "params": {**L2, "extrapolation": "linear"}},
    "l2c": {"type": "lookup_2d", "params": L2},
    "rl": {"type": "rate_limiter", "params": {"rising": 3.0, "falling": -1.0, "initial_output": 0.5}},
    "dz": {"type": "dead_zone", "params": {"start": -0.5, "end": 1.0}},
    "q": {"type": "quantizer", "params": {"interval": 0.25}},
    "r": {"type": "relay", "params": {"switch_on": 0.5, "switch_off": -0.5, "on_value": 1.5}},
    "a": {"type": "abs"},
    "mn": {"type": "min", "params": {"n": 3}},
    "mx": {"type": "max"},
    "th": {"type": "math", "params": {"function": "tanh"}},
    "lg": {"type": "math", "params": {"function": "log"}},
    "sw": {"type": "switch", "params": {"threshold": 0.1}},
}
CONNECTIONS = (
    [{"from": "s1.y", "to": f"{b}.u"} for b in ("l1", "l1c", "rl", "dz", "q", "r", "a", "th")]
    + [{"from": "s4.y", "to": "lg.u"}]
    + [{"from": f"s{i}.y", "to": f"{b}.u{i}"} for b in ("l2", "l2c") for i in (1, 2)]
    + [{"from": f"s{i}.y", "to": f"mn.u{i}"} for i in (1, 2, 3)]
    + [{"from": f"s{i}.y", "to": f"mx.u{i}"} for i in (1, 2)]
    + [{"from": f"s{i}.y", "to": f"sw.u{i}"} for i in (1, 2, 3)]
)
SWEEP = {  # three variants of numbers in most blocks (zip: variant i takes the i-th of each list)
    "mode": "zip",
    "params": {
        "l1.table": [L1["table"], [0.0, 1.0, -2.0, 0.5], [1.0, 1.0, 3.0, -3.0]],
        "l1c.breakpoints": [L1["breakpoints"], [-2.0, -0.5, 0.25, 1.0], [-0.5, 0.0, 1.0, 1.8]],
        "l2c.table": [
            L2["table"],
            [[1.0, 0.0], [0.0, 2.0], [-1.0, 1.0]],
            [[4.0, 4.5], [0.0, 0.0], [2.0, -2.0]],
        ],
        "l2.col_breakpoints": [[-1.0, 1.0], [-0.5, 0.5], [0.0, 3.0]],
        "rl.rising": [3.0, 0.5, 10.0],
        "rl.initial_output": [0.5, -1.0, 0.0],
        "dz.end": [1.0, 0.2, 1.8],
        "q.interval": [0.25, 0.1, 0.7],
        "r.switch_on": [0.5, 1.2, 0.0],
        "r.off_value": [0.0, -2.0, 0.5],
        "sw.threshold": [0.1, -0.4, 0.9],
    },
}


def every_block(sweep=None, t_end=2.0):
    d = {
        "name": "nonlinear_all",
        "sim": {"t_end": t_end, "dt": DT},
        "blocks": BLOCKS,
        "connections": CONNECTIONS,
    }
    if sweep is not None:
        d["sweep"] = sweep
    return d


def expected(t, prm):
    """Every block's output from the formulas, on inputs computed here (prm: the block params)."""
    s1, s2, s3, s4 = sine(t, **S1), sine(t, **S2), sine(t, **S3), sine(t, **S4)

    def lookup1(u, p):
        bp, tab = np.asarray(p["breakpoints"]), np.asarray(p["table"])
        y = np.interp(u, bp, tab)
        if p.get("extrapolation") == "linear":
            lo, hi = u < bp[0], u > bp[-1]
            y[lo] = tab[0] + (tab[1] - tab[0]) / (bp[1] - bp[0]) * (u[lo] - bp[0])
            y[hi] = tab[-1] + (tab[-1] - tab[-2]) / (bp[-1] - bp[-2]) * (u[hi] - bp[-1])
        return y

    def lookup2(p):
        rb, cb = p["row_breakpoints"], p["col_breakpoints"]
        rgi = RegularGridInterpolator((rb, cb), np.array(p["table"]), bounds_error=False, fill_value=None)
        if p.get("extrapolation") == "linear":
            return rgi(np.column_stack([s1, s2]))
        return rgi(np.column_stack([np.clip(s1, rb[0], rb[-1]), np.clip(s2, cb[0], cb[-1])]))

    rl, dz, q, r, sw = prm["rl"], prm["dz"], prm["q"], prm["r"], prm["sw"]
    return {
        "l1.y": lookup1(s1, prm["l1"]),
        "l1c.y": lookup1(s1, prm["l1c"]),
        "l2.y": lookup2(prm["l2"]),
        "l2c.y": lookup2(prm["l2c"]),
        "rl.y": rate_limit_loop(s1, DT, rl["rising"], rl["falling"], rl["initial_output"]),
        "dz.y": np.select([s1 > dz["end"], s1 < dz["start"]], [s1 - dz["end"], s1 - dz["start"]], 0.0),
        "q.y": np.array([q["interval"] * round_half_away(v / q["interval"]) for v in s1]),
        "r.y": relay_loop(s1, r["switch_on"], r["switch_off"], r["on_value"], r.get("off_value", 0.0), False),
        "a.y": np.abs(s1),
        "mn.y": np.minimum(np.minimum(s1, s2), s3),
        "mx.y": np.maximum(s1, s2),
        "th.y": np.tanh(s1),
        "lg.y": np.log(s4),
        "sw.y": np.where(s2 >= sw["threshold"], s1, s3),
    }


def variant_params(i):
    """The block parameters of sweep variant i."""
    prm = {n: dict(spec.get("params", {})) for n, spec in BLOCKS.items()}
    for key, values in SWEEP["params"].items():
        blk, name = key.split(".")
        prm[blk][name] = values[i]
    return prm


def _check_against_formulas(res, column, prm):
    for sig, want in expected(res.t, prm).items():
        np.testing.assert_allclose(res[sig][:, column], want, rtol=1e-12, atol=1e-12, err_msg=sig)


def test_every_block_under_both_backends_and_against_the_formulas():
    d = every_block()
    py = simulate(d, backend="python")
    nb = simulate(d, backend="numba")
    assert py.ok and nb.ok, (py.message, nb.message)
    _check_against_formulas(py, 0, variant_params(0))
    for name, a in py.signals.items():
        b = nb.signals[name]
        assert float(np.max(np.abs(a - b))) <= 1e-12 * (float(np.max(np.abs(a))) or 1.0), name
    # the discontinuous blocks switch somewhere in this run
    assert np.ptp(py["r.y"]) == 1.5 and len(np.unique(py["q.y"])) > 10 and np.any(py["rl.y"] != py["s1.y"])


def test_a_sweep_gives_each_variant_its_single_run_on_both_backends():
    d = every_block(SWEEP)
    runs = {
        "floats": simulate(d, backend="python"),  # one float loop per scenario
        "arrays": simulate(d, backend="python", scalar=False),  # arrays of shape (3,)
        "numba": simulate(d, backend="numba"),  # the compiled loop of the single run, 3 scenarios
    }
    assert all(r.ok for r in runs.values()), {k: r.message for k, r in runs.items()}
    for i in range(3):
        prm = variant_params(i)
        single = simulate(
            {**every_block(), "blocks": {n: {**s, "params": prm[n]} for n, s in BLOCKS.items()}},
            backend="python",
        )
        _check_against_formulas(single, 0, prm)
        for how, res in runs.items():
            for sig, a in single.signals.items():
                np.testing.assert_allclose(
                    res[sig][:, i], a[:, 0], rtol=1e-12, atol=1e-12, err_msg=(how, i, sig)
                )


# -- the example: a relay thermostat's limit cycle -----------------------------------------------
RC, PR, LOW, HIGH = 1000.0, 30.0, 19.5, 20.5  # s, K (heater on: theta -> 30 K), band (K)


def test_relay_thermostat_example_matches_an_exact_discretisation():
    """The same loop by hand: the relay from the hysteresis rule, the room's exact step response
    to the power held over each step (x_{k+1} = x_inf + (x_k - x_inf) e^{-dt/RC})."""
    res = simulate(EXAMPLES / "relay_thermostat.yaml")
    assert res.ok
    dt = float(res.t[1] - res.t[0])
    decay = math.exp(-dt / RC)
    n = len(res.t)
    theta, power = np.empty(n), np.empty(n)
    x, on = 15.0, False
    for k in range(n):
        e = 20.0 - x
        on = True if e >= 0.5 else (False if e <= -0.5 else on)
        theta[k], power[k] = x, 3000.0 if on else 0.0
        x_inf = power[k] * 0.01  # P R
        x = x_inf + (x - x_inf) * decay
    np.testing.assert_array_equal(res["heater.y"][:, 0], power)
    np.testing.assert_allclose(res["room.y"][:, 0], theta, rtol=0, atol=1e-9)


def test_relay_thermostat_limit_cycle_has_the_analytic_period():
    """Heating from LOW to HIGH toward 30 K and cooling from HIGH to LOW toward 0 K take
    RC ln((30 - LOW) / (30 - HIGH)) and RC ln(HIGH / LOW). Each switch lags its crossing by
    less than dt, and the overshoot it leaves costs the next segment up to (overshoot slope /
    next slope) dt more: a heating segment is longer by at most (1 + s_cool/s_heat at LOW) dt, a
    cooling one by (1 + s_heat/s_cool at HIGH) dt, never shorter (to first order in dt)."""
    res = simulate(EXAMPLES / "relay_thermostat.yaml")
    t, p, theta = res.t, res["heater.y"][:, 0], res["room.y"][:, 0]
    dt = float(t[1] - t[0])
    t_heat = RC * math.log((PR - LOW) / (PR - HIGH))
    t_cool = RC * math.log(HIGH / LOW)
    warm_up = RC * math.log((PR - 15.0) / (PR - HIGH))  # from 15 K to HIGH, heater on
    heat_high, cool_high = (PR - HIGH) / RC, HIGH / RC  # |theta'| at HIGH, heating and cooling
    heat_low, cool_low = (PR - LOW) / RC, LOW / RC
    bound = dt * (2.0 + heat_high / cool_high + cool_low / heat_low)
    assert p[0] == 3000.0  # theta(0) = 15 K: on from the first step
    on_at = t[1:][(p[1:] > 0) & (p[:-1] == 0)]  # switch-on instants after the warm-up
    off_at = t[1:][(p[1:] == 0) & (p[:-1] > 0)]  # off_at[0] ends the warm-up
    assert 0.0 <= off_at[0] - warm_up < dt
    periods = np.diff(on_at)
    assert len(periods) >= 10
    err = periods - (t_heat + t_cool)
    assert np.all((err > -1e-6) & (err <= bound)), (err, bound)
    m = min(len(on_at), len(off_at) - 1)
    heating = off_at[1 : m + 1] - on_at[:m]  # on -> next off
    cooling = on_at[:m] - off_at[:m]  # off -> next on
    e_heat, e_cool = heating - t_heat, cooling - t_cool
    assert np.all((e_heat > -1e-6) & (e_heat <= dt * (1.0 + cool_low / heat_low))), e_heat
    assert np.all((e_cool > -1e-6) & (e_cool <= dt * (1.0 + heat_high / cool_high))), e_cool
    after = t > off_at[0]
    assert theta[after].max() <= HIGH + heat_high * dt and theta[after].min() >= LOW - cool_low * dt
    assert theta[after].max() > HIGH and theta[after].min() < LOW  # it does cross by up to a step


def test_the_example_loads_with_its_relay():
    system = load(EXAMPLES / "relay_thermostat.yaml")
    assert type(system.blocks["heater"]).type_name == "relay" and system.blocks["heater"].sample_time == 0.0
