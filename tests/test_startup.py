"""Start-up: what a run imports before its first step, and the shortcuts of a cached numba load.

Behaviour, not timing (bench/startup.py measures the time): each check runs in a fresh
interpreter and looks at ``sys.modules``. A heavy module imported again at start-up (rerun,
matplotlib, scipy.signal, dask, ...) fails here, with its name.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIG9 = str(ROOT / "diagrams" / "fig9.yaml")

HEAVY = (
    "rerun",
    "matplotlib",
    "scipy.signal",
    "scipy.stats",
    "scipy.optimize",
    "scipy.linalg",
    "scipy.sparse",
    "dask",
    "distributed",
    "networkx",
    "control",
    "pyarrow",
    "PIL",
)
"""Modules none of which a cached run of fig9 needs before its first step."""


def modules_after(code: str, env: dict | None = None) -> dict:
    """Run ``code`` in a fresh interpreter; it prints a JSON object (``mods``: sys.modules)."""
    full = "import json, sys\n" + textwrap.dedent(code)
    p = subprocess.run(
        [sys.executable, "-c", full],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env=dict(os.environ, **(env or {})),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


LIGHT = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
"""Extension modules loaded alone, without their package (runner.backends.blas)."""


def heavy_in(mods) -> list[str]:
    return sorted(
        m for m in mods if m not in LIGHT and (m in HEAVY or any(m.startswith(h + ".") for h in HEAVY))
    )


def test_importing_the_cli_imports_nothing_heavy():
    """The console script's start-up runs inside ``entry()`` (with the GC paused), so importing
    :mod:`runner.cli` itself must not pull in numpy, pydantic or yaml."""
    out = modules_after("import runner.cli\nprint(json.dumps({'mods': sorted(sys.modules)}))")
    assert [m for m in ("numpy", "pydantic", "yaml", "numba") if m in out["mods"]] == []


def test_a_run_up_to_its_first_step_imports_nothing_heavy(tmp_path):
    """``import runner.cli, runner.engine``, the block libraries, loading and validating fig9,
    the command line of a run and compiling its loop (Python backend). The first process orders
    the structure with networkx and caches the order (runner.graph); the second, the start-up
    of every later run, loads it and imports nothing heavy."""
    code = f"""
        import runner.cli, runner.engine
        from runner.block import load_plugins
        from runner.diagram import load
        from runner.backends import compile_with
        ap = runner.cli.build_parser(only="run")
        args = ap.parse_args(["run", {FIG9!r}, "--t-end", "0.5", "--no-plots"])
        load_plugins()
        system = load(args.diagram, t_end=args.t_end)
        comp = compile_with(system, "python")
        print(json.dumps({{"mods": sorted(sys.modules)}}))
        """
    env = {"BLOCKRUN_CACHE_DIR": str(tmp_path / "cache")}
    first = modules_after(code, env)
    assert "networkx" in first["mods"]  # a structure met for the first time: networkx orders it
    assert len(list((tmp_path / "cache" / "order").glob("*.json"))) == 1  # fig9 is one group
    out = modules_after(code, env)
    assert heavy_in(out["mods"]) == []
    # a run builds only its own parser: the other commands' modules stay out
    assert [
        m for m in ("runner.draw", "runner.study", "runner.linearize", "runner.view") if m in out["mods"]
    ] == []


def test_the_recorder_of_a_run_imports_rerun_only_once_the_loop_runs(tmp_path):
    out = modules_after(f"""
        from runner.diagram import load
        from runner.recording import make_recorder
        system = load({FIG9!r}, t_end=0.5)
        rec = make_recorder(system, {str(tmp_path)!r}, background=True)
        before = "rerun" in sys.modules
        rec2 = make_recorder(system, {str(tmp_path / "b")!r})
        print(json.dumps({{"mods": [], "before": before, "after": "rerun" in sys.modules}}))
        """)
    assert out["before"] is False  # the CLI's recorder: rerun comes with begin(), beside the loop
    assert out["after"] is True  # the default recorder imports it when made, as it always did


def test_a_cached_numba_load_imports_nothing_heavy():
    """fig9 under numba, twice (the second process loads the loop from numba's cache): neither
    scipy.linalg (numba's BLAS comes from runner.backends.blas) nor numba's registries (only
    numba's compiler imports numba.np.polynomial; the cached load skips it)."""
    code = f"""
        from runner.diagram import load
        from runner.backends import compile_with
        from runner.engine import run
        comp = compile_with(load({FIG9!r}, t_end=0.05), "numba")
        res = run(comp)
        print(json.dumps({{"mods": sorted(sys.modules), "hit": comp.cache_hit, "status": res.status}}))
        """
    modules_after(code)  # compiles fig9 if the cache is cold
    out = modules_after(code)
    assert out["hit"] is True and out["status"] == "ok"
    assert heavy_in(out["mods"]) == []
    assert "scipy.linalg.cython_blas" in out["mods"]  # the Kalman filter's matrix products ran
    assert "numba.np.polynomial.polynomial_functions" not in out["mods"]


def test_blas_preload_then_scipy_linalg_as_usual():
    out = modules_after("""
        from runner.backends.blas import preload
        ok = preload()
        before = "scipy.linalg" in sys.modules
        import numpy as np
        import scipy.linalg
        from scipy.linalg import cython_lapack
        same = (scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]
                and scipy.linalg.cython_lapack is cython_lapack)
        inv = scipy.linalg.inv(np.array([[2.0, 1.0], [1.0, 3.0]])).tolist()
        print(json.dumps({"mods": [], "ok": ok, "before": before, "same": same, "inv": inv,
                          "capi": len(scipy.linalg.cython_blas.__pyx_capi__)}))
        """)
    assert out["ok"] is True and out["before"] is False and out["same"] is True
    assert sum(out["inv"], []) == pytest.approx([0.6, -0.2, -0.2, 0.4], abs=1e-15)  # [[3, -1], [-1, 2]] / 5
    assert out["capi"] > 100  # the real module: every BLAS routine's C pointer


def test_a_cache_marker_without_numba_cache_files_compiles(tmp_path):
    """The light load only shortcuts a hit: with numba's own cache files gone (the .ok marker
    left), the loop compiles the usual way and runs right."""
    d = {
        "name": "tinyosc",
        "sim": {"t_end": 1.0, "dt": 1e-3},
        "blocks": {"v": {"type": "integrator"}, "x": {"type": "integrator", "params": {"x0": 1.0}}},
        "connections": [{"from": "v.y", "to": "x.u"}, {"from": "x.y", "to": "v.u"}],
    }
    code = f"""
        from runner.api import load
        from runner.backends import compile_with
        from runner.engine import run
        comp = compile_with(load({d!r}), "numba")
        print(json.dumps({{"mods": [], "hit": comp.cache_hit, "x": float(run(comp)["x.y"][-1, 0])}}))
        """
    env = {"BLOCKRUN_CACHE_DIR": str(tmp_path)}
    first = modules_after(code, env)
    assert first["hit"] is False
    numba_files = list(tmp_path.rglob("*.nbi")) + list(tmp_path.rglob("*.nbc"))
    assert numba_files and list(tmp_path.glob("*.ok"))
    for f in numba_files:
        f.unlink()
    again = modules_after(code, env)
    assert again["hit"] is True  # the marker says so; numba's cache has nothing: it compiles
    # x'' = x, x(0) = 1, x'(0) = 0: cosh(1), to RK4's accuracy at 1 ms
    assert again["x"] == pytest.approx(1.5430806348152437, rel=1e-9) and again["x"] == first["x"]
