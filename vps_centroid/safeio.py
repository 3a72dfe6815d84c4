"""Reading files people hand us without hanging, without running out of memory, and with
one clear line when the file is not what it should be.

Every file the package reads by name (target YAML, camera YAML, rosbag2 ``metadata.yaml``,
image files) goes through :func:`checked_open`: the path is ``os.stat``-ed first, so a
FIFO, a character device (``/dev/zero``), a socket or a directory is refused *before* it is
opened (opening a FIFO blocks until a writer appears; reading ``/dev/zero`` never ends);
the file is then opened with ``O_NONBLOCK`` and ``fstat``-ed again (a path swapped
between the two calls is caught), and never more than ``max_bytes`` are read.

YAML goes through :func:`safe_yaml_load`: PyYAML's safe loader (no Python tags), on a
text of bounded size, after a check of the *expanded* size of the node graph (aliases
make a 400-byte "billion laughs" file describe 10^9 nodes; PyYAML shares them, but any
code that walks or prints the result does not), and of recursive aliases. Errors quote
at most :data:`QUOTE_CHARS` characters of any value.

Written by hand: PyYAML has no limit on alias expansion, and the standard library has no
"open only if regular" call.
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from .errors import VpsError

__all__ = ["checked_open", "read_bytes", "read_text", "safe_yaml_load", "load_yaml_file", "short_repr",
           "MAX_YAML_BYTES", "MAX_YAML_NODES", "QUOTE_CHARS"]

#: largest YAML file read (bytes): a target or camera file is well under 10 kB
MAX_YAML_BYTES = 1 << 20
#: largest YAML node graph after alias expansion (nodes)
MAX_YAML_NODES = 100_000
#: deepest nesting of a YAML document (flow brackets, or indentation in characters):
#: PyYAML's scanner is quadratic in it (1,000 nested brackets took 4 s)
MAX_YAML_DEPTH = 64
MAX_YAML_INDENT = 256
#: longest quote of a bad value in an error message (characters)
QUOTE_CHARS = 80

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def short_repr(value, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, without building a huge repr first
    (containers are summarised by type and length)."""
    if isinstance(value, (list, tuple, dict, set)):
        return f"a {type(value).__name__} of {len(value)} item(s)"
    text = repr(value) if not isinstance(value, str) or len(value) <= 4 * limit else repr(value[: 4 * limit])
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _kind(mode: int) -> str | None:
    for test, name in _KINDS:
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) else "not a regular file"


def checked_open(path, what: str, error: type[VpsError], *, max_bytes: int, allow_empty: bool = False):
    """Open a regular file for binary reading, or raise ``error`` with one line.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is, for the message ("target file", "image file").
    error : a VpsError subclass
    max_bytes : int
        Larger files are refused.
    allow_empty : bool

    Returns
    -------
    (file object, size in bytes)
    """
    p = str(path)
    name = f"{what} {p!r}" if len(p) <= 200 else f"{what} {p[:200]!r}..."
    try:
        st = os.stat(p)
    except OSError as exc:
        why = "it does not exist" if exc.errno == errno.ENOENT else (exc.strerror or str(exc)).lower()
        if exc.errno == errno.ENOENT and os.path.islink(p):
            why = "it is a broken symbolic link"
        raise error(f"cannot read {name}: {why}") from None
    kind = _kind(st.st_mode)
    if kind is not None:
        raise error(f"{name} is {kind}, not a file")
    if st.st_size > max_bytes:
        raise error(f"{name} is {st.st_size} bytes, more than the {max_bytes} read for a {what}")
    if st.st_size == 0 and not allow_empty:
        raise error(f"{name} is empty (0 bytes)")
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"cannot read {name}: {(exc.strerror or str(exc)).lower()}") from None
    try:
        st2 = os.fstat(fd)
        kind = _kind(st2.st_mode)
        if kind is not None:
            raise error(f"{name} is {kind}, not a file")
        return os.fdopen(fd, "rb"), st2.st_size
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path, what: str, error: type[VpsError], *, max_bytes: int, allow_empty: bool = False) -> bytes:
    """The whole content of a regular file of at most ``max_bytes`` (see :func:`checked_open`)."""
    f, _ = checked_open(path, what, error, max_bytes=max_bytes, allow_empty=allow_empty)
    with f:
        try:
            data = f.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"cannot read {what} {str(path)!r}: {(exc.strerror or str(exc)).lower()}") from None
    if len(data) > max_bytes:
        raise error(f"{what} {str(path)!r} grew past {max_bytes} bytes while being read")
    return data


_BOMS = ((b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe\x00\x00", "UTF-32"), (b"\xfe\xff", "UTF-16"),
         (b"\xff\xfe", "UTF-16"))


def read_text(path, what: str, error: type[VpsError], *, max_bytes: int = MAX_YAML_BYTES) -> str:
    """A UTF-8 text file (a UTF-8 byte-order mark is allowed); UTF-16/32 and binary files
    are refused with the reason."""
    data = read_bytes(path, what, error, max_bytes=max_bytes)
    for bom, enc in _BOMS:
        if data.startswith(bom):
            raise error(f"{what} {str(path)!r} is {enc} text: save it as UTF-8")
    if data[:4].count(b"\x00") >= 1 and len(data) >= 2 and (data[0] == 0 or data[1] == 0):
        raise error(f"{what} {str(path)!r} looks like UTF-16/32 or binary (NUL bytes): save it as UTF-8 text")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not UTF-8 text (byte {exc.start}: {data[exc.start:exc.start + 1]!r})"
                    ) from None
    if "\x00" in text:
        raise error(f"{what} {str(path)!r} holds NUL characters: not a text file")
    return text


def _yaml_problem(exc) -> str:
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc).splitlines()[0]
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(str(problem).split())[:160] + where


def _expanded_size(root, limit: int) -> int:
    """Nodes of the graph under ``root`` with every alias expanded (stops past ``limit``);
    raises ValueError on a recursive alias."""
    from yaml.nodes import MappingNode, SequenceNode

    memo: dict[int, int] = {}
    active: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            active.discard(key)
            if isinstance(node, SequenceNode):
                kids = node.value
            elif isinstance(node, MappingNode):
                kids = [n for kv in node.value for n in kv]
            else:
                kids = []
            total = 1 + sum(memo[id(k)] for k in kids)
            memo[key] = min(total, limit + 1)
            continue
        if key in memo:
            continue
        if key in active:
            raise ValueError("a recursive alias (a node that contains itself)")
        active.add(key)
        stack.append((node, True))
        if isinstance(node, SequenceNode):
            stack.extend((k, False) for k in node.value if id(k) not in memo)
        elif isinstance(node, MappingNode):
            stack.extend((k, False) for kv in node.value for k in kv if id(k) not in memo)
    return memo[id(root)]


def safe_yaml_load(text: str, what: str, error: type[VpsError], *, max_nodes: int = MAX_YAML_NODES):
    """Parse YAML with PyYAML's safe loader after checking the alias-expanded size.

    Raises ``error`` with one line for invalid YAML, unknown tags (``!!python/object``),
    more than ``max_nodes`` nodes after alias expansion, recursive aliases and nesting
    too deep for the parser.
    """
    import yaml

    depth = deepest = 0
    quote = ""
    for ch in text:                       # a linear pre-check; quotes are skipped roughly
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
        elif ch == "\n":
            quote = ""
    indent = max((len(ln) - len(ln.lstrip(" ")) for ln in text.splitlines()), default=0)
    if deepest > MAX_YAML_DEPTH or indent > MAX_YAML_INDENT:
        raise error(f"{what} is nested too deeply to be a YAML document we read "
                    f"(more than {MAX_YAML_DEPTH} levels or {MAX_YAML_INDENT} spaces of indentation)")
    try:
        loader = yaml.SafeLoader(text)         # its reader refuses control characters here
    except yaml.YAMLError as exc:
        raise error(f"{what} is not valid YAML: {_yaml_problem(exc)}") from None
    try:
        try:
            node = loader.get_single_node()
        except yaml.YAMLError as exc:
            raise error(f"{what} is not valid YAML: {_yaml_problem(exc)}") from None
        except RecursionError:
            raise error(f"{what} is nested too deeply to be a YAML document we read") from None
        if node is None:
            return None
        try:
            size = _expanded_size(node, max_nodes)
        except ValueError as exc:
            raise error(f"{what} is refused: {exc}") from None
        if size > max_nodes:
            raise error(f"{what} is refused: its aliases expand to more than {max_nodes} YAML nodes "
                        "(a 'billion laughs' file?)")
        try:
            return loader.construct_document(node)
        except yaml.YAMLError as exc:
            raise error(f"{what} is not valid YAML: {_yaml_problem(exc)}") from None
        except RecursionError:
            raise error(f"{what} is nested too deeply to be a YAML document we read") from None
    finally:
        loader.dispose()


def load_yaml_file(path, what: str, error: type[VpsError], *, max_bytes: int = MAX_YAML_BYTES,
                   max_nodes: int = MAX_YAML_NODES):
    """:func:`read_text` then :func:`safe_yaml_load`; the messages name the file."""
    text = read_text(path, what, error, max_bytes=max_bytes)
    return safe_yaml_load(text, f"{what} {str(Path(path))!r}", error, max_nodes=max_nodes)
