"""runner.limits: the first crossing of a bound, from blocks' parameters and the diagram's limits:."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.limits import (
    Bound,
    LimitChecker,
    LimitsSpec,
    block_bounds,
    check_limits_section,
    first_crossing,
    resolve_bounds,
)

DT = 1e-3


def sine(amplitude: float, omega: float, T: int = 4000, B: int = 1) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(T) * DT
    return t, np.repeat((amplitude * np.sin(omega * t))[:, None], B, axis=1)


def test_first_crossing_of_a_sine_is_where_asin_says():
    t, x = sine(1.0, 2.0)
    c = first_crossing(t, {"car.deflection": x}, {"car.*": (-0.9, 0.5)})
    t_cross = math.asin(0.5) / 2.0  # x = 0.5 first at this time; the first sample beyond it:
    row = math.floor(t_cross / DT) + 1
    assert (c.row, c.signal, c.block, c.variant, c.side, c.bound) == (
        row,
        "car.deflection",
        "car",
        0,
        "upper",
        0.5,
    )
    assert c.time == pytest.approx(row * DT) and c.value > 0.5 >= x[row - 1, 0]


def test_lower_bound_and_the_earliest_signal_wins():
    t, x = sine(1.0, 2.0)
    sigs = {"a.y": x, "b.y": -x}  # b.y goes below -0.5 exactly when a.y goes above 0.5
    c = first_crossing(t, sigs, {"a.y": (-2.0, 0.5), "b.y": (-0.5, 2.0)})
    assert c.signal == "a.y" and c.side == "upper"  # same row: the first signal in order
    c = first_crossing(t, sigs, {"a.y": (-2.0, 0.6), "b.y": (-0.5, 2.0)})
    assert c.signal == "b.y" and c.side == "lower" and c.bound == -0.5


def test_no_crossing_and_nan_is_no_crossing():
    t, x = sine(0.2, 2.0)
    x[100, 0] = np.nan
    assert first_crossing(t, {"car.deflection": x}, {"car.*": (-0.3, 0.3)}) is None
    assert first_crossing(t, {"car.deflection": x}, {"other.*": (-0.1, 0.1)}) is None


def test_per_variant_bounds_and_the_variant_named():
    t, x = sine(1.0, 2.0, B=3)
    x[:, 1] *= 0.1  # variant 1 stays within 0.1
    c = first_crossing(t, {"car.deflection": x}, {"car.deflection": Bound(-1.0, np.array([2.0, 0.05, 2.0]))})
    row = math.floor(math.asin(0.05 / 0.1) / 2.0 / DT) + 1
    assert (c.variant, c.row, c.bound) == (1, row, 0.05)


def test_vector_signals_name_the_component():
    t = np.arange(10) * DT
    a = np.zeros((10, 2, 3))
    a[7, 1, 2] = 5.0
    a[8, 0, 0] = 5.0
    c = first_crossing(t, {"kf.x": a}, {"kf.x": (-1.0, 1.0)})
    assert (c.row, c.variant, c.component, c.value) == (7, 1, 2, 5.0)


def test_one_sided_limits():
    t, x = sine(1.0, 2.0)
    assert first_crossing(t, {"p.dP": x}, {"p.dP": (-math.inf, 2.0)}) is None
    assert first_crossing(t, {"p.dP": x}, {"p.dP": (0.0, math.inf)}).side == "lower"


def test_message_is_one_line_with_signal_bound_time_block():
    t, x = sine(1.0, 2.0)
    c = first_crossing(t, {"car.deflection": x}, {"car.*": Bound(-0.3, 0.3, "car.travel_limit")})
    msg = c.message(unit="m")
    assert "\n" not in msg
    for words in (
        "car.deflection",
        "upper bound 0.3 m",
        f"t = {c.time:.6g} s",
        "block car",
        "car.travel_limit",
        "--no-limits",
    ):
        assert words in msg, words
    assert "variant" not in msg and "variant 0" in c.message(batch=2)


def test_checker_over_chunks_matches_the_whole():
    t, x = sine(1.0, 2.0, T=4000, B=2)
    y = 0.5 * x
    R = [x, y]
    bounds = resolve_bounds(["car.deflection", "car.zs"], limits={"car.zs": (-0.4, 0.4)})
    ck = LimitChecker([("car.deflection", "car"), ("car.zs", "car")], bounds, dt_row=DT)
    whole = first_crossing(t, {"car.deflection": x, "car.zs": y}, bounds)
    found = None
    for lo in range(0, 4000, 333):
        found = ck.check(R, lo, min(4000, lo + 333))
        if found is not None:
            break
    assert found == whole and found.signal == "car.zs"


def test_checker_on_the_scalar_path():
    t, x = sine(1.0, 2.0)
    ck = LimitChecker(
        [("car.deflection", "car")], {"car.deflection": Bound(-0.5, 0.5)}, dt_row=DT, scalar=True
    )
    c = ck.check([x[:, 0]], 0, 4000)
    assert c.row == math.floor(math.asin(0.5) / 2.0 / DT) + 1 and c.variant == 0
    assert not LimitChecker([("a.y", "a")], {}, DT)


# ---------------------------------------------------------------------------------------------
# Bounds from blocks and the diagram
# ---------------------------------------------------------------------------------------------


class _P:
    def __init__(self, travel_limit, Ps=1e7):
        self.travel_limit, self.Ps = travel_limit, Ps


class FakeCar:
    """What quarter_car / hydraulic_quarter_car will declare."""

    def __init__(self, p):
        self.params = p

    def output_bounds(self, p):
        return {"deflection": (-p.travel_limit, p.travel_limit), "dP": (-p.Ps, p.Ps)}


def test_block_bounds_from_parameters_per_variant():
    blocks = {"car": FakeCar(_P(0.3)), "passive": FakeCar(_P(math.inf, math.inf)), "g": object()}
    params = {"car": [_P(0.3), _P(0.2)], "passive": [_P(math.inf, math.inf)] * 2}
    got = block_bounds(blocks, params)
    assert set(got) == {"car.deflection", "car.dP"}  # infinite bounds are none
    np.testing.assert_array_equal(got["car.deflection"].high, [0.3, 0.2])
    assert got["car.dP"].high == 1e7 and got["car.dP"].low == -1e7


def test_diagram_limits_replace_block_bounds():
    declared = {"car.deflection": Bound(-0.3, 0.3, "declared")}
    got = resolve_bounds(
        ["car.deflection", "car.zs", "x.y"], declared, {"car.*": (-1.0, 1.0), "car.zs": (-0.1, 0.1)}
    )
    assert (got["car.deflection"].high, got["car.zs"].high) == (1.0, 0.1)
    assert "x.y" not in got and got["car.zs"].source == "limits: car.zs"


def test_limits_section_validation():
    spec = LimitsSpec.model_validate({"car.*": [-0.3, 0.3], "p.dP": [-1e7, math.inf]})
    assert spec.root["p.dP"] == (-1e7, math.inf)
    bad_sections = (
        {"a": [1.0, 0.0]},
        {"a": [0.0, math.nan]},
        {"a": [1.0]},
        {"a": "x"},
        {"a": [0, 1, 2]},
        {"a": [False, True]},
    )
    for bad in bad_sections:
        with pytest.raises(ValidationError):
            LimitsSpec.model_validate(bad)
    assert check_limits_section({"car.*": (0, 1), "nope.*": (0, 1)}, ["car.zs"]) == [
        ("nope.*", "limits pattern 'nope.*' matches no signal")
    ]
