"""Every file in diagrams/ loads, validates and runs a few steps; the figure diagrams have the
structure the paper's figures need; a diverging paper-preset run ends cleanly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.cli import main
from runner.results import Results

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
SUBSYSTEM = DIAGRAMS / "subsystems" / "adaptive_adrc.yaml"
RUNNABLE = sorted(p for p in DIAGRAMS.rglob("*.yaml") if not {"subsystems", "studies"} & set(p.parts))
FIGURES = ("fig7", "fig8", "fig9", "fig9_linear")
PAPER_CTRL = {
    "b0": 0.15,  # the subsystem's own parameter: the ESO's and the DRS's b0
    "eso.w": 0.5,
    "nlsef.w": 0.5,
    "mit.rho": 200.0,
    "env.threshold": 0.0,
}


def rel(p: Path) -> str:
    return str(p.relative_to(DIAGRAMS))


def test_the_expected_files_exist():
    names = {rel(p) for p in RUNNABLE}
    for fig in ("fig4",) + FIGURES:
        assert f"{fig}.yaml" in names and f"paper/{fig}.yaml" in names
    assert SUBSYSTEM.exists()


@pytest.mark.parametrize("path", RUNNABLE, ids=rel)
def test_validates_on_the_command_line(path, capsys):
    assert main(["validate", str(path)]) == 0
    assert ": ok (" in capsys.readouterr().out


@pytest.mark.parametrize("path", RUNNABLE, ids=rel)
def test_runs_a_few_steps_on_floats_and_on_arrays_alike(path):
    system = load(path)
    steps = 25
    t_end = steps * system.sim.dt
    fast = simulate(path, t_end=t_end)  # float fast path (or a batch for sweeps)
    arr = simulate(load(path, t_end=t_end), scalar=False)  # arrays of shape (B,)
    assert fast.ok and arr.ok, (fast.message, arr.message)
    assert len(fast.t) == steps + 1 and fast.t[-1] == pytest.approx(t_end)
    assert set(fast.signals) == set(arr.signals)
    for name, a in fast.signals.items():
        assert a.shape[:2] == (steps + 1, system.batch)
        assert np.all(np.isfinite(a)), name
        np.testing.assert_allclose(arr.signals[name], a, rtol=1e-12, atol=1e-12, err_msg=name)


def test_the_subsystem_runs_on_its_own_in_a_harness():
    """The controller file alone, fed constant 'measurements': it loads and its outputs are finite."""
    d = {
        "name": "harness",
        "sim": {"t_end": 0.01, "dt": 2e-4},
        "blocks": {
            "a": {"type": "constant", "params": {"value": 0.5}},
            "d": {"type": "constant", "params": {"value": 0.01}},
            "ctrl": {"type": "subsystem", "file": str(SUBSYSTEM)},
        },
        "connections": [
            {"from": "a.y", "to": "ctrl.zs_ddot"},
            {"from": "a.y", "to": "ctrl.zus_ddot"},
            {"from": "d.y", "to": "ctrl.deflection"},
        ],
    }
    res = simulate(d)
    assert res.ok
    for port in ("u", "alpha", "f", "y", "zs_hat"):
        assert np.all(np.isfinite(res[f"ctrl.{port}"]))
    assert 0.0 <= res["ctrl.alpha"].min() and res["ctrl.alpha"].max() <= 1.0


@pytest.mark.parametrize("fig", FIGURES)
@pytest.mark.parametrize("preset", ["", "paper/"])
def test_figures_hold_the_passive_car_on_the_same_road(fig, preset):
    system = load(DIAGRAMS / f"{preset}{fig}.yaml")
    drv = system.driver_of()
    assert drv[("passive", "zr")] == drv[("car", "zr")]  # one road for both lines
    src = drv[("passive", "u")]
    assert system.blocks[src[0]].type_name == "constant" and system.block_params[src[0]][0].value == 0.0
    assert system.blocks["passive"].type_name == "quarter_car"  # spring + damper baseline (both plants)
    plant = "hydraulic_quarter_car" if fig == "fig9" else "quarter_car"
    assert system.blocks["car"].type_name == plant
    # the controller is the subsystem, never a copy of its blocks
    raw = yaml.safe_load((DIAGRAMS / f"{preset}{fig}.yaml").read_text())
    assert raw["blocks"]["ctrl"]["type"] == "subsystem"
    assert Path(raw["blocks"]["ctrl"]["file"]).name == "adaptive_adrc.yaml"
    assert not any(
        b["type"] in ("extended_state_observer", "kalman_filter", "mit_rule") for b in raw["blocks"].values()
    )
    # views mirror the paper's rows: acceleration, deflection, alpha
    names = [v.name for v in system.views]
    assert any("acceleration" in n for n in names) and any("deflection" in n for n in names)
    assert any(n == "alpha" for n in names)


@pytest.mark.parametrize("fig", ("fig4",) + FIGURES)
def test_paper_preset_differs_from_tuned_only_by_the_printed_numbers(fig):
    tuned = yaml.safe_load((DIAGRAMS / f"{fig}.yaml").read_text())
    paper = yaml.safe_load((DIAGRAMS / "paper" / f"{fig}.yaml").read_text())
    over = dict(paper["blocks"]["ctrl"].get("params", {}))
    base = dict(tuned["blocks"]["ctrl"].get("params", {}))
    assert {k: v for k, v in over.items() if k not in base} == PAPER_CTRL
    assert {k: over[k] for k in base} == base  # fig4's alpha = 0 kept
    assert paper["sim"] == tuned["sim"]
    for name, b in tuned["blocks"].items():
        if name in ("ctrl", "loop"):
            continue
        pb = paper["blocks"][name]
        assert pb["type"] == b["type"]
        diff = {
            k
            for k in set(b.get("params", {})) | set(pb.get("params", {}))
            if b.get("params", {}).get(k) != pb.get("params", {}).get(k)
        }
        allowed = (
            {"intensity"}
            if "road" in b["type"]
            else ({"Ps"} if b["type"] == "hydraulic_quarter_car" else set())
        )
        assert diff <= allowed, (name, diff)
        if "intensity" in diff:
            assert (b["params"]["intensity"], pb["params"]["intensity"]) == (0.5, 1.0)
        if "Ps" in diff:
            assert (b["params"]["Ps"], pb["params"]["Ps"]) == (10.3425e6, 1.0e6)
    if fig == "fig9":  # the literal wiring: the ADRC output is the valve voltage
        sysp = load(DIAGRAMS / "paper" / "fig9.yaml")
        src = sysp.driver_of()[("car", "u")]
        assert src == ("valve", "y") and sysp.driver_of()[("valve", "u")] == ("ctrl.drs", "u")
        assert sysp.block_params["valve"][0].k == 1.0
        syst = load(DIAGRAMS / "fig9.yaml")
        assert syst.driver_of()[("car", "u")] == ("loop", "u")
        assert syst.driver_of()[("loop", "F_ref")] == ("ctrl.drs", "u")


def test_subsystem_defaults_are_the_tuned_preset():
    system = load(DIAGRAMS / "fig7.yaml")
    p = {k: system.block_params[k][0] for k in system.blocks}
    assert p["ctrl.eso"].b0 == p["ctrl.drs"].b0 == pytest.approx(1 / 285 + 1 / 41, rel=2e-3)
    assert (p["ctrl.eso"].w, p["ctrl.nlsef"].w) == (3.0, 2.0)
    assert (p["ctrl.mit"].rho, p["ctrl.env"].wc, p["ctrl.env"].threshold) == (2.0, 4.0, 2.3)
    assert p["ctrl.kf"].sigma_pseudo == 0.01
    assert (p["ctrl.lpf"].K, p["ctrl.lpf"].tau) == (0.1, 0.1)  # T_{K,w} = 0.1 / (0.1 s + 1), as printed
    assert p["ctrl.kf"].sample_time == 1e-3 and system.sim.dt == 2e-4 and system.sim.solver == "rk4"


SENSORS = (("acc_s", "car.zs_ddot", 0.05), ("acc_us", "car.zus_ddot", 0.05), ("pot", "car.deflection", 5e-4))


def _sensor_noise(seed: int, sets: dict | None = None) -> dict[str, np.ndarray]:
    """(measurement - true signal) / std of the three sensors over fig7's first 0.2 s."""
    res = simulate(load(DIAGRAMS / "fig7.yaml", seed=seed, t_end=0.2, sets=sets or {}), backend="python")
    return {s: (res[f"ctrl.{s}.m"][:, 0] - res[true][:, 0]) / std for s, true, std in SENSORS}


def test_the_run_seed_drives_the_sensor_noise_unless_a_diagram_pins_it():
    """No sensor of the subsystem pins a seed: two run seeds give two noise realisations (each a
    standard normal sequence), a seed pinned from the diagram (--set) gives one for every run seed."""
    one, two = _sensor_noise(1), _sensor_noise(2)
    for s, w in one.items():
        assert w.size == 1001 and abs(w.mean()) < 4 / np.sqrt(w.size) and abs(w.std() - 1) < 0.1, s
        assert np.corrcoef(w, two[s])[0, 1] < 0.15, s  # independent draws, not one stream
        assert np.corrcoef(w, one["acc_s" if s != "acc_s" else "pot"])[0, 1] < 0.15, s
    pin = {f"ctrl.{s}.seed": 11 + i for i, (s, _, _) in enumerate(SENSORS)}
    p1, p2 = _sensor_noise(1, pin), _sensor_noise(2, pin)
    for s in p1:
        np.testing.assert_allclose(p1[s], p2[s], rtol=0, atol=1e-9)  # the same draws up to rounding
        assert np.corrcoef(p1[s], one[s])[0, 1] < 0.15


def _paper_fig9(tmp_path_factory, *extra: str):
    key = "paper_fig9" + "".join(extra)
    if key not in _RUNS:
        import contextlib
        import io

        out = tmp_path_factory.mktemp("paper_fig9") / "out"
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = main([str(DIAGRAMS / "paper" / "fig9.yaml"), "--out", str(out), "--no-rerun", *extra])
        _RUNS[key] = (rc, std.getvalue(), err.getvalue(), out)
    return _RUNS[key]


_RUNS: dict = {}


def test_paper_fig9_stops_at_a_bound_before_it_diverges(tmp_path_factory):
    """With the guard rails the run-away stops at the first physical bound it crosses (the load
    pressure past the 10 bar supply, or the 0.3 m travel), well before the floats overflow."""
    rc, out_text, err_text, out = _paper_fig9(tmp_path_factory)
    _rc, _o, _e, through = _paper_fig9(tmp_path_factory, "--no-limits")
    assert rc == 1 and len(err_text.splitlines()) == 1 and "limit crossed" in err_text
    res = Results.load(out / "results.npz")
    diverged = Results.load(through / "results.npz")
    assert res.status == "limit" and res.stop_block == "car" and res.stop_time < diverged.stop_time
    # the data up to the stop are those of the run that goes on (the check only stops it)
    n = len(res.t)
    np.testing.assert_array_equal(res["car.zs"], diverged["car.zs"][:n])
    dP, travel = np.abs(res["car.dP"][:, 0]), np.abs(res["car.deflection"][:, 0])
    assert (dP[-1] > 1.0e6) != (travel[-1] > 0.3)  # one bound, crossed at the last sample kept
    assert np.all(dP[:-1] <= 1.0e6) and np.all(travel[:-1] <= 0.3)
    assert json.loads((out / "metrics.json").read_text())["status"] == "limit"


def test_diverging_paper_fig9_ends_cleanly(tmp_path_factory):
    """The paper's printed numbers on the hydraulic plant (10 bar, valve fed by the ADRC) diverge
    (--no-limits: run through the bounds): the run stops with exit code 1, says when and in which
    block, and keeps its data."""
    rc, out_text, err_text, out = _paper_fig9(tmp_path_factory, "--no-limits")
    assert rc == 1
    res = Results.load(out / "results.npz")
    assert res.status == "diverged"
    assert 0.5 < res.stop_time < 20.0 and f"t = {res.stop_time:.4g}" in err_text
    assert res.stop_block and f"block {res.stop_block}" in err_text
    assert len(res.t) > 1000 and res.t[-1] <= res.stop_time
    assert np.all(np.isfinite(res["car.zs"])) and np.all(np.isfinite(res["passive.zs"]))
    # the data show the run-away long before the floats overflow: the strut travel passes 0.2 m
    travel = np.abs(res["car.deflection"][:, 0])
    assert travel.max() > 0.2 and res.t[np.argmax(travel > 0.2)] < res.stop_time - 1.0
    assert (out / "metrics.json").exists() and (out / "fig9_paper.png").exists()
    assert "metrics over" in out_text and "diverged" in out_text


def test_diverging_paper_fig9_names_the_port(tmp_path_factory):
    _rc, _out, _err, out = _paper_fig9(tmp_path_factory, "--no-limits")
    res = Results.load(out / "results.npz")
    assert res.stop_port
