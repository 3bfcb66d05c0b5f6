"""The measure registry (runner/measures.py): generic measures against numpy by hand, the report
and the study computing with the same registered functions, the Wk weighting unchanged by its
cheaper form, and a study of a diagram that is no quarter car (diagrams/studies/pid_tf_study.yaml)
against plain runs of the same variants."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main
from runner.measures import MEASURES, get_measure, measure_values, register_measure

ROOT = Path(__file__).resolve().parents[1]


def test_generic_measures_of_a_known_step_response():
    """y = 1 - exp(-t) cos(3 t) against r = 1, every value worked out with numpy independently."""
    dt = 1e-3
    t = np.arange(0.0, 8.0 + dt / 2, dt)
    y = 1.0 - np.exp(-t) * np.cos(3.0 * t)
    r = np.ones_like(t)
    names = ["rms", "peak", "mean", "max", "min", "std", "rms_error", "iae", "overshoot", "settling_time"]
    v = measure_values(t, {"signal": y, "reference": r}, names, {"late": (4.0, 8.0)})
    e = y - r
    assert v["all.rms_error"] == pytest.approx(math.sqrt(np.mean(e * e)), rel=1e-14)
    assert v["all.rms"] == pytest.approx(math.sqrt(np.mean(y * y)), rel=1e-14)
    assert v["all.iae"] == pytest.approx(np.trapezoid(np.abs(e), t), rel=1e-12)
    # the first peak of 1 - e^-t cos 3t: dy/dt = e^-t (cos 3t + 3 sin 3t) = 0 at tan 3t = -1/3
    tp = (math.pi - math.atan(1.0 / 3.0)) / 3.0
    assert v["all.overshoot"] == pytest.approx(-math.exp(-tp) * math.cos(3 * tp), abs=1e-6)
    assert v["all.peak"] == pytest.approx(1.0 - math.exp(-tp) * math.cos(3 * tp), abs=1e-6)
    assert (
        v["all.max"] == v["all.peak"] and v["all.min"] == 0.0 and v["all.mean"] == pytest.approx(np.mean(y))
    )
    out = np.flatnonzero(np.abs(e) > 0.02)
    assert v["all.settling_time"] == pytest.approx(t[out[-1] + 1], abs=1e-12)
    assert 3.0 < v["all.settling_time"] < 4.5  # the e^-t envelope reaches 2 % near t = 3.9
    late = t >= 4.0 - 1e-12
    assert v["late.std"] == pytest.approx(np.std(y[late]), rel=1e-12)


def test_a_measure_that_cannot_be_computed_is_none_never_a_number():
    t = np.linspace(0.0, 1.0, 11)
    flat = np.ones_like(t)
    v = measure_values(t, {"signal": flat, "reference": flat}, ["overshoot", "rms"], {"none": (2.0, 3.0)})
    assert v["all.overshoot"] is None  # no step: no overshoot to speak of
    assert v["none.rms"] is None  # a window without samples
    nan = flat.copy()
    nan[3] = np.nan
    assert measure_values(t, {"signal": nan}, ["rms"], {})["all.rms"] is None


def test_a_library_measure_registers_by_name_and_the_study_can_name_it(tmp_path):
    register_measure("test_p2p", ("signal",), lambda x: float(np.ptp(x["signal"])), "-", "peak to peak")
    try:
        t = np.linspace(0, 1, 5)
        assert (
            measure_values(t, {"signal": np.array([0, 3, -1, 2, 0.0])}, ["test_p2p"], {})["all.test_p2p"]
            == 4.0
        )
        assert get_measure("test_p2p").label == "peak to peak"
    finally:
        MEASURES.pop("test_p2p")
    with pytest.raises(ValueError, match="measure name"):
        register_measure("../x", ("signal",), lambda x: 0.0, "-", "bad")


def test_the_study_does_not_import_blocks():
    for f in (ROOT / "runner" / "study").glob("*.py"):
        text = f.read_text()
        assert "from blocks" not in text and "import blocks" not in text, f


def test_the_report_computes_with_the_registered_functions(tmp_path):
    """metrics.json's acc_rms / defl_peak / tire_rms are the study's rms_acc / peak_defl / rms_tyre
    of the same samples (one function each), and equal numpy's RMS of results.npz."""
    d = ROOT / "diagrams" / "fig9_linear.yaml"
    out = tmp_path / "r"
    assert main([str(d), "--t-end", "0.5", "--out", str(out), "--no-rerun", "--no-plots", "-q"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    res = np.load(out / "results.npz")
    car = m["cars"][0]
    vals = m["variants"][0]["cars"][car]
    t = res["t"]
    sig = {"acc": res[f"{car}.zs_ddot"][:, 0], "defl": res[f"{car}.deflection"][:, 0]}
    sig["tyre"] = res[f"{car}.tire_force"][:, 0]
    study = measure_values(t, sig, ["rms_acc", "peak_defl", "rms_tyre"], {})
    assert vals["acc_rms"] == study["all.rms_acc"]
    assert vals["defl_peak"] == study["all.peak_defl"]
    assert vals["tire_rms"] == study["all.rms_tyre"]
    assert vals["acc_rms"] == pytest.approx(math.sqrt(np.mean(sig["acc"] ** 2)), rel=1e-14)


def _old_wk_weighted(a: np.ndarray, dt: float) -> np.ndarray:
    """The study's Wk filter as it was (runner/study/measures.py before issue 18), kept to show
    the cheaper form gives the same numbers: a complex power per mode and sample on every call."""
    from scipy import signal
    from scipy.linalg import expm

    from blocks.comfort import wk_filter_ss

    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in wk_filter_ss())
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[n, n + 1] = A, B[:, 0], 1.0 / dt
    E = expm(M * dt)
    phi, g0, g1 = E[:n, :n], E[:n, n : n + 1], E[:n, n + 1 : n + 2]
    Bd, Dd = phi @ g1 + g0 - g1, D + C @ g1
    lam, V = np.linalg.eig(phi)
    b = np.linalg.solve(V, Bd[:, 0].astype(complex))
    c = C[0].astype(complex) @ V
    start = -c * np.linalg.solve(V, g1[:, 0].astype(complex))
    u = np.asarray(a, float)
    k = np.arange(u.shape[0])
    free = np.zeros(u.shape[0])
    y = float(Dd[0, 0]) * u
    for p_i, r_i, s_i in zip(lam, c * b, start):
        y = y + signal.lfilter([0.0, r_i], [1.0, -p_i], u, axis=0).real
        free += (s_i * p_i**k).real
    return y + (free if u.ndim == 1 else free[:, None]) * u[0]


def test_wk_weighting_is_unchanged_by_caching_and_equals_lsim():
    from scipy import signal

    from blocks.comfort import wk_filter_ss, wk_weighted

    dt = 1e-3
    a = np.random.default_rng(3).normal(size=(20001, 3)) + 0.7  # starts off zero: the start state counts
    old = _old_wk_weighted(a, dt)
    new = wk_weighted(a, dt)
    again = wk_weighted(a, dt)  # from the cache
    scale = np.max(np.abs(old))
    assert np.max(np.abs(new - old)) <= 1e-12 * scale
    assert np.array_equal(new, again)
    assert np.array_equal(wk_weighted(a[:, 2], dt), new[:, 2])
    t = np.arange(a.shape[0]) * dt
    ref = signal.lsim(wk_filter_ss(), a[:, 0], t)[1]
    assert np.max(np.abs(new[:, 0] - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_a_study_of_a_pid_loop_gives_what_plain_runs_of_its_variants_give(tmp_path):
    """diagrams/studies/pid_tf_study.yaml (no quarter car, generic measures) against numpy on the
    results.npz of ``blockrun run pid_tf.yaml --set kp.k=K`` of every variant."""
    study = ROOT / "diagrams" / "studies" / "pid_tf_study.yaml"
    out = tmp_path / "st"
    assert main(["study", str(study), "--out", str(out), "--no-plots", "-q"]) == 0
    data = json.loads((out / "study.json").read_text())
    assert list(data["variants"]) == ["kp_2", "kp_8", "kp_20"] and data["seeds"] == [1]
    assert data["passive"] == {}
    for name, k in (("kp_2", 2.0), ("kp_8", 8.0), ("kp_20", 20.0)):
        run = tmp_path / name
        argv = [str(ROOT / "diagrams" / "examples" / "pid_tf.yaml"), "--set", f"kp.k={k}", "--t-end", "10"]
        assert main([*argv, "--out", str(run), "--no-rerun", "--no-plots", "-q"]) == 0
        res = np.load(run / "results.npz")
        t, y, r = res["t"], res["plant.y"][:, 0], res["ref.y"][:, 0]
        got = {key.split(".", 1)[1]: vals[0] for key, vals in data["measures"][name].items()}
        e = y - r
        assert got["rms_error"] == pytest.approx(math.sqrt(np.mean(e * e)), rel=1e-12)
        assert got["iae"] == pytest.approx(np.trapezoid(np.abs(e), t), rel=1e-12)
        assert got["overshoot"] == pytest.approx(
            max(0.0, y.max() - 1.0), rel=1e-12, abs=1e-15
        )  # y(0) = 0, r = 1
        assert got["peak"] == pytest.approx(np.abs(y).max(), rel=1e-15)
        outside = np.flatnonzero(np.abs(y - 1.0) > 0.02)
        assert got["settling_time"] == pytest.approx(t[outside[-1] + 1], abs=1e-12)
        assert data["objective"][name][0] == pytest.approx(got["iae"] + got["overshoot"], rel=1e-12)
    # a lower gain overshoots more here (the saturated start winds the integrator up longer)
    ov = {n: data["measures"][n]["all.overshoot"][0] for n in data["variants"]}
    assert ov["kp_2"] > ov["kp_8"]
