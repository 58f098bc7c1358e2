"""Writing results without leaving anything half-written.

Output goes first to a staging folder next to the destination; only when every file is complete
are they moved into place. A destination that cannot be written is rejected before any work.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from quadtrack.errors import InputError

__all__ = ["check_writable", "staged_output", "write_json"]


def check_writable(path: str | Path, field: str = "--out") -> Path:
    """Raise :class:`InputError` unless ``path`` is (or can be created as) a writable folder."""
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise InputError(field, str(path), "exists and is not a directory")
    anc = p
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(field, str(path), f"cannot be created: {anc} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(field, str(path), f"is not writable ({anc} denies writing)")
    return p


@contextmanager
def staged_output(dest: str | Path):
    """Yield a staging folder; on success move its files into ``dest``, on error delete it."""
    dest = Path(dest).expanduser()
    anc = dest
    while not anc.exists():
        anc = anc.parent
    stage = Path(tempfile.mkdtemp(prefix=".quadtrack-staging-", dir=anc))
    try:
        yield stage
        dest.mkdir(parents=True, exist_ok=True)
        for src in sorted(stage.rglob("*")):
            if src.is_file():
                target = dest / src.relative_to(stage)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, target)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "item"):
        return _clean(obj.item())
    return obj


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON; non-finite numbers become ``null``."""
    path.write_text(json.dumps(_clean(data), indent=2) + "\n")
