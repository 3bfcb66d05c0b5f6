"""Studies: every variant of a diagram on every road seed, as batches (``blockrun study``).

Modules: :mod:`.spec` (the study file), :mod:`.measures` (numbers of one run), :mod:`.plan`
(variants checked, seeds cut into chunks), :mod:`.batch` (one chunk = one batch),
:mod:`.execute` (this process, local processes or a Dask cluster; saved chunks, resume, retry),
:mod:`.summary` (study.json, the table, the front plot), :mod:`.cli` (the command).

What the engine should give (proposal; the study uses it as soon as it exists): a batch that
keeps running when one scenario fails, with ``Results.variant_status: list[dict]``, one entry
per scenario, ``{"status": "ok" | "diverged" | "failed", "time": float | None, "block": str |
None, "signal": "block.port" | None, "message": str}``, the failed scenario's samples NaN from
its stop on. Until then :mod:`.batch` re-runs the rest of a batch after a failure.
"""

from .cli import run_study
from .spec import load_study

__all__ = ["load_study", "run_study"]
