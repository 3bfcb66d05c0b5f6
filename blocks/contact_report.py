"""Study measures of a car with ``tyre_contact`` / ``bump_stops``: time off the road, stop hits.

Registered in the one measure registry (:mod:`runner.measures`), so ``blockrun study`` and
``tune`` name them in ``measures:`` like the others::

    airborne_share   share of the window's time the wheel is off the road      -
    lift_offs        lift-offs in the window                                  -
    stop_hits        bump stop engagements in the window                      -
    stop_share       share of the window's time a bump stop is engaged         -

They read the car's counters and time integrals, never a thresholded signal: ``time_airborne``
and ``time_on_stops`` are continuous states whose derivatives are the modes (1 while airborne,
|stop|), so their increase over a window is the exact time spent so (the engine switches the
mode at the located event); ``lift_offs`` and ``stop_hits`` count the events. A window
``[t0, t1]`` gives the increase from the sample at t0 to the one at t1: the events in (t0, t1].
The roles (``time_airborne``, ``lift_offs``, ``stop_hits``, ``time_on_stops``) bind to those
outputs of the study's controlled car (``car:``, else the quarter-car default, else the
diagram's only car); there is no passive value (the objective takes the value itself). A car
without the options has no such outputs: the study stops, naming the car and the parameter to
set.
"""

from __future__ import annotations

from runner.measures import Binding, BindingError, Samples, register_measure, register_roles

from .quarter_car_report import _is_car, resolve

__all__ = ["CONTACT_ROLES", "increase", "time_share"]

CONTACT_ROLES = ("time_airborne", "lift_offs", "stop_hits", "time_on_stops")
"""Each role is the car output of the same name."""


def increase(x: Samples, role: str) -> float:
    """How much ``role`` grew over the window: its last sample minus its first."""
    a = x[role]
    return float(a[-1] - a[0])


def time_share(x: Samples, role: str) -> float:
    """``role``'s increase over the window's length (NaN for a window of one sample)."""
    t = x.t
    span = float(t[-1] - t[0])
    return increase(x, role) / span if span > 0.0 else float("nan")


register_measure(
    "airborne_share",
    ("time_airborne",),
    lambda x: time_share(x, "time_airborne"),
    "-",
    "share of time the wheel is off the road",
)
register_measure("lift_offs", ("lift_offs",), lambda x: increase(x, "lift_offs"), "-", "wheel lift-offs")
register_measure("stop_hits", ("stop_hits",), lambda x: increase(x, "stop_hits"), "-", "bump stop hits")
register_measure(
    "stop_share",
    ("time_on_stops",),
    lambda x: time_share(x, "time_on_stops"),
    "-",
    "share of time on a bump stop",
)


def contact_roles(system, needed: set, hints: dict) -> Binding:
    """The contact roles of a study: outputs of the controlled car (``car:``, else the first car
    that is not the passive baseline, as the quarter-car roles pick it; else the diagram's one
    car, passive or not)."""
    _spec, base, cars, _alpha = resolve(system)
    all_cars = [n for n in system.blocks if _is_car(system, n)]
    car = hints.get("car") or next((c for c in cars if c != base), None)
    if car is None and len(all_cars) == 1:
        car = all_cars[0]
    if car is None or not _is_car(system, car):
        raise BindingError(
            f"the car {car!r} is no quarter car of the diagram",
            "car",
            f"name it with car: (cars: {', '.join(all_cars) or 'none'})",
        )
    ports = set(system.blocks[car].output_names())
    out = Binding()
    for role in sorted(needed):
        if role not in ports:
            raise BindingError(
                f"the car {car} has no {role} output (a measure of wheel lift-off or bump stops reads it)",
                "measures",
                f"set {car}.tyre_contact: true (or {car}.bump_stops: true) in the diagram or in overrides:",
            )
        out.run[role] = f"{car}.{role}"
    return out


register_roles(CONTACT_ROLES, contact_roles)
