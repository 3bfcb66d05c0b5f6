"""runner.yamlio: regular files only, bounded size and node count, duplicate keys, one parse."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import yaml

from runner import yamlio
from runner.errors import DiagramError
from runner.yamlio import LineMap, parse, printable, read_text

BOTH = pytest.mark.parametrize("libyaml", [True, False], ids=["libyaml", "python"])


# ---------------------------------------------------------------------------------------------
# printable
# ---------------------------------------------------------------------------------------------


def test_printable_escapes_control_characters_only():
    assert printable("a\x1b[31mred\x07") == "a\\x1b[31mred\\x07"
    assert printable("line\nnext\ttab\r") == "line\\nnext\\ttab\\r"
    assert printable("\x7f\x85\u202e\u2028") == "\\x7f\\x85\\u202e\\u2028"
    kept = "zs_ddot [m/s²] α β Ωµ é 日本"
    assert printable(kept) == kept
    assert printable(3.5) == "3.5"


def test_printable_output_has_no_control_character():
    every = "".join(chr(i) for i in range(0, 0x250)) + "\u202a\u202b\u202c\u202d\u202e\u2066\u2069"
    out = printable(every)
    assert all(not (ord(c) < 0x20 or 0x7F <= ord(c) <= 0x9F or 0x202A <= ord(c) <= 0x202E) for c in out)


# ---------------------------------------------------------------------------------------------
# Reading files
# ---------------------------------------------------------------------------------------------


def test_reads_a_regular_file(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text("name: x\n")
    assert read_text(f, "d.yaml") == "name: x\n"


def test_a_fifo_is_refused_at_once_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    result: dict = {}

    def go():
        try:
            read_text(fifo, "pipe.yaml")
        except DiagramError as e:
            result["err"] = e

    th = threading.Thread(target=go, daemon=True)
    t0 = time.monotonic()
    th.start()
    th.join(5.0)
    assert not th.is_alive(), "reading a FIFO hung"
    assert time.monotonic() - t0 < 5.0
    err = result["err"]
    assert "FIFO" in str(err) and "not a regular file" in str(err) and err.file == "pipe.yaml"


@pytest.mark.parametrize("dev", ["/dev/zero", "/dev/null"])
def test_devices_are_refused(dev):
    if not Path(dev).exists():
        pytest.skip(f"no {dev}")
    with pytest.raises(DiagramError, match="character device"):
        read_text(dev, dev)


def test_a_folder_is_refused(tmp_path):
    with pytest.raises(DiagramError, match="is a folder"):
        read_text(tmp_path, "x")


def test_size_limit_and_raising_it(tmp_path):
    f = tmp_path / "big.yaml"
    f.write_bytes(b"# " + b"x" * 2000 + b"\nname: x\n")
    with pytest.raises(DiagramError, match="more than the limit") as info:
        read_text(f, "big.yaml", max_bytes=1000)
    assert "raise the input limit" in str(info.value)
    assert read_text(f, "big.yaml", max_bytes=4000).endswith("name: x\n")


def test_default_limit_is_16_mib():
    assert yamlio.MAX_BYTES == 16 * 2**20


def test_sparse_huge_file_is_refused_without_reading(tmp_path):
    f = tmp_path / "sparse.yaml"
    with open(f, "wb") as fh:  # 5 GB apparent size, no data blocks
        fh.truncate(5 * 2**30)
    t0 = time.monotonic()
    with pytest.raises(DiagramError, match="more than the limit"):
        read_text(f, "sparse.yaml")
    assert time.monotonic() - t0 < 2.0


def test_subsystem_problems_are_reported_at_the_parent_key(tmp_path):
    at = {"file": "parent.yaml", "path": "blocks.ctrl.file", "line": 7}
    with pytest.raises(DiagramError) as info:
        read_text(tmp_path / "nope.yaml", "sub/nope.yaml", at=at)
    e = info.value
    assert (e.file, e.path, e.line) == ("parent.yaml", "blocks.ctrl.file", 7)
    assert "subsystem file sub/nope.yaml" in str(e)


def test_not_utf8(tmp_path):
    f = tmp_path / "l1.yaml"
    f.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(DiagramError, match=r"not UTF-8 text \(byte 9\)"):
        read_text(f, "l1.yaml")


# ---------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------

DOC = textwrap.dedent("""\
    name: x
    sim: {t_end: 1.0, dt: 0.01}
    blocks:
      a: {type: step}
      b:
        type: gain
        params: {k: 2.0}
    connections:
      - {from: a.y, to: b.u}
      - from: b.y
        to: c.u
    """)


@BOTH
def test_parse_gives_the_safe_load_data(libyaml):
    assert parse(DOC, "d.yaml", use_libyaml=libyaml).data == yaml.safe_load(DOC)


def test_libyaml_is_used_where_installed():
    p = parse(DOC, "d.yaml")
    assert p.libyaml == yamlio.HAVE_LIBYAML
    assert yaml.__with_libyaml__ == yamlio.HAVE_LIBYAML


@BOTH
def test_line_map_matches_the_text(libyaml):
    lines = parse(DOC, "d.yaml", use_libyaml=libyaml).lines
    text = DOC.splitlines()

    def line_of(prefix):
        return next(i + 1 for i, t in enumerate(text) if t.lstrip().startswith(prefix))

    assert lines.line(("sim", "dt")) == 2
    assert lines.line(("blocks", "b", "params", "k")) == line_of("params:")
    assert lines.line(("blocks", "b", "type")) == line_of("type: gain")
    assert lines.line(("connections", 1)) == line_of("- from: b.y")
    assert lines.line(("connections", 1, "to")) == line_of("to: c.u")
    assert lines.line(("blocks", "nosuch", "x")) == line_of("blocks:")  # the deepest that exists
    assert lines.line(()) == 1
    assert LineMap(None).line(("a",)) is None


def test_the_loader_parses_each_file_once(monkeypatch):
    """The loader's line index is the tree of the one parse (no second, pure-Python compose)."""
    import yaml as _yaml

    from runner import yamlio
    from runner.diagram import load

    calls = []
    real = yamlio.parse
    monkeypatch.setattr(yamlio, "parse", lambda *a, **k: calls.append(a[1]) or real(*a, **k))
    monkeypatch.setattr(_yaml, "compose", lambda *a, **k: pytest.fail("a second parse"))
    text = "name: d\nblocks:\n  a: {type: constant, params: {value: 1.0}}\n"
    system = load(text, label="d.yaml")
    assert calls == ["d.yaml"]
    assert system.name == "d"


@BOTH
@pytest.mark.parametrize(
    "text, path, line, other",
    [
        ("sim:\n  dt: 0.1\n  t_end: 1\n  dt: 0.2\n", "sim.dt", 4, 2),
        ("name: a\nname: b\n", "name", 2, 1),
        ("blocks:\n  g: {type: gain, type: sum}\n", "blocks.g.type", 2, 2),
        ("connections:\n  - {from: a.y, to: b.u}\n  - {from: a.y, from: c.y}\n", "connections[1].from", 3, 3),
        ("m:\n  1: a\n  1.0: b\n", "m.1.0", 3, 2),  # the same key to Python
    ],
)
def test_duplicate_keys_are_errors(libyaml, text, path, line, other):
    with pytest.raises(DiagramError) as info:
        parse(text, "d.yaml", use_libyaml=libyaml)
    e = info.value
    assert e.path == path and e.line == line and e.file == "d.yaml"
    assert "duplicate key" in str(e) and f"also at line {other}" in str(e) and e.suggestion


def test_different_keys_and_merges_are_fine():
    text = "base: &b {k: 1.0, c: 2.0}\ng: {<<: *b, k: 3.0}\n"
    p = parse(text, "d.yaml")
    assert p.data == {"base": {"k": 1.0, "c": 2.0}, "g": {"k": 3.0, "c": 2.0}}
    assert p.lines.line(("g", "k")) == 2


@BOTH
def test_node_limit_stops_a_huge_list_early(libyaml):
    text = "bumps: [" + ", ".join("0.1" for _ in range(5000)) + "]\n"
    assert len(parse(text, "d.yaml", use_libyaml=libyaml).data["bumps"]) == 5000
    with pytest.raises(DiagramError, match="more than 1000 YAML values") as info:
        parse(text, "d.yaml", max_nodes=1000, use_libyaml=libyaml)
    assert info.value.line == 1 and "raise the input limit" in str(info.value)


def test_node_limit_is_counted_not_estimated():
    # 1 mapping + 2 keys + the scalar 1 + 1 list + 3 items = 8 nodes
    text = "a: 1\nb: [1, 2, 3]\n"
    for libyaml in (True, False):
        assert parse(text, "d.yaml", max_nodes=8, use_libyaml=libyaml).data == {"a": 1, "b": [1, 2, 3]}
        with pytest.raises(DiagramError):
            parse(text, "d.yaml", max_nodes=7, use_libyaml=libyaml)


@BOTH
def test_unsafe_tags_are_refused(libyaml):
    with pytest.raises(DiagramError, match="invalid YAML"):
        parse("x: !!python/object/apply:os.system ['true']\n", "d.yaml", use_libyaml=libyaml)


@BOTH
def test_syntax_error_names_the_line(libyaml):
    with pytest.raises(DiagramError) as info:
        parse("a: 1\nb: [1, 2\nc: 3\n", "d.yaml", use_libyaml=libyaml)
    assert info.value.line is not None and "invalid YAML" in str(info.value)


def test_deep_nesting_is_one_error():
    with pytest.raises(DiagramError, match="nested too deeply"):
        parse("[" * 100_000 + "]" * 100_000, "d.yaml", max_nodes=10**6, use_libyaml=False)


def test_empty_document():
    p = parse("", "d.yaml")
    assert p.data is None and p.root is None and p.lines.line(("a",)) is None


def test_control_characters_from_a_value_survive_as_data_and_print_escaped():
    p = parse('name: "\\e[2Jx"\n', "d.yaml")
    assert p.data["name"] == "\x1b[2Jx"
    assert "\x1b" not in printable(p.data["name"])


def test_alias_bomb_is_bounded():
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 9):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        lines.append(f"{cur}: &{cur} [" + ",".join(f"*{prev}" for _ in range(9)) + "]")
    t0 = time.monotonic()
    p = parse("\n".join(lines) + "\n", "bomb.yaml")  # shared nodes: built once, not 9^9 times
    assert time.monotonic() - t0 < 5.0
    assert p.data["i"][0][0] is p.data["h"][0]


def test_parse_file_in_a_fresh_process_reads_a_fifo_quickly(tmp_path):
    fifo = tmp_path / "f.yaml"
    os.mkfifo(fifo)
    code = (
        f"from runner.yamlio import parse_file\ntry:\n    parse_file({str(fifo)!r})\n"
        "except Exception as e:\n    print(e)\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=Path(__file__).parent.parent,
    )
    assert "FIFO" in p.stdout, p.stdout + p.stderr
