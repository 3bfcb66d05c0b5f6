"""Sections of a diagram owned by other modules (``recording:``, ``metrics:``), checked at load.

The owner registers a check with :func:`register_section`; the loader runs every registered
check on the loaded :class:`~runner.diagram.System`. The loader imports no owner by name: the
owners are found through the ``blockrun.sections`` entry points (the framework's own, declared in
pyproject.toml) and the ``blockrun.blocks`` entry points (a block library's reports).
"""

from __future__ import annotations

from typing import Callable

from .source import YamlLines

__all__ = ["register_section", "check_sections", "section_models"]

SectionCheck = Callable[..., None]  # (system, lines) -> None; raises DiagramError
_CHECKS: dict[str, SectionCheck] = {}
_MODELS: dict[str, type] = {}
_loaded = False


def register_section(name: str, check: SectionCheck, model: type | None = None) -> None:
    """Register ``check(system, lines)`` to validate section ``name``; it raises DiagramError on problems.

    ``lines.line(("recording", "rate_hz"))`` gives the line number of a YAML path. ``model``, the
    section's pydantic model, lets ``blockrun schema`` describe the section to editors.
    """
    _CHECKS[name] = check
    if model is not None:
        _MODELS[name] = model


def section_models() -> dict[str, type]:
    """The pydantic model of every registered section that declares one (for the JSON Schema)."""
    _load_owners()
    return dict(_MODELS)


def _load_owners() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    from importlib.metadata import entry_points

    from ..block import registry

    for ep in entry_points(group="blockrun.sections"):
        ep.load()
    registry()  # the block libraries' entry points (their reports register sections too)


def check_sections(system, lines: YamlLines) -> None:
    """Run every registered section check on ``system``."""
    _load_owners()
    for check in list(_CHECKS.values()):
        check(system, lines)
