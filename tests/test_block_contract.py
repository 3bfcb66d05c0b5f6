"""Every registered block honours the contract: declared feedthrough is true, floats and batches agree,
parameters are validated. Runs over the whole registry, so a new block is checked without a new test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from runner.block import registry
from runner.testing import namespace

# Types whose parameters have no defaults get an example here.
EXAMPLES = {
    "state_space": {"A": [[0, 1], [-2, -3]], "B": [[0], [1]], "C": [[1, 0]], "D": [[0.5]]},
    "transfer_function": {"num": [1.0, 2.0], "den": [1.0, 3.0, 2.0]},
    "from_file": {
        "file": str(Path(__file__).resolve().parents[1] / "diagrams/examples/data/step_profile.csv"),
        "columns": ["u"],
    },
}
PUBLIC = sorted(k for k in registry() if not k.startswith("_"))


def instance(type_name):
    cls = registry()[type_name]
    return cls("blk", cls.Params(**EXAMPLES.get(type_name, {})))


def sample_inputs(b, rng, batch=None):
    shape = () if batch is None else (batch,)
    vals = []
    for q in b.inputs:
        s = shape + q.shape
        v = rng.normal(size=s) * 0.3 if s else float(rng.normal() * 0.3)
        vals.append(v)
    return vals


def sample_state(b, p, rng, batch=None):
    xs = [float(rng.normal() * 0.1) for _ in b.states]
    ds = list(b.initial_discrete_state(p))
    if batch is not None:
        xs = [np.full(batch, v) + rng.normal(size=batch) * 0.01 for v in xs]
        ds = [np.broadcast_to(np.asarray(d, float), (batch,) + np.shape(d)).copy() for d in ds]
    return tuple(xs) + tuple(ds)


def call(fn, b, t, x, u, p, w):
    return fn(t, x, tuple(u), p, w) if b.noise else fn(t, x, tuple(u), p)


@pytest.mark.parametrize("type_name", PUBLIC)
def test_declared_feedthrough_is_true(type_name):
    """Changing an input that an output does not declare as direct leaves that output unchanged."""
    b = instance(type_name)
    p = namespace(b, 1e-3)
    rng = np.random.default_rng(1)
    w = tuple(0.3 for _ in b.noise)
    for trial in range(5):
        x = sample_state(b, p, rng)
        u = sample_inputs(b, rng)
        y0 = call(b.output, b, 0.37, x, u, p, w)
        assert len(y0) == len(b.outputs)
        for j, q in enumerate(b.inputs):
            u2 = list(u)
            u2[j] = u[j] + (1.0 + rng.random()) * (np.ones(q.shape) if q.shape else 1.0)
            y1 = call(b.output, b, 0.37, x, u2, p, w)
            for o, a, c in zip(b.output_names(), y0, y1):
                if q.name not in b.feedthrough_of(o):
                    np.testing.assert_array_equal(
                        a, c, err_msg=f"{type_name}.{o} reads {q.name} directly but does not declare it"
                    )


@pytest.mark.parametrize("type_name", PUBLIC)
def test_floats_and_batches_agree(type_name):
    """The scalar fast path (floats) and a batch of arrays give the same numbers, element by element."""
    b = instance(type_name)
    p = namespace(b, 1e-3)
    rng = np.random.default_rng(2)
    B = 3
    xb = sample_state(b, p, rng, batch=B)
    ub = sample_inputs(b, rng, batch=B)
    wb = tuple(rng.normal(size=B) for _ in b.noise)
    yb = call(b.output, b, 0.21, xb, ub, p, wb)
    db = b.derivatives(0.21, xb, tuple(ub), p) if b.states else ()
    updates = b.discrete_states and not b.modes  # a block's modes change at its events only
    ob = call(b.update, b, 0.21, xb, ub, p, wb) if updates else ()
    gb = b.event(0.21, xb, tuple(ub), p) if b.events else ()
    rb = [b.reset(0.21, xb, tuple(ub), p, j) for j in range(len(b.events))]
    for i in range(B):
        xi = tuple(float(v[i]) if np.ndim(v) == 1 and not b.discrete_states else v[i] for v in xb)
        xi = tuple(float(v) if np.ndim(v) == 0 else v for v in xi)
        ui = [float(v[i]) if np.ndim(v) == 1 else v[i] for v in ub]
        wi = tuple(float(v[i]) for v in wb)
        yi = call(b.output, b, 0.21, xi, ui, p, wi)
        for o, a, c in zip(b.output_names(), yb, yi):
            a_i = np.asarray(a)[i] if np.ndim(a) >= 1 and np.shape(a)[0] == B else a
            np.testing.assert_allclose(
                a_i, c, rtol=1e-12, atol=1e-300, err_msg=f"{type_name}.{o}: batch and float differ"
            )
        if b.states:
            di = b.derivatives(0.21, xi, tuple(ui), p)
            for a, c in zip(db, di):
                a_i = np.asarray(a)[i] if np.ndim(a) >= 1 else a
                np.testing.assert_allclose(a_i, c, rtol=1e-12, atol=1e-300)
        if updates:
            oi = call(b.update, b, 0.21, xi, ui, p, wi)
            for a, c in zip(ob, oi):
                np.testing.assert_allclose(np.asarray(a)[i], c, rtol=1e-12, atol=1e-300)
        if b.events:  # event values and resets: the same per scenario
            gi = b.event(0.21, xi, tuple(ui), p)
            assert len(gi) == len(b.events), f"{type_name}: one event value per declared event"
            for a, c in zip(gb, gi):
                np.testing.assert_allclose(np.asarray(a)[i] if np.ndim(a) else a, c, rtol=1e-12, atol=1e-300)
            for j in range(len(b.events)):
                ri = b.reset(0.21, xi, tuple(ui), p, j)
                assert len(ri) == len(b.states) + len(b.discrete_states), (
                    f"{type_name}: reset returns the whole state"
                )
                for a, c in zip(rb[j], ri):
                    a_i = np.asarray(a)[i] if np.ndim(a) else a
                    np.testing.assert_allclose(a_i, c, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("type_name", PUBLIC)
def test_unknown_parameters_are_rejected_and_described(type_name):
    cls = registry()[type_name]
    with pytest.raises(ValidationError):
        cls.Params(**EXAMPLES.get(type_name, {}), no_such_parameter=1.0)
    d = cls.describe()
    assert d["type"] == type_name and d["summary"], f"{type_name} needs a docstring"
    for prm in d["params"]:
        assert prm["unit"] is not None


PAPER_TYPES = (
    "iso8608_road",
    "bump_road",
    "quarter_car",
    "hydraulic_quarter_car",
    "hydraulic_force_loop",
    "accelerometer",
    "potentiometer",
    "kalman_filter",
    "tracking_differentiator",
    "extended_state_observer",
    "nlsef",
    "disturbance_rejection",
    "tradeoff_output",
    "low_pass",
    "butterworth",
    "mit_rule",
    "envelope",
)


def test_every_figure_block_type_is_registered():
    want = {
        "constant",
        "step",
        "sine",
        "clock",
        "gain",
        "sum",
        "product",
        "integrator",
        "saturation",
        "mux",
        "demux",
        "transfer_function",
        "state_space",
    } | set(PAPER_TYPES)
    missing = want - set(registry())
    assert not missing, missing


@pytest.mark.parametrize("type_name", [t for t in PUBLIC if instance(t).state_outputs])
def test_declared_state_outputs_equal_their_states(type_name):
    """The runner reads a declared state output from the stage state without calling output()."""
    b = instance(type_name)
    p = namespace(b, 1e-3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = sample_state(b, p, rng)
        y = call(b.output, b, 0.1, x, sample_inputs(b, rng), p, tuple(0.1 for _ in b.noise))
        for o, st in b.state_outputs.items():
            assert y[b.output_names().index(o)] == x[b.states.index(st)], (type_name, o)


@pytest.mark.parametrize("type_name", PUBLIC)
def test_docstring_yaml_example_builds_the_block(type_name):
    """The YAML in a block's docstring is valid and builds the block (required for the paper's)."""
    import inspect
    import textwrap

    import yaml

    doc = inspect.getdoc(registry()[type_name]) or ""
    if ".. code-block:: yaml" not in doc:
        assert type_name not in PAPER_TYPES, f"{type_name}: the docstring needs a YAML example"
        return
    snippet = doc.split(".. code-block:: yaml", 1)[1].split("\n\n", 2)[1]
    entries = yaml.safe_load(textwrap.dedent(snippet))
    specs = [e for e in entries.values() if e["type"] == type_name]
    assert specs, f"{type_name}: the YAML example does not use the block"
    for spec in specs:
        cls = registry()[type_name]
        cls("example", cls.Params(**spec.get("params", {})))


# -- a sweep runs each variant as its own single run would -----------------------------------------
SWEEP_SIM = {"t_end": 0.2, "dt": 1e-3, "solver": "rk4", "seed": 3}


def _scaled(v, k):
    """Every number in ``v`` (nested lists and mappings) times ``k``; None and strings stay."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return v * k
    if isinstance(v, list):
        return [_scaled(e, k) for e in v]
    if isinstance(v, dict):
        return {a: _scaled(e, k) for a, e in v.items()}
    return v


def _candidates(annotation, default):
    """Second values to try for a parameter, from its type and default (the first valid one is used)."""
    import typing

    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Literal:
        return [a for a in args if a != default]
    if annotation is bool:
        return [not default]
    if type(None) in args:
        if default is not None:
            return [None]
        inner = [a for a in args if a is not type(None)]
        if inner and typing.get_origin(inner[0]) is typing.Literal:
            return list(typing.get_args(inner[0]))
        return [0.05, 1.0, 5, 0.002]
    if annotation is int:
        return [default + 1, default - 1]
    if annotation is float:
        return [0.5] if default == 0 else [default * 1.5, default * 0.5]
    if annotation is str:
        return [default[:-1] + ("-" if default[-1] == "+" else "+")] if default else []
    return [_scaled(default, 1.1), _scaled(default, 0.5)]


def _sweep_diagram(type_name, base):
    """The block ``blk`` with every input driven by its own sine (through a mux for a vector)."""
    cls = registry()[type_name]
    b = cls("blk", cls.Params(**base))
    blocks = {"blk": {"type": type_name, "params": dict(base)}}
    conns = []
    k = 0
    for q in b.inputs:
        drivers = []
        for _ in range(q.width):
            k += 1
            blocks[f"s{k}"] = {"type": "sine", "params": {"amplitude": 0.3 / k, "frequency_hz": 1.3 * k}}
            drivers.append(f"s{k}.y")
        if q.width == 1:
            conns.append({"from": drivers[0], "to": f"blk.{q.name}"})
            continue
        blocks[f"mux_{q.name}"] = {"type": "mux", "params": {"n": q.width}}
        conns += [{"from": d, "to": f"mux_{q.name}.u{j + 1}"} for j, d in enumerate(drivers)]
        conns.append({"from": f"mux_{q.name}.y", "to": f"blk.{q.name}"})
    return {"name": "sweep_contract", "sim": dict(SWEEP_SIM), "blocks": blocks, "connections": conns}


def _sweep_cases():
    from runner.diagram import load
    from runner.errors import DiagramError

    cases = []
    for type_name in PUBLIC:
        cls = registry()[type_name]
        base = dict(EXAMPLES.get(type_name, {}))
        defaults = cls.Params(**base).model_dump()
        load(_sweep_diagram(type_name, base))  # the harness itself must build every block type
        for name, f in cls.Params.model_fields.items():
            first = base.get(name, defaults[name])
            for v in _candidates(f.annotation, first):
                if v == first:
                    continue
                d = _sweep_diagram(type_name, base)
                d["sweep"] = {"mode": "grid", "params": {f"blk.{name}": [first, v]}}
                try:
                    load(d)
                except (DiagramError, ValueError, TypeError):
                    continue  # not a valid second value for this harness: try the next one
                cases.append(pytest.param(type_name, name, first, v, id=f"{type_name}.{name}"))
                break
    return cases


@pytest.mark.parametrize(("type_name", "name", "first", "second"), _sweep_cases())
def test_each_sweep_variant_equals_its_single_run(type_name, name, first, second):
    """A two-variant sweep over any parameter gives, per variant, what that variant gives alone.

    Variants of one structural group share a batch (numpy arrays) while a single run takes the
    float fast path, so values may differ by rounding (rtol 1e-9); a variant run like another
    differs by far more. The signal bounds are off (a batch stops where any variant crosses
    one, as at a divergence: here the equations are compared, not the bounds).
    """
    from runner.api import simulate

    base = dict(EXAMPLES.get(type_name, {}))
    d = _sweep_diagram(type_name, base)
    d["sweep"] = {"mode": "grid", "params": {f"blk.{name}": [first, second]}}
    swept = simulate(d, limits=False)
    for i, value in enumerate((first, second)):
        single_d = _sweep_diagram(type_name, {**base, name: value})
        single = simulate(single_d, limits=False)
        assert swept.status == single.status == "ok" or swept.status == single.status, swept.message
        for sig, arr in single.signals.items():
            np.testing.assert_allclose(
                swept[sig][:, i],
                arr[:, 0],
                rtol=1e-9,
                atol=1e-12,
                err_msg=f"{type_name}: sweep over {name}, variant {i} ({name} = {value!r}), signal {sig}",
            )


def test_the_backend_groups_hold_every_block_type():
    assert {t for t, _ in _VARIANTS} == set(PUBLIC)


@pytest.mark.parametrize("type_name", PUBLIC)
def test_non_structural_parameters_keep_the_structure(type_name):
    """Changing a parameter not declared structural leaves ports, states, sample time and
    feedthrough as they are (else one compiled batch could not serve both values)."""
    cls = registry()[type_name]
    base = dict(EXAMPLES.get(type_name, {}))
    first = cls("blk", cls.Params(**base))
    structural = cls.structural_params()
    checked = 0
    for name, f in cls.Params.model_fields.items():
        if name in structural:
            continue
        for v in _candidates(f.annotation, base.get(name, getattr(first.params, name))):
            try:
                other = cls("blk", cls.Params(**{**base, name: v}))
            except (ValidationError, ValueError, TypeError):
                continue
            assert other.structure() == first.structure(), f"{type_name}.{name} = {v!r} changes the structure"
            checked += 1
    assert checked or not (set(cls.Params.model_fields) - structural)


def _structural_variants():
    """(type, params): every type with its defaults, and once per other value of each structural parameter.

    Values that only change numbers (floats, lists of them: a matrix, a sample time) are left out:
    they take the code path of the defaults; flags, modes, optional values and counts are kept.
    """
    from runner.diagram import load
    from runner.errors import DiagramError

    out = []
    for type_name in PUBLIC:
        cls = registry()[type_name]
        base = dict(EXAMPLES.get(type_name, {}))
        out.append((type_name, base))
        defaults = cls.Params(**base).model_dump()
        for name in sorted(cls.structural_params()):
            f = cls.Params.model_fields[name]
            for v in _candidates(f.annotation, base.get(name, defaults[name])):
                if isinstance(v, (float, list)):
                    continue
                try:
                    load(_sweep_diagram(type_name, {**base, name: v}))
                except (DiagramError, ValueError, TypeError):
                    continue
                out.append((type_name, {**base, name: v}))
                taken = sum(1 for t, p in out if t == type_name and name in p)
                if not isinstance(v, str) or taken == 2:  # two other modes of a Literal, else one value
                    break
    return out


def _every_block_diagram(cases):
    """One diagram holding the blocks of ``cases`` ((type, params) pairs), each driven by sines."""
    blocks, conns = {}, []
    for i, (type_name, params) in enumerate(cases):
        d = _sweep_diagram(type_name, params)
        rename = {n: (f"b{i}" if n == "blk" else f"b{i}_{n}") for n in d["blocks"]}
        blocks.update({rename[n]: spec for n, spec in d["blocks"].items()})
        for c in d["connections"]:
            (sb, sp), (db, dp) = c["from"].split("."), c["to"].split(".")
            conns.append({"from": f"{rename[sb]}.{sp}", "to": f"{rename[db]}.{dp}"})
    return {"name": "every_block", "sim": dict(SWEEP_SIM, t_end=0.5), "blocks": blocks, "connections": conns}


_VARIANTS = _structural_variants()
_GROUPS = 6  # diagrams of ~10 blocks: one huge loop compiles slower than a few smaller ones


@pytest.mark.parametrize("group", range(_GROUPS))
def test_every_block_runs_under_both_backends(group):
    """Every block type, in each structural variant, gives the same numbers compiled by numba.

    The variants run in a few diagrams (one compilation each); every recorded signal must agree to
    1e-9 of its largest magnitude (the same operations run in the same order: most agree exactly).
    """
    from runner.api import simulate

    d = _every_block_diagram(_VARIANTS[group::_GROUPS])
    # the inputs are arbitrary test signals, so physical bounds (a car's travel) are off here
    py = simulate(d, backend="python", limits=False)
    nb = simulate(d, backend="numba", limits=False)  # raises BackendError naming a block that cannot compile
    assert py.status == nb.status == "ok", (py.message, nb.message)
    assert {spec["type"] for spec in d["blocks"].values()} >= {t for t, _ in _VARIANTS[group::_GROUPS]}
    for name, a in py.signals.items():
        b = nb.signals[name]
        scale = float(np.max(np.abs(a))) or 1.0
        assert float(np.max(np.abs(a - b))) <= 1e-9 * scale, f"{name}: backends differ"
