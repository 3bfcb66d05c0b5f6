"""runner.strict: booleans are no numbers, NaN/inf only where declared, seeds, ragged matrices, --set."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from pydantic import ConfigDict, Field, ValidationError

from runner.errors import DiagramError
from runner.strict import (
    SEED_LIMIT,
    Seed,
    StrictParams,
    check_finite,
    check_matrix,
    check_no_bool,
    check_seed,
    field_allows_nonfinite,
    nonfinite_extra,
    parse_set,
    refuse_subsystem,
    seed_arg,
)
from runner.yamlio import parse


def p(default, unit="-", description="", allow_nonfinite=False, **kw):
    """What runner.block.param will become: the flag lands in json_schema_extra."""
    return Field(
        default, description=description, json_schema_extra=nonfinite_extra(unit, allow_nonfinite), **kw
    )


class Params(StrictParams):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    k: float = p(1.0, gt=0)
    n: int = p(2, ge=1)
    flag: bool = p(False)
    either: bool | float = p(0.0)
    u_max: float | None = p(None, gt=0)
    lower: float = p(0.0, allow_nonfinite=True)
    xs: list[float] = p([0.0])
    A: list[list[float]] | None = p(None)
    label: str = p("x")


def errors(data):
    with pytest.raises(ValidationError) as info:
        Params.model_validate(data)
    return info.value.errors()


@pytest.mark.parametrize(
    "data, loc",
    [
        ({"k": True}, ("k",)),
        ({"n": False}, ("n",)),
        ({"u_max": True}, ("u_max",)),
        ({"xs": [1.0, True]}, ("xs",)),
        ({"A": [[1.0, 0.0], [False, 1.0]]}, ("A",)),
        ({"lower": True}, ("lower",)),
    ],
)
def test_a_boolean_is_not_a_number(data, loc):
    (err,) = errors(data)
    assert err["loc"] == loc and err["type"] == "bool_not_number"
    assert "true/false is not a number" in err["msg"]


def test_booleans_where_booleans_belong():
    m = Params.model_validate({"flag": True, "either": True})
    assert m.flag is True and m.either is True


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "-inf", np.float64("nan")])
def test_nonfinite_is_refused_with_its_own_message(value):
    (err,) = errors({"k": value})
    assert err["loc"] == ("k",) and err["type"] == "not_finite"
    assert "finite" in err["msg"]  # not pydantic's "greater than 0"


@pytest.mark.parametrize("data", [{"xs": [0.0, math.nan]}, {"A": [[1.0, math.inf]]}, {"u_max": math.inf}])
def test_nonfinite_inside_lists_and_optionals(data):
    (err,) = errors(data)
    assert err["type"] == "not_finite"


def test_declared_parameters_take_infinity():
    m = Params.model_validate({"lower": -math.inf})
    assert m.lower == -math.inf
    assert field_allows_nonfinite(Params.model_fields["lower"])
    assert not field_allows_nonfinite(Params.model_fields["k"])


def test_defaults_are_checked_too():
    class Bad(StrictParams):
        model_config = ConfigDict(validate_default=True)
        x: float = p(math.inf)

    with pytest.raises(ValidationError, match="finite"):
        Bad()


def test_ragged_matrix_in_the_projects_words():
    (err,) = errors({"A": [[1.0, 2.0], [3.0]]})
    assert err["type"] == "ragged_matrix" and err["loc"] == ("A",)
    assert (
        err["msg"]
        == "A is ragged: row 2 has 1 entries, row 1 has 2; every row needs the same number of entries"
    )


def test_valid_values_pass_unchanged():
    m = Params.model_validate({"k": 2, "n": 3, "xs": [1, 2.5], "A": [[1, 0], [0, 1]], "u_max": 3.0})
    assert (m.k, m.n, m.xs, m.A, m.u_max) == (2.0, 3, [1.0, 2.5], [[1.0, 0.0], [0.0, 1.0]], 3.0)


def test_plain_checks():
    check_no_bool(1.0, float)
    check_no_bool(True, bool)
    check_finite([1.0, [2.0, 3]])
    with pytest.raises(Exception, match="finite"):
        check_finite([1.0, [2.0, -math.inf]])
    assert check_matrix([[1, 2], [3, 4]], "B") == [[1, 2], [3, 4]]
    for bad, words in [([], "non-empty"), ([1, 2], "row 1 is not a list"), ([[1], [2, 3]], "ragged")]:
        with pytest.raises(ValueError, match=words):
            check_matrix(bad, "B")


# ---------------------------------------------------------------------------------------------
# Seeds
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("good", [0, 1, SEED_LIMIT - 1])
def test_seeds_in_range(good):
    assert check_seed(good) == good
    assert seed_arg(str(good)) == good


@pytest.mark.parametrize("bad", [-1, SEED_LIMIT, 2**70, True, 3.0, "3"])
def test_seeds_out_of_range(bad):
    with pytest.raises(ValueError, match=r"\[0, 2\^63\)"):
        check_seed(bad)


@pytest.mark.parametrize("text", ["-1", "9223372036854775808", "1e3", "x", ""])
def test_seed_arg_refuses(text):
    with pytest.raises(argparse.ArgumentTypeError, match=r"\[0, 2\^63\)"):
        seed_arg(text)


def test_seed_type_in_a_model():
    class Sim(StrictParams):
        seed: Seed = 0

    assert Sim(seed=SEED_LIMIT - 1).seed == 2**63 - 1
    for bad in (SEED_LIMIT, -1, True):
        with pytest.raises(ValidationError):
            Sim(seed=bad)


# ---------------------------------------------------------------------------------------------
# --set
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "item, key, value",
    [
        ("ctrl.eso.b0=0.03", "ctrl.eso.b0", 0.03),
        ("g.k=2", "g.k", 2),
        ("sim.dt=0.001", "sim.dt", 0.001),
        ("sat.lower=-.inf", "sat.lower", -math.inf),
        ("s.signs=+-", "s.signs", "+-"),
        ("f.xs=[1, 2]", "f.xs", [1, 2]),
        ("d.u_max=null", "d.u_max", None),
        (" g.k = 2 ", "g.k", 2),
        ("k=3", "k", 3),  # a parameter the top-level diagram declares; the loader checks it
    ],
)
def test_parse_set(item, key, value):
    assert parse_set(item) == (key, value)


@pytest.mark.parametrize(
    "item, words",
    [
        ("g.k", "is not of the form block.param=value"),
        ("=1", "is not of the form block.param=value"),
        (".k=1", "empty name"),
        ("g.=1", "empty name"),
        ("a..b=1", "empty name"),
        ("g.k=", "gives no value"),
        ("g.k={a: 1}", "is a mapping"),
    ],
)
def test_parse_set_refuses_in_our_words(item, words):
    with pytest.raises(DiagramError) as info:
        parse_set(item)
    e = info.value
    assert words in str(e) and e.file == "<command line>" and e.suggestion and e.exit_code == 2


def test_parse_set_escapes_control_characters():
    with pytest.raises(DiagramError) as info:
        parse_set("g\x1b[2J=1")
    assert "\x1b" not in str(info.value) and "\\x1b" in str(info.value)


# ---------------------------------------------------------------------------------------------
# A subsystem file run directly
# ---------------------------------------------------------------------------------------------


def test_a_subsystem_is_refused_as_a_diagram():
    text = "name: ctrl\nblocks:\n  g: {type: gain}\ninputs: {u: g.u}\noutputs: {y: g.y}\n"
    parsed = parse(text, "ctrl.yaml")
    with pytest.raises(DiagramError) as info:
        refuse_subsystem(parsed.data, "ctrl.yaml", parsed.lines)
    e = info.value
    assert e.path == "inputs" and e.line == 4 and "this is a subsystem" in str(e)
    assert "use it from a diagram" in e.suggestion


def test_a_diagram_passes():
    refuse_subsystem({"name": "d", "blocks": {}, "inputs": {}}, "d.yaml")
    refuse_subsystem(["not", "a", "mapping"], "d.yaml")
