"""``blockrun view --catalog DIR``: a folder of runs served by rerun's catalog server on
127.0.0.1, queried with rerun's catalog client for the runs made with a given parameter value;
the answer is checked against which runs this test made with that value."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("datafusion", reason="rerun-sdk[catalog] (datafusion) is needed for the catalog client")

from runner.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"
SINGLE = {"k10": 10, "k20a": 20, "k20b": 20, "k30": 30}  # run folder -> its --set k.k
SWEPT = [20, 40]  # one sweep run: its variants


def _run(argv) -> int:
    with contextlib.redirect_stdout(io.StringIO()):
        return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("catalog") / "runs"
    common = ["--t-end", "0.05", "--backend", "python", "--no-plots", "-q"]
    for folder, k in SINGLE.items():
        assert _run([MSD, "--set", f"k.k={k}", "--out", root / folder, *common]) == 0
    sweep = root.parent / "sweep.yaml"
    sweep.write_text(MSD.read_text() + f"sweep: {{mode: grid, params: {{k.k: {SWEPT}}}}}\n")
    assert _run([sweep, "--out", root / "study" / "sweep", *common]) == 0
    (root / ".hidden").mkdir()
    (root / ".hidden" / "x.rrd").write_bytes((root / "k10" / "msd.rrd").read_bytes())  # left out
    return root


def made_with(root: Path, k: float) -> set[Path]:
    """The recordings this test made with k.k = k (by construction, not by reading them)."""
    got = {root / f / "msd.rrd" for f, v in SINGLE.items() if v == k}
    if k in SWEPT:
        got.add(root / "study" / "sweep" / "msd.rrd")
    return {p.resolve() for p in got}


def urls_to_paths(batches) -> set[Path]:
    from urllib.parse import unquote, urlparse

    return {
        Path(unquote(urlparse(u).path)).resolve()
        for b in batches
        for urls in b.column(0).to_pylist()
        for u in urls
    }


def test_catalog_finds_the_runs_of_a_parameter_value(runs):
    from datafusion import col, lit
    from datafusion import functions as F
    from rerun.catalog import CatalogClient

    from runner.catalog import runs_with, start_catalog

    server, files = start_catalog(runs)
    try:
        assert server.host() == "127.0.0.1"
        assert len(files) == len(SINGLE) + 1  # the hidden folder's file is not served
        client = CatalogClient(server.url())
        ds = client.get_dataset("runs")
        assert len(ds.segment_ids()) == len(SINGLE) + 1
        df = ds.segment_table()
        for k in (10, 20, 30, 40, 15):
            hits = df.filter(F.array_has(col("property:params:k_k"), lit(float(k))))
            assert urls_to_paths(hits.select(col("rerun_storage_urls")).collect()) == made_with(runs, k), k
            assert {p.resolve() for p in runs_with(client, "k.k", k)} == made_with(runs, k), k
        # the --set values alone (the sweep set nothing on the command line)
        only_set = {p.resolve() for p in runs_with(client, "k.k", 20, prop="overrides")}
        assert only_set == {(runs / f / "msd.rrd").resolve() for f in ("k20a", "k20b")}
        # and the rest of the identity: every run is msd's, and finished ok
        table = df.select(col("property:blockrun:diagram"), col("property:run:status")).collect()
        assert [v for b in table for v in b.column(0).to_pylist()] == [["msd"]] * (len(SINGLE) + 1)
        assert [v for b in table for v in b.column(1).to_pylist()] == [["ok"]] * (len(SINGLE) + 1)
    finally:
        server.shutdown()
    assert not server.is_running()


def test_blockrun_view_catalog_prints_the_address_and_stops_on_sigterm(runs):
    from rerun.catalog import CatalogClient

    code = "import sys; from runner.cli import main; sys.exit(main(sys.argv[1:]))"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "view", "--catalog", str(runs)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("catalog: rerun+http://127.0.0.1:"), (
            line,
            proc.stderr.read() if proc.poll() else "",
        )
        url = line.split()[1]
        assert f"{len(SINGLE) + 1} of {len(SINGLE) + 1} recordings" in line
        client = CatalogClient(url)
        assert len(client.get_dataset("runs").segment_ids()) == len(SINGLE) + 1
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    deadline = time.monotonic() + 5
    with pytest.raises(Exception):  # the server is gone with the command
        while time.monotonic() < deadline:
            CatalogClient(url).get_dataset("runs").segment_ids()
            time.sleep(0.2)


@pytest.mark.parametrize("case", ["missing", "file", "empty", "both"])
def test_bad_catalog_folder_is_one_line_exit_2(tmp_path, capsys, case):
    (tmp_path / "empty").mkdir()
    (tmp_path / "a.rrd").write_bytes(b"")
    argv = {
        "missing": ["view", "--catalog", str(tmp_path / "nope")],
        "file": ["view", "--catalog", str(tmp_path / "a.rrd")],
        "empty": ["view", "--catalog", str(tmp_path / "empty")],
        "both": ["view", str(tmp_path / "a.rrd"), "--catalog", str(tmp_path)],
    }[case]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    named = {"missing": "nope", "file": "a.rrd", "empty": "empty", "both": "<command line>"}[case]
    assert named in err
