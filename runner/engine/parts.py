"""A batch run in parts (structural groups, or one float loop per scenario of a small batch).

:func:`runner.engine.run` runs the parts of a :class:`~runner.engine.GroupedCompiled` one after
the other. This module gives it one progress bar over every scenario of the batch (:func:`part_progress`);
each part's scenarios keep their own status (:mod:`runner.watch`), merged in variant order.
"""

from __future__ import annotations

from typing import Callable, Sequence

__all__ = ["part_progress"]

Progress = Callable[[int, int], None]


def part_progress(progress: Progress | None, widths: Sequence[int]) -> list[Progress | None]:
    """One callback per part: ``progress(k, N)`` of part ``j`` as a share of the whole batch.

    Parts run one after the other; part ``j`` of ``widths[j]`` scenarios at step ``k`` of ``N`` has
    done ``(sum(widths[:j]) * N + widths[j] * k)`` of the batch's ``sum(widths) * N`` scenario steps.
    """
    if progress is None:
        return [None] * len(widths)
    total = sum(widths)
    out: list[Progress | None] = []
    done = 0
    for w in widths:

        def one(k: int, n: int, done: int = done, w: int = w) -> None:
            progress(done * n + w * k, total * n)

        out.append(one)
        done += w
    return out
