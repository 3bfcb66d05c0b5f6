"""hydraulic_force_loop: the inner force loop around the hydraulic car (paper-notes, hydraulic
input item).

References: the law written out by hand; the pressure equation itself (the feed-forward must
null dP' when the force is on target); the lead's step response solved by hand; the passive
car's modes from its hand-written matrix; and closed-loop runs through the runner.
"""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import as_batch, der, make, namespace, out

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
ALPHA, BETA, GAMMA, TAU, KV, AP, PS = 4.515e13, 1.0, 1.545e9, 1 / 30, 4e-3, 3.35e-4, 10.3425e6


def closed_loop(F_ref_block, road_block, t_end, dt=2e-4, loop_params=None, car_params=None, passive=False):
    blocks = {
        "fref": F_ref_block,
        "road": road_block,
        "car": {"type": "hydraulic_quarter_car", "params": car_params or {}},
        "loop": {"type": "hydraulic_force_loop", "params": loop_params or {}},
    }
    conns = [
        {"from": "road.zr", "to": "car.zr"},
        {"from": "fref.y", "to": "loop.F_ref"},
        {"from": "car.dP", "to": "loop.dP"},
        {"from": "car.zs_dot", "to": "loop.zs_dot"},
        {"from": "car.zus_dot", "to": "loop.zus_dot"},
        {"from": "loop.u", "to": "car.u"},
    ]
    if passive:
        blocks["ref"] = {"type": "quarter_car"}
        blocks["zero"] = {"type": "constant"}
        conns += [{"from": "road.zr", "to": "ref.zr"}, {"from": "zero.y", "to": "ref.u"}]
    res = simulate(
        {"name": "force_loop", "sim": {"t_end": t_end, "dt": dt}, "blocks": blocks, "connections": conns}
    )
    assert res.status == "ok", res.message
    return res


FLAT = {"type": "bump_road", "params": {"bumps": [100.0]}}  # no bump within the run


# -- the law at hand-computed points --------------------------------------------------------
def test_law_at_a_hand_computed_point():
    loop = make("hydraulic_force_loop")
    F_ref, dP, zs_dot, zus_dot, z = 800.0, 1.2e6, 0.3, -0.1, 0.05
    y = out(loop, 0.0, (z,), (F_ref, dP, zs_dot, zus_dot))
    e = F_ref - AP * dP
    N = ALPHA * AP * 0.4 + BETA * dP  # > 0: the spool opens to the supply, root sees Ps - dP
    r = 1e-4 * e + N / (GAMMA * KV * math.sqrt(PS - dP))
    assert y[1] == pytest.approx(e, rel=1e-13)
    assert y[0] == pytest.approx(TAU / 1e-3 * r + (1 - TAU / 1e-3) * z, rel=1e-12)
    assert der(loop, 0.0, (z,), (F_ref, dP, zs_dot, zus_dot))[0] == pytest.approx((r - z) / 1e-3, rel=1e-12)
    # flow the other way: the root sees Ps + dP
    y = out(loop, 0.0, (0.0,), (0.0, 1.2e6, -0.3, 0.1))
    N = ALPHA * AP * -0.4 + BETA * 1.2e6
    r = 1e-4 * (-AP * 1.2e6) + N / (GAMMA * KV * math.sqrt(PS + 1.2e6))
    assert y[0] == pytest.approx(TAU / 1e-3 * r, rel=1e-12)


def test_feed_forward_nulls_the_pressure_rate_when_the_force_is_on_target():
    """With e = 0 and the spool at Kv u (lead settled), the pressure equation gives dP' = 0."""
    loop = make("hydraulic_force_loop")
    car = make("hydraulic_quarter_car")
    rng = np.random.default_rng(8)
    for _ in range(20):
        dP = float(rng.uniform(-0.8, 0.8) * PS)
        zs_dot, zus_dot = float(rng.normal(0, 0.5)), float(rng.normal(0, 1.0))
        r = out(make("hydraulic_force_loop", tau_c=TAU), 0.0, (0.0,), (AP * dP, dP, zs_dot, zus_dot))[0]
        u = out(loop, 0.0, (r,), (AP * dP, dP, zs_dot, zus_dot))[0]  # z = r: settled lead
        assert u == pytest.approx(r, rel=1e-12)
        x = (0.0, zs_dot, 0.0, zus_dot, dP, KV * u)
        dP_dot = der(car, 0.0, x, (0.0, u))[4]
        assert abs(dP_dot) < 1e-6 * ALPHA * AP * (abs(zs_dot - zus_dot) + 1e-3)


def test_lead_cancels_the_valve_lag():
    """For a constant r the spool follows Kv r (1 - exp(-t / tau_c)) instead of tau's lag."""
    loop = make("hydraulic_force_loop", tau_c=2e-3)
    car = make("hydraulic_quarter_car")
    pl, pc = namespace(loop), namespace(car)
    F = 300.0  # command with dP = 0 and no motion: r = Kf F
    dt, n = 1e-5, 1000
    z, x6 = 0.0, 0.0
    for k in range(1, n + 1):  # loop state and spool only: the rest stays at rest in this check

        def f(z, x6):
            u = loop.output(0.0, (z,), (F, 0.0, 0.0, 0.0), pl)[0]
            return loop.derivatives(0.0, (z,), (F, 0.0, 0.0, 0.0), pl)[0], car.derivatives(
                0.0, (0, 0, 0, 0, 0.0, x6), (0.0, u), pc
            )[5]

        a1 = f(z, x6)
        a2 = f(z + dt / 2 * a1[0], x6 + dt / 2 * a1[1])
        a3 = f(z + dt / 2 * a2[0], x6 + dt / 2 * a2[1])
        a4 = f(z + dt * a3[0], x6 + dt * a3[1])
        z += dt / 6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
        x6 += dt / 6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
        if k % 100 == 0:
            t = k * dt
            assert x6 == pytest.approx(KV * 1e-4 * F * (1 - math.exp(-t / 2e-3)), rel=1e-8)


# -- closed around the hydraulic car --------------------------------------------------------
def test_tracks_a_slow_command_within_two_percent():
    A, f = 500.0, 0.5
    res = closed_loop({"type": "sine", "params": {"amplitude": A, "frequency_hz": f}}, FLAT, 4.0)
    k = res.t >= 1.0
    err = res["car.force"][k, 0] - A * np.sin(2 * math.pi * f * res.t[k])
    assert np.max(np.abs(err)) < 0.02 * A  # stated accuracy: 2 % of the amplitude (10 N)
    assert np.max(np.abs(res["loop.error"][k, 0])) < 0.02 * A


def test_holds_a_constant_force_and_the_car_settles_where_a_force_source_puts_it():
    F = 400.0
    res = closed_loop({"type": "step", "params": {"t0": 0.2, "after": F}}, FLAT, 8.0, dt=5e-4)
    assert res["car.force"][-1, 0] == pytest.approx(F, rel=2e-3)
    # a force F between body and wheel: the body rises F / Ks, the wheel stays (hand result)
    assert res["car.zs"][-1, 0] == pytest.approx(F / KS, rel=0.01)
    assert abs(res["car.zus"][-1, 0]) < 0.01 * F / KS


def test_zero_command_on_a_bump_behaves_like_the_passive_car():
    """A good force loop with F_ref = 0 leaves the spring + damper car (paper-notes, passive)."""
    road = {"type": "bump_road", "params": {"bumps": [0.5]}}
    res = closed_loop({"type": "constant"}, road, 3.0, passive=True)
    assert np.max(np.abs(res["car.force"][:, 0])) < 250.0  # vs ~1.5 kN spring + damper peaks
    for name in ("zs", "deflection"):
        d = np.max(np.abs(res[f"car.{name}"][:, 0] - res[f"ref.{name}"][:, 0]))
        assert d < 0.05 * np.max(np.abs(res[f"ref.{name}"][:, 0])), name


def test_plain_law_is_much_worse_than_the_compensated_one():
    """tau_c = tau, Kf = 3e-5 (paper-notes' plain law) rings: the lead is what makes it track."""
    A, f = 500.0, 0.5
    cmd = {"type": "sine", "params": {"amplitude": A, "frequency_hz": f}}
    plain = closed_loop(cmd, FLAT, 4.0, loop_params={"tau_c": TAU, "Kf": 3e-5})
    k = plain.t >= 1.0
    err = plain["car.force"][k, 0] - A * np.sin(2 * math.pi * f * plain.t[k])
    assert np.max(np.abs(err)) > 0.2 * A


def closed_loop_jacobian(loop_params):
    car = make("hydraulic_quarter_car")
    loop = make("hydraulic_force_loop", **loop_params)
    pc, pl = namespace(car), namespace(loop)

    def f(z):
        x, zl = tuple(map(float, z[:6])), (float(z[6]),)
        ins = (0.0, x[4], x[1], x[3])  # F_ref = 0, dP, zs_dot, zus_dot
        u = loop.output(0.0, zl, ins, pl)[0]
        return np.r_[car.derivatives(0.0, x, (0.0, u), pc), loop.derivatives(0.0, zl, ins, pl)]

    h = np.array([1e-6, 1e-5, 1e-6, 1e-5, 1.0, 1e-9, 1e-6])
    J = np.zeros((7, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = h[j]
        J[:, j] = (f(e) - f(-e)) / (2 * h[j])
    return J


def test_linearised_closed_loop_keeps_the_passive_modes_and_damps_the_force_loop():
    A = np.array(
        [
            [0, 1, 0, 0],
            [-KS / MS, -CS / MS, KS / MS, CS / MS],
            [0, 0, 0, 1],
            [KS / MUS, CS / MUS, -(KS + KUS) / MUS, -CS / MUS],
        ]
    )
    passive = np.sort(np.abs(np.linalg.eigvals(A)))[::2]  # 7.6, 71 rad/s
    ev = np.linalg.eigvals(closed_loop_jacobian({}))
    assert np.all(ev.real < 0)
    osc = ev[ev.imag > 1e-6]
    wn, zeta = np.abs(osc), -osc.real / np.abs(osc)
    i = np.argsort(wn)
    wn, zeta = wn[i], zeta[i]
    assert len(wn) == 3  # body, wheel hop, force loop (the valve pole cancels: real, 30 rad/s)
    assert wn[0] == pytest.approx(passive[0], rel=0.05)
    assert wn[1] == pytest.approx(passive[1], rel=0.10)
    assert zeta[0] > 0.09 and zeta[1] > 0.08
    assert wn[2] > 500 and zeta[2] > 0.5
    # the uncompensated plain law: a barely damped mode near the valve's 30 rad/s
    ev = np.linalg.eigvals(closed_loop_jacobian({"tau_c": TAU, "Kf": 3e-5}))
    osc = ev[ev.imag > 1e-6]
    z = -osc.real / np.abs(osc)
    assert np.any((np.abs(osc) > 20) & (np.abs(osc) < 40) & (z < 0.05))


# -- declarations ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad",
    [
        dict(Kf=-1e-5),
        dict(tau_c=0.0),
        dict(v_floor=0.0),
        dict(v_floor=2.0),
        dict(u_max=0.0),
        dict(tau=0.0),
        dict(Ps=-1.0),
        dict(Ap=-1.0),
        dict(gain=1.0),
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("hydraulic_force_loop", **bad)


@pytest.mark.parametrize("kw", [dict(), dict(feedforward=False)])
def test_declared_feedthrough_holds_numerically(kw):
    loop = make("hydraulic_force_loop", **kw)
    rng = np.random.default_rng(9)
    names = loop.input_names()
    for _ in range(5):
        x = (float(rng.normal(0, 0.5)),)
        u = (
            float(rng.normal(0, 500)),
            float(rng.normal(0, 2e6)),
            float(rng.normal(0, 0.3)),
            float(rng.normal(0, 0.3)),
        )
        y0 = out(loop, 0.0, x, u)
        for i, name in enumerate(names):
            up = list(u)
            up[i] += 0.37 * (1e6 if name == "dP" else 1.0)
            y1 = out(loop, 0.0, x, tuple(up))
            for o, a, b in zip(loop.output_names(), y0, y1):
                if name in loop.feedthrough_of(o):
                    assert a != b, f"{o} is declared to read {name} but does not"
                else:
                    assert a == b, f"{o} reads {name} but does not declare it"


def test_saturation_and_root_floor():
    loop = make("hydraulic_force_loop", u_max=0.5)
    assert out(loop, 0.0, (0.0,), (1e5, 0.0, 0.0, 0.0))[0] == 0.5
    assert out(loop, 0.0, (0.0,), (-1e5, 0.0, 0.0, 0.0))[0] == -0.5
    # at dP = Ps the root would vanish: the floor keeps the feed-forward finite
    y = out(make("hydraulic_force_loop"), 0.0, (0.0,), (0.0, PS, 0.5, 0.0))
    assert all(math.isfinite(v) for v in y)
    N = ALPHA * AP * 0.5 + PS
    r = 1e-4 * (-AP * PS) + N / (GAMMA * KV * math.sqrt(0.01 * PS))
    assert y[0] == pytest.approx(TAU / 1e-3 * r, rel=1e-12)


def test_floats_and_batch_arrays_agree():
    loop = make("hydraulic_force_loop", u_max=3.0)
    rng = np.random.default_rng(10)
    B = 9
    Z = rng.normal(0, 0.5, B)
    U = np.column_stack(
        [rng.normal(0, 500, B), rng.normal(0, 5e6, B), rng.normal(0, 0.3, B), rng.normal(0, 0.3, B)]
    )
    U[0, 1] = 3 * PS  # beyond the supply pressure
    yb, db = out(loop, 0.0, (Z,), tuple(U.T)), der(loop, 0.0, (Z,), tuple(U.T))
    for k in range(B):
        yf = out(loop, 0.0, (float(Z[k]),), tuple(map(float, U[k])))
        df = der(loop, 0.0, (float(Z[k]),), tuple(map(float, U[k])))
        assert all(type(v) is float for v in yf + df)
        np.testing.assert_allclose([a[k] for a in yb], yf, rtol=1e-14, atol=0)
        np.testing.assert_allclose([a[k] for a in db], df, rtol=1e-14, atol=0)
    yr = out(loop, 0.0, as_batch((0.1,), 2), as_batch((100.0, 1e6, 0.1, 0.0), 2))
    assert np.all(np.array(yr)[:, 0] == out(loop, 0.0, (0.1,), (100.0, 1e6, 0.1, 0.0)))
