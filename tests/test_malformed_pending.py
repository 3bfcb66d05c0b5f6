"""The pending malformed corpus (tests/malformed_pending/): issue 9's input cases, not yet wired.

Until the loader calls runner.yamlio / runner.strict / runner.outdir / runner.limits, these
files cannot go through ``runner.diagram.load``. Here each is checked against the module that
will reject it: the module's message must carry the header's ``# expect:`` words (and, where the
module knows it, the ``# path:``), so the corpus and the modules agree before the wiring. Once
wired, the files move to tests/malformed/ and the existing corpus test takes over.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from runner.block import get_block_class
from runner.diagram import SimConfig
from runner.errors import DiagramError
from runner.limits import LimitsSpec, check_limits_section
from runner.outdir import check_name
from runner.strict import StrictParams, check_seed, parse_set, refuse_subsystem
from runner.yamlio import parse, printable, read_text

from .test_malformed import Expectation

HERE = Path(__file__).parent / "malformed_pending"
CORPUS = sorted(HERE.glob("*.yaml"))
BASE = yaml.safe_load((Path(__file__).parent / "malformed" / "valid" / "base.yaml").read_text())


def test_pending_corpus_is_self_documenting():
    assert len(CORPUS) >= 20
    for f in CORPUS:
        e = Expectation.read(f)
        assert e.problem and e.path is not None and e.expect, f.name


def _strict(cls):
    """The block's parameter model with the strict validators, as BlockParams will have them."""
    return type(f"Strict{cls.__name__}", (StrictParams, cls), {"__module__": cls.__module__})


def _message_of(file: Path, e: Expectation) -> tuple[str, str | None]:
    """(message, path) from the module that will reject ``file`` once wired."""
    text = read_text(file, str(file))
    try:
        data = parse(text, str(file)).data
    except DiagramError as err:  # duplicate keys
        return str(err), err.path
    parsed = parse(text, str(file))
    if e.args and e.args[0] == "--set":
        try:
            key, value = parse_set(e.args[1])
        except DiagramError as err:
            return str(err), ""
        blk, _, pname = key.rpartition(".")
        data["blocks"][blk].setdefault("params", {})[pname] = value
    if data.get("inputs") or data.get("outputs"):
        with pytest.raises(DiagramError) as info:
            refuse_subsystem(data, str(file), parsed.lines)
        return str(info.value), info.value.path
    try:
        check_name(data["name"])
    except ValueError as err:
        return str(err), "name"
    if "limits" in data:
        try:
            spec = LimitsSpec.model_validate(data["limits"])
        except ValidationError as err:
            return err.errors()[0]["msg"], "limits"
        names = [f"{b}.y" for b in data["blocks"]]
        ((glob, msg),) = check_limits_section(spec.root, names)
        return msg, f"limits.{glob}"
    sweep = (data.get("sweep") or {}).get("params", {})
    for spec in data["blocks"].values():
        if spec["type"] == "subsystem":
            sub = file.parent / spec["file"]
            try:
                parse(read_text(sub, str(sub)), str(sub))
            except DiagramError as err:
                assert err.file == str(sub)
                return str(err), err.path
    if "seed" in data.get("sim", {}) and not isinstance(data["sim"]["seed"], bool):
        try:  # SimConfig.seed becomes runner.strict.Seed when wired
            check_seed(data["sim"]["seed"])
        except ValueError as err:
            return str(err), "sim.seed"
    for seed in sweep.get("sim.seed", []):
        try:
            check_seed(seed)
        except ValueError as err:
            return str(err), "sweep.params.sim.seed"
    try:
        _strict(SimConfig).model_validate(data.get("sim", {}))
    except ValidationError as err:
        x = err.errors()[0]
        return x["msg"], "sim." + ".".join(map(str, x["loc"]))
    for name, spec in data["blocks"].items():
        cls = get_block_class(spec["type"]) if spec["type"] in _types() else None
        if cls is None:
            return f"unknown block type '{printable(spec['type'])}'", f"blocks.{name}.type"
        variants = [spec.get("params", {})]
        for key, values in sweep.items():
            if key.startswith(f"{name}."):
                variants = [{**variants[0], key.split(".", 1)[1]: v} for v in values]
        for params in variants:
            try:
                _strict(cls.Params).model_validate(params)
            except ValidationError as err:
                x = err.errors()[0]
                swept = any(k.startswith(f"{name}.") for k in sweep)
                where = (
                    f"sweep.params.{name}.{x['loc'][0]}" if swept else f"blocks.{name}.params.{x['loc'][0]}"
                )
                return f"{x['msg']} (got {x['input']!r})", where
    raise AssertionError(f"{file.name}: no module rejects it")


def _types() -> set[str]:
    from runner.block import registry

    return set(registry())


@pytest.mark.parametrize("file", CORPUS, ids=lambda p: p.stem)
def test_the_modules_reject_each_pending_case_in_the_headers_words(file):
    e = Expectation.read(file)
    msg, path = _message_of(file, e)
    for words in e.expect:
        if words.startswith("--set ") and e.args:
            continue  # the loader adds "(from --set ...)" once wired
        assert words in msg, f"{file.name}: {words!r} not in {msg!r}"
    for words in e.absent:
        assert words not in msg, f"{file.name}: {words!r} in {msg!r}"
    if path is not None and e.path:
        assert path == e.path, f"{file.name}: path {path!r}, header says {e.path!r}"
    assert "\x1b" not in msg and "\x07" not in msg


@pytest.mark.parametrize(
    "file", [f for f in CORPUS if f.stem not in ("subsystem_run_directly",)], ids=lambda p: p.stem
)
def test_each_pending_case_is_a_diagram_of_the_corpus_shape(file):
    """Each file is a full diagram (name, sim, blocks, connections) like the corpus's valid base."""
    data = yaml.safe_load(file.read_text())  # PyYAML itself accepts every one (duplicates included)
    assert isinstance(data, dict) and {"name", "blocks", "connections"} <= set(data)
    assert set(data) <= set(BASE) | {"sweep", "limits"}
