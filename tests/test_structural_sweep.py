"""A sweep over a structural parameter runs each structural group as its own compiled batch.

The two sweeps of issue 8: each variant equals its own single run, and the variants differ from
each other where the physics says they must (a saturated voltage stays within its limit).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from runner.api import simulate
from runner.diagram import load

ESO = {
    "name": "eso_form",
    "sim": {"t_end": 2.0, "dt": 1e-3, "solver": "rk4"},
    "blocks": {
        "src": {"type": "sine", "params": {"amplitude": 0.05, "frequency_hz": 1.5}},
        "u": {"type": "constant", "params": {"value": 0.0}},
        "eso": {"type": "extended_state_observer"},
    },
    "connections": [{"from": "src.y", "to": "eso.y"}, {"from": "u.y", "to": "eso.u"}],
}

LOOP = {
    "name": "loop_u_max",
    "sim": {"t_end": 0.5, "dt": 2e-4, "solver": "rk4"},
    "blocks": {
        "ref": {"type": "step", "params": {"t0": 0.01, "after": 2000.0}},
        "road": {"type": "constant", "params": {"value": 0.0}},
        "car": {"type": "hydraulic_quarter_car"},
        "loop": {"type": "hydraulic_force_loop"},
    },
    "connections": [
        {"from": "road.y", "to": "car.zr"},
        {"from": "loop.u", "to": "car.u"},
        {"from": "ref.y", "to": "loop.F_ref"},
        {"from": "car.dP", "to": "loop.dP"},
        {"from": "car.zs_dot", "to": "loop.zs_dot"},
        {"from": "car.zus_dot", "to": "loop.zus_dot"},
    ],
}


def _swept(diagram, key, values):
    d = copy.deepcopy(diagram)
    d["sweep"] = {"mode": "grid", "params": {key: list(values)}}
    return d


def _check_each_variant(diagram, key, values, signals):
    sweep = simulate(_swept(diagram, key, values))
    assert sweep.ok, sweep.message
    singles = [simulate(diagram, sets={key: v}) for v in values]
    for i, single in enumerate(singles):
        assert single.ok, single.message
        for s in signals:  # one structural group per value: each runs alone, so bit for bit
            np.testing.assert_array_equal(
                sweep[s][:, i], single[s][:, 0], err_msg=f"{key}={values[i]!r}: {s}"
            )
    return sweep, singles


def test_eso_form_sweep_runs_each_form():
    sweep, (nonlinear, linear) = _check_each_variant(
        ESO, "eso.form", ["nonlinear", "linear"], ["eso.z1", "eso.z2", "eso.z3"]
    )
    # the two observers differ (fal against linear error feedback): variant 1 is not variant 0
    assert np.max(np.abs(sweep["eso.z3"][:, 0] - sweep["eso.z3"][:, 1])) > 1e-3
    assert load(_swept(ESO, "eso.form", ["nonlinear", "linear"])).n_groups == 2


def test_force_loop_u_max_sweep_saturates_only_the_limited_variant():
    sweep, (free, limited) = _check_each_variant(LOOP, "loop.u_max", [None, 1.0], ["loop.u", "car.dP"])
    assert np.max(np.abs(sweep["loop.u"][:, 1])) <= 1.0  # |u| <= u_max, the saturation's definition
    assert np.max(np.abs(sweep["loop.u"][:, 0])) > 1.0  # the unlimited loop asks for more


def test_summary_says_how_many_structural_groups_ran(tmp_path):
    import yaml

    from runner.cli import main

    path = tmp_path / "eso.yaml"
    path.write_text(yaml.safe_dump(_swept(ESO, "eso.form", ["nonlinear", "linear"])))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([str(path), "--out", str(tmp_path / "out"), "--no-rerun", "--no-plots"])
    assert code == 0
    assert "2 structural groups ran" in buf.getvalue()


def test_non_structural_sweep_is_one_group():
    system = load(_swept(ESO, "eso.b0", [0.02, 0.03]))
    assert system.n_groups == 1


def test_structural_groups_are_recorded_in_the_order_of_the_variants(tmp_path):
    """The groups run apart; the recording holds each variant's own series, bit for bit."""
    pytest.importorskip("rerun")
    from runner.engine import compile_system, run
    from runner.recording import make_recorder, read_recording

    system = load(_swept(ESO, "eso.form", ["nonlinear", "linear"]))
    recorder = make_recorder(system, tmp_path, mode="file")
    res = run(compile_system(system), recorder=recorder)
    assert recorder.error is None, recorder.error
    rec = read_recording(recorder.path)
    for vi in (0, 1):
        steps, vals = rec.signal("eso.z3", variant=vi)
        np.testing.assert_array_equal(vals.reshape(-1), res["eso.z3"][steps, vi])


def test_a_structure_change_through_an_undeclared_parameter_is_a_diagram_error():
    """A block whose configure reads a parameter it does not declare structural is caught."""
    from runner.block import Block, BlockParams, Port, param, register
    from runner.errors import DiagramError

    @register("_test_undeclared_width")
    class _Undeclared(Block):
        """y = sum of n inputs, n not declared structural (a bug the loader must name)."""

        class Params(BlockParams):
            n: int = param(2, "-", "number of inputs", ge=1)

        outputs = (Port("y"),)

        def configure(self, params):
            self.inputs = tuple(Port(f"u{i + 1}") for i in range(params.n))

        def output(self, t, x, u, p):
            return (sum(u),)

    d = {
        "name": "undeclared",
        "sim": {"t_end": 0.1, "dt": 0.01},
        "blocks": {"c": {"type": "constant"}, "s": {"type": "_test_undeclared_width"}},
        "connections": [{"from": "c.y", "to": "s.u1"}, {"from": "c.y", "to": "s.u2"}],
        "sweep": {"params": {"s.n": [2, 3]}},
    }
    with pytest.raises(DiagramError, match="does not declare structural") as ei:
        load(d)
    assert "'n'" in str(ei.value) and ei.value.path == "sweep"
