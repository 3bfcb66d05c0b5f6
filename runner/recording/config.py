"""The ``recording:`` section of a diagram: what goes into the .rrd and how often (checked at load).

::

    recording:
      rate_hz: 500          # samples per second of simulated time, or "full"; default: automatic
      signals: ["car.*", "ctrl.alpha"]    # globs of signal names (public or internal)
      variants: [0, 5, 9]   # or "all"; default: up to max_variants, evenly spread
      max_variants: 8
"""

from __future__ import annotations

import difflib
import fnmatch
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..diagram import System, register_section
from ..diagram.source import Wording, from_validation
from ..errors import DiagramError

__all__ = ["RecordingConfig", "recording_config", "pick_variants", "row_stride", "AUTO_RATE_HZ"]

AUTO_RATE_HZ = 500.0
"""The automatic recording rate [Hz] before the size budget (``max_values``) applies."""


# ---------------------------------------------------------------------------------------------
# The `recording:` section
# ---------------------------------------------------------------------------------------------


class RecordingConfig(BaseModel):
    """``recording:``: what goes into the .rrd and how often."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="false: no recording at all (like --no-rerun)")
    rate_hz: Annotated[float, Field(gt=0)] | Literal["full"] | None = Field(
        None,
        description="recorded samples per second of simulated time; 'full' = every "
        "recorded row; default: 500 Hz, lowered so that the file stays within max_values",
    )
    max_values: int = Field(
        1_500_000,
        ge=1,
        description="value budget of the automatic rate (about 26 bytes each: 1.5 M values is about 40 MB)",
    )
    signals: list[str] | None = Field(
        None, description="block.port glob patterns to record (default: every signal the run records)"
    )
    variants: Literal["all"] | list[Annotated[int, Field(ge=0)]] | None = Field(
        None,
        description="batch variants to record: indices or 'all' (default: up to "
        "max_variants, evenly spread over the batch)",
    )
    max_variants: int = Field(8, ge=1, description="variants recorded by default in a batch")
    chunk_rows: int = Field(4096, ge=1, description="recorded rows sent per chunk during a run")


_FIELD_HINTS = {
    "rate_hz": 'give a positive number of samples per second, or "full"',
    "variants": 'give a list of variant indices or "all"',
    "signals": 'give a list of block.port patterns, e.g. ["car.*"]',
}


def recording_config(system: System) -> RecordingConfig:
    """The validated ``recording:`` section of ``system`` (defaults when it has none)."""
    return RecordingConfig.model_validate(system.recording or {})


def _check_section(system: System, lines) -> None:
    """Load check of ``recording:`` (its keys, values, signal patterns and variants)."""
    if system.recording is None:
        return
    if not isinstance(system.recording, dict):
        raise DiagramError(
            "recording: must be a mapping",
            file=system.file,
            path="recording",
            line=lines.line(("recording",)),
            suggestion="e.g. recording: {rate_hz: 500}",
        )
    wording = Wording(
        owner="in recording:", model=RecordingConfig, known_label="keys", hints=tuple(_FIELD_HINTS.items())
    )
    try:
        cfg = RecordingConfig.model_validate(system.recording)
    except ValidationError as e:
        raise from_validation(
            e, system.recording, file=system.file, lines=lines, prefix=("recording",), wording=wording
        ) from None
    names = system.signal_names()
    for j, pat in enumerate(cfg.signals or []):
        if not fnmatch.filter(names, pat):
            close = difflib.get_close_matches(pat, names, n=1)
            raise DiagramError(
                f"recording.signals: pattern {pat!r} matches no signal",
                file=system.file,
                path=f"recording.signals[{j}]",
                line=lines.line(("recording", "signals", j)),
                suggestion=f"did you mean '{close[0]}'?"
                if close
                else "patterns are block.port globs, e.g. car.*",
            )
    for j, v in enumerate(cfg.variants if isinstance(cfg.variants, list) else []):
        if v >= system.batch:
            raise DiagramError(
                f"recording.variants: variant {v} does not exist (the batch has {system.batch})",
                file=system.file,
                path=f"recording.variants[{j}]",
                line=lines.line(("recording", "variants", j)),
                suggestion=f"use indices 0..{system.batch - 1}",
            )


register_section("recording", _check_section, RecordingConfig)


# ---------------------------------------------------------------------------------------------


def pick_variants(batch: int, cfg: RecordingConfig) -> list[int]:
    """The variants a recording holds: all of a small batch, else an even spread (or as asked)."""
    if batch <= 1:
        return [0]
    if cfg.variants == "all":
        return list(range(batch))
    if isinstance(cfg.variants, list):
        return sorted(set(cfg.variants))
    if batch <= cfg.max_variants:
        return list(range(batch))
    return sorted({int(round(x)) for x in np.linspace(0, batch - 1, cfg.max_variants)})


def row_stride(cfg: RecordingConfig, row_dt: float, rows: int, values_per_row: int) -> int:
    """Every how many result rows one is recorded (1 = all)."""
    if cfg.rate_hz == "full":
        return 1
    rate = AUTO_RATE_HZ if cfg.rate_hz is None else float(cfg.rate_hz)
    stride = max(1, math.ceil(1.0 / (rate * row_dt) - 1e-9))
    if cfg.rate_hz is None and values_per_row > 0:
        budget_rows = max(1, cfg.max_values // values_per_row)
        if math.ceil(rows / stride) > budget_rows:
            stride = max(stride, math.ceil(rows / budget_rows))
    return stride
