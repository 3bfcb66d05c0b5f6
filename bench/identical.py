"""Bit-identical check: fig4, fig7, fig8 and fig9 at seed 1 on two checkouts of blockrun.

    .venv/bin/python bench/identical.py OLD_CHECKOUT [NEW_CHECKOUT] [--figs fig4 fig9]

Runs ``blockrun diagrams/<fig>.yaml --seed 1 --no-rerun --no-plots`` with each checkout's own
``runner`` and ``blocks`` (first on ``sys.path``), then compares, per figure, every array of
``results.npz`` bit for bit (an old key that is now a subsystem's public name is looked up under
that name, through the aliases the new results.npz stores) and ``metrics.json`` byte for byte.
Prints one line per figure and exits 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

FIGS = ("fig4", "fig7", "fig8", "fig9")
RUN = """
import sys
sys.path.insert(0, {root!r})
import runner
assert runner.__file__.startswith({root!r}), runner.__file__
from runner.cli import main
sys.exit(main([{diagram!r}, "--seed", "1", "--no-rerun", "--no-plots", "--quiet", "--out", {out!r}]))
"""


def run_fig(root: Path, fig: str, out: Path) -> None:
    code = RUN.format(root=str(root), diagram=f"diagrams/{fig}.yaml", out=str(out))
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)


def _npz(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "__info__"}
        info = json.loads(str(z["__info__"]))
    return arrays, info


def compare(old_dir: Path, new_dir: Path) -> list[str]:
    """The differences between two output folders of one figure (empty: identical)."""
    problems = []
    old, _ = _npz(old_dir / "results.npz")
    new, info = _npz(new_dir / "results.npz")
    aliases = info.get("aliases", {})
    renamed = {}
    for key, a in old.items():
        nkey = aliases.get(key, key)
        if nkey != key:
            renamed[key] = nkey
        b = new.get(nkey)
        if b is None:
            problems.append(f"{key} missing")
        elif a.dtype != b.dtype or a.shape != b.shape or a.tobytes() != b.tobytes():
            problems.append(f"{key} differs")
    extra = set(new) - {aliases.get(k, k) for k in old}
    problems += [f"{k} is new" for k in sorted(extra)]
    mo, mn = (d / "metrics.json" for d in (old_dir, new_dir))
    if mo.is_file() != mn.is_file():
        problems.append("metrics.json present in one checkout only")
    elif mo.is_file() and mo.read_bytes() != mn.read_bytes():
        same = json.loads(mo.read_text()) == json.loads(mn.read_text())
        problems.append("metrics.json bytes differ" + (" (same content)" if same else " (content differs)"))
    compare.renamed = renamed
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path, nargs="?", default=Path(__file__).resolve().parents[1])
    ap.add_argument("--figs", nargs="+", default=list(FIGS))
    args = ap.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for fig in args.figs:
            dirs = []
            for tag, root in (("old", args.old.resolve()), ("new", args.new.resolve())):
                out = Path(tmp) / tag / fig
                run_fig(root, fig, out)
                dirs.append(out)
            problems = compare(*dirs)
            n = len(np.load(dirs[0] / "results.npz").files) - 1
            names = ", ".join(f"{a} -> {b}" for a, b in compare.renamed.items())
            status = "identical" if not problems else "DIFFERENT: " + "; ".join(problems)
            print(
                f"{fig}: {status} ({n} arrays bit for bit, metrics.json byte for byte"
                + (f"; renamed {names}" if names else "")
                + ")"
            )
            bad += bool(problems)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
