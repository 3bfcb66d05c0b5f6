"""Subsystems: flattened with dotted names, exposed ports, parameter overrides from the parent and --set."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from runner.api import load, simulate
from runner.cli import main

DATA = Path(__file__).parent / "data"


def damped(t, kp, kd):
    """x'' + kd x' + kp x = 0, x(0) = 1, x'(0) = 0 (underdamped)."""
    s = kd / 2
    wd = np.sqrt(kp - s * s)
    return np.exp(-s * t) * (np.cos(wd * t) + s / wd * np.sin(wd * t))


def test_flattened_names_and_exposed_ports():
    system = load(DATA / "pd_mass.yaml")
    assert {"ctrl.kp", "ctrl.kd", "ctrl.s", "ctrl.inner.g", "v", "x"} == set(system.blocks)
    drivers = {c.dst: c.src for c in system.connections}
    assert drivers["ctrl.kp.u"] == "x.y" and drivers["ctrl.kd.u"] == "v.y"
    assert drivers["v.u"] == "ctrl.inner.g.y"
    assert system.aliases["ctrl.u"] == "ctrl.inner.g.y" and system.aliases["ctrl.inner.y"] == "ctrl.inner.g.y"
    assert system.public("ctrl.inner.g.y") == "ctrl.u" and system.resolve("ctrl.u") == "ctrl.inner.g.y"
    res = simulate(system)
    np.testing.assert_allclose(res["x.y"][:, 0], damped(res.t, 4.0, 2.0), atol=1e-9)
    # exposed outputs are addressable by their subsystem names
    np.testing.assert_array_equal(res["ctrl.u_raw"], res["ctrl.s.y"])


def test_parent_override_and_set_into_subsystem(tmp_path):
    res = simulate(DATA / "pd_mass.yaml", sets={"ctrl.kp.k": 9.0})
    np.testing.assert_allclose(res["x.y"][:, 0], damped(res.t, 9.0, 2.0), atol=1e-9)
    shutil.copytree(DATA, tmp_path / "data")
    tmp = tmp_path / "data" / "pd_mass.yaml"
    tmp.write_text(tmp.read_text().replace("{kd.k: 2.0}", "{kd.k: 3.0}"))
    res = simulate(tmp)
    np.testing.assert_allclose(res["x.y"][:, 0], damped(res.t, 4.0, 3.0), atol=1e-9)
    # nested: an override two levels down changes the inner gain (u = 0.5 (-(kp x + kd v)))
    res = simulate(tmp, sets={"ctrl.inner.g.k": 0.5})
    np.testing.assert_allclose(res["x.y"][:, 0], damped(res.t, 2.0, 1.5), atol=1e-9)


def test_cli_set_into_subsystem(tmp_path, capsys):
    rc = main(
        [
            str(DATA / "pd_mass.yaml"),
            "--no-rerun",
            "--no-plots",
            "--out",
            str(tmp_path),
            "--set",
            "ctrl.kp.k=9",
            "--t-end",
            "1.0",
        ]
    )
    assert rc == 0
    z = np.load(tmp_path / "results.npz")
    np.testing.assert_allclose(z["x.y"][:, 0], damped(z["t"], 9.0, 2.0), atol=1e-9)
    assert z["t"][-1] == pytest.approx(1.0)


def test_log_selection_by_exposed_name_follows_nested_aliases():
    # ctrl.u -> ctrl.inner.y -> ctrl.inner.g.y: selecting the outermost name records the port
    res = simulate(DATA / "pd_mass.yaml", log=["ctrl.u"], t_end=0.1)
    assert set(res.signals) == {"ctrl.u"}  # stored once, under its public name
    assert res["ctrl.u"] is res["ctrl.inner.g.y"] is res["ctrl.inner.y"]
