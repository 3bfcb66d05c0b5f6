"""The peer benchmark's quarter car in PathSim, built from primitive blocks as blockrun's model is.

    python bench/pathsim_qcm.py [--t-end 2]

Needs ``pip install -e ".[bench]"`` (PathSim 0.27.0, pinned: the version the issue quotes). The
model is bench/peer_qcm.py's: quarter car ms 285, mus 41, Ks 17765, Cs 535, Kus 190125; u =
-1000 zs - 500 zs' from separate gain and sum blocks; road 0.05 sin(2 pi 1.5 t); RK4, dt 1 ms.
Two forms: ``blocks`` is blockrun's structure (the car one ODE block, the controller's two gains
and its sum separate blocks, the road a source), ``terms`` builds the car too from primitives
(4 integrators, amplifiers, adders: 20 blocks). A Scope records zs, zs', zus, zus', zr and u.
``peer_qcm.py`` calls :func:`time_pathsim` in its own run when PathSim is installed.
"""

from __future__ import annotations

import argparse
import time

MS, MUS, KS, CS, KUS = 285.0, 41.0, 17765.0, 535.0, 190125.0
DT = 1e-3


def build(form: str = "blocks"):
    """(simulation, scope) of the closed loop: ``form`` is ``"blocks"`` or ``"terms"``."""
    return _build_blocks() if form == "blocks" else _build_terms()


def _car(x, u, t):
    """The quarter car's right-hand side: x = (zs, zs', zus, zus'), u = (zr, force)."""
    import numpy as np

    fs = KS * (x[0] - x[2]) + CS * (x[1] - x[3])
    return np.array([x[1], (-fs + u[1]) / MS, x[3], (fs - KUS * (x[2] - u[0]) - u[1]) / MUS])


def _build_blocks():
    import numpy as np
    from pathsim import Connection, Simulation
    from pathsim.blocks import ODE, Adder, Amplifier, Scope, SinusoidalSource
    from pathsim.solvers import RK4

    road = SinusoidalSource(frequency=1.5, amplitude=0.05)
    car = ODE(_car, np.zeros(4))
    kp, kd, u = Amplifier(-1000.0), Amplifier(-500.0), Adder()
    scope = Scope(labels=["zs", "zs_dot", "zus", "zus_dot", "zr", "u"])
    C = Connection
    connections = [
        C(road, car[0], scope[4]),
        C(car[0], kp, scope[0]),
        C(car[1], kd, scope[1]),
        C(car[2], scope[2]),
        C(car[3], scope[3]),
        C(kp, u[0]),
        C(kd, u[1]),
        C(u, car[1], scope[5]),
    ]
    sim = Simulation([road, car, kp, kd, u, scope], connections, dt=DT, Solver=RK4, log=False)
    return sim, scope


def _build_terms():
    from pathsim import Connection, Simulation
    from pathsim.blocks import Adder, Amplifier, Integrator, Scope, SinusoidalSource
    from pathsim.solvers import RK4

    road = SinusoidalSource(frequency=1.5, amplitude=0.05)
    zs, vs, zus, vus = Integrator(0.0), Integrator(0.0), Integrator(0.0), Integrator(0.0)
    kp, kd, u = Amplifier(-1000.0), Amplifier(-500.0), Adder()
    defl, rate = Adder("+-"), Adder("+-")
    spring, damper, fs = Amplifier(KS), Amplifier(CS), Adder()
    tyre_defl, tyre = Adder("+-"), Amplifier(KUS)
    net_s, acc_s = Adder("-+"), Amplifier(1.0 / MS)
    net_us, acc_us = Adder("+--"), Amplifier(1.0 / MUS)
    scope = Scope(labels=["zs", "zs_dot", "zus", "zus_dot", "zr", "u"])
    blocks = [road, zs, vs, zus, vus, kp, kd, u, defl, rate, spring, damper, fs]
    blocks += [tyre_defl, tyre, net_s, acc_s, net_us, acc_us, scope]
    C = Connection
    connections = [
        C(zs, kp, defl[0], scope[0]),
        C(vs, zs, kd, rate[0], scope[1]),
        C(zus, defl[1], tyre_defl[0], scope[2]),
        C(vus, zus, rate[1], scope[3]),
        C(road, tyre_defl[1], scope[4]),
        C(kp, u[0]),
        C(kd, u[1]),
        C(u, net_s[1], net_us[2], scope[5]),
        C(defl, spring),
        C(rate, damper),
        C(spring, fs[0]),
        C(damper, fs[1]),
        C(fs, net_s[0], net_us[0]),
        C(tyre_defl, tyre),
        C(tyre, net_us[1]),
        C(net_s, acc_s),
        C(acc_s, vs),
        C(net_us, acc_us),
        C(acc_us, vus),
    ]
    sim = Simulation(blocks, connections, dt=DT, Solver=RK4, log=False)
    return sim, scope


def time_pathsim(t_end: float = 2.0, form: str = "blocks"):
    """(us per step, t, zs) of a PathSim run of ``t_end`` seconds (``t``, ``zs``: the scope's)."""
    import numpy as np

    sim, scope = build(form)
    t0 = time.perf_counter()
    sim.run(t_end)
    wall = time.perf_counter() - t0
    t, data = scope.read()
    return 1e6 * wall / round(t_end / DT), np.asarray(t), np.asarray(data[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2.0)
    a = ap.parse_args()
    import pathsim

    for form in ("blocks", "terms"):
        us, t, zs = time_pathsim(a.t_end, form)
        print(
            f"PathSim {pathsim.__version__}, form {form}: {us:.1f} us/step, zs({t[-1]:.4g} s) = {zs[-1]:.6e} m"
        )


if __name__ == "__main__":
    main()
