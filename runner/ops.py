"""Elementwise math that works on Python floats (the scalar fast path) and numpy arrays alike.

Block code uses these instead of ``np.sqrt`` and friends so that one scenario runs on plain
floats (no numpy overhead per operation) and a batch runs on arrays, through the same code.
The same block code also compiles under numba (the ``numba`` backend):
:mod:`runner.backends.numba_ops` gives every function here a compiled twin that follows the
float branch, so a block needs no float fast path of its own. ``stack``, ``unstack``, ``dot``
and ``linear_map`` cover what tuples of signals need (numba has no tuple comprehensions).
Floats follow numpy's conventions: ``sqrt`` of a negative number is NaN (never an exception or a
complex number), ``sign(0) == 0``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "sqrt",
    "abs",
    "sign",
    "clip",
    "minimum",
    "maximum",
    "where",
    "sin",
    "cos",
    "exp",
    "tanh",
    "power",
    "isfinite",
    "stack",
    "unstack",
    "dot",
    "linear_map",
    "matrix_transpose",
    "PI",
]

PI = math.pi
_nan = float("nan")
_abs = abs


def _is_float(x) -> bool:
    return type(x) is float


def sqrt(x):
    if type(x) is float:
        return math.sqrt(x) if x >= 0.0 else _nan
    return np.sqrt(x)


def abs(x):  # noqa: A001 - deliberate: the elementwise absolute value
    if type(x) is float:
        return _abs(x)
    return np.abs(x)


def sign(x):
    if type(x) is float:
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else _nan))
    return np.sign(x)


def clip(x, lo, hi):
    if type(x) is float and type(lo) is float and type(hi) is float:
        return lo if x < lo else (hi if x > hi else x)
    return np.clip(x, lo, hi)


def minimum(a, b):
    """The smaller of ``a`` and ``b``; NaN when either is NaN (as ``np.minimum``)."""
    if type(a) is float and type(b) is float:
        return a if a < b else (b if b <= a else _nan)
    return np.minimum(a, b)


def maximum(a, b):
    """The larger of ``a`` and ``b``; NaN when either is NaN (as ``np.maximum``)."""
    if type(a) is float and type(b) is float:
        return a if a > b else (b if b >= a else _nan)
    return np.maximum(a, b)


def where(cond, a, b):
    if isinstance(cond, (bool, np.bool_)) and type(a) is float and type(b) is float:
        return a if cond else b
    return np.where(cond, a, b)


def sin(x):
    if type(x) is float:
        return math.sin(x) if x - x == 0.0 else _nan  # NaN for +-inf, as numpy (math raises)
    return np.sin(x)


def cos(x):
    if type(x) is float:
        return math.cos(x) if x - x == 0.0 else _nan
    return np.cos(x)


def exp(x):
    if type(x) is float:
        try:
            return math.exp(x)
        except OverflowError:
            return math.inf
    return np.exp(x)


def tanh(x):
    return math.tanh(x) if type(x) is float else np.tanh(x)


def power(x, a):
    """``x ** a`` for ``x >= 0`` (NaN for negative ``x`` with a fractional ``a``, as numpy)."""
    if type(x) is float and type(a) is float:
        if x < 0.0 and a != int(a):
            return _nan
        try:
            return x**a
        except (OverflowError, ZeroDivisionError):
            return math.inf
    return np.power(x, a)


def isfinite(x) -> bool:
    if type(x) is float:
        return math.isfinite(x)
    return bool(np.all(np.isfinite(x)))


def matrix_transpose(a):
    """``a`` with its last two axes swapped (numpy's ``matrix_transpose``; a batch axis stays first)."""
    return np.swapaxes(a, -1, -2)


def stack(values: tuple):
    """Signals ``(u1, ..., uN)`` as one signal of width N (a trailing axis)."""
    return np.stack(np.broadcast_arrays(*values), axis=-1)


def unstack(v, index: tuple) -> tuple:
    """A signal of width ``len(index)`` as a tuple of scalar signals (``index = tuple(range(N))``).

    Width 1 is the signal itself: ``(v,)``. On the scalar path the entries are plain floats.
    """
    if len(index) == 1:
        return (v,)
    if v.ndim == 1:
        return tuple(float(e) for e in v)
    return tuple(v[..., i] for i in index)


def dot(c: tuple, x: tuple):
    """``sum(c_i x_i)`` over the non-zero ``c_i`` (a constant tuple), in order, from ``0.0``."""
    acc = 0.0
    for ci, xi in zip(c, x):
        if ci != 0.0:
            acc = acc + ci * xi
    return acc


def linear_map(A: tuple, x: tuple, b: tuple, u, k) -> tuple:
    """``k (b_i u + sum_j A_ij x_j)`` for each row ``i`` of the constant tuple of rows ``A``.

    Zero entries of ``A`` are skipped (in order), so a sparse realisation costs what it holds.
    """
    out = []
    for row, bi in zip(A, b):
        acc = bi * u
        for a, xj in zip(row, x):
            if a != 0.0:
                acc = acc + a * xj
        out.append(k * acc)
    return tuple(out)
