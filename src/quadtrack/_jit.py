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

from numba import njit

__all__ = ["kernel"]

_OPTIONS = {"cache": True, "error_model": "numpy"}


def kernel(fn=None, *, inline: bool = False, nrt: bool = False, parallel: bool = False):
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
    """
    opts = dict(_OPTIONS, inline="always" if inline else "never", _nrt=nrt or parallel)
    if parallel:
        opts["parallel"] = True
    if fn is None:
        return lambda f: njit(**opts)(f)
    return njit(**opts)(fn)
