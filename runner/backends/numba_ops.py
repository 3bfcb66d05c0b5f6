"""numba implementations of :mod:`runner.ops`, so block code calling ``ops.sqrt(x)`` compiles.

Importing this module registers one ``numba.extending.overload`` per function of ``runner.ops``.
In compiled code every signal is a float of one scenario, so each overload follows the float
branch of its ``runner.ops`` twin (NaN for ``sqrt`` of a negative number, ``sign(0) == 0``, the
same comparisons for ``clip``, ``minimum``, ``maximum``); array arguments (a block's matrix
state) take the numpy function. The two must agree bit for bit on floats:
``tests/test_numba_backend.py`` checks them against each other.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types
from numba.extending import overload
from numba.np.unsafe.ndarray import to_fixed_tuple

from runner import ops

__all__: list[str] = []


def _scalar(*args) -> bool:
    return all(isinstance(a, (types.Float, types.Integer, types.Boolean)) for a in args)


@overload(ops.sqrt)
def _sqrt(x):
    if _scalar(x):
        return lambda x: math.sqrt(x) if x >= 0.0 else math.nan
    return lambda x: np.sqrt(x)


@overload(ops.abs)
def _abs(x):
    if _scalar(x):
        return lambda x: math.fabs(x)
    return lambda x: np.abs(x)


@overload(ops.sign)
def _sign(x):
    if _scalar(x):
        return lambda x: 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else math.nan))
    return lambda x: np.sign(x)


@overload(ops.clip)
def _clip(x, lo, hi):
    if _scalar(x, lo, hi):
        return lambda x, lo, hi: lo if x < lo else (hi if x > hi else x)
    return lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi)


@overload(ops.minimum)
def _minimum(a, b):
    if _scalar(a, b):
        return lambda a, b: a if a < b else (b if b <= a else math.nan)
    return lambda a, b: np.minimum(a, b)


@overload(ops.maximum)
def _maximum(a, b):
    if _scalar(a, b):
        return lambda a, b: a if a > b else (b if b >= a else math.nan)
    return lambda a, b: np.maximum(a, b)


@overload(ops.where)
def _where(cond, a, b):
    if _scalar(cond, a, b):
        return lambda cond, a, b: a if cond else b
    return lambda cond, a, b: np.where(cond, a, b)


@overload(ops.sin)
def _sin(x):
    return (lambda x: math.sin(x)) if _scalar(x) else (lambda x: np.sin(x))


@overload(ops.cos)
def _cos(x):
    return (lambda x: math.cos(x)) if _scalar(x) else (lambda x: np.cos(x))


@overload(ops.exp)
def _exp(x):
    return (lambda x: math.exp(x)) if _scalar(x) else (lambda x: np.exp(x))


@overload(ops.tanh)
def _tanh(x):
    return (lambda x: math.tanh(x)) if _scalar(x) else (lambda x: np.tanh(x))


@overload(ops.power)
def _power(x, a):
    if _scalar(x, a):

        def impl(x, a):
            if x < 0.0 and np.floor(a) != a:
                return math.nan
            return x**a

        return impl
    return lambda x, a: np.power(x, a)


@overload(ops.isfinite)
def _isfinite(x):
    if _scalar(x):
        return lambda x: math.isfinite(x)
    return lambda x: np.all(np.isfinite(x))


@overload(ops.stack)
def _stack(values):
    n = len(values)
    if all(_scalar(v) for v in values):

        def impl(values):
            out = np.empty(n)
            for i in range(n):
                out[i] = values[i]
            return out

        return impl
    return lambda values: np.stack(values, -1)


@overload(ops.unstack)
def _unstack(v, index):
    n = len(index)
    if n == 1:
        return lambda v, index: (v,)
    return lambda v, index: to_fixed_tuple(np.ascontiguousarray(v), n)


UNROLL_UP_TO = 1024
"""``dot`` and ``linear_map`` of at most this many coefficients are written out term by term (see
:func:`_unrolled`); larger ones loop over an array, as before (a bounded compile)."""


def _unrolled(name: str, lines: list[str]):
    """A function compiled from ``lines``, the body of ``def impl(...)``, unrolled by the caller.

    The terms are written out with constant indices into the constant tuples: no switch per
    index (a runtime index into a tuple is one branch per element), and no array allocated per
    call (``linear_map`` of a 2-state block was a heap allocation at every RK stage). The
    operations and their order are the float branch's of :mod:`runner.ops`, term by term.
    """
    ns: dict = {}
    exec("\n".join(lines), ns)  # noqa: S102 - source made here from integers only
    return ns[name]


@overload(ops.dot)
def _dot(c, x):
    n = len(c)
    if n <= UNROLL_UP_TO:
        body = ["def impl(c, x):", "    acc0 = 0.0"]
        for i in range(n):  # acc_{i+1} = acc_i + c_i x_i, or acc_i where c_i is zero
            body += [
                f"    acc{i + 1} = acc{i}",
                f"    if c[{i}] != 0.0:",
                f"        acc{i + 1} = acc{i} + c[{i}] * x[{i}]",
            ]
        return _unrolled("impl", body + [f"    return acc{n}"])

    def impl(c, x):
        acc = 0.0
        for i in range(n):
            ci = c[i]
            if ci != 0.0:
                acc = acc + ci * x[i]
        return acc

    return impl


@overload(ops.linear_map)
def _linear_map(A, x, b, u, k):
    n = len(A)
    if n == 0:
        return lambda A, x, b, u, k: ()
    m = len(A[0]) if isinstance(A[0], types.BaseTuple) else 0
    if n * max(m, 1) <= UNROLL_UP_TO:
        body = ["def impl(A, x, b, u, k):"]
        for i in range(n):  # row i: a_i_{j+1} = a_i_j + A_ij x_j, or a_i_j where A_ij is zero
            body += [f"    r{i} = A[{i}]", f"    a{i}_0 = b[{i}] * u"]
            for j in range(m):
                body += [
                    f"    a{i}_{j + 1} = a{i}_{j}",
                    f"    if r{i}[{j}] != 0.0:",
                    f"        a{i}_{j + 1} = a{i}_{j} + r{i}[{j}] * x[{j}]",
                ]
            body.append(f"    o{i} = k * a{i}_{m}")
        body.append(f"    return ({''.join(f'o{i}, ' for i in range(n))})")
        return _unrolled("impl", body)

    def impl(A, x, b, u, k):
        out = np.empty(n)
        for i in range(n):
            acc = b[i] * u
            row = A[i]
            for j in range(m):
                a = row[j]
                if a != 0.0:
                    acc = acc + a * x[j]
            out[i] = k * acc
        return to_fixed_tuple(out, n)

    return impl


@overload(ops.matrix_transpose)
def _matrix_transpose(a):
    if isinstance(a, types.Array) and a.ndim == 2:
        return lambda a: np.ascontiguousarray(a.T)  # C order: one matmul specialisation for all
    return lambda a: np.swapaxes(a, -1, -2)
