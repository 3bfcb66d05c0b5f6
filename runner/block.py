"""The block contract: a declaration (ports, states, feedthrough, parameters) plus pure functions.

A block type is a subclass of :class:`Block` registered by name::

    @register("gain")
    class Gain(Block):
        '''y = k u'''

        class Params(BlockParams):
            k: float = param(1.0, "-", "gain")

        inputs = (Port("u"),)
        outputs = (Port("y"),)

        def output(self, t, x, u, p):
            return (p.k * u[0],)

Signals and shapes
------------------
Every function receives ``t`` (float, s), ``x`` (tuple of state values: the continuous states in
declaration order, then the discrete ones), ``u`` (tuple of input values in port order) and ``p``
(the prepared parameter namespace), and returns a tuple. A scalar signal has the *batch shape*:
``()`` when a single scenario runs on the scalar fast path (values are Python floats; also each
scenario of a small batch, see ``runner.engine.SCALAR_LOOPS_UP_TO``) or ``(B,)`` for a batch of
``B`` variants. A port of width ``N`` adds a trailing axis: ``batch + (N,)``.
Block code is written to broadcast over the leading axes, so the same code runs one scenario or a
thousand: use arithmetic operators and :mod:`runner.ops` (``sqrt``, ``sign``, ``clip`` ...),
which pick ``math`` for floats and ``numpy`` for arrays. Parameters that vary across a batch
arrive as arrays of shape ``(B,)``; the others as Python floats.

Feedthrough
-----------
``feedthrough`` maps each output to the inputs it reads *directly* (in ``output``). ``None``
(the default) means every output reads every input. Outputs missing from a dict read no input.
The runner orders blocks from these declarations, so a loop through an output that reads only
the state (a plant's position) is no algebraic loop.

Structure and numbers
---------------------
A block instance holds structure only: its ports, states, sample time and feedthrough, fixed at
build (``configure``). Every parameter value reaches ``output``/``derivatives``/``update`` as data
in ``p``, per variant. A parameter that changes the structure or the code path is *structural*
(:meth:`Block.structural_params`): by default every ``Literal`` field, every optional ``X | None``
field and every ``bool``, plus the names a block lists in ``structural = (...)``. A sweep over a
structural parameter runs each structural group as its own compiled batch.

Random blocks
-------------
A block that declares ``noise = ("w",)`` receives, as a last argument ``w`` of ``output`` and
``update``, one standard-normal draw per name per step, drawn by the runner from the block's own
seeded stream (never once per solver stage).

Events
------
A block with ``events = (Event("touchdown", direction=-1), ...)`` returns from ``event(t, x, u,
p)`` one value per event; the event happens where that value crosses zero in the declared
direction (-1 falling, +1 rising, 0 either). The runner locates the crossing inside the step and
calls ``reset(t, x, u, p, i)`` for event number ``i``: it returns the block's new state (all of
``x``: continuous states, then discrete ones). A ``terminal`` event stops the run instead. Such a
block may declare ``discrete_states`` without a ``sample_time``: they are its *modes* (contact or
flight, a stop engaged), never updated by ``update``, changed only by ``reset`` (see
:mod:`runner.events`).
"""

from __future__ import annotations

import difflib
import inspect
import json
import types
import typing
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import ConfigDict, Field

from .strict import StrictParams, nonfinite_extra

Signals = tuple
"""Type of ``x``, ``u``, ``w`` and of what block functions return: a tuple of signal values."""

EVERY_STEP = 0.0
"""``sample_time`` of a discrete block updated at every runner step (period ``dt``)."""

__all__ = [
    "EVERY_STEP",
    "Event",
    "Signals",
    "Block",
    "BlockParams",
    "Port",
    "param",
    "register",
    "registry",
    "get_block_class",
    "UnknownBlockType",
]


@dataclass(frozen=True)
class Port:
    """A named input or output: ``unit`` (SI, ``None`` = any), ``width`` (1 = scalar)."""

    name: str
    unit: str | None = None
    width: int = 1
    description: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        return () if self.width == 1 else (self.width,)


@dataclass(frozen=True)
class Event:
    """A zero crossing of one of a block's ``event`` values: ``direction`` -1 falling (from > 0 to
    <= 0), +1 rising (from < 0 to >= 0), 0 either; ``terminal`` stops the run at it."""

    name: str
    direction: Literal[-1, 0, 1] = 0
    terminal: bool = False
    description: str = ""

    def __post_init__(self):
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"event {self.name!r}: direction must be -1, 0 or +1, not {self.direction!r}")


class BlockParams(StrictParams):
    """Base of every block's parameter model: unknown keys are errors, values are validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def param(
    default: Any = ...,
    unit: str = "-",
    description: str = "",
    allow_nonfinite: bool = False,
    **constraints: Any,
) -> Any:
    """A pydantic field with a unit: ``Ks: float = param(17765.0, "N/m", "spring stiffness", gt=0)``.

    Booleans are no numbers and NaN/inf are refused unless ``allow_nonfinite=True`` (a bound that
    may be ``.inf``).
    """
    return Field(
        default,
        description=description,
        json_schema_extra=nonfinite_extra(unit, allow_nonfinite),
        **constraints,
    )


class Block:
    """Base class of all blocks. Subclasses declare; instances are immutable during a run."""

    type_name: ClassVar[str] = ""

    class Params(BlockParams):
        pass

    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    states: tuple[str, ...] = ()
    discrete_states: tuple[str, ...] = ()
    noise: tuple[str, ...] = ()
    feedthrough: dict[str, tuple[str, ...]] | None = None
    # None: continuous. A period [s] (or EVERY_STEP): a discrete block, whose outputs are computed
    # only at its sample hits (at the start of the step) and held in between; its update runs at
    # each hit after the outputs, from the same inputs (Simulink's output-then-update order).
    sample_time: float | None = None
    # Parameters that change the structure (ports, states, sample time, feedthrough) or the code
    # path, besides the ones found from their type (see ``structural_params``).
    structural: ClassVar[tuple[str, ...]] = ()
    # Outputs that are continuous states unchanged ({"zs": "zs"}): within a solver stage the
    # runner reads them from the stage state instead of calling ``output`` (a declaration that
    # tests/test_block_contract.py checks for every block).
    state_outputs: dict[str, str] = {}
    # False for a block whose state map depends on the time index (a ring buffer written in place
    # at slot k mod n): `blockrun linearize` refuses it, naming the block, rather than give a wrong model.
    time_invariant_state: ClassVar[bool] = True
    # Zero crossings of ``event``'s values (see "Events" above); empty: the block has none.
    events: tuple[Event, ...] = ()

    def __init__(self, name: str, params: BlockParams | None = None):
        self.name = name
        self.params = params if params is not None else self.Params()
        self.configure(self.params)
        self._check_declaration()

    # -- declaration hooks ----------------------------------------------------------------
    def configure(self, params: BlockParams) -> None:
        """Set instance-level ports, states or sample time that depend on parameters."""

    def prepare(self, params: BlockParams, dt: float) -> dict[str, Any]:
        """The values ``p`` holds in the loop: by default the parameters, numbers as floats.

        Override to precompute constants (a discretised filter, a derived gain). Runs once per
        variant before the loop, never per step.
        """
        return {k: _plain(v) for k, v in params.model_dump().items()}

    def initial_state(self, p: SimpleNamespace) -> tuple:
        """Initial continuous states (one float each)."""
        return (0.0,) * len(self.states)

    def initial_discrete_state(self, p: SimpleNamespace) -> tuple:
        """Initial discrete states (a float, or an array for a vector or matrix state)."""
        return (0.0,) * len(self.discrete_states)

    # -- behaviour ------------------------------------------------------------------------
    def output(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:  # pragma: no cover
        raise NotImplementedError

    def derivatives(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        raise NotImplementedError(f"{type(self).__name__} declares states but no derivatives")

    def update(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        raise NotImplementedError(f"{type(self).__name__} declares discrete states but no update")

    def event(self, t: float, x: Signals, u: Signals, p: SimpleNamespace) -> Signals:
        """One value per declared event; the event is where it crosses zero."""
        raise NotImplementedError(f"{type(self).__name__} declares events but no event function")

    def reset(self, t: float, x: Signals, u: Signals, p: SimpleNamespace, i: int) -> Signals:
        """The block's state (continuous, then discrete) just after event number ``i``."""
        raise NotImplementedError(f"{type(self).__name__} declares events but no reset")

    @property
    def modes(self) -> bool:
        """Whether the discrete states are modes (changed by events only, no sample time)."""
        return bool(self.discrete_states) and self.sample_time is None

    # -- helpers used by the runner -------------------------------------------------------
    def input_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.inputs)

    def output_names(self) -> tuple[str, ...]:
        return tuple(q.name for q in self.outputs)

    def port(self, name: str) -> Port | None:
        for q in self.inputs + self.outputs:
            if q.name == name:
                return q
        return None

    def feedthrough_of(self, output: str) -> frozenset[str]:
        """The inputs that ``output`` reads directly."""
        if self.feedthrough is None:
            return frozenset(self.input_names())
        return frozenset(self.feedthrough.get(output, ()))

    @classmethod
    def structural_params(cls) -> frozenset[str]:
        """The parameters fixed per compiled batch: ``Literal``, ``X | None``, ``bool`` and ``structural``."""
        names = set(cls.structural)
        for fname, f in cls.Params.model_fields.items():
            if _is_structural_type(f.annotation):
                names.add(fname)
        unknown = names - set(cls.Params.model_fields)
        if unknown:
            raise TypeError(f"{cls.__name__}: structural names unknown parameters {sorted(unknown)}")
        return frozenset(names)

    @classmethod
    def structure_key(cls, params: BlockParams) -> str:
        """The structural parameter values of ``params``, as one comparable string."""
        names = sorted(cls.structural_params())
        data = params.model_dump(mode="json", include=set(names))
        return json.dumps(data, sort_keys=True, default=str)

    def structure(self) -> tuple:
        """What a build fixes: ports, states, noise, sample time, feedthrough, state outputs."""
        ft = (
            None
            if self.feedthrough is None
            else tuple(sorted((k, tuple(v)) for k, v in self.feedthrough.items()))
        )
        return (
            self.inputs,
            self.outputs,
            self.states,
            self.discrete_states,
            self.noise,
            self.sample_time,
            ft,
            tuple(sorted(self.state_outputs.items())),
            self.events,
        )

    @property
    def time_only(self) -> bool:
        """Stateless, inputless, noiseless: the outputs are a function of t alone."""
        return not (self.inputs or self.states or self.discrete_states or self.noise)

    def _check_declaration(self) -> None:
        names = self.input_names()
        if self.feedthrough is not None:
            outs = set(self.output_names())
            for o, ins in self.feedthrough.items():
                if o not in outs:
                    raise TypeError(f"{type(self).__name__}: feedthrough names unknown output {o!r}")
                for i in ins:
                    if i not in names:
                        raise TypeError(f"{type(self).__name__}: feedthrough names unknown input {i!r}")
        for o, st in self.state_outputs.items():
            if o not in self.output_names() or st not in self.states:
                raise TypeError(
                    f"{type(self).__name__}: state_outputs maps {o!r} to {st!r}, "
                    "which must be an output and a continuous state"
                )
            if self.feedthrough_of(o):
                raise TypeError(f"{type(self).__name__}: state output {o!r} cannot read an input")
        if self.discrete_states and self.sample_time is None and not self.events:
            raise TypeError(
                f"{type(self).__name__}: discrete states need a sample_time (or events: then they are modes)"
            )
        if self.events and self.sample_time is not None:
            raise TypeError(
                f"{type(self).__name__}: a discrete block (sample_time set) cannot declare events"
            )
        if len({e.name for e in self.events}) != len(self.events):
            raise TypeError(f"{type(self).__name__}: two events share a name")
        if self.states and self.sample_time is not None:
            raise TypeError(
                f"{type(self).__name__}: a discrete block (sample_time set) cannot have "
                "continuous states; split it into two blocks"
            )

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"

    @classmethod
    def example(cls) -> "Block | None":
        """An instance from the default parameters, else from the docstring's YAML example (the
        ports of a type such as ``state_space`` follow from parameters that have no default)."""
        try:
            return cls("_", cls.Params())
        except Exception:  # noqa: BLE001 - a type whose defaults do not construct
            pass
        import textwrap

        import yaml

        doc = inspect.getdoc(cls) or ""
        if ".. code-block:: yaml" not in doc:
            return None
        body = doc.split(".. code-block:: yaml", 1)[1].split("\n\n", 2)
        try:
            entries = yaml.safe_load(textwrap.dedent(body[1] if len(body) > 1 else ""))
            spec = next(e for e in entries.values() if isinstance(e, dict) and e.get("type") == cls.type_name)
            return cls("_", cls.Params(**spec.get("params", {})))
        except Exception:  # noqa: BLE001 - an example that does not build: describe the class
            return None

    @classmethod
    def describe(cls) -> dict[str, Any]:
        """Ports, states and parameter schema of the type (default parameters, else the
        docstring example's), for the CLI."""
        inst = cls.example()
        src = inst if inst is not None else cls
        params = []
        structural = cls.structural_params()
        for fname, f in cls.Params.model_fields.items():
            extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
            cons = {}
            for m in f.metadata:
                for attr in ("gt", "ge", "lt", "le"):
                    v = getattr(m, attr, None)
                    if v is not None:
                        cons[attr] = v
            default = None if f.is_required() else _plain(f.get_default(call_default_factory=True))
            params.append(
                {
                    "name": fname,
                    "type": _type_name(f.annotation),
                    "default": default,
                    "required": f.is_required(),
                    "unit": extra.get("unit", "-"),
                    "description": f.description or "",
                    "structural": fname in structural,
                    **({"constraints": cons} if cons else {}),
                }
            )
        doc = inspect.getdoc(cls) or ""
        return {
            "type": cls.type_name,
            "summary": doc.splitlines()[0] if doc else "",
            "inputs": [_port_dict(q) for q in src.inputs],
            "outputs": [_port_dict(q) for q in src.outputs],
            "states": list(src.states),
            "discrete_states": list(src.discrete_states),
            "noise": list(src.noise),
            "events": [
                {"name": e.name, "direction": e.direction, "terminal": e.terminal} for e in src.events
            ],
            "feedthrough": (
                None if src.feedthrough is None else {k: list(v) for k, v in src.feedthrough.items()}
            ),
            "params": params,
        }


def _is_structural_type(ann: Any) -> bool:
    """``Literal[...]``, ``bool`` or an optional ``X | None``."""
    if ann is bool:
        return True
    origin = typing.get_origin(ann)
    if origin is Literal:
        return True
    if origin in (typing.Union, types.UnionType):
        return type(None) in typing.get_args(ann)
    return False


def _port_dict(q: Port) -> dict[str, Any]:
    return {"name": q.name, "unit": q.unit, "width": q.width}


def _type_name(ann: Any) -> str:
    return getattr(ann, "__name__", None) or str(ann).replace("typing.", "")


def _plain(v: Any) -> Any:
    """Numbers to float (bools and ints stay), lists of numbers to float arrays."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float, np.floating, np.integer)):
        return float(v) if not isinstance(v, (int, np.integer)) else v
    if isinstance(v, (list, tuple)):
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return [_plain(e) for e in v]
        return arr
    if isinstance(v, dict):
        return {k: _plain(e) for k, e in v.items()}
    return v


# -- registry -------------------------------------------------------------------------------
_REGISTRY: dict[str, type[Block]] = {}


class UnknownBlockType(KeyError):
    def __init__(self, name: str, suggestion: str | None):
        self.name, self.suggestion = name, suggestion
        super().__init__(name)

    def __str__(self) -> str:
        hint = f"; did you mean '{self.suggestion}'?" if self.suggestion else ""
        return f"unknown block type '{self.name}'{hint} (`blockrun blocks` lists them)"


def register(name: str):
    """Class decorator: register a block type under ``name`` (the YAML ``type:``)."""

    def deco(cls: type[Block]) -> type[Block]:
        if not (isinstance(cls, type) and issubclass(cls, Block)):
            raise TypeError("@register decorates Block subclasses")
        old = _REGISTRY.get(name)
        if old is not None and old.__qualname__ != cls.__qualname__:
            raise ValueError(
                f"block type {name!r} is already registered by {old.__module__}.{old.__qualname__}"
            )
        cls.type_name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def registry() -> dict[str, type[Block]]:
    """All registered block types (the installed ``blockrun.blocks`` entry points load on first use)."""
    _ensure_entry_points()
    return dict(sorted(_REGISTRY.items()))


def get_block_class(name: str) -> type[Block]:
    _ensure_entry_points()
    try:
        return _REGISTRY[name]
    except KeyError:
        public = [k for k in _REGISTRY if not k.startswith("_")]  # a private type is never suggested
        close = difflib.get_close_matches(name, public, n=1, cutoff=0.5)
        if not close:  # abbreviations: 'eso' -> 'extended_state_observer'
            initials = {"".join(w[0] for w in k.split("_") if w): k for k in public}
            close = [initials[name]] if name in initials else []
        raise UnknownBlockType(name, close[0] if close else None) from None


_entry_points_loaded = False


def _ensure_entry_points() -> None:
    """Import every installed ``blockrun.blocks`` entry point once.

    The built-in library (``blocks``) is one of them, declared in pyproject.toml like any user
    package's: the framework never imports it by name.
    """
    global _entry_points_loaded
    if not _entry_points_loaded:
        _entry_points_loaded = True
        _load_entry_points()


def _load_entry_points() -> None:
    from importlib.metadata import entry_points

    for ep in entry_points(group="blockrun.blocks"):
        ep.load()


def load_plugins(modules: list[str] | tuple[str, ...] = ()) -> None:
    """Import the ``blockrun.blocks`` entry points and user block modules (``--blocks mypkg.myblocks``)."""
    import importlib

    global _entry_points_loaded
    _entry_points_loaded = True
    _load_entry_points()
    for m in modules:
        importlib.import_module(m)
