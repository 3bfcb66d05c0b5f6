"""A study on a local Dask cluster (two worker processes): the same numbers as in one process,
also when a worker dies in the middle (its chunk runs again elsewhere)."""

from __future__ import annotations

from pathlib import Path

import pytest

from runner.study.batch import DIE_ONCE_ENV
from runner.study.cli import run_study

distributed = pytest.importorskip("distributed")  # a declared dependency: present in every install

ROOT = Path(__file__).resolve().parents[1]

STUDY = f"""\
name: dask_small
diagram: {ROOT / "diagrams" / "fig9_linear.yaml"}
seeds: {{test: [3, 6]}}
switch: {{fixed_alpha: [ctrl.alpha_sw.fixed]}}
variants:
  adaptive: {{}}
  alpha: {{fixed_alpha: [0.0, 1.0]}}
measures: [rms_acc, peak_defl, rms_tyre]
objective: {{all.rms_acc: 1.0, all.peak_defl: 1.0}}
chunk: 2
"""


def test_dask_cluster_gives_the_numbers_of_one_process_even_when_a_worker_dies(tmp_path, monkeypatch):
    from distributed import LocalCluster

    st = tmp_path / "s.yaml"
    st.write_text(STUDY)
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    run_study(st, tmp_path / "ref", **kw)
    marker = tmp_path / "died"
    monkeypatch.setenv(DIE_ONCE_ENV, str(marker))  # inherited by the worker processes
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        out = run_study(st, tmp_path / "dask", scheduler=cluster.scheduler_address, **kw)
    assert marker.exists()  # one worker did die
    assert (tmp_path / "dask" / "study.json").read_bytes() == (tmp_path / "ref" / "study.json").read_bytes()
    assert out["data"]["seeds"] == [3, 4, 5, 6]
