"""Bounded reading of input files: regular files only, a size limit, short values in messages.

Every loader of user input (the tail YAML, measured cross-PSD files) reads through
:func:`read_bounded`, so a FIFO, a device such as ``/dev/zero``, a directory or a huge file fails
at once with one line naming the file, instead of blocking, filling the memory or being reported
as missing.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any, Callable

#: Longest repr of an offending value shown in an error message (characters).
SHOWN_CHARS = 80


def shown(value: Any, limit: int = SHOWN_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters (never fails, never expands a huge value)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        # repr of a huge int is slow and limited by sys.get_int_max_str_digits
        return f"<integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
    if isinstance(value, (list, tuple, dict)) and len(value) > 16:
        head = list(value)[:4] if not isinstance(value, dict) else list(value.items())[:4]
        text = f"<{type(value).__name__} of {len(value)} items: {shown(head, limit)}>"
        return text if len(text) <= limit + 40 else text[: limit + 36] + "...>"
    try:
        text = repr(_clip(value, 3))
    except (ValueError, RecursionError, MemoryError):
        text = f"<{type(value).__name__}>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def _clip(value: Any, depth: int) -> Any:
    """A copy of nested lists/dicts/strings small enough to repr (depth and length capped)."""
    if isinstance(value, str):
        return value if len(value) <= 4 * SHOWN_CHARS else value[: 4 * SHOWN_CHARS]
    if isinstance(value, (list, tuple)):
        if depth <= 0:
            return ["..."] if value else []
        return [_clip(v, depth - 1) for v in list(value)[:16]]
    if isinstance(value, dict):
        if depth <= 0:
            return {"...": "..."} if value else {}
        return {_clip(k, 0): _clip(v, depth - 1) for k, v in list(value.items())[:16]}
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        return shown(value)
    return value


def read_bounded(
    path: Path, max_bytes: int, error: Callable[[str], Exception], what: str = "file"
) -> bytes:
    """The bytes of regular file ``path`` if at most ``max_bytes``; else ``error(message)``.

    The file type is checked with ``stat`` before opening (opening a FIFO would block), and the
    read stops at ``max_bytes + 1`` bytes, so a file that grows after the check is bounded too.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist (cannot read it)") from None
    except (OSError, ValueError) as err:  # ValueError: a NUL in the path
        raise error(
            f"cannot read {what} {path}: {getattr(err, 'strerror', None) or err}"
        ) from None
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(st.st_mode)
            else "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a device"
            if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "a special file"
        )
        raise error(f"{what} {path} is not a regular file ({kind}); allowed: a regular file")
    if st.st_size > max_bytes:
        raise error(f"{what} {path} is {st.st_size} bytes; allowed: at most {max_bytes} bytes")
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the check, open cannot block
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise error(f"{what} {path} is not a regular file; allowed: a regular file")
            data = f.read(max_bytes + 1)
    except OSError as err:
        raise error(f"cannot read {what} {path}: {err.strerror}") from None
    if len(data) > max_bytes:
        raise error(f"{what} {path} is over {max_bytes} bytes; allowed: at most {max_bytes}")
    return data
