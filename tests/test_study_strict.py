"""A study file is checked at load as strictly as a diagram (issue 18): sizes bounded, booleans
are no numbers, sim.* keys a variant cannot set are refused, windows lie within the run, an
objective that cannot be computed is an error. Every bad input is one line, exit 2, and fails
before anything runs (each of these cases ran, hung or ran out of memory before)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "diagrams" / "examples" / "pid_tf.yaml"

BASE = f"""\
name: s
diagram: {PID}
seeds: {{test: [1, 2]}}
t_end: 1.0
variants:
  kp: {{kp.k: [4.0, 8.0]}}
reference: kp_8
signals: {{signal: plant.y, reference: ref.y}}
windows: {{early: [0.0, 0.5]}}
measures: [rms_error, overshoot]
objective: {{early.rms_error: 1.0, all.overshoot: 1.0}}
"""


def _study(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


def _one_line_exit_2(capsys, argv: list[str], *words: str, within: float = 20.0) -> str:
    t0 = time.perf_counter()
    rc = main(argv)
    took = time.perf_counter() - t0
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert took < within, f"took {took:.1f} s: the check must come before any run"
    return err


@pytest.mark.parametrize(
    "old, new, words",
    [
        (
            "seeds: {test: [1, 2]}",
            "seeds: {test: [0, 1000000000000]}",
            ("s.yaml:3:", "bounds.runs", "raise bounds"),
        ),
        ("seeds: {test: [1, 2]}", "seeds: {test: [0, 1.0e12]}", ("seeds.test[1]", "integer")),
        ("seeds: {test: [1, 2]}", "seeds: {test: [true, 3]}", ("seeds.test[0]", "boolean")),
        ("early.rms_error: 1.0", "early.rms_error: true", ("objective.early.rms_error", "boolean")),
        ("t_end: 1.0", "t_end: true", ("t_end", "boolean")),
        ("[0.0, 0.5]}", "[false, 0.5]}", ("windows.early", "boolean")),
        ("measures: [rms_error, overshoot]", "measures: []", ("measures", "at least 1")),
        ("measures: [rms_error, overshoot]", "measures: [rms_error, rms_error]", ("measures[1]", "twice")),
        ("kp: {kp.k: [4.0, 8.0]}", "kp: {kp.k: [4.0, 8.0], sim.seed: 7}", ("variants.kp.sim.seed", "seeds:")),
        (
            "kp: {kp.k: [4.0, 8.0]}",
            "kp: {kp.k: [4.0, 8.0], sim.t_end: 3}",
            ("variants.kp.sim.t_end", "t_end:"),
        ),
        ("reference: kp_8", "reference: kp_8\noverrides: {sim.dt: 0.01}", ("overrides.sim.dt", "dt:")),
        ("[0.0, 0.5]}", "[0.0, 1.5]}", ("s.yaml:9:", "windows.early", "ends after", "t_end = 1 s")),
        ("t_end: 1.0", "t_end: 1.0\nbounds: {chunk_mb: 0.01}", ("chunk:", "bounds.chunk_mb")),
        ("t_end: 1.0", "t_end: 1.0\nbounds: {scenario_steps: 1000}", ("bounds:", "scenario-steps")),
        ("t_end: 1.0", "t_end: 1.0\nbounds: {runs: 3}", ("bounds.runs", "at most 1 seeds")),
        (
            "signals: {signal: plant.y, reference: ref.y}",
            "signals: {signal: plant.yy, reference: ref.y}",
            ("signals.signal", "'plant.yy'"),
        ),
        (
            "signals: {signal: plant.y, reference: ref.y}",
            "signals: {signal: plant.y}",
            ("'reference'", "signals: {reference:"),
        ),
    ],
)
def test_bad_study_input_is_one_line_exit_2_before_any_run(tmp_path, capsys, old, new, words):
    assert old in BASE
    p = _study(tmp_path, BASE.replace(old, new))
    _one_line_exit_2(capsys, ["study", str(p), "--out", str(tmp_path / "o"), "-q"], *words)
    assert not (tmp_path / "o" / "study.json").exists()


def test_a_million_variant_grid_is_refused_at_once(tmp_path, capsys):
    grid = "kp: {kp.k: [" + ", ".join(str(float(i)) for i in range(1000)) + "], ki.k: ["
    grid += ", ".join(str(float(i)) for i in range(1000)) + "]}"
    p = _study(tmp_path, BASE.replace("kp: {kp.k: [4.0, 8.0]}", grid))
    _one_line_exit_2(
        capsys, ["study", str(p), "-q"], "variants.kp", "1000000 combinations", "bounds.variants", within=5
    )


def test_a_huge_command_line_seed_range_is_refused_without_building_it(tmp_path, capsys):
    p = _study(tmp_path, BASE)
    _one_line_exit_2(
        capsys, ["study", str(p), "--seeds", "0:100000000", "-q"], "--seeds", "bounds.runs", within=5
    )


def test_t_end_shortening_the_run_drops_the_windows_past_it_with_a_note(tmp_path, capsys):
    p = _study(tmp_path, BASE.replace("[0.0, 0.5]}", "[0.0, 0.8]}"))
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--t-end", "0.5"]) == 0
    err = capsys.readouterr().err
    assert (
        "note: window early [0, 0.8] s ends after --t-end 0.5 s" in err and "objective terms dropped" in err
    )
    data = json.loads((out / "study.json").read_text())
    assert data["objective_terms"] == {"all.overshoot": 1.0}
    assert "early.rms_error" not in data["measures"]["kp_8"]
    # the objective left is the overshoot alone, a number on every seed
    assert data["objective"]["kp_8"] == data["measures"]["kp_8"]["all.overshoot"]
    assert all(v is not None for v in data["objective"]["kp_8"])


def test_t_end_leaving_no_objective_term_is_an_error(tmp_path, capsys):
    p = _study(tmp_path, BASE.replace("all.overshoot: 1.0", "early.overshoot: 1.0"))
    _one_line_exit_2(
        capsys, ["study", str(p), "--t-end", "0.25", "-q"], "objective", "every objective term", "--t-end"
    )


def test_tune_never_sees_a_study_whose_windows_are_past_the_run(tmp_path, capsys):
    """Before: tune scored every candidate 1000 ("ok") and wrote that preset."""
    p = _study(tmp_path, BASE.replace("[0.0, 0.5]}", "[0.0, 5.0]}") + "tune: {kp.k: [1.0, 20.0]}\n")
    _one_line_exit_2(
        capsys, ["tune", str(p), "--out", str(tmp_path / "t"), "--seeds", "1:1"], "windows.early", "t_end"
    )
    assert not (tmp_path / "t" / "best.json").exists()


def test_run_set_sim_seed_is_the_run_seed(tmp_path):
    """``blockrun run --set sim.seed=7`` runs seed 7, as ``--seed 7`` does (another seed differs)."""
    from runner.api import simulate

    text = """\
name: noisy
sim: {t_end: 0.2, dt: 0.001, seed: 3}
blocks:
  src: {type: sine, params: {amplitude: 2.0, frequency_hz: 1.5}}
  acc: {type: accelerometer, params: {std: 0.3}}
connections:
  - {from: src.y, to: acc.a}
"""
    d = tmp_path / "noisy.yaml"
    d.write_text(text)
    runs = {}
    for name, argv in {"set": ["--set", "sim.seed=7"], "seed": ["--seed", "7"], "three": []}.items():
        assert main(["run", str(d), *argv, "--out", str(tmp_path / name), "--no-plots", "-q"]) == 0
        runs[name] = np.load(tmp_path / name / "results.npz")["acc.m"]
    assert np.array_equal(runs["set"], runs["seed"])
    assert not np.array_equal(runs["set"], runs["three"])
    direct = simulate(str(d), seed=3)
    assert np.array_equal(np.asarray(direct["acc.m"]), runs["three"])


def test_tune_with_t_end_scores_only_the_terms_within_the_run(tmp_path, capsys):
    """Before: every candidate scored 1000 ("ok") when windows lay past --t-end."""
    from runner.study.tune import FAILED_OBJECTIVE

    text = BASE.replace("[0.0, 0.5]}", "[0.0, 0.8]}") + "tune: {kp.k: [2.0, 20.0]}\n"
    p = _study(tmp_path, text)
    out = tmp_path / "t"
    argv = ["tune", str(p), "--out", str(out), "--seeds", "1:1", "--t-end", "0.5"]
    argv += ["--maxiter", "1", "--population", "5", "--no-test", "--preset", str(out / "p.yaml")]
    assert main(argv) == 0
    assert "objective terms dropped" in capsys.readouterr().err
    gens = [json.loads(x) for x in (out / "tune_log.jsonl").read_text().splitlines()[1:]]
    seen = [o for g in gens for o in g["objective"]]
    assert seen and all(o < FAILED_OBJECTIVE for o in seen)
    assert json.loads((out / "best.json").read_text())["objective"] == min(seen)


def test_tune_refuses_an_objective_no_run_can_give(tmp_path, capsys):
    """Before: a settling time past the end of every run scored 1000 for every candidate, exit 0,
    "best objective 1000" and a preset written. Now: exit 1, one line naming why, nothing tuned."""
    text = BASE.replace(
        "measures: [rms_error, overshoot]", "measures: [rms_error, overshoot, settling_time]"
    ).replace("objective: {early.rms_error: 1.0, all.overshoot: 1.0}", "objective: {all.settling_time: 1.0}")
    text = text.replace("t_end: 1.0", "t_end: 0.3") + "tune: {kp.k: [2.0, 20.0]}\n"
    text = text.replace("windows: {early: [0.0, 0.5]}\n", "")
    p = _study(tmp_path, text)
    out = tmp_path / "t"
    preset = tmp_path / "p.yaml"
    argv = ["tune", str(p), "--out", str(out), "--seeds", "1:1", "--maxiter", "3", "--population", "5"]
    rc = main([*argv, "--no-test", "--preset", str(preset)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1, err
    last = err[-1]
    assert last.startswith("error: ") and "no candidate" in last and "settling_time" in last, err
    assert "Traceback" not in "\n".join(err)
    assert not preset.exists() and not (out / "best.json").exists()
    assert not list(out.glob("*_tuned.yaml"))
    gens = [json.loads(x) for x in (out / "tune_log.jsonl").read_text().splitlines()[1:]]
    assert len(gens) == 1  # stopped after the initial population, not after the whole search


SHIPPED = ROOT / "diagrams" / "studies" / "tradeoff_fig9_linear.yaml"


@pytest.mark.parametrize(
    "old, new, words",
    [
        ("test: [1000, 1099]", "test: [true, 1099]", ("seeds.test[0]", "boolean")),
        ("bumps.peak_defl: 1.0", "bumps.peak_defl: true", ("objective.bumps.peak_defl", "boolean")),
        (
            "measures: [rms_acc, rms_acc_wk, rms_defl, peak_defl, rms_tyre, mean_alpha, max_alpha]",
            "measures: []",
            ("measures", "at least 1"),
        ),
        ("adaptive: {}", "adaptive: {sim.seed: 7}", ("variants.adaptive.sim.seed", "seeds:")),
        ("plain: [0.0, 7.0]", "plain: [0.0, 70.0]", ("windows.plain", "ends after", "t_end = 20 s")),
    ],
)
def test_the_shipped_quarter_car_study_is_held_to_the_same_rules(tmp_path, capsys, old, new, words):
    text = SHIPPED.read_text()
    assert old in text
    p = tmp_path / "q.yaml"
    p.write_text(
        text.replace(old, new).replace(
            "diagram: ../fig9_linear.yaml", f"diagram: {ROOT / 'diagrams' / 'fig9_linear.yaml'}"
        )
    )
    _one_line_exit_2(capsys, ["study", str(p), "--out", str(tmp_path / "o"), "-q"], *words, within=60)


def test_an_objective_term_without_a_value_is_null_with_a_note_never_a_score(tmp_path):
    """A loop that has not settled by t_end has no settling time: its objective is null."""
    text = BASE.replace("measures: [rms_error, overshoot]", "measures: [rms_error, settling_time]")
    text = text.replace(
        "objective: {early.rms_error: 1.0, all.overshoot: 1.0}", "objective: {all.settling_time: 1.0}"
    )
    p = _study(tmp_path, text.replace("t_end: 1.0", "t_end: 0.3").replace("[0.0, 0.5]}", "[0.0, 0.2]}"))
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "-q", "--no-plots"]) == 0
    data = json.loads((out / "study.json").read_text())
    assert data["measures"]["kp_8"]["all.settling_time"] == [None, None]
    assert data["objective"]["kp_8"] == [None, None]
    assert any("all.settling_time has no value" in n and "kp_8 seed 1" in n for n in data["notes"])
