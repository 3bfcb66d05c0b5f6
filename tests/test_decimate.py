"""runner.report.decimate: the copy of a line the PNGs draw keeps every bin's extremes, in time
order, within its bound of points; and every PNG writer draws through it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blocks import quarter_car_report
from runner import report
from runner.api import load, simulate
from runner.report import PLOT_BINS, decimate
from tests.test_report import two_cars


def check_bins(y: np.ndarray, n_bins: int) -> None:
    """Decimate ``y`` against ``t = 0, 1, 2, ...`` and check it against the raw samples, bin by bin.

    The bins are the ones the docstring promises (``n_bins`` runs of ``ceil(T / n_bins)``
    samples); every property is computed here from the raw samples with a plain loop.
    """
    n = len(y)
    t = np.arange(n, dtype=float)
    td, yd = decimate(t, y, n_bins)
    idx = td.astype(int)
    assert np.array_equal(td, idx)  # drawn points are raw samples, at their own times ...
    assert np.all(np.diff(idx) > 0)  # ... in time order, none twice
    np.testing.assert_array_equal(yd, y[idx])  # bit for bit (NaN where NaN)
    if n <= 4 * n_bins:
        assert np.array_equal(idx, np.arange(n))  # short: the raw line itself
        return
    size = -(-n // n_bins)
    bins_with_nan = 0
    for lo in range(0, n, size):
        raw = y[lo : lo + size]
        mine = yd[(idx >= lo) & (idx < lo + size)]
        assert lo in idx and lo + len(raw) - 1 in idx  # the bin's first and last samples
        fin = raw[~np.isnan(raw)]
        if fin.size:
            assert np.nanmin(mine) == fin.min() and np.nanmax(mine) == fin.max()
        if np.isnan(raw).any():
            bins_with_nan += 1
            assert np.isnan(mine).any()  # the line breaks where the raw one does
    assert len(idx) <= 4 * n_bins + bins_with_nan
    fin = y[~np.isnan(y)]
    if fin.size:
        assert np.nanmin(yd) == fin.min() and np.nanmax(yd) == fin.max()


@pytest.mark.parametrize("n", [1, 7, 4000, 4001, 10_007, 100_001])
@pytest.mark.parametrize("kind", ["noise", "walk", "spikes", "held"])
def test_seeded_signals_keep_every_bins_extremes(n, kind):
    rng = np.random.default_rng(n)
    y = {
        "noise": lambda: rng.standard_normal(n),
        "walk": lambda: np.cumsum(rng.standard_normal(n)),
        "spikes": lambda: np.where(rng.random(n) < 1e-3, 50.0, 0.0) * rng.choice([-1, 1], n),
        "held": lambda: np.repeat(rng.standard_normal(-(-n // 5)), 5)[:n],
    }[kind]()
    check_bins(y, 1000)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 3000),
    n_bins=st.integers(1, 200),
    seed=st.integers(0, 2**32 - 1),
    nan_share=st.sampled_from([0.0, 0.0, 0.01, 0.5, 1.0]),
    inf=st.booleans(),
)
def test_random_signals_with_nan_and_inf(n, n_bins, seed, nan_share, inf):
    rng = np.random.default_rng(seed)
    y = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4)
    y[rng.random(n) < nan_share] = np.nan
    if inf:
        y[rng.integers(n)] = rng.choice([np.inf, -np.inf])
    check_bins(y, n_bins)


def test_a_one_sample_peak_survives_and_the_bound_holds():
    t = np.arange(100_001) * 2e-4
    y = np.sin(2 * np.pi * t)
    y[54_321] = 7.0  # one sample: stride sampling would miss it
    td, yd = decimate(t, y)
    assert len(td) <= 4 * PLOT_BINS and yd.max() == 7.0 and td[np.argmax(yd)] == t[54_321]
    short_t, short_y = t[:4000], y[:4000]
    td, yd = decimate(short_t, short_y)
    assert td is short_t and yd is short_y  # already short: not copied


def test_a_stopped_runs_nan_tail_stays_a_gap():
    y = np.concatenate([np.linspace(0.0, 1.0, 60_000), np.full(40_001, np.nan)])
    td, yd = decimate(np.arange(len(y)) * 1e-3, y)
    assert yd[np.isfinite(yd)].max() == 1.0 and np.isnan(yd[-1])
    first_nan = np.flatnonzero(np.isnan(yd))[0]
    assert td[first_nan] == 60_000e-3  # the gap starts where the raw one does


def _drawn(monkeypatch, module) -> list:
    """Capture the figures ``module``'s PNG writers pass to ``save_figure`` (then save them)."""
    figs = []
    real = module.save_figure

    def capture(fig, *a, **kw):
        figs.append(
            [(np.asarray(ln.get_xdata()), np.asarray(ln.get_ydata())) for ax in fig.axes for ln in ax.lines]
        )
        return real(fig, *a, **kw)

    monkeypatch.setattr(module, "save_figure", capture)
    return figs


def test_the_views_png_draws_decimated_lines_with_their_peaks(tmp_path, monkeypatch):
    d = {
        "name": "long",
        "sim": {"t_end": 1.0, "dt": 2e-4},  # 5001 samples
        "blocks": {"s": {"type": "sine"}, "g": {"type": "gain", "params": {"k": 2.0}}},
        "connections": [{"from": "s.y", "to": "g.u"}],
        "views": [{"name": "gain", "signals": ["g.*", "s.y"]}],
    }
    system = load(d)
    res = simulate(system, backend="python")
    res.signals["g.y"][2_345, 0] = 9.0  # a one-sample peak the plot must show
    figs = _drawn(monkeypatch, report)
    assert report.write_views_png(system, res, tmp_path) is not None
    (lines,) = figs
    assert len(lines) == 2
    for (x, y), name in zip(lines, ["g.y", "s.y"]):
        raw = res.signals[name][:, 0]
        assert len(x) <= 4 * PLOT_BINS < len(raw)
        assert y.max() == raw.max() and y.min() == raw.min() and np.all(np.diff(x) > 0)
    assert lines[0][1].max() == 9.0


def test_the_quarter_car_png_draws_decimated_lines(tmp_path, monkeypatch):
    system = load(two_cars(t_end=10.0))  # dt 2 ms: 5001 samples, more than 4 * PLOT_BINS
    res = simulate(system, backend="python")
    figs = _drawn(monkeypatch, quarter_car_report)
    metrics = quarter_car_report.compute_metrics(system, res)
    assert quarter_car_report.write_plots(system, res, metrics, tmp_path)
    (lines,) = figs
    raws = [res[f"{car}.{port}"][:, 0] for port in ("zs_ddot", "deflection") for car in ("ref_car", "car")]
    assert len(lines) == len(raws)
    for (x, y), raw in zip(lines, raws):
        assert len(x) <= 4 * PLOT_BINS < len(raw)
        assert y.max() == raw.max() and y.min() == raw.min() and np.all(np.diff(x) > 0)
