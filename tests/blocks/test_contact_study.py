"""The contact measures (blocks/contact_report.py): airborne_share, lift_offs, stop_hits,
stop_share, by hand on known samples and through ``blockrun study`` on
diagrams/examples/wheel_hop.yaml, against the event times of the event-driven solve_ivp of
tests/blocks/contact_reference.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from runner.api import load
from runner.cli import main
from runner.measures import measure_values

from .contact_reference import Bump, Car, reference

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"
NAMES = ["airborne_share", "lift_offs", "stop_hits", "stop_share"]


def test_the_measures_of_known_counters_and_time_integrals():
    """A flight on [0.25, 0.45] s and stop hits at 0.3 and 0.7 s, sampled every 0.1 s."""
    t = np.linspace(0.0, 1.0, 11)
    air = np.clip(t - 0.25, 0.0, 0.2)  # the time integral of the flight's indicator
    lifts = (t >= 0.25).astype(float)
    hits = (t >= 0.3).astype(float) + (t >= 0.7).astype(float)
    on_stops = np.clip(t - 0.3, 0.0, 0.1) + np.clip(t - 0.7, 0.0, 0.05)
    sig = {"time_airborne": air, "lift_offs": lifts, "stop_hits": hits, "time_on_stops": on_stops}
    v = measure_values(t, sig, NAMES, {"late": (0.4, 1.0), "one": (0.5, 0.5)})
    assert v["all.airborne_share"] == pytest.approx(0.2 / 1.0, rel=1e-12)
    assert v["all.lift_offs"] == 1.0 and v["all.stop_hits"] == 2.0
    assert v["all.stop_share"] == pytest.approx(0.15, rel=1e-12)
    assert v["late.airborne_share"] == pytest.approx(0.05 / 0.6, rel=1e-12)  # [0.4, 0.45] of [0.4, 1]
    assert v["late.lift_offs"] == 0.0 and v["late.stop_hits"] == 1.0  # the hit at 0.7 only
    assert v["one.airborne_share"] is None and v["one.stop_hits"] == 0.0  # a window of one sample


STUDY = """
name: wheel_hop_study
diagram: {diagram}
seeds: {{test: [1, 1]}}
variants:
  stiff: {{car.k_stop: 2.0e+5}}
  soft: {{car.k_stop: 5.0e+4}}
reference: stiff
windows: {{bump: [0.5, 1.0]}}
measures: [airborne_share, lift_offs, stop_hits, stop_share]
objective: {{all.stop_hits: 1.0, all.airborne_share: 10.0}}
"""


def _within(spans, t0, t1):
    """Time of ``spans`` inside [t0, t1], and how many of them start in (t0, t1]."""
    time = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in spans)
    return time, sum(1 for a, _ in spans if t0 < a <= t1)


def test_a_study_measures_time_off_the_road_and_stop_hits(tmp_path, monkeypatch):
    monkeypatch.setenv("BLOCKRUN_BACKEND", "python")
    study = tmp_path / "s.yaml"
    study.write_text(STUDY.format(diagram=EXAMPLES / "wheel_hop.yaml"))
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--no-plots", "-q"]) == 0
    data = json.loads((out / "study.json").read_text())
    assert data["passive"] == {}
    system = load(EXAMPLES / "wheel_hop.yaml")
    p, rp = system.block_params["car"][0], system.block_params["road"][0]
    bump = Bump(t1=rp.bumps[0].t1, T=rp.bumps[0].length / rp.v, h=rp.bumps[0].h)
    t_end = system.sim.t_end
    for name, k_stop in (("stiff", 2e5), ("soft", 5e4)):
        ref = reference(
            Car(contact=True, stops=True, L=p.travel_limit, k_stop=k_stop, c_stop=p.c_stop), bump, t_end
        )
        ev = ref.events
        flights = [(a, b) for (n, a), (_, b) in zip(ev, ev[1:]) if n == "lift"]
        stops = [(a, b) for (n, a), (_, b) in zip(ev, ev[1:]) if n in ("ext", "comp")]
        # the releases follow their engagements with no other stop event between (one stop at a time)
        stops = [(a, next(t for m, t in ev if t > a and m.endswith("release"))) for a, _ in stops]
        flights = [(a, next(t for m, t in ev if t > a and m == "land")) for a, _ in flights]
        got = {k: v[0] for k, v in data["measures"][name].items()}
        for window, (t0, t1) in (("all", (0.0, t_end)), ("bump", (0.5, 1.0))):
            air, lifts = _within(flights, t0, t1)
            on, hits = _within(stops, t0, t1)
            assert got[f"{window}.airborne_share"] == pytest.approx(air / (t1 - t0), abs=1e-6 / (t1 - t0))
            assert got[f"{window}.stop_share"] == pytest.approx(on / (t1 - t0), abs=1e-6 / (t1 - t0))
            assert got[f"{window}.lift_offs"] == lifts and got[f"{window}.stop_hits"] == hits
        assert data["objective"][name][0] == pytest.approx(
            got["all.stop_hits"] + 10.0 * got["all.airborne_share"]
        )
    assert data["measures"]["stiff"]["all.stop_share"] != data["measures"]["soft"]["all.stop_share"]


def test_a_car_without_the_options_is_named(tmp_path, capsys, monkeypatch):
    """A study of these measures on a car without tyre_contact / bump_stops: one line, exit 2."""
    import yaml

    from .test_contact import THROW, car_diagram

    monkeypatch.setenv("BLOCKRUN_BACKEND", "python")
    diagram = tmp_path / "plain_car.yaml"
    diagram.write_text(yaml.safe_dump(car_diagram({}, THROW)))
    study = tmp_path / "s.yaml"
    study.write_text(STUDY.format(diagram=diagram).replace("car.k_stop", "car.Ks"))
    assert main(["study", str(study), "--out", str(tmp_path / "o"), "--no-plots", "-q"]) == 2
    err = capsys.readouterr().err
    assert "the car car has no lift_offs output" in err and "car.tyre_contact: true" in err
