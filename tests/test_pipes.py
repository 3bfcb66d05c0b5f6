"""runner.pipes: a command piped into ``head -1`` exits quietly, every time."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
pytestmark = pytest.mark.skipif(shutil.which("head") is None, reason="needs head")

# a listing as long as `blockrun blocks` (a few hundred lines, each written and flushed by print)
LISTING = textwrap.dedent("""\
    import sys
    from runner.pipes import guarded

    def main():
        for i in range(3000):
            print(f"block_type_{i}: a summary line long enough to fill the pipe buffer quickly")
        return 0

    if __name__ == "__main__":
        sys.exit({call})
    """)


def _python_exit_codes(tmp_path: Path, call: str, times: int) -> list[tuple[int, str]]:
    """Run the listing with its stdout a pipe that a reader closes after one line."""
    script = tmp_path / "listing.py"
    script.write_text(LISTING.replace("{call}", call))
    out = []
    for _ in range(times):
        p = subprocess.Popen(
            [sys.executable, str(script)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=ROOT,
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        )
        head = subprocess.run(["head", "-1"], stdin=p.stdout, capture_output=True, timeout=60)
        p.stdout.close()
        err = p.stderr.read().decode()
        rc = p.wait(timeout=60)
        assert head.stdout.startswith(b"block_type_0:")
        out.append((rc, err))
    return out


def test_guarded_listing_into_head_is_quiet_every_time(tmp_path):
    for rc, err in _python_exit_codes(tmp_path, "guarded(main)", 25):
        assert err == "" and rc == 0, (rc, err)


def test_unguarded_listing_does_fail_so_the_test_can(tmp_path):
    results = _python_exit_codes(tmp_path, "main()", 10)
    assert any("BrokenPipeError" in err for _, err in results), results[:2]


def test_guarded_returns_the_commands_exit_code_when_nothing_breaks(capsys):
    from runner.pipes import guarded

    assert guarded(lambda: (print("x"), 3)[1]) == 3
    assert capsys.readouterr().out == "x\n"


def test_the_real_blocks_listing_guarded_into_head(tmp_path):
    """`blockrun blocks | head -1` as the wiring will run it: guarded(runner.cli.main, argv)."""
    script = tmp_path / "list_types_guarded.py"  # not blocks.py: it would shadow the blocks package
    script.write_text(
        "import sys\nfrom runner.cli import main\nfrom runner.pipes import guarded\n"
        "sys.exit(guarded(main, ['blocks']))\n"
    )
    for _ in range(5):
        p = subprocess.Popen(
            [sys.executable, str(script)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=ROOT,
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        )
        head = subprocess.run(["head", "-1"], stdin=p.stdout, capture_output=True, timeout=60)
        p.stdout.close()
        err = p.stderr.read().decode()
        assert p.wait(timeout=60) == 0 and err == "", err
        assert head.stdout.strip()
