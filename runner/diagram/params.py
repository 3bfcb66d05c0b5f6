"""Parameters: ``--set`` overrides, the sweep's variants, per-variant validation and the
structural groups (variants that share every structural parameter value, one compiled batch each)."""

from __future__ import annotations

import difflib
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from ..block import EVERY_STEP, Block, BlockParams, UnknownBlockType, get_block_class
from ..errors import DiagramError
from ..strict import check_seed
from .declared import check_bounds
from .flatten import Flat, FlatBlock, driven_by
from .models import MAX_VARIANTS, DiagramSpec, RangeSpec, SimConfig
from .source import Wording, YamlLines, parse_path, translate

__all__ = [
    "apply_sets",
    "sweep_variants",
    "variant_seeds",
    "Validated",
    "validate_params",
    "group_variants",
    "build_group",
    "check_sample_times",
]


def _set_declared(flat: Flat, key: str, value: Any, where: dict) -> None:
    """The declared parameter ``key`` and everything it drives take ``value``."""
    d = flat.declared[key]
    d.value, d.where = value, where
    for t in d.targets:
        if t in flat.declared:
            _set_declared(flat, t, value, where)
        else:
            blk, _, pname = t.rpartition(".")
            flat.blocks[blk].params[pname] = value
            flat.blocks[blk].origins[pname] = where


def apply_sets(flat: Flat, sets: dict[str, Any], lbl: str) -> dict[tuple[str, str], str]:
    """Write ``--set block.param=value`` (or a declared ``sub.param``) into the flat blocks;
    each (block, param) set -> the ``--set`` key that set it."""
    from_cli: dict[tuple[str, str], str] = {}
    for key, value in sets.items():
        blk, _, pname = key.rpartition(".")
        at = {"file": lbl, "path": "blocks"}
        if key in flat.driven:
            raise driven_by(flat, key, at, "--set")
        if key in flat.declared:
            check_bounds(flat.declared[key], value, at, f" (from --set {key})")
            _set_declared(flat, key, value, at)
            for t in flat.expand(key):
                b, _, p = t.rpartition(".")
                from_cli[(b, p)] = key
            continue
        if not blk:
            raise DiagramError(
                f"--set {key}: names no parameter: {key!r} has no dot"
                + (" and the diagram declares no parameter of that name" if flat.declared else ""),
                file="<command line>",
                suggestion=f"name the block and its parameter, e.g. --set {key}.k=1 "
                "(`blockrun blocks` lists the parameters)",
            )
        if blk not in flat.blocks:
            named = difflib.get_close_matches(key, list(flat.declared), n=1)
            close = difflib.get_close_matches(blk, list(flat.blocks), n=1)
            raise DiagramError(
                f"--set {key}: no block {blk!r}"
                + (" and no parameter of that name" if flat.declared else ""),
                file=lbl,
                path="blocks",
                suggestion=f"did you mean '{named[0]}'?"
                if named
                else f"did you mean '{close[0]}.{pname}'?"
                if close
                else "use --set block.param=value (`blockrun graph` lists the blocks)",
            )
        flat.blocks[blk].params[pname] = value
        from_cli[(blk, pname)] = key
    return from_cli


def _swept_values(spec: DiagramSpec, lbl: str, lines: YamlLines, flat: Flat) -> tuple[list[str], list[list]]:
    names, values = [], []
    for k, v in spec.sweep.params.items():
        blk, _, pn = k.rpartition(".")
        at = {"file": lbl, "path": f"sweep.params.{k}", "line": lines.line(("sweep", "params", k))}
        if k in flat.driven:
            raise driven_by(flat, k, at, "sweep over")
        if k != "sim.seed" and blk not in flat.blocks and k not in flat.declared:
            close = difflib.get_close_matches(blk, list(flat.blocks), n=1)
            raise DiagramError(
                f"sweep parameter {k!r} names no block {blk!r}",
                file=lbl,
                path=f"sweep.params.{k}",
                line=lines.line(("sweep", "params", k)),
                suggestion=f"did you mean '{close[0]}.{pn}'?"
                if close
                else "use block.param (dotted into subsystems)",
            )
        vals = list(np.linspace(v.start, v.stop, v.num)) if isinstance(v, RangeSpec) else list(v)
        names.append(k)
        values.append([float(x) if isinstance(x, np.floating) else x for x in vals])
    return names, values


def sweep_variants(spec: DiagramSpec, lbl: str, lines: YamlLines, flat: Flat) -> list[dict[str, Any]]:
    """One ``{"block.param": value}`` per variant (``[{}]`` without a sweep)."""
    if spec.sweep is None:
        return [{}]
    names, values = _swept_values(spec, lbl, lines, flat)
    at = {"file": lbl, "path": "sweep.params", "line": lines.line(("sweep", "params"))}
    if spec.sweep.mode == "zip":
        if len({len(v) for v in values}) != 1:
            raise DiagramError(
                "zip sweep lists have different lengths "
                f"({', '.join(f'{a}: {len(b)}' for a, b in zip(names, values))})",
                **at,
                suggestion="give every list the same length, or use mode: grid",
            )
        combos = list(zip(*values))
    else:
        total = int(np.prod([len(v) for v in values], dtype=object))
        if total > MAX_VARIANTS:
            raise DiagramError(
                f"the sweep grid has {total} variants, more than {MAX_VARIANTS}",
                **at,
                suggestion="sweep fewer values, or use mode: zip",
            )
        combos = list(itertools.product(*values))
    return [dict(zip(names, c)) for c in combos]


def variant_seeds(variants: list[dict[str, Any]], sim: SimConfig, lbl: str, lines: YamlLines) -> list[int]:
    """Each variant's run seed (a swept ``sim.seed`` is taken out of the variant)."""
    seeds = []
    for v in variants:
        sd = v.pop("sim.seed", sim.seed)
        try:
            check_seed(sd)
        except ValueError as e:
            raise DiagramError(
                f"sweep values of sim.seed: {e}",
                file=lbl,
                path="sweep.params.sim.seed",
                line=lines.line(("sweep", "params", "sim.seed")),
                suggestion="e.g. sim.seed: [1, 2, 3]",
            )
        seeds.append(sd)
    return seeds


@dataclass
class Validated:
    """Every block's type and its validated parameters, one per variant."""

    classes: dict[str, type[Block]]
    block_params: dict[str, list[BlockParams]]


def _block_class(fb: FlatBlock) -> type[Block]:
    try:
        return get_block_class(fb.type)
    except UnknownBlockType as e:
        raise DiagramError(
            str(e).replace(" (`blockrun blocks` lists them)", ""),
            file=fb.file,
            path=f"{fb.yaml_path}.type",
            line=fb.line,
            suggestion="`blockrun blocks` lists the types"
            + (
                ""
                if e.suggestion
                else "; a type from your own module needs --blocks mypkg.myblocks, and the module "
                "importable (PYTHONPATH=. when mypkg lies in the current folder)"
            ),
        ) from None


def _param_error(
    e: ValidationError,
    pdata: dict,
    fb: FlatBlock,
    cls: type[Block],
    vi: int,
    n_variants: int,
    swept: dict[str, str],
    from_cli: dict[tuple[str, str], str],
    flat: Flat,
    lbl: str,
    lines: YamlLines,
) -> DiagramError:
    """The DiagramError of a bad parameter, located where its value was set."""
    wording = Wording(
        noun="parameter",
        owner=f"for block type {fb.type}",
        model=cls.Params,
        known_label=f"parameters of {fb.type}",
        missing_hint="add it under params",
        value_hint="`blockrun blocks` shows the allowed values",
    )
    msg, sugg, loc = translate(e, pdata, wording)
    key = str(loc[0]) if loc else None
    if key is not None and f"{fb.path}.{key}" in swept:  # the bad value came from the sweep
        sk = swept[f"{fb.path}.{key}"]
        where = {"file": lbl, "path": f"sweep.params.{sk}", "line": lines.line(("sweep", "params", sk))}
        if sk != f"{fb.path}.{key}":
            msg += f" (set by {sk})"
        if n_variants > 1:
            msg += f" in sweep variant {vi}"
    elif (fb.path, key) in from_cli:
        msg += f" (from --set {from_cli[(fb.path, key)]})"
        where = {"file": fb.file, "path": f"{fb.yaml_path}.params.{key}", "line": fb.line}
    elif key in fb.origins:  # from a parent's override
        where = fb.origins[key]
    else:
        sub = [str(p) for p in loc]
        where = {
            "file": fb.file,
            "path": f"{fb.yaml_path}.params" + "".join(f".{f}" for f in sub),
            "line": flat.line_in(fb, parse_path(fb.yaml_path) + ["params", *sub]) or fb.line,
        }
    return DiagramError(msg, suggestion=sugg, **where)


def _expanded(flat: Flat, variants: list[dict[str, Any]], lbl: str, lines: YamlLines) -> list[dict[str, Any]]:
    """Each variant as flat ``block.param`` values: a declared parameter's value at every key it drives."""
    out = []
    for vi, var in enumerate(variants):
        e = {}
        for k, v in var.items():
            if k in flat.declared:
                at = {"file": lbl, "path": f"sweep.params.{k}", "line": lines.line(("sweep", "params", k))}
                check_bounds(flat.declared[k], v, at, f" in sweep variant {vi}" if len(variants) > 1 else "")
            e.update(dict.fromkeys(flat.expand(k), v))
        out.append(e)
    return out


def validate_params(
    flat: Flat,
    variants: list[dict[str, Any]],
    from_cli: dict[tuple[str, str], str],
    lbl: str,
    lines: YamlLines,
) -> Validated:
    """Every block's parameters validated for every variant; a bad value is located where it was set."""
    swept = {t: k for k in (variants[0] if variants else {}) for t in flat.expand(k)}
    flat_variants = _expanded(flat, variants, lbl, lines)
    out = Validated({}, {})
    for fpath, fb in flat.blocks.items():
        cls = _block_class(fb)
        per_variant = []
        for vi, var in enumerate(flat_variants):
            pdata = dict(fb.params)
            pdata.update({k.rpartition(".")[2]: v for k, v in var.items() if k.rpartition(".")[0] == fpath})
            try:
                per_variant.append(cls.Params.model_validate(pdata))
            except ValidationError as e:
                raise _param_error(
                    e, pdata, fb, cls, vi, len(variants), swept, from_cli, flat, lbl, lines
                ) from None
        out.classes[fpath] = cls
        out.block_params[fpath] = per_variant
    return out


def group_variants(v: Validated, n_variants: int) -> list[list[int]]:
    """Variant indices grouped by their structural parameter values, groups in first-seen order."""
    groups: dict[tuple, list[int]] = {}
    for vi in range(n_variants):
        key = tuple(cls.structure_key(v.block_params[n][vi]) for n, cls in v.classes.items())
        groups.setdefault(key, []).append(vi)
    return list(groups.values())


def _instance(cls: type[Block], fb: FlatBlock, params: BlockParams) -> Block:
    try:
        return cls(fb.path, params)
    except (ValueError, TypeError) as e:
        raise DiagramError(
            f"{fb.type}: {e}",
            file=fb.file,
            path=f"{fb.yaml_path}.params",
            line=fb.line,
            suggestion="fix the parameters",
        ) from None


def build_group(flat: Flat, v: Validated, members: list[int], lbl: str) -> dict[str, Block]:
    """One block instance per path for a structural group (built from its first variant).

    Every other variant of the group must give the same structure; one that does not names a
    parameter its block type should declare structural.
    """
    blocks: dict[str, Block] = {}
    for fpath, cls in v.classes.items():
        fb = flat.blocks[fpath]
        first = v.block_params[fpath][members[0]]
        blocks[fpath] = _instance(cls, fb, first)
        for vi in members[1:]:
            other = v.block_params[fpath][vi]
            if other == first or _instance(cls, fb, other).structure() == blocks[fpath].structure():
                continue
            changed = [k for k in cls.Params.model_fields if getattr(other, k) != getattr(first, k)]
            raise DiagramError(
                f"sweep variant {vi} changes the structure of {fpath} through "
                f"{', '.join(changed)}, which {fb.type} does not declare structural",
                file=lbl,
                path="sweep",
                suggestion=f"add {changed[0]!r} to `structural` of "
                f"the {fb.type} block type (or run the variants apart)",
            )
    return blocks


def check_sample_times(flat: Flat, blocks: dict[str, Block], sim: SimConfig) -> None:
    """Every discrete block's period is a whole number of steps ``dt``."""
    for fpath, b in blocks.items():
        if b.sample_time is None or b.sample_time == EVERY_STEP:
            continue
        ratio = b.sample_time / sim.dt
        if b.sample_time < 0 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            fb = flat.blocks[fpath]
            raise DiagramError(
                f"sample time {b.sample_time:g} s of {fpath} is not a multiple of dt = {sim.dt:g} s",
                file=fb.file,
                path=f"{fb.yaml_path}.params",
                line=fb.line,
                suggestion=f"use a multiple of dt (e.g. {max(1, round(ratio)) * sim.dt:g}) or change sim.dt",
            )
