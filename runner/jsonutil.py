"""The one JSON encoder helper: numpy values, sets, tuples and paths to what JSON can hold."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["json_default", "finite_json", "strict_dumps"]


def json_default(o: Any) -> Any:
    """``json.dumps(..., default=json_default)``: arrays to lists, numpy scalars to Python, else ``str``."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    return str(o)


def finite_json(o: Any) -> Any:
    """``o`` with every non-finite float as a string (``"inf"``, ``"-inf"``, ``"nan"``) and numpy
    scalars as Python's: what strict JSON can hold."""
    if isinstance(o, float) and not math.isfinite(o):
        return str(o)
    if isinstance(o, dict):
        return {str(k): finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite_json(v) for v in o]
    if isinstance(o, np.ndarray):
        return finite_json(o.tolist())
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return finite_json(o.item())
    return o


def strict_dumps(o: Any, **kw: Any) -> str:
    """``json.dumps`` of :func:`finite_json` (``o``), refusing NaN and inf (``allow_nan=False``)."""
    return json.dumps(finite_json(o), allow_nan=False, default=json_default, **kw)
