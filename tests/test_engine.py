"""Whole-system checks of the runner against answers nobody tuned (analytic solutions, scipy)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from runner.api import load, simulate
from runner.engine import compile_system, run
from runner.errors import DiagramError


def decay(solver: str, dt: float, t_end: float = 1.0) -> dict:
    return {
        "name": "decay",
        "sim": {"t_end": t_end, "dt": dt, "solver": solver},
        "blocks": {
            "i": {"type": "integrator", "params": {"x0": 1.0}},
            "g": {"type": "gain", "params": {"k": -1.0}},
        },
        "connections": [{"from": "i.y", "to": "g.u"}, {"from": "g.y", "to": "i.u"}],
    }


@pytest.mark.parametrize(
    "solver, ratio_lo, ratio_hi", [("rk4", 14.0, 17.0), ("euler", 1.8, 2.2), ("heun", 3.6, 4.4)]
)
def test_global_error_order(solver, ratio_lo, ratio_hi):
    """x' = -x: halving dt divides the global error at t = 1 by 2^order."""
    errs = []
    for dt in (0.1, 0.05, 0.025):
        res = simulate(decay(solver, dt))
        errs.append(abs(res["i.y"][-1, 0] - np.exp(-1.0)))
        assert res.t[-1] == pytest.approx(1.0)
    for a, b in zip(errs, errs[1:]):
        assert ratio_lo < a / b < ratio_hi


def msd_diagram(force: dict, m=2.0, c=0.8, k=30.0, t_end=5.0, dt=1e-3) -> dict:
    """m x'' + c x' + k x = F, from integrator/gain/sum blocks."""
    return {
        "name": "msd",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": {
            "force": force,
            "sum": {"type": "sum", "params": {"signs": "+--"}},
            "inv_m": {"type": "gain", "params": {"k": 1.0 / m}},
            "v": {"type": "integrator"},
            "x": {"type": "integrator"},
            "c": {"type": "gain", "params": {"k": c}},
            "k": {"type": "gain", "params": {"k": k}},
        },
        "connections": [
            {"from": "force.y", "to": "sum.u1"},
            {"from": "c.y", "to": "sum.u2"},
            {"from": "k.y", "to": "sum.u3"},
            {"from": "sum.y", "to": "inv_m.u"},
            {"from": "inv_m.y", "to": "v.u"},
            {"from": "v.y", "to": "x.u"},
            {"from": "v.y", "to": "c.u"},
            {"from": "x.y", "to": "k.u"},
        ],
    }


@pytest.mark.parametrize(
    "force",
    [
        {"type": "step", "params": {"t0": 0.0, "after": 3.0}},
        {"type": "sine", "params": {"amplitude": 2.0, "frequency_hz": 0.7, "phase": 0.3}},
    ],
)
def test_mass_spring_damper_matches_lsim(force):
    m, c, k = 2.0, 0.8, 30.0
    res = simulate(msd_diagram(force, m, c, k))
    sys = signal.StateSpace([[0, 1], [-k / m, -c / m]], [[0], [1 / m]], [[1, 0]], [[0]])
    u = res["force.y"][:, 0]
    _, y, _ = signal.lsim(sys, u, res.t)
    assert np.max(np.abs(res["x.y"][:, 0] - y)) < 1e-6
    assert np.max(np.abs(y)) > 0.05  # the comparison is not trivially about zeros


QCM = dict(ms=285.0, mus=41.0, Ks=17765.0, Cs=535.0, Kus=190125.0)


def qcm_matrices(ms, mus, Ks, Cs, Kus):
    A = [
        [0, 1, 0, 0],
        [-Ks / ms, -Cs / ms, Ks / ms, Cs / ms],
        [0, 0, 0, 1],
        [Ks / mus, Cs / mus, -(Ks + Kus) / mus, -Cs / mus],
    ]
    B = [[0], [0], [0], [Kus / mus]]
    return A, B


def test_linear_quarter_car_state_space_on_sine_road_matches_lsim():
    A, B = qcm_matrices(**QCM)
    d = {
        "name": "qcm_ss",
        "sim": {"t_end": 3.0, "dt": 5e-4},
        "blocks": {
            "road": {"type": "sine", "params": {"amplitude": 0.05, "frequency_hz": 1.5}},
            "car": {"type": "state_space", "params": {"A": A, "B": B, "C": [[1, 0, 0, 0]]}},
        },
        "connections": [{"from": "road.y", "to": "car.u"}],
    }
    res = simulate(d)
    _, y, _ = signal.lsim(signal.StateSpace(A, B, [[1, 0, 0, 0]], [[0]]), res["road.y"][:, 0], res.t)
    assert np.max(np.abs(res["car.y"][:, 0] - y)) < 1e-6
    assert np.max(np.abs(y)) > 0.03


def test_transfer_function_matches_lsim_and_feedthrough_from_D():
    d = {
        "name": "tf",
        "sim": {"t_end": 4.0, "dt": 1e-3},
        "blocks": {
            "u": {"type": "sine", "params": {"frequency_hz": 0.4}},
            "g": {"type": "transfer_function", "params": {"num": [2.0, 1.0], "den": [1.0, 3.0, 2.0]}},
            "lead": {"type": "transfer_function", "params": {"num": [1.0, 2.0], "den": [1.0, 5.0]}},
        },
        "connections": [{"from": "u.y", "to": "g.u"}, {"from": "u.y", "to": "lead.u"}],
    }
    system = load(d)
    assert system.blocks["g"].feedthrough_of("y") == frozenset()
    assert system.blocks["lead"].feedthrough_of("y") == frozenset({"u"})
    res = simulate(system)
    for name, num, den in (("g", [2, 1], [1, 3, 2]), ("lead", [1, 2], [1, 5])):
        _, y, _ = signal.lsim((num, den), res["u.y"][:, 0], res.t)
        assert np.max(np.abs(res[f"{name}.y"][:, 0] - y)) < 1e-6


def test_multirate_zero_order_hold():
    """A 1 kHz sine sampled at 100 Hz: held between samples; its integral is piecewise linear."""
    d = {
        "name": "zoh",
        "sim": {"t_end": 0.5, "dt": 1e-3},
        "blocks": {
            "s": {"type": "sine", "params": {"frequency_hz": 2.0}},
            "zoh": {"type": "zero_order_hold", "params": {"sample_time": 0.01}},
            "i": {"type": "integrator"},
        },
        "connections": [{"from": "s.y", "to": "zoh.u"}, {"from": "zoh.y", "to": "i.u"}],
    }
    res = simulate(d)
    k = np.arange(len(res.t))
    t_hold = (k // 10) * 10 * 1e-3
    np.testing.assert_allclose(res["zoh.y"][:, 0], np.sin(2 * np.pi * 2.0 * t_hold), rtol=0, atol=1e-12)
    # integral of the staircase, exact: sum of held values times the time spent on each
    held = np.sin(2 * np.pi * 2.0 * t_hold)
    expect = np.concatenate([[0.0], np.cumsum(held[:-1]) * 1e-3])
    np.testing.assert_allclose(res["i.y"][:, 0], expect, atol=1e-12)


def test_unit_delay_breaks_a_loop_and_delays_by_one_sample():
    # y[k] = 0.5 y[k-1] + 1 with a unit delay in the loop: y[k] = 2 (1 - 0.5^(k+1))
    d = {
        "name": "delay",
        "sim": {"t_end": 0.2, "dt": 0.01},
        "blocks": {
            "one": {"type": "constant", "params": {"value": 1.0}},
            "half": {"type": "gain", "params": {"k": 0.5}},
            "sum": {"type": "sum", "params": {"signs": "++"}},
            "z": {"type": "unit_delay", "params": {"sample_time": 0.01}},
        },
        "connections": [
            {"from": "one.y", "to": "sum.u1"},
            {"from": "half.y", "to": "sum.u2"},
            {"from": "sum.y", "to": "z.u"},
            {"from": "z.y", "to": "half.u"},
        ],
    }
    res = simulate(d)
    k = np.arange(len(res.t))
    np.testing.assert_allclose(res["sum.y"][:, 0], 2 * (1 - 0.5 ** (k + 1)), rtol=1e-14)


def loop_diagram() -> dict:
    return {
        "name": "loop",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {
            "a": {"type": "gain"},
            "b": {"type": "gain"},
            "c": {"type": "sum"},
            "one": {"type": "constant"},
        },
        "connections": [
            {"from": "a.y", "to": "b.u"},
            {"from": "b.y", "to": "c.u1"},
            {"from": "one.y", "to": "c.u2"},
            {"from": "c.y", "to": "a.u"},
        ],
    }


def test_algebraic_loop_names_every_port_on_the_cycle():
    with pytest.raises(DiagramError) as ei:
        load(loop_diagram())
    msg = str(ei.value)
    assert "algebraic loop" in msg
    for port in ("a.y", "b.u", "b.y", "c.u1", "c.y", "a.u"):
        assert port in msg
    assert "one.y" not in msg and "c.u2" not in msg  # not on the cycle
    assert "\n" not in msg


def test_batch_of_8_variants_equals_8_separate_runs():
    base = msd_diagram({"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 0.9}}, t_end=2.0)
    ks = [10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0]
    cs = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6]
    batch = dict(base, sweep={"mode": "zip", "params": {"k.k": ks, "c.k": cs}})
    rb = simulate(batch)
    assert rb.batch == 8 and rb["x.y"].shape == (len(rb.t), 8)
    for i, (k, c) in enumerate(zip(ks, cs)):
        ri = simulate(base, sets={"k.k": k, "c.k": c})
        for name in ri.signals:
            np.testing.assert_allclose(rb[name][:, i], ri[name][:, 0], rtol=1e-12, atol=1e-14)
    # the variants really differ
    assert np.ptp(rb["x.y"][-1]) > 1e-3


def test_scalar_fast_path_equals_array_path():
    d = msd_diagram({"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 0.9}}, t_end=1.0)
    a = simulate(d)
    b = simulate(d, scalar=False)
    for name in a.signals:
        np.testing.assert_allclose(a[name], b[name], rtol=1e-13, atol=1e-15)


def test_grid_sweep_orders_variants_as_a_product():
    base = msd_diagram({"type": "step", "params": {}}, t_end=0.1)
    d = dict(base, sweep={"params": {"k.k": [1.0, 2.0], "c.k": {"start": 0.0, "stop": 1.0, "num": 3}}})
    system = load(d)
    assert system.variants == [
        {"k.k": 1.0, "c.k": 0.0},
        {"k.k": 1.0, "c.k": 0.5},
        {"k.k": 1.0, "c.k": 1.0},
        {"k.k": 2.0, "c.k": 0.0},
        {"k.k": 2.0, "c.k": 0.5},
        {"k.k": 2.0, "c.k": 1.0},
    ]


def test_log_selection_and_log_every():
    d = msd_diagram({"type": "step", "params": {}}, t_end=1.0, dt=0.01)
    d["log"] = ["x.*", "v.y"]
    d["sim"]["log_every"] = 10
    res = simulate(d)
    assert set(res.signals) == {"x.y", "v.y"}
    np.testing.assert_allclose(res.t, np.arange(11) * 0.1, atol=1e-12)
    full = simulate(msd_diagram({"type": "step", "params": {}}, t_end=1.0, dt=0.01))
    np.testing.assert_array_equal(res["x.y"][:, 0], full["x.y"][::10, 0])


def test_divergence_stops_with_time_block_and_keeps_data():
    # x' = 1e3 x blows up; the run must stop, name the block, keep the finite rows
    d = {
        "name": "boom",
        "sim": {"t_end": 5.0, "dt": 0.01},
        "blocks": {
            "i": {"type": "integrator", "params": {"x0": 1.0}},
            "g": {"type": "gain", "params": {"k": 1e3}},
        },
        "connections": [{"from": "i.y", "to": "g.u"}, {"from": "g.y", "to": "i.u"}],
    }
    for scalar in (True, False):
        res = simulate(d, scalar=scalar)
        assert res.status == "diverged", res.message
        assert res.stop_block in ("i", "g")
        assert "t = " in res.message and res.stop_time is not None and 0 < res.stop_time < 5.0
        assert len(res.t) > 10 and np.all(np.isfinite(res["i.y"]))
        # what is kept is the true solution up to there: RK4 growth factor per step
        z = 1e3 * 0.01
        growth = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
        np.testing.assert_allclose(res["i.y"][:5, 0], growth ** np.arange(5), rtol=1e-12)


def test_same_seed_same_noise_and_streams_are_per_block():
    from runner.block import Block, Port, register

    @register("_test_noise")
    class _Noise(Block):
        """y = w (a standard normal per step)."""

        outputs = (Port("y"),)
        noise = ("w",)

        def output(self, t, x, u, p, w):
            return (w[0],)

    d = {
        "name": "noise",
        "sim": {"t_end": 1.0, "dt": 0.01, "seed": 7},
        "blocks": {"a": {"type": "_test_noise"}, "i": {"type": "integrator"}},
        "connections": [{"from": "a.y", "to": "i.u"}],
    }
    r1, r2 = simulate(d), simulate(d)
    np.testing.assert_array_equal(r1["a.y"], r2["a.y"])
    np.testing.assert_array_equal(r1["i.y"], r2["i.y"])
    r3 = simulate(d, seed=8)
    assert not np.array_equal(r1["a.y"], r3["a.y"])
    # adding another random block does not change a's noise
    d2 = {**d, "blocks": {**d["blocks"], "b": {"type": "_test_noise"}}}
    r4 = simulate(d2)
    np.testing.assert_array_equal(r1["a.y"], r4["a.y"])
    assert not np.array_equal(r4["a.y"], r4["b.y"])
    # drawn once per step, not per stage: the integral is the left Riemann sum of the samples
    w = r1["a.y"][:, 0]
    np.testing.assert_allclose(r1["i.y"][1:, 0], np.cumsum(w[:-1]) * 0.01, atol=1e-12)
    # standard normal
    big = simulate(d, t_end=200.0)["a.y"][:, 0]
    assert abs(big.mean()) < 5 / np.sqrt(big.size) and abs(big.std() - 1) < 0.03
    # batch path draws the same numbers
    rb = simulate(d, scalar=False)
    np.testing.assert_array_equal(rb["a.y"], r1["a.y"])


def test_per_output_feedthrough_allows_feedback_through_positions():
    """bdsim #84: a plant whose acceleration reads u but whose position does not, under PD feedback."""
    from runner.block import Block, Port, register

    @register("_test_mass")
    class _Mass(Block):
        """m x'' = u: position and velocity read the state, acceleration reads u."""

        inputs = (Port("u", unit="N"),)
        outputs = (Port("x", unit="m"), Port("v", unit="m/s"), Port("a", unit="m/s^2"))
        states = ("x", "v")
        feedthrough = {"a": ("u",)}

        def initial_state(self, p):
            return (1.0, 0.0)

        def derivatives(self, t, x, u, p):
            return (x[1], u[0])

        def output(self, t, x, u, p):
            return (x[0], x[1], u[0])

    d = {
        "name": "pd",
        "sim": {"t_end": 3.0, "dt": 1e-3},
        "blocks": {
            "m": {"type": "_test_mass"},
            "kp": {"type": "gain", "params": {"k": -4.0}},
            "kd": {"type": "gain", "params": {"k": -2.0}},
            "s": {"type": "sum", "params": {"signs": "++"}},
        },
        "connections": [
            {"from": "m.x", "to": "kp.u"},
            {"from": "m.v", "to": "kd.u"},
            {"from": "kp.y", "to": "s.u1"},
            {"from": "kd.y", "to": "s.u2"},
            {"from": "s.y", "to": "m.u"},
        ],
    }
    res = simulate(d)
    t = res.t
    # x'' + 2 x' + 4 x = 0, x(0) = 1: wd = sqrt(3)
    wd = np.sqrt(3.0)
    x = np.exp(-t) * (np.cos(wd * t) + np.sin(wd * t) / wd)
    np.testing.assert_allclose(res["m.x"][:, 0], x, atol=1e-9)
    # the acceleration output equals the input at the same instant (feedthrough evaluated after s)
    np.testing.assert_allclose(res["m.a"][:, 0], res["s.y"][:, 0], atol=0)
    # and a block with all-feedthrough would be an algebraic loop
    d_bad = {
        **d,
        "blocks": {**d["blocks"], "m": {"type": "gain"}},
        "connections": [
            {"from": "m.y", "to": "kp.u"},
            {"from": "m.y", "to": "kd.u"},
            {"from": "kp.y", "to": "s.u1"},
            {"from": "kd.y", "to": "s.u2"},
            {"from": "s.y", "to": "m.u"},
        ],
    }
    with pytest.raises(DiagramError, match="algebraic loop"):
        load(d_bad)


def test_generated_loop_holds_no_graph_or_dict_work():
    comp = compile_system(load(msd_diagram({"type": "step", "params": {}})))
    body = comp.source.split("for k in range", 1)[1].split("except BaseException", 1)[0]
    for forbidden in ('["', "['", ".get(", "networkx", "model_", "getattr"):
        assert forbidden not in body


def test_interrupt_keeps_rows(monkeypatch):
    """A KeyboardInterrupt inside a block ends the run cleanly with the rows so far."""
    from runner.block import Block, Port, register

    @register("_test_interrupt")
    class _Stop(Block):
        """Raises KeyboardInterrupt at t >= 0.5 (stands in for Ctrl-C)."""

        outputs = (Port("y"),)

        def output(self, t, x, u, p):
            if t >= 0.5:
                raise KeyboardInterrupt
            return (t,)

    d = {
        "name": "stop",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {"s": {"type": "_test_interrupt"}, "i": {"type": "integrator"}},
        "connections": [{"from": "s.y", "to": "i.u"}],
    }
    comp = compile_system(load(d))
    res = run(comp)
    assert res.status == "interrupted"
    # raised in the last stage of the step from t = 0.49 (its stage time is 0.5): that step did
    # not complete, the 49 rows before it are kept
    assert "t = 0.49 s" in res.message
    assert len(res.t) == 49
    np.testing.assert_allclose(res["s.y"][:, 0], res.t)


def test_multirate_update_across_chunk_boundaries():
    """A unit delay at 5 steps per sample, run in chunks that do not divide by 5: same as one chunk."""
    d = {
        "name": "chunks",
        "sim": {"t_end": 1.0, "dt": 0.001},
        "blocks": {
            "s": {"type": "sine", "params": {"frequency_hz": 3.0}},
            "z": {"type": "unit_delay", "params": {"sample_time": 0.005}},
        },
        "connections": [{"from": "s.y", "to": "z.u"}],
    }
    comp = compile_system(load(d))
    a, b = run(comp, chunk=37), run(comp, chunk=5000)
    assert a.ok and b.ok, (a.message, b.message)
    np.testing.assert_array_equal(a["z.y"], b["z.y"])
    k = np.arange(len(a.t))
    hit = (k // 5) * 5  # the output is the input sampled one period before the last hit
    expect = np.where(hit >= 5, np.sin(2 * np.pi * 3.0 * (hit - 5) * 1e-3), 0.0)
    np.testing.assert_allclose(a["z.y"][:, 0], expect, atol=1e-15)


def test_log_every_not_dividing_the_steps_with_a_vector_signal():
    d = {
        "name": "lv",
        "sim": {"t_end": 1.0, "dt": 5e-4, "log_every": 3},
        "blocks": {"a": {"type": "sine"}, "b": {"type": "clock"}, "m": {"type": "mux", "params": {"n": 2}}},
        "connections": [{"from": "a.y", "to": "m.u1"}, {"from": "b.t", "to": "m.u2"}],
    }
    res = simulate(d)
    assert res.ok, res.message
    n = 2000 // 3 + 1
    assert res["m.y"].shape == (n, 1, 2)
    np.testing.assert_allclose(res["m.y"][:, 0, 1], np.arange(n) * 3 * 5e-4, atol=1e-15)


def test_exception_in_a_block_names_block_port_and_time():
    """An arithmetic error inside a block's output (a float overflow on the scalar path) ends the
    run as a divergence naming the block, the port being computed and the time."""
    from runner.block import Block, Port, register

    @register("_test_overflow")
    class _Overflow(Block):
        """y = exp(u)^2 computed with floats: raises OverflowError once u is large."""

        inputs = (Port("u"),)
        outputs = (Port("y"),)

        def output(self, t, x, u, p):
            import math

            return (math.exp(u[0]) ** 2,)

    d = {
        "name": "ovf",
        "sim": {"t_end": 2.0, "dt": 0.01},
        "blocks": {
            "c": {"type": "clock"},
            "g": {"type": "gain", "params": {"k": 400.0}},
            "o": {"type": "_test_overflow"},
        },
        "connections": [{"from": "c.t", "to": "g.u"}, {"from": "g.y", "to": "o.u"}],
    }
    res = simulate(d)
    # exp(400 t)^2 overflows when 800 t > ln(max float) = 709.78: first at t = 0.89
    assert res.status == "diverged"
    assert (res.stop_block, res.stop_port) == ("o", "y")
    assert res.stop_time == pytest.approx(0.89)
    assert "t = 0.89 s in block o, port y" in res.message and "OverflowError" in res.message
    assert len(res.t) == 89 and np.all(np.isfinite(res["o.y"]))


def test_plan_of_the_mass_spring_damper():
    """The frozen Plan of m x'' + c x' + k x = F, read off the diagram by hand."""
    import dataclasses

    from runner.engine import plan_system

    d = msd_diagram({"type": "step", "params": {}})
    d["blocks"]["zoh"] = {"type": "zero_order_hold", "params": {"sample_time": 0.005}}
    d["connections"].append({"from": "x.y", "to": "zoh.u"})
    plan = plan_system(load(d), log=["x.y", "zoh.y"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.units = ()
    assert [(s.block, s.state) for s in plan.continuous] == [("v", "x"), ("x", "x")]
    assert plan.discrete == ()
    order = [u.block for u in plan.units]
    # integrator outputs are states: they come first; sum needs force, c, k; inv_m needs sum
    assert order.index("v") < order.index("c") < order.index("sum") < order.index("inv_m")
    assert order.index("x") < order.index("k") < order.index("sum")
    # the later RK stages recompute what reaches v' and x' directly: inv_m, sum, and what feeds
    # sum (force, c, k); v.y and x.y are copied from the stage state; zoh reaches no derivative
    assert {u.block for u in plan.stage_units} == {"inv_m", "sum", "force", "c", "k"}
    assert plan.passthrough == {plan.signals[("v", "y")]: "x0", plan.signals[("x", "y")]: "x1"}
    assert plan.periods == {"zoh": 5}  # 5 ms / 1 ms
    assert [r.name for r in plan.records] == ["x.y", "zoh.y"] and plan.noise == ()
