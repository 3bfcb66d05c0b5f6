"""The clean alpha switch (``fixed_switch``) and the subsystem edit it is meant for: holding alpha
with it gives the numbers of the saturation-bounds trick, and adaptive runs are unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from runner.api import load, simulate
from runner.study.cli import run_study

ROOT = Path(__file__).resolve().parents[1]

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


def edited_copy(tmp_path: Path) -> Path:
    """fig9_linear.yaml with the proposed subsystem edit: sat.y -> alpha_sw (fixed_switch) -> alpha."""
    sub = yaml.safe_load((ROOT / "diagrams" / "subsystems" / "adaptive_adrc.yaml").read_text())
    sub["blocks"]["alpha_sw"] = {"type": "fixed_switch"}
    sub["outputs"]["alpha"] = "alpha_sw.y"
    for c in sub["connections"]:
        if c == {"from": "sat.y", "to": "y.alpha"}:
            c["from"] = "alpha_sw.y"
    sub["connections"].append({"from": "sat.y", "to": "alpha_sw.u"})
    (tmp_path / "adaptive_adrc.yaml").write_text(yaml.safe_dump(sub, sort_keys=False))
    fig = yaml.safe_load((ROOT / "diagrams" / "fig9_linear.yaml").read_text())
    fig["blocks"]["ctrl"]["file"] = str(tmp_path / "adaptive_adrc.yaml")
    path = tmp_path / "fig9_linear.yaml"
    path.write_text(yaml.safe_dump(fig, sort_keys=False))
    return path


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


def test_the_clean_switch_gives_the_numbers_of_the_saturation_trick(tmp_path):
    kw = {"t_end": 0.3, "dt": 0.001, "plots": False}
    trick = tmp_path / "trick.yaml"
    trick.write_text(
        STUDY.format(
            diagram=ROOT / "diagrams" / "fig9_linear.yaml", targets="[ctrl.sat.lower, ctrl.sat.upper]"
        )
    )
    clean = tmp_path / "clean.yaml"
    clean.write_text(STUDY.format(diagram=edited_copy(tmp_path), targets="[ctrl.alpha_sw.fixed]"))
    a = run_study(trick, tmp_path / "a", **kw)["data"]
    b = run_study(clean, tmp_path / "b", **kw)["data"]
    assert json.dumps(a["measures"]) == json.dumps(b["measures"])
    assert a["measures"]["alpha_0.5"]["all.mean_alpha"] == [0.5, 0.5]
    assert max(a["measures"]["adaptive"]["all.mean_alpha"]) > 0.0
