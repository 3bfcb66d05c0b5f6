"""The README's examples work as printed: its diagram runs, its block registers and computes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy import signal

from runner.api import simulate
from runner.testing import make, out

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def fenced(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def test_readme_diagram_matches_lsim():
    (text,) = [t for t in fenced("yaml") if t.startswith("name: msd")]
    res = simulate(text)
    m, c, k = 2.0, 0.8, 30.0
    _, y, _ = signal.lsim(([1 / m], [1, c / m, k / m]), np.ones_like(res.t), res.t)
    assert np.max(np.abs(res["x.y"][:, 0] - y)) < 1e-6


def test_readme_block_example():
    (src,) = [t for t in fenced("python") if "@register" in t]
    assert len(src.strip().splitlines()) <= 20
    exec(compile(src, "README.md", "exec"), {})
    b = make("spring_damper", k=100.0, c=2.0)
    assert out(b, 0.0, (), (0.1, 0.0, 1.0, 3.0)) == (100.0 * 0.1 + 2.0 * (1.0 - 3.0), abs(10.0 - 4.0))
