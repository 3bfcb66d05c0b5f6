"""Fuzzing the loader: whatever a diagram holds, `load` returns a System or raises DiagramError.

Three sources of input: dicts shaped like diagrams (real block types, parameter names, ports,
subsystem files, sweeps) with arbitrary values in every slot; the YAML text of valid diagrams
mutated character- and line-wise; and a list of hand-picked hostile documents (deep nesting,
recursive aliases, python tags, non-string keys). Anything else escaping `load` (a KeyError, a
RecursionError, a MemoryError, an OverflowError) would reach the user as a traceback.

Runs derandomized (reproducible, ~10 s). ``BLOCKRUN_FUZZ_EXAMPLES=5000`` explores further with
fresh random draws.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from runner.block import registry
from runner.diagram import System, load
from runner.errors import DiagramError

HERE = Path(__file__).parent / "malformed"
SUB_OK = str(HERE / "sub" / "ctrl.yaml")
SUB_BAD = str(HERE / "sub" / "bad_exposed.yaml")
SUB_LOOP = str(HERE / "sub" / "loop_a.yaml")

_N = int(os.environ.get("BLOCKRUN_FUZZ_EXAMPLES", "0"))


def fuzz(n: int):
    return settings(
        max_examples=_N or n,
        deadline=None,
        derandomize=not _N,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# ---------------------------------------------------------------------------------------------
# What the registry offers (read once; the strategies draw real names most of the time)
# ---------------------------------------------------------------------------------------------

_REG = registry()
TYPES = sorted(_REG)
PARAMS = {t: sorted(cls.Params.model_fields) for t, cls in _REG.items()}
PORTS = sorted(
    {p["name"] for cls in _REG.values() for side in ("inputs", "outputs") for p in cls.describe()[side]}
    | {"u1", "u2", "u3", "y1", "y2", "zz"}
)
BLOCK_NAMES = ["src", "g", "i", "s", "m", "ctrl", "car", "road", "eso", "a_b", "x1"]
ODD_NAMES = ["", "a.b", "1x", "a/b", "with space", "ü"]

# ---------------------------------------------------------------------------------------------
# Values: bounded on purpose. An integer like 1e20 in `mux.n` asks for 1e20 ports; the loader
# should reject that (see the report), but a fuzzer must not take the machine down meanwhile.
# ---------------------------------------------------------------------------------------------

_LETTERS = "abcdefghijklmnopqrstuvwxyzABCXYZ_+-*.:/[]{}#&!|>'\" \n\t"
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-10, 100),
    st.floats(-1e3, 1e3),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-12, 0.001, 0.01]),
    st.text(alphabet=_LETTERS, max_size=8),
    st.sampled_from(
        [
            "+-",
            "+*",
            "C",
            "rk4",
            "euler",
            "rk45",
            "g.y",
            "src.y",
            "i.u",
            "1",
            "1e-3",
            "grid",
            "zip",
            "*",
            "g.*",
            "yes",
            "~",
        ]
    ),
)
values = st.recursive(
    scalars,
    lambda c: (
        st.lists(c, max_size=3) | st.dictionaries(st.text(alphabet=_LETTERS, max_size=5), c, max_size=3)
    ),
    max_leaves=8,
)


@st.composite
def endpoint(draw):
    if draw(st.integers(0, 9)) == 0:
        return draw(values)
    blk = draw(st.sampled_from(BLOCK_NAMES + ODD_NAMES[:2]))
    if draw(st.integers(0, 9)) == 0:  # subsystem-internal or missing port
        return draw(st.sampled_from([blk, f"{blk}.g.y", f"ctrl.{blk}"]))
    return f"{blk}.{draw(st.sampled_from(PORTS))}"


@st.composite
def block_spec(draw):
    t = draw(st.sampled_from(TYPES + ["subsystem", "subsystem", "gian", "eso", ""]))
    spec: dict = {"type": t}
    if draw(st.integers(0, 9)) == 0:
        spec["type"] = draw(values)
    known = PARAMS.get(t, ["g.k", "nosuch.k", "g.kk"])
    names = st.sampled_from(known + ["kk", "seed", "n"]) if known else st.sampled_from(["kk", "n"])
    spec["params"] = draw(st.dictionaries(names, values, max_size=3))
    if t == "subsystem" or draw(st.integers(0, 19)) == 0:
        spec["file"] = draw(st.sampled_from([SUB_OK, SUB_OK, SUB_BAD, SUB_LOOP, "no_such.yaml", ""]) | values)
    if draw(st.integers(0, 19)) == 0:
        spec[draw(st.sampled_from(["junk", "param", "ports"]))] = draw(values)
    if draw(st.integers(0, 19)) == 0:
        spec.pop(draw(st.sampled_from(sorted(spec))))
    return spec


sweep_values = st.one_of(
    st.lists(values, max_size=3),
    st.fixed_dictionaries({"start": values, "stop": values, "num": st.integers(-1, 4)}),
    values,
)


@st.composite
def diagram_dict(draw):
    d: dict = {}
    if draw(st.integers(0, 19)):
        d["name"] = draw(st.sampled_from(["fuzz", "x"]) | values)
    if draw(st.booleans()):
        sim_keys = st.sampled_from(["t_end", "dt", "solver", "seed", "log_every", "tend"])
        d["sim"] = draw(
            st.dictionaries(sim_keys, values, max_size=4)
            | st.fixed_dictionaries(
                {"t_end": st.sampled_from([0.05, 0.1, 1.0]), "dt": st.sampled_from([0.01, 0.001, 0.003])}
            )
        )
    if draw(st.integers(0, 19)):
        names = st.sampled_from(BLOCK_NAMES + ODD_NAMES)
        d["blocks"] = draw(st.dictionaries(names, block_spec(), max_size=5) | values)
    conn = st.fixed_dictionaries({"from": endpoint(), "to": endpoint()}) | st.dictionaries(
        st.sampled_from(["from", "to", "gain"]), endpoint(), max_size=3
    )
    if draw(st.booleans()):
        d["connections"] = draw(st.lists(conn, max_size=6) | values)
    if draw(st.integers(0, 4)) == 0:
        d["sweep"] = {
            "mode": draw(st.sampled_from(["grid", "zip", "product"])),
            "params": draw(
                st.dictionaries(
                    st.sampled_from(["g.k", "src.after", "sim.seed", "gg.k", "g.kk", "ctrl.g.k"]),
                    sweep_values,
                    max_size=3,
                )
            ),
        }
    if draw(st.integers(0, 4)) == 0:
        d["log"] = draw(
            st.lists(st.sampled_from(["g.*", "*", "car.*", "i.y", "ctrl.y"]) | values, max_size=3)
        )
    if draw(st.integers(0, 6)) == 0:
        d["inputs"] = draw(st.dictionaries(st.sampled_from(["u", "v"]), endpoint(), max_size=2))
    if draw(st.integers(0, 6)) == 0:
        d["outputs"] = draw(st.dictionaries(st.sampled_from(["y", "z"]), endpoint(), max_size=2))
    if draw(st.integers(0, 9)) == 0:
        d[draw(st.sampled_from(["conections", "junk", "views", "metrics", "recording"]))] = draw(values)
    return d


# --- mutated YAML text of valid diagrams ------------------------------------------------------

BUILTIN = """\
name: mixed
description: every generic kind of block, a sweep and a log selection
sim: {t_end: 0.05, dt: 0.01, solver: euler, seed: 3, log_every: 1}
blocks:
  src: {type: sine, params: {amplitude: 1.0, frequency_hz: 2.0}}
  stp: {type: step, params: {t0: 0.02, before: 0.0, after: 1.0}}
  s: {type: sum, params: {signs: "+-"}}
  sat: {type: saturation, params: {lower: -0.5, upper: 0.5}}
  m: {type: mux, params: {n: 2}}
  d: {type: demux, params: {n: 2}}
  tf: {type: transfer_function, params: {num: [1.0], den: [0.1, 1.0]}}
  i: {type: integrator, params: {x0: 0.5}}
connections:
  - {from: src.y, to: s.u1}
  - {from: i.y, to: s.u2}
  - {from: s.y, to: sat.u}
  - {from: sat.y, to: m.u1}
  - {from: stp.y, to: m.u2}
  - {from: m.y, to: d.u}
  - {from: d.y1, to: tf.u}
  - {from: d.y2, to: i.u}
sweep:
  mode: grid
  params:
    src.amplitude: [1.0, 2.0]
log: ["i.*", "tf.y", "s.*"]
"""

BASES = [
    (HERE / "valid" / "base.yaml").read_text(),
    (HERE / "valid" / "with_sub.yaml").read_text().replace("../sub/ctrl.yaml", SUB_OK),
    BUILTIN,
]

BASE_DICTS = [yaml.safe_load(t) for t in BASES]


def _paths(node, prefix=()):
    """Every (container path, key) in a nested dict/list document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix, k
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix, i
            yield from _paths(v, prefix + (i,))


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


RENAMES = [
    "sim.seed",
    "g.k",
    "src.after",
    "ctrl.g.k",
    "i.x0",
    "kk",
    "type",
    "file",
    "from",
    "to",
    "params",
    "num",
    "mode",
    "g",
    "src",
    "ctrl",
    "log_every",
    "solver",
]


@st.composite
def mutated_dict(draw):
    """A valid diagram with 0-3 edits: a value replaced, a key dropped, added or renamed."""
    doc = copy.deepcopy(draw(st.sampled_from(BASE_DICTS)))
    for _ in range(draw(st.integers(0, 3))):
        path, key = draw(st.sampled_from(list(_paths(doc))))
        parent = _at(doc, path)
        op = draw(st.sampled_from(["replace", "replace", "delete", "add", "rename"]))
        new = draw(st.one_of(values, endpoint(), block_spec(), st.sampled_from(TYPES)))
        if op == "rename" and isinstance(parent, dict):
            parent[draw(st.sampled_from(RENAMES))] = parent.pop(key)
        elif op == "replace" or op == "rename":
            parent[key] = new
        elif op == "delete":
            del parent[key]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(BLOCK_NAMES + ["kk", "k", "n", "params", "file", "junk"]))] = new
        else:
            parent.insert(key, new)
    return doc


# ---------------------------------------------------------------------------------------------
# The property, with a memory ceiling so a runaway allocation fails the test instead of the box
# ---------------------------------------------------------------------------------------------


@contextlib.contextmanager
def memory_ceiling(extra_bytes: int = 3 << 30):
    try:
        import resource

        status = Path("/proc/self/status").read_text()
        vm = int(re.search(r"VmSize:\s+(\d+) kB", status).group(1)) * 1024
    except (ImportError, OSError, AttributeError):
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = vm + extra_bytes
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def loads_or_rejects(source) -> None:
    """The property: a System, or one DiagramError of one line with exit code 2."""
    try:
        with memory_ceiling():
            system = load(source)
    except DiagramError as e:
        msg = str(e)
        assert msg and "\n" not in msg
        assert e.exit_code == 2
    else:
        assert isinstance(system, System)
        assert system.batch >= 1
        assert all("." not in b or b.split(".")[0] in system.spec.blocks for b in system.blocks)


@fuzz(150)
@given(diagram_dict())
def test_generated_dicts(d):
    loads_or_rejects(d)


@fuzz(150)
@given(mutated_dict())
def test_mutated_dicts(d):
    loads_or_rejects(d)


def test_mutated_dicts_reach_deep():
    """The edit strategy is not all noise: some edited diagrams still load, others fail late
    (in connections, loops, sweeps), so the fuzz reaches past the schema check."""
    seen = {"ok": 0, "late": 0}

    @settings(
        max_examples=100,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(mutated_dict())
    def probe(d):
        try:
            load(d)
            seen["ok"] += 1
        except DiagramError as e:
            if e.path.startswith(("connections", "sweep", "log", "blocks.")):
                seen["late"] += 1

    probe()
    assert seen["ok"] > 0 and seen["late"] > 0, seen


TOKENS = [
    "gain",
    "gian",
    "subsystem",
    "&a",
    "*a",
    "!!python/object/apply:os.system ['true']",
    "!!binary aGk=",
    "~",
    ".nan",
    ".inf",
    "-1",
    "0",
    "[",
    "]",
    "{",
    "}",
    ": ",
    "- ",
    "? ",
    "'",
    '"',
    "\t",
    "%YAML 1.1\n",
    "---\n",
    "...\n",
    "<<: *a",
    "1e-3",
    "g.y",
    "src.y",
]


def _mutate(text: str, ops) -> str:
    for op in ops:
        kind = op[0]
        n = max(len(text), 1)
        lines = text.split("\n")
        if kind == "del":
            p = op[1] % n
            text = text[:p] + text[p + op[2] :]
        elif kind == "ins":
            p = op[1] % (n + 1)
            text = text[:p] + op[2] + text[p:]
        elif kind == "tok":
            p = op[1] % n
            m = re.compile(r"[\w.+-]+").search(text, p)
            text = text[: m.start()] + op[2] + text[m.end() :] if m else text + op[2]
        elif kind == "dup":
            i = op[1] % len(lines)
            lines.insert(i, lines[i])
            text = "\n".join(lines)
        elif kind == "swap":
            i, j = op[1] % len(lines), op[2] % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
        elif kind == "indent":
            i = op[1] % len(lines)
            line = lines[i]
            lines[i] = (" " * op[2] + line) if op[2] >= 0 else line[-op[2] :]
            text = "\n".join(lines)
    return text


mutation = st.one_of(
    st.tuples(st.just("del"), st.integers(0, 5000), st.integers(1, 30)),
    st.tuples(
        st.just("ins"), st.integers(0, 5000), st.text(alphabet=_LETTERS + "0123", min_size=1, max_size=6)
    ),
    st.tuples(st.just("tok"), st.integers(0, 5000), st.sampled_from(TOKENS)),
    st.tuples(st.just("dup"), st.integers(0, 200)),
    st.tuples(st.just("swap"), st.integers(0, 200), st.integers(0, 200)),
    st.tuples(st.just("indent"), st.integers(0, 200), st.integers(-4, 4)),
)


def test_bases_are_valid():
    for text in BASES:
        assert isinstance(load(text), System)


@fuzz(400)
@given(st.sampled_from(range(len(BASES))), st.lists(mutation, min_size=1, max_size=4))
def test_mutated_yaml(base, ops):
    loads_or_rejects(_mutate(BASES[base], ops))


@fuzz(200)
@given(st.text(max_size=200))
def test_arbitrary_text(text):
    loads_or_rejects(text + "\n")  # the newline keeps `load` from reading it as a file name


# --- hand-picked hostile documents ------------------------------------------------------------

HOSTILE = {
    "deep_flow_nesting": "name: x\nblocks: " + "[" * 5000 + "]" * 5000 + "\n",
    "deep_block_nesting": "name: x\nblocks:\n  g: {type: gain, params: {k: " + "[" * 400 + "]" * 400 + "}}\n",
    "recursive_alias": "name: x\nblocks:\n  g: {type: gain, params: {k: &a [*a]}}\n",
    "recursive_mapping": "name: x\nblocks: &b {g: {type: gain, params: *b}}\n",
    "alias_fanout": "a: &a [x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n"
    "c: [*b, *b, *b, *b, *b, *b, *b, *b]\nname: x\nblocks: {}\n",
    "python_tag": "name: !!python/object/apply:os.system ['true']\nblocks: {}\n",
    "python_name_tag": "name: x\nblocks: {g: {type: !!python/name:os.system gain}}\n",
    "binary_value": "name: x\nblocks: {g: {type: gain, params: {k: !!binary aGVsbG8=}}}\n",
    "set_value": "name: x\nblocks: {g: {type: gain, params: {k: !!set {a, b}}}}\n",
    "int_block_key": "name: x\nblocks: {1: {type: gain}}\n",
    "null_param_key": "name: x\nblocks: {g: {type: gain, params: {null: 1}}}\n",
    "list_param_key": "name: x\nblocks: {g: {type: gain, params: {? [a, b] : 1}}}\n",
    "date_name": "name: 2020-01-01\nblocks: {}\n",
    "multi_document": "name: a\nblocks: {}\n---\nname: b\nblocks: {}\n",
    "empty_document": "\n",
    "only_comment": "# nothing\n",
    "merge_key": "base: &b {type: gain}\nname: x\nblocks: {g: {<<: *b, params: {k: 2}}}\n",
    "sweep_seed_strings": "name: x\nblocks: {c: {type: constant}}\nsweep: {params: {sim.seed: [a, b]}}\n",
    "sweep_seed_float": "name: x\nblocks: {c: {type: constant}}\nsweep: {params: {sim.seed: [1.5]}}\n",
    "sweep_range_huge": "name: x\nblocks: {c: {type: constant}}\n"
    "sweep: {params: {c.value: {start: 0, stop: 1, num: 100000000000}}}\n",
    "huge_seed": "name: x\nsim: {seed: 100000000000000000000000}\nblocks: {c: {type: constant}}\n",
    "nan_times": "name: x\nsim: {t_end: .nan, dt: .nan}\nblocks: {c: {type: constant}}\n",
    "inf_t_end": "name: x\nsim: {t_end: .inf}\nblocks: {c: {type: constant}}\n",
    "bool_as_number": "name: x\nblocks: {g: {type: gain, params: {k: true}}}\nconnections: []\n",
    "control_chars": 'name: "\\x00\\x07"\nblocks: {}\n',
    "bom": "\ufeffname: x\nblocks: {}\n",
    "subsystem_dir": f"name: x\nblocks: {{s: {{type: subsystem, file: {HERE}}}}}\n",
    "subsystem_binary_file": "name: x\nblocks: {s: {type: subsystem, file: /bin/sh}}\n",
    "subsystem_dev_null": "name: x\nblocks: {s: {type: subsystem, file: /dev/null}}\n",
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_documents(name):
    loads_or_rejects(HOSTILE[name])


def test_python_tags_never_run(tmp_path, monkeypatch):
    """A tag that would write a file under an unsafe loader is rejected and writes nothing."""
    monkeypatch.chdir(tmp_path)
    marker = tmp_path / "ran.txt"
    text = f"name: x\nsim: !!python/object/apply:os.system ['touch {marker}']\nblocks: {{}}\n"
    with pytest.raises(DiagramError, match="invalid YAML"):
        load(text)
    assert not marker.exists()


def test_deep_structures_from_a_dict():
    """`load` on a dict serialises it first: a deeply nested dict must not escape as RecursionError."""
    deep: list = []
    for _ in range(3000):
        deep = [deep]
    loads_or_rejects({"name": "x", "blocks": {"g": {"type": "gain", "params": {"k": deep}}}})


def test_dict_with_numpy_values_loads():
    """`simulate(dict)` from Python code: numpy scalars and arrays are ordinary parameter values."""
    import numpy as np

    system = load(
        {
            "name": "x",
            "sim": {"t_end": np.float64(0.1), "dt": 0.01},
            "blocks": {
                "src": {"type": "step"},
                "g": {"type": "gain", "params": {"k": np.float64(2.5)}},
                "tf": {
                    "type": "transfer_function",
                    "params": {"num": np.array([1.0]), "den": np.array([1.0, 1.0])},
                },
                "m": {"type": "mux", "params": {"n": np.int64(2)}},
            },
            "connections": [
                {"from": "src.y", "to": "g.u"},
                {"from": "g.y", "to": "tf.u"},
                {"from": "g.y", "to": "m.u1"},
                {"from": "tf.y", "to": "m.u2"},
            ],
        }
    )
    assert system.block_params["g"][0].k == 2.5
    assert system.block_params["m"][0].n == 2


def test_dict_with_unrepresentable_value_is_rejected():
    loads_or_rejects({"name": "x", "blocks": {"g": {"type": "gain", "params": {"k": object()}}}})
    with pytest.raises(DiagramError):
        load({"name": "x", "blocks": {"g": {"type": "gain", "params": {"k": object()}}}})


@pytest.mark.parametrize(
    "block, params",
    [
        ("mux", {"n": 10**9}),
        ("demux", {"n": 10**20}),
        ("mux", {"n": 1e12}),  # an integral float is accepted as an int by pydantic
    ],
)
def test_absurd_widths_are_rejected_not_built(block, params):
    """A typo like `n: 1000000000` must be a DiagramError, not a billion ports (or an OOM kill)."""
    with memory_ceiling(128 << 20), pytest.raises(DiagramError) as info:
        load({"name": "x", "blocks": {"m": {"type": block, "params": params}}})
    assert info.value.path == "blocks.m.params.n"


def test_unknown_type_hint_survives_odd_registered_names(monkeypatch):
    """A registered name with a leading or doubled underscore (tests register `_test_noise`)
    must not break the did-you-mean of every later unknown type (it raised IndexError)."""
    from runner import block as rb

    rb.registry()  # built-ins loaded
    monkeypatch.setitem(rb._REGISTRY, "_private__odd_", rb.get_block_class("gain"))
    base = {
        "name": "x",
        "blocks": {"s": {"type": "constant"}, "g": {"type": "gian"}},
        "connections": [{"from": "s.y", "to": "g.u"}],
    }
    with pytest.raises(DiagramError, match="did you mean 'gain'"):
        load(base)
    base["blocks"]["g"]["type"] = "eso"
    with pytest.raises(DiagramError, match="did you mean 'extended_state_observer'"):
        load(base)
