"""The Python entry points: load a diagram, compile it, run it.

>>> from runner.api import simulate
>>> res = simulate({"name": "decay", "sim": {"t_end": 1.0, "dt": 0.01},
...                 "blocks": {"i": {"type": "integrator", "params": {"x0": 1.0}},
...                            "g": {"type": "gain", "params": {"k": -1.0}}},
...                 "connections": [{"from": "i.y", "to": "g.u"}, {"from": "g.y", "to": "i.u"}]})
>>> round(float(res["i.y"][-1, 0]), 6)
0.367879
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .backends import compile_with
from .diagram import System, load
from .engine import run
from .graph import port_graph, schedule, unit_graph
from .results import Results

__all__ = ["load", "simulate", "System", "Results", "port_graph", "unit_graph", "schedule"]


def simulate(
    diagram: str | Path | dict | System,
    *,
    sets: dict[str, Any] | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    seed: int | None = None,
    scalar: bool | None = None,
    log: list[str] | None = None,
    recorder=None,
    progress=None,
    limits: bool = True,
    backend: str | None = None,
    threads: int | None = None,
) -> Results:
    """Run a diagram (path, YAML text, dict or loaded System) and return its :class:`Results`.

    ``scalar=None`` picks the float fast path for a single scenario and, under the Python backend,
    for each scenario of a batch of at most ``runner.engine.SCALAR_LOOPS_UP_TO`` (arrays above);
    ``True`` runs every scenario on floats, ``False`` forces arrays (of shape (1,) for one
    scenario), both under the Python backend. ``backend`` is ``python``, ``numba`` or ``auto``
    (default: the diagram's ``sim.backend``, else ``$BLOCKRUN_BACKEND``, else auto). The run never
    raises on divergence: check ``res.status`` / ``res.message``. ``limits=False`` runs through
    the signal bounds (``--no-limits``). ``threads`` (default: ``sim.threads``, else 1) runs a
    batch's scenarios on that many threads under the numba backend; the numbers do not depend on it.
    """
    system = (
        diagram if isinstance(diagram, System) else load(diagram, sets=sets, t_end=t_end, dt=dt, seed=seed)
    )
    comp = compile_with(system, backend, scalar=scalar, log=log, threads=threads)
    return run(comp, recorder=recorder, progress=progress, limits=limits)
