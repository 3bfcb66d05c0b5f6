"""Diagram files: YAML loaded safely into pydantic models, subsystems flattened, everything validated.

A diagram never executes code: it is parsed with ``yaml.safe_load`` and only names registered
block types. Every problem becomes one :class:`~runner.errors.DiagramError` naming the file, the
YAML path (``blocks.eso.params.b0``, ``connections[3].to``) and what to do.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .block import EVERY_STEP, Block, UnknownBlockType, get_block_class
from .errors import DiagramError

# ---------------------------------------------------------------------------------------------
# The schema
# ---------------------------------------------------------------------------------------------


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SimConfig(_Model):
    """``sim:``: the fixed-step run."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    t_end: float = Field(10.0, gt=0, description="end time [s]")
    dt: float = Field(1e-3, gt=0, description="step [s]")
    solver: str = Field("rk4", description="integrator name (`blockrun solvers`)")
    seed: int = Field(0, ge=0, description="seed of every random block's stream")
    log_every: int = Field(1, ge=1, description="record every n-th step")


class BlockSpec(_Model):
    type: str
    params: dict[str, Any] = Field(default_factory=dict)
    file: str | None = None  # subsystems only


class ConnectionSpec(_Model):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    src: str = Field(alias="from")
    dst: str = Field(alias="to")


MAX_VARIANTS = 100_000


class RangeSpec(_Model):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    start: float
    stop: float
    num: int = Field(ge=1, le=MAX_VARIANTS)


class SweepSpec(_Model):
    """``sweep:``: parameter -> list of values (or a linspace range); ``grid`` or ``zip``."""

    mode: Literal["grid", "zip"] = "grid"
    params: dict[str, list[Any] | RangeSpec]

    @field_validator("params")
    @classmethod
    def _non_empty(cls, v):
        if not v:
            raise ValueError("a sweep needs at least one parameter")
        for k, vals in v.items():
            if isinstance(vals, list) and not vals:
                raise ValueError(f"sweep values of {k!r} are empty")
        return v


class ViewSpec(_Model):
    """One panel of the recording's layout: a name and the signals (glob patterns) it plots."""

    name: str
    signals: list[str]
    kind: Literal["timeseries"] = "timeseries"


class DiagramSpec(_Model):
    name: str
    description: str = ""
    sim: SimConfig = Field(default_factory=SimConfig)
    blocks: dict[str, BlockSpec]
    connections: list[ConnectionSpec] = Field(default_factory=list)
    # subsystem files: the ports they expose
    inputs: dict[str, str | list[str]] = Field(default_factory=dict)
    outputs: dict[str, str] = Field(default_factory=dict)
    sweep: SweepSpec | None = None
    log: list[str] | None = None
    views: list[ViewSpec] | None = None
    metrics: dict[str, Any] | None = None
    recording: dict[str, Any] | None = None  # validated by runner.recording

    @field_validator("blocks")
    @classmethod
    def _names(cls, v):
        for name in v:
            if not name or "." in name or "/" in name or not name.replace("_", "a").isalnum():
                raise ValueError(
                    f"block name {name!r} must be letters, digits and underscores (no dots)")
        return v


# ---------------------------------------------------------------------------------------------
# The loaded system
# ---------------------------------------------------------------------------------------------


@dataclass
class Connection:
    src_block: str
    src_port: str
    dst_block: str
    dst_port: str
    where: str  # YAML path, for messages

    @property
    def src(self) -> str:
        return f"{self.src_block}.{self.src_port}"

    @property
    def dst(self) -> str:
        return f"{self.dst_block}.{self.dst_port}"


@dataclass
class StructuralGroup:
    """Variants that share every structural parameter value: one set of blocks, one compiled batch."""

    variants: tuple[int, ...]  # indices into System.variants, ascending
    blocks: dict[str, Block]
    connections: list[Connection]


@dataclass
class System:
    """A flattened, validated diagram: what the runner compiles. Immutable during a run."""

    name: str
    file: str
    sim: SimConfig
    blocks: dict[str, Block]  # flat dotted path -> instance (the first structural group's)
    connections: list[Connection]
    variants: list[dict[str, Any]]  # per variant: {"block.param": value} (overrides applied)
    block_params: dict[str, list[Any]]  # flat path -> per-variant validated Params
    variant_seeds: list[int]
    # a subsystem's outputs are its public names: every exposed name -> its internal block.port
    # (chains resolved once, at load), and each internal port that has one -> its public name
    aliases: dict[str, str] = field(default_factory=dict)
    public_names: dict[str, str] = field(default_factory=dict)
    groups: list[StructuralGroup] = field(default_factory=list)  # empty: one group, all variants
    log: list[str] | None = None
    views: list[ViewSpec] | None = None
    metrics: dict[str, Any] | None = None
    recording: dict[str, Any] | None = None
    source: str = ""  # the diagram's YAML text
    sources: dict[str, str] = field(default_factory=dict)  # every file read (subsystems too)
    spec: DiagramSpec | None = None

    @property
    def batch(self) -> int:
        return len(self.variants)

    @property
    def n_groups(self) -> int:
        """How many structural groups (compiled batches) a run of this system makes."""
        return max(1, len(self.groups))

    def group(self, k: int) -> "System":
        """The system restricted to structural group ``k``: its blocks, variants and parameters."""
        if not self.groups:
            return self
        g = self.groups[k]
        pick = list(g.variants)
        whole = StructuralGroup(tuple(range(len(pick))), g.blocks, g.connections)
        return dataclasses.replace(
            self, blocks=g.blocks, connections=g.connections, groups=[whole],
            variants=[self.variants[v] for v in pick], variant_seeds=[self.variant_seeds[v] for v in pick],
            block_params={n: [ps[v] for v in pick] for n, ps in self.block_params.items()})

    def resolve(self, name: str) -> str:
        """The internal ``block.port`` of a signal given by its public or internal name."""
        return self.aliases.get(name, name)

    def public(self, internal: str) -> str:
        """The name a signal is shown and saved under: a subsystem output's public name, else ``block.port``."""
        return self.public_names.get(internal, internal)

    def names_of(self, internal: str) -> list[str]:
        """Every name of an output port: its public name first, then the internal one and other aliases."""
        public = self.public(internal)
        names = [public] + ([internal] if internal != public else [])
        return names + [a for a, t in self.aliases.items() if t == internal and a != public]

    def signal_names(self) -> list[str]:
        """Every name a ``log:``, ``views:`` or ``recording:`` pattern may match."""
        internal = [f"{b}.{q.name}" for b, blk in self.blocks.items() for q in blk.outputs]
        return internal + [a for a in self.aliases if a not in internal]

    def driver_of(self) -> dict[tuple[str, str], tuple[str, str]]:
        return {(c.dst_block, c.dst_port): (c.src_block, c.src_port) for c in self.connections}


# ---------------------------------------------------------------------------------------------
# YAML text -> model, with line numbers for messages
# ---------------------------------------------------------------------------------------------


def _fmt_path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


class _Lines:
    """YAML path -> line number, from the composed node tree (safe: no objects are built)."""

    def __init__(self, text: str):
        try:
            self.root = yaml.compose(text, Loader=yaml.SafeLoader)
        except yaml.YAMLError:
            self.root = None

    def line(self, loc) -> int | None:
        node, best = self.root, None
        if node is None:
            return None
        best = node.start_mark.line + 1
        for part in loc:
            nxt = None
            if isinstance(node, yaml.MappingNode):
                for k, v in node.value:
                    if getattr(k, "value", None) == str(part):
                        nxt = v
                        best = k.start_mark.line + 1
                        break
            elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
                nxt = node.value[part]
                best = nxt.start_mark.line + 1
            if nxt is None:
                break
            node = nxt
        return best


def _parse_path(path: str | list) -> list:
    loc: list = []
    for seg in str(path).replace("]", "").split("."):
        if "[" in seg:
            head, *idx = seg.split("[")
            if head:
                loc.append(head)
            loc.extend(int(i) for i in idx)
        elif seg:
            loc.append(seg)
    return loc


_SUGGEST = {
    "extra_forbidden": "remove it or check its spelling",
    "missing": "add it",
}


def _read_text(path: Path, label: str, *, at: dict | None = None) -> str:
    """The file's text; problems reported at ``at`` (the parent's ``file:`` key) when given."""
    where = at or {"file": label}
    try:
        raw = path.read_bytes()
    except OSError as e:
        what = f"subsystem file {label}" if at else "the file"
        raise DiagramError(f"cannot read {what} ({e.strerror})", suggestion="check the path",
                           **where) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        what = f"subsystem file {label}" if at else "the file"
        raise DiagramError(f"{what} is not UTF-8 text (byte {e.start})",
                           suggestion="save it as UTF-8 YAML", **where) from None


def _read(path: Path, label: str, at: dict | None = None) -> tuple[DiagramSpec, str, _Lines]:
    return _parse(_read_text(path, label, at=at), label)


def _parse(text: str, label: str) -> tuple[DiagramSpec, str, _Lines]:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise DiagramError(f"invalid YAML: {problem}", file=label,
                           line=mark.line + 1 if mark else None,
                           suggestion="fix the YAML syntax") from None
    except RecursionError:
        raise DiagramError("the YAML is nested too deeply", file=label,
                           suggestion="a diagram needs only a few levels of nesting") from None
    return _validate(data, text, label)


def _validate(data: Any, text: str, label: str) -> tuple[DiagramSpec, str, _Lines]:
    lines = _Lines(text)
    if not isinstance(data, dict):
        raise DiagramError("a diagram must be a mapping with `name`, `blocks` and `connections`",
                           file=label, suggestion="see diagrams/ for examples")
    try:
        spec = DiagramSpec.model_validate(data)
    except ValidationError as e:
        raise _from_validation(e, label, lines, ()) from None
    except RecursionError:
        raise DiagramError("the diagram is nested too deeply", file=label,
                           suggestion="a diagram needs only a few levels of nesting") from None
    return spec, text, lines


def _from_validation(e: ValidationError, label: str, lines: _Lines, prefix: tuple) -> DiagramError:
    errs = e.errors()
    # a union (list or range) reports one error per member: the deepest one is the informative one
    err = max(errs, key=lambda x: (len(x["loc"]), -errs.index(x)))
    raw = list(err["loc"])
    loc_l: list = []
    for i, p in enumerate(raw):
        if p in ("list[any]", "RangeSpec", "str", "list[str]", "[key]") or (
                isinstance(p, str) and p.startswith(("list[", "dict["))):
            continue  # pydantic's union members and key markers are not in the document
        if isinstance(p, int) and i + 1 < len(raw) and raw[i + 1] == "[key]":
            p = str(p)  # a mapping key that YAML read as a number
        loc_l.append(p)
    loc = tuple(prefix) + tuple(loc_l)
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        key = loc[-1]
        msg = f"unknown key {key!r}"
        sugg = _SUGGEST["extra_forbidden"]
    elif err["type"] == "missing":
        msg = f"{loc[-1]!r} is required"
        sugg = "add it"
    else:
        if "input" in err and not isinstance(err["input"], (dict, list)):
            msg += f" (got {err['input']!r})"
        sugg = "fix the value"
    return DiagramError(msg, file=label, path=_fmt_path(loc), line=lines.line(loc), suggestion=sugg)


# ---------------------------------------------------------------------------------------------
# Flattening
# ---------------------------------------------------------------------------------------------


@dataclass
class _FlatBlock:
    path: str
    type: str
    params: dict[str, Any]
    file: str
    yaml_path: str
    line: int | None
    # where a parameter value was set when not in this block's own file: {param: location}
    origins: dict[str, dict] = field(default_factory=dict)


@dataclass
class _Flat:
    blocks: dict[str, _FlatBlock] = field(default_factory=dict)
    connections: list[tuple[str, str, str, str, int | None]] = field(default_factory=list)
    # subsystem path -> (inputs map, outputs map) in flat names
    exposed_in: dict[str, dict[str, list[str]]] = field(default_factory=dict)
    exposed_out: dict[str, dict[str, str]] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)


def _flatten(spec: DiagramSpec, file: Path, label: str, lines: _Lines, prefix: str, flat: _Flat,
             overrides: dict[str, tuple[Any, dict]], stack: tuple[str, ...]) -> None:
    """Add ``spec``'s blocks (as ``prefix + name``) and connections to ``flat``.

    ``overrides`` maps ``"block.param"`` or ``"sub.block.param"`` (relative to this file) to
    ``(value, location)``, the location being where the parent set it, for messages.
    """
    local: dict[str, dict[str, Any]] = {n: dict(b.params) for n, b in spec.blocks.items()}
    origins: dict[str, dict[str, dict]] = {n: {} for n in spec.blocks}
    nested: dict[str, dict[str, tuple[Any, dict]]] = {}
    for key, (value, where) in overrides.items():
        head, _, rest = key.partition(".")
        if head not in spec.blocks or not rest:
            close = difflib.get_close_matches(head, list(spec.blocks), n=1)
            raise DiagramError(f"parameter override {key!r} names no block {head!r} in {label}",
                               suggestion=f"did you mean '{close[0]}'?" if close else
                               f"use block.param with a block of {label}", **where)
        if spec.blocks[head].type == "subsystem":
            if "." in rest:
                nested.setdefault(head, {})[rest] = (value, where)
            else:
                raise DiagramError(f"override {key!r} must name a block inside subsystem {head!r}",
                                   suggestion="use sub.block.param", **where)
        else:
            if "." in rest:
                raise DiagramError(f"override {key!r}: {head!r} is a block, not a subsystem",
                                   suggestion="use block.param", **where)
            local[head][rest] = value
            origins[head][rest] = where

    for name, b in spec.blocks.items():
        fpath = f"{prefix}{name}"
        ypath = f"blocks.{name}"
        if b.type == "subsystem":
            if not b.file:
                raise DiagramError("a subsystem needs `file:`", file=label, path=ypath,
                                   line=lines.line(("blocks", name)),
                                   suggestion="give the path of its YAML file, relative to this one")
            at_file = {"file": label, "path": f"{ypath}.file", "line": lines.line(("blocks", name, "file"))}
            sub_file = (file.parent / b.file).resolve()
            if str(sub_file) in stack:
                raise DiagramError(f"subsystem {b.file!r} includes itself", suggestion="break the recursion",
                                   **at_file)
            sub_label = str(Path(label).parent / b.file) if label else b.file
            sub_spec, text, sub_lines = _read(sub_file, sub_label, at=at_file)
            flat.sources[sub_label] = text
            sub_over = {k: (v, {"file": label, "path": f"{ypath}.params.{k}",
                                "line": lines.line(("blocks", name, "params", k))})
                        for k, v in b.params.items()}
            sub_over.update(nested.get(name, {}))
            _flatten(sub_spec, sub_file, sub_label, sub_lines, f"{fpath}.", flat, sub_over,
                     stack + (str(sub_file),))
            ins: dict[str, list[str]] = {}
            for pname, targets in sub_spec.inputs.items():
                tl = [targets] if isinstance(targets, str) else list(targets)
                ins[pname] = [f"{fpath}.{t}" for t in tl]
            flat.exposed_in[fpath] = ins
            flat.exposed_out[fpath] = {p: f"{fpath}.{s}" for p, s in sub_spec.outputs.items()}
            continue
        if b.file is not None:
            raise DiagramError("`file:` is only for subsystems", file=label, path=f"{ypath}.file",
                               line=lines.line(("blocks", name, "file")),
                               suggestion="remove it or set `type: subsystem`")
        flat.blocks[fpath] = _FlatBlock(fpath, b.type, local[name], label, ypath,
                                        lines.line(("blocks", name)), origins[name])
    for i, c in enumerate(spec.connections):
        flat.connections.append((f"{prefix}{c.src}", f"{prefix}{c.dst}", label, f"connections[{i}]",
                                 lines.line(("connections", i))))
    # exposed ports are checked once everything is flat (they may point into nested subsystems)
    for pname, targets in spec.inputs.items():
        for t in [targets] if isinstance(targets, str) else targets:
            flat.connections.append(("", f"{prefix}{t}", label, f"inputs.{pname}",
                                     lines.line(("inputs", pname))))
    for pname, s in spec.outputs.items():
        flat.connections.append((f"{prefix}{s}", "", label, f"outputs.{pname}",
                                 lines.line(("outputs", pname))))


# ---------------------------------------------------------------------------------------------
# Public entry points
# ---------------------------------------------------------------------------------------------


def parse_value(text: str) -> Any:
    """A ``--set`` value: YAML scalars and lists (``1e-3``, ``[1, 2]``, ``true``), safely."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def load(source: str | Path | dict, *, sets: dict[str, Any] | None = None,
         t_end: float | None = None, dt: float | None = None, seed: int | None = None,
         label: str | None = None) -> System:
    """Load and validate a diagram (a path, YAML text or a dict) into a :class:`System`.

    Parameters
    ----------
    source : path, YAML text or dict
    sets : ``{"block.param": value}`` overrides (the CLI's ``--set``), into subsystems too
        (``"ctrl.eso.b0"``); ``"sim.dt"`` etc. set the run.
    t_end, dt, seed : overrides of ``sim:``.

    Raises
    ------
    DiagramError
        For any problem, with the file, YAML path and a suggestion.
    """
    if isinstance(source, dict):
        file, lbl = Path.cwd() / "<dict>", label or "<diagram>"
        try:
            text = yaml.safe_dump(_plain_data(source), sort_keys=False)
        except (yaml.YAMLError, RecursionError, ValueError) as e:
            raise DiagramError(f"the diagram holds a value YAML cannot represent ({type(e).__name__})",
                               file=lbl, suggestion="use numbers, strings, lists and mappings") from None
        spec, text, lines = _parse(text, lbl)
    elif isinstance(source, Path) or (isinstance(source, str) and "\n" not in source
                                      and source.endswith((".yaml", ".yml"))):
        file = Path(source)
        lbl = label or str(source)
        text = _read_text(file, lbl)
        file = file.resolve()
        spec, text, lines = _parse(text, lbl)
    else:
        text, file, lbl = str(source), Path.cwd() / "<text>", label or "<diagram>"
        spec, text, lines = _parse(text, lbl)
    sets = dict(sets or {})

    # sim overrides
    sim_data = spec.sim.model_dump()
    for k in [k for k in sets if k.startswith("sim.")]:
        sim_data[k[4:]] = sets.pop(k)
    for k, v in (("t_end", t_end), ("dt", dt), ("seed", seed)):
        if v is not None:
            sim_data[k] = v
    try:
        sim = SimConfig.model_validate(sim_data)
    except ValidationError as e:
        raise _from_validation(e, lbl, lines, ("sim",)) from None
    if sim.t_end < sim.dt:
        raise DiagramError(f"t_end = {sim.t_end} s is shorter than one step dt = {sim.dt} s",
                           file=lbl, path="sim.t_end", line=lines.line(("sim", "t_end")),
                           suggestion="raise t_end or lower dt")
    from .solvers import get_solver  # noqa: PLC0415

    try:
        get_solver(sim.solver)
    except KeyError as e:
        raise DiagramError(str(e.args[0]), file=lbl, path="sim.solver",
                           line=lines.line(("sim", "solver")), suggestion="use euler or rk4") from None

    flat = _Flat()
    flat.sources[lbl] = text
    _flatten(spec, file, lbl, lines, "", flat, {}, (str(file),))

    # --set overrides on flat names
    from_cli: set[tuple[str, str]] = set()
    for key, value in sets.items():
        blk, _, pname = key.rpartition(".")
        if blk not in flat.blocks:
            close = difflib.get_close_matches(blk, list(flat.blocks), n=1)
            raise DiagramError(f"--set {key}: no block {blk!r}", file=lbl, path="blocks",
                               suggestion=f"did you mean '{close[0]}.{pname}'?" if close else
                               "use --set block.param=value (`blockrun graph` lists the blocks)")
        flat.blocks[blk].params[pname] = value
        from_cli.add((blk, pname))

    # sweep -> variants
    variants = _variants(spec, lbl, lines, flat)
    variant_seeds = []
    for v in variants:
        sd = v.pop("sim.seed", sim.seed)
        if isinstance(sd, bool) or not isinstance(sd, int) or sd < 0:
            raise DiagramError(f"sweep values of sim.seed must be non-negative integers (got {sd!r})",
                               file=lbl, path="sweep.params.sim.seed",
                               line=lines.line(("sweep", "params", "sim.seed")),
                               suggestion="e.g. sim.seed: [1, 2, 3]")
        variant_seeds.append(sd)
    n_steps = sim.t_end / sim.dt
    rows = n_steps / sim.log_every + 1

    # instantiate and validate parameters (per variant)
    classes: dict[str, type[Block]] = {}
    block_params: dict[str, list[Any]] = {}
    for fpath, fb in flat.blocks.items():
        loc_prefix = _parse_path(fb.yaml_path)
        try:
            cls = get_block_class(fb.type)
        except UnknownBlockType as e:
            raise DiagramError(str(e).replace(" (`blockrun blocks` lists them)", ""), file=fb.file,
                               path=f"{fb.yaml_path}.type", line=fb.line,
                               suggestion="`blockrun blocks` lists the types") from None
        per_variant = []
        for vi, var in enumerate(variants):
            pdata = dict(fb.params)
            for k, val in var.items():
                b, _, pn = k.rpartition(".")
                if b == fpath:
                    pdata[pn] = val
            try:
                params = cls.Params.model_validate(pdata)
            except ValidationError as e:
                err = e.errors()[0]
                floc = tuple(str(p) for p in err["loc"])
                msg = err["msg"]
                if err["type"] == "extra_forbidden":
                    known = list(cls.Params.model_fields)
                    close = difflib.get_close_matches(floc[-1], known, n=1)
                    sugg = (f"did you mean '{close[0]}'?" if close else
                            f"parameters of {fb.type}: {', '.join(known) or 'none'}")
                    msg = f"unknown parameter {floc[-1]!r} for block type {fb.type}"
                elif err["type"] == "missing":
                    msg, sugg = f"parameter {floc[-1]!r} is required by {fb.type}", "add it under params"
                else:
                    if not isinstance(err.get("input"), (dict, list)):
                        msg += f" (got {err.get('input')!r})"
                    sugg = "`blockrun blocks` shows the allowed values"
                key = floc[0] if floc else None
                swept = f"{fpath}.{key}" if key is not None else None
                if swept in var:  # the bad value came from the sweep
                    where = {"file": lbl, "path": f"sweep.params.{swept}",
                             "line": lines.line(("sweep", "params", swept))}
                    if len(variants) > 1:
                        msg += f" in sweep variant {vi}"
                elif (fpath, key) in from_cli:
                    msg += f" (from --set {fpath}.{key})"
                    where = {"file": fb.file, "path": f"{fb.yaml_path}.params.{key}", "line": fb.line}
                elif key in fb.origins:  # from a parent's override
                    where = fb.origins[key]
                else:
                    where = {"file": fb.file, "path": f"{fb.yaml_path}.params" + "".join(f".{f}" for f in floc),
                             "line": _line_in(flat, fb, loc_prefix + ["params", *floc]) or fb.line}
                raise DiagramError(msg, suggestion=sugg, **where) from None
            per_variant.append(params)
        block_params[fpath] = per_variant
        classes[fpath] = cls

    groups = []
    for members in _group_variants(classes, block_params, len(variants)):
        g_blocks = _build_group(flat, classes, block_params, members, lbl)
        _check_sample_times(flat, g_blocks, sim)
        g_conns, aliases = _connect(flat, g_blocks, lbl)
        groups.append(StructuralGroup(tuple(members), g_blocks, g_conns))
    blocks, connections = groups[0].blocks, groups[0].connections

    n_rec = sum(max(1, q.width) for b in blocks.values() for q in b.outputs)
    if rows * n_rec * len(variants) * 8 > RECORD_LIMIT_BYTES and spec.log is None:
        raise DiagramError(
            f"recording every signal would take {rows * n_rec * len(variants) * 8 / 1e9:.3g} GB "
            f"({rows:.3g} rows x {n_rec} signals x {len(variants)} variants)", file=lbl, path="sim",
            line=lines.line(("sim",)),
            suggestion="record less: raise sim.log_every, or name the signals to keep in log:")

    system = System(name=spec.name, file=lbl, sim=sim, blocks=blocks, connections=connections,
                    variants=variants, block_params=block_params, variant_seeds=variant_seeds,
                    aliases=aliases, public_names=_public_names(aliases), groups=groups, log=spec.log, views=spec.views, metrics=spec.metrics,
                    recording=spec.recording, source=text, sources=flat.sources, spec=spec)
    from .graph import check_loops  # noqa: PLC0415

    for k in range(len(groups)):
        check_loops(system.group(k) if len(groups) > 1 else system)
    _check_log_patterns(system, lines)
    _import_section_modules()
    for hook in _LOAD_HOOKS:  # sections validated by their own modules (recording:, metrics:)
        hook(system, lines)
    return system


def _public_names(aliases: dict[str, str]) -> dict[str, str]:
    """internal block.port -> its public name: the outermost exposed name (fewest dots, first declared)."""
    best: dict[str, str] = {}
    for alias, internal in aliases.items():
        if internal not in best or alias.count(".") < best[internal].count("."):
            best[internal] = alias
    return best


def _group_variants(classes: dict[str, type[Block]], block_params: dict[str, list[Any]],
                    n_variants: int) -> list[list[int]]:
    """Variant indices grouped by their structural parameter values, groups in first-seen order."""
    groups: dict[tuple, list[int]] = {}
    for vi in range(n_variants):
        key = tuple(cls.structure_key(block_params[n][vi]) for n, cls in classes.items())
        groups.setdefault(key, []).append(vi)
    return list(groups.values())


def _build_group(flat: _Flat, classes: dict[str, type[Block]], block_params: dict[str, list[Any]],
                 members: list[int], lbl: str) -> dict[str, Block]:
    """One block instance per path for a structural group (built from its first variant).

    Every other variant of the group must give the same structure; one that does not names a
    parameter its block type should declare structural.
    """
    blocks: dict[str, Block] = {}
    for fpath, cls in classes.items():
        fb = flat.blocks[fpath]
        first = block_params[fpath][members[0]]
        try:
            blocks[fpath] = cls(fpath, first)
        except (ValueError, TypeError) as e:
            raise DiagramError(f"{fb.type}: {e}", file=fb.file, path=f"{fb.yaml_path}.params",
                               line=fb.line, suggestion="fix the parameters") from None
        if len(members) == 1:
            continue
        for vi in members[1:]:
            other = block_params[fpath][vi]
            if other == first or cls(fpath, other).structure() == blocks[fpath].structure():
                continue
            changed = [k for k in cls.Params.model_fields if getattr(other, k) != getattr(first, k)]
            raise DiagramError(f"sweep variant {vi} changes the structure of {fpath} through "
                               f"{', '.join(changed)}, which {fb.type} does not declare structural",
                               file=lbl, path="sweep", suggestion=f"add {changed[0]!r} to "
                               f"`structural` of the {fb.type} block type (or run the variants apart)")
    return blocks


def _check_sample_times(flat: _Flat, blocks: dict[str, Block], sim: SimConfig) -> None:
    """Every discrete block's period is a whole number of steps ``dt``."""
    for fpath, b in blocks.items():
        if b.sample_time is None or b.sample_time == EVERY_STEP:
            continue
        ratio = b.sample_time / sim.dt
        if b.sample_time < 0 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            fb = flat.blocks[fpath]
            raise DiagramError(
                f"sample time {b.sample_time:g} s of {fpath} is not a multiple of dt = {sim.dt:g} s",
                file=fb.file, path=f"{fb.yaml_path}.params", line=fb.line,
                suggestion=f"use a multiple of dt (e.g. {max(1, round(ratio)) * sim.dt:g}) or change sim.dt")


_LOAD_HOOKS: list = []

RECORD_LIMIT_BYTES = 8e9
"""A diagram whose recording would exceed this is rejected at load (set log: or log_every)."""


def _plain_data(v: Any, depth: int = 0) -> Any:
    """numpy scalars and arrays in a dict diagram to plain Python (what YAML can hold)."""
    if depth > 200:
        raise RecursionError
    if isinstance(v, dict):
        return {(_plain_data(k, depth + 1)): _plain_data(e, depth + 1) for k, e in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain_data(e, depth + 1) for e in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    return v


def _import_section_modules() -> None:
    import importlib

    for m in ("runner.recording", "runner.report"):
        try:
            importlib.import_module(m)
        except ModuleNotFoundError as e:
            if e.name != m:
                raise


def add_load_hook(fn) -> None:
    """Register ``fn(system, lines)`` to validate a section at load; raise DiagramError on problems.

    ``lines.line(("recording", "rate_hz"))`` gives the line number of a YAML path.
    """
    if fn not in _LOAD_HOOKS:
        _LOAD_HOOKS.append(fn)


def _line_in(flat: _Flat, fb: _FlatBlock, loc) -> int | None:
    text = flat.sources.get(fb.file)
    return _Lines(text).line(loc) if text else None


def _variants(spec: DiagramSpec, lbl: str, lines: _Lines, flat: _Flat) -> list[dict[str, Any]]:
    if spec.sweep is None:
        return [{}]
    names, values = [], []
    for k, v in spec.sweep.params.items():
        blk, _, pn = k.rpartition(".")
        if k != "sim.seed" and blk not in flat.blocks:
            close = difflib.get_close_matches(blk, list(flat.blocks), n=1)
            raise DiagramError(f"sweep parameter {k!r} names no block {blk!r}", file=lbl,
                               path=f"sweep.params.{k}", line=lines.line(("sweep", "params", k)),
                               suggestion=f"did you mean '{close[0]}.{pn}'?" if close else
                               "use block.param (dotted into subsystems)")
        vals = list(np.linspace(v.start, v.stop, v.num)) if isinstance(v, RangeSpec) else list(v)
        names.append(k)
        values.append([float(x) if isinstance(x, np.floating) else x for x in vals])
    if spec.sweep.mode == "zip":
        n = {len(v) for v in values}
        if len(n) != 1:
            raise DiagramError("zip sweep lists have different lengths "
                               f"({', '.join(f'{a}: {len(b)}' for a, b in zip(names, values))})",
                               file=lbl, path="sweep.params", line=lines.line(("sweep", "params")),
                               suggestion="give every list the same length, or use mode: grid")
        combos = list(zip(*values))
    else:
        total = 1
        for v in values:
            total *= len(v)
        if total > MAX_VARIANTS:
            raise DiagramError(f"the sweep grid has {total} variants, more than {MAX_VARIANTS}",
                               file=lbl, path="sweep.params", line=lines.line(("sweep", "params")),
                               suggestion="sweep fewer values, or use mode: zip")
        combos = list(itertools.product(*values))
    return [dict(zip(names, c)) for c in combos]


def _connect(flat: _Flat, blocks: dict[str, Block], lbl: str):
    aliases: dict[str, str] = {}
    for sub, outs in flat.exposed_out.items():
        for pname, internal in outs.items():
            aliases[f"{sub}.{pname}"] = internal
    for name in aliases:  # resolve the chains of nested subsystems once
        seen = {name}
        while aliases[name] in aliases and aliases[name] not in seen:
            seen.add(aliases[name])
            aliases[name] = aliases[aliases[name]]

    def resolve_out(ep: str, file, where, line) -> list[tuple[str, str]]:
        seen = set()
        while ep in aliases and ep not in seen:
            seen.add(ep)
            ep = aliases[ep]
        return [_split(ep, "output", file, where, line)]

    def resolve_in(ep: str, file, where, line) -> list[tuple[str, str]]:
        blk, _, port = ep.rpartition(".")
        if blk in flat.exposed_in:
            if port not in flat.exposed_in[blk]:
                known = list(flat.exposed_in[blk])
                close = difflib.get_close_matches(port, known, n=1)
                raise DiagramError(f"subsystem {blk} has no input {port!r}", file=file, path=where,
                                   line=line, suggestion=f"did you mean '{close[0]}'?" if close else
                                   f"its inputs: {', '.join(known) or 'none'}")
            out = []
            for t in flat.exposed_in[blk][port]:
                out.extend(resolve_in(t, file, where, line))
            return out
        return [_split(ep, "input", file, where, line)]

    def _split(ep: str, kind: str, file, where, line) -> tuple[str, str]:
        blk, _, port = ep.rpartition(".")
        if not blk:
            raise DiagramError(f"{ep!r} is not of the form block.port", file=file, path=where, line=line,
                               suggestion="write e.g. car.zs")
        if blk not in blocks:
            if blk in flat.exposed_out or blk in flat.exposed_in:
                ports = list((flat.exposed_out if kind == "output" else flat.exposed_in).get(blk, {}))
                raise DiagramError(f"subsystem {blk} has no {kind} {port!r}", file=file, path=where,
                                   line=line, suggestion=f"its {kind}s: {', '.join(ports) or 'none'}")
            cands = list(blocks) + list(flat.exposed_out)
            close = difflib.get_close_matches(blk, cands, n=1)
            raise DiagramError(f"unknown block {blk!r}", file=file, path=where, line=line,
                               suggestion=f"did you mean '{close[0]}'?" if close else
                               "declare it under blocks:")
        b = blocks[blk]
        names = b.output_names() if kind == "output" else b.input_names()
        if port not in names:
            other = b.input_names() if kind == "output" else b.output_names()
            if port in other:
                raise DiagramError(f"{blk}.{port} is an {'input' if kind == 'output' else 'output'}, "
                                   f"not an {kind}", file=file, path=where, line=line,
                                   suggestion="connections go from an output to an input")
            close = difflib.get_close_matches(port, list(names), n=1)
            raise DiagramError(f"block {blk} ({b.type_name}) has no {kind} port {port!r}", file=file,
                               path=where, line=line,
                               suggestion=f"did you mean '{close[0]}'?" if close else
                               f"its {kind}s: {', '.join(names) or 'none'}")
        return blk, port

    conns: list[Connection] = []
    driven: dict[tuple[str, str], str] = {}
    for src, dst, file, where, line in flat.connections:
        if not src:  # an exposed input: only check that the target exists
            resolve_in(dst, file, where, line)
            continue
        if not dst:  # an exposed output
            resolve_out(src, file, where, line)
            continue
        (sb, sp), = resolve_out(src, file, f"{where}.from", line)
        for db, dp in resolve_in(dst, file, f"{where}.to", line):
            if (db, dp) in driven:
                raise DiagramError(f"input {db}.{dp} is driven twice (also by {driven[(db, dp)]})",
                                   file=file, path=f"{where}.to", line=line,
                                   suggestion="drive each input from exactly one output (use a sum block to add signals)")
            so, di = blocks[sb].port(sp), blocks[db].port(dp)
            if so.width != di.width:
                raise DiagramError(f"width mismatch: {sb}.{sp} has width {so.width}, {db}.{dp} "
                                   f"expects {di.width}", file=file, path=where, line=line,
                                   suggestion="use mux/demux to change widths")
            if so.unit is not None and di.unit is not None and so.unit != di.unit:
                raise DiagramError(f"unit mismatch: {sb}.{sp} is in {so.unit}, {db}.{dp} expects "
                                   f"{di.unit}", file=file, path=where, line=line,
                                   suggestion="insert a gain block to convert, or connect the right port")
            driven[(db, dp)] = f"{sb}.{sp}"
            conns.append(Connection(sb, sp, db, dp, f"{file}: {where}"))
    for fpath, b in blocks.items():
        for q in b.inputs:
            if (fpath, q.name) not in driven:
                fb = flat.blocks[fpath]
                raise DiagramError(f"input {fpath}.{q.name} is not connected", file=fb.file,
                                   path="connections", line=fb.line,
                                   suggestion=f"add {{from: <block>.<port>, to: {fpath.rsplit('.', 1)[-1]}.{q.name}}}"
                                   " (a constant block gives a fixed value)")
    return conns, aliases


def _check_log_patterns(system: System, lines: _Lines) -> None:
    import fnmatch

    if not system.log:
        return
    names = system.signal_names()
    for i, pat in enumerate(system.log):
        if not fnmatch.filter(names, pat):
            close = difflib.get_close_matches(pat, names, n=1)
            raise DiagramError(f"log pattern {pat!r} matches no signal", file=system.file,
                               path=f"log[{i}]", line=lines.line(("log", i)),
                               suggestion=f"did you mean '{close[0]}'?" if close else
                               "patterns are block.port globs, e.g. car.*")
