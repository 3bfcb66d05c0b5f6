"""wk_filter: ISO 2631-1's Wk frequency weighting as a continuous LTI filter.

References, none taken from this code's output:

* ISO 8041-1:2017 Annex B, Table B.8: the design-goal Wk factor and phase at the exact
  one-third-octave centres 10^(n/10) Hz, n = -10..26, printed to 4 significant figures. Values as
  transcribed (and checked against the printed dB column) in the public repository
  jmrplens/phonometry, file tests/reference_data/vibration.py (``ISO8041_1_ANNEX_B_FACTORS["Wk"]``,
  ``ISO8041_1_ANNEX_B_PHASES_DEG["Wk"]``); the tolerances of its Table 5 from the same file.
* ISO 2631-1:1997 Table 3, the Wk column (factor x 1000) at the nominal band frequencies
  0.1 - 400 Hz, 3 significant figures, as found in public code implementing ISO 2631 (the search
  tool's code corpus: the full 37-row column in one file, 23-row excerpts in several others,
  some of them shifted by three bands - the alignment below puts 0.482 at 1 Hz, which the
  standard's text and Annex B confirm).
* scipy.signal.lsim of the realisation, and the standard's formulas evaluated directly.
"""

import math

import numpy as np
import pytest
import scipy.signal as ss
from pydantic import ValidationError

from blocks.comfort import (
    WK_PARAMETERS,
    apply_wk,
    wk_filter_ss,
    wk_sections,
    wk_weighting,
)
from runner.api import simulate
from runner.testing import der, make, namespace, out

BANDS = np.arange(-10, 27)  # one-third-octave band numbers, exact centre 10^(n/10) Hz

# ISO 8041-1:2017 Table B.8 (Wk), n = -10..26: weighting factor, 4 significant figures.
ANNEX_B_FACTOR = [
    0.03121,
    0.04931,
    0.07756,
    0.1207,
    0.1832,
    0.2644,
    0.3504,
    0.4188,
    0.4588,
    0.4767,
    0.4825,
    0.4846,
    0.4935,
    0.5308,
    0.6335,
    0.8071,
    0.9648,
    1.039,
    1.054,
    1.037,
    0.9884,
    0.8989,
    0.7743,
    0.6373,
    0.5103,
    0.4031,
    0.316,
    0.2451,
    0.1857,
    0.1339,
    0.08873,
    0.05311,
    0.02922,
    0.01528,
    0.007795,
    0.003935,
    0.001978,
]
# ... and phase in degrees (one continuous branch from near +180 at low frequency).
ANNEX_B_PHASE_DEG = [
    159.8,
    154.3,
    147.1,
    137.7,
    125.4,
    109.9,
    92.2,
    74.54,
    59.44,
    47.96,
    40.06,
    35.55,
    34.48,
    36.45,
    37.98,
    32.73,
    20.35,
    6.309,
    -6.841,
    -19.73,
    -33.3,
    -47.62,
    -61.84,
    -75.03,
    -87.02,
    -98.35,
    -109.9,
    -122.7,
    -137.6,
    -155.2,
    -174.8,
    -194.1,
    -210.7,
    -224.0,
    -234.2,
    -241.9,
    -247.9,
]
# ISO 2631-1:1997 Table 3, Wk factor x 1000 at the nominal frequencies.
NOMINAL_HZ = [
    0.1,
    0.125,
    0.16,
    0.2,
    0.25,
    0.315,
    0.4,
    0.5,
    0.63,
    0.8,
    1,
    1.25,
    1.6,
    2,
    2.5,
    3.15,
    4,
    5,
    6.3,
    8,
    10,
    12.5,
    16,
    20,
    25,
    31.5,
    40,
    50,
    63,
    80,
    100,
    125,
    160,
    200,
    250,
    315,
    400,
]
TABLE3_WK_X1000 = [
    31.2,
    48.6,
    79.0,
    121,
    182,
    263,
    352,
    418,
    459,
    477,
    482,
    484,
    494,
    531,
    631,
    804,
    967,
    1039,
    1054,
    1036,
    988,
    902,
    768,
    636,
    513,
    405,
    314,
    246,
    186,
    132,
    88.7,
    54.0,
    28.5,
    15.2,
    7.90,
    3.98,
    1.95,
]


def half_unit(value, sig):
    """Half a unit in the last place of ``value`` printed to ``sig`` significant figures."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - sig + 1)


# -- the weighting against the standards' tables ---------------------------------------------
@pytest.mark.parametrize("n, factor", list(zip(BANDS, ANNEX_B_FACTOR)))
def test_factor_matches_iso8041_annex_b_to_the_printed_digits(n, factor):
    got = abs(wk_weighting(10.0 ** (n / 10.0)))
    assert abs(got - factor) <= half_unit(factor, 4) * 1.0001, (n, got, factor)


def test_phase_matches_iso8041_annex_b_to_the_printed_digits():
    f = np.logspace(-4, 3, 40001)  # unwrap on a fine grid from far below the band
    phase = np.degrees(np.unwrap(np.angle(wk_weighting(f))))
    assert phase[0] == pytest.approx(180.0, abs=0.1)  # the branch the tables use
    for n, want in zip(BANDS, ANNEX_B_PHASE_DEG):
        got = np.interp(10.0 ** (n / 10.0), f, phase)
        assert abs(got - want) <= half_unit(want, 4) + 1e-3, (n, got, want)


@pytest.mark.parametrize("f, x1000", list(zip(NOMINAL_HZ, TABLE3_WK_X1000)))
def test_factor_matches_iso2631_table3_at_the_nominal_frequencies(f, x1000):
    got = 1000.0 * abs(wk_weighting(f))
    # Table 3 is printed to 3 figures; at the nominal frequencies the formula lands within one
    # unit of the last digit (0.70 unit at 16 Hz, 0.55 at 1.25 Hz: the printed column is not
    # exactly the rounded formula), so one unit (0.1-0.2 %) is the test, not half a unit
    assert abs(got - x1000) <= 2 * half_unit(x1000, 3), (f, got, x1000)


def test_named_points_of_the_curve():
    """The points quoted about Wk: 0.48 at 1 Hz, the plateau above 1 near 4-10 Hz, 0.77 at 16 Hz."""
    assert abs(wk_weighting(1.0)) == pytest.approx(0.482, abs=0.0005)
    assert abs(wk_weighting(2.0)) == pytest.approx(0.531, abs=0.0005)
    assert all(0.96 < abs(wk_weighting(f)) < 1.06 for f in (4.0, 5.0, 6.3, 8.0, 10.0))
    assert abs(wk_weighting(16.0)) == pytest.approx(0.768, abs=0.001)
    assert abs(wk_weighting(0.0)) == 0.0


def test_within_the_iso8041_class_tolerances_everywhere():
    """ISO 8041-1 Table 5: +12 %/-11 % between 10^-0.2 and 10^1.8 Hz, +26 %/-21 % out to
    10^-0.6 and 10^2.2 Hz - checked between the printed bands against the printed factors."""
    f_ref = 10.0 ** (BANDS / 10.0)
    f = np.logspace(-0.6, 2.2, 400)
    ref = np.exp(np.interp(np.log(f), np.log(f_ref), np.log(ANNEX_B_FACTOR)))
    ratio = np.abs(wk_weighting(f)) / ref
    inner = (f >= 10**-0.2) & (f <= 10**1.8)
    assert np.all((ratio[inner] <= 1.12) & (ratio[inner] >= 0.89))
    assert np.all((ratio <= 1.26) & (ratio >= 0.79))


# -- the realisation against the formulas ---------------------------------------------------
def test_state_space_response_equals_the_formulas():
    A, B, C, D = wk_filter_ss()
    assert A.shape == (8, 8) and B.shape == (8, 1) and C.shape == (1, 8)
    assert np.all(D == 0.0)
    assert np.all(np.linalg.eigvals(A).real < 0)
    f = np.logspace(-2, 3, 300)
    H = np.array([(C @ np.linalg.solve(2j * math.pi * fk * np.eye(8) - A, B))[0, 0] for fk in f])
    np.testing.assert_allclose(H, wk_weighting(f), rtol=1e-9)
    # poles: the roots of the four section denominators, from the parameters by hand
    w = {k: 2 * math.pi * WK_PARAMETERS[k] for k in ("f1", "f2", "f4", "f6")}
    qs = (WK_PARAMETERS["Q1"], WK_PARAMETERS["Q2"], WK_PARAMETERS["Q4"], WK_PARAMETERS["Q6"])
    want = np.concatenate([np.roots([1, wi / q, wi * wi]) for wi, q in zip(w.values(), qs)])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(want), rtol=1e-9)


def test_sections_and_overrides():
    secs = wk_sections(f5=2.0, K=2.0)
    assert len(secs) == 4
    assert abs(wk_weighting(1000.0, K=2.0)) == pytest.approx(2 * abs(wk_weighting(1000.0)), rel=1e-12)
    with pytest.raises(TypeError, match="unknown Wk parameter"):
        wk_weighting(1.0, f7=3.0)


# -- the block ------------------------------------------------------------------------------
def test_block_declares_no_feedthrough_and_eight_states():
    b = make("wk_filter")
    assert b.states == tuple(f"x{i}" for i in range(1, 9))
    assert b.feedthrough_of("y") == frozenset()
    p = namespace(b)
    x = tuple(np.linspace(-0.3, 0.4, 8))
    assert out(b, 0.0, x, (1.0,), p=p) == out(b, 0.0, x, (-5.0,), p=p)
    # derivatives are A x + B u with the realisation's matrices
    A, B, C, _ = wk_filter_ss()
    np.testing.assert_allclose(
        der(b, 0.0, x, (0.7,), p=p), A @ np.array(x) + B[:, 0] * 0.7, rtol=1e-12, atol=1e-12
    )
    assert out(b, 0.0, x, (0.0,), p=p)[0] == pytest.approx(float(C[0] @ np.array(x)), rel=1e-12)


def test_a_sweep_over_a_corner_frequency_equals_its_single_runs():
    """The coefficients are structural: a sweep over f5 runs one batch per value, each equal to
    the single run with that value (and a batch of one value equals the float path)."""
    from runner.api import simulate

    def diagram(f5):
        return {
            "name": "wk_sweep",
            "sim": {"t_end": 0.5, "dt": 0.001},
            "blocks": {
                "src": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 3.0}},
                "wk": {"type": "wk_filter", "params": {"f5": f5}},
            },
            "connections": [{"from": "src.y", "to": "wk.u"}],
        }

    f5s = [2.0, 2.37, 2.9]
    swept = diagram(2.37)
    swept["sweep"] = {"mode": "grid", "params": {"wk.f5": f5s}}
    res = simulate(swept)
    assert res.status == "ok"
    for k, f5 in enumerate(f5s):
        single = simulate(diagram(f5))
        np.testing.assert_array_equal(res["wk.y"][:, k], single["wk.y"][:, 0])
    assert not np.allclose(res["wk.y"][:, 0], res["wk.y"][:, 2])  # f5 reaches the numbers


@pytest.mark.parametrize("bad", [{"f1": 0.0}, {"Q4": -0.63}, {"f6": -1.0}, {"Wk": 1.0}, {"f5": "low"}])
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("wk_filter", **bad)


def test_block_in_a_diagram_matches_lsim():
    """Four sines (0.7 - 23 Hz) through the block, RK4 at 0.2 ms, against lsim on a 10x finer grid."""
    freqs, amps, phases = (0.7, 3.1, 7.3, 23.0), (1.0, 0.6, 0.8, 0.5), (0.3, 1.1, 2.0, 4.0)
    blocks = {"wk": {"type": "wk_filter"}, "sum": {"type": "sum", "params": {"signs": "++++"}}}
    conns = [{"from": "sum.y", "to": "wk.u"}]
    for i, (f, a, ph) in enumerate(zip(freqs, amps, phases)):
        blocks[f"s{i}"] = {"type": "sine", "params": {"amplitude": a, "frequency_hz": f, "phase": ph}}
        conns.append({"from": f"s{i}.y", "to": f"sum.u{i + 1}"})
    T, dt = 8.0, 2e-4
    res = simulate(
        {
            "name": "wk_lsim",
            "sim": {"t_end": T, "dt": dt, "solver": "rk4"},
            "blocks": blocks,
            "connections": conns,
        }
    )
    assert res.status == "ok"
    tf = np.linspace(0.0, T, round(T / dt) * 10 + 1)
    u = sum(a * np.sin(2 * math.pi * f * tf + ph) for f, a, ph in zip(freqs, amps, phases))
    _, y, _ = ss.lsim(wk_filter_ss(), u, tf)
    got = res["wk.y"][:, 0]
    assert got.shape == y[::10].shape
    assert np.max(np.abs(got - y[::10])) < 1e-5 * np.max(np.abs(y))
    # after the start-up transient the amplitude at each frequency is |Wk(f)| (least squares fit)
    tt = np.arange(got.size) * dt
    keep = tt > 4.0  # the 0.4 Hz high-pass start-up transient has decayed (e^-8)
    cols = [g(2 * math.pi * f * tt[keep]) for f in freqs for g in (np.sin, np.cos)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), got[keep], rcond=None)
    gains = np.hypot(coef[0::2], coef[1::2]) / np.array(amps)
    np.testing.assert_allclose(gains, np.abs(wk_weighting(np.array(freqs))), rtol=2e-3)


def test_apply_wk_equals_lsim_on_samples_and_works_on_columns():
    rng = np.random.default_rng(0)
    dt = 1e-3
    a = rng.normal(size=(3000, 2))
    t = np.arange(a.shape[0]) * dt
    y = apply_wk(a, dt)
    assert y.shape == a.shape
    for j in range(2):
        _, ref, _ = ss.lsim(wk_filter_ss(), a[:, j], t)
        np.testing.assert_allclose(y[:, j], ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    np.testing.assert_allclose(apply_wk(a[:, 0], dt), y[:, 0], rtol=1e-12, atol=1e-15)  # 1-D = column
