"""A child process for the fault tests of runner.outdir (run as a script, not collected by pytest).

    python tests/outdir_child.py write FOLDER TAG [--stop-at STAGE] [--signal KILL|INT] [--size N]
    python tests/outdir_child.py hold FOLDER

``write`` writes the files of one run tagged ``TAG`` through an OutputFolder: results.npz (one
array of ``N`` values, all equal to the tag's number), metrics.json, a PNG-like file and an .rrd
written through ``reserve``/``done`` as rerun's file sink does, then commits. With ``--stop-at``
it announces ``AT <stage>`` on stdout and then sleeps (the parent SIGKILLs it) or sends itself
SIGINT (``--signal INT``). Stages: ``midwrite`` (half of results.npz written), ``staged`` (every
file written, before the commit), and the commit's own ``journal``, ``replace`` (after the first
rename) and ``manifest``.

``hold`` takes the folder's lock, prints ``LOCKED`` and sleeps.
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from runner import outdir  # noqa: E402
from runner.outdir import OutputFolder  # noqa: E402


def tag_value(tag: str) -> float:
    return float(sum(ord(c) for c in tag))


def npz_bytes(tag: str, size: int) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, t=np.arange(size, dtype=float), x=np.full(size, tag_value(tag)))
    return buf.getvalue()


def stop(args, stage: str) -> None:
    if args.stop_at != stage:
        return
    print(f"AT {stage}", flush=True)
    if args.signal == "INT":
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)  # the KeyboardInterrupt arrives here
    else:
        time.sleep(600)  # the parent kills us


def write(args) -> int:
    first = []

    def hook(stage: str, name: str) -> None:
        if stage == "replace":
            if first:
                return
            first.append(name)
        stop(args, stage)

    outdir._fault_hook = hook
    with OutputFolder(
        args.folder, command=["blockrun", "run", args.tag], overrides={"g.k": 2.0}, seed=7, version="test"
    ) as out:
        data = npz_bytes(args.tag, args.size)
        with out.open("results.npz") as f:
            half = len(data) // 2
            f.write(data[:half])
            f.flush()
            stop(args, "midwrite")
            f.write(data[half:])
        out.write_json("metrics.json", {"tag": args.tag})
        if not args.no_plots:
            with out.atomic("run.png") as tmp:
                tmp.write_bytes(f"png of {args.tag}".encode())
        rrd = out.reserve("run.rrd")
        rrd.write_bytes(f"rrd of {args.tag}".encode() * 100)
        out.done("run.rrd")
        stop(args, "staged")
        out.commit(status="ok", tag=args.tag)
    print("COMMITTED", flush=True)
    return 0


def hold(args) -> int:
    with OutputFolder(args.folder, command=["blockrun", "hold"]):
        print("LOCKED", flush=True)
        time.sleep(600)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["write", "hold"])
    ap.add_argument("folder")
    ap.add_argument("tag", nargs="?", default="A")
    ap.add_argument("--stop-at")
    ap.add_argument("--signal", choices=["KILL", "INT"], default="KILL")
    ap.add_argument("--size", type=int, default=200_000)
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args()
    return write(args) if args.mode == "write" else hold(args)


if __name__ == "__main__":
    sys.exit(main())
