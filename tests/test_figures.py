"""The paper's claims as assertions, on the tuned preset (diagrams/*.yaml), plus what its printed
numbers do (diagrams/paper/*.yaml) and the step-size convergence of the figure diagrams.

Claims (the paper, section 5.3, and Fig. 4 in section 4):
* Fig. 8: alpha is 0 before the first bump, rises at each bump and decays after the last one;
* Fig. 7: on the random road the adaptive car is no less comfortable than the passive one and
  uses less suspension travel;
* Fig. 9: alpha is far larger while the bumps pass than on the plain road before them;
* Fig. 4: the estimated disturbance |f| grows close to linearly with the road amplitude.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from blocks import quarter_car_report as report
from runner.api import load, simulate

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
QUIET_SENSORS = {"ctrl.acc_s.std": 0.0, "ctrl.acc_us.std": 0.0, "ctrl.pot.std": 0.0}

_cache: dict = {}


def run(name: str, **kw):
    """Each diagram (with the same overrides) runs once per test session, compiled by numba.

    tests/test_numba_backend.py checks that both backends agree on every shipped diagram; the
    compiled loops are cached, so the structures compiled here are loaded there (or the reverse).
    """
    key = (name, tuple(sorted((k, repr(v)) for k, v in kw.items())))
    if key not in _cache:
        path = DIAGRAMS / f"{name}.yaml"
        system = load(path, **kw)
        res = simulate(system, backend="numba")
        _cache[key] = (system, res)
    return _cache[key]


def rms(a):
    return float(np.sqrt(np.mean(np.asarray(a) ** 2)))


def bump_times(system, block="road"):
    """(start, end) of each bump, from the diagram's own bump_road parameters."""
    p = system.block_params[block][0]
    return [(b.t1, b.t1 + (b.length or p.length) / p.v) for b in p.bumps]


# --- Fig. 8: bumps, linear plant ----------------------------------------------------------------


def test_fig8_alpha_zero_before_rises_at_each_bump_and_decays_after():
    system, res = run("fig8")
    assert res.ok, res.message
    t, alpha = res.t, res["ctrl.alpha"][:, 0]
    bumps = bump_times(system)
    assert [b[0] for b in bumps] == [1.0, 4.0, 7.0]
    assert bumps[0][1] - bumps[0][0] == pytest.approx(5.0 / 15.0)  # 5 m at 54 km/h
    assert np.all(alpha[t < bumps[0][0]] == 0.0)  # no disturbance yet: exactly comfort mode
    for t1, _t2 in bumps:
        w = (t >= t1) & (t <= t1 + 1.0)
        assert alpha[w].max() > 0.3, f"alpha peaks at {alpha[w].max():.3f} within 1 s of the bump at {t1} s"
    t_last = bumps[-1][1]
    after = t >= t_last + 2.0
    assert after.sum() > 1000 and alpha[after].max() < 0.05
    # and it had decayed between the bumps too (the paper: "alpha keeps zero values in the absence
    # of exogenous disturbances")
    for (_a, t2), (t1n, _b) in zip(bumps, bumps[1:]):
        gap = (t >= t2 + 2.0) & (t < t1n)
        assert alpha[gap].max() < 0.05


def test_fig8_adaptive_car_uses_less_travel_than_passive():
    _, res = run("fig8")
    assert rms(res["car.deflection"]) < rms(res["passive.deflection"])
    assert np.abs(res["car.deflection"]).max() < np.abs(res["passive.deflection"]).max()


# --- Fig. 7: random road, linear plant ----------------------------------------------------------


def test_fig7_comfort_no_worse_and_deflection_lower_than_passive():
    system, res = run("fig7")
    assert res.ok, res.message
    acc_a, acc_p = rms(res["car.zs_ddot"]), rms(res["passive.zs_ddot"])
    d_a, d_p = rms(res["car.deflection"]), rms(res["passive.deflection"])
    assert acc_a <= acc_p
    assert d_a < d_p
    assert acc_p > 0.5 and d_p > 0.005  # a real road, not a flat one
    # the report's numbers are these numbers
    m = report.compute_metrics(system, res)["variants"][0]
    assert m["cars"]["car"]["acc_rms"] == pytest.approx(acc_a, rel=1e-12)
    assert m["change"]["car"]["defl_rms"] == pytest.approx(d_a / d_p - 1, rel=1e-12)


def test_fig7_alpha_stays_small_on_the_random_road():
    """The paper: 'the parameter alpha has a small value throughout the process'."""
    _, res = run("fig7")
    assert res["ctrl.alpha"][:, 0].mean() < 0.05


# --- Fig. 9: random road + bumps ------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("fig", ["fig9", "fig9_linear"])
def test_fig9_alpha_while_bumps_pass_at_least_3x_the_plain_road(fig):
    system, res = run(fig)
    assert res.ok, res.message
    t, alpha = res.t, res["ctrl.alpha"][:, 0]
    bumps = bump_times(system, "bumps")
    assert [b[0] for b in bumps] == [7.0, 9.0, 11.0] and system.sim.t_end == 20.0
    plain = alpha[t < bumps[0][0]].mean()
    passing = alpha[(t >= bumps[0][0]) & (t <= bumps[-1][1])].mean()
    assert passing >= 3.0 * plain
    assert passing > 0.1  # a real rise, not 3 x 0
    assert alpha[t > bumps[-1][1] + 2.0].mean() < 0.05  # back to comfort after the bumps


@pytest.mark.slow
def test_fig9_hydraulic_car_uses_less_travel_than_passive():
    _, res = run("fig9")
    assert rms(res["car.deflection"]) < rms(res["passive.deflection"])
    assert np.all(np.abs(res["car.force"]) < 3.35e-4 * 1.03425e7)  # within Ap Ps


# --- Fig. 4: |f| against the road amplitude -----------------------------------------------------


@pytest.mark.slow
def test_fig4_f_grows_close_to_linearly_with_the_amplitude():
    system, res = run("fig4")
    assert res.ok and res.batch == 10
    h = np.array([v["road.h"] for v in system.variants])
    f = res["ctrl.f"]
    assert np.all(res["ctrl.alpha"] == 0.0)  # the closed loop regulates zs
    f_peak = np.abs(f).max(axis=0)
    f_rms = np.sqrt(np.mean(f[res.t >= 1.0] ** 2, axis=0))
    fits = report.compute_metrics(system, res)["fit"]
    for name, y, max_spread in (("f_peak", f_peak, 0.15), ("f_rms", f_rms, 0.05)):
        assert np.all(np.diff(y) > 0)  # grows with the amplitude
        A = np.vstack([h, np.ones_like(h)]).T
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        r2 = 1 - np.sum((y - A @ coef) ** 2) / np.sum((y - y.mean()) ** 2)
        assert r2 > 0.999
        ratio = y / h
        assert ratio.max() / ratio.min() - 1 < max_spread
        assert fits[name]["r2"] == pytest.approx(r2, rel=1e-9)  # the report fits the same numbers


# --- the paper's printed numbers ------------------------------------------------------------------


@pytest.mark.slow
def test_paper_fig7_controller_is_inert_and_alpha_latches_at_one():
    """With b0 = 0.15 (5-43x the true input gain) the ADRC barely acts, and with rho = 200 and
    no threshold alpha saturates within a second on the plain random road."""
    _, res = run("paper/fig7")
    assert res.ok
    t, alpha = res.t, res["ctrl.alpha"][:, 0]
    assert abs(rms(res["car.zs_ddot"]) / rms(res["passive.zs_ddot"]) - 1) < 0.01
    assert abs(rms(res["car.deflection"]) / rms(res["passive.deflection"]) - 1) < 0.01
    assert np.all(alpha[t >= 1.0] > 0.95)


@pytest.mark.slow
def test_paper_fig8_alpha_does_not_return_to_zero_between_bumps():
    system, res = run("paper/fig8")
    t, alpha = res.t, res["ctrl.alpha"][:, 0]
    bumps = bump_times(system)
    gap = (t >= bumps[0][1] + 2.0) & (t < bumps[1][0])
    assert alpha[gap].min() > 0.5  # the tuned preset is below 0.05 there


# --- step size ------------------------------------------------------------------------------------


def _all_metrics(system, res) -> dict[str, float]:
    m = report.compute_metrics(system, res)["variants"][0]
    flat = {f"{c}.{k}": v for c, d in m["cars"].items() for k, v in d.items()}
    if "alpha" in m:
        flat.update({f"alpha.{k}": v for k, v in m["alpha"].items() if k != "windows"})
        flat.update({f"alpha.window.{k}": v for k, v in m["alpha"]["windows"].items()})
    return flat


def _assert_converged(a: dict, b: dict, tol: float = 1e-3):
    assert a.keys() == b.keys()
    bad = {
        k: (a[k], b[k])
        for k in a
        if abs(a[k] - b[k]) > tol * max(abs(a[k]), abs(b[k])) and max(abs(a[k]), abs(b[k])) > 1e-12
    }
    assert not bad, bad


@pytest.mark.slow
def test_fig8_halving_dt_changes_every_metric_by_less_than_1e_3():
    """dt = 0.2 ms (RK4, Kalman filter at 1 ms) is converged. Sensor noise is switched off: a
    finer step draws a different noise sequence, which is no discretisation error."""
    sys1, res1 = run("fig8", sets=QUIET_SENSORS)
    sys2 = load(DIAGRAMS / "fig8.yaml", sets=QUIET_SENSORS, dt=1e-4)
    res2 = simulate(sys2)
    assert sys1.sim.dt == 2e-4 and res1.ok and res2.ok
    m1, m2 = _all_metrics(sys1, res1), _all_metrics(sys2, res2)
    assert m1["alpha.max"] > 0.3  # the adaptation is exercised
    _assert_converged(m1, m2)


def iso_like_road(v=15.0, Gq=5.12e-4, n0=0.1, n00=0.011, intensity=0.5, n=16, seed=7) -> dict:
    """A deterministic stand-in for the ISO 8608 road: n sines (0.3-20 Hz, log-spaced) with the
    road's one-sided PSD 2 intensity Gq n0^2 v / (f^2 + f0^2) and fixed random phases."""
    f = np.geomspace(0.3, 20.0, n)
    edges = np.sqrt(f[1:] * f[:-1])
    df = np.diff(np.concatenate([[f[0] ** 2 / edges[0]], edges, [f[-1] ** 2 / edges[-1]]]))
    f0 = n00 * v
    S = 2 * intensity * Gq * n0**2 * v / (f**2 + f0**2)
    amp = np.sqrt(2 * S * df)
    ph = np.random.default_rng(seed).uniform(0, 2 * np.pi, n)
    blocks = {
        f"s{i}": {
            "type": "sine",
            "params": {"amplitude": float(a), "frequency_hz": float(fi), "phase": float(p)},
        }
        for i, (a, fi, p) in enumerate(zip(amp, f, ph))
    }
    return blocks


def fig7_deterministic() -> dict:
    d = yaml.safe_load((DIAGRAMS / "fig7.yaml").read_text())
    d["blocks"]["ctrl"]["file"] = str(DIAGRAMS / "subsystems" / "adaptive_adrc.yaml")
    sines = iso_like_road()
    d["blocks"].update(sines)
    d["blocks"]["road"] = {"type": "sum", "params": {"signs": "+" * len(sines)}}
    d["connections"] = [
        {"from": c["from"].replace("road.zr", "road.y"), "to": c["to"]} for c in d["connections"]
    ]
    d["connections"] += [{"from": f"{s}.y", "to": f"road.u{i + 1}"} for i, s in enumerate(sines)]
    d["views"] = [v for v in d["views"] if "road" not in v["name"]]
    return d


@pytest.mark.slow
def test_fig7_halving_dt_changes_every_metric_by_less_than_1e_3():
    """fig7's loop on a deterministic road of the same spectrum (the ISO road's realisation,
    drawn once per step, changes with dt), sensor noise off, at 0.2 ms and 0.1 ms."""
    d = fig7_deterministic()
    out = []
    for dt in (2e-4, 1e-4):
        system = load(d, sets=QUIET_SENSORS, dt=dt)
        res = simulate(system)
        assert res.ok
        out.append(_all_metrics(system, res))
    assert out[0]["passive.acc_rms"] > 0.5  # a rough road
    _assert_converged(*out)
