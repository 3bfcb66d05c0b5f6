"""The numbers a loop runs on, per variant: parameter namespaces, initial states, noise streams.

Structure lives in the :class:`~runner.engine.plan.Plan`; this module turns each block's validated
parameters (one per variant) into what the block functions receive as ``p``, stacking values that
differ across the batch into arrays of shape ``(B, ...)``.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..block import Block
from ..diagram import System
from ..errors import DiagramError, SimulationError
from .plan import Plan

__all__ = ["Values", "bind_values", "initial_states", "noise_seeds", "same_value", "stream_seed"]


def same_value(a: Any, b: Any) -> bool:
    """Whether two parameter values are equal (arrays by shape and content)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    try:
        return bool(a == b)
    except Exception:
        return a is b


def _merge_params(block: Block, prepared: list[dict[str, Any]], scalar: bool) -> SimpleNamespace:
    """One namespace: values equal across variants stay as they are, others stack to (B, ...)."""
    if scalar or len(prepared) == 1:
        return SimpleNamespace(**prepared[0])
    merged = {}
    for key in prepared[0]:
        vals = [p[key] for p in prepared]
        if all(same_value(vals[0], v) for v in vals[1:]):
            merged[key] = vals[0]
            continue
        try:
            merged[key] = np.asarray(vals, dtype=float)
        except (TypeError, ValueError):
            raise SimulationError(
                f"block {block.name}: parameter {key!r} differs across the batch but is not numeric; "
                f"declare it structural in {type(block).__name__} (or run those variants separately)"
            ) from None
    return SimpleNamespace(**merged)


def _as_state(values: list[Any], scalar: bool) -> Any:
    if scalar:
        v = values[0]
        return float(v) if np.ndim(v) == 0 else np.array(v, dtype=float)
    return np.array([np.asarray(v, dtype=float) for v in values])


def stream_seed(run_seed: int, block_path: str, own_seed: int | None) -> np.random.SeedSequence:
    """A block's noise stream: its own seed if it has one, else the run seed keyed by its path.

    Keyed by the block's path, so adding a block never changes another block's noise.
    """
    if own_seed is not None:
        return np.random.SeedSequence(int(own_seed))
    return np.random.SeedSequence(int(run_seed), spawn_key=(zlib.crc32(block_path.encode()),))


@dataclass
class Values:
    """Per-block namespaces, the initial state and signal values, and the noise generators."""

    namespaces: dict[str, SimpleNamespace]
    state_init: list[Any]  # continuous states, then discrete ones, in plan order
    signal_init: list[Any]  # one per signal local, in plan order
    # per noisy block: (block, channels, [(generator, variant columns)])
    noise: list[tuple[str, int, list[tuple[np.random.Generator, list[int]]]]]


def initial_states(b: Block, variants: list[SimpleNamespace]) -> tuple[list[tuple], list[tuple]]:
    """Per variant: the block's initial continuous and discrete states, checked for count."""
    xi = [tuple(b.initial_state(v)) for v in variants]
    di = [tuple(b.initial_discrete_state(v)) for v in variants]
    if any(len(v) != len(b.states) for v in xi):
        raise SimulationError(
            f"block {b.name}: initial_state gives {len(xi[0])} values for {len(b.states)} states"
        )
    if any(len(v) != len(b.discrete_states) for v in di):
        raise SimulationError(
            f"block {b.name}: initial_discrete_state gives {len(di[0])} values for "
            f"{len(b.discrete_states)} discrete states"
        )
    return xi, di


def noise_seeds(system: System, names) -> list[tuple[str, list[tuple[np.random.SeedSequence, list[int]]]]]:
    """Per noisy block of ``names``: one stream seed per distinct (own seed, run seed), with the
    variants it serves (both backends draw from these)."""
    out = []
    for n in names:
        groups: dict[tuple, list[int]] = {}
        for vi, pv in enumerate(system.block_params[n]):
            own = getattr(pv, "seed", None)
            groups.setdefault((own, None if own is not None else system.variant_seeds[vi]), []).append(vi)
        out.append((n, [(stream_seed(k[1] or 0, n, k[0]), cols) for k, cols in groups.items()]))
    return out


def _noise_streams(system: System) -> list[tuple[str, int, list[tuple[np.random.Generator, list[int]]]]]:
    """One generator per distinct (own seed, run seed) of a noisy block, with the variants it serves."""
    noisy = [n for n, b in system.blocks.items() if b.noise]
    return [
        (
            n,
            len(system.blocks[n].noise),
            [(np.random.Generator(np.random.PCG64(ss)), cols) for ss, cols in seeds],
        )
        for n, seeds in noise_seeds(system, noisy)
    ]


def _prepared(system: System, n: str, b, h: float) -> list[dict]:
    """Every variant's ``prepare`` of block ``n``; a DiagramError a block raises there (a design
    that fails for its numbers) is located at the diagram and the block when it names no file."""
    try:
        return [b.prepare(pv, h) for pv in system.block_params[n]]
    except DiagramError as e:
        if not e.file:
            e.file, e.path = system.file, e.path or f"blocks {n}"
            e.args = (str(e),)
        raise


def bind_values(system: System, plan: Plan, scalar: bool) -> Values:
    """The numbers of every variant of ``system`` laid out as ``plan`` says."""
    h = system.sim.dt
    namespaces, initial = {}, {}
    for n, b in system.blocks.items():
        per_variant = _prepared(system, n, b, h)
        namespaces[n] = _merge_params(b, per_variant, scalar)
        initial[n] = initial_states(b, [SimpleNamespace(**p) for p in per_variant])
    state_init = []
    for which, slots in ((0, plan.continuous), (1, plan.discrete)):
        for s in slots:
            j = (
                system.blocks[s.block].states if which == 0 else system.blocks[s.block].discrete_states
            ).index(s.state)
            state_init.append(_as_state([x[j] for x in initial[s.block][which]], scalar))
    batch_shape = () if scalar else (system.batch,)
    signal_init = []
    for n, port in plan.signals:
        shape = batch_shape + system.blocks[n].port(port).shape
        signal_init.append(0.0 if shape == () else np.zeros(shape))
    return Values(namespaces, state_init, signal_init, _noise_streams(system))
