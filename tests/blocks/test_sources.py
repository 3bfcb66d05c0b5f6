"""Sources: ramp, chirp, pulse, square, prbs, white_noise.

References: closed forms (the ramp and its exact RK4 integral), scipy.signal.chirp, the pulse and
square trains with each switching instant rounded to the nearest step by hand here, the
properties that only a maximal-length sequence has (period 2^n - 1, 2^(n-1) ones, the two-valued
circular autocorrelation), and the normal law for the white noise (chi-square bounds on its
variance and on a Bartlett (boxcar, non-overlapping Welch) PSD estimate). The shipped example
diagrams/examples/signal_sources.yaml holds every type (and a pid loop checked against
solve_ivp); it runs under both backends.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal, stats
from scipy.integrate import solve_ivp

from blocks.sources import PRBS_TAPS
from runner.api import simulate
from runner.testing import make, namespace, out, upd

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"


def _run(blocks, t_end=1.0, dt=1e-3, connections=(), **sim):
    d = {
        "name": "sources",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4", **sim},
        "blocks": blocks,
        "connections": list(connections),
    }
    return d


# -- ramp ------------------------------------------------------------------------------------------
def test_ramp_and_its_integral_are_the_closed_forms():
    """y = offset + slope max(t - t0, 0); its integral (RK4, exact on a polynomial within each step,
    t0 on a step boundary) offset t + slope max(t - t0, 0)^2 / 2: the ramp is seen at every stage."""
    slope, t0, offset = -1.5, 0.25, 0.4
    d = _run(
        {
            "r": {"type": "ramp", "params": {"slope": slope, "t0": t0, "offset": offset}},
            "i": {"type": "integrator"},
        },
        connections=[{"from": "r.y", "to": "i.u"}],
    )
    res = simulate(d)
    t = res.t
    ramp = np.maximum(t - t0, 0.0)
    np.testing.assert_allclose(res["r.y"][:, 0], offset + slope * ramp, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res["i.y"][:, 0], offset * t + slope * ramp**2 / 2, rtol=0, atol=1e-13)
    assert out(make("ramp", t0=2.0, offset=3.0), 1.999, (), ()) == (3.0,)


# -- chirp -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_is_scipys_chirp(method):
    A, f0, f1, t1, phase, offset = 0.7, 0.5, 8.0, 3.0, 0.4, -0.2
    prm = dict(amplitude=A, f0=f0, f1=f1, t1=t1, phase=phase, offset=offset, method=method)
    res = simulate(_run({"c": {"type": "chirp", "params": prm}}, t_end=4.0))  # past t1: the law goes on
    t = res.t
    ref = offset + A * signal.chirp(t, f0, t1, f1, method=method, phi=math.degrees(phase) - 90.0)
    # the phase reaches ~ 2 pi 8 Hz x 4 s = 200 rad (linear; more when logarithmic): rounding of
    # a few 1e-14 rad in either computation
    np.testing.assert_allclose(res["c.y"][:, 0], ref, rtol=0, atol=1e-11)
    assert res["c.y"][0, 0] == pytest.approx(offset + A * math.sin(phase), abs=1e-15)


# -- pulse and square ------------------------------------------------------------------------------
def _train_by_hand(n_steps, dt, period, first, width, level_on, level_off, periodic_before):
    """Levels per step with every edge (first + j period rising, + width falling) rounded to the nearest step."""
    y = np.full(n_steps, level_off)
    j0 = -int(np.ceil(first / period)) - 1 if periodic_before else 0
    j = j0
    while first + j * period < n_steps * dt + period:
        rise, fall = first + j * period, first + j * period + width
        a, b = int(np.floor(rise / dt + 0.5)), int(np.floor(fall / dt + 0.5))
        y[max(a, 0) : max(min(b, n_steps), 0)] = level_on
        j += 1
    return y


def _edges_are_off_the_half_steps(first, period, width, dt, t_end):
    j = np.arange(-2, int(t_end / period) + 2)
    edges = np.concatenate([first + j * period, first + j * period + width]) / dt
    return np.min(np.abs(edges - np.floor(edges) - 0.5)) > 1e-6


def test_pulse_switches_at_the_nearest_step_boundary_without_drift():
    dt, P, duty, delay, A, off = 1e-3, 0.0237183, 0.3, 0.0113147, 2.0, -0.5  # P is no multiple of dt
    assert _edges_are_off_the_half_steps(delay, P, duty * P, dt, 2.0)
    prm = dict(amplitude=A, period=P, duty=duty, delay=delay, offset=off)
    d = _run({"p": {"type": "pulse", "params": prm}, "i": {"type": "integrator"}}, t_end=2.0)
    d["connections"] = [{"from": "p.y", "to": "i.u"}]
    res = simulate(d)
    y = res["p.y"][:, 0]
    want = _train_by_hand(len(res.t), dt, P, delay, duty * P, off + A, off, periodic_before=False)
    np.testing.assert_array_equal(y, want)
    # held over each step: its RK4 integral is dt times the sum of the steps before (rounding apart)
    np.testing.assert_allclose(
        res["i.y"][:, 0], np.concatenate([[0.0], np.cumsum(want[:-1]) * dt]), atol=1e-12
    )


@pytest.mark.parametrize("duty, level", [(0.0, 0.0), (1.0, 1.0)])
def test_pulse_duty_edges(duty, level):
    res = simulate(_run({"p": {"type": "pulse", "params": {"duty": duty, "period": 0.1, "delay": 0.05}}}))
    y = res["p.y"][:, 0]
    assert np.all(y[:50] == 0.0) and np.all(y[50:] == level)


def test_square_is_periodic_and_switches_at_the_nearest_step():
    dt, P, delay, A, off = 1e-3, 0.0413177, 0.0171093, 1.5, 0.25
    assert _edges_are_off_the_half_steps(delay, P, P / 2, dt, 1.0)
    res = simulate(
        _run({"s": {"type": "square", "params": dict(amplitude=A, period=P, delay=delay, offset=off)}})
    )
    want = _train_by_hand(len(res.t), dt, P, delay, P / 2, off + A, off - A, periodic_before=True)
    np.testing.assert_array_equal(res["s.y"][:, 0], want)
    assert res["s.y"][0, 0] == off - A  # 0 < delay <= P / 2: t = 0 is in the low half of the period before


# -- prbs ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", sorted(PRBS_TAPS))
def test_prbs_register_has_the_maximal_period(order):
    """Every register value 1 .. 2^n - 1 once per period, back to the start after exactly 2^n - 1 updates."""
    b = make("prbs", order=order)
    p = namespace(b)
    s, seen, bits = p.register0, set(), 0
    for _ in range(2**order - 1):
        seen.add(s)
        bits += out(b, 0.0, (s,), (), p=p)[0] > 0
        (s,) = upd(b, 0.0, (s,), (), p=p)
    assert s == p.register0 and len(seen) == 2**order - 1 and seen == set(map(float, range(1, 2**order)))
    assert bits == 2 ** (order - 1)  # ones per period


@pytest.mark.parametrize("order, start", [(5, 1), (7, 77), (9, 300)])
def test_prbs_signal_period_balance_and_autocorrelation(order, start):
    n, k, A = 2**order - 1, 4, 0.3  # k steps per bit
    res = simulate(
        _run(
            {
                "b": {
                    "type": "prbs",
                    "params": {
                        "order": order,
                        "amplitude": A,
                        "sample_time": k * 1e-3,
                        "initial_register": start,
                    },
                }
            },
            t_end=(2 * n * k + 3) * 1e-3,
        )
    )
    y = res["b.y"][:, 0]
    bits = y[: 2 * n * k].reshape(2 * n, k)
    assert np.all(bits == bits[:, :1])  # each bit held for its sample time
    seq = bits[:, 0] / A
    assert set(seq) == {-1.0, 1.0}
    np.testing.assert_array_equal(seq[:n], seq[n:])  # period 2^n - 1
    assert all(np.any(seq[:n] != np.roll(seq[:n], -m)) for m in range(1, n))  # and no shorter one
    assert np.sum(seq[:n] > 0) == 2 ** (order - 1)
    acf = np.array([np.dot(seq[:n], np.roll(seq[:n], m)) for m in range(n)])
    assert acf[0] == n and np.all(acf[1:] == -1)
    assert seq[0] == (1.0 if start % 2 else -1.0)  # y(0) is the low bit of the initial register


# -- white noise -----------------------------------------------------------------------------------
def _noise(psd=0.04, mean=0.3, Ts=0.01, dt=0.005, t_end=400.0, seed=None, run_seed=11):
    prm = {"psd": psd, "mean": mean, "sample_time": Ts, **({"seed": seed} if seed is not None else {})}
    return _run({"w": {"type": "white_noise", "params": prm}}, t_end=t_end, dt=dt, seed=run_seed)


def test_white_noise_variance_mean_and_flat_psd():
    psd, mean, Ts, dt = 0.04, 0.3, 0.01, 0.005
    res = simulate(_noise(psd, mean, Ts, dt))
    y = res["w.y"][:, 0]
    held = y[: (len(y) // 2) * 2].reshape(-1, 2)
    assert np.all(held[:, 0] == held[:, 1])  # held for Ts = 2 dt
    x = held[:, 0]  # one value per sample
    n, var = len(x), psd / Ts
    assert abs(x.mean() - mean) < 5 * math.sqrt(var / n)
    lo, hi = stats.chi2.ppf([1e-6, 1 - 1e-6], n - 1) / (n - 1)
    assert lo * var < x.var(ddof=1) < hi * var
    # Bartlett's estimate: boxcar window, no overlap; each interior bin is psd chi2(2K) / (2K)
    nper = 256
    K = n // nper
    f, P = signal.welch(
        x - mean, fs=1 / Ts, window="boxcar", nperseg=nper, noverlap=0, detrend=False, return_onesided=False
    )
    interior = P[1 : nper // 2]  # bins k and nper - k are one bin twice; DC and Nyquist are chi2(K)
    M = len(interior)
    lo, hi = stats.chi2.ppf([1e-6 / M, 1 - 1e-6 / M], 2 * K) / (2 * K)  # every bin, Bonferroni
    assert np.all((interior > lo * psd) & (interior < hi * psd))
    lo, hi = stats.chi2.ppf([1e-6, 1 - 1e-6], 2 * K * M) / (2 * K * M)  # their mean: the level
    assert lo * psd < interior.mean() < hi * psd
    first, last = interior[: M // 2].mean(), interior[M // 2 :].mean()  # flat: low half vs high half
    lo, hi = stats.f.ppf([1e-6, 1 - 1e-6], K * M, K * M)
    assert lo < first / last < hi


def test_white_noise_seeds_and_sweeps():
    short = dict(t_end=2.0)
    a = simulate(_noise(seed=3, **short))["w.y"][:, 0]
    assert np.array_equal(a, simulate(_noise(seed=3, run_seed=99, **short))["w.y"][:, 0])  # own seed wins
    assert not np.array_equal(a, simulate(_noise(seed=4, **short))["w.y"][:, 0])
    r1 = simulate(_noise(run_seed=1, **short))["w.y"][:, 0]
    assert np.array_equal(r1, simulate(_noise(run_seed=1, **short))["w.y"][:, 0])
    r2 = simulate(_noise(run_seed=2, **short))["w.y"][:, 0]
    assert not np.array_equal(r1, r2)
    d = _noise(run_seed=1, **short)
    d["sweep"] = {"mode": "grid", "params": {"sim.seed": [1, 2]}}
    swept = simulate(d)
    np.testing.assert_array_equal(swept["w.y"][:, 0], r1)
    np.testing.assert_array_equal(swept["w.y"][:, 1], r2)
    d = _noise(run_seed=1, **short)
    d["sweep"] = {"mode": "grid", "params": {"w.psd": [0.04, 0.16]}}
    swept = simulate(d)
    np.testing.assert_allclose(swept["w.y"][:, 0], r1, rtol=1e-15)
    single = simulate(_noise(psd=0.16, run_seed=1, **short))["w.y"][:, 0]
    np.testing.assert_allclose(swept["w.y"][:, 1], single, rtol=1e-15)
    np.testing.assert_allclose(single - 0.3, 2.0 * (r1 - 0.3), rtol=1e-12)  # std scales as sqrt(psd)


# -- validation ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "type_name, bad, match",
    [
        ("chirp", dict(method="logarithmic", f0=0.0), "logarithmic chirp needs"),
        ("chirp", dict(method="quadratic"), "method"),
        ("pulse", dict(duty=1.5), "less than or equal"),
        ("square", dict(period=0.0), "greater than 0"),
        ("prbs", dict(order=17), "less than or equal"),
        ("prbs", dict(order=4, initial_register=16), "must be below 2\\^order"),
        ("prbs", dict(initial_register=0), "greater than or equal"),
        ("white_noise", dict(psd=-1.0), "greater than or equal"),
    ],
)
def test_bad_parameters_are_refused(type_name, bad, match):
    with pytest.raises(ValidationError, match=match):
        make(type_name, **bad)


# -- the shipped example, both backends ------------------------------------------------------------
def test_signal_sources_example_matches_closed_forms_and_both_backends_agree():
    py = simulate(EXAMPLES / "signal_sources.yaml", backend="python")
    nb = simulate(EXAMPLES / "signal_sources.yaml", backend="numba")
    assert py.status == nb.status == "ok"
    for name, a in py.signals.items():
        scale = float(np.max(np.abs(a))) or 1.0
        assert float(np.max(np.abs(a - nb[name]))) <= 1e-9 * scale, name
    t = py.t
    np.testing.assert_allclose(
        py["sweep.y"][:, 0], 0.5 * signal.chirp(t, 0.1, 20.0, 2.0, phi=-90.0), rtol=0, atol=1e-11
    )
    np.testing.assert_allclose(py["rise.y"][:, 0], 0.1 * np.maximum(t - 2.0, 0.0), rtol=0, atol=1e-15)
    k = np.arange(len(t))
    np.testing.assert_array_equal(
        py["pulses.y"][:, 0], np.where((k >= 1000) & ((k - 1000) % 4000 < 1000), 1.0, 0.0)
    )
    setp = np.where(k % 10000 < 5000, 1.0, -1.0)
    np.testing.assert_array_equal(py["setp.y"][:, 0], setp)
    bits = py["bits.y"][: 127 * 50 * 2, 0].reshape(-1, 50)[:, 0] / 0.2
    np.testing.assert_array_equal(bits[:127], bits[127:254])
    acf = [np.dot(bits[:127], np.roll(bits[:127], m)) for m in range(127)]
    assert acf[0] == 127 and np.all(np.array(acf[1:]) == -1)
    x = py["noise.y"][::10, 0]  # one value per 10 ms sample
    lo, hi = stats.chi2.ppf([1e-6, 1 - 1e-6], len(x) - 1) / (len(x) - 1)
    assert lo * 0.01 < x.var(ddof=1) < hi * 0.01
    # the pid loop: by hand, r constant on each half period of the square wave, solve_ivp per piece
    G = dict(Kp=6.0, Ki=1.5, Kd=0.5, N=20.0, b=0.6, c=0.3, lim=2.5, Kb=2.0)

    def rhs(r):
        def f(tt, s):
            y, ydot, xi, xd = s
            v = G["Kp"] * (G["b"] * r - y) + xi + G["Kd"] * G["N"] * (G["c"] * r - y - xd)
            u = min(max(v, -G["lim"]), G["lim"])
            return [
                ydot,
                u - 3 * ydot - 2 * y,
                G["Ki"] * (r - y) + G["Kb"] * (u - v),
                G["N"] * (G["c"] * r - y - xd),
            ]

        return f

    s0, ref = [0.0] * 4, np.empty_like(t)
    for a, b, r in ((0.0, 5.0, 1.0), (5.0, 10.0, -1.0), (10.0, 15.0, 1.0), (15.0, 20.0, -1.0)):
        sel = (t >= a - 1e-9) & (t <= b + 1e-9)
        sol = solve_ivp(
            rhs(r), (a, b), s0, t_eval=t[sel], method="DOP853", rtol=1e-12, atol=1e-13, max_step=0.01
        )
        ref[sel] = sol.y[0]  # at a switch time the next piece overwrites: the setpoint there is its
        s0 = sol.y[:, -1]
    assert np.max(np.abs(py["plant.y"][:, 0] - ref)) < 1e-7  # as tests/blocks/test_pid.py: RK4, kinks
