"""A batch under the Python backend: float loops per scenario when small, arrays when large.

Either way every scenario's numbers are bit for bit those of its own single run (np.array_equal
against a separately loaded ``--seed S`` / ``--set k=v`` run), ``Results.meta["batch_path"]`` says
which path ran, and a failing scenario stops only itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from runner.api import simulate
from runner.block import Block, BlockParams, Port, param, register
from runner.diagram import load
from runner.engine import SCALAR_LOOPS_UP_TO, GroupedCompiled, compile_system, run

SMALL = 3
LARGE = SCALAR_LOOPS_UP_TO + 1


def noisy_car(t_end: float = 0.2) -> dict:
    """Quarter car on an ISO road under PD feedback, an accelerometer on the body: two noise streams."""
    return {
        "name": "noisy_car",
        "sim": {"t_end": t_end, "dt": 1e-3, "solver": "rk4", "seed": 1},
        "blocks": {
            "road": {"type": "iso8608_road", "params": {"road_class": "C"}},
            "car": {"type": "quarter_car"},
            "acc": {"type": "accelerometer", "params": {"std": 0.1}},
            "kp": {"type": "gain", "params": {"k": -1000.0}},
            "kd": {"type": "gain", "params": {"k": -500.0}},
            "sum": {"type": "sum", "params": {"signs": "++"}},
        },
        "connections": [
            {"from": "road.zr", "to": "car.zr"},
            {"from": "car.zs", "to": "kp.u"},
            {"from": "car.zs_dot", "to": "kd.u"},
            {"from": "kp.y", "to": "sum.u1"},
            {"from": "kd.y", "to": "sum.u2"},
            {"from": "sum.y", "to": "car.u"},
            {"from": "car.zs_ddot", "to": "acc.a"},
        ],
    }


def growth(t_end: float = 5.0) -> dict:
    """x' = k x from an integrator and a gain: diverges for a large k, grows past 10 for k = 1."""
    return {
        "name": "growth",
        "sim": {"t_end": t_end, "dt": 0.01},
        "blocks": {
            "i": {"type": "integrator", "params": {"x0": 1.0}},
            "g": {"type": "gain", "params": {"k": -1.0}},
        },
        "connections": [{"from": "i.y", "to": "g.u"}, {"from": "g.y", "to": "i.u"}],
    }


def swept(d: dict, key: str, values: list) -> dict:
    return dict(d, sweep={"mode": "zip", "params": {key: values}})


def assert_same(batch, i: int, alone) -> None:
    """Scenario ``i`` of ``batch`` equals the single run ``alone`` on every signal, bit for bit."""
    assert set(batch.signals) == set(alone.signals)
    for name, a in alone.signals.items():
        assert np.array_equal(batch[name][:, i], a[:, 0]), f"scenario {i}: {name}"


@pytest.mark.parametrize("n", [SMALL, LARGE])
def test_a_batch_of_seeds_equals_the_single_runs_of_its_seeds(n):
    seeds = [11 + 7 * j for j in range(n)]
    res = simulate(swept(noisy_car(), "sim.seed", seeds))
    assert res.ok, res.message
    assert res.meta["batch_path"] == ("scalar" if n <= SCALAR_LOOPS_UP_TO else "vector")
    for i in (0, 1, n - 1):
        assert_same(res, i, simulate(load(noisy_car(), seed=seeds[i])))
    assert not np.array_equal(res["acc.m"][:, 0], res["acc.m"][:, 1])  # the seeds really differ


@pytest.mark.parametrize("n", [SMALL, LARGE])
def test_a_parameter_sweep_equals_the_single_runs_of_its_values(n):
    values = list(np.linspace(-1500.0, -200.0, n))
    res = simulate(swept(noisy_car(), "kp.k", values))
    assert res.ok, res.message
    assert res.meta["batch_path"] == ("scalar" if n <= SCALAR_LOOPS_UP_TO else "vector")
    for i in (0, n // 2, n - 1):
        assert_same(res, i, simulate(load(noisy_car(), sets={"kp.k": float(values[i])})))
    assert np.ptp(res["car.zs"][-1]) > 0  # the gains really differ


def test_the_path_is_chosen_by_batch_size_and_can_be_forced():
    def path(n, **kw):
        system = load(swept(growth(0.05), "g.k", [-1.0 - j for j in range(n)]))
        return run(compile_system(system, **kw)).meta["batch_path"]

    assert path(1) == "scalar" and path(1, scalar=False) == "vector"
    assert path(SCALAR_LOOPS_UP_TO) == "scalar" and path(SCALAR_LOOPS_UP_TO + 1) == "vector"
    assert path(2, scalar=False) == "vector" and path(LARGE, scalar=True) == "scalar"


def test_float_loops_share_one_plan_and_one_compiled_code_object():
    comp = compile_system(load(swept(noisy_car(), "sim.seed", [1, 2, 3])))
    assert isinstance(comp, GroupedCompiled) and [cols for cols, _ in comp.parts] == [(0,), (1,), (2,)]
    loops = [c for _, c in comp.parts]
    assert all(c.scalar and c.B == 1 for c in loops)
    assert len({id(c.chunk_fn.__code__) for c in loops}) == 1
    assert len({id(c.plan) for c in loops}) == 1
    # each binds its own numbers: its own noise generators, seeded as its single run's
    assert len({id(c.noise_blocks[0][2][0][0]) for c in loops}) == 3


def test_a_structural_sweep_mixes_the_paths_by_group_size():
    """A zip over sum.signs (structural): a group of LARGE on arrays, a group of 2 on floats."""
    d = noisy_car(0.05)
    signs = ["++"] * LARGE + ["+-", "+-"]
    gains = [-1000.0 - 10.0 * j for j in range(len(signs))]
    d["sweep"] = {"mode": "zip", "params": {"sum.signs": signs, "kp.k": gains}}
    res = simulate(d)
    assert res.ok, res.message
    assert res.meta["batch_path"] == "mixed"
    assert res.meta["structural_groups"] == [list(range(LARGE)), [LARGE, LARGE + 1]]
    for i in (0, LARGE, LARGE + 1):
        assert_same(res, i, simulate(load(noisy_car(0.05), sets={"sum.signs": signs[i], "kp.k": gains[i]})))


def test_one_progress_bar_over_every_scenario():
    calls = []
    system = load(swept(growth(1.0), "g.k", [-1.0, -2.0, -3.0]))
    res = run(compile_system(system), progress=lambda k, n: calls.append((k, n)), chunk=20)
    assert res.ok
    N = 100
    assert {n for _, n in calls} == {3 * N}  # one total: every scenario's steps
    done = [k for k, _ in calls]
    assert done == sorted(done) and done[-1] == 3 * N
    assert (
        done[:5] == [20, 40, 60, 80, 100] and done[5] == N + 20
    )  # the second scenario goes on from the first


@pytest.mark.parametrize("n", [4, LARGE])
def test_a_diverging_scenario_is_reported_like_its_single_run(n):
    """Variants 1 and 3 diverge (x' = k x, k = 1e3 and 2e3; 3 first): the batch reports variant 3.

    On floats each scenario is its own run, on arrays the engine masks each failed scenario: on
    both paths the others run to the end and every column is its variant's own run, NaN after
    its stop.
    """
    ks = [-1.0, 1e3, -2.0, 2e3] + [-3.0 - j for j in range(n - 4)]
    res = simulate(swept(growth(), "g.k", ks))
    alone = {i: simulate(load(growth(), sets={"g.k": ks[i]})) for i in range(n)}
    assert alone[1].status == alone[3].status == "diverged" and alone[3].stop_time < alone[1].stop_time
    assert res.status == "diverged" and "(variant 3)" in res.message
    assert res.stop_time == alone[3].stop_time and res.stop_block == alone[3].stop_block
    assert res.meta["batch_path"] == ("scalar" if n <= SCALAR_LOOPS_UP_TO else "vector")
    assert len(res.t) == len(alone[0].t)
    for i in [j for j in range(n) if j not in (1, 3)]:
        assert_same(res, i, alone[i])
    for i in (1, 3):  # the diverged ones: their single run's rows, NaN after
        rows = len(alone[i].t)
        assert np.array_equal(res["i.y"][:rows, i], alone[i]["i.y"][:, 0]), i
        assert np.all(np.isnan(res["i.y"][rows:, i]))
        assert res.variant_status[i]["status"] == "diverged"


def test_a_scenario_past_a_limit_stops_alone():
    d = swept(growth(), "g.k", [-1.0, 1.0, -2.0])
    d["limits"] = {"i.y": [-10.0, 10.0]}
    res = simulate(d)
    one = dict(growth(), limits={"i.y": [-10.0, 10.0]})
    alone = [simulate(load(one, sets={"g.k": k})) for k in (-1.0, 1.0, -2.0)]
    assert alone[1].status == "limit" and alone[0].ok and alone[2].ok
    assert res.status == "limit" and "variant 1" in res.message
    # e^t passes 10 at t = ln 10: the first recorded sample past it
    assert res.stop_time == alone[1].stop_time and math.log(10.0) < res.stop_time <= math.log(10.0) + 0.01
    assert_same(res, 0, alone[0])
    assert_same(res, 2, alone[2])
    rows = len(alone[1].t)
    assert np.array_equal(res["i.y"][:rows, 1], alone[1]["i.y"][:, 0])
    assert np.all(np.isnan(res["i.y"][rows:, 1]))


@register("_test_ctrl_c_at")
class _CtrlCAt(Block):
    """y = t; raises KeyboardInterrupt (a Ctrl-C) once t reaches t_stop."""

    outputs = (Port("y"),)
    time_only = True

    class Params(BlockParams):
        t_stop: float = param(1e9, "s", "when to raise")

    def output(self, t, x, u, p):
        if t >= p.t_stop:
            raise KeyboardInterrupt
        return (t,)


def test_ctrl_c_in_a_small_batch_stops_the_batch():
    """The second of three scenarios is interrupted: the first has run, the third never starts."""
    d = {
        "name": "ctrl_c",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {"c": {"type": "_test_ctrl_c_at"}, "i": {"type": "integrator"}},
        "connections": [{"from": "c.y", "to": "i.u"}],
    }
    res = simulate(swept(d, "c.t_stop", [1e9, 0.5, 1e9]))
    first, second = (simulate(load(d, sets={"c.t_stop": v})) for v in (1e9, 0.5))
    assert first.ok and second.status == "interrupted" and 0.4 < second.stop_time <= 0.5
    assert res.meta["batch_path"] == "scalar"
    assert res.status == "interrupted" and res.message == second.message
    assert_same(res, 0, first)
    rows = len(second.t)
    assert np.array_equal(res["i.y"][:rows, 1], second["i.y"][:, 0])
    assert np.all(np.isnan(res["i.y"][rows:, 1]))
    assert np.all(np.isnan(res["i.y"][:, 2]))


def test_the_numba_backend_keeps_its_own_batch_loop():
    pytest.importorskip("numba")
    from runner.backends import compile_with

    system = load(swept(growth(0.2), "g.k", [-1.0, -2.0, -3.0]))
    comp = compile_with(system, "numba")
    assert not isinstance(comp, GroupedCompiled) and comp.backend == "numba" and comp.B == 3
    nb, py = run(comp), simulate(system, backend="python")
    assert "batch_path" not in nb.meta and py.meta["batch_path"] == "scalar"
    np.testing.assert_allclose(nb["i.y"], py["i.y"], rtol=1e-12)
