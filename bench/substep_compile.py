"""What the substeps cost to compile: a chain of N generic blocks under numba, rk4 against dopri5.

    python bench/substep_compile.py                 # N = 10, 31, 61
    python bench/substep_compile.py --sizes 10,31

``runner.testing.chain_diagram`` (rings of sum, integrator and gain), the generated loop
(``BLOCKRUN_LOOP=generated``), each case in a fresh interpreter with an empty cache folder: CPU
seconds of load + compile + a run of zero steps, and the generated module's lines. A dopri5 loop
holds its seven stages and the substeps' evaluation points (the tape refuses substeps), so it is
larger than the rk4 loop; the question is whether it grows faster than the blocks.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
import blocks  # noqa: F401
from runner.api import load
from runner.backends import compile_with
from runner.testing import chain_diagram
d = chain_diagram({n})
d["sim"]["solver"] = {solver!r}
system = load(d)
t0 = time.process_time()
comp = compile_with(system, "numba")
print(json.dumps({{"cpu": time.process_time() - t0, "lines": comp.source.count("\\n")}}))
"""


def one(n: int, solver: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, BLOCKRUN_CACHE_DIR=cache, BLOCKRUN_LOOP="generated")
        out = subprocess.run(
            [sys.executable, "-c", CHILD.format(root=str(ROOT), n=n, solver=solver)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,31,61")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"  {'N':>5s} {'rk4 CPU s':>10s} {'lines':>6s} {'dopri5 CPU s':>13s} {'lines':>6s} {'ratio':>6s}")
    for n in (int(v) for v in args.sizes.split(",")):
        a, b = one(n, "rk4"), one(n, "dopri5")
        print(
            f"  {n:5d} {a['cpu']:10.1f} {a['lines']:6d} {b['cpu']:13.1f} {b['lines']:6d} {b['cpu'] / a['cpu']:6.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
