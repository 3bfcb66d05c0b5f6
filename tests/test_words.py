"""The words a user reads, as a new user found them wanting: each message says what happened, where,
and what to do (issue 21's list)."""

from __future__ import annotations

from pathlib import Path

import pytest

from runner.api import load
from runner.block import registry
from runner.cli import main
from runner.errors import DiagramError

RUNAWAY = """\
name: runaway
sim: {t_end: 2.0, dt: 0.001}
blocks:
  x: {type: integrator, params: {x0: 1.0}}
  k: {type: gain, params: {k: 800.0}}
connections:
  - {from: x.y, to: k.u}
  - {from: k.y, to: x.u}
"""


def test_a_run_that_stopped_early_reports_no_time_per_step(tmp_path, capsys):
    p = tmp_path / "runaway.yaml"
    p.write_text(RUNAWAY)  # x' = 800 x overflows the floats
    rc = main([str(p), "--out", str(tmp_path / "o"), "--no-rerun", "--no-plots", "--backend", "python"])
    out = capsys.readouterr().out
    assert rc == 1 and "diverged" in out
    assert "us/step" not in out
    step = int(out.split("stopped at step ")[1].split()[0])
    # exp(800 t) passes 1.8e308 (the float limit) at t = ln(1.8e308) / 800 = 0.887 s: step ~887
    assert 870 <= step <= 890 and "of 2000" in out


def test_an_algebraic_loop_names_the_line_of_a_connection_on_it(tmp_path):
    p = tmp_path / "loop.yaml"
    p.write_text(
        "name: loop\nblocks:\n  a: {type: gain}\n  b: {type: gain}\n  c: {type: constant}\n  s: {type: sum}\n"
        "connections:\n  - {from: c.y, to: s.u1}\n  - {from: s.y, to: a.u}\n"
        "  - {from: a.y, to: b.u}\n  - {from: b.y, to: s.u2}\n"
    )
    with pytest.raises(DiagramError) as e:
        load(p)
    assert "algebraic loop" in str(e.value)
    assert e.value.file == str(p) and e.value.line in (9, 10, 11)  # one of the three wires of the cycle
    assert e.value.path in ("connections[1]", "connections[2]", "connections[3]")


@pytest.mark.parametrize(
    ("argv", "blamed"),
    [(["--t-end", "-3"], "--t-end"), (["--dt", "0"], "--dt"), (["--set", "sim.dt=-1"], "--set sim.dt")],
)
def test_a_bad_run_setting_from_the_command_line_is_blamed_on_the_command_line(argv, blamed, capsys):
    msd = Path(__file__).resolve().parents[1] / "diagrams" / "examples" / "msd.yaml"
    assert main(["validate", str(msd), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: <command line>: {blamed}: ") and "msd.yaml" not in err


def test_a_tab_in_yaml_is_called_a_tab(tmp_path):
    p = tmp_path / "tab.yaml"
    p.write_text("name: x\nblocks:\n\tg: {type: gain}\n")
    with pytest.raises(DiagramError) as e:
        load(p)
    assert "tab character" in e.value.message and e.value.line == 3 and "spaces" in e.value.suggestion


def test_an_unknown_type_without_a_close_name_hints_at_plugins(tmp_path):
    p = tmp_path / "pl.yaml"
    p.write_text("name: x\nblocks:\n  g: {type: qqzx_vortex}\n")  # like no type, public or not
    with pytest.raises(DiagramError) as e:
        load(p)
    assert "--blocks" in e.value.suggestion and "PYTHONPATH" in e.value.suggestion
    p.write_text("name: x\nblocks:\n  g: {type: gian}\n")  # a typo gets the close name, not the hint
    with pytest.raises(DiagramError) as e:
        load(p)
    assert "did you mean 'gain'" in str(e.value) and "--blocks" not in e.value.suggestion


@pytest.mark.parametrize("type_name", ["state_space", "transfer_function"])
def test_types_whose_ports_follow_from_required_parameters_still_show_ports(type_name):
    d = registry()[type_name].describe()
    assert [q["name"] for q in d["inputs"]] == ["u"] and d["outputs"][0]["name"] == "y"
    assert d["states"]  # the docstring example has states


def test_the_no_display_warning_names_the_file_where_it_will_be(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    msd = Path(__file__).resolve().parents[1] / "diagrams" / "examples" / "msd.yaml"
    out = tmp_path / "o"
    assert main([str(msd), "--out", str(out), "--spawn", "--no-plots", "--t-end", "0.05"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and str(out / "msd.rrd") in err and ".blockrun-staging" not in err
    assert (out / "msd.rrd").is_file()
