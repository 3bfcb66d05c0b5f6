"""Studies: every variant of a diagram on every road seed, as batches (``blockrun study``).

Modules: :mod:`.spec` (the study file), :mod:`.measures` (numbers of one run), :mod:`.plan`
(variants checked, seeds cut into chunks), :mod:`.batch` (one chunk = one batch),
:mod:`.execute` (this process, local processes or a Dask cluster; saved chunks, resume, retry),
:mod:`.summary` (study.json, the table, the front plot), :mod:`.cli` (the command).

A scenario that fails in a batch is masked by the engine and the others carry on
(``Results.variant_status``, :mod:`runner.watch`), so a chunk is always one batch.
"""

from .cli import run_study
from .spec import load_study

__all__ = ["load_study", "run_study"]
