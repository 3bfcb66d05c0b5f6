"""runner.report: metrics against analytic frequency responses, the metrics: section hook, the
table, metrics.json and the plots, and that a report never breaks a run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from blocks import quarter_car_report as report
from runner.api import load, simulate
from runner.cli import main
from runner.errors import DiagramError
from runner.results import Results

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
A_ROAD, F_ROAD = 0.01, 2.0  # m, Hz
K_SKY = 2000.0  # N s/m: u = -K_SKY zs' on the controlled car


def two_cars(
    sky: float = K_SKY,
    metrics: dict | None = None,
    sweep: dict | None = None,
    log: list | None = None,
    t_end: float = 14.0,
) -> dict:
    """A passive car (u = 0) and a skyhook-damped car (u = -sky zs') on one sine road."""
    d = {
        "name": "two_cars",
        "sim": {"t_end": t_end, "dt": 2e-3, "solver": "rk4"},
        "blocks": {
            "road": {"type": "sine", "params": {"amplitude": A_ROAD, "frequency_hz": F_ROAD}},
            "ref_car": {"type": "quarter_car"},
            "car": {"type": "quarter_car"},
            "zero": {"type": "constant", "params": {"value": 0.0}},
            "sky": {"type": "gain", "params": {"k": -sky}},
        },
        "connections": [
            {"from": "road.y", "to": "ref_car.zr"},
            {"from": "road.y", "to": "car.zr"},
            {"from": "zero.y", "to": "ref_car.u"},
            {"from": "car.zs_dot", "to": "sky.u"},
            {"from": "sky.y", "to": "car.u"},
        ],
    }
    if metrics is not None:
        d["metrics"] = metrics
    if sweep is not None:
        d["sweep"] = sweep
    if log is not None:
        d["log"] = log
    return d


def car_response(sky: float, f_hz: float) -> dict[str, complex]:
    """Steady-state complex gains zr -> (zs'', zs - zus, Kus (zus - zr)) from the paper's equations,
    written here independently of the block: x = (zs, zs', zus, zus'), u = -sky zs'."""
    A = np.array(
        [
            [0, 1, 0, 0],
            [-KS / MS, -(CS + sky) / MS, KS / MS, CS / MS],
            [0, 0, 0, 1],
            [KS / MUS, (CS + sky) / MUS, -(KS + KUS) / MUS, -CS / MUS],
        ]
    )
    B = np.array([[0], [0], [0], [KUS / MUS]])
    C = np.array([A[1], [1, 0, -1, 0], [0, 0, KUS, 0]])
    D = np.array([[0], [0], [-KUS]])
    w = 2 * np.pi * f_hz
    s = 1j * w
    G = C @ np.linalg.solve(s * np.eye(4) - A, B) + D
    return {"acc": complex(G[0, 0]), "defl": complex(G[1, 0]), "tire": complex(G[2, 0])}


WINDOW = [9.0, 14.0]  # 10 road periods after the transients (the body mode decays as exp(-0.94 t))


def test_measures_match_the_analytic_steady_state():
    res_sys = load(two_cars(metrics={"window": WINDOW}))
    res = simulate(res_sys)
    m = report.compute_metrics(res_sys, res)
    assert m["baseline"] == "ref_car" and m["cars"] == ["car"]  # found by its zero u
    v = m["variants"][0]
    for car, sky in (("ref_car", 0.0), ("car", K_SKY)):
        H = car_response(sky, F_ROAD)
        got = v["cars"][car]
        assert got["acc_rms"] == pytest.approx(abs(H["acc"]) * A_ROAD / math.sqrt(2), rel=2e-3)
        assert got["defl_rms"] == pytest.approx(abs(H["defl"]) * A_ROAD / math.sqrt(2), rel=2e-3)
        assert got["defl_peak"] == pytest.approx(abs(H["defl"]) * A_ROAD, rel=2e-3)
        assert got["tire_rms"] == pytest.approx(abs(H["tire"]) * A_ROAD / math.sqrt(2), rel=2e-3)
        assert got["load_ratio"] == pytest.approx(got["tire_rms"] / ((MS + MUS) * 9.81), rel=1e-12)
    H0, H1 = car_response(0.0, F_ROAD), car_response(K_SKY, F_ROAD)
    ch = v["change"]["car"]
    assert ch["acc_rms"] == pytest.approx(abs(H1["acc"]) / abs(H0["acc"]) - 1, abs=3e-3)
    assert ch["defl_rms"] == pytest.approx(abs(H1["defl"]) / abs(H0["defl"]) - 1, abs=3e-3)
    assert ch["acc_rms"] < -0.05  # the skyhook car really differs: the comparison is not trivial


def test_batch_sweep_measures_scale_with_the_amplitude():
    amps = [0.005, 0.01, 0.02]
    system = load(two_cars(metrics={"window": WINDOW}, sweep={"params": {"road.amplitude": amps}}))
    res = simulate(system)
    m = report.compute_metrics(system, res)
    H = car_response(K_SKY, F_ROAD)
    for a, v in zip(amps, m["variants"]):
        assert v["params"] == {"road.amplitude": a}
        assert v["cars"]["car"]["acc_rms"] == pytest.approx(abs(H["acc"]) * a / math.sqrt(2), rel=2e-3)
    table = report.format_table(m)
    assert "amplitude" in table and "acc_rms" in table and len(table.splitlines()) >= 4


def test_alpha_windows_and_stats_against_hand_counts():
    """A step stands in for alpha: its window means are sample counts, its stats are known."""
    d = two_cars(t_end=4.0)
    d["sim"]["dt"] = 0.01
    d["blocks"]["a"] = {"type": "step", "params": {"t0": 2.0, "before": 0.0, "after": 1.0}}
    d["metrics"] = {
        "alpha": "a.y",
        "windows": {"early": [0.0, 1.0], "mid": [1.0, 3.0], "all": [0.0, 4.0]},
        "stats": {
            "a_rms": {"signal": "a.y", "stat": "rms", "window": [1.0, 3.0]},
            "a_mean": {"signal": "a.y", "stat": "mean"},
            "road_peak": {"signal": "road.y", "stat": "peak"},
            "road_min": {"signal": "road.y", "stat": "min"},
            "road_std": {"signal": "road.y", "stat": "std", "window": [0.0, 3.0]},
        },
    }
    system = load(d)
    m = report.compute_metrics(system, simulate(system))
    v = m["variants"][0]
    # t = 0, 0.01, ..., 4 (401 samples); samples at t >= 2 are 1
    assert v["alpha"]["windows"]["early"] == 0.0
    assert v["alpha"]["windows"]["mid"] == pytest.approx(101 / 201)  # t = 1..3: 201 samples, 101 >= 2
    assert v["alpha"]["windows"]["all"] == pytest.approx(201 / 401)
    assert (v["alpha"]["min"], v["alpha"]["max"]) == (0.0, 1.0)
    assert v["stats"]["a_rms"] == pytest.approx(math.sqrt(101 / 201))
    assert v["stats"]["a_mean"] == pytest.approx(201 / 401)
    t = np.arange(401) * 0.01
    road = A_ROAD * np.sin(2 * np.pi * F_ROAD * t)
    assert v["stats"]["road_peak"] == pytest.approx(np.abs(road).max(), rel=1e-9)
    assert v["stats"]["road_min"] == pytest.approx(road.min(), rel=1e-9)
    # t = 0..3 s: 301 samples, 6 whole periods of 50 samples (sum of sin^2 = 150) plus sin(12 pi) = 0
    assert v["stats"]["road_std"] == pytest.approx(A_ROAD * math.sqrt(150 / 301), rel=1e-9)


def test_linear_fit_matches_scipy_linregress():
    rng = np.random.default_rng(3)
    x = np.linspace(0.01, 0.1, 10)
    y = 120 * x + 0.2 + 0.05 * rng.standard_normal(10)
    fit = report.linear_fit(x, y)
    ref = stats.linregress(x, y)
    assert fit["slope"] == pytest.approx(ref.slope, rel=1e-10)
    assert fit["intercept"] == pytest.approx(ref.intercept, rel=1e-8, abs=1e-12)
    assert fit["r2"] == pytest.approx(ref.rvalue**2, rel=1e-10)
    assert fit["ratio_spread"] == pytest.approx((y / x).max() / (y / x).min() - 1)


def test_fit_of_a_sweep_is_computed_and_tabled():
    system = load(
        two_cars(
            t_end=3.0,
            metrics={
                "stats": {"acc": {"signal": "car.zs_ddot", "stat": "rms", "window": [1.0, 3.0]}},
                "fit": {"x": "road.amplitude", "y": ["acc"]},
            },
            sweep={"params": {"road.amplitude": [0.01, 0.02, 0.04]}},
        )
    )
    m = report.compute_metrics(system, simulate(system))
    fit = m["fit"]["acc"]
    assert fit["r2"] > 0.999999  # a linear system: exactly proportional
    assert abs(fit["intercept"]) < 1e-4 * fit["slope"] * 0.04
    assert "fit acc" in report.format_table(m)


# --- the metrics: section, validated at load --------------------------------------------------


@pytest.mark.parametrize(
    "metrics, path, words",
    [
        ({"basline": "ref_car"}, "metrics.basline", "unknown key"),
        ({"alpha": "car.alfa"}, "metrics.alpha", "no output"),
        ({"baseline": "road"}, "metrics.baseline", "not a quarter car"),
        ({"cars": ["car", "sky"]}, "metrics.cars[1]", "not a quarter car"),
        ({"window": [5.0, 1.0]}, "metrics.window", "below its end"),
        ({"windows": {"early": [-1.0, 2.0]}, "alpha": "road.y"}, "metrics.windows.early", "before t = 0"),
        ({"stats": {"s": {"signal": "car.zs", "stat": "median"}}}, "metrics.stats.s.stat", "rms"),
        (
            {"stats": {"s": {"signal": "car.zs", "window": [2.0, 1.0]}}},
            "metrics.stats.s.window",
            "below its end",
        ),
        ({"plot": "pie"}, "metrics.plot", "paper"),
        ({"stats": {"s": {"signal": "car.zz"}}}, "metrics.stats.s.signal", "no output"),
        ({"stats": {}, "fit": {"x": "road.amplitude", "y": ["nope"]}}, "metrics", "not under stats"),
        (
            {"stats": {"s": {"signal": "car.zs"}}, "fit": {"x": "road.amplitude", "y": ["s"]}},
            "metrics.fit.x",
            "not a swept parameter",
        ),
    ],
)
def test_bad_metrics_sections_are_rejected_at_load(metrics, path, words):
    with pytest.raises(DiagramError) as ei:
        load(two_cars(metrics=metrics))
    e = ei.value
    assert e.path.startswith(path) and words in e.message, (e.path, e.message)
    assert e.line is not None and e.suggestion


def test_unknown_signal_suggests_the_closest():
    with pytest.raises(DiagramError) as ei:
        load(two_cars(metrics={"alpha": "car.zs_dott"}))
    assert "car.zs_dot" in ei.value.suggestion


# --- after_run: files, plots, degrading ------------------------------------------------------


def test_after_run_writes_json_table_and_plot(tmp_path):
    system = load(two_cars(t_end=3.0))
    res = simulate(system)
    table, lines = report.after_run(system, res, tmp_path, plots=True)
    assert "RMS body acceleration" in table and "change" in table
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["variants"][0]["cars"]["car"]["acc_rms"] > 0
    png = tmp_path / "two_cars.png"
    assert png.exists() and png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"plot: {png}" in lines and f"metrics: {tmp_path / 'metrics.json'}" in lines
    _, lines = report.after_run(system, res, tmp_path / "np", plots=False)
    assert not any(s.startswith("plot:") for s in lines)


def test_missing_signals_degrade_with_a_note(tmp_path):
    system = load(two_cars(t_end=2.0, log=["car.zs_ddot", "ref_car.*"], metrics={"alpha": "road.y"}))
    res = simulate(system)
    table, lines = report.after_run(system, res, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    v = m["variants"][0]
    assert "acc_rms" in v["cars"]["car"] and "defl_rms" not in v["cars"]["car"]
    assert any("car.deflection was not recorded" in n for n in m["notes"])
    assert any("road.y was not recorded" in n for n in m["notes"])
    assert "note:" in table
    assert any(s.startswith("plot:") for s in lines)  # still plotted what exists


def test_a_diverged_run_is_reported_not_raised(tmp_path):
    system = load(two_cars(sky=-1e7, t_end=5.0))  # negative damping: blows up
    assert simulate(system).status == "limit"  # the strut's travel bound is crossed first
    res = simulate(system, limits=False)
    assert res.status == "diverged"
    table, lines = report.after_run(system, res, tmp_path)
    text = (tmp_path / "metrics.json").read_text()
    m = json.loads(text)  # valid JSON: no NaN or Infinity
    assert "NaN" not in text and "Infinity" not in text
    assert m["status"] == "diverged" and any("diverged" in n for n in m["notes"])
    assert "diverged" in table
    assert any(s.startswith("plot:") for s in lines)


def test_windows_beyond_a_shortened_run_give_notes(tmp_path):
    d = two_cars(
        t_end=2.0,
        metrics={
            "window": [5.0, 6.0],
            "alpha": "road.y",
            "windows": {"late": [8.0, 9.0]},
            "stats": {"s": {"signal": "car.zs", "window": [3.0, 4.0]}},
        },
    )
    system = load(d)
    table, _ = report.after_run(system, simulate(system), tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert any("no samples" in n for n in m["notes"]) and "note:" in table
    assert m["variants"][0]["cars"]["car"] == {}


def test_a_broken_results_object_never_raises(tmp_path):
    system = load(two_cars(t_end=1.0))
    res = Results(
        name="x",
        t=np.zeros(0),
        signals={},
        variants=[{}],
        seeds=[0],
        dt=1e-3,
        steps=np.zeros(0),
        status="failed",
        message="boom",
    )
    table, lines = report.after_run(system, res, tmp_path)
    assert isinstance(table, str) and isinstance(lines, list)


def test_no_cars_no_section_no_report(tmp_path):
    d = {
        "name": "plain",
        "sim": {"t_end": 0.1, "dt": 0.01},
        "blocks": {"c": {"type": "constant"}, "g": {"type": "gain"}},
        "connections": [{"from": "c.y", "to": "g.u"}],
    }
    system = load(d)
    assert report.after_run(system, simulate(system), tmp_path) == ("", [])
    assert not (tmp_path / "metrics.json").exists()


def test_cli_prints_the_table_and_writes_files(tmp_path, capsys):
    import yaml

    f = tmp_path / "two.yaml"
    f.write_text(yaml.safe_dump(two_cars(t_end=2.0)))
    rc = main([str(f), "--out", str(tmp_path / "out"), "--no-rerun"])
    outp = capsys.readouterr().out
    assert rc == 0
    assert "RMS deflection [m]" in outp and "plot:" in outp
    assert (tmp_path / "out" / "metrics.json").exists() and (tmp_path / "out" / "two_cars.png").exists()


def test_a_reversed_metrics_window_is_a_diagram_error(tmp_path):
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "diagrams" / "fig8.yaml"
    text = src.read_text().replace("before: [0.0, 1.0]", "before: [5.0, 1.0]")
    assert "before: [5.0, 1.0]" in text
    (tmp_path / "subsystems").symlink_to(src.parent / "subsystems")
    bad = tmp_path / "fig8.yaml"
    bad.write_text(text)
    with pytest.raises(DiagramError) as ei:
        load(bad)
    assert "metrics.windows.before" in ei.value.path and "must be below" in str(ei.value)


def test_generic_report_draws_any_diagram_and_tables_its_signals(tmp_path):
    """A diagram without a car gets a PNG of its views (or of its blocks) and a signal table."""
    from runner import report as generic

    d = {
        "name": "plain",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {"s": {"type": "sine"}, "g": {"type": "gain", "params": {"k": 2.0}}},
        "connections": [{"from": "s.y", "to": "g.u"}],
        "views": [{"name": "gain", "signals": ["g.*"]}],
    }
    for views in (True, False):
        dd = dict(d) if views else {k: v for k, v in d.items() if k != "views"}
        system = load(dd)
        res = simulate(system)
        out = tmp_path / ("views" if views else "blocks")
        table, lines = generic.after_run(system, res, out, out / "results.npz")
        png = out / "plain_views.png"
        assert f"plot: {png}" in lines and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        row = next(ln.split() for ln in table.splitlines() if ln.split()[:1] == ["g.y"])
        # y = 2 sin(2 pi t) on [0, 1]: min -2, max 2, RMS 2 / sqrt(2) (sampled at 101 points)
        t = np.linspace(0.0, 1.0, 101)
        y = 2.0 * np.sin(2 * np.pi * t)
        assert [float(v) for v in row[1:]] == pytest.approx(
            [y.min(), y.max(), np.sqrt(np.mean(y * y))], rel=1e-3
        )
        assert not (out / "metrics.json").exists()  # no car, no metrics: section: no quarter-car report
