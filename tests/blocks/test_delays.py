"""transport_delay and variable_delay against answers computed apart from the blocks: the recorded
input shifted by whole steps (bit for bit), np.interp of the recorded input history, the closed form
of x' = -a x(t - tau) by the method of steps and a hand loop of its discrete scheme; both backends
on one diagram of all four blocks of this branch; batches against their single runs; the shipped
example (a dead-time process under a discrete PI controller) against its exact discretisation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from runner.api import simulate
from runner.errors import DiagramError
from runner.testing import make, namespace, out, upd, x0

DT = 1e-3
EXAMPLE = Path(__file__).resolve().parents[2] / "diagrams" / "examples" / "delay_loop.yaml"


def _sources(t_end: float = 0.4) -> tuple[dict, list]:
    """A sine (src.y) and a random signal held over 5 steps (noise.y: white noise through a hold)."""
    blocks = {
        "src": {"type": "sine", "params": {"amplitude": 1.3, "frequency_hz": 2.3, "phase": 0.4}},
        "zero": {"type": "constant", "params": {"value": 0.0}},
        "acc": {"type": "accelerometer", "params": {"std": 1.0, "seed": 7}},
        "noise": {"type": "zero_order_hold", "params": {"sample_time": 0.005}},
    }
    conns = [{"from": "zero.y", "to": "acc.a"}, {"from": "acc.m", "to": "noise.u"}]
    return blocks, conns


def _diagram(blocks: dict, conns: list, t_end: float = 0.4, **extra) -> dict:
    return {
        "name": "delays",
        "sim": {"t_end": t_end, "dt": DT, "solver": "rk4", "seed": 1},
        "blocks": blocks,
        "connections": conns,
        **extra,
    }


def _delayed(u: np.ndarray, t: np.ndarray, tau, initial: float) -> np.ndarray:
    """u(t - tau) by linear interpolation of the recorded samples, ``initial`` where t - tau < 0."""
    tau = np.broadcast_to(tau, t.shape)
    return np.where(t - tau < 0.0, initial, np.interp(t - tau, t, u))


# -- transport_delay -------------------------------------------------------------------------------
def test_whole_step_delay_is_the_input_shifted_exactly():
    blocks, conns = _sources()
    blocks["d_sine"] = {"type": "transport_delay", "params": {"tau": 0.025, "initial_output": 0.7}}
    blocks["d_noise"] = {"type": "transport_delay", "params": {"tau": 0.013, "max_delay": 0.013}}
    conns += [{"from": "src.y", "to": "d_sine.u"}, {"from": "noise.y", "to": "d_noise.u"}]
    res = simulate(_diagram(blocks, conns))
    assert res.status == "ok", res.message
    t = res.t
    for name, src, d, initial in (("d_sine", "src.y", 25, 0.7), ("d_noise", "noise.y", 13, 0.0)):
        u, y = res[src][:, 0], res[f"{name}.y"][:, 0]
        np.testing.assert_array_equal(y[d:], u[:-d])  # y_k = u_{k-d}, bit for bit
        np.testing.assert_array_equal(y[:d], initial)  # t < tau
    # the sine delayed, against its closed form
    y = res["d_sine.y"][25:, 0]
    exact = 1.3 * np.sin(2 * math.pi * 2.3 * (t[25:] - 0.025) + 0.4)
    assert np.max(np.abs(y - exact)) < 1e-12
    assert np.ptp(res["noise.y"][:, 0]) > 2.0  # the random signal is one (white noise, std 1)


def test_fractional_delay_interpolates_the_input_history():
    blocks, conns = _sources()
    tau = 0.0173  # 17.3 steps
    blocks["d_sine"] = {"type": "transport_delay", "params": {"tau": tau, "initial_output": -0.4}}
    blocks["d_noise"] = {"type": "transport_delay", "params": {"tau": tau, "max_delay": 0.05}}
    conns += [{"from": "src.y", "to": "d_sine.u"}, {"from": "noise.y", "to": "d_noise.u"}]
    res = simulate(_diagram(blocks, conns))
    t = res.t
    for name, src, initial in (("d_sine", "src.y", -0.4), ("d_noise", "noise.y", 0.0)):
        u, y = res[src][:, 0], res[f"{name}.y"][:, 0]
        np.testing.assert_allclose(y, _delayed(u, t, tau, initial), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(y[:18], initial)  # t_k < tau for k <= 17
    # between the jumps of the held signal the interpolation mixes 0.3 of the older sample
    u, y = res["noise.y"][:, 0], res["d_noise.y"][:, 0]
    k = np.arange(18, len(t))
    np.testing.assert_allclose(y[k], 0.7 * u[k - 17] + 0.3 * u[k - 18], rtol=0, atol=1e-12)


def test_delayed_negative_feedback_follows_the_method_of_steps():
    """x' = -a x(t - tau), x = 1 for t <= 0: x = 1 - a t on [0, tau], then
    x = 1 - a t + a^2 (t - tau)^2 / 2 on [tau, 2 tau]."""
    a, tau = 2.0, 0.2

    def run(dt):
        d = {
            "name": "dde",
            "sim": {"t_end": 2 * tau, "dt": dt, "solver": "rk4", "seed": 1},
            "blocks": {
                "x": {"type": "integrator", "params": {"x0": 1.0}},
                "lag": {"type": "transport_delay", "params": {"tau": tau, "initial_output": 1.0}},
                "k": {"type": "gain", "params": {"k": -a}},
            },
            "connections": [
                {"from": "x.y", "to": "lag.u"},
                {"from": "lag.y", "to": "k.u"},
                {"from": "k.y", "to": "x.u"},
            ],
        }
        res = simulate(d)
        assert res.status == "ok", res.message
        return res.t, res["x.y"][:, 0]

    t, x = run(DT)
    # the discrete scheme the block makes of it: the delayed value held over each step
    d = round(tau / DT)
    hand = np.empty(len(t))
    hand[0] = 1.0
    for k in range(len(t) - 1):
        hand[k + 1] = hand[k] - a * DT * (hand[k - d] if k >= d else 1.0)
    np.testing.assert_allclose(x, hand, rtol=0, atol=1e-12)

    def exact(t):
        return np.where(t <= tau, 1.0 - a * t, 1.0 - a * t + a**2 * (t - tau) ** 2 / 2)

    first = t <= tau + 1e-12
    assert np.max(np.abs(x[first] - exact(t[first]))) < 1e-12  # a constant delayed value: exact
    # on [tau, 2 tau] the step integrates the delayed value held at the step's start: a left
    # Riemann sum of the decreasing 1 - a (t - tau), which makes x smaller by a^2 dt (t - tau) / 2
    # (sum_j dt (1 - a j dt) over m steps is the integral plus a dt^2 m / 2): first order in dt
    err = x - exact(t)
    np.testing.assert_allclose(err[~first], -(a**2) * DT * (t[~first] - tau) / 2, rtol=1e-6, atol=1e-12)
    t2, x2 = run(DT / 2)
    assert abs(x2[-1] - exact(t2[-1])) == pytest.approx(abs(err[-1]) / 2, rel=1e-6)


# -- variable_delay --------------------------------------------------------------------------------
def test_variable_delay_follows_a_time_varying_delay():
    blocks, conns = _sources(0.6)
    blocks["lag"] = {"type": "sine", "params": {"amplitude": 0.02, "frequency_hz": 1.7, "offset": 0.05}}
    blocks["vd_sine"] = {"type": "variable_delay", "params": {"max_delay": 0.1, "initial_output": 0.25}}
    blocks["vd_noise"] = {"type": "variable_delay", "params": {"max_delay": 0.1}}
    conns += [
        {"from": "src.y", "to": "vd_sine.u"},
        {"from": "lag.y", "to": "vd_sine.tau"},
        {"from": "noise.y", "to": "vd_noise.u"},
        {"from": "lag.y", "to": "vd_noise.tau"},
    ]
    res = simulate(_diagram(blocks, conns, t_end=0.6))
    t, tau = res.t, res["lag.y"][:, 0]
    assert np.ptp(tau) > 0.039
    for name, src, initial in (("vd_sine", "src.y", 0.25), ("vd_noise", "noise.y", 0.0)):
        u, y = res[src][:, 0], res[f"{name}.y"][:, 0]
        np.testing.assert_allclose(y, _delayed(u, t, tau, initial), rtol=0, atol=1e-12)
    assert np.all(res["vd_sine.y"][: int(0.03 / DT), 0] == 0.25)  # tau >= 0.03 there: t - tau < 0


def test_variable_delay_clamps_tau_to_one_step_and_max_delay():
    blocks, conns = _sources(0.5)
    # tau from -0.02 to 0.08 s, clamped to [dt, 0.06]
    blocks["lag"] = {"type": "sine", "params": {"amplitude": 0.05, "frequency_hz": 3.0, "offset": 0.03}}
    blocks["vd"] = {"type": "variable_delay", "params": {"max_delay": 0.06}}
    conns += [{"from": "src.y", "to": "vd.u"}, {"from": "lag.y", "to": "vd.tau"}]
    res = simulate(_diagram(blocks, conns, t_end=0.5))
    t, tau, u, y = res.t, res["lag.y"][:, 0], res["src.y"][:, 0], res["vd.y"][:, 0]
    assert tau.min() < 0.0 and tau.max() > 0.06
    np.testing.assert_allclose(y, _delayed(u, t, np.clip(tau, DT, 0.06), 0.0), rtol=0, atol=1e-12)
    low = (tau < DT) & (t > 0.1)
    assert low.any()
    k = np.nonzero(low)[0]
    np.testing.assert_array_equal(y[k], u[k - 1])  # one step: the previous sample


# -- batches and backends ----------------------------------------------------------------------------
def test_a_sweep_over_tau_runs_as_one_batch_and_each_variant_is_its_single_run():
    """12 variants as arrays: tau, initial_output and the offset of variable_delay's tau(t) swept."""
    blocks, conns = _sources()
    blocks["d"] = {"type": "transport_delay", "params": {"tau": 0.01, "max_delay": 0.05}}
    blocks["lag"] = {"type": "sine", "params": {"amplitude": 0.015, "frequency_hz": 2.1, "offset": 0.02}}
    blocks["vd"] = {"type": "variable_delay", "params": {"max_delay": 0.08, "initial_output": 0.1}}
    conns += [
        {"from": "noise.y", "to": "d.u"},
        {"from": "noise.y", "to": "vd.u"},
        {"from": "lag.y", "to": "vd.tau"},
    ]
    grid = {"d.tau": [0.01, 0.0173, 0.05], "d.initial_output": [0.0, 0.5], "lag.offset": [0.02, 0.045]}
    batch = simulate(_diagram(blocks, conns, sweep={"mode": "grid", "params": grid}), scalar=False)
    assert batch.status == "ok" and batch.meta["batch_path"] == "vector" and len(batch.variants) == 12
    u = batch["noise.y"][:, 0]
    for i, v in enumerate(batch.variants):
        single = simulate(_diagram(blocks, conns), sets=dict(v))
        for sig in ("d.y", "vd.y"):
            np.testing.assert_array_equal(batch[sig][:, i], single[sig][:, 0], err_msg=sig)
        want = _delayed(u, batch.t, v["d.tau"], v["d.initial_output"])
        np.testing.assert_allclose(batch["d.y"][:, i], want, rtol=0, atol=1e-12)
        want = _delayed(u, batch.t, batch["lag.y"][:, i], 0.1)
        np.testing.assert_allclose(batch["vd.y"][:, i], want, rtol=0, atol=1e-12)


def _all_blocks(t_end: float = 0.5) -> dict:
    """transport_delay, variable_delay, discrete_transfer_function and discrete_state_space,
    driven by sines only (few blocks: a short compilation)."""
    blocks, conns = {"src": _sources(t_end)[0]["src"]}, []
    blocks.update(
        {
            "lag": {"type": "sine", "params": {"amplitude": 0.02, "frequency_hz": 1.0, "offset": 0.05}},
            "td": {
                "type": "transport_delay",
                "params": {"tau": 0.0123, "max_delay": 0.1, "initial_output": 0.3},
            },
            "vd": {"type": "variable_delay", "params": {"max_delay": 0.1, "initial_output": -0.2}},
            "tf": {
                "type": "discrete_transfer_function",
                "params": {"num": [0.5, 0.1, 0.0], "den": [1.0, -0.6, 0.08], "sample_time": 0.01},
            },
            "ss": {
                "type": "discrete_state_space",
                "params": {
                    "A": [[0.9, 0.1], [0.0, 0.8]],
                    "B": [[0.0], [0.2]],
                    "C": [[1.0, 0.0], [0.0, 1.0]],
                    "D": [[0.0], [0.5]],
                    "sample_time": 0.005,
                    "x0": [0.1, -0.1],
                },
            },
        }
    )
    conns += [
        {"from": "src.y", "to": "td.u"},
        {"from": "src.y", "to": "vd.u"},
        {"from": "lag.y", "to": "vd.tau"},
        {"from": "td.y", "to": "tf.u"},
        {"from": "vd.y", "to": "ss.u"},
    ]
    sweep = {"mode": "grid", "params": {"td.tau": [0.0123, 0.03], "vd.initial_output": [-0.2, 0.4]}}
    return _diagram(blocks, conns, t_end=t_end, sweep=sweep)


def test_every_block_of_this_module_gives_the_same_numbers_under_numba():
    """One diagram (one compilation) with the four blocks of blocks/delays.py and blocks/discrete.py."""
    from scipy import signal

    d = _all_blocks()
    py = simulate(d, backend="python")
    nb = simulate(d, backend="numba")
    assert py.status == nb.status == "ok", (py.message, nb.message)
    for name, a in py.signals.items():
        np.testing.assert_allclose(nb[name], a, rtol=0, atol=1e-12, err_msg=name)
    # and the numbers are the right ones (per variant, from the recorded inputs)
    t = py.t
    for i, v in enumerate(py.variants):
        u = py["src.y"][:, i]
        np.testing.assert_allclose(nb["td.y"][:, i], _delayed(u, t, v["td.tau"], 0.3), rtol=0, atol=1e-12)
        want = _delayed(u, t, py["lag.y"][:, i], v["vd.initial_output"])
        np.testing.assert_allclose(nb["vd.y"][:, i], want, rtol=0, atol=1e-12)
        _, y_tf = signal.dlsim(([0.5, 0.1, 0.0], [1.0, -0.6, 0.08], 0.01), nb["td.y"][::10, i])
        np.testing.assert_allclose(nb["tf.y"][:, i], np.repeat(y_tf[:, 0], 10)[: len(t)], rtol=0, atol=1e-12)


# -- parameters --------------------------------------------------------------------------------------
def test_bad_parameters_are_refused_clearly():
    with pytest.raises(ValidationError, match="must not exceed max_delay"):
        make("transport_delay", tau=2.0, max_delay=1.0)
    with pytest.raises(ValidationError):
        make("transport_delay", tau=0.0)
    blocks, conns = _sources()
    blocks["d"] = {"type": "transport_delay", "params": {"tau": 0.0004}}
    conns.append({"from": "src.y", "to": "d.u"})
    with pytest.raises(DiagramError, match=r"tau = 0.0004 s is shorter than one step dt = 0.001 s"):
        simulate(_diagram(blocks, conns))
    blocks["d"] = {"type": "variable_delay", "params": {"max_delay": 0.0005}}
    conns += [{"from": "src.y", "to": "d.tau"}]
    with pytest.raises(DiagramError, match="max_delay = 0.0005 s is shorter than one step"):
        simulate(_diagram(blocks, conns))


def test_the_update_writes_one_slot_that_no_output_reads():
    """The in-place write (module docstring): an output after the update equals the one before."""
    b = make("transport_delay", tau=0.0035, max_delay=0.005)
    p = namespace(b, DT)
    assert p.n == 8 and (p.d, p.f) == (3.0, pytest.approx(0.5))
    (buf,) = x0(b, DT)
    rng = np.random.default_rng(0)
    for k in range(40):
        t = k * DT
        y_before = out(b, t, (buf,), (0.0,), p=p)
        (new,) = upd(b, t, (buf,), (float(rng.normal()),), p=p)
        assert new is buf and out(b, t, (buf,), (0.0,), p=p) == y_before
    assert b.feedthrough_of("y") == frozenset()
    assert make("variable_delay").feedthrough_of("y") == frozenset({"tau"})


# -- the shipped example -------------------------------------------------------------------------------
def test_delay_loop_example_matches_its_exact_discretisation():
    """Plant K / (T s + 1) after a dead time L, PI controller u[k] = u[k-1] + kp (e[k] - e[k-1]) + ki Ts e[k]
    sampled every Ts: with L a whole number m of periods, the plant sees the controller's output
    of m periods before, held, and y(t) between hits is an exponential towards K v."""
    res = simulate(EXAMPLE)
    assert res.status == "ok", res.message
    t, y, u, v = res.t, res["plant.y"][:, 0], res["pi.y"][:, 0], res["dead_time.y"][:, 0]
    K, T, L, Ts, kp, ki, r = 1.0, 1.0, 0.3, 0.05, 1.0, 1.0, 1.0
    m = round(L / Ts)
    n = round(t[-1] / Ts) + 1
    a = math.exp(-Ts / T)
    yk, uk, vk = np.zeros(n + 1), np.zeros(n), np.zeros(n)
    e_prev = u_prev = 0.0
    for k in range(n):
        e = r - yk[k]
        uk[k] = u_prev + kp * (e - e_prev) + ki * Ts * e
        e_prev, u_prev = e, uk[k]
        vk[k] = uk[k - m] if k >= m else 0.0
        yk[k + 1] = a * yk[k] + (1.0 - a) * K * vk[k]
    j = np.minimum(np.floor(t / Ts + 1e-9).astype(int), n - 1)
    y_exact = K * vk[j] + (yk[j] - K * vk[j]) * np.exp(-(t - j * Ts) / T)
    assert np.max(np.abs(u - uk[j])) < 1e-9
    assert np.max(np.abs(v - vk[j])) < 1e-9
    assert np.max(np.abs(y - y_exact)) < 1e-9
    assert np.all(v[t < L - 1e-9] == 0.0) and abs(y[-1] - r) < 1e-2  # dead time, then integral action
