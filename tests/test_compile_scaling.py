"""The tape loop (runner/backends/numba_tape.py): what a large diagram compiles is its kernels.

Bit for bit the same numbers as the Python backend (the reference) and as the generated numba
loop, in batches and on two threads; one compiled interpreter for every size of a diagram made
of the same block types (the second size is a cache hit: nothing of its own is compiled); a
diagram the tape cannot hold runs the generated loop. Speed is bench/compile_scaling.py's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runner.backends import compile_with, numba_tape
from runner.diagram import load
from runner.engine import run
from runner.testing import chain_diagram

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    folder = tmp_path_factory.mktemp("tape-cache")
    mp.setenv("BLOCKRUN_CACHE_DIR", str(folder))
    yield folder
    mp.undo()


def _same(a, b) -> None:
    assert set(a.signals) == set(b.signals)
    for k in a.signals:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def _run(d, backend, monkeypatch=None, loop=None, threads=None, **load_kw):
    if monkeypatch is not None:
        if loop:
            monkeypatch.setenv("BLOCKRUN_LOOP", loop)
        else:
            monkeypatch.delenv("BLOCKRUN_LOOP", raising=False)
    comp = compile_with(load(d, **load_kw), backend, threads=threads)
    return comp, run(comp)


def test_a_large_chain_runs_on_the_tape_bit_for_bit(cache, monkeypatch):
    d = chain_diagram(151, t_end=0.2)  # 151 blocks, 151 units: above TAPE_ABOVE
    comp, tape = _run(d, "numba", monkeypatch)
    assert comp.loop == "tape"
    _, ref = _run(d, "python", monkeypatch)
    _same(tape, ref)
    assert tape.status == "ok" and np.isfinite(tape["x49.y"]).all()
    # the generated loop of the same diagram: the same numbers (a smaller chain: its compile grows fast)
    small = chain_diagram(31, t_end=0.2)
    c_gen, gen = _run(small, "numba", monkeypatch, loop="generated")
    c_tape, tape_small = _run(small, "numba", monkeypatch, loop="tape")
    assert (c_gen.loop, c_tape.loop) == ("generated", "tape")
    _same(gen, tape_small)


def test_a_batch_on_two_threads_is_each_variants_single_run(cache, monkeypatch):
    d = chain_diagram(31, t_end=0.1)
    d["sweep"] = {"params": {"g3.k": [0.5, 2.0, 7.0], "sim.seed": [1, 2, 3]}, "mode": "zip"}
    comp, batch = _run(d, "numba", monkeypatch, loop="tape", threads=2)
    assert comp.loop == "tape" and comp.threads == 2
    for j, k in enumerate([0.5, 2.0, 7.0]):
        one = chain_diagram(31, t_end=0.1)
        one["blocks"]["g3"]["params"]["k"] = k
        _, alone = _run(one, "python", monkeypatch)
        for name in alone.signals:
            assert np.array_equal(batch[name][:, j], alone[name][:, 0]), (k, name)


def test_one_interpreter_serves_every_size(cache, monkeypatch):
    c10, _ = _run(chain_diagram(10, t_end=0.05), "numba", monkeypatch, loop="tape")
    c301, r301 = _run(chain_diagram(301, t_end=0.05), "numba", monkeypatch, loop="tape")
    assert c301.path == c10.path  # the same module: the interpreter of these four block types
    assert c301.cache_hit  # nothing compiled for the larger diagram
    assert c301.source == c10.source  # its text does not depend on the number of blocks
    _, ref = _run(chain_diagram(301, t_end=0.05), "python", monkeypatch)
    _same(r301, ref)


def test_noise_discrete_blocks_and_a_parameter_the_tape_cannot_hold(cache, monkeypatch):
    # multirate: a sampled controller (discrete states, sample hits); pid_tf: a transfer function
    for name in ("multirate", "pid_tf"):
        path = ROOT / "diagrams" / "examples" / f"{name}.yaml"
        monkeypatch.setattr(numba_tape, "TAPE_ABOVE", 0)  # by size, every diagram would be on the tape
        comp, res = _run(path, "numba", monkeypatch, t_end=0.5)
        _, ref = _run(path, "python", monkeypatch, t_end=0.5)
        _same(res, ref)
        # both hold a matrix as nested tuples (a state-space A), which the tape's arrays cannot
        assert comp.loop == "generated"
    monkeypatch.setenv("BLOCKRUN_LOOP", "tape")
    from runner.backends import BackendError

    with pytest.raises(BackendError, match="constant parameter"):  # forced: says why it cannot
        compile_with(load(ROOT / "diagrams" / "examples" / "pid_tf.yaml", t_end=0.1), "numba")


def test_msd_on_the_tape_against_the_closed_form(cache, monkeypatch):
    # m x'' + c x' + k x = 1 from rest: x(t) = (1 - e^{-z w t}(cos(wd t) + z w / wd sin(wd t))) / k
    _, res = _run(ROOT / "diagrams" / "examples" / "msd.yaml", "numba", monkeypatch, loop="tape")
    t = np.asarray(res.t)
    m, c, k = 2.0, 0.8, 30.0
    w = np.sqrt(k / m)
    z = c / (2 * np.sqrt(k * m))
    wd = w * np.sqrt(1 - z * z)
    x = (1 - np.exp(-z * w * t) * (np.cos(wd * t) + z * w / wd * np.sin(wd * t))) / k
    assert np.max(np.abs(res["x.y"][:, 0] - x)) < 1e-9
