"""bouncing_ball and relay with exact: true: the event blocks against closed forms.

The ball's impact times follow from free fall by hand (t1 = sqrt(2 h0 / g), then each flight
lasts 2 e^k v1 / g); the thermostat's switching times from the exponential relaxation of a
first-order room between switches (tau ln of a temperature ratio); a relay on a sine switches
where the sine crosses its thresholds (asin). None of these numbers comes from the blocks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from runner.api import load, simulate
from runner.errors import DiagramError

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"
G, H0 = 9.81, 1.0


def ball_diagram(e=0.8, v_rest=0.0, t_end=4.02, dt=0.005, solver="rk4", sweep=None):
    d = {
        "name": "ball",
        "sim": {"t_end": t_end, "dt": dt, "solver": solver},
        "blocks": {"b": {"type": "bouncing_ball", "params": {"g": G, "e": e, "h0": H0, "v_rest": v_rest}}},
    }
    if sweep:
        d["sweep"] = sweep
    return d


def impact_times(e, n, g=G, h0=H0):
    """The first n impacts of a ball dropped from h0 at rest: t1 = sqrt(2 h0 / g), each flight
    after impact k (k = 1, 2, ...) lasts 2 e^k v1 / g with v1 = sqrt(2 g h0)."""
    v1 = math.sqrt(2.0 * g * h0)
    t = [math.sqrt(2.0 * h0 / g)]
    for k in range(1, n):
        t.append(t[-1] + 2.0 * e**k * v1 / g)
    return np.array(t)


def height(tt, e, times, g=G, h0=H0):
    """h(t) of the same ball, piece by piece between the impacts ``times``."""
    v1 = math.sqrt(2.0 * g * h0)
    out = np.empty_like(tt)
    for j, t in enumerate(tt):
        k = int(np.searchsorted(times, t, side="right"))  # impacts up to t
        if k == 0:
            out[j] = h0 - 0.5 * g * t * t
        else:
            s, v = t - times[k - 1], e**k * v1
            out[j] = v * s - 0.5 * g * s * s
    return out


def recorded_impacts(res, col=0, until=None):
    """The t_impact held at the first sample after each new bounce count (up to ``until``)."""
    b, ti = res["b.bounces"][:, col], res["b.t_impact"][:, col]
    new = np.flatnonzero(np.diff(b) > 0) + 1
    if until is not None:
        new = new[res.t[new] <= until]
    assert np.all(np.diff(b)[new - 1] == 1.0), "two impacts inside one step"
    return ti[new]


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_ball_impact_times_match_the_closed_form_over_20_bounces(solver):
    res = simulate(ball_diagram(solver=solver), backend="python")
    assert res.status == "ok", res.message
    want = impact_times(0.8, 20)
    got = recorded_impacts(res)
    assert len(got) == 20 and np.max(np.abs(got - want)) < 1e-9
    # free fall is a quadratic: both solvers are exact on it, so h on the grid is the closed form
    assert np.max(np.abs(res["b.h"][:, 0] - height(res.t, 0.8, want))) < 1e-9
    assert res.meta["solver_stats"]["events"] == 20


def test_ball_sweep_over_e_gives_each_variant_its_single_run():
    es = [0.7, 0.8, 0.9]
    swept = simulate(ball_diagram(t_end=2.0, sweep={"mode": "grid", "params": {"b.e": es}}), backend="python")
    assert swept.status == "ok", swept.message
    for i, e in enumerate(es):
        single = simulate(ball_diagram(e=e, t_end=2.0), backend="python")
        for name in ("h", "v", "bounces", "t_impact"):
            np.testing.assert_array_equal(swept[f"b.{name}"][:, i], single[f"b.{name}"][:, 0], err_msg=name)
        got = recorded_impacts(swept, i)
        assert np.max(np.abs(got - impact_times(e, len(got)))) < 1e-9


def test_ball_without_rest_stops_as_chattering_and_keeps_the_records_before():
    """The impacts pile up before T = t1 + 2 e v1 / (g (1 - e)) (Zeno): a clear stop, not a hang."""
    res = simulate(ball_diagram(t_end=5.0, dt=0.01), backend="python")
    e, v1 = 0.8, math.sqrt(2 * G * H0)
    zeno = math.sqrt(2 * H0 / G) + 2 * e * v1 / (G * (1 - e))
    assert res.status == "failed" and "chattering" in res.message and "block b" in res.message
    assert res.stop_block == "b" and res.stop_time == pytest.approx(zeno, abs=0.01)
    assert zeno - 0.02 < res.t[-1] < zeno and np.all(np.isfinite(res["b.h"]))  # the rows before it
    got = recorded_impacts(res, until=zeno - 0.06)  # impacts still more than a step apart
    n = len(got)
    assert n >= 18 and np.max(np.abs(got - impact_times(e, n))) < 1e-9


def test_the_bouncing_ball_example_comes_to_rest_where_the_closed_form_says():
    res = simulate(EXAMPLES / "bouncing_ball.yaml", backend="python")
    assert res.status == "ok" and res.t[-1] == pytest.approx(5.0), res.message
    p = load(EXAMPLES / "bouncing_ball.yaml").block_params["ball"][0]
    v1 = math.sqrt(2 * p.g * p.h0)
    n = next(k for k in range(1, 100) if p.e ** (k - 1) * v1 < p.v_rest)  # the impact too slow to bounce
    want = impact_times(p.e, n, p.g, p.h0)
    b = res["ball.bounces"][:, 0]
    new = np.flatnonzero(np.diff(b) > 0) + 1
    assert np.max(np.abs(res["ball.t_impact"][new, 0] - want)) < 1e-9 and b[-1] == n
    rest = res.t > want[-1]
    assert np.all(res["ball.resting"][rest, 0] == 1.0) and np.all(res["ball.resting"][~rest, 0] == 0.0)
    assert np.all(res["ball.h"][rest, 0] == 0.0) and np.all(res["ball.v"][rest, 0] == 0.0)


@pytest.mark.parametrize(
    ("params", "words"),
    [
        ({"e": 0.0}, "greater than 0"),
        ({"e": 1.5}, "less than or equal to 1"),
        ({"h0": 0.0}, "greater than 0"),
    ],
)
def test_bad_ball_parameters_are_refused(params, words):
    d = ball_diagram()
    d["blocks"]["b"]["params"].update(params)
    with pytest.raises(DiagramError, match=words):
        load(d)


# -- the relay with exact switching ---------------------------------------------------------------
TAU, P, AMB, SET, BAND, X0 = 600.0, 25.0, 10.0, 20.0, 0.5, 15.0  # the example's numbers (its header)


def thermostat_switches(n):
    """Switching times of x' = (P u - (x - AMB)) / TAU between SET - BAND and SET + BAND, from
    x(0) = X0 (on at t = 0+): each segment relaxes towards AMB + P u exponentially."""
    t, x, on, out = 0.0, X0, True, [0.0]
    while len(out) < n:
        target = AMB + P if on else AMB
        end = SET + BAND if on else SET - BAND
        t += TAU * math.log((target - x) / (target - end))
        x, on = end, not on
        out.append(t)
    return np.array(out)


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_thermostat_switching_times_match_the_exponential_closed_form(solver):
    res = simulate(EXAMPLES / "thermostat_exact.yaml", sets={"sim.solver": solver}, backend="python")
    assert res.status == "ok", res.message
    system = load(EXAMPLES / "thermostat_exact.yaml")
    assert system.block_params["rate"][0].k == pytest.approx(1.0 / TAU, rel=1e-15)  # the header's numbers
    n = int(res["heater.switches"][-1, 0])
    want = thermostat_switches(n)
    s, ts = res["heater.switches"][:, 0], res["heater.t_switch"][:, 0]
    new = np.flatnonzero(np.diff(s) > 0) + 1
    assert np.all(np.diff(s)[new - 1] == 1.0) and len(new) == n == 22
    assert want[0] == 0.0 and 0.0 < ts[new[0]] <= 1e-11  # u(0) is beyond switch_on: on at t = 0+
    assert np.max(np.abs(ts[new] - want)) < 1e-9
    # the room between switches: the exponential from the exact switching times
    x = res["room.y"][:, 0]
    for k, t in enumerate(res.t):
        j = int(np.searchsorted(want, t, side="left")) - 1  # the last switch before t
        x_start = X0 if j <= 0 else (SET + BAND if j % 2 == 1 else SET - BAND)
        t_start = 0.0 if j <= 0 else want[j]
        if t == 0.0:
            continue
        on = j % 2 == 0
        target = AMB + P if on else AMB
        assert abs(x[k] - (target + (x_start - target) * math.exp(-(t - t_start) / TAU))) < 1e-9
    heater = res["heater.y"][:, 0]
    assert heater[0] == 0.0 and np.all(
        heater[1:] == np.where(res["heater.switches"][1:, 0] % 2 == 1, 1.0, 0.0)
    )


def relay_on_sine(exact=True, sweep=None, t_end=2.0):
    d = {
        "name": "relay_sine",
        "sim": {"t_end": t_end, "dt": 0.01, "solver": "rk4"},
        "blocks": {
            "s": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 1.0}},
            "r": {"type": "relay", "params": {"switch_on": 0.5, "switch_off": -0.25, "exact": exact}},
        },
        "connections": [{"from": "s.y", "to": "r.u"}],
    }
    if sweep:
        d["sweep"] = sweep
    return d


def sine_switches(on, off, t_end):
    """sin(2 pi t) rises through ``on`` at asin(on) / 2 pi (+ k) and falls through ``off`` at
    (pi - asin(off)) / 2 pi (+ k): the relay's switching times, alternating from off."""
    ups = [(math.asin(on) / (2 * math.pi)) + k for k in range(int(t_end) + 1)]
    downs = [(math.pi - math.asin(off)) / (2 * math.pi) + k for k in range(int(t_end) + 1)]
    return np.array(sorted(t for t in ups + downs if t <= t_end))


def test_relay_on_a_sine_switches_at_the_crossings():
    """No continuous state at all: the events are on the input alone."""
    res = simulate(relay_on_sine(), backend="python")
    assert res.status == "ok", res.message
    want = sine_switches(0.5, -0.25, 2.0)
    s, ts = res["r.switches"][:, 0], res["r.t_switch"][:, 0]
    new = np.flatnonzero(np.diff(s) > 0) + 1
    assert len(new) == len(want) == 4 and np.max(np.abs(ts[new] - want)) < 1e-9
    # the default relay switches at the first step boundary at or after each crossing
    late = simulate(relay_on_sine(exact=False), backend="python")["r.y"][:, 0]
    edges = res.t[np.flatnonzero(np.diff(late) != 0) + 1]
    assert np.all((edges >= want - 1e-12) & (edges < want + 0.01))


def test_relay_sweep_over_switch_on_gives_each_variant_its_single_run():
    ons = [0.3, 0.5, 0.8]
    swept = simulate(relay_on_sine(sweep={"mode": "grid", "params": {"r.switch_on": ons}}), backend="python")
    for i, on in enumerate(ons):
        d = relay_on_sine()
        d["blocks"]["r"]["params"]["switch_on"] = on
        single = simulate(d, backend="python")
        for name in ("y", "switches", "t_switch"):
            np.testing.assert_array_equal(swept[f"r.{name}"][:, i], single[f"r.{name}"][:, 0], err_msg=name)
        new = np.flatnonzero(np.diff(single["r.switches"][:, 0]) > 0) + 1
        want = sine_switches(on, -0.25, 2.0)
        assert np.max(np.abs(single["r.t_switch"][new, 0] - want)) < 1e-9


def test_exact_relay_declares_events_and_reads_no_input_directly():
    system = load(relay_on_sine())
    r = system.blocks["r"]
    assert [e.name for e in r.events] == ["off", "on"] and r.sample_time is None and r.modes
    assert r.feedthrough == {} and r.output_names() == ("y", "switches", "t_switch")
    default = load(relay_on_sine(exact=False)).blocks["r"]
    assert not default.events and default.sample_time == 0.0 and default.output_names() == ("y",)
