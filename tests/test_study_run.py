"""Studies that run: numbers equal to single `blockrun DIAGRAM --seed S --set ...` runs, the same
whatever the workers, resumed without recomputing, retried when a worker dies, failed seeds marked.

Short runs (t_end 0.3-0.5 s, dt 1 ms) keep this fast; the equality holds for any length.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from runner.api import load, simulate
from runner.cli import main
from runner.results import Results
from runner.study.batch import DIE_ONCE_ENV
from runner.study.cli import run_study
from runner.study.measures import measure_values

ROOT = Path(__file__).resolve().parents[1]
ESCAPE = ROOT / "tests" / "data" / "study" / "escape.yaml"
SHORT = ["--t-end", "0.5", "--dt", "0.001"]

STUDY = """\
name: small
diagram: {diagram}
seeds: {{test: [3, 4]}}
switch: {{fixed_alpha: [ctrl.alpha_sw.fixed]}}
variants:
  adaptive: {{ctrl.env.threshold: 0.05}}
  alpha: {{fixed_alpha: [0.0, 1.0]}}
windows: {{plain: [0.0, 0.25]}}
measures: [rms_acc, rms_defl, peak_defl, rms_tyre, max_alpha]
objective: {{plain.rms_acc: 1.0, all.peak_defl: 1.0, all.rms_tyre: 0.5}}
chunk: {chunk}
"""


def study_file(
    tmp_path: Path, diagram: str = "fig9_linear.yaml", chunk: int = 3, name: str = "s.yaml"
) -> Path:
    p = tmp_path / name
    p.write_text(STUDY.format(diagram=ROOT / "diagrams" / diagram, chunk=chunk))
    return p


def single_run(tmp_path: Path, diagram: Path, seed: int, sets: dict) -> Results:
    """`blockrun DIAGRAM --seed S --set ...` through the command line; its results.npz."""
    out = tmp_path / f"single_{diagram.stem}_{seed}_{abs(hash(json.dumps(sets, sort_keys=True)))}"
    argv = [str(diagram), "--seed", str(seed), *SHORT, "--out", str(out), "--no-rerun", "--no-plots", "-q"]
    for k, v in sets.items():
        argv += ["--set", f"{k}={'null' if v is None else v}"]
    rc = main(argv)
    assert rc in (0, 1)
    return Results.load(out / "results.npz"), json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("diagram", ["fig9_linear.yaml", "fig9.yaml"])
def test_every_number_equals_the_single_run_of_that_seed_and_variant(tmp_path, diagram):
    out = run_study(study_file(tmp_path, diagram), tmp_path / "o", t_end=0.5, dt=0.001, plots=False)
    data = json.loads((tmp_path / "o" / "study.json").read_text())
    assert data == json.loads(json.dumps(out["data"]))
    assert data["seeds"] == [3, 4] and not data.get("failed")
    for v, sets in data["variants"].items():
        for i, seed in enumerate(data["seeds"]):
            res, metrics = single_run(tmp_path, ROOT / "diagrams" / diagram, seed, sets)
            t = res.t
            car = {
                "acc": res["car.zs_ddot"][:, 0],
                "defl": res["car.deflection"][:, 0],
                "tyre": res["car.tire_force"][:, 0],
                "alpha": res["ctrl.alpha"][:, 0],
            }
            mine = measure_values(
                t, car, ["rms_acc", "rms_defl", "peak_defl", "rms_tyre", "max_alpha"], {"plain": (0.0, 0.25)}
            )
            for k, val in mine.items():
                assert data["measures"][v][k][i] == val, (v, seed, k)
            # and the whole-run measures as runner/report.py prints them for that run
            m = metrics["variants"][0]["cars"]
            assert data["measures"][v]["all.rms_acc"][i] == m["car"]["acc_rms"]
            assert data["measures"][v]["all.rms_defl"][i] == m["car"]["defl_rms"]
            assert data["measures"][v]["all.peak_defl"][i] == m["car"]["defl_peak"]
            assert data["measures"][v]["all.rms_tyre"][i] == m["car"]["tire_rms"]
            assert data["passive"]["all.rms_acc"][i] == m["passive"]["acc_rms"]
            assert data["passive"]["all.rms_tyre"][i] == m["passive"]["tire_rms"]
            o = (
                data["measures"][v]["plain.rms_acc"][i] / data["passive"]["plain.rms_acc"][i]
                + data["measures"][v]["all.peak_defl"][i] / data["passive"]["all.peak_defl"][i]
                + 0.5 * data["measures"][v]["all.rms_tyre"][i] / data["passive"]["all.rms_tyre"][i]
            )
            assert data["objective"][v][i] == pytest.approx(o, rel=1e-15)
    # fixed alpha really is fixed; the adaptive one (low threshold) moves; seeds differ in noise
    assert data["measures"]["alpha_1"]["all.max_alpha"] == [1.0] * 2
    assert data["measures"]["alpha_0"]["all.max_alpha"] == [0.0] * 2
    assert max(data["measures"]["adaptive"]["all.max_alpha"]) > 0.0
    assert len(set(data["passive"]["all.rms_acc"])) == 2


def test_numbers_are_the_same_whatever_the_workers_and_chunks(tmp_path):
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    serial = run_study(study_file(tmp_path, chunk=2), tmp_path / "a", **kw)
    pooled = run_study(study_file(tmp_path, chunk=2), tmp_path / "b", workers=2, **kw)
    assert (tmp_path / "a" / "study.json").read_bytes() == (tmp_path / "b" / "study.json").read_bytes()
    # another cut (chunks of 1 seed) changes nothing either
    other = run_study(study_file(tmp_path, chunk=1), tmp_path / "c", **kw)
    assert other["data"]["measures"] == serial["data"]["measures"] == pooled["data"]["measures"]
    assert len(list((tmp_path / "c" / "chunks").glob("*.json"))) == 2 * 3


def test_resume_keeps_saved_chunks_and_reruns_only_the_missing(tmp_path):
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    st = study_file(tmp_path, chunk=1)
    run_study(st, tmp_path / "o", **kw)
    chunks = sorted((tmp_path / "o" / "chunks").glob("*.json"))
    assert [c.name for c in chunks][:2] == ["adaptive__0000.json", "adaptive__0001.json"]
    # mark a saved chunk (a value nobody computes, its checksum rewritten to match) and delete
    # another: resume must keep the mark
    saved = json.loads(chunks[0].read_text())
    saved["result"]["outcomes"][0]["values"]["all.rms_acc"] = 12345.0
    chunks[0].write_text(json.dumps(saved))
    chunks[0].with_suffix(".sha256").write_text(hashlib.sha256(chunks[0].read_bytes()).hexdigest())
    chunks[3].unlink()
    lines: list[str] = []
    out = run_study(st, tmp_path / "o", resume=True, log=lines.append, **kw)
    assert any(f"resume: {len(chunks) - 1} of {len(chunks)} chunks" in s for s in lines)
    assert sum("seeds" in s and "elapsed" in s for s in lines) == 1  # one chunk run again
    assert out["data"]["measures"]["adaptive"]["all.rms_acc"][0] == 12345.0
    assert chunks[3].exists()
    # a changed study (another end time) does not match the saved fingerprints: all run again
    out = run_study(st, tmp_path / "o", resume=True, **dict(kw, t_end=0.2))
    assert out["data"]["sim"]["t_end"] == 0.2
    assert out["data"]["measures"]["adaptive"]["all.rms_acc"][0] != 12345.0
    # without --resume everything is computed afresh
    fresh = run_study(st, tmp_path / "o", **kw)
    assert fresh["data"]["measures"]["adaptive"]["all.rms_acc"][0] != 12345.0


def test_a_chunk_whose_worker_dies_is_retried(tmp_path, monkeypatch):
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    marker = tmp_path / "died"
    monkeypatch.setenv(DIE_ONCE_ENV, str(marker))
    lines: list[str] = []
    out = run_study(study_file(tmp_path, chunk=1), tmp_path / "o", workers=2, log=lines.append, **kw)
    assert marker.exists()  # a worker did die
    monkeypatch.delenv(DIE_ONCE_ENV)
    ref = run_study(study_file(tmp_path, chunk=1), tmp_path / "r", **kw)
    assert out["data"] == ref["data"]


ESCAPE_STUDY = """\
name: escape
diagram: {diagram}
seeds: {{test: [1, 8]}}
variants:
  noisy: {{}}
  calm: {{noise.std: 1.0}}
reference: calm
measures: [rms_acc, peak_defl]
objective: {{all.rms_acc: 1.0}}
limits: {limits}
chunk: 8
"""


def test_a_seed_that_diverges_is_marked_failed_and_the_rest_of_its_batch_still_counts(tmp_path):
    # without the strut's travel bound (which the escaping car crosses first) x diverges
    p = tmp_path / "e.yaml"
    text = ESCAPE_STUDY.format(diagram=ESCAPE, limits="{}")
    p.write_text(text.replace("noisy: {}", "noisy: {car.travel_limit: .inf}"))
    out = run_study(p, tmp_path / "o", plots=False)
    data = out["data"]
    free = {"car.travel_limit": float("inf")}
    singles = {s: simulate(load(ESCAPE, seed=s, sets=free)) for s in range(1, 9)}
    diverged = {s for s, r in singles.items() if r.status != "ok"}
    assert diverged and len(diverged) < 8  # the test diagram must give both kinds
    assert set(map(int, data["failed"]["noisy"])) == diverged
    assert "calm" not in data["failed"]
    for s in diverged:
        f = data["failed"]["noisy"][str(s)]
        assert f["status"] == "diverged" and f["time"] == singles[s].stop_time
        assert f["signal"] == f"{singles[s].stop_block}.{singles[s].stop_port}"
    for i, s in enumerate(data["seeds"]):
        val = data["measures"]["noisy"]["all.rms_acc"][i]
        if s in diverged:
            assert val is None and data["objective"]["noisy"][i] is None
        else:
            a = singles[s]["car.zs_ddot"][:, 0]
            assert val == float(np.sqrt(np.mean(a * a)))
    # a failed seed is a loss for the variant that failed it
    comp = json.loads((tmp_path / "o" / "table.json").read_text())["paired"]["noisy"]["objective"]
    assert comp["wins"] >= len(diverged)
    assert "noisy: failed on" in out["table"]


def test_a_seed_that_crosses_a_limit_is_marked_failed(tmp_path):
    singles = {s: simulate(load(ESCAPE, seed=s, sets={"noise.std": 1.0})) for s in range(1, 9)}
    peaks = {s: float(np.max(np.abs(r["passive.deflection"][:, 0]))) for s, r in singles.items()}
    lim = float(np.median(list(peaks.values())))
    p = tmp_path / "e.yaml"
    p.write_text(ESCAPE_STUDY.format(diagram=ESCAPE, limits=f"{{passive.deflection: {lim!r}}}"))
    data = run_study(p, tmp_path / "o", plots=False)["data"]
    over = {s for s, pk in peaks.items() if pk > lim}
    assert over and set(map(int, data["failed"]["calm"])) == over
    for s in over:
        f = data["failed"]["calm"][str(s)]
        a = np.abs(singles[s]["passive.deflection"][:, 0])
        assert f["status"] == "limit" and f["signal"] == "passive.deflection"
        assert f["time"] == float(singles[s].t[int(np.argmax(a > lim))])


def test_command_line_writes_study_json_table_and_front_plot(tmp_path, capsys):
    st = study_file(tmp_path, chunk=2)
    rc = main(["study", str(st), "--out", str(tmp_path / "o"), "--seeds", "7:8", *SHORT])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "adaptive vs" in printed and "alpha_0" in printed
    data = json.loads((tmp_path / "o" / "study.json").read_text())
    assert data["seeds"] == [7, 8]
    assert set(data) >= {"study", "diagram", "seeds", "variants", "measures", "passive", "objective"}
    assert data["diagram"].endswith("fig9_linear.yaml")
    assert (tmp_path / "o" / "front.png").stat().st_size > 1000
    assert (tmp_path / "o" / "table.txt").read_text().startswith("study small")


def test_a_variant_that_changes_the_road_is_noted_and_its_objective_uses_its_own_passive(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text(f"""\
name: road
diagram: {ESCAPE}
seeds: {{test: [1, 2]}}
variants:
  calm: {{noise.std: 1.0}}
  rough: {{noise.std: 1.0, iso.Gq: 2.0e-3}}
reference: calm
measures: [rms_acc]
objective: {{all.rms_acc: 1.0}}
""")
    data = run_study(p, tmp_path / "o", t_end=0.2, plots=False)["data"]
    assert data["notes"] and "rough" in data["notes"][0]
    for i, s in enumerate(data["seeds"]):
        res = simulate(load(ESCAPE, seed=s, t_end=0.2, sets={"noise.std": 1.0, "iso.Gq": 2.0e-3}))
        car, base = res["car.zs_ddot"][:, 0], res["passive.zs_ddot"][:, 0]
        assert data["objective"]["rough"][i] == float(np.sqrt(np.mean(car * car))) / float(
            np.sqrt(np.mean(base * base))
        )


def test_threads_reach_every_batch_and_the_python_backend_notes_them_once(tmp_path, monkeypatch, capsys):
    """``--threads 2``: each chunk's batch is compiled with 2 threads under numba (the thread
    count changes no number: tests/test_numba_backend.py); under Python one note, 1 thread."""
    import runner.api
    from runner.study.plan import make_plan
    from runner.study.spec import load_study

    real, asked = runner.api.compile_with, []

    def spy(system, backend=None, *, threads=None, **kw):
        asked.append(threads)
        return real(system, "python", **kw)  # the numbers of the Python reference, fast

    monkeypatch.setattr(runner.api, "compile_with", spy)
    monkeypatch.setenv("BLOCKRUN_BACKEND", "numba")
    said: list[str] = []
    run_study(
        study_file(tmp_path, chunk=2),
        tmp_path / "a",
        t_end=0.3,
        dt=0.001,
        plots=False,
        threads=2,
        log=said.append,
    )
    assert asked == [2] * 3 and "2 threads per batch" in said[0]  # 3 variants, one chunk each
    monkeypatch.setenv("BLOCKRUN_BACKEND", "python")
    plan = make_plan(load_study(study_file(tmp_path)), [3, 4], threads=2)
    assert plan.threads == 1 and {t.threads for t in plan.tasks} == {1}
    assert plan.notes == ["note: threads 2 not used: the Python backend runs on one thread"]
    assert main(["study", str(study_file(tmp_path)), "--threads", "0", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--threads 0: the number of threads is a whole number, at least 1" in err[0]
