"""Writing one file atomically: readers see the old file or the new one, never part of
it, and a failed write leaves the old one as it was."""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write"]


def atomic_write(path: str | Path, data: bytes | str, *, check: Callable[[Path], object] | None = None,
                 durable: bool = False) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` through a new file beside it and a
    rename; returns ``path``. The file gets the permissions of any file the user makes
    (``0o666`` less the umask; :func:`tempfile.mkstemp` would make it private).
    ``check(tmp)``, if given, reads the written file and raises to refuse it: nothing is
    then written. ``durable``: flush it to the disk before the rename."""
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.partial")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        if check is not None:
            check(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
