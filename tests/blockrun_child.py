"""The real ``blockrun`` command with a fault at a chosen moment (run as a script by
tests/test_run_faults.py, not collected by pytest).

    python tests/blockrun_child.py STAGE ACTION -- BLOCKRUN ARGS...

STAGE: ``midrun`` (half the steps done), ``save`` (results.npz half written), ``commit`` (every
file staged, the commit not begun), ``none``. ACTION: ``wait`` (print ``AT <stage>`` on stderr
and sleep: the parent SIGKILLs), ``int`` (send ourselves SIGINT there, as a late Ctrl-C),
``enospc`` (the write fails with "No space left on device"), ``gate`` (wait until the file
named by ``$BLOCKRUN_GATE`` exists, then go on: the parent fills the disk meanwhile).
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from runner import cli, outdir, results  # noqa: E402


def _fault(stage: str, action: str) -> None:
    print(f"AT {stage}", file=sys.stderr, flush=True)
    if action == "wait":
        time.sleep(600)
    elif action == "int":
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)  # the KeyboardInterrupt arrives here
    elif action == "gate":  # wait until the parent creates the file $BLOCKRUN_GATE, then go on
        gate = Path(os.environ["BLOCKRUN_GATE"])
        while not gate.exists():
            time.sleep(0.05)
    elif action == "enospc":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def main() -> int:
    stage, action, sep, *argv = sys.argv[1:]
    assert sep == "--"
    if stage == "midrun":
        orig_call = cli._Progress.__call__

        def progress(self, k, n):
            if k >= n // 2:
                _fault(stage, action)
            return orig_call(self, k, n)

        cli._Progress.__call__ = progress
    elif stage == "save":
        orig_save = results.Results.save

        def save(self, out_dir):
            path = orig_save(self, out_dir)
            with open(path, "r+b") as f:  # as if the writer were half-way
                f.truncate(path.stat().st_size // 2)
            _fault(stage, action)
            return path

        results.Results.save = save
    elif stage == "commit":
        orig_commit = outdir.OutputFolder.commit

        def commit(self, **meta):
            _fault(stage, action)
            return orig_commit(self, **meta)

        outdir.OutputFolder.commit = commit
    return cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
