"""blockrun tune: a tiny diagram (a quarter car with extra damping u = k (zs' - zus'), k < 0), tiny budget.

The objective values are checked against single runs whose RMS values are computed here by hand
(numpy on the recorded signals), the search result against a brute-force scan of the same
objective, a run-away candidate against the rule (worst objective, the rest of its batch intact),
and the resume against a search that is not allowed to simulate.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import simulate
from runner.cli import main
from runner.study import tune as tune_mod
from runner.study.spec import load_study

DIAGRAM = """\
name: damped
sim: {t_end: 1.5, dt: 0.001, solver: rk4, seed: 1}
blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  car:     {type: quarter_car}
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
  k:       {type: gain, params: {k: 0.0}}
connections:
  - {from: iso.zr, to: car.zr}
  - {from: iso.zr, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: car.deflection_rate, to: k.u}
  - {from: k.y, to: car.u}
"""

STUDY = """\
name: damped_study
diagram: damped.yaml
seeds: {{train: [1, 2], test: [5, 6]}}
baseline: passive
car: car
variants:
  adaptive: {{}}
  stiff: {{k.k: -2000.0}}
measures: [rms_acc, rms_defl]
objective: {{all.rms_acc: 1.0, all.rms_defl: 1.0}}
limits: {{car.deflection: 0.2}}
tune:
  k.k: [{lo}, {hi}]
"""


def _files(tmp_path: Path, lo=-3000.0, hi=400.0) -> Path:
    (tmp_path / "damped.yaml").write_text(DIAGRAM)
    s = tmp_path / "study.yaml"
    s.write_text(STUDY.format(lo=lo, hi=hi))
    return s


def _by_hand(tmp_path: Path, k: float, seed: int) -> float:
    """The objective of one run, from its recorded signals: RMS ratios to the passive car."""
    res = simulate(tmp_path / "damped.yaml", sets={"k.k": k}, seed=seed)
    assert res.status == "ok"

    def rms(sig):
        a = np.asarray(res[sig][:, 0], float)
        return math.sqrt(float(np.mean(a * a)))

    return rms("car.zs_ddot") / rms("passive.zs_ddot") + rms("car.deflection") / rms("passive.deflection")


def test_evaluate_equals_single_runs_measured_by_hand(tmp_path):
    study = load_study(_files(tmp_path))
    task = tune_mod._reference_task(study, [1, 2], None, None, ())
    cands = [{"k.k": -500.0}, {"k.k": 0.0}, {"k.k": -1500.0}]
    obj, per_seed, failed, batches = tune_mod.evaluate(
        task, {"all.rms_acc": 1.0, "all.rms_defl": 1.0}, cands, [1, 2]
    )
    assert batches == [6] and failed == {}
    for c, row in zip(cands, per_seed):
        for s, v in zip([1, 2], row):
            assert v == pytest.approx(_by_hand(tmp_path, c["k.k"], s), rel=1e-12)
    assert obj == pytest.approx([np.mean(r) for r in per_seed], rel=1e-15)
    assert per_seed[1] == pytest.approx([2.0, 2.0], rel=1e-12)  # k = 0 is the passive car


def test_runaway_candidate_gets_the_worst_objective_and_the_rest_of_the_batch_runs(tmp_path):
    study = load_study(_files(tmp_path))
    task = tune_mod._reference_task(study, [1, 2], None, None, ())
    w = {"all.rms_acc": 1.0, "all.rms_defl": 1.0}
    # k = 1e5 is a damping of 535 - 1e5 N s/m: the body mode grows as exp(175 t), runs away
    obj, per_seed, failed, _ = tune_mod.evaluate(
        task, w, [{"k.k": -800.0}, {"k.k": 1e5}, {"k.k": 0.0}], [1, 2]
    )
    assert obj[1] == tune_mod.FAILED_OBJECTIVE
    assert set(failed) == {"1:1", "1:2"}
    alone, per_alone, _, _ = tune_mod.evaluate(task, w, [{"k.k": -800.0}, {"k.k": 0.0}], [1, 2])
    assert [obj[0], obj[2]] == alone and [per_seed[0], per_seed[2]] == per_alone


def test_tune_finds_the_scan_minimum_writes_log_preset_and_test_study(tmp_path):
    s = _files(tmp_path)
    out = tmp_path / "out"
    preset = tmp_path / "tuned" / "damped_tuned.yaml"
    rc = main(
        [
            "tune",
            str(s),
            "--out",
            str(out),
            "--maxiter",
            "4",
            "--population",
            "6",
            "--preset",
            str(preset),
            "-q",
        ]
    )
    assert rc == 0
    lines = (out / "tune_log.jsonl").read_text().splitlines()
    head, gens = json.loads(lines[0]), [json.loads(x) for x in lines[1:]]
    assert head["space"] == ["k.k"] and len(gens) == 5  # the initial population + 4 generations
    assert all(len(g["candidates"]) == 6 and g["batches"] == [12] for g in gens)
    best = json.loads((out / "best.json").read_text())
    seen = [o for g in gens for o in g["objective"]]
    assert best["objective"] == min(seen)
    # an independent scan of the objective (single runs, RMS by hand) on the train seeds
    grid = np.linspace(-3000.0, 400.0, 35)
    scan = [np.mean([_by_hand(tmp_path, k, sd) for sd in (1, 2)]) for k in grid]
    assert best["objective"] <= min(scan) * (1 + 2e-3)
    # the preset is the figure with the value as its parameter; it runs and gives that objective
    data = yaml.safe_load(preset.read_text())
    assert data["blocks"]["k"]["params"]["k"] == best["best"]["k.k"]
    assert data["name"] == "damped_tuned"
    # the test-seed study ran on the preset, both variants on the test seeds
    sj = json.loads((out / "test" / "study.json").read_text())
    assert sj["seeds"] == [5, 6] and set(sj["objective"]) == {"adaptive", "stiff"}
    k_best = best["best"]["k.k"]
    assert sj["objective"]["adaptive"][0] == pytest.approx(_by_hand(tmp_path, k_best, 5), rel=1e-12)


def test_resume_replays_the_log_without_simulating(tmp_path, monkeypatch):
    s = _files(tmp_path)
    out = tmp_path / "out"
    args = [
        "tune",
        str(s),
        "--out",
        str(out),
        "--population",
        "5",
        "--no-test",
        "-q",
        "--preset",
        str(tmp_path / "p.yaml"),
        "--force",  # the second and third runs replace the preset of the first
    ]
    assert main(args + ["--maxiter", "2"]) == 0
    first = json.loads((out / "best.json").read_text())

    def boom(*a, **k):
        raise AssertionError("a logged generation was simulated again")

    monkeypatch.setattr(tune_mod, "_simulate", boom)
    assert main(args + ["--maxiter", "2", "--resume"]) == 0
    again = json.loads((out / "best.json").read_text())
    assert again["best_exact"] == first["best_exact"] and again["computed"] == 0
    monkeypatch.undo()
    assert main(args + ["--maxiter", "3", "--resume"]) == 0  # one more generation is computed
    more = json.loads((out / "best.json").read_text())
    assert more["computed"] == 1 and more["objective"] <= first["objective"]
    assert len((out / "tune_log.jsonl").read_text().splitlines()) == 1 + 3 + 1


def test_bad_tune_section_is_one_line_exit_2(tmp_path, capsys):
    s = _files(tmp_path, lo=5.0, hi=1.0)
    assert main(["tune", str(s), "--no-test", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tune.k.k" in err[0] and "low < high" in err[0]


def test_threads_change_no_objective_and_a_bad_count_is_one_line(tmp_path, monkeypatch, capsys):
    """The same candidates under numba on 1 and 2 threads: the same objectives, bit for bit."""
    monkeypatch.setenv("BLOCKRUN_BACKEND", "numba")
    study = load_study(_files(tmp_path))
    w = {"all.rms_acc": 1.0, "all.rms_defl": 1.0}
    cands = [{"k.k": -500.0}, {"k.k": 0.0}, {"k.k": -1500.0}]
    got = {}
    for threads in (1, 2):
        task = tune_mod._reference_task(study, [1, 2], None, None, (), threads)
        assert task.threads == threads
        got[threads] = tune_mod.evaluate(task, w, cands, [1, 2])[:2]
    assert got[1] == got[2] and got[1][1][1] == pytest.approx([2.0, 2.0], rel=1e-12)  # k = 0: passive
    assert main(["tune", str(_files(tmp_path)), "--no-test", "-q", "--threads", "x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--threads x" in err[0]


def test_the_shipped_tune_ranges_stay_on_the_compiled_loop(tmp_path, monkeypatch):
    """Before: a range over ctrl.kf.sigma_pseudo made the filter's prepared matrix R differ across
    the batch and dropped the whole search to the Python backend. A generation of candidates at
    both ends of every shipped range is one batch the numba backend takes: planning it (every
    parameter split into per-scenario arrays and constants) raises no NotCompilable, only that
    the loop is not cached yet (nothing is compiled here)."""
    from runner.backends.numba_backend import NotCached, compile_numba

    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path / "cache"))
    for name in ("tradeoff_fig9.yaml", "tradeoff_fig9_linear.yaml"):
        study = load_study(Path(__file__).resolve().parents[1] / "diagrams" / "studies" / name)
        space = tune_mod.load_space(study)
        assert "ctrl.kf.sigma_pseudo" in space.names
        task = tune_mod._reference_task(study, [1, 2], 0.01, None, ())
        ends = [space.values([b[0] for b in space.bounds()]), space.values([b[1] for b in space.bounds()])]
        scen = [tune_mod._Scenario(c, s, cand) for c, cand in enumerate(ends) for s in (1, 2)]
        system = tune_mod._batch_system(task, scen)
        assert system.batch == 4 and system.n_groups == 1
        r = [system.block_params["ctrl.kf"][i] for i in range(4)]
        assert r[0] != r[2]  # the filter's parameters do differ across the batch
        with pytest.raises(NotCached):
            compile_numba(system, only_cached=True)
