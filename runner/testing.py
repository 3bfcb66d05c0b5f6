"""Helpers for testing blocks on their own, outside a diagram.

>>> from runner.testing import make, out
>>> g = make("gain", k=2.0)
>>> out(g, 0.0, (), (3.0,))
(6.0,)
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from .block import Block, get_block_class


def make(type_name: str, name: str = "blk", **params: Any) -> Block:
    """An instance of a registered block type with validated parameters."""
    cls = get_block_class(type_name)
    return cls(name, cls.Params(**params))


def namespace(b: Block, dt: float = 1e-3) -> SimpleNamespace:
    """The prepared parameter namespace ``p`` the runner would pass (one variant)."""
    return SimpleNamespace(**b.prepare(b.params, dt))


def x0(b: Block, dt: float = 1e-3) -> tuple:
    """Initial state tuple: continuous states then discrete ones."""
    p = namespace(b, dt)
    return tuple(b.initial_state(p)) + tuple(b.initial_discrete_state(p))


def _call(fn, b: Block, t, x, u, w, dt, p=None):
    p = namespace(b, dt) if p is None else p
    if b.noise:
        if w is None:
            w = (0.0,) * len(b.noise)
        return fn(t, tuple(x), tuple(u), p, tuple(w))
    return fn(t, tuple(x), tuple(u), p)


def out(b: Block, t, x, u, w=None, dt: float = 1e-3, p=None) -> tuple:
    """``b.output`` at one point; pass ``p=namespace(b)`` to skip ``prepare`` in a loop."""
    return _call(b.output, b, t, x, u, w, dt, p)


def der(b: Block, t, x, u, dt: float = 1e-3, p=None) -> tuple:
    return tuple(b.derivatives(t, tuple(x), tuple(u), namespace(b, dt) if p is None else p))


def upd(b: Block, t, x, u, w=None, dt: float = 1e-3, p=None) -> tuple:
    return _call(b.update, b, t, x, u, w, dt, p)


def as_batch(values, B: int) -> tuple:
    """Repeat float signals into batch arrays of shape (B,) (vectors to (B, N))."""
    return tuple(np.broadcast_to(np.asarray(v, dtype=float), (B,) + np.shape(v)).copy() for v in values)


def chain_diagram(n_blocks: int, t_end: float = 1.0, dt: float = 1e-3) -> dict:
    """A diagram of ``n_blocks`` generic blocks: a step source, then rings of sum, integrator, gain.

    Ring i integrates x_i' = x_{i-1} - k_i x_i (k_i = 1 + 0.01 i), RK4; every signal recorded.
    The benchmark of compile scaling (bench/compile_scaling.py) and its tests grow it.
    """
    rings = max(1, (n_blocks - 1) // 3)
    blocks: dict[str, Any] = {"src": {"type": "step", "params": {"t0": 0.0, "after": 1.0}}}
    conns = []
    prev = "src.y"
    for i in range(rings):
        blocks[f"s{i}"] = {"type": "sum", "params": {"signs": "+-"}}
        blocks[f"x{i}"] = {"type": "integrator"}
        blocks[f"g{i}"] = {"type": "gain", "params": {"k": 1.0 + 0.01 * i}}
        conns += [
            {"from": prev, "to": f"s{i}.u1"},
            {"from": f"g{i}.y", "to": f"s{i}.u2"},
            {"from": f"s{i}.y", "to": f"x{i}.u"},
            {"from": f"x{i}.y", "to": f"g{i}.u"},
        ]
        prev = f"x{i}.y"
    return {
        "name": f"chain{n_blocks}",
        "sim": {"t_end": t_end, "dt": dt, "solver": "rk4"},
        "blocks": blocks,
        "connections": conns,
    }
