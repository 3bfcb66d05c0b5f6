"""A scenario that fails in a batch is masked; the others carry on (runner.watch), both backends.

The escape diagram (tests/data/study/escape.yaml) drives a car with x' = x^2 - 1 + w: on some
seeds the noise pushes x over +1 and it blows up in finite time. Each column of a seed sweep is
compared with that seed's own run: the same samples up to its stop, NaN after it, and the same
status, time, block and signal.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.cli import main
from runner.results import Results

ROOT = Path(__file__).resolve().parents[1]
ESCAPE = ROOT / "tests" / "data" / "study" / "escape.yaml"
SEEDS = list(range(1, 9))
FREE = {"car.travel_limit": float("inf")}  # no travel bound: the escaping car diverges
BACKENDS = ["python", "numba"]


def _sweep(seeds, sets=None, **sim):
    data = yaml.safe_load(ESCAPE.read_text())
    data["sweep"] = {"mode": "zip", "params": {"sim.seed": list(seeds)}}
    data["sim"].update(sim)
    return load(data, sets=sets or {})


def _singles(seeds, backend, sets=None):
    return {s: simulate(load(ESCAPE, seed=s, sets=sets or {}), backend=backend) for s in seeds}


def _same_as_single(batch: Results, i: int, single: Results) -> None:
    """Column i of the batch is the single run's samples, then NaN; its status is the run's."""
    n = len(single.t)
    st = batch.variant_status[i]
    assert st["status"] == single.status
    assert st["time"] == single.stop_time and st["block"] == single.stop_block
    assert st["port"] == single.stop_port
    if batch.batch > 1:  # the batch's message names the variant
        assert st["message"].replace(f" (variant {i})", "").replace(f", variant {i}", "") == single.message
    for name, a in single.signals.items():
        np.testing.assert_array_equal(batch[name][:n, i], a[:, 0], err_msg=f"{name}, seed {batch.seeds[i]}")
        assert np.isnan(batch[name][n:, i]).all(), f"{name} after the stop of seed {batch.seeds[i]}"


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_diverging_seed_is_masked_and_the_others_run_to_the_end(backend):
    singles = _singles(SEEDS, backend, FREE)
    failed = [s for s, r in singles.items() if not r.ok]
    assert failed and len(failed) < len(SEEDS)  # the diagram gives both kinds
    assert all(singles[s].status == "diverged" for s in failed)
    batch = simulate(_sweep(SEEDS, FREE), backend=backend)
    assert len(batch.t) == len(singles[next(s for s in SEEDS if s not in failed)].t)  # ran to the end
    for i, s in enumerate(SEEDS):
        _same_as_single(batch, i, singles[s])
    assert batch.status == "diverged"
    assert batch.message.startswith(f"{len(failed)} of {len(SEEDS)} variants stopped early (the others ran")
    first = min(failed, key=lambda s: singles[s].stop_time)
    assert batch.stop_time == singles[first].stop_time


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_limit_crossed_in_one_scenario_does_not_stop_the_others(backend):
    singles = _singles(SEEDS, backend)  # the travel bound 0.3 m is crossed before x diverges
    failed = [s for s, r in singles.items() if not r.ok]
    assert failed and all(singles[s].status == "limit" for s in failed)
    batch = simulate(_sweep(SEEDS), backend=backend)
    for i, s in enumerate(SEEDS):
        _same_as_single(batch, i, singles[s])
        if s in failed:  # the crossing sample is kept, as in the single run
            row = len(singles[s].t) - 1
            assert abs(batch["car.deflection"][row, i]) > 0.3


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_batch_in_which_every_scenario_fails_stops_at_the_last_stop(backend):
    failing = [s for s, r in _singles(SEEDS, backend, FREE).items() if not r.ok]
    singles = _singles(failing, backend, FREE)
    batch = simulate(_sweep(failing, FREE), backend=backend)
    assert len(batch.t) == max(len(r.t) for r in singles.values())  # the longest kept
    for i, s in enumerate(failing):
        _same_as_single(batch, i, singles[s])


def test_no_limits_runs_a_crossing_scenario_through():
    batch = simulate(_sweep(SEEDS), limits=False, backend="python")
    free = simulate(_sweep(SEEDS, FREE), backend="python")
    kinds = [st["status"] for st in free.variant_status]
    assert "diverged" in kinds and "ok" in kinds  # without the bound, some seeds diverge
    assert [st["status"] for st in batch.variant_status] == kinds  # no "limit" among them


def test_one_scenario_keeps_its_stop_and_statuses_survive_save_and_load(tmp_path):
    seed = next(s for s, r in _singles(SEEDS, "python", FREE).items() if not r.ok)
    one = simulate(load(ESCAPE, seed=seed, sets=FREE), backend="python")
    assert one.variant_status == [
        {
            "status": "diverged",
            "time": one.stop_time,
            "block": one.stop_block,
            "port": one.stop_port,
            "signal": f"{one.stop_block}.{one.stop_port}",
            "message": one.message,
        }
    ]
    batch = simulate(_sweep(SEEDS, FREE), backend="python")
    back = Results.load(batch.save(tmp_path))
    assert back.variant_status == batch.variant_status and back.status == batch.status


def test_structural_groups_merge_their_statuses():
    """A grid over a structural parameter and the seed: every column still matches its single run."""
    data = yaml.safe_load(ESCAPE.read_text())
    data["sweep"] = {"mode": "grid", "params": {"sim.seed": SEEDS[:4], "rhs.signs": ["+-+", "+--"]}}
    batch = simulate(load(data, sets=FREE), backend="python")
    assert len(batch.meta["structural_groups"]) == 2
    kinds = set()
    for i, (v, seed) in enumerate(zip(batch.variants, batch.seeds)):
        single = simulate(load(ESCAPE, seed=seed, sets={**FREE, "rhs.signs": v["rhs.signs"]}))
        _same_as_single(batch, i, single)
        kinds.add(single.status)
    assert kinds == {"ok", "diverged"}


def test_the_command_line_names_the_failed_variants_and_exits_1(tmp_path, capsys):
    data = yaml.safe_load(ESCAPE.read_text())
    data["sweep"] = {"mode": "zip", "params": {"sim.seed": SEEDS}}
    p = tmp_path / "escape_sweep.yaml"
    p.write_text(yaml.safe_dump(data))
    out = tmp_path / "o"
    rc = main([str(p), "--out", str(out), "--no-rerun", "--no-plots", "--backend", "python"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "variants stopped early (the others ran to the end)" in err
    info = json.loads(str(np.load(out / "results.npz")["__info__"]))
    bad = [i for i, st in enumerate(info["variant_status"]) if st["status"] != "ok"]
    assert bad and len(bad) < len(SEEDS)
    assert all(f"variant {i}" in info["variant_status"][i]["message"] for i in bad)
    metrics = json.loads((out / "metrics.json").read_text())
    assert any(n.startswith(f"{len(bad)} of {len(SEEDS)} variants stopped early") for n in metrics["notes"])
    for v in metrics["variants"]:  # a stopped variant has no measure, the others have theirs
        acc = v["cars"]["car"].get("acc_rms")
        assert (acc is None) == (v["index"] in bad), v


def test_masking_is_the_same_on_two_threads():
    one = simulate(_sweep(SEEDS, FREE), backend="numba")
    two = simulate(_sweep(SEEDS, FREE), backend="numba", threads=2)
    assert two.variant_status == one.variant_status and two.status == one.status
    assert two.message == one.message
    for name, a in one.signals.items():
        np.testing.assert_array_equal(two[name], a, err_msg=name)
