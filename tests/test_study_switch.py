"""The clean alpha switch (``fixed_switch``, ``ctrl.alpha_sw`` in the ADRC subsystem).

The reference is the subsystem as it was before the switch (``sat.y`` wired straight to
``y.alpha`` and exposed as ``alpha``), rebuilt here from the shipped file by undoing the edit:
* with ``fixed: null`` every signal of a run is bit-identical to that subsystem's, and the one
  new signal (the saturation's output, now internal) equals alpha;
* with ``fixed: a`` every signal is bit-identical to the old saturation-bounds trick
  (``sat.lower = sat.upper = a``) except the saturation's own output, which keeps adapting;
* fig4's ``alpha_sw.fixed: 0`` gives fig4's numbers of the ``[0, 0]`` saturation;
* a study holding alpha through ``ctrl.alpha_sw.fixed`` gives the numbers of the trick.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.study.cli import run_study

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
SUBSYSTEMS = ("adaptive_adrc.yaml", "adaptive_adrc_rate.yaml")

SINE = {
    "name": "sw",
    "sim": {"t_end": 0.2, "dt": 0.01},
    "blocks": {
        "s": {"type": "sine", "params": {"amplitude": 2.0, "frequency_hz": 3.0}},
        "sw": {"type": "fixed_switch"},
    },
    "connections": [{"from": "s.y", "to": "sw.u"}],
}


def test_fixed_switch_passes_or_holds_also_within_one_batch():
    single = simulate(SINE)
    assert np.array_equal(single["sw.y"], single["s.y"])
    held = simulate(load(SINE, sets={"sw.fixed": 0.3}))
    assert np.all(held["sw.y"] == 0.3)
    mixed = dict(SINE, sweep={"mode": "zip", "params": {"sw.fixed": [None, 0.3, -1.5]}})
    res = simulate(mixed)
    assert np.array_equal(res["sw.y"][:, 0], single["s.y"][:, 0])
    assert np.all(res["sw.y"][:, 1] == 0.3) and np.all(res["sw.y"][:, 2] == -1.5)


@pytest.mark.parametrize("name", SUBSYSTEMS)
def test_shipped_subsystems_route_alpha_through_the_switch(name):
    sub = yaml.safe_load((DIAGRAMS / "subsystems" / name).read_text())
    assert sub["blocks"]["alpha_sw"] == {"type": "fixed_switch"}
    assert sub["outputs"]["alpha"] == "alpha_sw.y"
    wires = [(c["from"], c["to"]) for c in sub["connections"]]
    assert ("sat.y", "alpha_sw.u") in wires and ("alpha_sw.y", "y.alpha") in wires
    assert [w for w in wires if w[0] == "sat.y"] == [("sat.y", "alpha_sw.u")]
    for sensor in ("acc_s", "acc_us", "pot"):  # no pinned seed: the run seed drives the noise
        assert "seed" not in sub["blocks"][sensor].get("params", {})


def without_switch(tmp_path: Path, fig: str, sub: str = "adaptive_adrc.yaml") -> Path:
    """A copy of ``diagrams/<fig>.yaml`` whose subsystem is the shipped one with the switch undone."""
    data = yaml.safe_load((DIAGRAMS / "subsystems" / sub).read_text())
    del data["blocks"]["alpha_sw"]
    data["outputs"]["alpha"] = "sat.y"
    conns = []
    for c in data["connections"]:
        if c == {"from": "sat.y", "to": "alpha_sw.u"}:
            continue
        conns.append(
            {"from": "sat.y", "to": "y.alpha"} if c == {"from": "alpha_sw.y", "to": "y.alpha"} else c
        )
    data["connections"] = conns
    (tmp_path / sub).write_text(yaml.safe_dump(data, sort_keys=False))
    d = yaml.safe_load((DIAGRAMS / f"{fig}.yaml").read_text())
    d["blocks"]["ctrl"]["file"] = str(tmp_path / sub)
    d["blocks"]["ctrl"]["params"] = {
        k: v for k, v in (d["blocks"]["ctrl"].get("params") or {}).items() if not k.startswith("alpha_sw.")
    }
    path = tmp_path / f"{Path(fig).name}_noswitch.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def assert_same_signals(old, new, skip=()):
    """Every signal of ``old`` has the same bits in ``new``; returns new's extra signal names."""
    assert np.array_equal(old.t, new.t) and old.status == new.status == "ok"
    for name, arr in old.signals.items():
        if name in skip:
            continue
        other = new[name]
        assert arr.dtype == other.dtype and arr.shape == other.shape, name
        assert arr.tobytes() == other.tobytes(), f"{name} differs"
    return sorted(set(new.signals) - set(old.signals))


@pytest.mark.parametrize("backend", ["numba", "python"])
def test_adaptive_runs_are_bit_identical_to_the_subsystem_without_the_switch(tmp_path, backend):
    """fig8's first bump (2 s, seed 3): alpha rises to 1 and decays; every signal the same."""
    kw = {"t_end": 2.0, "seed": 3}
    old = simulate(load(without_switch(tmp_path, "fig8"), **kw), backend=backend)
    new = simulate(load(DIAGRAMS / "fig8.yaml", **kw), backend=backend)
    alpha = new["ctrl.alpha"][:, 0]
    assert alpha.max() == 1.0 and alpha[-1] < alpha.max()  # the adaptation is exercised
    assert assert_same_signals(old, new) == ["ctrl.sat.y"]  # the one new recorded signal
    assert np.array_equal(new["ctrl.sat.y"], new["ctrl.alpha"])
    assert np.array_equal(new["ctrl.alpha_sw.y"], old["ctrl.sat.y"])


@pytest.mark.slow
def test_rate_subsystem_adaptive_run_is_bit_identical_without_the_switch(tmp_path):
    kw = {"t_end": 8.0, "seed": 2}
    old = simulate(load(without_switch(tmp_path, "tuned/fig9_linear_rate", "adaptive_adrc_rate.yaml"), **kw))
    new = simulate(load(DIAGRAMS / "tuned" / "fig9_linear_rate.yaml", **kw))
    assert new["ctrl.alpha"].max() > 0.0
    assert assert_same_signals(old, new) == ["ctrl.sat.y"]


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_held_alpha_gives_the_numbers_of_the_saturation_bounds_trick(tmp_path, alpha):
    """Held by the switch or by sat.lower = sat.upper: the same bits everywhere but sat.y."""
    kw = {"t_end": 2.0, "seed": 3}
    trick = load(
        without_switch(tmp_path, "fig8"), sets={"ctrl.sat.lower": alpha, "ctrl.sat.upper": alpha}, **kw
    )
    old = simulate(trick, backend="numba")
    new = simulate(load(DIAGRAMS / "fig8.yaml", sets={"ctrl.alpha_sw.fixed": alpha}, **kw), backend="numba")
    assert np.all(new["ctrl.alpha"] == alpha) and np.all(old["ctrl.alpha"] == alpha)
    assert assert_same_signals(old, new) == ["ctrl.sat.y"]
    # the saturation itself still adapts (its output is just not used)
    assert new["ctrl.sat.y"].max() > 0.3 and new["ctrl.sat.y"].min() == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["fig4", "paper/fig4"])
def test_fig4_switch_at_zero_equals_the_zero_saturation(tmp_path, preset):
    kw = {"t_end": 2.0}
    trick = load(without_switch(tmp_path, preset), sets={"ctrl.sat.lower": 0.0, "ctrl.sat.upper": 0.0}, **kw)
    old, new = (
        simulate(trick, backend="numba"),
        simulate(load(DIAGRAMS / f"{preset}.yaml", **kw), backend="numba"),
    )
    assert new.batch == 10 and np.all(new["ctrl.alpha"] == 0.0)
    assert assert_same_signals(old, new) == []  # fig4 logs no saturation output


STUDY = """\
name: sw
diagram: {diagram}
seeds: {{test: [2, 3]}}
switch: {{fixed_alpha: {targets}}}
variants:
  adaptive: {{ctrl.env.threshold: 0.05}}
  alpha: {{fixed_alpha: [0.0, 0.5, 1.0]}}
measures: [rms_acc, peak_defl, rms_tyre, mean_alpha]
"""


def test_a_study_through_the_switch_gives_the_numbers_of_the_saturation_trick(tmp_path):
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    trick = tmp_path / "trick.yaml"
    trick.write_text(
        STUDY.format(
            diagram=without_switch(tmp_path, "fig9_linear"), targets="[ctrl.sat.lower, ctrl.sat.upper]"
        )
    )
    clean = tmp_path / "clean.yaml"
    clean.write_text(STUDY.format(diagram=DIAGRAMS / "fig9_linear.yaml", targets="[ctrl.alpha_sw.fixed]"))
    a = run_study(trick, tmp_path / "a", **kw)["data"]
    b = run_study(clean, tmp_path / "b", **kw)["data"]
    assert json.dumps(a["measures"]) == json.dumps(b["measures"])
    assert json.dumps(a["passive"]) == json.dumps(b["passive"])
    assert b["measures"]["alpha_0.5"]["all.mean_alpha"] == [0.5, 0.5]
    assert max(b["measures"]["adaptive"]["all.mean_alpha"]) > 0.0
    assert b["variants"]["alpha_0.5"] == {"ctrl.alpha_sw.fixed": 0.5}
