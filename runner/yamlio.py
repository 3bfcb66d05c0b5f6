"""Strict, bounded, safe YAML input: one parse gives the data and a YAML path -> line map.

What a diagram or subsystem file must pass before the schema sees it:

* it is a regular file (a FIFO, a device or a folder is refused at once, without reading:
  :func:`read_text` stats before it opens, and opens with ``O_NONBLOCK``);
* it is at most ``max_bytes`` long (default :data:`MAX_BYTES`, 16 MiB) and UTF-8 text;
* it holds at most ``max_nodes`` YAML nodes (default :data:`MAX_NODES`), counted while composing,
  so a huge list stops early instead of filling the memory;
* no mapping repeats a key (``dt:`` twice is an error naming both lines);
* only the safe tags (``yaml.SafeLoader``'s constructors): no Python objects, no code.

PyYAML's C parser (libyaml) is used where it is installed, with the same checks (the counting
composer and the duplicate check are Python on top of the C event stream); otherwise the pure
Python parser. :func:`parse` composes the node tree once and builds the data from that same tree;
:class:`LineMap` answers ``line(("blocks", "eso", "params", "b0"))`` from it, with the interface
of the loader's ``_Lines``.

:func:`printable` escapes control characters for terminal output.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from .errors import DiagramError

__all__ = [
    "MAX_BYTES",
    "MAX_NODES",
    "LineMap",
    "Parsed",
    "parse",
    "parse_file",
    "printable",
    "read_text",
    "HAVE_LIBYAML",
]

MAX_BYTES = 16 * 1024 * 1024
"""Largest diagram or subsystem file read (bytes); raise it with ``max_bytes``."""

MAX_NODES = 250_000
"""Most YAML nodes (scalars, lists, mappings) one file may hold; raise it with ``max_nodes``."""

try:  # libyaml's parser, when PyYAML was built with it
    from yaml._yaml import CParser as _CParser  # noqa: PLC2701

    HAVE_LIBYAML = True
except ImportError:  # pragma: no cover - depends on the PyYAML build
    _CParser = None
    HAVE_LIBYAML = False


# ---------------------------------------------------------------------------------------------
# Printing input safely
# ---------------------------------------------------------------------------------------------

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
_BIDI = set(range(0x202A, 0x202F)) | set(range(0x2066, 0x206A)) | {0x2028, 0x2029, 0x200E, 0x200F}


def printable(text: Any) -> str:
    """``text`` with control characters escaped, safe to write to a terminal.

    C0 controls (ESC, BEL, backspace, ``\\n`` ...), DEL, C1 controls (U+0080-U+009F), the Unicode
    line separators and the bidirectional overrides become ``\\x1b``, ``\\n``, ``\\u202e`` ...;
    everything else (accents, Greek letters, units) is kept.

    Parameters
    ----------
    text : Any
        What to print; non-strings are converted with ``str``.

    Returns
    -------
    str
    """
    s = str(text)
    out = []
    for ch in s:
        o = ord(ch)
        if ch in _NAMED:
            out.append(_NAMED[ch])
        elif o < 0x20 or o == 0x7F or 0x80 <= o <= 0x9F:
            out.append(f"\\x{o:02x}")
        elif o in _BIDI:
            out.append(f"\\u{o:04x}")
        else:
            out.append(ch)
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# Reading a file: regular, bounded, never blocking
# ---------------------------------------------------------------------------------------------

_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a folder"),
)


def _kind(mode: int) -> str | None:
    """What a non-regular file is, or None for a regular file."""
    for test, what in _KINDS:
        if test(mode):
            return what
    return None if stat.S_ISREG(mode) else "not a regular file"


def _mib(n: int) -> str:
    return f"{n / 2**20:.3g} MiB"


class UnreadableFile(Exception):
    """What :func:`read_bounded` refuses: ``reason`` is ``"path"`` (missing, unreadable),
    ``"kind"`` (a folder, FIFO, device ...) or ``"size"`` (above the limit)."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.message, self.reason = message, reason


def read_bounded(path: str | Path, what: str, max_bytes: int) -> tuple[bytes, tuple]:
    """(the bytes, the file's identity ``(dev, ino, size, mtime_ns)``) of a regular file of at most
    ``max_bytes``; anything else raises :class:`UnreadableFile`, its message naming ``what``.

    The file is stat'ed before it is opened (a FIFO or device is refused without reading), opened
    with ``O_NONBLOCK`` (a FIFO swapped in between does not hang the open) and checked again with
    ``fstat`` on the open descriptor; at most ``max_bytes + 1`` bytes are ever read. Diagram files
    and data files (``from_file``) are read through it.
    """

    def check(st: os.stat_result) -> None:
        kind = _kind(st.st_mode)
        if kind is not None:
            raise UnreadableFile(f"{what} is {kind}, not a regular file", "kind")
        if st.st_size > max_bytes:
            raise UnreadableFile(
                f"{what} is {_mib(st.st_size)}, more than the limit of {_mib(max_bytes)}", "size"
            )

    def cannot(e: BaseException) -> UnreadableFile:
        return UnreadableFile(f"cannot read {what} ({getattr(e, 'strerror', None) or e})", "path")

    try:
        check(os.stat(path))
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the path
        raise cannot(e) from None
    flags = (
        os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    )
    try:
        fd = os.open(path, flags)
    except OSError as e:
        raise cannot(e) from None
    try:
        st = os.fstat(fd)
        check(st)  # the file opened is the file checked
        chunks, total = [], 0
        while total <= max_bytes:
            try:
                b = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            except BlockingIOError:  # pragma: no cover - a regular file never blocks
                break
            except OSError as e:
                raise cannot(e) from None
            if not b:
                break
            chunks.append(b)
            total += len(b)
    finally:
        os.close(fd)
    if total > max_bytes:  # it grew while we read
        raise UnreadableFile(f"{what} is {_mib(total)}, more than the limit of {_mib(max_bytes)}", "size")
    return b"".join(chunks), (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


_YAML_HINTS = {
    "path": "check the path",
    "kind": "give the path of a YAML file",
    "size": "a diagram is a few kB; raise the input limit if this one really is that large",
}


def read_bytes(path: str | Path, label: str, *, at: dict | None = None, max_bytes: int = MAX_BYTES) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (:func:`read_bounded`); anything else
    is a DiagramError.

    Parameters
    ----------
    path : path of the file
    label : how messages name it (the path as the user wrote it)
    at : where to report problems (``{"file": ..., "path": ..., "line": ...}`` of the parent's
        ``file:`` key for a subsystem); default ``{"file": label}``
    max_bytes : the size limit
    """
    where = at or {"file": label}
    what = f"subsystem file {printable(label)}" if at else "the file"
    try:
        return read_bounded(path, what, max_bytes)[0]
    except UnreadableFile as e:
        raise DiagramError(e.message, suggestion=_YAML_HINTS[e.reason], **where) from None


def read_text(path: str | Path, label: str, *, at: dict | None = None, max_bytes: int = MAX_BYTES) -> str:
    """:func:`read_bytes` decoded as UTF-8: a drop-in for the loader's ``_read_text``.

    Raises
    ------
    DiagramError
        Not a regular file, too large, unreadable or not UTF-8 (the message names the byte).
    """
    raw = read_bytes(path, label, at=at, max_bytes=max_bytes)
    where = at or {"file": label}
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        what = f"subsystem file {printable(label)}" if at else "the file"
        raise DiagramError(
            f"{what} is not UTF-8 text (byte {e.start})", suggestion="save it as UTF-8 YAML", **where
        ) from None


# ---------------------------------------------------------------------------------------------
# Parsing: count nodes, refuse duplicate keys, build the data from the one node tree
# ---------------------------------------------------------------------------------------------


class _TooManyNodes(Exception):
    def __init__(self, line: int):
        self.line = line


class _CountingComposer(Composer):
    """PyYAML's composer, stopping once the document holds more than ``max_nodes`` nodes."""

    max_nodes = MAX_NODES

    def compose_node(self, parent, index):
        self.node_count = getattr(self, "node_count", 0) + 1
        if self.node_count > self.max_nodes:
            raise _TooManyNodes(self.peek_event().start_mark.line + 1)
        return super().compose_node(parent, index)


def _loader_class(use_libyaml: bool) -> type:
    """A loader class: counting composer + safe constructor, over the C or the Python parser."""
    if use_libyaml and _CParser is not None:

        class _CLoader(_CountingComposer, _CParser, SafeConstructor, Resolver):
            def __init__(self, stream):
                _CParser.__init__(self, stream)
                SafeConstructor.__init__(self)
                Resolver.__init__(self)
                _CountingComposer.__init__(self)

        return _CLoader

    class _PyLoader(_CountingComposer, yaml.SafeLoader):
        pass

    return _PyLoader


_LOADERS = {flag: _loader_class(flag) for flag in (True, False)}


@dataclass
class Parsed:
    """The result of :func:`parse`: the data, the composed node tree and its line map."""

    data: Any
    root: yaml.Node | None
    lines: "LineMap"
    libyaml: bool  # which parser read it


def _fmt_path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _key_of(node: yaml.Node, keys: SafeConstructor) -> Any:
    """A scalar key as Python builds it (``1`` and ``1.0`` are the same key); None if not scalar."""
    if not isinstance(node, yaml.ScalarNode):
        return None
    try:
        k = keys.construct_object(node, deep=True)
    except yaml.YAMLError:
        return ("<scalar>", node.tag, node.value)
    try:
        hash(k)
    except TypeError:
        return ("<scalar>", node.tag, node.value)
    return k


def _check_duplicates(root: yaml.Node, label: str) -> None:
    """Refuse a mapping that repeats a key (before construction, with the YAML path)."""
    seen: set[int] = set()
    keys = SafeConstructor()  # builds the scalar keys only
    stack: list[tuple[yaml.Node, tuple]] = [(root, ())]
    while stack:
        node, loc = stack.pop()
        if id(node) in seen:  # an alias: walked once
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for k, v in node.value:
                if k.tag == "tag:yaml.org,2002:merge":
                    stack.append((v, loc))
                    continue
                key = _key_of(k, keys)
                part = str(k.value) if isinstance(k, yaml.ScalarNode) else "?"
                if key is not None:
                    if key in first:
                        raise DiagramError(
                            f"duplicate key {printable(part)!r} (also at line {first[key]})",
                            file=label,
                            path=_fmt_path(loc + (part,)),
                            line=k.start_mark.line + 1,
                            suggestion="keep one of them: YAML would silently use the last",
                        )
                    first[key] = k.start_mark.line + 1
                stack.append((v, loc + (part,)))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((v, loc + (i,)) for i, v in enumerate(node.value))


def parse(text: str, label: str, *, max_nodes: int = MAX_NODES, use_libyaml: bool = True) -> Parsed:
    """Parse one YAML document safely and strictly.

    Parameters
    ----------
    text : the YAML text
    label : the file name for messages
    max_nodes : most nodes the document may hold (counted while composing)
    use_libyaml : use PyYAML's C parser when it is installed (same checks either way)

    Returns
    -------
    Parsed
        ``data`` (plain dicts, lists and scalars), ``root`` (the node tree, None for an empty
        document) and ``lines`` (a :class:`LineMap`).

    Raises
    ------
    DiagramError
        Invalid YAML (with the line), a duplicate key (with its YAML path and both lines), more
        than ``max_nodes`` nodes, or nesting too deep.
    """
    cls = _LOADERS[bool(use_libyaml and HAVE_LIBYAML)]
    loader = cls(text)
    loader.max_nodes = max_nodes
    try:
        root = loader.get_single_node()
        if root is not None:
            _check_duplicates(root, label)
        data = loader.construct_document(root) if root is not None else None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        lines = text.splitlines()
        bad = lines[mark.line] if mark is not None and mark.line < len(lines) else ""
        if "\t" in bad[: mark.column + 1] if mark is not None else False:
            raise DiagramError(
                f"invalid YAML: a tab character (column {bad.index(chr(9)) + 1}); YAML indents with spaces only",
                file=label,
                line=mark.line + 1,
                suggestion="replace the tab with spaces (set your editor to insert spaces)",
            ) from None
        raise DiagramError(
            f"invalid YAML: {printable(problem)}",
            file=label,
            line=mark.line + 1 if mark else None,
            suggestion="fix the YAML syntax",
        ) from None
    except _TooManyNodes as e:
        raise DiagramError(
            f"the file holds more than {max_nodes} YAML values",
            file=label,
            line=e.line,
            suggestion="a diagram needs far fewer; use a range {start, stop, num} for long "
            "sweeps, or raise the input limit",
        ) from None
    except RecursionError:
        raise DiagramError(
            "the YAML is nested too deeply",
            file=label,
            suggestion="a diagram needs only a few levels of nesting",
        ) from None
    finally:
        loader.dispose()
    return Parsed(data=data, root=root, lines=LineMap(root), libyaml=cls is _LOADERS[True] and HAVE_LIBYAML)


def parse_file(
    path: str | Path,
    label: str | None = None,
    *,
    at: dict | None = None,
    max_bytes: int = MAX_BYTES,
    max_nodes: int = MAX_NODES,
) -> tuple[Parsed, str]:
    """:func:`read_text` then :func:`parse`: ``(parsed, text)``."""
    label = label if label is not None else str(path)
    text = read_text(path, label, at=at, max_bytes=max_bytes)
    return parse(text, label, max_nodes=max_nodes), text


class LineMap:
    """YAML path -> line number (1-based), from a composed node tree.

    The same interface as the loader's ``_Lines``: ``line(("blocks", "eso", "type"))`` is the line
    of the deepest key of the path that exists (the document's first line if none does), or None
    without a tree. Where a key appears twice (a merge ``<<:`` and an explicit key) the explicit,
    later one wins, as in the data.
    """

    def __init__(self, root: yaml.Node | None):
        self.root = root

    @classmethod
    def from_text(cls, text: str, label: str = "<yaml>", **kw) -> "LineMap":
        """The line map of ``text`` (parses it; prefer ``parse(...).lines`` to parse once)."""
        try:
            return parse(text, label, **kw).lines
        except DiagramError:
            return cls(None)

    def line(self, loc) -> int | None:
        node = self.root
        if node is None:
            return None
        best = node.start_mark.line + 1
        for part in loc:
            nxt = None
            if isinstance(node, yaml.MappingNode):
                for k, v in node.value:
                    if getattr(k, "value", None) == str(part):
                        nxt, best = v, k.start_mark.line + 1  # keep the last match
            elif (
                isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value)
            ):
                nxt = node.value[part]
                best = nxt.start_mark.line + 1
            if nxt is None:
                break
            node = nxt
        return best
