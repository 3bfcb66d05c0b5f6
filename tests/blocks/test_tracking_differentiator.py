"""tracking_differentiator: Han's discrete time-optimal TD and the paper's continuous sign law."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.api import simulate
from runner.block import EVERY_STEP
from runner.testing import as_batch, der, make, namespace, out, upd, x0


def run_fhan(step, r, h, h0=None, T=1.0):
    """Step response of the discrete TD: v1, v2 at t_k = k h (before the update at t_k)."""
    b = make("tracking_differentiator", r=r, h=h, h0=h0)
    p, x = namespace(b), x0(b)
    n = int(round(T / h))
    v1, v2 = np.empty(n), np.empty(n)
    for k in range(n):
        v1[k], v2[k] = out(b, k * h, x, (step,))
        x = b.update(k * h, x, (step,), p)
    return v1, v2


def settle_time(v, target, h, tol=1e-9):
    off = np.nonzero(np.abs(v - target) > tol)[0]
    return 0.0 if off.size == 0 else (off[-1] + 1) * h


@pytest.mark.parametrize(
    "step, r, h", [(1.0, 100.0, 1e-3), (0.25, 100.0, 1e-3), (-2.0, 50.0, 1e-3), (0.01, 400.0, 1e-3)]
)
def test_step_whole_number_of_steps_lands_exactly(step, r, h):
    # the continuous time-optimal move (accelerate at r, then brake at r) takes 2 sqrt(|step| / r);
    # these cases make that a whole number of steps
    v1, v2 = run_fhan(step, r, h)
    t_opt = 2.0 * math.sqrt(abs(step) / r)
    assert abs(round(t_opt / h) - t_opt / h) < 1e-9
    assert np.max(np.sign(step) * (v1 - step)) <= 1e-6  # no overshoot
    ts = settle_time(v1, step, h)
    assert t_opt - 2 * h <= ts <= t_opt + 3 * h  # no faster than the acceleration limit allows
    assert np.all(np.abs(v2[int(round(ts / h)) :]) < 1e-9)  # and stays at rest
    assert np.max(np.abs(np.diff(v2))) <= r * h * (1 + 1e-12)  # |v2 change| <= r h0 per step


def test_step_sweep_settles_within_bound():
    for r in (10.0, 100.0, 400.0):
        for h in (1e-3, 2e-3):
            for step in (-1.0, -0.37, 0.003, 0.2, 0.9):
                v1, v2 = run_fhan(step, r, h, T=2 * math.sqrt(abs(step) / r) + 0.05)
                t_opt = 2.0 * math.sqrt(abs(step) / r)
                d = r * h * h  # one step's travel at the last step's speed r h
                assert np.max(np.sign(step) * (v1 - step)) <= d
                assert settle_time(v1, step, h) <= t_opt + 3 * h
                assert np.max(np.abs(np.diff(v2))) <= r * h * (1 + 1e-12)


def test_filter_factor_h0_slows_and_bounds_the_acceleration():
    r, h, h0 = 100.0, 1e-3, 5e-3
    v1, v2 = run_fhan(1.0, r, h, h0=h0)
    assert np.max(v1 - 1.0) <= r * h0 * h0
    assert np.max(np.abs(np.diff(v2))) <= r * h * (1 + 1e-12)
    assert settle_time(v1, 1.0, h) > settle_time(run_fhan(1.0, r, h)[0], 1.0, h)


def test_sign_form_chatters():
    r, dt, step = 100.0, 1e-3, 1.0
    b = make("tracking_differentiator", r=r, form="sign")
    p, x = namespace(b), list(x0(b))
    v2 = []
    for k in range(1000):  # explicit Euler over the block's own derivatives
        d = b.derivatives(k * dt, tuple(x), (step,), p)
        x = [xi + dt * di for xi, di in zip(x, d)]
        v2.append(x[1])
    tail = np.array(v2[400:])  # well after the ideal 0.2 s arrival
    flips = np.diff(np.sign(tail)) != 0
    assert np.count_nonzero(flips) >= 50  # a limit cycle: v2 keeps switching sign ...
    assert np.count_nonzero(flips[-100:]) >= 10  # ... without decaying ...
    assert np.max(np.abs(tail[-100:])) >= r * dt  # ... by a step of acceleration or more
    _, v2_fhan = run_fhan(step, r, dt)
    assert np.all(np.abs(v2_fhan[400:]) < 1e-9)  # while fhan is at rest


def test_declaration_follows_form():
    b = make("tracking_differentiator")
    assert b.discrete_states == ("v1", "v2") and b.states == () and b.sample_time == EVERY_STEP
    assert namespace(b, dt=2e-4).h == 2e-4 and namespace(b, dt=2e-4).h0 == 2e-4
    b = make("tracking_differentiator", h=1e-3)
    assert b.sample_time == 1e-3 and namespace(b, dt=2e-4).h == 1e-3
    b = make("tracking_differentiator", form="sign")
    assert b.states == ("v1", "v2") and b.discrete_states == () and b.sample_time is None


def test_hand_computed_update():
    # far from the target fhan is bang-bang: fhan = -r sign(v1 - v0 + h0 v2 + ...)
    b = make("tracking_differentiator", r=10.0, h=0.01)
    assert upd(b, 0.0, (0.0, 0.0), (1.0,)) == pytest.approx((0.0, 0.1))
    assert upd(b, 0.0, (0.0, 0.5), (-1.0,)) == pytest.approx((0.005, 0.4))
    # sign form: v2' = -r sign(v1 - v0 + v2 |v2| / (2 r))
    s = make("tracking_differentiator", r=10.0, form="sign")
    assert der(s, 0.0, (0.0, 2.0), (0.1,)) == pytest.approx((2.0, -10.0))  # 0 - 0.1 + 4/20 > 0
    assert der(s, 0.0, (0.0, 1.0), (0.1,)) == pytest.approx((1.0, 10.0))  # 0 - 0.1 + 1/20 < 0


def test_no_feedthrough():
    for form in ("fhan", "sign"):
        b = make("tracking_differentiator", form=form)
        assert b.feedthrough_of("v1") == frozenset() and b.feedthrough_of("v2") == frozenset()
        x = (0.3, -0.2)
        assert out(b, 0.0, x, (1.0,)) == out(b, 0.0, x, (-7.0,)) == (0.3, -0.2)


def test_floats_and_batch_agree():
    rng = np.random.default_rng(0)
    v1, v2, v0 = rng.normal(size=(3, 5)) * [[1.0], [3.0], [1.0]]
    v0[0] = v1[0] + 1e-5  # one point inside fhan's linear zone
    for form, call in (("fhan", upd), ("sign", der)):
        b = make("tracking_differentiator", form=form, r=20.0, h=1e-2)
        yb = call(b, 0.0, (v1, v2), (v0,))
        for i in range(5):
            yf = call(b, 0.0, (float(v1[i]), float(v2[i])), (float(v0[i]),))
            assert all(type(v) is float for v in yf)
            assert np.allclose([yb[0][i], yb[1][i]], yf, rtol=1e-14, atol=1e-15)
        ob = out(b, 0.0, as_batch((0.1, 0.2), 4), as_batch((1.0,), 4))
        assert [np.shape(v) for v in ob] == [(4,), (4,)]


@pytest.mark.parametrize(
    "bad", [{"r": 0.0}, {"r": -1.0}, {"h": 0.0}, {"h0": -1e-3}, {"form": "tanh"}, {"gain": 1.0}]
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("tracking_differentiator", **bad)


def test_in_a_diagram_with_its_own_step():
    # h = 1 ms inside a 0.2 ms run: v1 changes only at the TD's hits and follows the step in the
    # time-optimal 2 sqrt(step / r)
    res = simulate(
        {
            "name": "td_step",
            "sim": {"t_end": 1.0, "dt": 2e-4},
            "blocks": {
                "ref": {"type": "step", "params": {"t0": 0.1, "before": 0.0, "after": 0.5}},
                "td": {"type": "tracking_differentiator", "params": {"r": 50.0, "h": 1e-3}},
            },
            "connections": [{"from": "ref.y", "to": "td.v0"}],
        }
    )
    assert res.ok, res.message
    v1 = res["td.v1"][:, 0]
    assert np.all((np.nonzero(np.diff(v1))[0] + 1) % 5 == 0)
    t_opt = 2 * math.sqrt(0.5 / 50.0)
    done = res.t >= 0.1 + t_opt + 4e-3  # + 3 h0 + one hold period
    assert np.all(np.abs(v1[done] - 0.5) < 1e-9) and np.abs(v1[res.t < 0.1 + t_opt - 2e-3] - 0.5).min() > 1e-6
    assert np.max(v1) <= 0.5 + 50.0 * 1e-6  # overshoot within one step's travel r h^2
