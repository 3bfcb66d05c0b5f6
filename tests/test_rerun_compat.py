"""A recording written by rerun-sdk 0.41.0 still reads back with the installed rerun-sdk.

``tests/data/rerun041/`` holds one run of ``rr041.yaml`` (a sweep of 2, a width-2 signal, a
signal with a unit), made once with rerun-sdk 0.41.0 (the project's pin before the upgrade): its
recording ``rr041.rrd`` and the same run's ``results.npz``. The project's reader
(:func:`runner.recording.read_recording`), running on whatever rerun-sdk is installed, must give
back the values results.npz holds, bit for bit, at the recorded steps; and the diagram rebuilt
from the file alone must run to the same numbers.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from runner.api import simulate
from runner.recording import load_recorded, read_recording

DATA = Path(__file__).parent / "data" / "rerun041"
RRD = DATA / "rr041.rrd"


@pytest.fixture(scope="module")
def rec():
    return read_recording(RRD)


@pytest.fixture(scope="module")
def npz():
    with np.load(DATA / "results.npz") as z:
        return {k: z[k] for k in z.files if k != "__info__"}


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_the_file_is_an_old_one(rec):
    assert rec.meta["rerun_sdk_version"] == "0.41.0"
    assert RRD.stat().st_size < 300_000


def test_every_series_reads_back_bit_for_bit(rec, npz):
    stride = rec.meta["row_stride"]
    assert stride == 2  # 1 kHz rows at the recording's 500 Hz
    want_steps = npz["step"][::stride]
    for name in ("s.y", "g.y", "m.y", "wk.y"):
        for v in (0, 1):
            steps, vals = rec.signal(name, v)
            assert np.array_equal(steps, want_steps), (name, v)
            assert vals.shape == npz[name][steps, v].shape, (name, v)  # m.y: (101, 2)
            assert np.array_equal(bits(vals), bits(npz[name][steps, v])), (name, v)
    # the timeline sim_time [ns] is t at each step
    steps, t_ns, _ = rec.series["/v1/wk/y"]
    assert np.max(np.abs(t_ns - np.round(npz["t"][steps] * 1e9))) <= 1
    # the swept gain shows in the values: variant 1's g.y is 3 s.y
    assert np.array_equal(rec.signal("g.y", 1)[1], 3.0 * rec.signal("s.y", 1)[1])


def test_the_documents_read_back(rec):
    assert rec.meta["variants"] == [{"g.k": 1.0}, {"g.k": 3.0}]
    assert rec.meta["signals"]["wk.y"]["unit"] == "m/s^2"
    assert rec.run["status"] == "ok" and rec.run["rows"] == 201
    assert "wk_filter" in rec.diagram


def test_the_diagram_rebuilt_from_the_old_file_runs_to_the_same_numbers(tmp_path, npz):
    system = load_recorded(RRD, workdir=tmp_path)
    res = simulate(system, backend="python")
    assert np.array_equal(res.steps, npz["step"])
    for name in ("s.y", "g.y", "m.y", "wk.y"):
        assert np.array_equal(bits(res[name]), bits(npz[name])), name


def test_the_stored_blueprint_reads_back():
    from rerun.chunk import RrdReader

    assert len(RrdReader(str(RRD)).blueprints()) == 1


def test_the_installed_rerun_cli_verifies_the_old_file():
    from runner.recording import rerun_binary

    p = subprocess.run(
        [rerun_binary(), "rrd", "verify", str(RRD)], capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0, p.stderr
