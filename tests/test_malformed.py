"""The malformed-diagram corpus: every file in tests/malformed/ is rejected with one clear line.

Each corpus file documents itself in its leading comment lines::

    # problem: what is wrong (free text)
    # path: the YAML path the message must name (`-` when there is none, e.g. a syntax error)
    # expect: a substring the message must contain (repeatable)
    # absent: a substring the message must not contain (repeatable)
    # args: extra command-line arguments that cause the problem (the file itself is then valid)
    # file: the file the message must name, relative to tests/malformed/ (default: this file)

For each file we check the loader (`runner.diagram.load` raises a DiagramError with that path, a
suggestion and the expected words) and the CLI (`blockrun validate FILE` and `blockrun FILE` exit
with code 2, print exactly one line on stderr naming the file and the path, and no traceback).
The valid bases in tests/malformed/valid/ must load and run, so every failure is the one change.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from runner.api import simulate
from runner.cli import main
from runner.diagram import load
from runner.errors import DiagramError

HERE = Path(__file__).parent / "malformed"
CORPUS = sorted(HERE.glob("*.yaml"))
VALID = sorted((HERE / "valid").glob("*.yaml"))


@dataclass
class Expectation:
    file: Path
    problem: str = ""
    path: str | None = None  # "" = the message carries no YAML path
    expect: list[str] = field(default_factory=list)
    absent: list[str] = field(default_factory=list)
    args: list[str] = field(default_factory=list)
    names: str = ""  # the file the message must name

    @classmethod
    def read(cls, file: Path) -> "Expectation":
        e = cls(file=file, names=str(file))
        for raw in file.read_bytes().decode("utf-8", "replace").splitlines():
            if not raw.startswith("#"):
                break
            key, sep, value = raw[1:].strip().partition(":")
            if not sep:
                continue
            value = value.strip()
            if key == "problem":
                e.problem = value
            elif key == "path":
                e.path = "" if value == "-" else value
            elif key == "expect":
                e.expect.append(value)
            elif key == "absent":
                e.absent.append(value)
            elif key == "args":
                e.args = shlex.split(value)
            elif key == "file":
                e.names = value if value.startswith("<") else str(HERE / value)
        return e


def _id(p: Path) -> str:
    return p.stem


def test_corpus_is_large_and_self_documenting():
    assert len(CORPUS) >= 20
    for f in CORPUS:
        e = Expectation.read(f)
        assert e.problem, f"{f.name}: no '# problem:' line"
        assert e.path is not None, f"{f.name}: no '# path:' line"
        assert e.expect, f"{f.name}: no '# expect:' line"


@pytest.mark.parametrize("file", VALID, ids=_id)
def test_valid_bases_load_and_run(file):
    res = simulate(file)
    assert res.ok, res.message
    assert np.all(np.isfinite(res["i.y"]))


def test_valid_base_values():
    """The base the corpus mutates is what it says: i integrates 2 * step -> i.y = 2 t."""
    res = simulate(HERE / "valid" / "base.yaml")
    np.testing.assert_allclose(res["i.y"][:, 0], 2.0 * res.t, rtol=0, atol=1e-12)
    res = simulate(HERE / "valid" / "with_sub.yaml")  # the parent overrides the inner k to 3
    np.testing.assert_allclose(res["i.y"][:, 0], 3.0 * res.t, rtol=0, atol=1e-12)


@pytest.mark.parametrize("file", [f for f in CORPUS if not Expectation.read(f).args], ids=_id)
def test_loader_rejects(file):
    e = Expectation.read(file)
    with pytest.raises(DiagramError) as info:
        load(file, label=str(file))
    err = info.value
    msg = str(err)
    assert err.exit_code == 2
    assert "\n" not in msg
    assert err.path == e.path, f"{file.name}: path {err.path!r}, expected {e.path!r}: {msg}"
    assert err.suggestion, f"{file.name}: no suggestion: {msg}"
    assert err.file == e.names, f"{file.name}: names file {err.file!r}, expected {e.names!r}"
    for s in e.expect:
        assert s in msg, f"{file.name}: {s!r} not in {msg!r}"
    for s in e.absent:
        assert s not in msg, f"{file.name}: {s!r} should not be in {msg!r}"


def _check_cli_line(e: Expectation, rc: int, out: str, errtext: str) -> None:
    name = e.file.name
    assert rc == 2, f"{name}: exit code {rc}; stderr: {errtext}"
    assert "Traceback" not in errtext + out
    lines = errtext.splitlines()
    assert len(lines) == 1, f"{name}: {len(lines)} lines on stderr: {errtext!r}"
    line = lines[0]
    assert line.startswith("error: "), line
    assert e.names in line, f"{name}: the message does not name {e.names}: {line}"
    if e.path:
        assert f" {e.path}: " in line, f"{name}: the message does not name the path {e.path}: {line}"
    assert "; " in line and line.rsplit("; ", 1)[1].strip(), f"{name}: no suggestion: {line}"
    for s in e.expect:
        assert s in line, f"{name}: {s!r} not in {line!r}"
    for s in e.absent:
        assert s not in line, f"{name}: {s!r} should not be in {line!r}"


@pytest.mark.parametrize("file", CORPUS, ids=_id)
def test_cli_validate_exits_2_with_one_line(file, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written (or executed) anywhere
    e = Expectation.read(file)
    rc = main(["validate", str(file), *e.args])
    cap = capsys.readouterr()
    _check_cli_line(e, rc, cap.out, cap.err)
    assert cap.out == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("file", CORPUS, ids=_id)
def test_cli_run_exits_2_with_one_line(file, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    e = Expectation.read(file)
    rc = main([str(file), "--no-rerun", "--no-plots", "--out", str(tmp_path / "out"), *e.args])
    cap = capsys.readouterr()
    _check_cli_line(e, rc, cap.out, cap.err)
    assert not (tmp_path / "out").exists(), "a rejected diagram must not write results"
    assert list(tmp_path.iterdir()) == []
