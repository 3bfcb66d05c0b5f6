"""Run a saved ``blockrun graph --code`` loop on its own: ``python loop.py``.

The printed module holds the loop (``_chunk``, ``_final``) and where it came from (``DIAGRAM``,
``SOURCE``, ``SETS``, ``GROUP``). :func:`main` loads that diagram again for the blocks' functions and
parameters, binds them under the names the loop reads, runs the printed loop over the whole run
and prints the last recorded value of every signal (variant 0).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

__all__ = ["main"]


def _system(g: dict[str, Any]):
    from ..diagram import load

    sim = g.get("SIM", {})
    over = {k: sim.get(k) for k in ("t_end", "dt", "seed")}
    if g["DIAGRAM"] and os.path.isfile(g["DIAGRAM"]):
        system = load(g["DIAGRAM"], sets=g["SETS"], **over)
    else:
        system = load(g["SOURCE"], sets=g["SETS"], **over)
    return system.group(g["GROUP"])


def main(g: dict[str, Any]) -> dict[str, Any]:
    """Bind, run the loop defined in ``g`` (a saved module's globals), print and return the last values."""
    from .compile import _compile_group
    from .run import _draw

    comp = _compile_group(_system(g))
    g.update({f"_G_{k}": v for k, v in comp.bindings.items()})
    g.setdefault("math", math)
    g.setdefault("np", np)
    T = comp.N // comp.L + 1
    R = [np.full((T,) + (() if comp.scalar else (comp.B,)) + r.shape, np.nan) for r in comp.records]
    S = [v.copy() if isinstance(v, np.ndarray) else v for v in comp.state_init]
    k, exc = g["_chunk"](0, comp.N, S, _draw(comp, comp.N), R)
    if exc is not None:
        raise exc
    g["_final"](comp.N, S, _draw(comp, 1), R)
    last = {r.name: R[i][-1] if comp.scalar else R[i][-1][0] for i, r in enumerate(comp.records)}
    for name, value in last.items():
        print(f"{name} = {np.asarray(value).tolist()!r}")
    return last
