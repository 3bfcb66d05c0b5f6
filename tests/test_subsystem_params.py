"""A subsystem's own parameters (``params:``): one value its blocks use as ``$name``, set where the
subsystem is used, by ``--set sub.name``, in sweeps, studies and tune ranges.

The answers are independent of the mechanism: a damper subsystem whose two gains both read ``$c``
gives f = c v + c v, which is exactly the force of one gain 2c (doubling is exact in floating
point); the shipped ADRC with b0 as a parameter is compared bit for bit with copies of the same
files that carry the number twice, as they did before.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.cli import main
from runner.errors import DiagramError

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
ADRC = DIAGRAMS / "subsystems" / "adaptive_adrc.yaml"

DAMPER = """\
name: damper
description: a damping force from two halves that share one coefficient
params:
  c: {default: -300.0, unit: N s/m, bounds: [-5000.0, 1000.0], description: damping coefficient of each half}
inputs:
  v: [half1.u, half2.u]
outputs:
  f: total.y
blocks:
  half1: {type: gain, params: {k: $c}}
  half2: {type: gain, params: {k: $c}}
  total: {type: sum, params: {signs: "++"}}
connections:
  - {from: half1.y, to: total.u1}
  - {from: half2.y, to: total.u2}
"""

CAR = """\
name: damped
sim: {{t_end: 0.6, dt: 0.001, solver: rk4, seed: 1}}
blocks:
  iso:     {{type: iso8608_road, params: {{Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}}}
  car:     {{type: quarter_car}}
  passive: {{type: quarter_car}}
  u0:      {{type: constant, params: {{value: 0.0}}}}
  {ctrl}
connections:
  - {{from: iso.zr, to: car.zr}}
  - {{from: iso.zr, to: passive.zr}}
  - {{from: u0.y, to: passive.u}}
  - {{from: car.deflection_rate, to: {ctrl_in}}}
  - {{from: {ctrl_out}, to: car.u}}
"""


def _files(tmp: Path, params: str = "{}", damper: str = DAMPER) -> Path:
    (tmp / "damper.yaml").write_text(damper)
    sub = f"ctrl: {{type: subsystem, file: damper.yaml, params: {params}}}"
    p = tmp / "damped.yaml"
    p.write_text(CAR.format(ctrl=sub, ctrl_in="ctrl.v", ctrl_out="ctrl.f"))
    return p


def _one_gain(tmp: Path, k: float) -> Path:
    """The same car with one gain k in place of the subsystem (the independent answer)."""
    p = tmp / "one_gain.yaml"
    p.write_text(CAR.format(ctrl=f"k: {{type: gain, params: {{k: {k!r}}}}}", ctrl_in="k.u", ctrl_out="k.y"))
    return p


def _swept(p: Path, params: dict) -> Path:
    """The diagram ``p`` with a sweep, as a file beside it (its subsystem named relative to it)."""
    d = yaml.safe_load(p.read_text())
    d["sweep"] = {"mode": "grid", "params": params}
    q = p.with_name(p.stem + "_swept.yaml")
    q.write_text(yaml.safe_dump(d, sort_keys=False))
    return q


def _line_of(path: Path, text: str) -> int:
    return next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if text in ln)


def _error(fn, *a, **kw) -> DiagramError:
    with pytest.raises(DiagramError) as e:
        fn(*a, **kw)
    return e.value


# -- the value reaches every block that reads it -----------------------------------------------
def test_the_default_reaches_both_halves_and_the_force_is_that_of_one_gain_2c(tmp_path):
    p = _files(tmp_path)
    s = load(p)
    assert s.block_params["ctrl.half1"][0].k == s.block_params["ctrl.half2"][0].k == -300.0
    res, ref = simulate(p), simulate(_one_gain(tmp_path, -600.0))
    assert res.ok and ref.ok
    np.testing.assert_array_equal(res["car.zs"], ref["car.zs"])
    np.testing.assert_array_equal(res["ctrl.f"], ref["k.y"])


@pytest.mark.parametrize("how", ["instance", "set"])
def test_the_value_set_where_the_subsystem_is_used_or_by_set_moves_both(tmp_path, how):
    p = _files(tmp_path, "{c: -750.0}") if how == "instance" else _files(tmp_path)
    res = simulate(p, sets={"ctrl.c": -750.0} if how == "set" else None)
    ref = simulate(_one_gain(tmp_path, -1500.0))
    np.testing.assert_array_equal(res["car.zs"], ref["car.zs"])
    np.testing.assert_array_equal(res["car.zus"], ref["car.zus"])


def test_a_sweep_over_the_parameter_gives_per_variant_its_single_run(tmp_path):
    p = _files(tmp_path)
    swept = simulate(_swept(p, {"ctrl.c": [-900.0, 0.0, 200.0]}))
    for i, c in enumerate((-900.0, 0.0, 200.0)):
        single = simulate(p, sets={"ctrl.c": c})
        ref = simulate(_one_gain(tmp_path, 2 * c))
        np.testing.assert_array_equal(swept["car.zs"][:, i], single["car.zs"][:, 0])
        np.testing.assert_array_equal(single["car.zs"], ref["car.zs"])


# -- a driven copy cannot drift ------------------------------------------------------------------
def test_setting_a_block_parameter_the_subsystem_parameter_drives_names_it(tmp_path):
    p = _files(tmp_path)
    e = _error(load, p, sets={"ctrl.half1.k": 1.0})
    assert "ctrl.c" in str(e) and "ctrl.half2.k" in str(e) and "set ctrl.c instead" in str(e)
    # where the subsystem is used
    q = _files(tmp_path, "{half2.k: 1.0}")
    e = _error(load, q)
    assert "ctrl.c" in str(e) and e.file == str(q) and e.path == "blocks.ctrl.params.half2.k"
    assert e.line == _line_of(q, "ctrl: {type: subsystem")
    # in a sweep
    e = _error(load, _swept(_files(tmp_path), {"ctrl.half1.k": [1.0, 2.0]}))
    assert "ctrl.c" in str(e) and e.path == "sweep.params.ctrl.half1.k"


def test_the_command_line_says_it_in_one_line_and_exits_2(tmp_path, capsys):
    fig9 = str(DIAGRAMS / "fig9.yaml")
    assert main(["validate", fig9, "--set", "ctrl.eso.b0=0.03"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "ctrl.b0" in err and "ctrl.drs.b0" in err


# -- bounds, references, defaults --------------------------------------------------------------
def test_a_value_outside_the_declared_bounds_is_an_error_where_it_was_set(tmp_path):
    e = _error(load, _files(tmp_path), sets={"ctrl.c": 2000.0})
    assert "outside its bounds [-5000, 1000]" in str(e) and "--set ctrl.c" in str(e)
    q = _files(tmp_path, "{c: -6000.0}")
    e = _error(load, q)
    assert (
        e.file == str(q)
        and e.path == "blocks.ctrl.params.c"
        and e.line == _line_of(q, "ctrl: {type: subsystem")
    )
    e = _error(load, _swept(_files(tmp_path), {"ctrl.c": [0.0, 5000.0]}))
    assert "sweep variant 1" in str(e) and e.path == "sweep.params.ctrl.c"
    e = _error(load, _files(tmp_path), sets={"ctrl.c": "soft"})
    assert "must be a number" in str(e)


def test_a_reference_to_no_declared_parameter_is_an_error_in_the_subsystem_file(tmp_path):
    p = _files(
        tmp_path,
        damper=DAMPER.replace(
            "half2: {type: gain, params: {k: $c}}", "half2: {type: gain, params: {k: $cc}}"
        ),
    )
    e = _error(load, p)
    assert "$cc names no parameter" in str(e) and "did you mean '$c'?" in str(e)
    assert e.file.endswith("damper.yaml") and e.path == "blocks.half2.params.k"
    assert e.line == _line_of(tmp_path / "damper.yaml", "half2:")


def test_a_parameter_without_default_must_be_given_where_the_subsystem_is_used(tmp_path):
    no_default = DAMPER.replace("default: -300.0, ", "")
    e = _error(load, _files(tmp_path, damper=no_default))
    assert "ctrl.c has no default" in str(e)
    res = simulate(_files(tmp_path, "{c: -300.0}", damper=no_default))
    ref = simulate(_one_gain(tmp_path, -600.0))
    np.testing.assert_array_equal(res["car.zs"], ref["car.zs"])


def test_a_value_the_block_refuses_is_located_at_the_parameter_that_set_it(tmp_path):
    bad = DAMPER.replace("bounds: [-5000.0, 1000.0], ", "")
    p = tmp_path / "sat.yaml"
    sub = bad.replace('total: {type: sum, params: {signs: "++"}}', "total: {type: sum, params: {signs: $c}}")
    sub = sub.replace("c: {default: -300.0,", 'c: {default: "+-",')
    (tmp_path / "damper.yaml").write_text(sub)
    p.write_text(
        CAR.format(ctrl="ctrl: {type: subsystem, file: damper.yaml}", ctrl_in="ctrl.v", ctrl_out="ctrl.f")
    )
    e = _error(load, p)  # the gains refuse "+-" as k; the error points at the declaration's default
    assert e.file.endswith("damper.yaml") and e.path == "params.c.default"


# -- nested subsystems and a diagram's own parameters -------------------------------------------
def test_a_nested_parameter_passes_down_and_only_the_outermost_may_be_set(tmp_path):
    (tmp_path / "damper.yaml").write_text(DAMPER)
    (tmp_path / "outer.yaml").write_text(
        "name: outer\n"
        "params: {gain: {default: -100.0, unit: N s/m}}\n"
        "inputs: {v: inner.v}\n"
        "outputs: {f: inner.f}\n"
        "blocks:\n"
        "  inner: {type: subsystem, file: damper.yaml, params: {c: $gain}}\n"
    )
    p = tmp_path / "nested.yaml"
    p.write_text(
        CAR.format(ctrl="ctrl: {type: subsystem, file: outer.yaml}", ctrl_in="ctrl.v", ctrl_out="ctrl.f")
    )
    s = load(p, sets={"ctrl.gain": -420.0})
    assert s.block_params["ctrl.inner.half1"][0].k == s.block_params["ctrl.inner.half2"][0].k == -420.0
    np.testing.assert_array_equal(
        simulate(p, sets={"ctrl.gain": -420.0})["car.zs"], simulate(_one_gain(tmp_path, -840.0))["car.zs"]
    )
    assert "ctrl.gain" in str(_error(load, p, sets={"ctrl.inner.c": 1.0}))
    e = _error(load, p, sets={"ctrl.inner.half1.k": 1.0})
    assert "ctrl.gain" in str(e) and "ctrl.inner.half2.k" in str(e)


def test_a_top_level_diagram_may_declare_parameters_too(tmp_path):
    p = tmp_path / "top.yaml"
    p.write_text(
        "name: top\nsim: {t_end: 0.01, dt: 0.001}\n"
        "params: {k: {default: 2.0, description: the one gain}}\n"
        "blocks:\n  one: {type: constant, params: {value: 1.5}}\n"
        "  a: {type: gain, params: {k: $k}}\n  b: {type: gain, params: {k: $k}}\n"
        "connections: [{from: one.y, to: a.u}, {from: a.y, to: b.u}]\n"
    )
    assert simulate(p)["b.y"][-1, 0] == 1.5 * 2.0 * 2.0
    assert simulate(p, sets={"k": 3.0})["b.y"][-1, 0] == 1.5 * 3.0 * 3.0
    np.testing.assert_array_equal(simulate(_swept(p, {"k": [1.0, -2.0]}))["b.y"][-1], [1.5, 1.5 * 4.0])


# -- the shipped ADRC: b0 once, figures unchanged ----------------------------------------------
def test_the_adrc_carries_b0_once_and_ctrl_b0_moves_the_eso_and_the_drs():
    spec = yaml.safe_load(ADRC.read_text())
    default = spec["params"]["b0"]["default"]
    assert spec["blocks"]["eso"]["params"]["b0"] == spec["blocks"]["drs"]["params"]["b0"] == "$b0"
    s = load(DIAGRAMS / "fig9.yaml")
    assert s.block_params["ctrl.eso"][0].b0 == s.block_params["ctrl.drs"][0].b0 == default
    s = load(DIAGRAMS / "fig9.yaml", sets={"ctrl.b0": 0.028})  # the README's example
    assert s.block_params["ctrl.eso"][0].b0 == s.block_params["ctrl.drs"][0].b0 == 0.028
    s = load(DIAGRAMS / "paper" / "fig9.yaml")
    assert s.block_params["ctrl.eso"][0].b0 == s.block_params["ctrl.drs"][0].b0 == 0.15


def _literal_copy(tmp: Path, figure: Path) -> Path:
    """``figure`` and the subsystems as they were: b0 written into the ESO and the DRS."""
    sub_dir = tmp / "subsystems"
    sub_dir.mkdir(exist_ok=True)
    for f in (DIAGRAMS / "subsystems").glob("*.yaml"):
        d = yaml.safe_load(f.read_text())
        b0 = d.pop("params")["b0"]["default"]
        d["blocks"]["eso"]["params"]["b0"] = d["blocks"]["drs"]["params"]["b0"] = b0
        (sub_dir / f.name).write_text(yaml.safe_dump(d, sort_keys=False))
    fig = yaml.safe_load(figure.read_text())
    ctrl = fig["blocks"]["ctrl"]
    ctrl["file"] = "subsystems/" + Path(ctrl["file"]).name
    over = ctrl.get("params", {})
    if "b0" in over:
        v = over.pop("b0")
        over["eso.b0"] = over["drs.b0"] = v
    for b in fig["blocks"].values():  # other files named relative to the figure
        if b.get("type") == "subsystem" and b is not ctrl:
            b["file"] = str((figure.parent / b["file"]).resolve())
    out = tmp / figure.name
    out.write_text(yaml.safe_dump(fig, sort_keys=False))
    return out


@pytest.mark.parametrize("figure", ["fig9.yaml", "paper/fig9.yaml", "fig4.yaml", "paper/fig7.yaml"])
def test_every_signal_of_a_figure_is_bit_for_bit_that_of_b0_written_twice(tmp_path, figure):
    shipped = DIAGRAMS / figure
    old = _literal_copy(tmp_path, shipped)
    s = load(shipped)
    t_end = 600 * s.sim.dt
    a, b = simulate(shipped, t_end=t_end), simulate(old, t_end=t_end)
    assert a.status == b.status and set(a.signals) == set(b.signals)
    for k in a.signals:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_a_study_and_a_tune_range_over_the_subsystem_parameter(tmp_path):
    from runner.study import tune as tune_mod
    from runner.study.cli import run_study
    from runner.study.spec import load_study

    _files(tmp_path)
    study = tmp_path / "study.yaml"
    study.write_text(
        "name: damper_study\ndiagram: damped.yaml\nseeds: {test: [3, 4]}\nbaseline: passive\ncar: car\n"
        "variants:\n  soft: {ctrl.c: -100.0}\n  firm: {ctrl.c: -800.0}\n"
        "reference: soft\nmeasures: [rms_acc]\nobjective: {all.rms_acc: 1.0}\ntune:\n  ctrl.c: [-2000.0, 0.0]\n"
    )
    out = run_study(study, tmp_path / "o", plots=False)
    data = out["data"]
    for name, c in (("soft", -100.0), ("firm", -800.0)):
        for i, seed in enumerate(data["seeds"]):
            ref = simulate(_one_gain(tmp_path, 2 * c), seed=seed)["car.zs_ddot"][:, 0]
            assert data["measures"][name]["all.rms_acc"][i] == math.sqrt(float(np.mean(ref * ref)))
    # tune: the range names the subsystem parameter and the preset it writes sets it there
    st = load_study(study)
    space = tune_mod.load_space(st)
    assert space.names == ["ctrl.c"]
    preset = tmp_path / "tuned" / "damped_tuned.yaml"
    preset.parent.mkdir()
    tune_mod.write_preset(st, {"ctrl.c": -640.0}, preset, ["test"])
    assert yaml.safe_load(preset.read_text())["blocks"]["ctrl"]["params"] == {"c": -640.0}
    s = load(preset)
    assert s.block_params["ctrl.half1"][0].k == s.block_params["ctrl.half2"][0].k == -640.0


# -- units through a subsystem, its interface, the schema -----------------------------------------
def test_a_wrong_unit_into_a_subsystem_input_is_a_load_error(tmp_path):
    d = yaml.safe_load((DIAGRAMS / "fig9.yaml").read_text())
    d["blocks"]["ctrl"]["file"] = str(ADRC)
    for b in d["blocks"].values():
        if b.get("type") == "subsystem":
            b["file"] = (
                str((DIAGRAMS / b["file"]).resolve()) if not Path(b["file"]).is_absolute() else b["file"]
            )
    for c in d["connections"]:
        if c["to"] == "ctrl.zs_ddot":
            c["from"] = "car.zs"  # a position (m) into an accelerometer (m/s^2)
    e = _error(load, d)
    assert "unit mismatch" in str(e) and "m/s^2" in str(e)


def test_blockrun_blocks_prints_a_subsystem_interface(capsys):
    assert main(["blocks", str(ADRC)]) == 0
    out = capsys.readouterr().out
    assert "b0 [1/kg] = 0.0279 in [0, inf]" in out and "sets eso.b0, drs.b0" in out
    assert "zs_ddot [m/s^2]" in out and "u [N]" in out
    assert main(["blocks", str(ADRC), "--json"]) == 0
    itf = json.loads(capsys.readouterr().out)
    assert {q["name"]: q["unit"] for q in itf["inputs"]} == {
        "zs_ddot": "m/s^2",
        "zus_ddot": "m/s^2",
        "deflection": "m",
    }
    assert [(d["name"], d["drives"]) for d in itf["params"]] == [("b0", ["eso.b0", "drs.b0"])]
    doc = (ROOT / "docs" / "blocks.md").read_text()
    assert "### diagrams/subsystems/adaptive_adrc.yaml" in doc and "| `b0` | 1/kg | [0, inf] |" in doc


def test_blockrun_blocks_on_a_bad_subsystem_file_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(DAMPER.replace("$c}}\n  total", "$nope}}\n  total"))
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from runner.cli import main; sys.exit(main(sys.argv[1:]))",
            "blocks",
            str(bad),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "$nope names no parameter" in p.stderr


def test_the_schema_takes_declarations_and_references_and_refuses_what_is_neither():
    schema = json.loads((DIAGRAMS / "schema" / "diagram.schema.json").read_text())
    jsonschema.validate(yaml.safe_load(ADRC.read_text()), schema)
    jsonschema.validate(yaml.safe_load(DAMPER), schema)
    for bad in (
        DAMPER.replace("k: $c}}\n  total", "k: c}}\n  total"),  # a plain string is no number
        DAMPER.replace("k: $c}}\n  total", "k: $1c}}\n  total"),  # no parameter name
        DAMPER.replace("description: damping", "help: damping"),  # an unknown key of a declaration
        DAMPER.replace("bounds: [-5000.0, 1000.0]", "bounds: [-5000.0]"),
    ):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(yaml.safe_load(bad), schema)


def test_a_ctrl_b0_sweep_and_study_on_the_shipped_linear_figure_equal_single_runs(tmp_path):
    from runner.study.cli import run_study

    fig = DIAGRAMS / "fig9_linear.yaml"
    t_end = 300 * load(fig).sim.dt
    values = [0.0279, 0.035]
    d = yaml.safe_load(fig.read_text())
    d["sweep"] = {"params": {"ctrl.b0": values}}
    d["blocks"]["ctrl"]["file"] = str((fig.parent / d["blocks"]["ctrl"]["file"]).resolve())
    swept = simulate(d, t_end=t_end)
    old = _literal_copy(tmp_path, fig)
    for i, v in enumerate(values):
        single = simulate(fig, t_end=t_end, sets={"ctrl.b0": v})
        twice = simulate(old, t_end=t_end, sets={"ctrl.eso.b0": v, "ctrl.drs.b0": v})
        for k in single.signals:
            np.testing.assert_array_equal(swept[k][:, i], single[k][:, 0], err_msg=k)
            np.testing.assert_array_equal(single[k], twice[k], err_msg=k)
    study = tmp_path / "b0_study.yaml"
    study.write_text(
        f"name: b0_study\ndiagram: {fig}\nseeds: {{test: [2, 2]}}\nt_end: {t_end!r}\n"
        "variants:\n  b0: {ctrl.b0: [0.0279, 0.035]}\nreference: b0_0.0279\n"
        "measures: [rms_acc]\nobjective: {all.rms_acc: 1.0}\n"
    )
    data = run_study(study, tmp_path / "o", plots=False)["data"]
    for v in values:
        acc = simulate(fig, t_end=t_end, seed=2, sets={"ctrl.b0": v})["car.zs_ddot"][:, 0]
        assert data["measures"][f"b0_{v}"]["all.rms_acc"] == [math.sqrt(float(np.mean(acc * acc)))]


def test_a_top_level_parameter_is_a_tune_key_and_the_preset_sets_its_default(tmp_path):
    from runner.study import tune as tune_mod
    from runner.study.spec import load_study

    p = tmp_path / "top.yaml"
    p.write_text(
        "name: top\nsim: {t_end: 0.05, dt: 0.001}\nparams: {k: {default: 2.0}}\n"
        "blocks:\n  one: {type: constant, params: {value: 1.5}}\n  a: {type: gain, params: {k: $k}}\n"
        "connections: [{from: one.y, to: a.u}]\n"
    )
    study = tmp_path / "s.yaml"
    study.write_text(
        "name: s\ndiagram: top.yaml\nseeds: {test: [1, 1]}\nvariants: {base: {}}\nreference: base\n"
        "signals: {signal: a.y}\nmeasures: [peak]\nobjective: {all.peak: 1.0}\ntune: {k: [1.0, 3.0]}\n"
    )
    st = load_study(study)
    assert tune_mod.load_space(st).names == ["k"]
    preset = tmp_path / "tuned" / "top_tuned.yaml"
    preset.parent.mkdir()
    tune_mod.write_preset(st, {"k": 2.5}, preset, ["test"])
    assert yaml.safe_load(preset.read_text())["params"]["k"]["default"] == 2.5
    assert simulate(preset)["a.y"][-1, 0] == 1.5 * 2.5
    study.write_text(study.read_text().replace("tune: {k:", "tune: {kk:"))
    with pytest.raises(DiagramError, match="nor a parameter the diagram declares"):
        tune_mod.load_space(load_study(study))


def test_a_grandparent_override_of_what_a_nested_parameter_drives_names_the_outermost(tmp_path):
    (tmp_path / "damper.yaml").write_text(DAMPER)
    (tmp_path / "outer.yaml").write_text(
        "name: outer\nparams: {gain: {default: -100.0}}\ninputs: {v: inner.v}\noutputs: {f: inner.f}\n"
        "blocks:\n  inner: {type: subsystem, file: damper.yaml, params: {c: $gain}}\n"
    )
    p = tmp_path / "nested.yaml"
    for over in ("{inner.c: 1.0}", "{inner.half1.k: 1.0}"):
        p.write_text(
            CAR.format(
                ctrl=f"ctrl: {{type: subsystem, file: outer.yaml, params: {over}}}",
                ctrl_in="ctrl.v",
                ctrl_out="ctrl.f",
            )
        )
        e = _error(load, p)
        # both are set by outer's gain (half1.k through inner's c): the error names the outermost
        assert "the parameter ctrl.gain sets it" in str(e), (over, str(e))
        assert e.file == str(p) and e.path == f"blocks.ctrl.params.{over[1:].split(':')[0]}", over


def test_an_override_of_a_parameter_that_refers_to_no_declaration_is_refused(tmp_path):
    bad = DAMPER.replace("half2: {type: gain, params: {k: $c}}", "half2: {type: gain, params: {k: $cc}}")
    e = _error(load, _files(tmp_path, "{half2.k: 1.0}", damper=bad))
    assert "$cc names no parameter" in str(e)
