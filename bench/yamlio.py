"""Parse time of a diagram: today's loader (yaml.safe_load + a second yaml.compose, pure Python)
against runner.yamlio.parse (one compose over libyaml's events, data built from that tree).

    .venv/bin/python bench/yamlio.py [FILE ...]

Prints the best of 5 per file, and the same for a generated 200 000-value list (a long sweep).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from runner.yamlio import parse  # noqa: E402


def best(fn, n: int = 5) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def today(text: str) -> None:
    yaml.safe_load(text)
    yaml.compose(text, Loader=yaml.SafeLoader)


def main() -> None:
    files = sys.argv[1:] or ["diagrams/fig9.yaml", "diagrams/subsystems/adaptive_adrc.yaml"]
    cases = [(f, Path(f).read_text()) for f in files]
    long_list = "sweep:\n  params:\n    g.k: [" + ", ".join("1.5" for _ in range(200_000)) + "]\n"
    cases.append(("200 000-value list", long_list))
    print(f"{'input':42s} {'today [ms]':>11s} {'yamlio C [ms]':>14s} {'yamlio py [ms]':>15s}")
    for name, text in cases:
        n = 1 if len(text) > 100_000 else 5
        a = best(lambda t=text: today(t), n)
        b = best(lambda t=text, m=name: parse(t, m), n)
        c = best(lambda t=text, m=name: parse(t, m, use_libyaml=False), n)
        print(f"{name:42s} {1e3 * a:11.2f} {1e3 * b:14.2f} {1e3 * c:15.2f}")


if __name__ == "__main__":
    main()
