"""Validation helpers shared by the layers' boundaries, one per concern. Each raises through the
layer's own error type: `error(message, line, col)` builds it (a TaskFileError, SceneFileError,
ModelFileError …), so the messages keep the layer's format.

- `read_text_file`: a file given by name must be a regular file under a size cap (a named pipe,
  a device or a directory is refused by `os.stat` before it is opened, so nothing blocks or reads
  forever), read as UTF-8 with an optional byte-order mark.
- `refuse_invisible`: control, format (bidirectional overrides, zero-width), private-use,
  unassigned, line/paragraph-separator and non-ASCII space characters, by code point, line, column.
- `did_you_mean`: the " (did you mean 'x'?)" hint of an unknown name.
- `IDENTIFIER`: the one rule for names in scene files and the task language.
"""

from __future__ import annotations

import difflib
import os
import re
import stat
import unicodedata

IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")  # ASCII: a look-alike letter cannot alias a name
_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a named pipe"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    for test, what in _KINDS:
        if test(mode):
            return what
    return "not a regular file"


def check_regular_file(path, max_bytes: int, error, what: str = "file") -> int:
    """The size of `path` after checking, without opening it, that it is a regular file (symbolic
    links followed) of at most `max_bytes` bytes. error(message, line, col) → the exception."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise error(f"cannot read the {what}: {err.strerror}", 0, 0) from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"the {what} is {file_kind(st.st_mode)}, expected a regular file", 0, 0)
    if st.st_size > max_bytes:
        raise error(f"the {what} is larger than the cap of {max_bytes} bytes ({st.st_size} bytes)", 1, 1)
    return st.st_size


def read_text_file(path, max_bytes: int, error, what: str = "file") -> str:
    """The text of a regular file of at most `max_bytes` bytes, UTF-8 with or without a leading
    byte-order mark (U+FEFF, removed). At most max_bytes + 1 bytes are read, so a file that grows
    while it is read is refused too."""
    check_regular_file(path, max_bytes, error, what)
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise error(f"the {what} is larger than the cap of {max_bytes} bytes (read beyond it)", 1, 1)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise error(f"not UTF-8 text ({err.reason} at byte {err.start})", line, col) from None
    return text


def invisible(ch: str) -> bool:
    """A character that does not show as itself: controls other than tab and newline (carriage
    return is allowed in CRLF line ends), format characters (bidi overrides and isolates, zero-width
    space/joiner, a BOM inside the text), private use, unassigned, surrogates, and separators other
    than the ASCII space."""
    if ch in "\t\n\r":
        return False
    cat = unicodedata.category(ch)
    return cat[0] == "C" or cat in ("Zl", "Zp") or (cat == "Zs" and ch != " ")


def refuse_invisible(text: str, error, line0: int = 1):
    """error(message, line, col) for the first invisible character of `text` (see `invisible`)."""
    for k, ch in enumerate(text):
        if ch.isascii() and (ch >= " " or ch in "\t\n\r") and ch != "\x7f":
            continue
        if invisible(ch):
            line = text.count("\n", 0, k) + line0
            col = k - (text.rfind("\n", 0, k) + 1) + 1
            name = unicodedata.name(ch, "a control character" if unicodedata.category(ch) == "Cc" else "unnamed")
            raise error(f"invisible or control character U+{ord(ch):04X} ({name}) is not allowed", line, col)


def did_you_mean(name, known) -> str:
    """' (did you mean 'x'?)' for the closest of `known`, or ''."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def real_array(name: str, x):
    """`x` as a float64 NumPy array, or a TypeError naming the argument: None, strings, complex
    numbers, booleans and ragged nestings are not silently cast."""
    import numpy as np

    if x is None or isinstance(x, (str, bytes, dict, set)):
        raise TypeError(f"{name} must be an array of real numbers, got {type(x).__name__}")
    try:
        a = np.asarray(x)
    except ValueError:
        raise TypeError(f"{name} must be a rectangular array of real numbers") from None
    if a.dtype.kind not in "iuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)
