"""Variable steps and events (runner.engine.substeps): dopri5, rodas3, event location and resets.

Every answer here is independent of the code: closed forms (a ball's impact times, x' = x^2's
blow-up) and scipy's ``solve_ivp`` at tight tolerances. Both backends, batches and threads give
the same numbers bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import blocks  # noqa: F401
import tests.event_blocks  # noqa: F401  (_test_drop, _test_blowup, _test_sliding: private names, outside the contract tests)
from runner.api import load, simulate
from runner.cli import main

G, E, H0 = 9.81, 0.8, 1.0


def _yaml(tmp_path, name: str, sim: str, blocks_: str, extra: str = "") -> str:
    p = tmp_path / f"{name}.yaml"
    p.write_text(f"name: {name}\nsim: {{{sim}}}\nblocks:\n{blocks_}{extra}")
    return str(p)


def impact_times(n: int, g=G, e=E, h0=H0) -> np.ndarray:
    """Closed form: the first impact at sqrt(2 h0 / g), then flights of 2 e^k v0 / g."""
    v0 = math.sqrt(2 * g * h0)
    t = [math.sqrt(2 * h0 / g)]
    for k in range(1, n):
        t.append(t[-1] + 2 * e**k * v0 / g)
    return np.array(t)


def vdp_reference(mu: float, t: np.ndarray, method: str, tol: float):
    """scipy's solution of x'' = mu (1 - x^2) x' - x from (2, 0), on the record grid ``t``."""
    return solve_ivp(
        lambda _, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]],
        (0.0, float(t[-1])),
        [2.0, 0.0],
        method=method,
        rtol=tol,
        atol=tol,
        t_eval=t,
    )


def _hits(res, prefix="ball") -> np.ndarray:
    """The impact times the block recorded (its t_hit mode, each new value once)."""
    th = res.signals[f"{prefix}.t_hit"].ravel()
    return np.unique(th[th >= 0])


@pytest.mark.parametrize(
    ("solver", "backend"),
    [("rk4", "python"), ("dopri5", "python"), ("rodas3", "python"), ("rk4", "numba"), ("dopri5", "numba")],
)
def test_ball_impact_times_against_the_closed_form(tmp_path, solver, backend):
    """20 bounces (t < 6.6 s), dt 10 ms: every impact time to 1e-9 s, fixed or variable step,
    under both backends."""
    T = impact_times(20)
    d = _yaml(
        tmp_path,
        "ball",
        f"t_end: {T[-1] + 0.01:.6f}, dt: 0.01, solver: {solver}",
        "  ball: {type: _test_drop}\n",
    )
    res = simulate(d, backend=backend)
    assert res.status == "ok", res.message
    assert res.meta.get("backend", "python") == backend
    hits = _hits(res)
    assert len(hits) == 20
    assert np.max(np.abs(hits - T)) < 1e-9
    assert res.meta["solver_stats"]["events"] == 20
    # between impacts the flight is a parabola: h on the record grid against it
    t = res.t
    k = np.searchsorted(T, t, side="right")  # impacts before t
    v0 = math.sqrt(2 * G * H0)
    h_exact = np.where(
        k == 0,
        H0 - 0.5 * G * t**2,
        E ** np.maximum(k, 1) * v0 * (t - T[np.maximum(k - 1, 0)])
        - 0.5 * G * (t - T[np.maximum(k - 1, 0)]) ** 2,
    )
    assert np.max(np.abs(res.signals["ball.h"].ravel() - h_exact)) < 1e-9


def test_an_event_inside_the_first_step(tmp_path):
    """Dropped from 1 mm the ball lands at 14.3 ms, inside the first 20 ms step."""
    d = _yaml(
        tmp_path, "low", "t_end: 0.1, dt: 0.02", "  ball: {type: _test_drop, params: {h0: 0.001, e: 0.5}}\n"
    )
    res = simulate(d, backend="python")
    assert abs(_hits(res)[0] - math.sqrt(2 * 0.001 / G)) < 1e-12


def test_chattering_stops_clearly_and_keeps_the_records(tmp_path, capsys):
    """x' = -sign(x) from 1 reaches 0 at t = 1 and then switches at every event (sliding mode):
    the bound of events per step stops it there, naming the block, with the records before kept."""
    d = _yaml(
        tmp_path,
        "slide",
        "t_end: 2.0, dt: 0.01, max_events_per_step: 5",
        "  relay: {type: _test_sliding}\n",
    )
    res = simulate(d, backend="python")
    assert res.status == "failed" and "chattering" in res.message and "block relay" in res.message
    assert res.stop_block == "relay"
    assert abs(res.stop_time - 1.0) < 1e-9
    x = res.signals["relay.x"].ravel()
    kept = np.isfinite(x)
    assert kept.sum() >= 100  # every record before t = 1 s
    assert np.max(np.abs(x[:100] - (1.0 - res.t[:100]))) < 1e-12  # and they are the exact solution
    code = main([d, "--out", str(tmp_path / "out"), "-q", "--no-plots"])
    err = capsys.readouterr()
    assert code != 0 and "chattering" in (err.out + err.err)


def test_a_flight_shorter_than_a_substep_is_not_seen(tmp_path):
    """The documented limit: an event is seen by the sign at the substeps' ends, so a return to
    the same side inside one substep is missed; ``sim.max_step`` bounds that. A ball bouncing at
    e = 0.5 has flights of 2 e^k v0 / g, shorter and shorter: with steps of up to dt = 0.1 s the
    ball misses an impact early (and then falls through the floor), with max_step 1e-4 s it sees
    more of them; every impact either sees is a true one, at its true time."""
    coarse = _yaml(
        tmp_path,
        "coarse",
        "t_end: 1.4, dt: 0.1, solver: dopri5",
        "  ball: {type: _test_drop, params: {e: 0.5}}\n",
    )
    fine = _yaml(
        tmp_path,
        "fine",
        "t_end: 1.4, dt: 0.1, solver: dopri5, max_step: 1.0e-4",
        "  ball: {type: _test_drop, params: {e: 0.5}}\n",
    )
    a, b = simulate(coarse, backend="python"), simulate(fine, backend="python")
    T = impact_times(40, e=0.5)  # all before the Zeno time 1.3546 s
    counts = []
    for res in (a, b):
        counts.append(res.signals["ball.n"].ravel()[-1])
        assert counts[-1] == res.meta["solver_stats"]["events"]
        for hit in _hits(res):  # every impact it saw is a true one, at its true time
            assert np.min(np.abs(T - hit)) < 1e-9
    assert 0 < counts[0] < counts[1] < len(T)  # the coarse run misses more of the short flights


def test_dopri5_against_dop853_on_van_der_pol(tmp_path):
    """mu = 1 on [0, 20] s: rtol 1e-10 gives x within 1e-8 of DOP853 at rtol = atol = 1e-13."""
    d = _yaml(
        tmp_path,
        "vdp",
        "t_end: 20.0, dt: 0.1, solver: dopri5, rtol: 1.0e-10, atol: 1.0e-13",
        "  osc: {type: van_der_pol, params: {mu: 1.0, x0: 2.0}}\n",
    )
    res = simulate(d, backend="python")
    ref = vdp_reference(1.0, res.t, "DOP853", 1e-13)
    assert np.max(np.abs(res.signals["osc.x"].ravel() - ref.y[0])) < 1e-8
    st = res.meta["solver_stats"]
    assert st["steps"] > 200 and st["evaluations"] >= 6 * st["steps"]  # substeps inside dt, FSAL
    # the same run at rtol 1e-6 is an order of magnitude less accurate (error follows the tolerance)
    loose = simulate(d, sets={"sim.rtol": "1e-6", "sim.atol": "1e-9"}, backend="python")
    err_loose = np.max(np.abs(loose.signals["osc.x"].ravel() - ref.y[0]))
    assert 1e-8 < err_loose < 1e-4 and loose.meta["solver_stats"]["steps"] < st["steps"]


def test_rodas3_on_stiff_van_der_pol_against_radau(tmp_path):
    """mu = 1000 on [0, 3000] s (stiff): rodas3 at rtol 1e-8 within 1e-6 of Radau at rtol 1e-11,
    in far fewer steps than an explicit method's stability bound allows."""
    d = _yaml(
        tmp_path,
        "stiff",
        "t_end: 3000.0, dt: 1.0, solver: rodas3, rtol: 1.0e-8, atol: 1.0e-11",
        "  osc: {type: van_der_pol, params: {mu: 1000.0, x0: 2.0}}\n",
    )
    res = simulate(d, backend="python")
    ref = vdp_reference(1000.0, res.t, "Radau", 1e-11)
    assert np.max(np.abs(res.signals["osc.x"].ravel() - ref.y[0])) < 1e-6
    # an explicit pair needs |h lambda| < ~3.3 with lambda ~ -2 mu (x = 2): > 1.8e6 steps on [0, 3000]
    assert res.meta["solver_stats"]["steps"] < 1e5


def test_rodas3_is_l_stable_on_a_very_stiff_linear_plant(tmp_path):
    """x' = -1e6 (x - 1) from 0, exact 1 - exp(-1e6 t): one 1 s step (h lambda = -1e6) leaves
    the transient times the method's R(h lambda), which an L-stable method makes O(1 / |h lambda|)
    (the trapezoid rule, A-stable only, would leave it at ~ -1: x ~ 2); the second step squares it."""
    d = _yaml(
        tmp_path,
        "lin",
        "t_end: 2.0, dt: 1.0, solver: rodas3, rtol: 1.0e-6, atol: 1.0e-9",
        "  c: {type: constant, params: {value: 1.0}}\n  k: {type: gain, params: {k: 1.0e6}}\n"
        "  s: {type: sum, params: {signs: '+-'}}\n  x: {type: integrator}\n",
        "connections:\n  - {from: c.y, to: s.u1}\n  - {from: x.y, to: s.u2}\n  - {from: s.y, to: k.u}\n"
        "  - {from: k.y, to: x.u}\n",
    )
    res = simulate(d, backend="python")
    x = res.signals["x.y"].ravel()
    assert abs(x[1] - 1.0) < 10 / 1e6 and abs(x[2] - 1.0) < 1e-9
    assert res.meta["solver_stats"]["steps"] < 200


def test_step_size_underflow_names_the_block(tmp_path):
    """x' = x^2 from 1 blows up at t = 1: dopri5 shrinks its step to nothing there and says so."""
    d = _yaml(tmp_path, "blow", "t_end: 2.0, dt: 0.1, solver: dopri5", "  b: {type: _test_blowup}\n")
    res = simulate(d, backend="python")
    assert res.status in ("failed", "diverged")
    assert res.stop_block == "b" and "b" in res.message
    assert abs(res.stop_time - 1.0) < 1e-5  # the blow-up at t = 1 (to the solver's accuracy)
    t = res.t[np.isfinite(res.signals["b.x"].ravel())]
    x = res.signals["b.x"].ravel()[: len(t)]
    assert np.max(np.abs(x - 1 / (1 - t)) / (1 / (1 - t))) < 1e-5  # the kept rows are the exact solution


def test_a_scenario_of_a_batch_is_its_single_run_with_its_own_steps(tmp_path):
    """A sweep over e and mu: each variant equals its own run bit for bit (python: one float loop
    each), though their step sizes differ (mu = 5 needs more steps than mu = 1: with max_step
    above dt, the steps are the error control's alone)."""
    d = _yaml(
        tmp_path,
        "sweep",
        "t_end: 3.0, dt: 0.01, solver: dopri5, max_step: 0.5",
        "  ball: {type: _test_drop}\n  osc: {type: van_der_pol}\n",
        "sweep:\n  mode: zip\n  params:\n    ball.e: [0.5, 0.9]\n    osc.mu: [1.0, 5.0]\n",
    )
    res = simulate(d, backend="python")
    assert res.batch == 2
    steps = []
    for j, (e, mu) in enumerate([(0.5, 1.0), (0.9, 5.0)]):
        one = _yaml(
            tmp_path,
            f"one{j}",
            "t_end: 3.0, dt: 0.01, solver: dopri5, max_step: 0.5",
            f"  ball: {{type: _test_drop, params: {{e: {e}}}}}\n  osc: {{type: van_der_pol, params: {{mu: {mu}}}}}\n",
        )
        single = simulate(one, backend="python")
        steps.append(single.meta["solver_stats"]["steps"])
        for name in ("ball.h", "osc.x", "ball.t_hit"):
            assert np.array_equal(res.signals[name][:, j], single.signals[name].ravel())
    assert steps[1] > steps[0]
    assert res.meta["solver_stats"]["steps"] == sum(steps)


@pytest.mark.slow
def test_numba_gives_the_python_numbers_bit_for_bit(tmp_path):
    """dopri5 with events and rodas3, one scenario and a batch on 2 threads: numba equals python."""
    d = _yaml(
        tmp_path,
        "both",
        "t_end: 4.0, dt: 0.01, solver: dopri5",
        "  ball: {type: _test_drop}\n  osc: {type: van_der_pol, params: {mu: 3.0}}\n",
        "sweep:\n  params:\n    ball.e: [0.5, 0.7, 0.9]\n",
    )
    py = simulate(d, backend="python")
    nb = simulate(d, backend="numba", threads=2)
    nb1 = simulate(d, backend="numba", threads=1)
    assert py.meta["solver_stats"] == nb.meta["solver_stats"] == nb1.meta["solver_stats"]
    for name in py.signals:
        assert np.array_equal(py.signals[name], nb.signals[name], equal_nan=True), name
        assert np.array_equal(nb1.signals[name], nb.signals[name], equal_nan=True), name
    r = _yaml(
        tmp_path,
        "rodas",
        "t_end: 300.0, dt: 1.0, solver: rodas3, max_step: 50.0",
        "  osc: {type: van_der_pol, params: {mu: 1000.0}}\n",
    )
    a, b = simulate(r, backend="python"), simulate(r, backend="numba")
    assert (
        np.array_equal(a.signals["osc.x"], b.signals["osc.x"])
        and a.meta["solver_stats"] == b.meta["solver_stats"]
    )
    z = _yaml(
        tmp_path, "slide", "t_end: 2.0, dt: 0.01, max_events_per_step: 5", "  relay: {type: _test_sliding}\n"
    )
    a, b = simulate(z, backend="python"), simulate(z, backend="numba")
    assert a.status == b.status == "failed" and a.message == b.message and a.stop_time == b.stop_time
    assert np.array_equal(a.signals["relay.x"], b.signals["relay.x"], equal_nan=True)


def test_fixed_step_diagrams_without_events_take_the_plain_step(tmp_path):
    """No event and rk4: the loop has no substeps (the figures' numbers stay what they were)."""
    from runner.engine.emit import emit_source
    from runner.engine.plan import plan_system
    from runner.solvers import get_solver

    d = _yaml(tmp_path, "plain", "t_end: 1.0, dt: 0.01", "  osc: {type: van_der_pol}\n")
    s = load(d)
    text = emit_source(plan_system(s), s, get_solver("rk4")).text
    assert "while True" not in text and "SV" not in text
    s2 = load(d, sets={"sim.solver": "dopri5"})
    assert "while True" in emit_source(plan_system(s2), s2, get_solver("dopri5")).text


def test_the_summary_reports_the_solver_work(tmp_path, capsys):
    d = _yaml(tmp_path, "ball", "t_end: 1.5, dt: 0.01, solver: dopri5", "  ball: {type: _test_drop}\n")
    assert main([d, "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "steps taken" in out and "rejected" in out and "function evaluations" in out and "2 events" in out


def test_simultaneous_events_all_happen(tmp_path):
    """Two balls dropped from the same height land at the same instant: both resets happen at it,
    and each then follows its own closed form (e = 0.8 and e = 0.5)."""
    d = _yaml(
        tmp_path,
        "two",
        "t_end: 1.5, dt: 0.01, solver: dopri5",
        "  ball: {type: _test_drop}\n  other: {type: _test_drop, params: {e: 0.5}}\n",
    )
    res = simulate(d, backend="python")
    a, b = _hits(res, "ball"), _hits(res, "other")
    assert a[0] == b[0] and abs(a[0] - impact_times(1)[0]) < 1e-9
    assert np.max(np.abs(a - impact_times(len(a))[: len(a)])) < 1e-9
    assert np.max(np.abs(b - impact_times(len(b), e=0.5)[: len(b)])) < 1e-9
    assert res.meta["solver_stats"]["events"] == len(a) + len(b)


def test_linearize_refuses_a_block_with_events(tmp_path):
    from runner.errors import DiagramError
    from runner.linearize import linearize

    d = _yaml(
        tmp_path,
        "lin",
        "t_end: 1.0, dt: 0.01",
        "  c: {type: constant}\n  g: {type: gain}\n  ball: {type: _test_drop}\n",
        "connections:\n  - {from: c.y, to: g.u}\n",
    )
    with pytest.raises(DiagramError, match="declares events"):
        linearize(load(d), ["c.y"], ["g.y"])


@pytest.mark.parametrize(("solver", "rtol", "bound"), [("dopri5", 1e-6, 1e-5), ("rodas3", 1e-8, 2e-6)])
def test_steps_across_the_record_grid_fill_it_from_the_interpolant(tmp_path, solver, rtol, bound):
    """mu = 1, records every 0.02 s, max_step 5 s: the steps cross many grid points (fewer steps
    than records), and the records, filled from the step's interpolant (dopri5: its quartic
    continuous extension; rodas3: the cubic Hermite), agree with DOP853 at 1e-13."""
    d = _yaml(
        tmp_path,
        "dense",
        f"t_end: 20.0, dt: 0.02, solver: {solver}, rtol: {rtol}, atol: {rtol * 1e-3}, max_step: 5.0",
        "  osc: {type: van_der_pol, params: {mu: 1.0, x0: 2.0}}\n",
    )
    res = simulate(d, backend="python")
    ref = vdp_reference(1.0, res.t, "DOP853", 1e-13)
    assert np.max(np.abs(res.signals["osc.x"].ravel() - ref.y[0])) < bound
    if solver == "dopri5":
        assert res.meta["solver_stats"]["steps"] < len(res.t) - 1  # steps longer than dt


def test_a_sample_hit_is_a_step_boundary(tmp_path):
    """sin t through a zero-order hold (Ts = 0.1 s) into an integrator, dopri5 with max_step 10 s:
    the held input jumps at each hit, so every step ends on the grid and the integral is exact,
    x(t_k) = 0.1 * sum_j sin(0.1 j) at the hits (the integrand is constant between them)."""
    d = _yaml(
        tmp_path,
        "zoh",
        "t_end: 2.0, dt: 0.01, solver: dopri5, max_step: 10.0",
        "  src: {type: sine, params: {amplitude: 1.0, frequency_hz: 0.15915494309189535}}\n"
        "  hold: {type: zero_order_hold, params: {sample_time: 0.1}}\n  x: {type: integrator}\n",
        "connections:\n  - {from: src.y, to: hold.u}\n  - {from: hold.y, to: x.u}\n",
    )
    res = simulate(d, backend="python")
    x = res.signals["x.y"].ravel()
    hits = np.arange(0, 21) * 10  # rows of t = 0, 0.1, ..., 2.0
    exact = np.concatenate([[0.0], np.cumsum(0.1 * np.sin(0.1 * np.arange(20)))])
    assert np.max(np.abs(x[hits] - exact)) < 1e-12
    assert res.meta["solver_stats"]["steps"] >= 200  # no step crossed a grid point


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_a_terminal_event_stops_the_run_there(tmp_path, backend):
    """A body falling from 1 m stops the run at t = sqrt(2 / g), status "event", naming the
    block; the records before it are kept and are the free fall."""
    d = _yaml(tmp_path, "fall", "t_end: 2.0, dt: 0.01, solver: dopri5", "  body: {type: _test_fall}\n")
    res = simulate(d, backend=backend)
    t_hit = math.sqrt(2 * H0 / G)
    assert res.status == "event" and "terminal event ground of block body" in res.message
    assert res.stop_block == "body" and abs(res.stop_time - t_hit) < 1e-9
    h = res.signals["body.h"].ravel()
    kept = np.isfinite(h)
    assert kept.sum() == int(t_hit / 0.01)  # the rows before the step in which it fell (as any stop)
    assert np.max(np.abs(h[kept] - (H0 - 0.5 * G * res.t[kept] ** 2))) < 1e-12


def test_an_input_that_jumps_at_a_sample_hit_switches_at_the_hit(tmp_path):
    """A ramp 0 -> 1 over 1 s through a zero-order hold (Ts = 0.1 s) into a relay that switches on
    at 0.25: the held input jumps from 0.2 to 0.3 at the hit t = 0.3 s, so the event happens at
    the start of that step, exactly at t = 0.3 (the raw ramp would cross at 0.25)."""
    d = _yaml(
        tmp_path,
        "jump",
        "t_end: 1.0, dt: 0.01, solver: dopri5",
        "  r: {type: ramp, params: {slope: 1.0}}\n"
        "  hold: {type: zero_order_hold, params: {sample_time: 0.1}}\n"
        "  relay: {type: relay, params: {switch_on: 0.25, switch_off: -1.0, exact: true}}\n",
        "connections:\n  - {from: r.y, to: hold.u}\n  - {from: hold.y, to: relay.u}\n",
    )
    res = simulate(d, backend="python")
    assert res.meta["solver_stats"]["events"] == 1
    t_switch = res.signals["relay.t_switch"].ravel()
    assert t_switch[-1] == pytest.approx(0.3, abs=1e-12)  # the event's time: the hit itself
    y = res.signals["relay.y"].ravel()
    on = np.flatnonzero(y > 0.5)
    # a row holds the outputs at the start of its step, before that step's events: on from 0.31
    assert res.t[on[0]] == pytest.approx(0.31, abs=1e-12)
    assert np.all(y[on[0] :] == 1.0) and np.all(y[: on[0]] == 0.0)
