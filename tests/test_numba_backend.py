"""The numba backend gives the Python backend's numbers, and falls back cleanly where it cannot compile.

The Python backend is the reference (its blocks are checked against analytic solutions, scipy and
Lyapunov equations elsewhere); here every shipped diagram, a 19-block generic diagram, a multirate
diagram and batches run under both backends and must agree on every recorded signal to 1e-9
relative to the signal's largest magnitude. The same floating-point operations run in the same
order in both, so most signals agree exactly; the measured worst case is printed (``pytest -s``).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from runner import ops
from runner.api import simulate
from runner.backends import BackendError, compile_with
from runner.block import Block, BlockParams, Port, param, register
from runner.diagram import load
from runner.engine import run

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(ROOT.glob("diagrams/*.yaml")) + sorted(ROOT.glob("diagrams/paper/*.yaml"))
REL = 1e-9


def worst_difference(a, b) -> tuple[float, str]:
    """Largest max|a - b| / max|a| over the signals (the same names and shapes in both)."""
    assert a.status == b.status, (a.message, b.message)
    assert sorted(a.signals) == sorted(b.signals)
    worst, where = 0.0, ""
    for name, x in a.signals.items():
        y = b.signals[name]
        assert x.shape == y.shape, name
        fin = np.isfinite(x)
        np.testing.assert_array_equal(fin, np.isfinite(y), err_msg=name)
        scale = float(np.max(np.abs(x[fin]), initial=0.0))
        diff = float(np.max(np.abs(x[fin] - y[fin]), initial=0.0))
        rel = diff / scale if scale > 0 else (0.0 if diff == 0 else math.inf)
        if rel >= worst:
            worst, where = rel, name
    return worst, where


def both(diagram, **kw):
    py = simulate(diagram, backend="python", **kw)
    nb = simulate(diagram, backend="numba", **kw)
    return py, nb


def check(diagram, label, **kw):
    py, nb = both(diagram, **kw)
    worst, where = worst_difference(py, nb)
    print(f"\n{label}: worst relative difference {worst:.3g} ({where}), {len(py.signals)} signals")
    assert worst <= REL, f"{label}: {where} differs by {worst:.3g} relative"
    return py, nb


# -- the ops twins ----------------------------------------------------------------------------------

SPECIAL = [-2.5, -1.0, -1e-300, -0.0, 0.0, 1e-300, 0.3, 1.0, 7.5, math.inf, -math.inf, math.nan]


def test_ops_twins_agree_with_the_python_ops_on_floats():
    """Every ops function compiled by numba gives the float branch's value, NaN and inf included."""
    import numba

    import runner.backends.numba_ops  # noqa: F401

    cases = {
        "sqrt": lambda a, b: ops.sqrt(a),
        "abs": lambda a, b: ops.abs(a),
        "sign": lambda a, b: ops.sign(a),
        "clip": lambda a, b: ops.clip(a, -1.0, 1.0),
        "minimum": lambda a, b: ops.minimum(a, b),
        "maximum": lambda a, b: ops.maximum(a, b),
        "where": lambda a, b: ops.where(a > b, a, b),
        "sin": lambda a, b: ops.sin(a),
        "cos": lambda a, b: ops.cos(a),
        "exp": lambda a, b: ops.exp(a),
        "tanh": lambda a, b: ops.tanh(a),
        "power": lambda a, b: ops.power(a, 0.75),
        "isfinite": lambda a, b: ops.isfinite(a),
    }
    for name, fn in cases.items():
        jitted = numba.njit(fn)
        for a in SPECIAL:
            for b in (0.3, -2.0, math.nan):
                if name in ("sin", "cos") and math.isinf(a):
                    continue  # math.sin(inf) raises in Python; numpy gives NaN (and so does numba)
                want, got = fn(a, b), jitted(a, b)
                assert (math.isnan(want) and math.isnan(got)) or want == got, (name, a, b, want, got)


def test_tuple_ops_agree_with_the_python_ops():
    import numba

    import runner.backends.numba_ops  # noqa: F401

    A = ((0.0, 1.0), (-1.0, -math.sqrt(2.0)))
    x = (0.3, -0.7)
    cases = [
        (lambda: ops.linear_map(A, x, (0.0, 1.0), 2.0, 4.0)),
        (lambda: ops.dot((1.0, 0.0, 2.5), (0.2, 5.0, -1.0))),
        (lambda: ops.unstack(np.arange(3.0), (0, 1, 2))),
    ]
    for fn in cases:
        assert numba.njit(fn)() == fn()
    np.testing.assert_array_equal(numba.njit(lambda: ops.stack((0.5, 2.0)))(), ops.stack((0.5, 2.0)))


# -- diagrams -------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT / "diagrams")))
def test_every_shipped_diagram_agrees_under_both_backends(path):
    check(path, str(path.relative_to(ROOT)), t_end=2.0)


def generic_diagram():
    """19 generic blocks: sources, arithmetic, a mux/demux, linear systems, sample-and-hold, a delay."""
    blocks = {
        "clk": {"type": "clock"},
        "sq": {"type": "step", "params": {"t0": 0.3, "before": -1.0, "after": 2.0}},
        "sn": {"type": "sine", "params": {"amplitude": 0.7, "frequency_hz": 1.7, "phase": 0.2}},
        "c": {"type": "constant", "params": {"value": 0.25}},
        "sum": {"type": "sum", "params": {"signs": "+-+"}},
        "prod": {"type": "product"},
        "g": {"type": "gain", "params": {"k": -3.0}},
        "sat": {"type": "saturation", "params": {"lower": -0.5, "upper": 0.8}},
        "int": {"type": "integrator", "params": {"x0": 0.1}},
        "mux": {"type": "mux", "params": {"n": 2}},
        "ss": {
            "type": "state_space",
            "params": {
                "A": [[0, 1], [-4, -0.4]],
                "B": [[0, 0], [1, 0.5]],
                "C": [[1, 0], [0, 1]],
                "D": [[0, 0], [0.1, 0]],
            },
        },
        "dmx": {"type": "demux", "params": {"n": 2}},
        "tf": {"type": "transfer_function", "params": {"num": [2.0, 1.0], "den": [1.0, 3.0, 2.0]}},
        "gain_tf": {"type": "transfer_function", "params": {"num": [3.0], "den": [2.0]}},
        "zoh": {"type": "zero_order_hold", "params": {"sample_time": 0.01}},
        "dly": {"type": "unit_delay", "params": {"sample_time": 0.005, "x0": 0.2}},
        "lp": {"type": "low_pass", "params": {"K": 2.0, "tau": 0.05}},
        "bw": {"type": "butterworth", "params": {"order": 3, "wc": 6.0}},
        "fb": {"type": "gain", "params": {"k": 0.5}},
    }
    conns = [
        ("sn.y", "sum.u1"),
        ("sq.y", "sum.u2"),
        ("fb.y", "sum.u3"),
        ("sum.y", "prod.u1"),
        ("c.y", "prod.u2"),
        ("prod.y", "g.u"),
        ("g.y", "sat.u"),
        ("sat.y", "int.u"),
        ("int.y", "mux.u1"),
        ("clk.t", "mux.u2"),
        ("mux.y", "ss.u"),
        ("ss.y", "dmx.u"),
        ("dmx.y1", "tf.u"),
        ("ss.y2", "gain_tf.u"),
        ("tf.y", "zoh.u"),
        ("zoh.y", "dly.u"),
        ("dly.y", "lp.u"),
        ("lp.y_dot", "bw.u"),
        ("bw.y", "fb.u"),
    ]
    assert len(blocks) == 19
    return {
        "name": "generic19",
        "sim": {"t_end": 3.0, "dt": 1e-3, "solver": "rk4"},
        "blocks": blocks,
        "connections": [{"from": a, "to": b} for a, b in conns],
    }


def test_a_19_block_generic_diagram_agrees():
    py, _ = check(generic_diagram(), "generic19")
    assert np.ptp(py["bw.y"]) > 1e-3  # the chain carries a signal all the way round


def test_a_multirate_diagram_agrees():
    """Blocks held at 1, 5, 10 and 50 steps, noise every step, RK4 between: fig9's filter and more."""
    d = generic_diagram()
    d["name"] = "multirate"
    d["sim"] = {"t_end": 2.0, "dt": 2e-4, "solver": "heun", "seed": 4}
    d["blocks"]["acc"] = {"type": "accelerometer", "params": {"std": 0.2}}
    d["blocks"]["pot"] = {"type": "potentiometer", "params": {"std": 0.01}}
    d["blocks"]["kf"] = {"type": "kalman_filter", "params": {"sample_time": 1e-3}}
    d["blocks"]["zoh"]["params"]["sample_time"] = 0.002
    d["blocks"]["dly"]["params"]["sample_time"] = 0.01
    d["connections"] += [
        {"from": "lp.y", "to": "acc.a"},
        {"from": "acc.m", "to": "kf.m1"},
        {"from": "sat.y", "to": "kf.m2"},
        {"from": "int.y", "to": "pot.d"},
        {"from": "pot.m", "to": "kf.m3"},
    ]
    py, _ = check(d, "multirate")
    assert np.ptp(py["kf.zs"]) > 0


def test_a_batch_and_a_structural_sweep_agree():
    d = generic_diagram()
    d["sweep"] = {
        "mode": "grid",
        "params": {"g.k": [-3.0, -1.0, 2.0], "bw.order": [2, 3]},
    }  # order: structural
    py, nb = check(d, "batch of 6 in 2 structural groups")
    assert py.batch == 6 and py.meta.get("structural_groups") == nb.meta.get("structural_groups")


def test_same_seed_gives_the_same_noise_under_either_backend():
    d = {
        "name": "noise",
        "sim": {"t_end": 0.5, "dt": 1e-3, "seed": 9},
        "blocks": {
            "c": {"type": "constant"},
            "a": {"type": "accelerometer", "params": {"std": 1.0}},
            "road": {"type": "iso8608_road"},
        },
        "connections": [{"from": "c.y", "to": "a.a"}],
        "sweep": {"params": {"a.bias": [0.0, 1.0]}},
    }
    py, nb = both(d)
    np.testing.assert_array_equal(py["a.m"], nb["a.m"])
    np.testing.assert_array_equal(py["road.zr"], nb["road.zr"])


def test_divergence_is_reported_with_the_block_and_the_kept_rows():
    d = {
        "name": "blowup",
        "sim": {"t_end": 5.0, "dt": 1e-2},
        "blocks": {
            "x": {"type": "integrator", "params": {"x0": 1.0}},
            "k": {"type": "gain", "params": {"k": 200.0}},
        },
        "connections": [{"from": "x.y", "to": "k.u"}, {"from": "k.y", "to": "x.u"}],
    }
    py, nb = both(d)
    assert nb.status == "diverged" and py.status == "diverged"
    assert "x" in (nb.stop_block or "") or "k" in (nb.stop_block or "")
    rows = min(len(py.t), len(nb.t))
    assert rows > 10 and np.all(np.isfinite(nb["x.y"][: len(nb.t)]))


# -- what cannot compile ----------------------------------------------------------------------------


@register("_test_python_only")
class PythonOnly(Block):
    """y = u, through a flag kept on the instance: a Python-only construct in the loop."""

    class Params(BlockParams):
        k: float = param(2.0, "-", "gain")

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def configure(self, params):
        self._twice = True

    def output(self, t, x, u, p):
        return (p.k * u[0] if self._twice else u[0],)


PYTHON_ONLY = {
    "name": "py_only",
    "sim": {"t_end": 0.1, "dt": 1e-3},
    "blocks": {"s": {"type": "sine"}, "odd": {"type": "_test_python_only"}},
    "connections": [{"from": "s.y", "to": "odd.u"}],
}


def test_auto_falls_back_to_python_naming_the_block_and_the_reason():
    said = []
    comp = compile_with(load(PYTHON_ONLY), "auto", say=said.append)
    assert len(said) == 1
    assert re.search(r"block odd \(_test_python_only\): its output cannot be compiled: .*_twice", said[0]), (
        said
    )
    assert "running the Python backend" in said[0]
    res = run(comp)
    np.testing.assert_allclose(res["odd.y"][:, 0], 2.0 * np.sin(2 * np.pi * res.t), atol=1e-12)


def test_numba_asked_for_refuses_a_block_it_cannot_compile():
    with pytest.raises(BackendError, match="block odd"):
        compile_with(load(PYTHON_ONLY), "numba")


def test_the_cache_is_hit_the_second_time_and_keyed_by_structure(tmp_path, monkeypatch):
    from runner.backends.numba_backend import compile_numba

    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    d = {
        "name": "tiny",
        "sim": {"t_end": 0.1, "dt": 1e-3},
        "blocks": {"s": {"type": "sine"}, "g": {"type": "gain", "params": {"k": 3.0}}},
        "connections": [{"from": "s.y", "to": "g.u"}],
    }
    first = compile_numba(load(d))
    assert not first.cache_hit and first.path.parent == tmp_path
    d["blocks"]["g"]["params"]["k"] = 5.0  # numbers are data: the same compiled loop
    again = compile_numba(load(d))
    assert again.cache_hit and again.path == first.path
    d["sim"]["dt"] = 2e-3  # the step is data too (tests/test_cache_key.py): the same loop
    other = compile_numba(load(d))
    assert other.cache_hit and other.path == first.path
    assert run(again)["g.y"][-1, 0] == pytest.approx(5.0 * math.sin(2 * math.pi * 0.1), abs=1e-12)
    assert run(other)["g.y"][-1, 0] == pytest.approx(5.0 * math.sin(2 * math.pi * 0.1), abs=1e-12)
    assert run(other)["g.y"].shape[0] == 51  # 0.1 s at 2 ms


def test_the_readme_block_compiles_unchanged(tmp_path, monkeypatch):
    """The README's example, saved as a user's module (as ``--blocks`` imports it), compiles as it is."""
    import importlib

    readme = (ROOT / "README.md").read_text()
    src = next(s for s in re.findall(r"```python\n(.*?)```", readme, flags=re.S) if "@register" in s)
    src = src.replace('@register("spring_damper")', '@register("_readme_spring_damper")')
    (tmp_path / "readme_blocks.py").write_text(src)
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module("readme_blocks")
    d = {
        "name": "readme_block",
        "sim": {"t_end": 0.5, "dt": 1e-3},
        "blocks": {
            "a": {"type": "sine"},
            "b": {"type": "sine", "params": {"phase": 1.0}},
            "sd": {"type": "_readme_spring_damper"},
        },
        "connections": [
            {"from": "a.y", "to": "sd.x1"},
            {"from": "b.y", "to": "sd.x2"},
            {"from": "a.y", "to": "sd.v1"},
            {"from": "b.y", "to": "sd.v2"},
        ],
    }
    said = []
    comp = compile_with(load(d), "auto", say=said.append)
    assert said == [] and getattr(comp, "backend", "python") == "numba"
    check(d, "README block")


def test_the_command_line_and_the_diagram_choose_the_backend(tmp_path, capsys):
    import yaml

    from runner.cli import main

    d = {
        "name": "cli_numba",
        "sim": {"t_end": 0.2, "dt": 1e-3, "backend": "numba"},
        "blocks": {"s": {"type": "sine"}, "g": {"type": "gain", "params": {"k": 2.0}}},
        "connections": [{"from": "s.y", "to": "g.u"}],
    }
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(d))
    args = [str(path), "--no-rerun", "--no-plots", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    assert "backend numba: compiled in" in capsys.readouterr().out
    assert main(args + ["--backend", "python"]) == 0
    assert "backend numba" not in capsys.readouterr().out
    d["sim"]["backend"] = "fast"
    path.write_text(yaml.safe_dump(d))
    assert main(args) == 2
    assert "sim.backend" in capsys.readouterr().err


def test_ctrl_c_between_chunks_keeps_the_rows_so_far(monkeypatch):
    """Ctrl-C reaches Python between compiled chunks: the run ends 'interrupted' with its rows."""
    from runner.backends import numba_backend

    d = {
        "name": "long",
        "sim": {"t_end": 20.0, "dt": 1e-3},
        "blocks": {"s": {"type": "sine"}, "i": {"type": "integrator"}},
        "connections": [{"from": "s.y", "to": "i.u"}],
    }
    comp = compile_with(load(d), "numba")
    calls = []
    real = numba_backend._call

    def interrupted_third(*args):
        calls.append(args[1])
        if len(calls) == 3:
            raise KeyboardInterrupt  # what Python raises once the chunk returns, after a Ctrl-C
        return real(*args)

    monkeypatch.setattr(numba_backend, "_call", interrupted_third)
    res = run(comp)
    assert res.status == "interrupted" and "interrupted at t =" in res.message
    kept = len(res.t)
    assert 0 < kept == calls[2] and kept < 20001  # the rows of the two chunks that finished
    np.testing.assert_allclose(res["i.y"][:, 0], (1 - np.cos(2 * np.pi * res.t)) / (2 * np.pi), atol=1e-9)


# -- threads ----------------------------------------------------------------------------------------


def noisy_batch(n_seeds: int, orders=(3,)) -> dict:
    """The multirate diagram (noise every step, a Kalman filter's matrix states) swept over seeds."""
    d = generic_diagram()
    d["name"] = "threads"
    d["sim"] = {"t_end": 1.0, "dt": 2e-4, "solver": "rk4"}
    d["blocks"]["acc"] = {"type": "accelerometer", "params": {"std": 0.2}}
    d["blocks"]["pot"] = {"type": "potentiometer", "params": {"std": 0.01}}
    d["blocks"]["kf"] = {"type": "kalman_filter", "params": {"sample_time": 1e-3}}
    d["blocks"]["zoh"]["params"]["sample_time"] = 0.002
    d["connections"] += [
        {"from": "lp.y", "to": "acc.a"},
        {"from": "acc.m", "to": "kf.m1"},
        {"from": "sat.y", "to": "kf.m2"},
        {"from": "int.y", "to": "pot.d"},
        {"from": "pot.m", "to": "kf.m3"},
    ]
    d["sweep"] = {
        "mode": "grid",
        "params": {"sim.seed": list(range(1, n_seeds + 1)), "bw.order": list(orders)},
    }
    return d


def spy_on_slices(comp) -> list[tuple[int, int]]:
    """Wrap the compiled loop to note (thread id, scenarios) of every call; returns the list."""
    import threading

    calls, real = [], comp.chunk_fn

    def spy(k0, k1, n, XS, *rest):
        calls.append((threading.get_ident(), XS.shape[0]))
        return real(k0, k1, n, XS, *rest)

    comp.chunk_fn = spy
    return calls


def assert_same_bits(a, b) -> None:
    assert a.status == b.status == "ok" and sorted(a.signals) == sorted(b.signals)
    for name in a.signals:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_two_threads_give_the_same_bits_as_one_on_a_noisy_batch():
    """Every signal of a 7-scenario noisy batch, split 4 + 3, is the one-thread batch bit for bit.

    Also with a recorder, when the chunk runs in the run's worker thread and starts its own.
    """
    from runner.recording.writer import NullRecorder

    system = load(noisy_batch(7))
    one = run(compile_with(system, "numba", threads=1))
    assert not np.array_equal(one["acc.m"][:, 0], one["acc.m"][:, 1])  # the seeds' noise differs
    for recorder in (None, NullRecorder()):
        comp = compile_with(system, "numba", threads=2)
        assert comp.threads == 2
        calls = spy_on_slices(comp)
        assert_same_bits(one, run(comp, recorder=recorder))
        assert len({tid for tid, _ in calls}) >= 2 and sorted({b for _, b in calls}) == [3, 4]
    assert len(compile_with(system, "numba", threads=2).chunk_fn.signatures) == 1  # one compiled loop


def test_threads_on_a_structural_sweep_and_the_summary_says_so(tmp_path, capsys):
    import yaml

    from runner.cli import main

    d = noisy_batch(3, orders=(2, 3))  # two structural groups of three scenarios
    one = simulate(d, backend="numba")
    assert_same_bits(one, simulate(d, backend="numba", threads=2))
    path = tmp_path / "d.yaml"
    d["sim"]["threads"] = 2
    path.write_text(yaml.safe_dump(d, sort_keys=False))  # the blocks in order: the same loops, cached
    args = [str(path), "--no-rerun", "--no-plots", "--out", str(tmp_path / "out"), "--backend", "numba"]
    assert main(args) == 0
    assert "; 2 threads" in capsys.readouterr().out
    assert main(args + ["--threads", "1"]) == 0  # the command line overrides sim.threads
    assert "; 2 threads" not in capsys.readouterr().out


def test_threads_are_capped_and_ignored_where_they_cannot_help(monkeypatch):
    from runner.backends import numba_backend

    monkeypatch.setattr(numba_backend, "thread_limit", lambda: 2)
    said = []
    comp = compile_with(load(noisy_batch(3)), "numba", threads=5, say=said.append)
    assert comp.threads == 2 and said == [
        "note: threads 5 is more than the 2 this process may use (numba's NUMBA_NUM_THREADS); running 2"
    ]
    said.clear()
    compile_with(load(PYTHON_ONLY), "python", threads=2, say=said.append)
    assert said == ["note: threads 2 not used: the Python backend runs on one thread"]
    said.clear()
    single = {k: v for k, v in noisy_batch(1).items() if k != "sweep"}
    assert compile_with(load(single), "numba", threads=2, say=said.append).threads == 1
    assert said == []  # a single scenario runs on one thread, silently (a study's re-runs)
    said.clear()
    compile_with(load(PYTHON_ONLY), "auto", threads=2, say=said.append)  # falls back: two notes
    assert len(said) == 2 and "block odd" in said[0] and said[1].endswith("runs on one thread")


# -- parameters that are arrays: a sweep over any number stays compiled ------------------------

KALMAN_SWEEP = {
    "name": "kalman_sweep",
    "sim": {"t_end": 0.05, "dt": 5e-4, "solver": "rk4", "seed": 3},
    "blocks": {
        "s1": {"type": "sine", "params": {"amplitude": 2.0, "frequency_hz": 3.0}},
        "s2": {"type": "sine", "params": {"amplitude": 5.0, "frequency_hz": 11.0}},
        "s3": {"type": "sine", "params": {"amplitude": 0.01, "frequency_hz": 2.0}},
        "acc_s": {"type": "accelerometer", "params": {"std": 0.05}},
        "acc_us": {"type": "accelerometer", "params": {"std": 0.05}},
        "kf": {"type": "kalman_filter", "params": {"sample_time": 0.001}},
        "tf": {"type": "transfer_function", "params": {"num": [1.0], "den": [0.5, 1.0]}},
    },
    "connections": [
        {"from": "s1.y", "to": "acc_s.a"},
        {"from": "s2.y", "to": "acc_us.a"},
        {"from": "acc_s.m", "to": "kf.m1"},
        {"from": "acc_us.m", "to": "kf.m2"},
        {"from": "s3.y", "to": "kf.m3"},
        {"from": "kf.zs", "to": "tf.u"},
    ],
}
SIGMAS = [0.05, 0.1, 0.2]  # kf.sigma_pseudo: the filter's prepared matrix R differs per variant


def _sweep(threads: int | None = None):
    d = {**KALMAN_SWEEP, "sweep": {"params": {"kf.sigma_pseudo": SIGMAS}}}
    said: list[str] = []
    comp = compile_with(load(d), "numba", say=said.append, threads=threads)
    return comp, run(comp), said


def test_a_sweep_over_matrix_parameters_stays_compiled_and_equals_every_single_run(tmp_path, monkeypatch):
    """Tune's case (issue 18): varying ``kf.sigma_pseudo`` makes the prepared ``R`` differ per
    variant. The batch runs compiled, and each column is bit for bit that variant's own single run
    under numba and under Python, on 1 thread and on 2."""
    monkeypatch.setenv("BLOCKRUN_CACHE_DIR", str(tmp_path))
    comp, batch, said = _sweep()
    assert comp.backend == "numba" and said == []
    assert batch.meta["backend"] == "numba"
    _, on_two, _ = _sweep(threads=2)
    assert on_two.meta["backend"] == "numba"
    assert comp.system.n_groups == 1  # one loop for the batch: R is data
    for j, sigma in enumerate(SIGMAS):
        sets = {"kf.sigma_pseudo": sigma}
        alone_nb = simulate(KALMAN_SWEEP, sets=sets, backend="numba")
        alone_py = simulate(KALMAN_SWEEP, sets=sets, backend="python")
        assert alone_nb.meta["backend"] == "numba"
        for name, x in alone_py.signals.items():
            col = x[:, 0]
            np.testing.assert_array_equal(alone_nb[name][:, 0], col, err_msg=f"{name}, variant {j}")
            np.testing.assert_array_equal(batch[name][:, j], col, err_msg=f"{name}, variant {j}")
            np.testing.assert_array_equal(on_two[name][:, j], col, err_msg=f"{name}, variant {j}, 2 threads")
    # the variants do differ (else the test would prove nothing)
    assert not np.array_equal(batch["kf.zus"][:, 0], batch["kf.zus"][:, 2])
    assert not np.array_equal(batch["tf.y"][:, 0], batch["tf.y"][:, 1])


def test_parameters_of_another_shape_per_variant_are_refused_naming_the_parameter():
    from runner.backends.numba_params import NotCompilable, block_params_data

    class B:
        type_name = "demo"

    with pytest.raises(NotCompilable, match=r"parameter 'M' has shape \(2,\) in one variant and \(3,\)"):
        block_params_data("b", B(), [{"M": np.zeros(2)}, {"M": np.zeros(3)}])
    with pytest.raises(NotCompilable, match="parameter 'n' differs across the batch"):
        block_params_data("b", B(), [{"n": 1}, {"n": 2}])
    data = block_params_data(
        "b", B(), [{"M": np.eye(2), "t": (1.0, 2.0)}, {"M": 2 * np.eye(2), "t": (3.0, 4.0)}]
    )
    assert [k for k, _, _ in data.source] == ["v", "t"]
    np.testing.assert_array_equal(data.value(0, 1), 2 * np.eye(2))
    assert data.value(1, 1) == (3.0, 4.0)


def test_a_backend_note_prints_once_and_on_a_line_of_its_own(monkeypatch, capsys):
    """A tune compiles one batch per generation: its notes print once, and on a terminal the
    progress bar's line (``\\r`` without a newline) is cleared first instead of glued to."""
    import io
    import sys

    from runner import backends

    monkeypatch.setattr(backends, "_said", set())
    backends._say("note: one")
    backends._say("note: one")
    backends._say("note: two")
    assert capsys.readouterr().err == "note: one\nnote: two\n"

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    term.write("\r  [#####      ] generation 2/9")
    monkeypatch.setattr(sys, "stderr", term)
    backends._say("note: three")
    backends._say("note: three")
    assert term.getvalue().endswith("generation 2/9\r\033[Knote: three\n")
