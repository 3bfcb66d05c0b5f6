"""The output folder of a run: inside ``--out``, checked before the run, locked, written atomically.

A run writes through one :class:`OutputFolder`::

    folder = resolve_out_dir("out", system.name, args.out)          # refuses ../ and symlinks out
    with OutputFolder(folder, command=sys.argv, overrides=sets, seed=seed, version=__version__,
                      need_bytes=estimate) as out:                   # preflight + lock
        ...simulate...
        with out.open("results.npz") as f:                          # a temporary name, fsync'd
            np.savez(f, ...)
        out.write_json("metrics.json", metrics)
        with out.atomic("fig9.png") as tmp:                         # writers that want a path
            fig.savefig(tmp)
        rrd_tmp = out.reserve("fig9.rrd")   # a long writer: rerun's FileSink writes rrd_tmp ...
        out.done("fig9.rrd")                # ... and it is complete (or out.discard("fig9.rrd"))
        out.commit(status=res.status)       # every file into place, manifest.json, stale files out

What it guarantees:

* **Preflight** (:func:`preflight`): a folder that is a file, cannot be created, is not writable,
  is on a read-only or full device is reported before the simulation, as one
  :class:`OutputFolderError` (a DiagramError: exit code 2).
* **One run per folder** (:class:`FolderLock`): an ``fcntl.flock`` on ``.blockrun.lock`` in the
  folder (:func:`runner.posix.lock_exclusive`: POSIX only, so Linux and macOS, not Windows),
  holding the pid and the command; a second run is refused naming the first. The kernel drops
  the lock when the process ends, however it ends. ``blockrun run``, ``study`` and ``tune`` take it.
* **Nothing half-written**: every file is written under a hidden temporary name in the same folder
  and fsync'd; nothing replaces an earlier file until :meth:`OutputFolder.commit`. Leaving the
  ``with`` block without a commit (an exception, Ctrl-C, a full disk) deletes the temporaries
  and leaves the earlier run's files as they were. A SIGKILL leaves temporaries that the next
  run into the folder removes.
* **Never a mix**: the commit first writes a journal (``.manifest.pending.json``) naming every
  temporary, then renames them into place, removes (or moves aside) the earlier run's files that
  this run did not rewrite, writes ``manifest.json`` and deletes the journal. A run killed between
  the renames is completed by the next one that opens the folder (:func:`recover`).
* **manifest.json**: the files of this run with their size and sha256, the command, the
  overrides, the seed, the version and what the caller adds (``status``); :func:`verify` checks
  a folder against it.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fnmatch
import hashlib
import json
import os
import re
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from .errors import DiagramError
from .posix import lock_exclusive
from .yamlio import printable

__all__ = [
    "LOCK_NAME",
    "MANIFEST",
    "MOVED_DIR",
    "FolderLock",
    "OutputFolder",
    "OutputFolderError",
    "atomic_path",
    "check_name",
    "os_error_message",
    "preflight",
    "recover",
    "resolve_out_dir",
    "stdout_failed",
    "verify",
]

LOCK_NAME = ".blockrun.lock"
MANIFEST = "manifest.json"
PENDING = ".manifest.pending.json"
MOVED_DIR = "earlier-run"
"""Where files of an earlier run without a manifest (today's folders) are moved aside."""

OUTPUT_PATTERNS = ("results.npz", "metrics.json", "*.png", "*.rrd")
"""What blockrun writes; in a folder without manifest.json these are taken as an earlier run's."""

MIN_FREE_BYTES = 1 << 20
PROBE_BYTES = 64 * 1024
_TMP_RE = re.compile(r"^\..+\.tmp-\d+-[0-9a-f]{8}(\.[^./]*)?$")
_RESERVED = {LOCK_NAME, MANIFEST, PENDING, MOVED_DIR}

_fault_hook: Callable[[str, str], None] | None = None
"""Tests set this to pause or die at a stage of the commit (``("replace", name)`` ...)."""


def _hook(stage: str, name: str = "") -> None:
    if _fault_hook is not None:
        _fault_hook(stage, name)


class OutputFolderError(DiagramError):
    """An unusable output folder (exit code 2): ``<folder>: problem; suggestion``."""


# ---------------------------------------------------------------------------------------------
# Names and where the folder is
# ---------------------------------------------------------------------------------------------

MAX_NAME = 100


def check_name(name: Any, what: str = "the diagram name") -> str:
    """``name`` if it is a plain word (letters, digits, underscores, as block names); else ValueError.

    The name becomes the default folder ``out/<name>`` and the file names ``<name>.rrd``,
    ``<name>.png``: no dots (``..``), slashes, spaces or control characters, at most 100 characters.
    Usable as a pydantic ``field_validator`` body (``DiagramSpec.name``).
    """
    if not isinstance(name, str):
        raise ValueError(f"{what} must be a word, not {type(name).__name__}")
    if not name or len(name) > MAX_NAME or not name.replace("_", "a").isalnum():
        raise ValueError(
            f"{what} {printable(name)!r} must be letters, digits and underscores "
            f"(at most {MAX_NAME}; it names the output folder and files)"
        )
    return name


def _inside(path: Path, base: Path) -> bool:
    """True when ``path``, with every symlink resolved, lies in or at ``base`` (resolved)."""
    p, b = os.path.realpath(path), os.path.realpath(base)
    return p == b or p.startswith(b.rstrip(os.sep) + os.sep)


def resolve_out_dir(base: str | Path, name: str, explicit_out: str | Path | None = None) -> Path:
    """The folder a run writes: ``explicit_out`` (``--out``) when given, else ``base/name``.

    ``name`` (the diagram's ``name:``) must pass :func:`check_name`, and ``base/name`` must stay
    inside ``base`` once symlinks are resolved (``out/fig9`` a symlink to ``/etc`` is refused).
    An explicit ``--out`` is the user's own choice of folder and is returned as given.

    Raises
    ------
    OutputFolderError
    """
    if explicit_out is not None:
        return Path(explicit_out)
    try:
        check_name(name)
    except ValueError as e:
        raise OutputFolderError(
            str(e),
            file=str(base),
            suggestion="rename it in the diagram's name:, or give the folder with --out",
        ) from None
    folder = Path(base) / name
    if not _inside(folder, base):
        raise OutputFolderError(
            f"{printable(folder)} leads outside {printable(base)} (to {printable(os.path.realpath(folder))})",
            file=str(base),
            suggestion="remove the symlink, or give the folder with --out",
        )
    return folder


# ---------------------------------------------------------------------------------------------
# Preflight
# ---------------------------------------------------------------------------------------------


def _os_problem(e: OSError) -> tuple[str, str]:
    """(problem, what to do) of an OSError on a path, worded to follow the path."""
    reason = printable(e.strerror or str(e))
    other = "choose another folder with --out"
    if e.errno == errno.EROFS:
        return "is on a read-only file system", other
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"has no space left ({reason})", f"free some space or {other}"
    if e.errno in (errno.EACCES, errno.EPERM):
        return f"is not writable ({reason})", other
    if e.errno == errno.ENOTDIR:
        return "has a parent that is a file, not a folder", other
    return f"cannot be written ({reason})", other


def os_error_message(e: OSError, path: str | Path) -> str:
    """One line for an OSError on ``path``: ``<path> <problem>; <what to do>``."""
    problem, todo = _os_problem(e)
    return f"{printable(path)} {problem}; {todo}"


def stdout_failed(e: OSError) -> str:
    """After a failed write to stdout (``> /dev/full``, a closed pipe): one line to print, exit 1.

    Points the stdout file descriptor at ``/dev/null`` first, so that Python's flush of stdout
    at exit does not fail a second time with a traceback ("Exception ignored ...").
    """
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    reason = printable(e.strerror or str(e))
    return f"cannot write to the standard output ({reason}); write to a file instead (or free some space)"


def _folder_error(e: OSError, folder: Path) -> OutputFolderError:
    problem, todo = _os_problem(e)
    return OutputFolderError(problem, file=str(folder), suggestion=todo)


def preflight(folder: str | Path, need_bytes: int = 0, *, min_free: int = MIN_FREE_BYTES) -> int:
    """Check (and create) the output folder before a run; return its free space in bytes.

    A path that is a file, a folder that cannot be created, is not writable, is on a read-only
    file system, or has less than ``need_bytes + min_free`` free (or cannot take a 64 kB probe
    file) raises :class:`OutputFolderError`. The probe file is removed.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(
            "is a file, not a folder", file=str(folder), suggestion="choose a folder with --out"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _folder_error(e, folder) from None
    probe = folder / f".blockrun-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o600)
        try:
            os.write(fd, b"\0" * PROBE_BYTES)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as e:
        raise _folder_error(e, folder) from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    st = os.statvfs(folder)
    if st.f_flag & getattr(os, "ST_RDONLY", 1):  # pragma: no cover - the probe fails first
        raise OutputFolderError(
            "is on a read-only file system", file=str(folder), suggestion="choose another folder with --out"
        )
    free = st.f_bavail * st.f_frsize
    if free < need_bytes + min_free:
        raise OutputFolderError(
            f"has {free / 1e6:.3g} MB free, the run needs about {(need_bytes + min_free) / 1e6:.3g} MB",
            file=str(folder),
            suggestion="free some space, record less (log:, log_every) or choose another folder with --out",
        )
    return free


# ---------------------------------------------------------------------------------------------
# The lock
# ---------------------------------------------------------------------------------------------


class FolderLock:
    """An exclusive ``flock`` on ``<folder>/.blockrun.lock`` naming its holder (pid and command).

    Refuses at once (no waiting) when another process holds it. The kernel releases a flock when
    its process ends, so a killed run never leaves the folder locked; :meth:`release` also
    removes the file. The lock file a killed run leaves is taken over by the next run.
    """

    def __init__(self, folder: str | Path, command: list[str] | str | None = None):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = " ".join(command) if isinstance(command, (list, tuple)) else (command or "")
        self.fd: int | None = None

    def acquire(self) -> "FolderLock":
        for _ in range(20):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                lock_exclusive(fd)
            except BlockingIOError:
                holder = _holder(fd)
                os.close(fd)
                raise OutputFolderError(
                    f"is in use by another run ({holder})",
                    file=str(self.folder),
                    suggestion="wait for it to finish, or choose another --out",
                ) from None
            try:  # the previous holder may have removed the file between our open and our flock
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"pid {os.getpid()}: {self.command}\n".encode("utf-8", "replace"))
            os.fsync(fd)
            self.fd = fd
            return self
        raise OutputFolderError(
            f"cannot lock {printable(self.folder)}",
            file=str(self.folder),  # pragma: no cover
            suggestion="another process keeps replacing its lock file",
        )

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # while we still hold it: no one else can be between open and flock
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _holder(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 4096).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    return printable(text[:300]) if text else "pid unknown"


# ---------------------------------------------------------------------------------------------
# Atomic files
# ---------------------------------------------------------------------------------------------


def _tmp_name(name: str) -> str:
    stem, dot, ext = name.rpartition(".")
    if not stem:  # no extension
        stem, dot, ext = name, "", ""
    return f".{stem}.tmp-{os.getpid()}-{secrets.token_hex(4)}{dot}{ext}"


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on a folder
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``final``; on success fsync it and ``os.replace`` it into place.

    The temporary keeps the extension (``np.savez`` and ``savefig`` pick the format from it). On
    any exception the temporary is removed and ``final`` is untouched. For a single file outside
    an :class:`OutputFolder` (which defers every replace to its commit).
    """
    final = Path(final)
    tmp = final.with_name(_tmp_name(final.name))
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, final)
        _fsync_dir(final.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def sha256_of(path: Path) -> str:
    """The hex sha256 of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _plain_file_name(name: Any) -> bool:
    """A name of a file directly in the folder: no slashes, no dots in front, not ours."""
    return (
        isinstance(name, str)
        and 0 < len(name) <= 255
        and name == os.path.basename(name)
        and "\\" not in name
        and "\0" not in name
        and not name.startswith(".")
        and name not in _RESERVED
    )


def _write_json_atomic(path: Path, obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1, sort_keys=False, default=str))


def _read_json(path: Path) -> dict | None:
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read(16 << 20).decode("utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# ---------------------------------------------------------------------------------------------
# The folder a run writes
# ---------------------------------------------------------------------------------------------


@dataclass
class _Staged:
    tmp: Path
    done: bool = False


class OutputFolder:
    """The output folder of one run: preflight and lock on entry, staged files, one commit.

    Parameters
    ----------
    path : the folder (from :func:`resolve_out_dir`)
    command : the command line (``sys.argv``), written to the lock file and the manifest
    overrides : the ``--set`` overrides, for the manifest
    seed : the run's seed (or the list of per-variant seeds)
    version : the blockrun version
    base : when given, the folder must (still) lie inside it once created (symlinks resolved)
    need_bytes : the space the run will need (the recorded arrays), checked before the run
    stale : ``"remove"`` (default) or ``"move"``: what becomes of the files of the earlier run
        (as its manifest lists them) that this run does not write. Files in a folder without a
        manifest that look like blockrun's (results.npz, metrics.json, PNGs, .rrd) are moved to
        ``earlier-run/``, never deleted, and only when the folder holds a results.npz (a folder of
        today's blockrun; a PNG of the user's in ``--out .`` stays where it is).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        command: list[str] | None = None,
        overrides: dict[str, Any] | None = None,
        seed: Any = None,
        version: str | None = None,
        base: str | Path | None = None,
        need_bytes: int = 0,
        stale: str = "remove",
    ):
        if stale not in ("remove", "move"):
            raise ValueError("stale must be 'remove' or 'move'")
        self.path = Path(path)
        self.command = [str(c) for c in command] if command is not None else None
        self.overrides = dict(overrides or {})
        self.seed, self.version, self.base = seed, version, base
        self.need_bytes, self.stale = need_bytes, stale
        self._staged: dict[str, _Staged] = {}
        self._lock: FolderLock | None = None
        self.committed = False
        self.recovered = False
        self.free_bytes = 0
        self.manifest: dict[str, Any] | None = None

    # -- entering and leaving --------------------------------------------------------------
    def __enter__(self) -> "OutputFolder":
        self.free_bytes = preflight(self.path, self.need_bytes)
        if self.base is not None and not _inside(self.path, self.base):
            raise OutputFolderError(
                f"{printable(self.path)} leads outside {printable(self.base)}",
                file=str(self.path),
                suggestion="give the folder with --out",
            )
        self._lock = FolderLock(self.path, self.command).acquire()
        try:
            self.recovered = recover(self.path)
            _sweep_temporaries(self.path)
        except BaseException:
            self._lock.release()
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if not self.committed:
                self.abort()
        finally:
            if self._lock is not None:
                self._lock.release()
        return False

    def abort(self) -> None:
        """Delete every staged temporary: the folder keeps the earlier run's files."""
        for name in list(self._staged):
            self.discard(name)

    # -- staging files ----------------------------------------------------------------------
    def path_for(self, name: str) -> Path:
        """The final path of ``name`` (a plain file name in the folder)."""
        if not _plain_file_name(name):
            raise ValueError(f"{name!r} is not a plain file name for the output folder")
        return self.path / name

    def reserve(self, name: str) -> Path:
        """A temporary path that becomes ``name`` at the commit; call :meth:`done` when complete."""
        self._check_open()
        final = self.path_for(name)
        if name in self._staged:
            self.discard(name)
        tmp = final.with_name(_tmp_name(name))
        self._staged[name] = _Staged(tmp)
        return tmp

    def done(self, name: str) -> Path:
        """``name``'s temporary is complete: fsync it (it is moved into place at the commit)."""
        st = self._staged[name]
        if not st.tmp.is_file():
            raise FileNotFoundError(errno.ENOENT, f"{name} was reserved but not written", str(st.tmp))
        _fsync_file(st.tmp)
        st.done = True
        return st.tmp

    def discard(self, name: str) -> None:
        """Forget ``name``: its temporary is deleted, the earlier file (if any) stays."""
        st = self._staged.pop(name, None)
        if st is not None:
            with contextlib.suppress(OSError):
                st.tmp.unlink()

    @contextlib.contextmanager
    def atomic(self, name: str) -> Iterator[Path]:
        """Yield the temporary path of ``name``; complete on success, discarded on any exception."""
        tmp = self.reserve(name)
        try:
            yield tmp
            self.done(name)
        except BaseException:
            self.discard(name)
            raise

    @contextlib.contextmanager
    def open(self, name: str, mode: str = "wb", **kw) -> Iterator[Any]:
        """Yield a file object writing ``name``'s temporary (``np.savez(f, ...)``, ``json.dump``)."""
        if not any(c in mode for c in "wax"):
            raise ValueError("open() is for writing")
        with self.atomic(name) as tmp:
            with open(tmp, mode, **kw) as f:
                yield f
                f.flush()

    def write_bytes(self, name: str, data: bytes) -> None:
        with self.open(name, "wb") as f:
            f.write(data)

    def write_text(self, name: str, text: str) -> None:
        with self.open(name, "w", encoding="utf-8") as f:
            f.write(text)

    def write_json(self, name: str, obj: Any, **kw: Any) -> None:
        """``json.dumps(obj, indent=1, allow_nan=False, **kw)`` into ``name``."""
        kw.setdefault("indent", 1)
        kw.setdefault("allow_nan", False)
        self.write_text(name, json.dumps(obj, **kw))

    @property
    def staged(self) -> list[str]:
        return list(self._staged)

    def _check_open(self) -> None:
        if self._lock is None or self._lock.fd is None:
            raise RuntimeError("use the OutputFolder in a with block")
        if self.committed:
            raise RuntimeError("the OutputFolder is already committed")

    # -- the commit -------------------------------------------------------------------------
    def commit(self, **meta: Any) -> dict[str, Any]:
        """Move every staged file into place, clear the earlier run's other files, write the manifest.

        ``meta`` (``status="ok"``, ``diagram=...``) goes into manifest.json. Files reserved but
        not :meth:`done` are discarded (their earlier versions are treated as stale).

        Returns
        -------
        dict
            The manifest written.
        """
        self._check_open()
        for name in [n for n, s in self._staged.items() if not s.done]:
            self.discard(name)
        files = {
            n: {"bytes": s.tmp.stat().st_size, "sha256": sha256_of(s.tmp)} for n, s in self._staged.items()
        }
        old = _read_json(self.path / MANIFEST)
        remove, move = self._stale(old, set(files))
        manifest = {
            "blockrun": self.version,
            "written": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "command": self.command,
            "overrides": self.overrides,
            "seed": self.seed,
            **meta,
            "files": files,
            "removed": sorted(remove),
            "moved_aside": sorted(move),
        }
        journal = {
            "manifest": manifest,
            "tmp": {n: s.tmp.name for n, s in self._staged.items()},
            "remove": sorted(remove),
            "move": sorted(move),
        }
        _write_json_atomic(self.path / PENDING, journal)
        # from here on the journal owns the temporaries: the commit is decided, and a run killed
        # in the renames below is completed by the next one (recover)
        self._staged.clear()
        self.committed, self.manifest = True, manifest
        _hook("journal")
        try:
            _apply(self.path, journal)
        except KeyboardInterrupt:  # a late Ctrl-C: finish the renames (microseconds), then report it
            _apply(self.path, journal)
            raise
        return manifest

    def _stale(self, old: dict | None, new: set[str]) -> tuple[set[str], set[str]]:
        """(remove, move): earlier files this run does not rewrite."""
        if old is not None and isinstance(old.get("files"), dict):
            listed = {n for n in old["files"] if _plain_file_name(n) and n not in new}
            listed = {n for n in listed if (self.path / n).is_file()}
            return (listed, set()) if self.stale == "remove" else (set(), listed)
        legacy: set[str] = set()
        if not (self.path / "results.npz").is_file():  # not a folder of an earlier blockrun run
            return set(), legacy
        for p in self.path.iterdir():
            if (
                p.is_file()
                and _plain_file_name(p.name)
                and p.name not in new
                and any(fnmatch.fnmatchcase(p.name, pat) for pat in OUTPUT_PATTERNS)
            ):
                legacy.add(p.name)
        return set(), legacy


def _apply(folder: Path, journal: dict) -> None:
    """Carry out a commit journal (again, after a kill: every step may already be done)."""
    for name, tmp in journal["tmp"].items():
        src = folder / tmp
        if src.exists():
            os.replace(src, folder / name)
            _hook("replace", name)
    for name in journal.get("remove", []):
        with contextlib.suppress(FileNotFoundError):
            (folder / name).unlink()
    if journal.get("move"):
        aside = folder / MOVED_DIR
        aside.mkdir(exist_ok=True)
        for name in journal["move"]:
            with contextlib.suppress(FileNotFoundError):
                os.replace(folder / name, aside / name)
    _fsync_dir(folder)
    _hook("manifest")
    _write_json_atomic(folder / MANIFEST, journal["manifest"])
    (folder / PENDING).unlink(missing_ok=True)
    _fsync_dir(folder)


def _journal_ok(folder: Path, journal: Any) -> bool:
    """A journal names plain files and each is there, as the temporary or already in place."""
    if (
        not isinstance(journal, dict)
        or not isinstance(journal.get("tmp"), dict)
        or not isinstance(journal.get("manifest"), dict)
    ):
        return False
    files = journal["manifest"].get("files", {})
    for name, tmp in journal["tmp"].items():
        if not (_plain_file_name(name) and isinstance(tmp, str) and _TMP_RE.match(tmp)):
            return False
        if (folder / tmp).is_file():
            continue
        info = files.get(name, {})
        if not (folder / name).is_file() or sha256_of(folder / name) != info.get("sha256"):
            return False
    lists = [journal.get("remove", []), journal.get("move", [])]
    return all(isinstance(x, list) and all(_plain_file_name(n) for n in x) for x in lists)


def recover(folder: str | Path) -> bool:
    """Complete a commit that a killed run left half-done; True if there was one.

    Call with the folder locked (:class:`OutputFolder` does on entry). A journal whose files are
    all there is carried out; one that is not (someone removed the temporaries) is dropped, and
    :func:`verify` then reports the folder's state.
    """
    folder = Path(folder)
    journal_path = folder / PENDING
    if not journal_path.exists():
        return False
    journal = _read_json(journal_path)
    if _journal_ok(folder, journal):
        _apply(folder, journal)
    else:
        journal_path.unlink()
    return True


def _sweep_temporaries(folder: Path) -> list[str]:
    """Remove temporaries of earlier, dead runs (the caller holds the lock)."""
    gone = []
    for p in folder.iterdir():
        if (_TMP_RE.match(p.name) or p.name.startswith(".blockrun-probe-")) and p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()
                gone.append(p.name)
    return gone


def verify(folder: str | Path) -> list[str]:
    """Problems of a folder against its manifest.json (empty when every file is as listed).

    Reports a missing or unreadable manifest, a journal of an unfinished commit, and every listed
    file that is missing or whose sha256 differs.
    """
    folder = Path(folder)
    problems = []
    if (folder / PENDING).exists():
        problems.append("an unfinished commit (.manifest.pending.json)")
    man = _read_json(folder / MANIFEST)
    if man is None or not isinstance(man.get("files"), dict):
        return problems + ["no readable manifest.json"]
    for name, info in man["files"].items():
        p = folder / name
        if not _plain_file_name(name):
            problems.append(f"{name!r}: not a plain file name")
        elif not p.is_file():
            problems.append(f"{name}: missing")
        elif sha256_of(p) != info.get("sha256"):
            problems.append(f"{name}: differs from the manifest")
    return problems
