"""A batch run in parts (structural groups, or one float loop per scenario of a small batch).

:func:`runner.engine.run` runs the parts of a :class:`~runner.engine.GroupedCompiled` one after
the other. This module gives it one progress bar over every scenario of the batch
(:func:`part_progress`) and the stop the batch reports (:func:`batch_stop`): a Ctrl-C, else the
earliest failure in time, as a batch on arrays would have stopped there.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

__all__ = ["part_progress", "batch_stop"]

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


def batch_stop(parts: Sequence[tuple[tuple[int, ...], Any]], batch: int) -> dict[str, Any]:
    """The stop a batch run in parts reports, as ``Results`` fields (``status``, ``message``, ...).

    ``parts`` holds (variant indices, Results) of the parts that ran. A Ctrl-C comes first, then
    the failure earliest in time (on a tie the lowest variant), else the first part's (``ok``). A
    part of one scenario of a larger batch has its variant added to the message, ``(variant i)``.
    """
    failed = [(cols, r) for cols, r in parts if r.status != "ok"]
    if not failed:
        cols, r = parts[0]
    else:
        stopped = [p for p in failed if p[1].status == "interrupted"]
        cols, r = stopped[0] if stopped else min(failed, key=_when)
    message = r.message
    if r.status not in ("ok", "interrupted") and len(cols) == 1 and batch > 1:
        message = f"{message} (variant {cols[0]})"
    return {
        "status": r.status,
        "message": message,
        "stop_time": r.stop_time,
        "stop_block": r.stop_block,
        "stop_port": r.stop_port,
    }


def _when(part: tuple[tuple[int, ...], Any]) -> tuple[float, int]:
    cols, r = part
    return (r.stop_time if r.stop_time is not None else float("inf"), min(cols))
