"""The study file, its expansion and the numbers of the table (no simulation runs here)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from blocks.quarter_car_report import bump_window
from runner.cli import main
from runner.measures import ObjectiveUndefined, lti_filter, measure_values, objective
from runner.study.plan import make_plan
from runner.study.spec import load_study, parse_seed_range
from runner.study.summary import mean_ci, paired

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "diagrams" / "studies"

BASE = """\
name: t
diagram: {diagram}
seeds: {{train: [1, 4], test: [10, 19]}}
switch: {{fixed_alpha: [ctrl.alpha_sw.fixed]}}
variants:
  adaptive: {{}}
  alpha: {{fixed_alpha: [0.0, 0.25, 1.0]}}
windows: {{plain: [0.0, 0.5], bumps: bumps}}
measures: [rms_acc, rms_defl, peak_defl, rms_tyre]
objective: {{plain.rms_acc: 1.0, all.peak_defl: 1.0}}
"""


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text.format(diagram=ROOT / "diagrams" / "fig9_linear.yaml") if "{diagram}" in text else text)
    return p


def test_shipped_studies_expand_to_adaptive_and_five_fixed_alphas():
    for f in ("tradeoff_fig9.yaml", "tradeoff_fig9_linear.yaml"):
        st = load_study(STUDIES / f)
        assert [v.name for v in st.variants] == [
            "adaptive",
            "alpha_0",
            "alpha_0.25",
            "alpha_0.5",
            "alpha_0.75",
            "alpha_1",
        ]
        v = st.variants[2]
        assert v.sets["ctrl.alpha_sw.fixed"] == 0.25 and "ctrl.alpha_sw.fixed" not in st.variants[0].sets
        # the seed varies the sensor noise too: the subsystem pins no sensor seed, so no study
        # needs to unpin them (tests/test_study_switch.py checks the subsystem files)
        assert not any(k.endswith(".seed") for v in st.variants for k in v.sets)
        assert st.seeds() == list(range(1000, 1100))
        assert st.seeds("train") == list(range(1, 21))
        assert st.diagram_path.exists()


def test_plan_cuts_seeds_into_fixed_chunks_per_variant(tmp_path):
    st = load_study(write(tmp_path, BASE))
    plan = make_plan(st, list(range(100)), chunk=30)
    assert len(plan.tasks) == 4 * 4
    sizes = [len(t.seeds) for t in plan.tasks if t.variant == "alpha_0.25"]
    assert sizes == [30, 30, 30, 10]
    assert [s for t in plan.tasks if t.variant == "adaptive" for s in t.seeds] == list(range(100))
    # the bump window comes from the bump block: first start (7 s) to the end of the last
    # bump (11 s + 5 m / 15 m/s)
    assert plan.windows["adaptive"]["bumps"] == (7.0, 11.0 + 5.0 / 15.0)
    assert plan.tasks[0].log == sorted(
        [
            "car.zs_ddot",
            "car.deflection",
            "car.tire_force",
            "passive.zs_ddot",
            "passive.deflection",
            "passive.tire_force",
        ]
    )


def test_bump_window_of_explicit_bumps():
    from blocks.road import BumpRoad

    p = BumpRoad.Params.model_validate(
        {"bumps": [2.0, {"t1": 5.0, "duration": 0.5}, {"t1": 3.0, "length": 30.0}], "v": 10.0, "length": 4.0}
    )
    assert bump_window(p) == (2.0, 6.0)  # 2 + 0.4, 5 + 0.5, 3 + 3.0


@pytest.mark.parametrize(
    "patch, where, words",
    [
        ("mesures: [rms_acc]\n", "s.yaml:11: mesures:", "unknown key"),
        ("", "s.yaml:9: measures[1]:", "unknown measure 'rms_deflection'; did you mean 'rms_defl'"),
        ("", "objective.bumps.rms_tyree:", "no window.measure"),
        ("", "variants.alpha:", "unknown parameter 'fixd'"),
        ("", "variants.alpha.fixed_alph:", "neither a diagram parameter"),
        ("", "seeds.test", "must not exceed"),
        ("", "windows.plain", "must start at t >= 0"),
        ("", "windows.bumps:", "no bump_road block"),
    ],
)
def test_bad_study_is_one_line_with_file_line_path_and_exit_2(tmp_path, capsys, patch, where, words):
    text = BASE
    if "measures[1]" in where:
        text = text.replace("rms_defl, peak", "rms_deflection, peak")
    elif "objective" in where:
        text = text.replace("all.peak_defl", "bumps.rms_tyree")
    elif "variants.alpha:" in where:
        text = text.replace("ctrl.alpha_sw.fixed]", "ctrl.alpha_sw.fixd]")
    elif "fixed_alph" in where:
        text = text.replace("{fixed_alpha: [0.0", "{fixed_alph: [0.0")
    elif "seeds" in where:
        text = text.replace("[10, 19]", "[19, 10]")
    elif "windows.plain" in where:
        text = text.replace("[0.0, 0.5]", "[0.5, 0.5]")
    elif "windows.bumps" in where:
        text = text.replace("bumps: bumps", "bumps: road")
    p = write(tmp_path, text + patch)
    rc = main(["study", str(p), "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and where in err and words in err, err
    assert "Traceback" not in err


def test_reference_must_be_a_variant(tmp_path, capsys):
    p = write(tmp_path, BASE + "reference: adaptiv\n")
    assert main(["study", str(p), "-q"]) == 2
    err = capsys.readouterr().err
    assert "reference:" in err and "'adaptiv'" in err and "alpha_0.25" in err


def test_command_line_seed_range():
    assert parse_seed_range("1000:1099") == (1000, 1099)
    assert parse_seed_range("7") == (7, 7)
    from runner.errors import DiagramError

    for bad in ("5:3", "a:b", "1:2:3", "-1:4"):
        with pytest.raises(DiagramError, match="--seeds"):
            parse_seed_range(bad)


def test_an_unregistered_measure_is_an_error_naming_the_registered_ones(tmp_path, capsys):
    """A measure no library registered (a missing blocks/comfort.py leaves rms_acc_wk out)."""
    p = write(tmp_path, BASE.replace("rms_tyre]", "rms_tyre, rms_acc_wq]"))
    assert main(["study", str(p), "-q"]) == 2
    err = capsys.readouterr().err
    assert "s.yaml:" in err and "measures[4]:" in err and "'rms_acc_wq'" in err and "rms_acc_wk" in err


# --- numbers ---------------------------------------------------------------------------------


def test_measures_of_sines_in_windows():
    dt = 1e-3
    t = np.arange(0, 4.0 + dt / 2, dt)
    A, f = 0.3, 2.0  # whole periods in each window: RMS A / sqrt(2), peak A
    sig = {
        "acc": A * np.sin(2 * np.pi * f * t),
        "defl": np.where(t < 2.0, 0.01, -0.05) + 0 * t,
        "tyre": 100.0 + 0 * t,
        "alpha": np.clip(t - 3.0, 0.0, 1.0),
    }
    v = measure_values(
        t,
        sig,
        ["rms_acc", "rms_defl", "peak_defl", "rms_tyre", "mean_alpha", "max_alpha"],
        {"a": (0.0, 1.5), "b": (2.0, 4.0)},
    )
    assert v["a.rms_acc"] == pytest.approx(A / math.sqrt(2), rel=1e-3)
    assert v["all.rms_acc"] == pytest.approx(A / math.sqrt(2), rel=1e-3)
    assert v["a.peak_defl"] == 0.01 and v["b.peak_defl"] == 0.05 and v["all.peak_defl"] == 0.05
    n_a, n_b = round(2.0 / dt), round(2.0 / dt) + 1  # t < 2 and 2 <= t <= 4
    assert v["all.rms_defl"] == pytest.approx(math.sqrt((n_a * 1e-4 + n_b * 25e-4) / (n_a + n_b)), rel=1e-12)
    assert v["b.rms_tyre"] == 100.0
    assert v["b.max_alpha"] == 1.0 and v["a.max_alpha"] == 0.0
    assert v["b.mean_alpha"] == pytest.approx(0.25, abs=1e-3)  # 0 on [2, 3], ramp 0..1 on [3, 4]


def test_lti_filter_of_a_first_order_lag_gives_its_gain_on_a_sine():
    """With 1 / (s / wc + 1) the filtered RMS of a sine is |H(j w)| A / sqrt 2."""
    wc = 2 * np.pi * 3.0
    sys_ = (np.array([[-wc]]), np.array([[wc]]), np.array([[1.0]]), np.array([[0.0]]))
    dt, A, f = 2e-4, 1.5, 5.0
    t = np.arange(0, 6.0 + dt / 2, dt)
    y = lti_filter(sys_, A * np.sin(2 * np.pi * f * t), dt)[t >= 2.0]
    gain = 1.0 / abs(1j * 2 * np.pi * f / wc + 1.0)
    assert math.sqrt(np.mean(y * y)) == pytest.approx(gain * A / math.sqrt(2), rel=1e-4)


def test_objective_is_the_weighted_sum_of_ratios():
    vals = {"a.x": 2.0, "b.y": 3.0}
    base = {"a.x": 4.0, "b.y": 2.0}
    assert objective(vals, base, {"a.x": 1.0, "b.y": 0.5}) == 0.5 + 0.75
    with pytest.raises(ObjectiveUndefined, match="a.x"):  # no value: an error, never a score
        objective({"a.x": None, "b.y": 3.0}, base, {"a.x": 1.0})
    with pytest.raises(ObjectiveUndefined, match="passive"):
        objective(vals, {"a.x": 0.0}, {"a.x": 1.0})
    assert objective(vals, {}, {"a.x": 1.0, "b.y": 2.0}) == 2.0 + 6.0  # no passive run: the values


def test_paired_counts_failures_as_losses_and_uses_the_exact_sign_test():
    ref = [1.0, 1.0, 1.0, None, 2.0, 1.0, None, 1.0, 1.0, 1.0]
    oth = [2.0, 2.0, 0.5, 1.0, 2.0, None, None, 3.0, 3.0, 3.0]
    c = paired(ref, oth)
    # wins: seeds 0, 1, 5 (other failed), 7, 8, 9; losses: 2, 3 (ref failed); ties: 4 (equal), 6 (both failed)
    assert (c["wins"], c["losses"], c["ties"], c["n"]) == (6, 2, 2, 10)
    n, k = 8, 2  # two-sided exact binomial test, p = 1/2: 2 P(X <= 2)
    p = 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    assert c["p_sign"] == pytest.approx(p, rel=1e-12)


def test_mean_ci_is_the_student_t_interval():
    x = [1.0, 2.0, 3.0, 4.0, 5.0]
    m, lo, hi, n = mean_ci(x + [None])
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # t(0.975, 4) s / sqrt(n)
    assert (m, n) == (3.0, 5)
    assert lo == pytest.approx(3.0 - half, rel=1e-12) and hi == pytest.approx(3.0 + half, rel=1e-12)


def test_lti_filter_is_the_exact_response_to_a_signal_linear_between_samples():
    """Against scipy.signal.lsim (first-order hold, from rest) with a 4th-order band-pass."""
    from scipy import signal

    A, B, C, D = signal.tf2ss(*signal.butter(2, [2 * np.pi * 0.4, 2 * np.pi * 20.0], "bandpass", analog=True))
    dt = 2e-4
    a = np.random.default_rng(5).normal(size=(20000, 2)) + 3.0  # a start off zero, two columns
    t = np.arange(a.shape[0]) * dt
    ref = np.column_stack([signal.lsim((A, B, C, D), a[:, j], t)[1] for j in range(2)])
    y = lti_filter((A, B, C, D), a, dt)
    assert np.max(np.abs(y - ref)) <= 1e-10 * np.max(np.abs(ref))
    assert np.array_equal(lti_filter((A, B, C, D), a[:, 1], dt), y[:, 1])  # a column alone: the same


def test_every_shipped_study_loads_and_plans():
    """Each quarter-car file in diagrams/studies/ is a valid study against its diagram."""
    files = sorted(STUDIES.glob("*.yaml"))
    assert [f.name for f in files] == ["pid_tf_study.yaml", "tradeoff_fig9.yaml", "tradeoff_fig9_linear.yaml"]
    for f in files[1:]:
        st = load_study(f)
        plan = make_plan(st, st.seeds())
        assert len(plan.tasks) == 6 and all(len(t.seeds) == 100 for t in plan.tasks)
        assert plan.windows["adaptive"] == {"plain": (0.0, 7.0), "bumps": (7.0, 11.0 + 5.0 / 15.0)}


def test_a_diagram_that_sweeps_already_is_refused(tmp_path, capsys):
    p = write(tmp_path, BASE.format(diagram=ROOT / "diagrams" / "fig4.yaml"))
    assert main(["study", str(p), "-q"]) == 2
    err = capsys.readouterr().err
    assert "s.yaml:2: diagram:" in err and "has a sweep: section" in err


def test_a_study_file_is_read_as_strictly_as_a_diagram(tmp_path, capsys):
    """Study files go through the same strict reader as diagrams: a duplicate key is one line, exit 2."""
    f = tmp_path / "dup.yaml"
    f.write_text("name: a\ndiagram: ../fig9.yaml\nname: b\n", encoding="utf-8")
    assert main(["study", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{f}:3" in err and "duplicate key 'name'" in err
