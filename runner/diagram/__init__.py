"""Diagram files: YAML loaded safely into pydantic models, subsystems flattened, everything validated.

A diagram never executes code: it is parsed with ``yaml.safe_load`` and only names registered
block types. Every problem becomes one :class:`~runner.errors.DiagramError` naming the file, the
YAML path (``blocks.eso.params.b0``, ``connections[3].to``) and what to do.

The steps, one module each: :mod:`.models` (the schema), :mod:`.source` (YAML text, line numbers,
the one pydantic-error translator), :mod:`.flatten` (subsystems), :mod:`.params` (``--set``,
sweeps, per-variant validation, structural groups), :mod:`.connect` (endpoints, aliases, checks),
:mod:`.sections` (sections owned by other modules) and :mod:`.load`, which calls them in order.
"""

from .load import RECORD_LIMIT_BYTES, load
from .models import (
    MAX_VARIANTS,
    BlockSpec,
    ConnectionSpec,
    DiagramSpec,
    RangeSpec,
    SimConfig,
    SweepSpec,
    ViewSpec,
)
from .sections import register_section
from .source import YamlLines, parse_value
from .system import Connection, StructuralGroup, System

__all__ = [
    "load",
    "System",
    "StructuralGroup",
    "Connection",
    "DiagramSpec",
    "BlockSpec",
    "ConnectionSpec",
    "SimConfig",
    "SweepSpec",
    "RangeSpec",
    "ViewSpec",
    "MAX_VARIANTS",
    "RECORD_LIMIT_BYTES",
    "register_section",
    "parse_value",
    "YamlLines",
]
