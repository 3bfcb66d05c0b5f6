"""``blockrun compare``: real short runs of msd.yaml against numpy on their own results.npz.

Three runs of ``diagrams/examples/msd.yaml`` (0.5 s): ``a`` and ``a2`` with ``--set k.k=10``
(run twice, so "identical" is two real runs), ``b`` with ``k.k=30``. Every number the command
reports is checked against numpy on the arrays ``np.load`` reads from the runs' results.npz (or,
for a recording, what rerun's own reader gives), and the overlay recording is read back with
rerun's ``RrdReader``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from runner.cli import main

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"
SIGNALS = ["force.y", "sum.y", "inv_m.y", "v.y", "x.y", "c.y", "k.y"]  # every output of msd.yaml


@pytest.fixture(scope="module", autouse=True)
def strict_rerun():
    rr.set_strict_mode(True)  # a dropped column would be an error, not a warning
    yield
    rr.set_strict_mode(False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, k, seed, t_end in (
        ("a", 10, 1, 0.5),
        ("a2", 10, 1, 0.5),
        ("b", 30, 1, 0.5),
        ("s3", 10, 3, 0.5),
        ("short", 10, 1, 0.3),
    ):
        folder = base / name
        argv = [
            str(MSD),
            "--out",
            str(folder),
            "--t-end",
            str(t_end),
            "--set",
            f"k.k={k}",
            "--seed",
            str(seed),
        ]
        argv += ["--backend", "python", "-q"]
        assert main(argv) == 0
        out[name] = folder
    return out


def npz(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "results.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files if k != "__info__"}


def compare(capsys, *args) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["compare", *map(str, args)])
    got = capsys.readouterr()
    return code, got.out, got.err


def compare_json(capsys, *args) -> tuple[int, dict]:
    code, out, err = compare(capsys, *args, "--json")
    assert err == ""
    return code, json.loads(out)


def table_row(text: str, signal: str) -> list[str]:
    rows = [ln.split() for ln in text.splitlines() if ln.startswith("  ") and ln.split()[:1] == [signal]]
    assert len(rows) == 1, text
    return rows[0]


# ---------------------------------------------------------------------------------------------
# The numbers
# ---------------------------------------------------------------------------------------------


def test_differences_are_numpys_on_the_results(runs, capsys, tmp_path):
    a, b = npz(runs["a"]), npz(runs["b"])
    assert np.array_equal(a["t"], b["t"])
    code, text, err = compare(capsys, runs["a"], runs["b"], "--out", tmp_path / "c")
    assert code == 1 and err == ""
    code_j, rep = compare_json(capsys, runs["a"], runs["b"], "--out", tmp_path / "c")
    assert code_j == 1 and rep["exit"] == 1
    got = {r["signal"]: r for r in rep["signals"]}
    assert set(got) == set(SIGNALS)
    rtol, atol = 1e-5, 1e-8  # numpy.isclose's defaults, the command's
    n_beyond = 0
    for name in SIGNALS:
        x, y = b[name][:, 0], a[name][:, 0]  # run b against the reference a
        d = np.abs(x - y)
        close = np.isclose(x, y, rtol=rtol, atol=atol)
        assert got[name]["max_abs"] == d.max()
        assert got[name]["rms"] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)
        nz = y != 0
        want_rel = max(np.max(d[nz] / np.abs(y[nz]), initial=0.0), np.inf if np.any(d[~nz] > 0) else 0.0)
        assert float(got[name]["max_rel"]) == want_rel
        if close.all():
            assert got[name]["first_beyond"] is None and not got[name]["beyond"]
        else:
            n_beyond += 1
            assert got[name]["first_beyond"] == a["t"][np.argmin(close)]
            assert got[name]["beyond"]
        row = table_row(text, name)  # the printed table says the same
        assert row[2] == format(d.max(), ".4g")
        assert row[4] == ("-" if close.all() else format(a["t"][np.argmin(close)], ".6g"))
    assert n_beyond > 0 and rep["beyond"] == n_beyond
    assert np.all(a["force.y"] == b["force.y"])  # the step force does not depend on k
    assert got["force.y"]["max_abs"] == 0.0 and not got["force.y"]["beyond"]
    assert f"{n_beyond} of {len(SIGNALS)} comparisons beyond tolerance (exit 1)" in text


def test_what_differs_is_the_set_value(runs, capsys):
    code, text, _ = compare(capsys, runs["a"], runs["b"], "--no-files")
    lines = text.splitlines()
    differs = lines[
        lines.index("differs:") + 1 : next(i for i, ln in enumerate(lines) if ln.startswith("same:"))
    ]
    assert [ln.split() for ln in differs] == [
        ["param", "k.k", "10", "|", "30"],
        ["--set", "k.k", "10", "|", "30"],
    ]
    same = next(ln for ln in lines if ln.startswith("same:"))
    for part in ("seed 1", "dt 0.001", "t_end 0.5", "solver rk4", "diagram msd"):  # msd.yaml's sim:, --t-end
        assert part in same
    code_j, rep = compare_json(capsys, runs["a"], runs["b"], "--no-files")
    assert rep["differs"] == {"param k.k": [10.0, 30.0], "--set k.k": [10, 30]}
    assert [r["label"] for r in rep["runs"]] == ["k.k=10", "k.k=30"]


def test_identical_runs_exit_0(runs, capsys):
    a, a2 = npz(runs["a"]), npz(runs["a2"])
    assert all(np.array_equal(a[k], a2[k]) for k in a)  # two runs, the same numbers
    code, rep = compare_json(capsys, runs["a"], runs["a2"], "--no-files")
    assert code == 0 and rep["beyond"] == 0
    assert all(r["max_abs"] == 0.0 and r["first_beyond"] is None for r in rep["signals"])
    assert rep["differs"] == {}
    # nothing differs: the labels are the folder names
    assert [r["label"] for r in rep["runs"]] == ["a", "a2"]


def test_a_seed_that_differs_labels_the_runs(runs, capsys):
    a, s3 = npz(runs["a"]), npz(runs["s3"])
    assert all(np.array_equal(a[k], s3[k]) for k in a)  # msd.yaml has no random block
    code, rep = compare_json(capsys, runs["a"], runs["s3"], "--no-files")
    assert code == 0 and rep["differs"] == {"seed": [1, 3]}
    assert [r["label"] for r in rep["runs"]] == ["seed 1", "seed 3"]


def test_a_variant_of_a_sweep_against_single_runs(runs, capsys, tmp_path):
    """msd.yaml swept over k.k = 10, 30: --variant picks the scenario; single runs are themselves."""
    text = MSD.read_text()
    assert "\nviews:" in text
    sweep = tmp_path / "msd_sweep.yaml"
    sweep.write_text(text.replace("\nviews:", "\nsweep: {params: {k.k: [10.0, 30.0]}}\nviews:", 1))
    folder = tmp_path / "sweep"
    argv = [str(sweep), "--out", str(folder), "--t-end", "0.5", "--backend", "python", "-q"]
    assert main(argv) == 0
    z = npz(folder)
    for variant, single in ((0, "a"), (1, "b")):
        one = npz(runs[single])
        code, rep = compare_json(capsys, folder, runs[single], "--variant", variant, "--no-files")
        want = {s: np.max(np.abs(one[s][:, 0] - z[s][:, variant])) for s in SIGNALS}
        assert {r["signal"]: r["max_abs"] for r in rep["signals"]} == want
        assert code == (1 if any(want.values()) else 0)
        assert rep["runs"][0]["batch"] == 2
    code, out, err = compare(capsys, folder, runs["a"], "--variant", 2, "--no-files")
    assert code == 2 and "has no variant 2 (batch of 2)" in err and len(err.splitlines()) == 1


def test_tolerance_decides_the_exit_code(runs, capsys):
    a, b = npz(runs["a"]), npz(runs["b"])
    worst = max(np.max(np.abs(b[k] - a[k])) for k in SIGNALS)
    assert compare(capsys, runs["a"], runs["b"], "--no-files", "--atol", worst * 1.01, "--rtol", 0)[0] == 0
    assert compare(capsys, runs["a"], runs["b"], "--no-files", "--atol", worst * 0.99, "--rtol", 0)[0] == 1
    # with atol only, the first time beyond is the first row where |a-b| > atol
    atol = 1e-3
    _, rep = compare_json(capsys, runs["a"], runs["b"], "--no-files", "--atol", atol, "--rtol", 0)
    for r in rep["signals"]:
        over = np.flatnonzero(np.abs(b[r["signal"]][:, 0] - a[r["signal"]][:, 0]) > atol)
        assert r["first_beyond"] == (a["t"][over[0]] if len(over) else None)


def test_relative_tolerance_is_of_the_reference(runs, capsys):
    """|a - b| <= rtol |b| with b the first run: numpy.isclose(a, b), which is not isclose(b, a)."""
    a, b = npz(runs["a"]), npz(runs["b"])
    rtol = 0.1
    _, rep = compare_json(capsys, runs["a"], runs["b"], "--no-files", "--rtol", rtol, "--atol", 0)
    got = {r["signal"]: r["first_beyond"] for r in rep["signals"]}
    swapped = 0
    for name in SIGNALS:
        ref, run = a[name][:, 0], b[name][:, 0]
        ok = np.isclose(run, ref, rtol=rtol, atol=0)
        assert got[name] == (None if ok.all() else a["t"][np.argmin(ok)])
        swapped += not np.array_equal(ok, np.isclose(ref, run, rtol=rtol, atol=0))
    assert swapped  # premise: the order matters on these runs


def test_three_runs_against_the_first(runs, capsys):
    code, rep = compare_json(capsys, runs["a"], runs["a2"], runs["b"], "--no-files")
    assert code == 1
    # a and a2 both have k.k=10: the labels fall back to the folder names
    assert [r["label"] for r in rep["runs"]] == ["a", "a2", "b"]
    by = {(r["signal"], r["run"]): r for r in rep["signals"]}
    assert len(by) == 2 * len(SIGNALS)
    assert all(by[(s, "a2")]["max_abs"] == 0.0 for s in SIGNALS)
    a, b = npz(runs["a"]), npz(runs["b"])
    assert all(by[(s, "b")]["max_abs"] == np.max(np.abs(b[s] - a[s])) for s in SIGNALS)


def test_other_grid_interpolated_onto_the_reference(runs, capsys):
    """A run folder against a recording (500 Hz: every other row): np.interp onto the first grid."""
    from runner.recording.reader import read_recording

    a = npz(runs["a"])
    rec = read_recording(runs["b"] / "msd.rrd")
    steps, _ns, xb = rec.series["/x/y"]
    tb = steps * 1e-3
    assert len(tb) < len(a["t"])  # the recording is thinner than results.npz
    code, text, _ = compare(capsys, runs["a"], runs["b"] / "msd.rrd", "--no-files")
    assert (
        "[1] (251 rows) is on another time grid than [0] (501 rows): interpolated linearly onto [0]'s grid"
        in text
    )
    _, rep = compare_json(capsys, runs["a"], runs["b"] / "msd.rrd", "--no-files")
    assert rep["interpolated"] is True
    got = {r["signal"]: r for r in rep["signals"]}
    want = np.max(np.abs(np.interp(a["t"], tb, xb) - a["x.y"][:, 0]))
    assert got["x.y"]["max_abs"] == pytest.approx(want, rel=1e-12, abs=0)
    # the same run as a folder and as its own recording (steps 0, 2, 4, ...): exact at the even
    # rows, the mean of the two neighbours at the odd ones
    bb = npz(runs["b"])
    assert np.array_equal(steps, np.arange(0, len(bb["t"]), 2))
    assert np.array_equal(bb["x.y"][steps, 0], xb)  # premise: the recording holds results' rows
    _, self_rep = compare_json(capsys, runs["b"], runs["b"] / "msd.rrd", "--no-files")
    x = bb["x.y"][:, 0]
    mid = np.abs((x[:-2:2] + x[2::2]) / 2 - x[1:-1:2])
    got = {r["signal"]: r for r in self_rep["signals"]}
    assert got["x.y"]["max_abs"] == pytest.approx(mid.max(), rel=1e-9)
    assert got["x.y"]["max_abs_time"] == pytest.approx(bb["t"][1 + 2 * np.argmax(mid)], abs=1e-12)
    assert got["force.y"]["max_abs"] == 0.0


def test_a_shorter_run_is_compared_on_the_common_range(runs, capsys):
    """A 0.3 s run against a 0.5 s one, both at dt 1 ms: the same times up to 0.3 s, no interpolation."""
    a, short = npz(runs["a"]), npz(runs["short"])
    n = len(short["t"])
    assert np.array_equal(a["t"][:n], short["t"]) and n < len(a["t"])
    code, text, _ = compare(capsys, runs["a"], runs["short"], "--no-files")
    assert (
        f"[1] ({n} rows) has the times of [0] ({len(a['t'])} rows) over the common range [0, 0.3] s" in text
    )
    code, rep = compare_json(capsys, runs["a"], runs["short"], "--no-files", "--rtol", 0, "--atol", 0)
    assert rep["grid_match"] == [
        {"run": rep["runs"][1]["label"], "how": "same times", "range": [0.0, 0.3], "rows": n}
    ]
    assert all(np.array_equal(a[s][:n], short[s]) for s in SIGNALS)  # the same steps up to 0.3 s
    assert code == 0
    for r in rep["signals"]:
        assert r["max_abs"] == np.max(np.abs(short[r["signal"]] - a[r["signal"]][:n])) and r["rows"] == n
    assert rep["differs"] == {"t_end": [0.5, 0.3]}


def test_signals_only_in_one_run_are_listed(runs, capsys, tmp_path):
    """A run with a signal the other lacks: listed as such, the common ones compared."""
    import zipfile

    c = tmp_path / "c"
    c.mkdir()
    shutil.copy(runs["a"] / "manifest.json", c / "manifest.json")
    with zipfile.ZipFile(runs["a"] / "results.npz") as src, zipfile.ZipFile(c / "results.npz", "w") as dst:
        for item in src.infolist():
            if item.filename != "k.y.npy":
                dst.writestr(item, src.read(item.filename))
    code, rep = compare_json(capsys, runs["a"], c, "--no-files")
    assert rep["only_in"] == {"k.y": ["a"]}
    assert {r["signal"] for r in rep["signals"]} == set(SIGNALS) - {"k.y"}
    assert code == 0  # what both hold is the same run


def test_control_characters_of_a_folder_name_are_escaped(runs, capsys, tmp_path):
    evil = tmp_path / "run\x1b[31m\u202e"
    shutil.copytree(runs["a"], evil)
    code, out, err = compare(capsys, evil, runs["a2"], "--no-files")
    assert code == 0 and err == ""
    assert "\x1b" not in out and "\u202e" not in out
    assert "run\\x1b[31m\\u202e" in out  # named, escaped (runner.yamlio.printable)


def test_nan_inf_and_width_by_hand():
    """The rules for NaN, inf, zero references and widths, on numbers worked out by hand."""
    from runner.compare import Run, compare_runs, diff_signal

    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    b = np.array([0.0, 1.0, np.nan, np.inf, 2.0])[:, None]
    a = np.array([0.0, 1.5, np.nan, np.inf, np.nan])[:, None]
    got = diff_signal(b, a, t, rtol=0.1, atol=0.1)
    # |a-b| = 0, 0.5, 0 (NaN = NaN), 0 (inf = inf), inf (NaN against 2); 0.5 > 0.1 + 0.1 * 1
    assert got["max_abs"] == np.inf and got["max_rel"] == np.inf and got["rms"] == np.inf
    assert got["first_beyond"] == 0.1 and got["beyond_rows"] == 2
    got = diff_signal(b[:2], np.array([[0.0], [1.15]]), t[:2], rtol=0.1, atol=0.1)
    assert (
        got["first_beyond"] is None
        and got["max_abs"] == pytest.approx(0.15)
        and got["max_rel"] == pytest.approx(0.15)
    )
    zero_ref = diff_signal(np.zeros((2, 1)), np.array([[0.0], [1e-9]]), t[:2], rtol=0.0, atol=1e-8)
    assert zero_ref["max_rel"] == np.inf and not zero_ref["beyond"]  # x over 0 is inf; within atol

    def run(name, sig):
        settings = {"diagram": "d", "seed": 1, "dt": 0.1}
        return Run(Path(name), name, Path(name), t, sig, {k: [k] for k in sig}, settings, None)

    rep = compare_runs(
        [
            run("p", {"s.y": np.zeros(5), "w.y": np.zeros((5, 2))}),
            run("q", {"s.y": np.zeros(5), "w.y": np.zeros((5, 3))}),
        ]
    )
    by = {r["signal"]: r for r in rep["signals"]}
    assert not by["s.y"]["beyond"] and by["w.y"]["beyond"] and by["w.y"]["shape"] == "width 3 against 2"
    assert rep["exit"] == 1 and [r["label"] for r in rep["runs"]] == ["p", "q"]


# ---------------------------------------------------------------------------------------------
# The files: recording, blueprint, PNG, manifest
# ---------------------------------------------------------------------------------------------


def read_rrd(path: Path):
    """{entity: (sim_time ns, step, values) in time order} and {entity: static columns}, with rerun's reader."""
    series: dict[str, list] = {}
    static: dict[str, dict] = {}
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        if ch.is_static:
            static.setdefault(ent, {}).update(
                {f.name: rb.column(f.name).to_pylist() for f in rb.schema if ":" in f.name}
            )
            continue
        ns = rb.column("sim_time").cast("int64").to_numpy(zero_copy_only=False)
        steps = rb.column("step").to_numpy(zero_copy_only=False)
        vals = pc.list_flatten(rb.column("Scalars:scalars")).to_numpy(zero_copy_only=False)
        series.setdefault(ent, []).append((ns, steps, vals))
    out = {}
    for ent, parts in series.items():
        ns = np.concatenate([p[0] for p in parts])
        o = np.argsort(ns, kind="stable")
        out[ent] = tuple(np.concatenate([p[i] for p in parts])[o] for i in range(3))
    return out, static


def blueprint_views(path: Path) -> dict[str, list[str]]:
    reader = RrdReader(str(path))
    (store,) = reader.blueprints()
    names, queries = {}, {}
    for ch in reader.stream(store=store):
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        cols = {f.name: rb.column(f.name).to_pylist() for f in rb.schema if not pa.types.is_timestamp(f.type)}
        if "ViewBlueprint:display_name" in cols:
            names[ent] = cols["ViewBlueprint:display_name"][-1][-1]
        if "ViewContents:query" in cols:
            queries[ent.rsplit("/ViewContents", 1)[0]] = cols["ViewContents:query"][-1]
    return {name: queries.get(ent, []) for ent, name in names.items()}


def test_recording_holds_both_runs_and_overlays_them(runs, capsys, tmp_path):
    out = tmp_path / "cmp"
    code, text, err = compare(capsys, runs["a"], runs["b"], "--out", out)
    assert code == 1 and err == ""
    rrd = out / "compare.rrd"
    assert f"recording: {rrd}" in text
    series, static = read_rrd(rrd)
    for run, label in (("a", "k.k=10"), ("b", "k.k=30")):
        z = npz(runs[run])
        key = label.replace(".", "_").replace("=", "_")
        for name in SIGNALS:
            ent = f"/runs/{key}/" + name.replace(".", "/")
            ns, steps, vals = series[ent]
            assert np.array_equal(ns, np.rint(z["t"] * 1e9).astype(np.int64))
            assert np.array_equal(steps, z["step"])
            assert np.array_equal(vals, z[name][:, 0])  # every row, bit for bit
            assert static[ent]["SeriesLines:names"][-1] == [f"{name} {label}"]
    views = blueprint_views(rrd)
    # msd.yaml's views, each overlaying its signal from both runs
    assert views["position (m)"] == ["/runs/k_k_10/x/y", "/runs/k_k_30/x/y"]
    assert views["velocity (m/s)"] == ["/runs/k_k_10/v/y", "/runs/k_k_30/v/y"]
    assert "k.k 10 | 30" in static["/blockrun/compare"]["TextDocument:text"][-1][-1].replace("  ", " ")


def test_png_overlays_with_a_legend(runs, capsys, tmp_path):
    from runner.compare import load_run
    from runner.compare_plot import overlay_figure

    out = tmp_path / "cmp"
    assert compare(capsys, runs["a"], runs["b"], "--out", out)[0] == 1
    png = out / "compare.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert np.unique(img.reshape(-1, img.shape[2]), axis=0).shape[0] > 10  # not a blank canvas

    import matplotlib.pyplot as plt

    from runner.compare import label_runs

    rs = [load_run(runs["a"]), load_run(runs["b"])]
    label_runs(rs)
    fig = overlay_figure(rs)
    try:
        legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
        assert [ax.get_ylabel() for ax in fig.axes] == ["position (m)", "velocity (m/s)"]
        assert legends == [["x.y k.k=10", "x.y k.k=30"], ["v.y k.k=10", "v.y k.k=30"]]
        line = fig.axes[0].get_lines()[1]  # run b's x.y: the values of its results.npz
        b = npz(runs["b"])
        assert np.array_equal(line.get_ydata(), b["x.y"][:, 0]) and np.array_equal(line.get_xdata(), b["t"])
    finally:
        plt.close(fig)


def test_default_folder_and_manifest(runs, capsys, tmp_path, monkeypatch):
    from runner.outdir import verify

    monkeypatch.chdir(tmp_path)
    assert compare(capsys, runs["a"], runs["b"])[0] == 1
    folder = tmp_path / "out" / "compare_a_b"
    man = json.loads((folder / "manifest.json").read_text())
    assert set(man["files"]) == {"compare.rrd", "compare.png", "compare.json"}
    assert verify(folder) == []
    assert sorted(p.name for p in folder.iterdir()) == [
        "compare.json",
        "compare.png",
        "compare.rrd",
        "manifest.json",
    ]
    rep = json.loads((folder / "compare.json").read_text())
    assert rep["exit"] == 1 and {r["signal"] for r in rep["signals"]} == set(SIGNALS)


# ---------------------------------------------------------------------------------------------
# Bad input: one line, exit 2
# ---------------------------------------------------------------------------------------------


def bad_cases(runs, tmp: Path):
    (tmp / "empty").mkdir()
    (tmp / "junk.rrd").write_bytes(b"not a recording")
    (tmp / "notes.txt").write_text("x")
    broken = tmp / "broken"
    broken.mkdir()
    (broken / "results.npz").write_bytes(b"PK\x03\x04 truncated")
    return [
        ([runs["a"], tmp / "missing"], str(tmp / "missing")),
        ([runs["a"], tmp / "empty"], str(tmp / "empty")),
        ([runs["a"], tmp / "junk.rrd"], str(tmp / "junk.rrd")),
        ([runs["a"], tmp / "notes.txt"], str(tmp / "notes.txt")),
        ([runs["a"], broken], str(broken / "results.npz")),
        ([runs["a"]], "at least two runs"),
        ([runs["a"], runs["b"], "--out", runs["b"]], str(runs["b"])),
        ([runs["a"], runs["b"], "--variant", "-1"], "--variant"),
    ]


def test_bad_input_is_one_line_exit_2(runs, capsys, tmp_path):
    before = {p: p.stat().st_mtime_ns for p in runs["b"].iterdir()}
    for args, named in bad_cases(runs, tmp_path):
        code, out, err = compare(capsys, *args)
        assert code == 2, (args, err)
        assert out == ""
        assert len(err.strip().splitlines()) == 1 and err.startswith("error: "), err
        assert named in err and "Traceback" not in err
    assert {p: p.stat().st_mtime_ns for p in runs["b"].iterdir()} == before  # --out b refused: b untouched


def test_two_real_fig9_runs_that_differ_in_b0(tmp_path, capsys):
    """The issue's case: fig9 against fig9 with --set ctrl.b0=0.03 (0.1 s, Python backend)."""
    fig9 = ROOT / "diagrams" / "fig9.yaml"
    folders = {}
    for name, sets in (("fig9", []), ("fig9_b0", ["--set", "ctrl.b0=0.03"])):
        folders[name] = tmp_path / name
        argv = [
            str(fig9),
            "--out",
            str(folders[name]),
            "--t-end",
            "0.1",
            "--backend",
            "python",
            "-q",
            "--no-plots",
        ]
        assert main(argv + sets) == 0
    out = tmp_path / "cmp"
    code, text, err = compare(capsys, folders["fig9"], folders["fig9_b0"], "--out", out)
    assert code == 1 and err == ""  # the force differs: beyond the default tolerance
    assert "ctrl.b0" in text and "0.03" in text
    za, zb = npz(folders["fig9"]), npz(folders["fig9_b0"])
    _, rep = compare_json(capsys, folders["fig9"], folders["fig9_b0"], "--no-files")
    rows = {r["signal"]: r for r in rep["signals"]}
    u = rows["ctrl.u"]
    assert u["max_abs"] == float(np.max(np.abs(za["ctrl.u"][:, 0] - zb["ctrl.u"][:, 0]))) > 0
    assert rows["iso.zr"]["max_abs"] == 0.0  # the road does not depend on b0
    series, _ = read_rrd(out / "compare.rrd")
    runs_in = {e.split("/")[2] for e in series if e.startswith("/runs/")}
    assert len(runs_in) == 2  # both runs' entities
    views = blueprint_views(out / "compare.rrd")
    # the text view ('comparison', query $origin/**) holds no run; every plot view overlays both runs
    plots = {name: ents for name, ents in views.items() if all(e.startswith("/runs/") for e in ents)}
    assert set(views) - set(plots) == {"comparison"}
    assert plots and all(len({e.split("/")[2] for e in ents}) == 2 for ents in plots.values())
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
