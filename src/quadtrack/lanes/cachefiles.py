"""Writing and marking files of the lane cache, which several processes may share."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["touch", "write_atomic"]


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a file of this process's own, renamed into place: a
    reader never sees a partial file, and writers racing for the same path each leave a whole
    one (raises ``OSError`` as writing does)."""
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    if isinstance(data, str):
        tmp.write_text(data)
    else:
        tmp.write_bytes(data)
    os.replace(tmp, path)


def touch(*paths: Path) -> None:
    """Mark files used (their modification time: the cache's bound removes the oldest
    first); a file that is gone is left so."""
    for f in paths:
        try:
            os.utime(f)
        except OSError:
            pass
