"""blockrun linearize against answers written by hand: the quarter car's A, B, C, D from its
parameters, a mass-spring-damper of generic blocks against 1 / (m s^2 + c s + k), sampled loops
against their exact discrete maps, and the ADRC closed loop of fig9_linear against a simulation
of the same diagram with a small sine road (the engine, not the linearisation's own stepping)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import load, simulate
from runner.cli import main
from runner.errors import DiagramError
from runner.linearize import linearize

ROOT = Path(__file__).resolve().parents[1]

QC = {
    "name": "qc",
    "sim": {"t_end": 1.0, "dt": 0.001},
    "blocks": {
        "r": {"type": "constant", "params": {"value": 0.0}},
        "f": {"type": "constant", "params": {"value": 0.0}},
        "car": {
            "type": "quarter_car",
            "params": {"ms": 300.0, "mus": 45.0, "Ks": 16000.0, "Cs": 1000.0, "Kus": 200000.0},
        },
    },
    "connections": [{"from": "r.y", "to": "car.zr"}, {"from": "f.y", "to": "car.u"}],
}


def test_quarter_car_matrices_from_its_parameters():
    ms, mus, ks, cs, kus = 300.0, 45.0, 16000.0, 1000.0, 200000.0
    # x = (zs, zs', zus, zus'), u = (zr, F): ms zs'' = -ks (zs - zus) - cs (zs' - zus') + F,
    # mus zus'' = ks (zs - zus) + cs (zs' - zus') - kus (zus - zr) - F
    A = np.array(
        [
            [0, 1, 0, 0],
            [-ks / ms, -cs / ms, ks / ms, cs / ms],
            [0, 0, 0, 1],
            [ks / mus, cs / mus, -(ks + kus) / mus, -cs / mus],
        ]
    )
    B = np.array([[0, 0], [0, 1 / ms], [0, 0], [kus / mus, -1 / mus]])
    # y = (zs'', zs - zus, Kus (zus - zr))
    C = np.array([A[1], [1, 0, -1, 0], [0, 0, kus, 0]])
    D = np.array([[0, 1 / ms], [0, 0], [-kus, 0]])
    lin = linearize(load(QC), ["car.zr", "car.u"], ["car.zs_ddot", "car.deflection", "car.tire_force"])
    assert lin.period is None and lin.states == ["car.zs", "car.zs_dot", "car.zus", "car.zus_dot"]
    for name, want in zip("ABCD", (A, B, C, D)):
        got = np.asarray(getattr(lin.sys, name))
        assert np.allclose(got, want, rtol=1e-7, atol=1e-9 * np.abs(want).max()), name


def test_mass_spring_damper_of_generic_blocks_is_one_over_m_s2_c_s_k():
    m, c, k = 2.0, 0.8, 30.0  # diagrams/examples/msd.yaml
    system = load(ROOT / "diagrams" / "examples" / "msd.yaml")
    lin = linearize(system, ["force.y"], ["x.y", "v.y"])
    w = np.array([0.3, 1.0, 3.87, 10.0, 40.0])
    resp = lin.sys.frequency_response(w)
    s = 1j * w
    want_x = 1.0 / (m * s**2 + c * s + k)
    got = np.asarray(resp.complex)
    assert np.allclose(got[0, 0], want_x, rtol=1e-7)
    assert np.allclose(got[1, 0], s * want_x, rtol=1e-7)
    assert sorted(np.asarray(lin.sys.poles()).imag) == pytest.approx(
        sorted(np.roots([m, c, k]).imag), rel=1e-7
    )


def test_sampled_feedback_gives_the_exact_discrete_map():
    # x' = -a zoh(x) + u, zoh period T: over a period the slope is constant, so
    # x[k+1] = (1 - a T) x[k] + T u[k] exactly (RK4 integrates a constant exactly)
    a, T = 4.0, 0.005
    d = {
        "name": "zoh_loop",
        "sim": {"t_end": 1.0, "dt": 0.001},
        "blocks": {
            "u": {"type": "constant", "params": {"value": 0.0}},
            "sum": {"type": "sum", "params": {"signs": "+-"}},
            "x": {"type": "integrator"},
            "zoh": {"type": "zero_order_hold", "params": {"sample_time": T}},
            "g": {"type": "gain", "params": {"k": a}},
        },
        "connections": [
            {"from": "u.y", "to": "sum.u1"},
            {"from": "g.y", "to": "sum.u2"},
            {"from": "sum.y", "to": "x.u"},
            {"from": "x.y", "to": "zoh.u"},
            {"from": "zoh.y", "to": "g.u"},
        ],
    }
    lin = linearize(load(d), ["u.y"], ["x.y"])
    assert lin.period == pytest.approx(T)
    assert np.asarray(lin.sys.A)[0, 0] == pytest.approx(1 - a * T, rel=1e-9)
    assert np.asarray(lin.sys.B)[0, 0] == pytest.approx(T, rel=1e-9)
    # a discrete state: x[k+1] = 0.5 x[k] + u[k], y = x
    d2 = {
        "name": "delay_loop",
        "sim": {"t_end": 1.0, "dt": 0.01},
        "blocks": {
            "u": {"type": "constant", "params": {"value": 0.0}},
            "sum": {"type": "sum", "params": {"signs": "++"}},
            "z": {"type": "unit_delay", "params": {"sample_time": 0.01}},
            "g": {"type": "gain", "params": {"k": 0.5}},
        },
        "connections": [
            {"from": "u.y", "to": "sum.u1"},
            {"from": "g.y", "to": "sum.u2"},
            {"from": "sum.y", "to": "z.u"},
            {"from": "z.y", "to": "g.u"},
        ],
    }
    lin2 = linearize(load(d2), ["u.y"], ["z.y"])
    assert [np.asarray(lin2.sys.A)[0, 0], np.asarray(lin2.sys.B)[0, 0]] == pytest.approx([0.5, 1.0], rel=1e-9)
    assert [np.asarray(lin2.sys.C)[0, 0], np.asarray(lin2.sys.D)[0, 0]] == pytest.approx([1.0, 0.0], abs=1e-9)


def test_adrc_closed_loop_at_fixed_alpha_matches_a_small_sine_simulation():
    """fig9_linear with alpha held at 0.5, the road a 0.1 mm sine at 1.5 Hz held over each 1 ms
    (the model's zero-order hold, a zero_order_hold block in the simulation), sensor noise off:
    the steady-state amplitude of zs'' and of the deflection in the engine's simulation equals
    the linear model's |G| at 1.5 Hz (fal is in its linear zone at these amplitudes)."""
    data = yaml.safe_load((ROOT / "diagrams" / "fig9_linear.yaml").read_text())
    data["blocks"]["ctrl"]["file"] = str(ROOT / "diagrams" / "subsystems" / "adaptive_adrc.yaml")
    sets = {"ctrl.alpha_sw.fixed": 0.5}
    sets |= {f"ctrl.{s}.std": 0.0 for s in ("acc_s", "acc_us", "pot")}
    # at = 3 s: the Kalman filter's covariance has settled to its stationary gain (from p0 = 1)
    lin = linearize(load(data, sets=sets), ["car.zr"], ["car.zs_ddot", "car.deflection"], at=3.0)
    assert lin.period == pytest.approx(0.001)
    f0, amp = 1.5, 1e-4
    G = np.asarray(lin.sys(np.exp(2j * math.pi * f0 * lin.period))).reshape(2)
    data["blocks"]["iso"] = {"type": "sine", "params": {"amplitude": amp, "frequency_hz": f0}}
    data["blocks"]["bumps"] = {"type": "constant", "params": {"value": 0.0}}
    data["blocks"]["zoh"] = {"type": "zero_order_hold", "params": {"sample_time": 0.001}}
    data["connections"] = [
        c for c in data["connections"] if c["from"] not in ("iso.zr", "bumps.zr", "road.y")
    ]
    data["connections"] += [
        {"from": "iso.y", "to": "road.u1"},
        {"from": "bumps.y", "to": "road.u2"},
        {"from": "road.y", "to": "zoh.u"},
        {"from": "zoh.y", "to": "car.zr"},
        {"from": "zoh.y", "to": "passive.zr"},
    ]
    data["sim"]["t_end"] = 10.0
    res = simulate(load(data, sets=sets))
    assert res.status == "ok"
    t = np.asarray(res.t)
    keep = t >= 6.0  # the last nine periods, the transient gone
    basis = np.column_stack([np.sin(2 * math.pi * f0 * t[keep]), np.cos(2 * math.pi * f0 * t[keep])])
    for j, sig in enumerate(("car.zs_ddot", "car.deflection")):
        coef, *_ = np.linalg.lstsq(basis, np.asarray(res[sig][keep, 0]), rcond=None)
        assert math.hypot(*coef) / amp == pytest.approx(abs(G[j]), rel=1e-3), sig


def test_cli_prints_the_model_and_bad_names_are_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "qc.yaml"
    f.write_text(yaml.safe_dump(QC))
    assert (
        main(
            [
                "linearize",
                str(f),
                "--inputs",
                "car.zr",
                "--outputs",
                "car.deflection",
                "--json",
                str(tmp_path / "l.json"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "4 states, 1 inputs, 1 outputs (continuous)" in out
    assert main(["linearize", str(f), "--inputs", "car.nope", "--outputs", "car.deflection"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "car.nope" in err[0]


def test_a_ring_buffer_delay_is_refused_by_name_not_linearised_wrong():
    ex = Path(__file__).resolve().parents[1] / "diagrams" / "examples" / "delay_loop.yaml"
    with pytest.raises(DiagramError) as e:
        linearize(load(ex), ["ref.y"], ["plant.y"])
    assert "dead_time" in str(e.value) and "transport_delay" in str(e.value) and "Pade" in e.value.suggestion


def test_the_linearisers_step_is_the_runs_step_bit_for_bit():
    """The linearizer steps the diagram with the engine's own step (runner.engine.step): fig9_linear
    (a Kalman filter sampled every 5 steps, the ADRC, the car) on a bump at 10 ms with no
    roughness, stepped 400 times by the linearizer (its input, the passive car's actuator u0,
    held at its value 0), equals a run of the same diagram without noise, deflection and force to
    the last bit."""
    from runner.linearize import _Evaluator

    quiet = {"iso.intensity": 0.0, "bumps.bumps": [0.01], "ctrl.acc_s.std": 0.0, "ctrl.acc_us.std": 0.0}
    s = load(ROOT / "diagrams" / "fig9_linear.yaml", sets=quiet | {"ctrl.pot.std": 0.0})  # no noise: the
    # linearizer draws none
    ev = _Evaluator(s, ["u0.y"], ["car.deflection", "ctrl.u"])
    states, held = ev.layout.unflat(ev.z_init), None
    ys = []
    for k in range(400):
        states, held, y = ev.step(states, np.array([0.0]), k, held)
        ys.append(y)
    res = simulate(s, t_end=400 * s.sim.dt, backend="python")
    assert np.count_nonzero(np.array(ys)[:, 1]) > 300  # the controller acts on the bump
    for j, name in enumerate(("car.deflection", "ctrl.u")):
        assert np.array_equal(np.array(ys)[:, j], res.signals[name].ravel()[:400]), name
