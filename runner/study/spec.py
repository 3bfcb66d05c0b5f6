"""Study files: YAML loaded safely into a pydantic model, variants expanded, every name checked.

A study names a diagram, seeds, variants (parameter overrides on top of the diagram), time
windows, measures and an objective::

    name: tradeoff_fig9
    diagram: ../fig9.yaml                       # relative to the study file
    seeds: {train: [1, 20], test: [1000, 1099]} # inclusive ranges
    overrides: {ctrl.kf.sigma_pseudo: 0.02}     # on top of the diagram, for every variant
    switch: {fixed_alpha: [ctrl.alpha_sw.fixed]}   # a study name -> diagram params
    variants:
      adaptive: {}
      alpha: {fixed_alpha: [0.0, 0.5, 1.0]}     # a list expands: alpha_0, alpha_0.5, alpha_1
    windows: {plain: [0.0, 7.0], bumps: bumps}  # "bumps": from the bump_road block's parameters
    measures: [rms_acc, rms_defl, peak_defl, rms_tyre]
    objective: {plain.rms_acc: 1.0, bumps.peak_defl: 1.0, all.rms_tyre: 0.5}  # ratios to passive
    signals: {signal: plant.y, reference: ref.y}  # roles of the generic measures (runner.measures)
    bounds: {runs: 100000}                      # raise a size bound (see Bounds)

Measures are the registered ones (:mod:`runner.measures`). Sizes are bounded (:class:`Bounds`),
booleans are no numbers, and ``sim.seed`` / ``sim.t_end`` / ``sim.dt`` cannot be set by a variant
(the study owns the seeds, ``t_end:`` and ``dt:``).

Every mistake is one :class:`~runner.errors.DiagramError` naming the study file, the line, the
YAML path and what to do (exit code 2).
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from ..errors import DiagramError
from ..yamlio import LineMap, parse_file
from .measures import WINDOW_ALL, get_measure, known_measures

__all__ = ["Bounds", "Study", "StudySpec", "Variant", "load_study", "parse_seed_range"]

SIM_OWNED = {"sim.seed": "seeds:", "sim.t_end": "t_end:", "sim.dt": "dt:"}
"""``sim.*`` keys a variant may not set: the study runs them itself (a variant's would be lost)."""


def _not_bool(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError(f"{str(v).lower()} is a boolean, not a number")
    return v


Number = Annotated[float, BeforeValidator(_not_bool)]
SeedInt = Annotated[int, Field(ge=0, strict=True)]


def _ordered_pair(v: tuple[float, float]) -> tuple[float, float]:
    if not v[0] <= v[1]:
        raise ValueError(f"range start {v[0]} must not exceed its end {v[1]}")
    return v


def _ordered_window(v: tuple[float, float]) -> tuple[float, float]:
    if v[0] < 0 or not v[0] < v[1]:
        raise ValueError(f"window {list(v)} must start at t >= 0 and end after it starts")
    return v


SeedRange = Annotated[tuple[SeedInt, SeedInt], AfterValidator(_ordered_pair)]
Window = Annotated[tuple[Number, Number], AfterValidator(_ordered_window)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class SeedSets(_Model):
    """``seeds:``: inclusive ranges of run seeds; ``test`` is what ``blockrun study`` runs."""

    train: SeedRange | None = None
    test: SeedRange


class FrontSpec(_Model):
    """``front:``: the keys (``window.measure``) on the axes of the front plot."""

    comfort: str | None = None
    deflection: str | None = None
    tyre: str | None = None


class Bounds(_Model):
    """``bounds:``: the sizes a study may reach (each refused beyond, with the key to raise)."""

    runs: int = Field(100_000, ge=1, strict=True, description="variants x seeds")
    variants: int = Field(10_000, ge=1, strict=True, description="variants after expansion")
    scenario_steps: Number = Field(2e10, gt=0, description="runs x steps of each run")
    chunk_mb: Number = Field(4096.0, gt=0, description="recorded samples of one batch, MB")


class StudySpec(_Model):
    """The study file's schema."""

    name: str
    description: str = ""
    diagram: str = Field(description="the diagram, relative to the study file")
    seeds: SeedSets
    t_end: Number | None = Field(None, gt=0, description="end time override [s]")
    dt: Number | None = Field(None, gt=0, description="step override [s]")
    overrides: dict[str, Any] = Field(default_factory=dict)
    switch: dict[str, list[str]] = Field(default_factory=dict)
    variants: dict[str, dict[str, Any]]
    reference: str = Field("adaptive", description="the variant compared against all others")
    baseline: str | None = Field(None, description="the passive car (default: the diagram's)")
    car: str | None = Field(None, description="the controlled car (default: the diagram's)")
    alpha: str | None = Field(None, description="the alpha signal (for the alpha measures)")
    windows: dict[str, Window | str] = Field(default_factory=dict)
    measures: list[str] = Field(min_length=1, description="registered measure names (runner.measures)")
    signals: dict[str, str] = Field(
        default_factory=dict, description="role -> signal for the measures' roles (signal, reference, ...)"
    )
    objective: dict[str, Number] = Field(default_factory=dict)
    limits: dict[str, Annotated[Number, Field(gt=0)]] = Field(default_factory=dict)
    chunk: int = Field(50, ge=1, strict=True, description="seeds per chunk (one batch)")
    bounds: Bounds = Field(default_factory=Bounds)
    front: FrontSpec = Field(default_factory=FrontSpec)
    tune: dict[str, Any] = Field(
        default_factory=dict, description="blockrun tune: block.param -> [low, high] or [low, high, log]"
    )


@dataclass
class Variant:
    """One expanded variant: its name, the study's view of it and the diagram ``--set`` values."""

    name: str
    settings: dict[str, Any]  # as written in the study (switch names kept)
    sets: dict[str, Any]  # diagram parameters, what `blockrun DIAGRAM --set` takes
    family: str  # the variant entry it came from ("alpha" for alpha_0, alpha_0.5, ...)
    value: Any = None  # the expanded value (the front plot orders a family by it)
    line: int | None = None


@dataclass
class Study:
    """A loaded study: the spec, its file, the diagram path and the expanded variants."""

    spec: StudySpec
    file: str
    diagram_path: Path
    diagram_label: str
    variants: list[Variant]
    text: str = ""
    lines: Any = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.spec.name

    def seeds(self, which: str = "test", override: tuple[int, int] | None = None) -> list[int]:
        """The run seeds: an inclusive range from the file (``test``/``train``) or ``override``."""
        rng = override or getattr(self.spec.seeds, which)
        if rng is None:
            raise DiagramError(
                f"the study has no seeds.{which} range",
                file=self.file,
                path="seeds",
                line=self.lines.line(("seeds",)),
                suggestion=f"add seeds.{which}: [first, last] or give --seeds A:B",
            )
        n = int(rng[1]) - int(rng[0]) + 1
        cap = self.spec.bounds.runs // max(1, len(self.variants))
        if n > cap:
            where = "--seeds" if override else f"seeds.{which}"
            raise DiagramError(
                f"{where} {rng[0]}..{rng[1]} is {n} seeds: x {len(self.variants)} variants passes "
                f"bounds.runs = {self.spec.bounds.runs} runs",
                file=self.file,
                path="seeds" if not override else "bounds.runs",
                line=self.lines.line(("seeds",)),
                suggestion=f"run at most {cap} seeds, or raise bounds: {{runs: N}} in the study",
            )
        return list(range(int(rng[0]), int(rng[1]) + 1))

    def window_keys(self) -> list[str]:
        """Every ``window.measure`` key, windows in file order then ``all``."""
        wins = list(self.spec.windows) + [WINDOW_ALL]
        return [f"{w}.{m}" for w in wins for m in self.spec.measures]


def _path(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out


def parse_seed_range(text: str) -> tuple[int, int]:
    """``--seeds A:B`` (inclusive) or ``--seeds A`` -> (A, B); a DiagramError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*(?::\s*(\d+)\s*)?", text or "")
    if not m or (m.group(2) is not None and int(m.group(2)) < int(m.group(1))):
        raise DiagramError(
            f"--seeds {text!r} is not an inclusive range A:B with A <= B",
            file="<command line>",
            suggestion="e.g. --seeds 1000:1099",
        )
    lo = int(m.group(1))
    return lo, int(m.group(2)) if m.group(2) is not None else lo


def _from_validation(e: ValidationError, label: str, lines: LineMap) -> DiagramError:
    errs = e.errors()
    err = max(errs, key=lambda x: (len(x["loc"]), -errs.index(x)))
    loc = tuple(
        p
        for p in err["loc"]
        if not (
            isinstance(p, str)
            and (p.startswith(("tuple[", "list[", "dict[")) or p in ("str", "[key]", "function-after"))
        )
    )
    if err["type"] == "extra_forbidden":
        known = ", ".join(StudySpec.model_fields) if len(loc) == 1 else "see runner/study/spec.py"
        return DiagramError(
            f"unknown key {loc[-1]!r}",
            file=label,
            path=_path(loc),
            line=lines.line(loc),
            suggestion=f"known keys: {known}",
        )
    if err["type"] == "missing":
        return DiagramError(
            f"{loc[-1]!r} is required", file=label, path=_path(loc), line=lines.line(loc), suggestion="add it"
        )
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] in ("int_type", "float_type") and isinstance(err.get("input"), bool):
        msg = "a boolean is not a number"
    if "input" in err and not isinstance(err["input"], (dict, list)):
        msg += f" (got {err['input']!r})"
    return DiagramError(
        msg,
        file=label,
        path=_path(loc),
        line=lines.line(loc),
        suggestion="fix the value (see runner/study/spec.py for the schema)",
    )


def _value_name(v: Any) -> str:
    """A listed value as part of a variant's name, which names its chunk and recording files.

    Numbers and plain words stay as they are (``kp_8``, ``eso.form_linear``); any other text (a
    string parameter's ``../../x``, a list value) keeps its letters and digits, the rest becomes
    ``-``, and a short hash of the value is added so that two values never share a name.
    """
    text = f"{v:g}" if isinstance(v, float) else str(v)
    safe = re.sub(r"[^A-Za-z0-9_.+\-]", "-", text)
    if safe != text or len(safe) > 40 or safe.startswith("."):
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        safe = f"{safe[:32].strip('.-') or 'v'}-{digest}"
    return safe


def _expand(spec: StudySpec, label: str, lines: LineMap) -> list[Variant]:
    """Variants with list values expanded (a grid over several lists), names checked unique."""
    out: list[Variant] = []
    for fam, settings in spec.variants.items():
        line = lines.line(("variants", fam))
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\-]*", fam):
            raise DiagramError(
                f"variant name {fam!r} must be letters, digits, '_', '.', '-'",
                file=label,
                path=f"variants.{fam}",
                line=line,
                suggestion="rename it",
            )
        listed = [k for k, v in settings.items() if isinstance(v, list)]
        for k in listed:
            if not settings[k]:
                raise DiagramError(
                    f"variant {fam}: the list of {k} is empty",
                    file=label,
                    path=f"variants.{fam}.{k}",
                    line=lines.line(("variants", fam, k)),
                    suggestion="give at least one value (a list parameter: [[...]])",
                )
        size = math.prod(len(settings[k]) for k in listed)
        if len(out) + size > spec.bounds.variants:
            raise DiagramError(
                f"variant {fam}: its grid of {size} combinations makes more than "
                f"bounds.variants = {spec.bounds.variants} variants",
                file=label,
                path=f"variants.{fam}",
                line=line,
                suggestion="list fewer values, or raise bounds: {variants: N} in the study",
            )
        combos = itertools.product(*(settings[k] for k in listed)) if listed else [()]
        for combo in combos:
            s = dict(settings)
            s.update(dict(zip(listed, combo)))
            name = "_".join([fam, *(_value_name(c) for c in combo)])
            value = combo[0] if len(combo) == 1 else (combo or None)
            out.append(Variant(name, s, {}, fam, value, line))
    names = [v.name for v in out]
    for v in out:
        if names.count(v.name) > 1:
            raise DiagramError(
                f"two variants are named {v.name!r}",
                file=label,
                path=f"variants.{v.family}",
                line=v.line,
                suggestion="rename one of them",
            )
    return out


def _diagram_sets(spec: StudySpec, v: Variant, label: str, lines: LineMap) -> dict[str, Any]:
    """The diagram ``--set`` values of a variant: overrides, then its settings (switch names mapped)."""
    for where, keys in (("overrides", spec.overrides), (f"variants.{v.family}", v.settings)):
        for k in keys:
            if k in SIM_OWNED:
                loc = ("overrides", k) if where == "overrides" else ("variants", v.family, k)
                raise DiagramError(
                    f"{k} cannot be set here: the study runs it itself (a value here would be ignored)",
                    file=label,
                    path=f"{where}.{k}",
                    line=lines.line(loc),
                    suggestion=f"use the study's {SIM_OWNED[k]} (or --seeds / --t-end / --dt)",
                )
    sets = dict(spec.overrides)
    for k, val in v.settings.items():
        if k in spec.switch:
            for target in spec.switch[k]:
                sets[target] = val
        elif "." in k:
            sets[k] = val
        else:
            close = difflib.get_close_matches(k, list(spec.switch), n=1)
            raise DiagramError(
                f"variant {v.family}: {k!r} is neither a diagram parameter (block.param) "
                "nor a name under switch:",
                file=label,
                path=f"variants.{v.family}.{k}",
                line=lines.line(("variants", v.family, k)),
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else f"add switch: {{{k}: [block.param, ...]}} or write block.param",
            )
    return sets


def _check_names(spec: StudySpec, label: str, lines: LineMap, variants: list[Variant]) -> None:
    def err(msg, loc, sugg):
        return DiagramError(msg, file=label, path=_path(loc), line=lines.line(loc), suggestion=sugg)

    for i, m in enumerate(spec.measures):
        if get_measure(m) is None:
            known = known_measures()
            close = difflib.get_close_matches(m, known, n=1)
            raise err(
                f"unknown measure {m!r}",
                ("measures", i),
                f"did you mean '{close[0]}'?" if close else f"registered: {', '.join(known)}",
            )
        if spec.measures.index(m) != i:
            raise err(f"measure {m!r} is listed twice", ("measures", i), "list it once")
    if WINDOW_ALL in spec.windows:
        raise err(
            f"window name {WINDOW_ALL!r} is reserved for the whole run", ("windows", WINDOW_ALL), "rename it"
        )
    wins = list(spec.windows) + [WINDOW_ALL]
    for key in spec.objective:
        w, _, m = key.partition(".")
        if w not in wins or m not in spec.measures:
            raise err(
                f"objective term {key!r} is no window.measure of this study",
                ("objective", key),
                f"windows: {', '.join(wins)}; measures: {', '.join(spec.measures)}",
            )
        if not get_measure(m).relative:
            raise err(
                f"objective term {key!r}: {m} has no passive value to divide by",
                ("objective", key),
                "use a car measure (rms_acc, rms_defl, ...)",
            )
    for axis in ("comfort", "deflection", "tyre"):
        key = getattr(spec.front, axis)
        if key is not None and key not in [f"{w}.{m}" for w in wins for m in spec.measures]:
            raise err(
                f"front.{axis} {key!r} is no window.measure of this study",
                ("front", axis),
                "use window.measure, e.g. plain.rms_acc",
            )
    for name, targets in spec.switch.items():
        if not targets:
            raise err(f"switch {name!r} maps to no parameter", ("switch", name), "list block.param names")
    if spec.reference not in [v.name for v in variants]:
        raise err(
            f"reference variant {spec.reference!r} is not among the variants",
            ("reference",),
            f"variants: {', '.join(v.name for v in variants)}",
        )


def load_study(path: str | Path, label: str | None = None) -> Study:
    """Load, validate and expand a study file (the diagram is checked by :mod:`.plan`)."""
    path = Path(path)
    label = label or str(path)
    parsed, text = parse_file(path, label)  # strict and bounded: duplicate keys, size, node count
    lines, data = parsed.lines, parsed.data
    if not isinstance(data, dict):
        raise DiagramError(
            "a study must be a mapping with name, diagram, seeds, variants, measures",
            file=label,
            suggestion="see diagrams/studies/ for examples",
        )
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as e:
        raise _from_validation(e, label, lines) from None
    variants = _expand(spec, label, lines)
    for v in variants:
        v.sets = _diagram_sets(spec, v, label, lines)
    _check_names(spec, label, lines, variants)
    diagram_path = (path.parent / spec.diagram).resolve()
    diagram_label = str(Path(label).parent / spec.diagram)
    return Study(spec, label, diagram_path, diagram_label, variants, text=text, lines=lines)
