"""Recorded studies: ``blockrun study ... --record [SEED]`` writes record_<variant>.rrd with
every seed's signals, their mean and 95 % band, the variant's parameters and seeds as recording
properties; read back with rerun's own reader."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main

NOISY = """\
name: noisy
sim: {t_end: 0.2, dt: 0.001, seed: 3}
blocks:
  src: {type: sine, params: {amplitude: 2.0, frequency_hz: 1.5}}
  acc: {type: accelerometer, params: {std: 0.3}}
connections:
  - {from: src.y, to: acc.a}
"""

STUDY = """\
name: noisy_study
diagram: noisy.yaml
seeds: {test: [5, 7]}
variants:
  std: {acc.std: [0.1, 0.4]}
reference: std_0.1
signals: {signal: acc.m}
measures: [rms]
"""


@pytest.fixture
def study(tmp_path: Path) -> Path:
    (tmp_path / "noisy.yaml").write_text(NOISY)
    p = tmp_path / "study.yaml"
    p.write_text(STUDY)
    return p


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """(entity -> values sorted by step, property name -> {field: value})."""
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    series: dict[str, list] = {}
    props: dict[str, dict] = {}
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        if ent.startswith("/__properties/"):
            row = rb.to_pylist()[-1]
            props[ent.rsplit("/", 1)[1]] = {k: v for k, v in row.items() if not k.startswith("rerun.")}
            continue
        if ch.is_static or "step" not in rb.schema.names:
            continue
        steps = rb.column("step").to_numpy()
        vals = pc.list_flatten(rb.column("Scalars:scalars")).to_numpy()
        series.setdefault(ent, []).append((steps, vals))
    out = {}
    for ent, parts in series.items():
        steps = np.concatenate([s for s, _ in parts])
        vals = np.concatenate([v for _, v in parts])
        out[ent] = vals[np.argsort(steps, kind="stable")]
    return out, props


def test_record_writes_every_seed_the_mean_and_band_and_the_parameters(study, tmp_path):
    out = tmp_path / "o"
    assert main(["study", str(study), "--out", str(out), "--no-plots", "-q", "--record"]) == 0
    files = sorted(p.name for p in out.glob("*.rrd"))
    assert files == ["record_std_0.1.rrd", "record_std_0.4.rrd"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(files) <= set(manifest["files"])  # committed with the study, checksummed
    series, props = _read(out / "record_std_0.4.rrd")
    seeds = (5, 6, 7)
    assert {f"/seed_{s}/acc/m" for s in seeds} <= set(series)
    per = np.vstack([series[f"/seed_{s}/acc/m"] for s in seeds])
    assert per.shape == (3, 201) and not np.array_equal(per[0], per[1])  # the seeds differ
    mean = per.mean(axis=0)
    half = 1.96 * per.std(axis=0, ddof=1) / math.sqrt(3)
    np.testing.assert_allclose(series["/mean/acc/m"], mean, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(series["/band_lo/acc/m"], mean - half, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(series["/band_hi/acc/m"], mean + half, rtol=1e-9, atol=1e-12)
    assert props["study"]["variant"] == ["std_0.4"] and props["study"]["seeds"] == [5, 6, 7]
    assert props["params"]["acc.std"] == [0.4]
    # a seed's recorded series is what a plain run of that seed and variant gives
    run = tmp_path / "r"
    argv = [str(tmp_path / "noisy.yaml"), "--seed", "6", "--set", "acc.std=0.4", "--out", str(run)]
    assert main([*argv, "--no-rerun", "--no-plots", "-q"]) == 0
    assert np.array_equal(np.load(run / "results.npz")["acc.m"][:, 0], series["/seed_6/acc/m"])


def test_record_one_seed_writes_only_that_seed(study, tmp_path):
    out = tmp_path / "o"
    assert main(["study", str(study), "--out", str(out), "--no-plots", "-q", "--record", "6"]) == 0
    series, props = _read(out / "record_std_0.1.rrd")
    assert set(series) == {"/seed_6/acc/m", "/mean/acc/m"}  # one seed: its mean is itself, no band
    assert np.array_equal(series["/mean/acc/m"], series["/seed_6/acc/m"])
    assert props["study"]["seeds"] == [6]


def test_record_a_seed_the_study_does_not_run_is_one_line_exit_2(study, tmp_path, capsys):
    assert main(["study", str(study), "--out", str(tmp_path / "o"), "-q", "--record", "99"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--record '99' is no seed of this study" in err and "5..7" in err
    assert not (tmp_path / "o" / "study.json").exists()


def test_a_whole_number_parameter_is_recorded_as_a_float_as_a_runs_recording_has_it(tmp_path):
    """The catalog serves study and run recordings in one table: a field typed int in one and float in
    the other is dropped, so every number is a float in both."""
    (tmp_path / "noisy.yaml").write_text(NOISY)
    p = tmp_path / "study.yaml"
    p.write_text(
        STUDY.replace(
            "  std: {acc.std: [0.1, 0.4]}\nreference: std_0.1", "  whole: {acc.std: 1}\nreference: whole"
        )
    )
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--no-plots", "-q", "--record", "--seeds", "5:5"]) == 0
    _, props = _read(out / "record_whole.rrd")
    got = props["params"]["acc.std"]
    assert got == [1.0] and type(got[0]) is float
    run = tmp_path / "r"
    assert (
        main([str(tmp_path / "noisy.yaml"), "--set", "acc.std=1", "--out", str(run), "--no-plots", "-q"]) == 0
    )
    _, run_props = _read(run / "noisy.rrd")
    assert run_props["params"]["acc.std"] == got and type(run_props["params"]["acc.std"][0]) is float
