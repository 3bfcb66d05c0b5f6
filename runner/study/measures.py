"""A study's view of the measure registry (:mod:`runner.measures`): nothing of its own.

Every measure a study names is a registered one (``register_measure``): the generic ones of the
framework (``rms``, ``rms_error``, ``overshoot``, ...) and those a block library registers (the
quarter car's ``rms_acc``, ``rms_acc_wk``, ... from ``blocks/quarter_car_report.py`` and
``blocks/comfort.py``). The objective is :func:`runner.measures.objective`.
"""

from __future__ import annotations

from ..measures import (
    MEASURES,
    WINDOW_ALL,
    Measure,
    ObjectiveUndefined,
    get_measure,
    known_measures,
    measure_values,
    objective,
    try_objective,
)

__all__ = [
    "MEASURES",
    "WINDOW_ALL",
    "Measure",
    "ObjectiveUndefined",
    "get_measure",
    "known_measures",
    "measure_values",
    "objective",
    "try_objective",
]
