"""docs/blocks.md: generated from the registry, current, and every YAML example in it is valid."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from runner.block import registry
from runner.blockdoc import block_section, docstring_parts, reference_markdown
from runner.cli import main
from runner.schema import builtin_types

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "blocks.md"


def _builtin_reference() -> str:
    """The reference of the shipped types (plug-ins registered by other tests left out)."""
    text = reference_markdown()
    extra = set(registry()) - set(builtin_types())
    for name in extra:
        text = text.replace(block_section(name, registry()[name]) + "\n", "")
        text = text.replace(f" [`{name}`](#{name})", "").replace(f"[`{name}`](#{name}) ", "")
    return text


def test_committed_reference_is_current():
    assert DOC.read_text(encoding="utf-8") == _builtin_reference(), (
        "run: blockrun blocks --markdown > docs/blocks.md"
    )


def test_cli_prints_it(capsys):
    assert main(["blocks", "--markdown"]) == 0
    assert capsys.readouterr().out.startswith("# Block reference\n")


@pytest.mark.parametrize("name", sorted(builtin_types()))
def test_section_has_equation_ports_params_and_a_valid_example(name):
    cls = registry()[name]
    section = block_section(name, cls)
    summary, _, _ = docstring_parts(cls.__doc__)
    assert summary and summary in section
    d = cls.describe()
    for q in d["inputs"] + d["outputs"]:
        assert re.search(rf"\| `{q['name']}` \| (in|out) \| {re.escape(q['unit'] or 'any')} \|", section)
    for p in d["params"]:
        assert re.search(rf"\| `{p['name']}` \| .* \| {re.escape(p['unit'])} \|", section)
    example = re.search(r"```yaml\n(.*?)```", section, re.DOTALL).group(1)
    blocks = yaml.safe_load(example)
    specs = [b for b in blocks.values() if isinstance(b, dict) and b.get("type") == name]
    assert specs, example
    for spec in specs:
        cls.Params.model_validate(spec.get("params", {}))


def test_docstring_sections_are_split():
    summary, body, sections = docstring_parts(registry()["iso8608_road"].__doc__)
    assert summary.startswith("ISO 8608 random road")
    assert "q' = -2 pi f0 q" in body and "Parameters" in sections and "Examples" in sections
    assert "road_class" not in body  # the Parameters section is a table, not equation text
