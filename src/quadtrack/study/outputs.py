"""Writing results without leaving anything half-written.

Output goes first to a staging folder next to the destination; only when every file is complete
are they moved into place. A destination that cannot be written is rejected before any work.
Staging folders carry the writer's process id: one left behind by a killed process is removed by
the next start. A destination that already holds an earlier quadtrack result (its manifest
``.quadtrack-files``) is cleaned of that result's files first, so no stale file survives; a
non-empty folder that quadtrack did not write is refused unless ``overwrite``. Folder names
derived from scenario or campaign names go through :func:`safe_name`: a name is never a path.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from quadtrack._files import check_output_file, write_atomic
from quadtrack.errors import InputError

__all__ = ["check_output_file", "check_writable", "clear_outputs", "folder_lock",
           "register_output", "safe_name", "staged_output", "write_atomic", "write_json"]

MANIFEST = ".quadtrack-files"
_STAGE_PREFIX = ".quadtrack-staging-"


def safe_name(name: str, limit: int = 64) -> str:
    """A folder name made from ``name``: letters, digits, ``.``, ``_``, ``-`` only (others become
    ``-``), no leading dot, at most ``limit`` characters; ``"unnamed"`` if nothing is left.

    >>> safe_name("a/../../../x")
    'a-..-..-..-x'
    """
    s = re.sub(r"[^A-Za-z0-9._-]+", "-", str(name)).lstrip(".-")[:limit].rstrip(".-")
    return s or "unnamed"


@contextmanager
def folder_lock(folder: Path, what: str):
    """Hold an exclusive lock on ``folder`` (a ``.quadtrack.lock`` file in it); a second
    quadtrack process is refused with one line."""
    import fcntl

    folder = Path(folder)
    path = check_output_file(folder / ".quadtrack.lock")
    try:  # never through a link planted after the check
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as err:
        raise InputError("--out", str(folder), f"cannot hold its lock file ({err})") from None
    f = os.fdopen(fd, "r+")
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise InputError("--out", str(folder), f"is in use by another quadtrack {what} "
                             f"({holder}); wait for it to finish or choose another folder"
                             ) from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()}")
        f.flush()
        yield
    finally:
        f.close()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_stages(folder: Path) -> None:
    """Delete staging folders in ``folder`` whose writing process is gone."""
    try:
        entries = list(Path(folder).glob(_STAGE_PREFIX + "*"))
    except OSError:
        return
    for d in entries:
        m = re.match(re.escape(_STAGE_PREFIX) + r"(\d+)-", d.name)
        if m and not _pid_alive(int(m.group(1))):
            shutil.rmtree(d, ignore_errors=True)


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


def check_fresh(dest: str | Path, overwrite: bool = False, field: str = "--out") -> None:
    """Refuse a non-empty ``dest`` that holds no earlier quadtrack result, unless
    ``overwrite``."""
    dest = Path(dest).expanduser()
    if overwrite or not dest.is_dir() or (dest / MANIFEST).exists():
        return
    others = [p for p in dest.iterdir() if not p.name.startswith(_STAGE_PREFIX)]
    if others:
        raise InputError(field, str(dest), "is not empty and holds no quadtrack result; pass "
                         "--overwrite to write into it anyway, or choose another folder")


@contextmanager
def staged_output(dest: str | Path, overwrite: bool = False):
    """Yield a staging folder; on success replace ``dest``'s earlier result with its files, on
    error (or a signal turned into ``SystemExit``) delete it."""
    dest = Path(dest).expanduser()
    check_fresh(dest, overwrite)
    # the stage sits in the folder the user chose the output's parent to be (made if new, and
    # removed again if the result is not written), never in the current folder
    made = [a for a in (dest.parent, *dest.parent.parents) if not a.exists()]
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_stages(dest.parent)
        stage = Path(tempfile.mkdtemp(prefix=f"{_STAGE_PREFIX}{os.getpid()}-",
                                      dir=dest.parent))
    except OSError as err:  # a folder the system will not let anyone write (/proc, a full disk)
        raise InputError("--out", str(dest), f"cannot be written ({err.strerror or err})"
                         ) from None
    done = False
    try:
        yield stage
        dest.mkdir(parents=True, exist_ok=True)
        root = dest.resolve()
        moves = [(src, src.relative_to(stage)) for src in sorted(stage.rglob("*"))
                 if src.is_file()]
        # every place a file goes is checked before the earlier result is touched
        check_output_file(dest / MANIFEST)
        for _, rel in moves:
            target = dest / rel
            for d in list(reversed(rel.parents))[1:]:  # each subfolder, outermost first
                sub = dest / d
                if sub.is_symlink() or (sub.exists() and not sub.is_dir()):
                    raise InputError("--out", str(sub), "is a symbolic link or not a folder "
                                     "(a result's subfolder goes there); remove it")
            check_output_file(target)
        _remove_previous(dest)
        written = []
        for src, rel in moves:
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if root not in target.resolve().parents:  # cannot happen after the checks above
                raise InputError("--out", str(target), "leads out of the output folder")
            os.replace(src, target)
            written.append(rel.as_posix())
        write_atomic(dest / MANIFEST, lambda p: p.write_text("\n".join(written) + "\n"))
        done = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not done:
            for a in made:  # the parents this call made, if nothing else went there
                try:
                    a.rmdir()
                except OSError:
                    break


def register_output(dest: str | Path, name: str) -> None:
    """List ``name`` (a file written into ``dest`` after its result, such as ``report.html``)
    in ``dest``'s manifest, so that the next result written there removes it with the rest."""
    manifest = Path(dest) / MANIFEST
    try:
        names = manifest.read_text().split("\n")
    except OSError:
        return
    if name not in names:
        write_atomic(manifest, lambda p: p.write_text("\n".join([n for n in names if n]
                                                               + [name]) + "\n"))


def clear_outputs(folder: str | Path, names: tuple[str, ...] = ("report.html", "figures")
                  ) -> None:
    """Remove the derived outputs ``names`` (files or folders) of an earlier result in
    ``folder`` before a campaign or a bench writes its own: a re-run that writes no figures,
    or fewer, or no page, never leaves the earlier ones beside its results."""
    root = Path(folder).resolve()
    for name in names:
        p = (Path(folder) / name)
        if p.is_symlink() or p.is_file():
            p.unlink(missing_ok=True)
        elif p.is_dir() and root in p.resolve().parents:
            shutil.rmtree(p, ignore_errors=True)


def _remove_previous(dest: Path) -> None:
    """Delete the files an earlier quadtrack result listed in ``dest``'s manifest."""
    manifest = dest / MANIFEST
    try:
        names = manifest.read_text().split("\n")
    except OSError:
        return
    root = dest.resolve()
    for name in names:
        if not name:
            continue
        p = (dest / name).resolve()
        if root in p.parents and p.is_file():  # never outside dest
            p.unlink(missing_ok=True)
    for d in sorted((p for p in dest.rglob("*") if p.is_dir()), reverse=True):
        try:
            d.rmdir()  # only empty folders
        except OSError:
            pass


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
    text = json.dumps(_clean(data), indent=2) + "\n"
    write_atomic(path, lambda p: p.write_text(text))
