"""discrete_transfer_function and discrete_state_space against scipy.signal.dlsim on the recorded
inputs (every step and multirate), a hand difference-equation loop, closed-form step responses, a
loop closed through an output row without direct term, batches against their single runs, and
their parameter checks. Both backends: the diagram of all four blocks in tests/blocks/test_delays.py
(one numba compilation) holds both, checked there against dlsim too."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal

from runner.api import simulate
from runner.errors import DiagramError
from runner.testing import make

DT = 1e-3


def _noise(blocks: dict, conns: list, name: str = "noise", seed: int = 5) -> str:
    """White noise (std 1, one value per runner step) as the signal ``<name>.m``."""
    blocks[f"{name}_zero"] = {"type": "constant", "params": {"value": 0.0}}
    blocks[name] = {"type": "accelerometer", "params": {"std": 1.0, "seed": seed}}
    conns.append({"from": f"{name}_zero.y", "to": f"{name}.a"})
    return f"{name}.m"


def _diagram(blocks: dict, conns: list, t_end: float = 0.5, **extra) -> dict:
    sim = {"t_end": t_end, "dt": DT, "solver": "rk4", "seed": 1}
    return {"name": "discrete", "sim": sim, "blocks": blocks, "connections": conns, **extra}


def _held(y_hits: np.ndarray, period: int, n: int) -> np.ndarray:
    """Samples held over ``period`` runner steps, as the recorded signal of n rows."""
    return np.repeat(y_hits, period, axis=0)[:n]


# -- discrete_transfer_function ----------------------------------------------------------------------
NUM_D, DEN_D = [0.3, -0.2, 0.1], [1.0, -1.1, 0.3]  # a direct term; poles 0.5 and 0.6
NUM_S, DEN_S = [0.2, 0.1], [2.0, -1.0, 0.12]  # strictly proper, den[0] != 1; poles 0.2 and 0.3


@pytest.mark.parametrize("period", [1, 10], ids=["every_step", "ten_steps"])
def test_transfer_function_matches_dlsim_on_a_random_input(period):
    Ts = period * DT
    blocks, conns = {}, []
    u_sig = _noise(blocks, conns)
    for name, num, den in (("tf_d", NUM_D, DEN_D), ("tf_s", NUM_S, DEN_S)):
        blocks[name] = {
            "type": "discrete_transfer_function",
            "params": {"num": num, "den": den, "sample_time": Ts},
        }
        conns.append({"from": u_sig, "to": f"{name}.u"})
    res = simulate(_diagram(blocks, conns))
    assert res.status == "ok", res.message
    u = res[u_sig][:, 0]
    n = len(res.t)
    u_hits = u[::period]  # what the block samples, at t = k Ts
    for name, num, den in (("tf_d", NUM_D, DEN_D), ("tf_s", NUM_S, DEN_S)):
        _, y_hits = signal.dlsim((num, den, Ts), u_hits)
        np.testing.assert_allclose(res[f"{name}.y"][:, 0], _held(y_hits[:, 0], period, n), rtol=0, atol=1e-12)
    # the same, from the difference equation y[k] = sum num_i u[k-i] - sum_{i>0} den_i y[k-i] (den_0 = 1)
    y = np.zeros(len(u_hits))
    for k in range(len(u_hits)):
        y[k] = sum(NUM_D[i] * u_hits[k - i] for i in range(3) if k >= i) - sum(
            DEN_D[i] * y[k - i] for i in (1, 2) if k >= i
        )
    np.testing.assert_allclose(res["tf_d.y"][:, 0], _held(y, period, n), rtol=0, atol=1e-12)
    if period > 1:  # held between the hits
        held = res["tf_d.y"][: n // period * period, 0].reshape(-1, period)
        assert np.all(held == held[:, :1])


def test_step_response_is_the_closed_form():
    """H(z) = 0.2 / (2 z - 1.8) = 0.1 / (z - 0.9): the unit step gives y[k] = 1 - 0.9^k."""
    blocks = {
        "r": {"type": "step", "params": {"t0": 0.0, "after": 1.0}},
        "h1": {
            "type": "discrete_transfer_function",
            "params": {"num": [0.2], "den": [2.0, -1.8], "sample_time": DT},
        },
        "h10": {
            "type": "discrete_transfer_function",
            "params": {"num": [0.2], "den": [2.0, -1.8], "sample_time": 0.01},
        },
    }
    conns = [{"from": "r.y", "to": "h1.u"}, {"from": "r.y", "to": "h10.u"}]
    res = simulate(_diagram(blocks, conns))
    n = len(res.t)
    k = np.arange(n)
    np.testing.assert_allclose(res["h1.y"][:, 0], 1.0 - 0.9**k, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["h10.y"][:, 0], 1.0 - 0.9 ** (k // 10), rtol=0, atol=1e-12)
    _, y_step = signal.dstep(([0.2], [2.0, -1.8], 0.01), n=n // 10 + 1)
    np.testing.assert_allclose(res["h10.y"][:, 0], _held(y_step[0][:, 0], 10, n), rtol=0, atol=1e-12)


def test_feedthrough_only_with_a_direct_term():
    assert make("discrete_transfer_function", num=NUM_D, den=DEN_D).feedthrough_of("y") == frozenset({"u"})
    assert make("discrete_transfer_function", num=NUM_S, den=DEN_S).feedthrough_of("y") == frozenset()
    lead_zero = make("discrete_transfer_function", num=[0.0, 1.0], den=[1.0, 0.0])  # 1 / z
    assert lead_zero.feedthrough_of("y") == frozenset() and lead_zero.discrete_states == ("x1",)
    assert make("discrete_transfer_function", num=[2.0], den=[4.0]).discrete_states == ()  # a gain


# -- discrete_state_space ----------------------------------------------------------------------------
A = [[0.8, 0.2], [-0.1, 0.7]]
B = [[1.0, 0.0], [0.5, -0.4]]
C = [[1.0, 0.0], [0.3, 1.0]]
D = [[0.0, 0.0], [0.5, -0.3]]
X0 = [0.2, -0.1]


def _mimo(Ts: float) -> tuple[dict, list]:
    blocks, conns = {}, []
    u1 = _noise(blocks, conns, "n1", 5)
    blocks["sine"] = {"type": "sine", "params": {"amplitude": 0.7, "frequency_hz": 3.1}}
    blocks["mux"] = {"type": "mux", "params": {"n": 2}}
    blocks["ss"] = {
        "type": "discrete_state_space",
        "params": {"A": A, "B": B, "C": C, "D": D, "x0": X0, "sample_time": Ts},
    }
    conns += [
        {"from": u1, "to": "mux.u1"},
        {"from": "sine.y", "to": "mux.u2"},
        {"from": "mux.y", "to": "ss.u"},
    ]
    return blocks, conns


@pytest.mark.parametrize("period", [1, 10], ids=["every_step", "ten_steps"])
def test_state_space_matches_dlsim(period):
    Ts = period * DT
    res = simulate(_diagram(*_mimo(Ts)))
    assert res.status == "ok", res.message
    n = len(res.t)
    U = np.column_stack([res["n1.m"][:, 0], res["sine.y"][:, 0]])[::period]
    _, Y, _ = signal.dlsim((np.array(A), np.array(B), np.array(C), np.array(D), Ts), U, x0=X0)
    want = _held(Y, period, n)
    np.testing.assert_allclose(res["ss.y"][:, 0, :], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["ss.y1"][:, 0], want[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["ss.y2"][:, 0], want[:, 1], rtol=0, atol=1e-12)
    assert res["ss.y1"][0, 0] == pytest.approx(X0[0])  # C x0 + D u(0), D's first row zero


def test_loop_closed_through_a_row_without_direct_term():
    """x[k+1] = x[k] + Ts u[k], y1 = x, y2 = x + u, u = 1 - y1: x[k] = 1 - (1 - Ts)^k, y2 = 1."""
    Ts = 0.01
    blocks = {
        "one": {"type": "constant", "params": {"value": 1.0}},
        "err": {"type": "sum", "params": {"signs": "+-"}},
        "ss": {
            "type": "discrete_state_space",
            "params": {
                "A": [[1.0]],
                "B": [[Ts]],
                "C": [[1.0], [1.0]],
                "D": [[0.0], [1.0]],
                "sample_time": Ts,
            },
        },
    }
    conns = [
        {"from": "one.y", "to": "err.u1"},
        {"from": "ss.y1", "to": "err.u2"},
        {"from": "err.y", "to": "ss.u"},
    ]
    res = simulate(_diagram(blocks, conns, t_end=1.0))
    assert res.status == "ok", res.message
    k = np.arange(len(res.t)) // 10
    np.testing.assert_allclose(res["ss.y1"][:, 0], 1.0 - (1.0 - Ts) ** k, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["ss.y2"][:, 0], 1.0, rtol=0, atol=1e-12)
    b = make("discrete_state_space", A=A, B=B, C=C, D=D)
    assert b.feedthrough_of("y1") == frozenset() and b.feedthrough_of("y2") == frozenset({"u"})
    assert b.feedthrough_of("y") == frozenset({"u"}) and b.sample_time == 0.01


# -- batches -----------------------------------------------------------------------------------------
def test_batches_give_each_variant_its_single_run():
    """A sweep over the input (one batch of arrays) and over num (one batch per structural group)."""
    blocks = {
        "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 4.0}},
        "tf": {
            "type": "discrete_transfer_function",
            "params": {"num": NUM_D, "den": DEN_D, "sample_time": 0.005},
        },
        "ss": {"type": "discrete_state_space", "params": {"x0": [0.3], "sample_time": 0.002}},
    }
    conns = [{"from": "src.y", "to": "tf.u"}, {"from": "src.y", "to": "ss.u"}]
    for sweep, scalar in (
        ({"src.amplitude": [1.0, 2.5, -0.5]}, False),
        ({"tf.num": [NUM_D, [0.1, 0.0, 0.0]], "ss.x0": [[0.3], [-1.0]]}, None),
    ):
        res = simulate(_diagram(blocks, conns, sweep={"mode": "zip", "params": sweep}), scalar=scalar)
        assert res.status == "ok", res.message
        assert res.meta["batch_path"] == ("vector" if scalar is False else "scalar")
        for i, v in enumerate(res.variants):
            single = simulate(_diagram(blocks, conns), sets=dict(v))
            for sig in ("tf.y", "ss.y"):
                np.testing.assert_array_equal(res[sig][:, i], single[sig][:, 0])
            u = res["src.y"][:, i]
            num = v.get("tf.num", NUM_D)
            _, y = signal.dlsim((num, DEN_D, 0.005), u[::5])
            np.testing.assert_allclose(res["tf.y"][:, i], _held(y[:, 0], 5, len(u)), rtol=0, atol=1e-12)
            x0 = v.get("ss.x0", [0.3])
            _, y, _ = signal.dlsim(([[0.9]], [[0.1]], [[1.0]], [[0.0]], 0.002), u[::2], x0=x0)
            np.testing.assert_allclose(res["ss.y"][:, i], _held(y[:, 0], 2, len(u)), rtol=0, atol=1e-12)


# -- parameters --------------------------------------------------------------------------------------
def test_bad_parameters_are_refused_clearly():
    with pytest.raises(ValidationError, match="proper"):
        make("discrete_transfer_function", num=[1.0, 2.0, 3.0], den=[1.0, 0.5])
    with pytest.raises(ValidationError, match="den must not be all zeros"):
        make("discrete_transfer_function", num=[1.0], den=[0.0, 0.0])
    with pytest.raises(ValidationError, match="D must be 2x2"):
        make("discrete_state_space", A=A, B=B, C=C, D=[[0.0, 0.0]])
    with pytest.raises(ValidationError):
        make("discrete_state_space", sample_time=0.0)
    blocks = {
        "src": {"type": "sine"},
        "tf": {"type": "discrete_transfer_function", "params": {"sample_time": 0.0015}},
    }
    with pytest.raises(DiagramError, match="not a multiple of dt"):
        simulate(_diagram(blocks, [{"from": "src.y", "to": "tf.u"}]))
