"""A sweep made readable: the summary's table has one row per variant labelled by its
parameters, the views PNG colours the variants from viridis with a legend (few) or a colour bar
(many), and the recording names and colours each variant's series the same way.

The sweep is over the spring ``k.k`` of ``diagrams/examples/msd.yaml`` (m = 2, c = 0.8, a unit
step force). The answers nobody tuned: numpy's min / max / RMS of each column of results.npz,
the step response's first peak ``(1 + exp(-pi z / sqrt(1 - z^2))) / k`` (z = c / (2 sqrt(k m)))
for which row is which k, matplotlib's own viridis for the colours, and the recording read back
with rerun's ``RrdReader``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from runner.cli import main

ROOT = Path(__file__).resolve().parents[1]
MSD = ROOT / "diagrams" / "examples" / "msd.yaml"
KS = [10, 20, 30]
M, C = 2.0, 0.8


def sweep_yaml(tmp: Path, ks, t_end: float) -> Path:
    """msd.yaml with a shorter run and a sweep over k.k (the file's own blocks and views)."""
    text = MSD.read_text().replace("t_end: 10.0", f"t_end: {t_end}")
    assert f"t_end: {t_end}" in text
    p = tmp / "msd_sweep.yaml"
    p.write_text(text + f"sweep: {{mode: grid, params: {{k.k: [{', '.join(str(k) for k in ks)}]}}}}\n")
    return p


def run_cli(argv) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([str(a) for a in argv])
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One CLI run of the three-k sweep: (folder, printed summary, results.npz arrays, variants)."""
    tmp = tmp_path_factory.mktemp("sweep3")
    out = tmp / "out"
    code, text = run_cli([sweep_yaml(tmp, KS, 2.0), "--out", out, "--backend", "python"])
    assert code == 0, text
    z = np.load(out / "results.npz")
    arrays = {k: z[k] for k in z.files if k != "__info__"}
    variants = json.loads(str(z["__info__"]))["variants"]
    return out, text, arrays, variants


def first_peak(k: float) -> float:
    zeta = C / (2 * math.sqrt(k * M))
    return (1 + math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))) / k


def table_rows(text: str) -> dict[tuple[str, str], tuple[float, float, float]]:
    """(signal, variant label) -> (min, max, rms) as printed; a blank signal cell is the one above."""
    lines = text.splitlines()
    head = next(i for i, s in enumerate(lines) if re.match(r"\s+signal\s+variant\s+min\s+max\s+rms\s*$", s))
    rows, signal = {}, None
    for s in lines[head + 1 :]:
        m = re.match(r"^  (\S*)\s+(k\.k=\S+)\s+(\S+)\s+(\S+)\s+(\S+)\s*$", s)
        if not m:
            break
        signal = m.group(1) or signal
        rows[(signal, m.group(2))] = tuple(float(m.group(j)) for j in (3, 4, 5))
    return rows


def test_summary_has_one_row_per_k_with_numpys_min_max_rms(swept):
    _out, text, arrays, variants = swept
    rows = table_rows(text)
    labels = [f"k.k={k}" for k in KS]
    shown = sorted({s for s, _ in rows})
    assert {"x.y", "v.y"} <= set(shown)  # the views' signals come first
    for signal in shown:
        assert sorted(lab for s, lab in rows if s == signal) == sorted(labels), signal
        for i, v in enumerate(variants):
            col = arrays[signal][:, i].astype(float)
            want = (col.min(), col.max(), np.sqrt(np.mean(col**2)))
            got = rows[(signal, f"k.k={v['k.k']}")]
            assert got == tuple(float(f"{w:.4g}") for w in want), (signal, v, got, want)
    # which row is which k: the first peak of x is the step response's
    for k in KS:
        assert rows[("x.y", f"k.k={k}")][1] == float(f"{first_peak(k):.4g}")
    # the table stays within a screenful: at most 20 rows of numbers, and says what it left out
    assert len(rows) <= 20
    left = next(s for s in text.splitlines() if s.strip().startswith("... ") and "results.npz" in s)
    every = [k for k in arrays if k not in ("t", "step")]
    assert set(re.findall(r"[\w.]+\.y", left)) == set(every) - set(shown)


def test_signal_rows_are_numpys_for_every_signal_and_variant(swept):
    from runner.report import signal_rows
    from runner.results import Results

    out, _text, arrays, _variants = swept
    res = Results.load(out / "results.npz")
    got = list(signal_rows(res))
    assert len(got) == len(res.signals) * len(KS)
    for name, vi, lo, hi, rms in got:
        col = arrays[name][:, vi].astype(float)
        np.testing.assert_allclose(
            [lo, hi, rms], [col.min(), col.max(), np.sqrt(np.mean(col**2))], rtol=1e-12
        )
    # and the first peak, to the sampling of the peak time (dt = 1 ms: relative error < 1e-5)
    for vi, k in enumerate(KS):
        assert abs(arrays["x.y"][:, vi].max() / first_peak(k) - 1) < 1e-5


def test_table_cap_cuts_a_signal_that_alone_overflows(swept):
    from runner.report import signal_table
    from runner.results import Results

    out, *_ = swept
    res = Results.load(out / "results.npz")
    lines = signal_table(res, "R.npz", max_rows=2)
    numbers = [s for s in lines[1:] if re.search(r"k\.k=\d+\s+-?\d", s)]
    assert len(numbers) == 2
    assert any(s.strip() == f"... {len(KS) - 2} more variants of {lines[1].split()[0]}" for s in lines)


def viridis_mpl(x: float) -> np.ndarray:
    import matplotlib

    return np.asarray(matplotlib.colormaps["viridis"](x)[:3]) * 255


def test_png_has_a_legend_of_the_k_values_and_viridis_colours(swept):
    import matplotlib.colors as mc

    from runner.diagram import load
    from runner.report import views_figure
    from runner.results import Results

    out, _text, arrays, variants = swept
    assert (out / "msd_views.png").stat().st_size > 0
    res = Results.load(out / "results.npz")
    system = load(MSD)  # its views: position (x.y), velocity (v.y)
    fig, title = views_figure(system, res)
    try:
        axes = [ax for ax in fig.axes if ax.get_label() != "colour bar"]
        assert [ax.get_ylabel() for ax in axes] == ["position (m)", "velocity (m/s)"]
        leg = axes[0].get_legend()  # the variants are named once, in the top panel
        assert [t.get_text() for t in leg.get_texts()] == [f"k.k={v['k.k']}" for v in variants]
        assert axes[1].get_legend() is None  # one signal there: nothing else to name
        legend_rgb = [np.asarray(mc.to_rgb(h.get_color())) * 255 for h in leg.legend_handles]
        assert len({tuple(np.round(c)) for c in legend_rgb}) == len(KS)  # distinct
        # the ranks 0, 1, 2 of k on viridis 0 .. 0.9 (its pale top left out), as matplotlib has it
        for c, x in zip(legend_rgb, [0.0, 0.45, 0.9]):
            assert np.abs(c - viridis_mpl(x)).max() <= 2.0
        for ax, signal in zip(axes, ["x.y", "v.y"]):
            # each drawn line: the variant of its legend colour (its peak is that variant's)
            for line in ax.get_lines():
                rgb = np.asarray(mc.to_rgb(line.get_color())) * 255
                vi = int(np.argmin([np.abs(rgb - c).max() for c in legend_rgb]))
                assert np.abs(rgb - legend_rgb[vi]).max() < 1e-6
                assert line.get_ydata().max() == arrays[signal][:, vi].max()
        assert "3 variants: k.k" in title
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_many_variants_get_a_colour_bar_of_k(tmp_path):
    import matplotlib.colors as mc
    import matplotlib.pyplot as plt

    from runner.api import simulate
    from runner.diagram import load
    from runner.report import LEGEND_MAX, views_figure, write_views_png

    ks = [5.0 * (i + 1) for i in range(LEGEND_MAX + 2)]
    system = load(sweep_yaml(tmp_path, ks, 0.3))
    res = simulate(system, backend="python")
    fig, _title = views_figure(system, res)
    try:
        bars = [ax for ax in fig.axes if ax.get_label() == "colour bar"]
        assert len(bars) == 1 and bars[0].get_ylabel() == "k.k"
        assert bars[0].get_ylim() == (min(ks), max(ks))
        panels = [ax for ax in fig.axes if ax not in bars]
        assert all(ax.get_legend() is None for ax in panels)
        for ax, signal in zip(panels, ["x.y", "v.y"]):
            lines = ax.get_lines()
            assert len(lines) == len(ks)
            for line, k in zip(lines, ks):  # drawn in variant order, coloured by the value of k
                rgb = np.asarray(mc.to_rgb(line.get_color())) * 255
                assert np.abs(rgb - viridis_mpl(0.9 * (k - min(ks)) / (max(ks) - min(ks)))).max() <= 2.0
                assert line.get_ydata().max() == res[signal][:, ks.index(k)].max()
    finally:
        plt.close(fig)
    assert write_views_png(system, res, tmp_path / "png").stat().st_size > 0


def test_recording_series_carry_the_labels_and_the_pngs_colours(swept):
    import pyarrow as pa
    from rerun.chunk import RrdReader

    from runner.report import variant_colors

    out, _text, _arrays, variants = swept
    reader = RrdReader(str(out / "msd.rrd"))
    names, colors = {}, {}
    for ch in reader.stream():
        rb = ch.to_record_batch()
        if "SeriesLines:names" in rb.schema.names:
            names[str(ch.entity_path)] = rb.column("SeriesLines:names").to_pylist()[-1]
            colors[str(ch.entity_path)] = rb.column("SeriesLines:colors").to_pylist()[-1]
    png = variant_colors(variants)
    for i, v in enumerate(variants):
        for sig in ("x", "v", "k"):
            assert names[f"/v{i}/{sig}/y"] == [f"{sig}.y k.k={v['k.k']}"]
            rgba = colors[f"/v{i}/{sig}/y"][0]
            assert ((rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255) == png[i]
    # the blueprint: each view overlays the three variants of its signal
    queries = {}
    view_names = {}
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb = ch.to_record_batch()
        ent = str(ch.entity_path)
        cols = {f.name: rb.column(f.name).to_pylist() for f in rb.schema if not pa.types.is_timestamp(f.type)}
        if "ViewBlueprint:display_name" in cols:
            view_names[ent] = cols["ViewBlueprint:display_name"][-1][-1]
        if "ViewContents:query" in cols:
            queries[ent.rsplit("/ViewContents", 1)[0]] = cols["ViewContents:query"][-1]
    by_name = {name: sorted(queries.get(ent, [])) for ent, name in view_names.items()}
    assert by_name["position (m)"] == [f"/v{i}/x/y" for i in range(len(KS))]
    assert by_name["velocity (m/s)"] == [f"/v{i}/v/y" for i in range(len(KS))]


def test_labels_of_other_sweeps():
    from runner.report import variant_labels

    grid = [{"k.k": k, "c.k": c} for k in (10, 20) for c in (0.5, 0.8)]
    assert variant_labels(grid) == ["k.k=10 c.k=0.5", "k.k=10 c.k=0.8", "k.k=20 c.k=0.5", "k.k=20 c.k=0.8"]
    assert variant_labels([{}, {}, {}], [4, 5, 6]) == ["seed 4", "seed 5", "seed 6"]
    assert variant_labels([{"k.k": 1}, {"k.k": 1}]) == ["k.k=1 (v0)", "k.k=1 (v1)"]
    assert variant_labels([{"eso.form": "linear"}, {"eso.form": "nonlinear"}]) == [
        "eso.form=linear",
        "eso.form=nonlinear",
    ]
