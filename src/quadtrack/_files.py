"""Writing a file whole or not at all, and never through a link (every output quadtrack writes).

Lowest layer: the engine's results (``SimResult.save``), the campaign and bench stores and
every study output go through :func:`write_atomic`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from quadtrack.errors import InputError

__all__ = ["check_output_file", "write_atomic"]


def check_output_file(path: str | Path, field: str = "--out") -> Path:
    """Refuse (one line) an output file name that holds a symbolic link or anything but a
    regular file (a FIFO, a device, a folder): quadtrack never writes through a link, and
    never replaces what is not a file it could have written."""
    p = Path(path)
    if p.is_symlink():
        raise InputError(field, str(p), "is a symbolic link; quadtrack writes only regular "
                         "files, never through a link: remove it or choose another folder")
    if p.exists() and not p.is_file():
        raise InputError(field, str(p), "exists and is not a regular file (a folder, a FIFO "
                         "or a device); remove it or choose another path")
    return p


def write_atomic(path: str | Path, writer, field: str = "--out") -> Path:
    """Write ``path`` whole or not at all: ``writer(tmp)`` fills a fresh temporary file made
    beside it (``O_EXCL``: a planted name is never followed), which then replaces ``path``
    (a rename: it never writes through a link put there meanwhile). ``path`` is checked by
    :func:`check_output_file` first."""
    p = check_output_file(path, field)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    os.close(fd)
    try:
        writer(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m
