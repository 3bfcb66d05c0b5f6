"""``blockrun export`` and ``Results.to_pandas()``: the tables hold results.npz's arrays bit for bit.

Every expected value here is read from the run's results.npz with ``np.load`` and indexed with
numpy in the test (variant ``b``'s rows of signal ``s``, element ``j``: ``z[s][:, b, j]``); the
tables are read back with the ``csv`` module and ``pyarrow.parquet``, never with the export's
own code.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from runner.cli import main
from runner.results import Results

SWEEP = {
    "name": "wide",
    "sim": {"t_end": 0.2, "dt": 0.001, "solver": "rk4"},
    "blocks": {
        "s": {"type": "sine", "params": {"frequency_hz": 3.0}},
        "g": {"type": "gain", "params": {"k": 2.0}},
        "m": {"type": "mux", "params": {"n": 2}},
        "wk": {"type": "wk_filter"},
    },
    "connections": [
        {"from": "s.y", "to": "g.u"},
        {"from": "s.y", "to": "m.u1"},
        {"from": "g.y", "to": "m.u2"},
        {"from": "g.y", "to": "wk.u"},
    ],
    "sweep": {"params": {"g.k": [1.0, 3.0]}},
}
MSD = "diagrams/examples/msd.yaml"


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).view(np.uint64)


def run(args: list[str], capsys) -> tuple[int, str, str]:
    rc = main(args)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "wide.yaml").write_text(yaml.safe_dump(SWEEP))
    assert main([str(d / "wide.yaml"), "--out", str(d / "run"), "--no-rerun", "--no-plots", "-q"]) == 0
    return d / "run"


@pytest.fixture(scope="module")
def msd_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("msd")
    args = [MSD, "--out", str(d / "run"), "--t-end", "0.3", "--no-rerun", "--no-plots", "-q"]
    assert main(args + ["--set", "sim.log_every=3"]) == 0
    return d / "run"


def read_csv(path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def npz(folder):
    with np.load(folder / "results.npz") as z:
        return {k: z[k] for k in z.files if k != "__info__"}


def expected_columns(z: dict, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """The table as the docs describe it, built from the .npz with plain numpy (variant-major);
    the signals in the order the .npz stores them."""
    names = [k for k in z if k not in ("t", "step")] if names is None else names
    T, B = z[names[0]].shape[:2]
    out: dict[str, np.ndarray] = {}
    if B > 1:
        out["variant"] = np.concatenate([np.full(T, b) for b in range(B)])
    out["step"] = np.concatenate([z["step"]] * B)
    out["t"] = np.concatenate([z["t"]] * B)
    for s in names:
        a = z[s]
        if a.ndim == 2:
            out[s] = np.concatenate([a[:, b] for b in range(B)])
        else:
            for j in range(a.shape[2]):
                out[f"{s}[{j}]"] = np.concatenate([a[:, b, j] for b in range(B)])
    return out


def test_csv_of_a_sweep_reads_back_bit_for_bit(sweep_run, tmp_path, capsys):
    rc, out, err = run(["export", str(sweep_run), "--format", "csv", "--out", str(tmp_path / "e")], capsys)
    assert rc == 0 and err == ""
    header, rows = read_csv(tmp_path / "e" / "wide.csv")
    z = npz(sweep_run)
    want = expected_columns(z)
    assert header == list(want)  # variant, step, t, then the signals, m.y split in two
    assert {"m.y[0]", "m.y[1]", "wk.y", "s.y", "g.y"} <= set(header)
    assert len(rows) == 2 * len(z["t"]) == 2 * 201  # both variants, every step of 0.2 s at 1 ms
    for j, name in enumerate(header):
        col = [r[j] for r in rows]
        if name in ("variant", "step"):
            assert [int(c) for c in col] == want[name].tolist(), name
        else:
            assert np.array_equal(bits([float(c) for c in col]), bits(want[name])), name
    # the swept gain differs between the variants: variant 1's g.y is 3 s.y, variant 0's 1 s.y
    assert np.array_equal(z["g.y"][:, 1], 3.0 * z["s.y"][:, 1])
    man = json.loads((tmp_path / "e" / "manifest.json").read_text())
    assert man["variants"] == [{"g.k": 1.0}, {"g.k": 3.0}]
    assert man["units"]["wk.y"] == "m/s^2" and man["units"]["t"] == "s"  # WkFilter's port unit
    assert out.strip() == f"export: {tmp_path / 'e' / 'wide.csv'}"


def test_parquet_of_a_sweep_reads_back_bit_for_bit_with_units(sweep_run, tmp_path, capsys):
    rc, _, err = run(["export", str(sweep_run), "--format", "parquet", "--out", str(tmp_path)], capsys)
    assert rc == 0 and err == ""
    table = pq.read_table(tmp_path / "wide.parquet")
    z = npz(sweep_run)
    want = expected_columns(z)
    assert table.column_names == list(want)
    for name, arr in want.items():
        got = table.column(name).to_numpy()
        if name in ("variant", "step"):
            assert got.dtype == np.int64 and np.array_equal(got, arr), name
        else:
            assert got.dtype == np.float64 and np.array_equal(bits(got), bits(arr)), name
    schema = table.schema
    assert schema.field("wk.y").metadata == {b"unit": b"m/s^2"}
    assert schema.field("t").metadata == {b"unit": b"s"}
    assert schema.field("s.y").metadata is None  # a sine's output has no declared unit
    meta = json.loads(schema.metadata[b"blockrun"])
    assert meta["variants"] == [{"g.k": 1.0}, {"g.k": 3.0}] and meta["dt"] == 0.001


def test_every_recorded_row_and_signals_by_glob(msd_run, tmp_path, capsys):
    """results.npz holds every log_every-th step (here 3), and the export every one of those rows."""
    e = tmp_path / "e"
    args = ["export", str(msd_run / "results.npz"), "--format", "csv", "--out", str(e)]
    rc, _, err = run(args + ["--signals", "x.*", "--signals", "[vk].y"], capsys)
    assert rc == 0 and err == ""
    header, rows = read_csv(e / "msd.csv")
    assert header == ["step", "t", "v.y", "x.y", "k.y"]  # a single run: no variant column, stored order
    z = npz(msd_run)
    assert [int(r[0]) for r in rows] == list(range(0, 301, 3))  # 0.3 s at 1 ms, every 3rd step
    for j, name in enumerate(header[1:], start=1):
        want = z[name][:, 0] if name != "t" else z["t"]
        assert np.array_equal(bits([float(r[j]) for r in rows]), bits(want)), name
    assert sorted(os.listdir(e)) == ["manifest.json", "msd.csv"]


def test_hostile_floats_round_trip_through_csv(tmp_path, capsys):
    """NaN, infinities, -0.0, subnormals and the extremes: float(cell) is the stored double."""
    rng = np.random.default_rng(7)
    special = [np.nan, np.inf, -np.inf, -0.0, 0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308]
    vals = np.concatenate([special, rng.standard_normal(500) * 10.0 ** rng.integers(-300, 300, 500)])
    T = len(vals)
    res = Results(
        name="odd",
        t=np.arange(T) * 0.5,
        signals={"a.y": vals.reshape(T, 1), "b.y": np.stack([vals[::-1], vals], axis=1).reshape(T, 1, 2)},
        variants=[{}],
        seeds=[0],
        dt=0.5,
        steps=np.arange(T),
    )
    res.save(tmp_path / "run")
    assert main(["export", str(tmp_path / "run"), "--format", "csv"]) == 0
    header, rows = read_csv(tmp_path / "run" / "export-csv" / "odd.csv")
    assert header == ["step", "t", "a.y", "b.y[0]", "b.y[1]"]
    for j, want in [(2, vals), (3, vals[::-1]), (4, vals)]:
        assert np.array_equal(bits([float(r[j]) for r in rows]), bits(want))
    # the cells are the shortest round-trip decimals: the significant digits of Python's repr
    digits = lambda s: s.lower().lstrip("-").split("e")[0].replace(".", "").strip("0")
    assert all(digits(r[2]) == digits(repr(float(r[2]))) for r in rows[8:])
    capsys.readouterr()


def test_the_export_writes_only_its_own_folder(msd_run, capsys):
    before = {p.name: p.read_bytes() for p in msd_run.iterdir() if p.is_file()}
    rc, out, _ = run(["export", str(msd_run), "--format", "parquet"], capsys)
    assert rc == 0
    after = {p.name: p.read_bytes() for p in msd_run.iterdir() if p.is_file()}
    assert after == before  # the run's files untouched
    assert sorted(p.name for p in msd_run.iterdir() if p.is_dir()) == ["export-parquet"]
    assert sorted(os.listdir(msd_run / "export-parquet")) == ["manifest.json", "msd.parquet"]
    man = json.loads((msd_run / "export-parquet" / "manifest.json").read_text())
    assert man["source"]["sha256"] == hashlib.sha256(before["results.npz"]).hexdigest()


@pytest.mark.parametrize(
    "args, says",
    [
        (["export", "{tmp}/nope", "--format", "csv"], "{tmp}/nope: no such run folder"),
        (["export", "{tmp}", "--format", "csv"], "{tmp}: holds no results.npz"),
        (
            ["export", "{run}", "--format", "xlsx"],
            "--format: unknown format 'xlsx'; give one of csv, parquet",
        ),
        (["export", "{run}", "--signals", "car.*"], "{run}/results.npz: --signals 'car.*' matches none"),
        (["export", "{run}", "--out", "{run}"], "{run}: is a run's folder (it holds results.npz)"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(msd_run, tmp_path, capsys, args, says):
    fill = lambda s: s.format(tmp=tmp_path, run=msd_run)
    before = sorted(p.name for p in msd_run.iterdir())
    rc, out, err = run([fill(a) for a in args], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"error: {fill(says)}"), err
    assert sorted(p.name for p in msd_run.iterdir()) == before  # nothing written


def test_another_runs_folder_is_refused_as_out(msd_run, sweep_run, capsys):
    before = {p.name: p.read_bytes() for p in sweep_run.iterdir() if p.is_file()}
    rc, out, err = run(["export", str(msd_run), "--out", str(sweep_run)], capsys)
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {sweep_run}: is a run's folder (it holds results.npz)")
    assert {p.name: p.read_bytes() for p in sweep_run.iterdir() if p.is_file()} == before


def test_to_pandas_equals_the_arrays(sweep_run):
    pytest.importorskip("pandas")
    res = Results.load(sweep_run / "results.npz")
    z = npz(sweep_run)
    df = res.to_pandas()
    want = expected_columns(z)
    assert list(df.columns) == list(want)
    for name, arr in want.items():
        got = df[name].to_numpy()
        if name in ("variant", "step"):
            assert got.dtype == np.int64 and np.array_equal(got, arr), name
        else:
            assert got.dtype == np.float64 and np.array_equal(bits(got), bits(arr)), name
    one = df[df["variant"] == 1]
    assert np.array_equal(bits(one["m.y[1]"]), bits(z["m.y"][:, 1, 1]))
    assert df.attrs["units"]["wk.y"] == "m/s^2" and df.attrs["variants"][1] == {"g.k": 3.0}
    sub = res.to_pandas(signals=["m.*"])
    assert list(sub.columns) == ["variant", "step", "t", "m.y[0]", "m.y[1]"]


def test_to_pandas_without_pandas_says_what_to_install(sweep_run, monkeypatch):
    res = Results.load(sweep_run / "results.npz")
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'blockrun\[pandas\]'"):
        res.to_pandas()
