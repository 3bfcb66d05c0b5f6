"""The schema of a diagram file: pydantic models with ``extra="forbid"``, validated once."""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from ..outdir import check_name
from ..strict import SEED_LIMIT, StrictParams, check_seed

MAX_VARIANTS = 100_000
"""The largest sweep a diagram may ask for."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SimConfig(StrictParams, _Model):
    """``sim:``: the run: its end, its step (the record and sample grid) and its solver."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    t_end: float = Field(10.0, gt=0, description="end time [s]")
    dt: float = Field(1e-3, gt=0, description="step [s]")
    solver: str = Field("rk4", description="integrator name (`blockrun solvers`)")
    seed: int = Field(0, ge=0, lt=SEED_LIMIT, description="seed of every random block's stream, in [0, 2^63)")
    log_every: int = Field(1, ge=1, description="record every n-th step")
    rtol: float = Field(1e-6, gt=0, lt=1, description="relative tolerance of an adaptive solver (dopri5)")
    atol: float = Field(
        1e-9, gt=0, description="absolute tolerance of an adaptive solver, in the states' units"
    )
    max_step: float | None = Field(
        None,
        gt=0,
        description="largest step of an adaptive solver [s] (default: dt; more than dt only without sample times or noise, the grid then filled from the step's interpolant)",
    )
    event_tol: float = Field(
        1e-12, gt=0, description="an event's time is located to this width [s] (bisection in the step)"
    )
    max_events_per_step: int = Field(
        100,
        ge=1,
        description="more events than this inside one dt stop the run (chattering), naming the block",
    )
    backend: Literal["python", "numba", "auto"] | None = Field(
        None, description="loop backend (default: $BLOCKRUN_BACKEND, else auto); --backend overrides"
    )
    threads: int = Field(
        1,
        ge=1,
        description="threads a batch runs on under the numba backend (its scenarios split between "
        "them; the numbers do not depend on it); --threads overrides",
    )

    @field_validator("seed", mode="before")
    @classmethod
    def _seed(cls, v):
        return check_seed(v) if isinstance(v, int) and not isinstance(v, bool) else v


class BlockSpec(_Model):
    """One entry of ``blocks:``: a registered type (or ``subsystem`` with a ``file:``) and its parameters."""

    type: str
    params: dict[str, Any] = Field(default_factory=dict)
    file: str | None = None  # subsystems only


class ParamSpec(StrictParams, _Model):
    """One entry of ``params:``: a parameter of the diagram (or subsystem) itself.

    Its blocks use it by name: a parameter value ``$b0`` is the value of ``b0``. The whole value
    is the reference: there are no expressions.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    default: Any = Field(None, description="the value where the diagram that uses this file gives none")
    unit: str = Field("-", description="SI unit of the value ('-': dimensionless)")
    bounds: tuple[float | None, float | None] | None = Field(
        None, description="[low, high], inclusive; null for no bound on that side"
    )
    description: str = ""

    @field_validator("bounds")
    @classmethod
    def _ordered(cls, v):
        if v is not None and v[0] is not None and v[1] is not None and v[0] > v[1]:
            raise ValueError(f"bounds [{v[0]}, {v[1]}]: low exceeds high")
        return v


PARAM_NAME = r"^[A-Za-z_][A-Za-z0-9_]*$"
"""What a parameter of ``params:`` may be called (and what follows ``$`` in a reference)."""


class ConnectionSpec(_Model):
    """One entry of ``connections:``: ``{from: block.port, to: block.port}``."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    src: str = Field(alias="from")
    dst: str = Field(alias="to")


class RangeSpec(StrictParams, _Model):
    """A swept range: ``{start, stop, num}`` (numpy's linspace)."""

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
    """A diagram file. Sections owned by other modules (``recording:``, ``metrics:``) are kept as
    raw data here and validated by their owners (:func:`runner.diagram.sections.register_section`)."""

    name: str
    description: str = ""
    sim: SimConfig = Field(default_factory=SimConfig)
    blocks: dict[str, BlockSpec]
    connections: list[ConnectionSpec] = Field(default_factory=list)
    # subsystem files: the ports they expose
    inputs: dict[str, str | list[str]] = Field(default_factory=dict)
    outputs: dict[str, str] = Field(default_factory=dict)
    # the file's own parameters, used by its blocks as `$name`
    params: dict[str, ParamSpec] = Field(default_factory=dict)
    sweep: SweepSpec | None = None
    log: list[str] | None = None
    views: list[ViewSpec] | None = None
    metrics: dict[str, Any] | None = None  # validated by the report that registers it
    recording: dict[str, Any] | None = None  # validated by runner.recording.config
    limits: dict[str, Any] | None = None  # validated by runner.limits (signal glob: [low, high])

    @field_validator("name")
    @classmethod
    def _plain_name(cls, v):
        return check_name(v)

    @field_validator("params")
    @classmethod
    def _param_names(cls, v):
        for name in v:
            if not re.match(PARAM_NAME, name):
                raise ValueError(f"parameter name {name!r} must be letters, digits and underscores")
        return v

    @field_validator("blocks")
    @classmethod
    def _names(cls, v):
        for name in v:
            if not name or "." in name or "/" in name or not name.replace("_", "a").isalnum():
                raise ValueError(f"block name {name!r} must be letters, digits and underscores (no dots)")
        return v
