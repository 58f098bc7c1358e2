"""The one place that says how kernels are compiled.

``kernel`` is ``numba.njit`` with the project's settings:

- ``cache=True``: compiled code is stored next to the sources and reused by later processes;
- ``error_model="numpy"``: float division by zero gives inf/nan instead of a checked branch and a
  Python exception (the engine tests states for finiteness itself);
- no ``fastmath``: IEEE semantics are kept (no reassociation, no FMA contraction), so results do
  not depend on which instructions the host CPU offers;
- no numba runtime (``_nrt=False``) unless asked for: kernels never allocate, every buffer comes
  from the caller, and no atomic reference counting is emitted for the arrays handed from function
  to function. With it on, that bookkeeping took two thirds of the closed loop's time (numba issue
  #2345); without it the loop runs as fast as the plain C reference in ``benchmarks/``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba import njit

__all__ = ["kernel"]


#: Top-level modules and subpackages without compiled code, left out of the cache's hash.
UNCOMPILED = ("bench", "tune", "plotting", "study", "report", "lanes", "cli.py", "__main__.py")


def _drop_stale_cache() -> str:
    """Delete cached kernels compiled from other sources than these.

    numba checks only the source file of the cached function itself, so a kernel that calls a
    changed kernel in another file would load stale machine code. The package's sources are
    hashed at import; when the hash differs from the one the cache was built from, the cache is
    cleared (a fresh install or an edit triggers one recompilation). The top layers
    (:data:`UNCOMPILED`: the CLI, studies, figures, bench, tuning, reports, and the lane tracer,
    whose generated kernels live in files of their own, named by their source's hash) hold no
    kernel and
    no lower layer imports them (``tests/test_layers.py``), so editing them keeps the cache.
    """
    pkg = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(pkg.rglob("*.py")):
        if p.relative_to(pkg).parts[0] in UNCOMPILED:
            continue
        h.update(p.relative_to(pkg).as_posix().encode())
        h.update(p.read_bytes())
    digest = h.hexdigest()
    stamp = pkg / "__pycache__" / "kernels.sha256"
    try:
        if stamp.read_text() == digest:
            return digest
    except OSError:
        pass
    try:
        for f in list(pkg.rglob("*.nbi")) + list(pkg.rglob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # read-only install: numba uses its user-wide cache directory instead
        pass
    return digest


#: Hash of the compiled layers' sources (what the kernel cache was built from); generated lane
#: kernels carry it, so they are recompiled when a kernel they inline changes.
SOURCE_DIGEST = _drop_stale_cache()

_OPTIONS = {"cache": True, "error_model": "numpy"}


def kernel(fn=None, *, inline: bool = False, nrt: bool = False, parallel: bool = False,
           fma: bool = False):
    """Compile ``fn`` with the project's numba settings (usable with or without arguments).

    Parameters
    ----------
    fn : callable, optional
        The function; omitted when used as ``@kernel(...)``.
    inline : bool
        Inline into callers at numba IR level.
    nrt : bool
        Enable the numba runtime (needed only to allocate arrays inside the kernel).
    parallel : bool
        Enable ``prange`` parallel loops (implies ``nrt``).
    fma : bool
        Let LLVM contract a product and a sum into one fused multiply-add where the CPU has
        one (fast-math flag ``contract`` alone: no reassociation, nan and infinities kept).
        Results then differ from the uncontracted kernel by rounding (one rounding fewer per
        fused pair). The lane programs use it; the scalar kernels do not.
    """
    opts = dict(_OPTIONS, inline="always" if inline else "never", _nrt=nrt or parallel)
    if parallel:
        opts["parallel"] = True
    if fma:
        opts["fastmath"] = {"contract"}
    if fn is None:
        return lambda f: njit(**opts)(f)
    return njit(**opts)(fn)
