"""``load``: a diagram (path, YAML text or dict) to a validated :class:`System`, in named steps."""

from __future__ import annotations

import difflib
import fnmatch
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..errors import DiagramError
from ..graph import check_loops
from ..solvers import get_solver
from ..strict import refuse_subsystem
from . import params as prm
from .connect import connect, public_names, resolve_aliases
from .datafile import resolve_data_files
from .flatten import Flat, flatten
from .models import DiagramSpec, SimConfig
from .sections import check_sections
from .source import (
    InputLimits,
    YamlLines,
    from_validation,
    input_limits,
    parse_data,
    plain_data,
    read_text,
    validate_spec,
)
from .system import StructuralGroup, System

__all__ = ["load", "RECORD_LIMIT_BYTES"]

RECORD_LIMIT_BYTES = 8e9
"""A diagram whose recording would exceed this is rejected at load (set log: or log_every)."""


def _parse_top(text: str, lbl: str) -> tuple[DiagramSpec, str, YamlLines]:
    """The top-level file: parsed once, refused if it is a subsystem, validated."""
    data, lines = parse_data(text, lbl)
    refuse_subsystem(data, lbl, lines)
    return validate_spec(data, lbl, lines), text, lines


def _read_source(
    source: str | Path | dict, label: str | None
) -> tuple[DiagramSpec, str, YamlLines, Path, str]:
    """(spec, text, lines, file, label) of a path, YAML text or dict."""
    if isinstance(source, dict):
        lbl = label or "<diagram>"
        try:
            text = yaml.safe_dump(plain_data(source), sort_keys=False)
        except (yaml.YAMLError, RecursionError, ValueError) as e:
            raise DiagramError(
                f"the diagram holds a value YAML cannot represent ({type(e).__name__})",
                file=lbl,
                suggestion="use numbers, strings, lists and mappings",
            ) from None
        return (*_parse_top(text, lbl), Path.cwd() / "<dict>", lbl)
    if isinstance(source, Path) or (
        isinstance(source, str) and "\n" not in source and source.endswith((".yaml", ".yml"))
    ):
        lbl = label or str(source)
        text = read_text(Path(source), lbl)
        return (*_parse_top(text, lbl), Path(source).resolve(), lbl)
    lbl = label or "<diagram>"
    return (*_parse_top(str(source), lbl), Path.cwd() / "<text>", lbl)


def _sim_config(
    spec: DiagramSpec, sets: dict[str, Any], overrides: dict[str, Any], lbl: str, lines: YamlLines
) -> SimConfig:
    """``sim:`` with ``--set sim.x=`` (taken out of ``sets``) and the t_end/dt/seed overrides."""
    data = spec.sim.model_dump()
    given: dict[str, str] = {}  # field -> the option that set it, for messages
    for k in [k for k in sets if k.startswith("sim.")]:
        data[k[4:]] = sets.pop(k)
        given[k[4:]] = f"--set {k}"
    for k, v in overrides.items():
        if v is not None:
            data[k] = v
            given[k] = "--" + k.replace("_", "-")
    try:
        sim = SimConfig.model_validate(data)
    except ValidationError as e:
        err = from_validation(e, data, file=lbl, lines=lines, prefix=("sim",))
        field = str(e.errors()[0]["loc"][0]) if e.errors() and e.errors()[0]["loc"] else None
        if field in given:  # the value came from the command line, not from the file
            raise DiagramError(
                f"{given[field]}: {err.message}", file="<command line>", suggestion=err.suggestion
            ) from None
        raise err from None
    if sim.t_end < sim.dt:
        raise DiagramError(
            f"t_end = {sim.t_end} s is shorter than one step dt = {sim.dt} s",
            file=lbl,
            path="sim.t_end",
            line=lines.line(("sim", "t_end")),
            suggestion="raise t_end or lower dt",
        )
    try:
        get_solver(sim.solver)
    except KeyError as e:
        raise DiagramError(
            str(e.args[0]),
            file=lbl,
            path="sim.solver",
            line=lines.line(("sim", "solver")),
            suggestion="use euler or rk4",
        ) from None
    return sim


def _groups(
    flat: Flat, v: prm.Validated, n_variants: int, sim: SimConfig, aliases: dict[str, str], lbl: str
) -> list[StructuralGroup]:
    """The structural groups, each with its own blocks and checked connections."""
    groups = []
    for members in prm.group_variants(v, n_variants):
        blocks = prm.build_group(flat, v, members, lbl)
        prm.check_sample_times(flat, blocks, sim)
        groups.append(StructuralGroup(tuple(members), blocks, connect(flat, blocks, aliases)))
    return groups


def _check_record_size(system: System, lines: YamlLines) -> None:
    sim = system.sim
    rows = sim.t_end / sim.dt / sim.log_every + 1
    n_rec = sum(max(1, q.width) for b in system.blocks.values() for q in b.outputs)
    size = rows * n_rec * system.batch * 8
    if size > RECORD_LIMIT_BYTES and system.log is None:
        raise DiagramError(
            f"recording every signal would take {size / 1e9:.3g} GB ({rows:.3g} rows x {n_rec} "
            f"signals x {system.batch} variants)",
            file=system.file,
            path="sim",
            line=lines.line(("sim",)),
            suggestion="record less: raise sim.log_every, or name the signals to keep in log:",
        )


def _check_patterns(system: System, lines: YamlLines) -> None:
    """Every ``log:`` and ``views:`` pattern matches a signal (by any of its names)."""
    names = system.signal_names()
    pats = [(p, f"log[{i}]", ("log", i), "log pattern") for i, p in enumerate(system.log or [])]
    pats += [
        (p, f"views[{i}].signals[{j}]", ("views", i, "signals", j), f"view {v.name!r}: signal pattern")
        for i, v in enumerate(system.views or [])
        for j, p in enumerate(v.signals)
    ]
    for pat, path, loc, what in pats:
        if not fnmatch.filter(names, pat):
            close = difflib.get_close_matches(pat, names, n=1)
            raise DiagramError(
                f"{what} {pat!r} matches no signal",
                file=system.file,
                path=path,
                line=lines.line(loc),
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else "patterns are block.port globs, e.g. car.*",
            )


def load(
    source: str | Path | dict,
    *,
    sets: dict[str, Any] | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    seed: int | None = None,
    label: str | None = None,
    limits: InputLimits | None = None,
) -> System:
    """Load and validate a diagram (a path, YAML text or a dict) into a :class:`System`.

    Parameters
    ----------
    source : path, YAML text or dict
    sets : ``{"block.param": value}`` overrides (the CLI's ``--set``), into subsystems too
        (``"ctrl.eso.b0"``); ``"sim.dt"`` etc. set the run.
    t_end, dt, seed : overrides of ``sim:``.
    limits : the input bounds (file size, YAML nodes per file); default 16 MiB and
        :data:`runner.yamlio.MAX_NODES`.

    Raises
    ------
    DiagramError
        For any problem, with the file, YAML path and a suggestion.
    """
    with input_limits(limits):
        return _load(source, sets, t_end, dt, seed, label)


def _load(source, sets, t_end, dt, seed, label) -> System:
    spec, text, lines, file, lbl = _read_source(source, label)
    given = dict(sets or {})
    sets = dict(given)
    sim = _sim_config(spec, sets, {"t_end": t_end, "dt": dt, "seed": seed}, lbl, lines)
    flat = Flat(sources={lbl: text}, lines={lbl: lines})
    flatten(spec, file, lbl, lines, "", flat, {}, (str(file),))
    from_cli = prm.apply_sets(flat, sets, lbl)
    variants = prm.sweep_variants(spec, lbl, lines, flat)
    seeds = prm.variant_seeds(variants, sim, lbl, lines)
    validated = prm.validate_params(flat, variants, from_cli, lbl, lines)
    resolve_data_files(flat, validated, variants, from_cli, file, lbl, lines, sim)
    aliases = resolve_aliases(flat)
    groups = _groups(flat, validated, len(variants), sim, aliases, lbl)
    system = System(
        name=spec.name,
        file=lbl,
        sim=sim,
        blocks=groups[0].blocks,
        connections=groups[0].connections,
        variants=variants,
        block_params=validated.block_params,
        variant_seeds=seeds,
        aliases=aliases,
        public_names=public_names(aliases),
        groups=groups,
        log=spec.log,
        views=spec.views,
        metrics=spec.metrics,
        recording=spec.recording,
        sets=given,
        source=text,
        sources=flat.sources,
        spec=spec,
    )
    _check_record_size(system, lines)
    for k in range(system.n_groups):
        check_loops(system.group(k))
    _check_patterns(system, lines)
    check_sections(system, lines)
    return system
