"""Trace a scalar kernel into a data-flow graph of one lane, for the lane-batched engine.

The scalar kernels (plain Python compiled by numba) are executed here *in Python* on symbolic
values: every array a kernel reads is a :class:`TArray` whose elements are :class:`Node` s, every
operation builds a node, and the result is the straight-line program of one closed-loop period
of one run, with no function call, no loop over array elements and no data-dependent branch
left. :mod:`quadtrack.lanes.llvmgen` prints that program as the body of a loop over a block of
lanes, which LLVM vectorises. Nothing of the physics or of a controller is written twice: what
runs batched is what the scalar kernels say.

How the kernels' control flow is handled
----------------------------------------
- The source of each kernel is rewritten (``ast``) before it is executed: ``if`` statements,
  conditional expressions, ``and`` / ``or`` / ``not``, ``for`` loops with a symbolic bound and
  ``break``. An early ``return`` in an ``if`` moves the rest of the block into the other branch.
- A condition that is known while tracing (a constant, or one that depends only on the run's
  parameters and configuration: an option, the plant kind, whether a tilt limit is set) takes its
  branch, and is recorded as a *guard*: the traced program is valid for the runs whose guards
  evaluate the same (:func:`evaluate_guards`). Runs are grouped by their guards; each group has
  its own program.
- A condition on the state (or on time) runs both branches and merges every local and array
  element either assigns with a select, ``a if c else b`` (a ``select`` in LLVM, no branch).
- The loop over control periods (``for k in range(n_steps + 1)``, its bound a symbolic value)
  is traced once, as the template of one period; the locals it carries from one period to the
  next become memory slots, and its ``break`` s become the lane's *alive* mask: a run that stops
  keeps its state from then on, while the other lanes go on.
- What cannot be traced raises :class:`TraceError` naming the kernel's file and line: a ``break``
  or ``return`` on the state inside a loop of fixed length, a read at an index that depends on the
  state, a write at an index that depends on time. The engine then flies that configuration with
  the scalar batch engine and says so.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import itertools
import marshal
import math
import sys
import textwrap
import types
from pathlib import Path
from typing import Any

import numpy as np
from numba.core.registry import CPUDispatcher

from quadtrack import _vmath
from quadtrack.lanes.cachefiles import touch, write_atomic

__all__ = ["Node", "TArray", "TraceError", "Tracer", "evaluate", "evaluate_guards", "trace"]


class TraceError(Exception):
    """A kernel construct the lane tracer does not handle (the message names it)."""


# ---------------------------------------------------------------------------------------------
# nodes


_FOLD = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b if b != 0 else _div0(a, b), "floordiv": lambda a, b: a // b,
    "mod": lambda a, b: a % b, "pow": lambda a, b: a ** b,
    "lt": lambda a, b: a < b, "le": lambda a, b: a <= b, "gt": lambda a, b: a > b,
    "ge": lambda a, b: a >= b, "eq": lambda a, b: a == b, "ne": lambda a, b: a != b,
    "and": lambda a, b: bool(a) and bool(b), "or": lambda a, b: bool(a) or bool(b),
    "not": lambda a: not a, "neg": lambda a: -a, "pos": lambda a: +a,
    "sel": lambda c, a, b: a if c else b,
    "sin": math.sin, "cos": math.cos, "sqrt": lambda a: math.sqrt(a) if a >= 0 else math.nan,
    "floor": lambda a: float(math.floor(a)) if math.isfinite(a) else a,
    "atan2": math.atan2, "asin": math.asin, "acos": math.acos, "atan": math.atan,
    "exp": math.exp, "log": lambda a: math.log(a) if a > 0 else (-math.inf if a == 0
                                                                  else math.nan),
    "tanh": math.tanh, "tan": math.tan,
    "abs": abs, "min": min, "max": max, "copysign": math.copysign,
    "isfinite": math.isfinite, "isnan": math.isnan, "int": int, "float": float,
    "bitor": lambda a, b: a | b, "lshift": lambda a, b: a << b, "bitand": lambda a, b: a & b,
    "kbit": lambda k, j: bool((int(k) >> j) & 1),
}


def _div0(a, b):
    if a == 0 or a != a:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


#: ops whose result is a bool / an int given int arguments
_BOOL_OPS = {"lt", "le", "gt", "ge", "eq", "ne", "and", "or", "not", "isfinite", "isnan",
             "kbit"}
_INT_PRESERVING = {"add", "sub", "mul", "floordiv", "mod", "neg", "pos", "abs", "min", "max",
                   "bitor", "lshift", "bitand", "pow"}


class Node:
    """One value of the traced program.

    ``op`` and ``args`` (nodes or Python numbers) say how it is computed; ``lane`` whether it
    differs between lanes (else it is computed once per period for the block); ``cval`` its
    value in the run traced, when it depends only on parameters (a guard may be taken on it);
    ``kind`` is ``"f"``, ``"i"`` or ``"b"``.
    """

    __slots__ = ("__weakref__", "args", "cval", "id", "kind", "lane", "op", "phase")

    def __init__(self, op, args, lane, cval, kind, nid, phase=None):
        self.op = op
        self.args = args
        self.lane = lane
        self.cval = cval
        self.kind = kind
        self.id = nid
        self.phase = phase

    def __repr__(self):
        return f"<{self.op}#{self.id}>"

    # arithmetic -------------------------------------------------------------------------
    def __add__(self, o): return _T.op("add", self, o)
    def __radd__(self, o): return _T.op("add", o, self)
    def __sub__(self, o): return _T.op("sub", self, o)
    def __rsub__(self, o): return _T.op("sub", o, self)
    def __mul__(self, o): return _T.op("mul", self, o)
    def __rmul__(self, o): return _T.op("mul", o, self)
    def __truediv__(self, o): return _T.op("div", self, o)
    def __rtruediv__(self, o): return _T.op("div", o, self)
    def __floordiv__(self, o): return _T.op("floordiv", self, o)
    def __rfloordiv__(self, o): return _T.op("floordiv", o, self)
    def __mod__(self, o): return _T.op("mod", self, o)
    def __rmod__(self, o): return _T.op("mod", o, self)
    def __pow__(self, o): return _T.op("pow", self, o)
    def __rpow__(self, o): return _T.op("pow", o, self)
    def __neg__(self): return _T.op("neg", self)
    def __pos__(self): return self
    def __abs__(self): return _T.op("abs", self)
    def __lt__(self, o): return _T.op("lt", self, o)
    def __le__(self, o): return _T.op("le", self, o)
    def __gt__(self, o): return _T.op("gt", self, o)
    def __ge__(self, o): return _T.op("ge", self, o)
    def __eq__(self, o): return _T.op("eq", self, o)
    def __ne__(self, o): return _T.op("ne", self, o)
    def __or__(self, o): return _T.op("bitor", self, o)
    def __ror__(self, o): return _T.op("bitor", o, self)
    def __and__(self, o): return _T.op("bitand", self, o)
    def __rand__(self, o): return _T.op("bitand", o, self)
    def __lshift__(self, o): return _T.op("lshift", self, o)
    def __rlshift__(self, o): return _T.op("lshift", o, self)
    __hash__ = object.__hash__

    def __bool__(self):
        return _T.concrete_bool(self, "a condition")

    def __index__(self):
        return _T.concrete_int(self)

    def __int__(self):
        return _T.concrete_int(self)

    def __float__(self):
        if self.cval is None:
            raise TraceError(f"float() of a traced value at {_T.where()}")
        return float(self.cval)


def _kind_of(op, args):
    if op in _BOOL_OPS:
        return "b"
    if op == "int":
        return "i"
    if op == "float" or op == "div":
        return "f"
    if op == "sel":
        args = args[1:]
    if op in _INT_PRESERVING or op == "sel":
        ks = [a.kind if isinstance(a, Node) else ("f" if isinstance(a, float) else "i")
              for a in args]
        return "f" if "f" in ks else "i"
    return "f"


def _py(v):
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


# ---------------------------------------------------------------------------------------------
# arrays


class Storage:
    """The memory behind traced arrays.

    ``role``: ``"state"`` (read and written by the lane; reads and writes are tracked per
    phase), ``"param"`` (the lane's read-only parameters), ``"uniform"`` (read-only, the same for
    every lane of a block) or ``"stream"`` (read-only per lane, read at an index that may depend
    on time: noise, wind).
    """

    def __init__(self, name, role, values, opaque=False, integer=False):
        self.name = name
        self.role = role
        self.integer = integer  # loads are integers (a length)
        self.opaque = opaque  # uniform values never taken as known (a loop bound)
        self.values = np.ascontiguousarray(values, dtype=float).ravel()
        self.size = self.values.size
        self.cur: dict[int, Any] = {}
        self.loads: dict[int, Node] = {}
        self.forward: dict[tuple, Any] = {}  # ring: values stored this phase, by (row, offset)
        self.writes: list = []  # ring: this phase's writes (flat, key, value), in order
        if _T is not None:
            _T.storages.append(self)

    def read(self, off):
        sym, c = off
        if self.role == "ring":  # a history read back by a time-dependent row
            key = (None if sym is None else sym.id, c)
            if key in self.forward:  # the value this lane stored there this period
                return self.forward[key]
            flat = c if sym is None else sym + c
            # memory as the period found it, then this period's writes that may be the same
            # element (rows equal at run time), in program order
            v = _T.node("ldr", (self, flat, _T.phase), lane=True, cval=None)
            for wflat, wkey, wv in self.writes:
                if wkey[1] != c and wkey[0] is not None and key[0] is not None:
                    continue  # another column of some row: never the same element
                same = _T.op("eq", flat, wflat)
                if same is not False:
                    v = _T.select(same, wv, v)
            return v
        flat = c if sym is None else sym + c
        if isinstance(flat, Node):
            if flat.lane:
                raise TraceError(f"read of {self.name} at an index that depends on the lane "
                                 f"at {_T.where()}")
            if self.role not in ("stream", "uniform", "param"):
                raise TraceError(f"read of {self.name} at an index that depends on time at "
                                 f"{_T.where()}")
            return _T.node("ldd", (self, flat), lane=self.role != "uniform", cval=None)
        if not 0 <= flat < self.size:
            raise TraceError(f"index {flat} out of {self.name} ({self.size}) at {_T.where()}")
        if self.role == "state":
            if flat in self.cur:
                return self.cur[flat]
            n = _T.node("ldm", (self, flat, _T.phase), lane=True, cval=None)
            self.cur[flat] = n
            _T.read_first[_T.phase].add((self, flat))
            return n
        n = self.loads.get(flat)
        if n is None:
            v = _py(self.values[flat])
            n = _T.node("ldp" if self.role != "uniform" else "ldu", (self, flat),
                        lane=self.role != "uniform", kind="i" if self.integer else "f",
                        cval=None if self.role == "stream" or self.opaque else v)
            self.loads[flat] = n
        return n

    def write(self, off, v):
        sym, c = off
        flat = c if sym is None else sym + c
        if self.role == "ring":
            m = _T.mask()
            v = _py(v)
            old = self.read(off)
            if m is not True:
                v = _T.select(m, v, old)
            key = (None if sym is None else sym.id, c)
            # a forwarded value of another row of this column may be this element: drop it
            self.forward = {k: x for k, x in self.forward.items()
                            if k[1] != c or k[0] == key[0]}
            self.forward[key] = v  # what this lane reads back (a stopped lane's is discarded)
            if _T.phase == "body":  # memory: a stopped lane keeps its own
                v = _T.select(_T.op("ne", _T.loop["alive_in"], 0.0), v, old)
            self.writes.append((flat, key, v))
            _T.ring_writes[_T.phase].append((self, flat, v))
            return
        if self.role != "state":
            raise TraceError(f"write to read-only {self.name} at {_T.where()}")
        if isinstance(flat, Node):
            raise TraceError(f"write to {self.name} at an index that depends on time or state "
                             f"at {_T.where()}")
        if not 0 <= flat < self.size:
            raise TraceError(f"index {flat} out of {self.name} ({self.size}) at {_T.where()}")
        v = _py(v)
        mask = _T.branch_mask()  # a break of the period loop is applied at its end
        if mask is not True:
            v = _T.select(mask, v, self.read(off))
        self.cur[flat] = v
        _T.written[_T.phase].add((self, flat))


class TArray:
    """A traced view of a :class:`Storage` (C order, like the numpy array it stands for)."""

    def __init__(self, st, offset, shape, strides, rows=None):
        self.st = st
        self.offset = offset
        self._shape = tuple(shape)
        self.strides = tuple(strides)
        self.ndim = len(self._shape)
        self.size = int(np.prod(self._shape)) if self._shape else 1
        self.rows = rows  # a symbolic first dimension (a stream whose length is not compiled in)

    @property
    def shape(self):
        """The shape the kernel sees (a stream's rows symbolic, so one program serves every
        run length)."""
        if self.rows is not None and self._shape:
            return (self.rows, *self._shape[1:])
        return self._shape

    @classmethod
    def of(cls, name, role, values, opaque=False, integer=False):
        values = np.asarray(values, dtype=float)
        shape = values.shape
        strides = tuple(int(np.prod(shape[i + 1:])) for i in range(len(shape)))
        return cls(Storage(name, role, values, opaque, integer), (None, 0), shape, strides)

    def __len__(self):
        return self._shape[0]

    def _locate(self, idx):
        """Offset ``(symbolic part or None, constant part)``, shape and strides of an index."""
        if not isinstance(idx, tuple):
            idx = (idx,)
        sym, c = self.offset
        shape, strides = [], []
        d = 0
        for ix in idx:
            if d >= self.ndim:
                raise TraceError(f"too many indices at {_T.where()}")
            n, s = self._shape[d], self.strides[d]
            if isinstance(ix, slice):
                start, stop, step = (_T.concrete_int(p) if isinstance(p, Node) else p
                                     for p in (ix.start, ix.stop, ix.step))
                r = range(n)[slice(start, stop, step)]
                c += r.start * s
                shape.append(len(r))
                strides.append(s * r.step)
            elif isinstance(ix, Node) and ix.cval is None:
                part = ix * s  # a symbolic index (time-dependent rows: rings, streams)
                sym = part if sym is None else sym + part
            else:
                i = _T.concrete_int(ix) if isinstance(ix, Node) else int(ix)
                if i < 0:
                    i += n
                if not 0 <= i < n:
                    raise TraceError(f"index {i} out of range {n} at {_T.where()}")
                c += i * s
            d += 1
        shape.extend(self._shape[d:])
        strides.extend(self.strides[d:])
        return (sym, c), shape, strides

    def __getitem__(self, idx):
        off, shape, strides = self._locate(idx)
        if shape:
            return TArray(self.st, off, shape, strides)
        return self.st.read(off)

    def __setitem__(self, idx, v):
        off, shape, _strides = self._locate(idx)
        if shape:
            raise TraceError(f"slice assignment at {_T.where()}")
        self.st.write(off, v)


class _Undef:
    def __repr__(self):
        return "UNDEF"


UNDEF = _Undef()


# ---------------------------------------------------------------------------------------------
# the tracer


class Tracer:
    """State of one trace: the nodes, the mask stack, the guards, the phases."""

    def __init__(self):
        self.nodes: list[Node] = []
        self.cse: dict[tuple, Node] = {}
        self.masks: list[Any] = []
        self.brk: Any = True  # the alive mask inside the period loop
        self.breaks: list = []  # (lanes taking it, memory then) per break of the period loop
        self.keep: set[str] = set()  # storages a stopped lane keeps (its outputs)
        self.guards: list[tuple[Node, Any]] = []
        self.phase = "pro"
        self.read_first: dict[str, set] = {"pro": set(), "body": set(), "epi": set()}
        self.written: dict[str, set] = {"pro": set(), "body": set(), "epi": set()}
        self.loop: dict | None = None
        self.storages: list[Storage] = []
        self.code_cache: Path | None = None  # where rewritten kernels are kept (trace())
        self.ring_writes: dict[str, list] = {"pro": [], "body": [], "epi": []}

    # nodes ------------------------------------------------------------------------------
    def node(self, op, args, lane, cval, kind="f", phase=None):
        key = (op, tuple(_key(a) for a in args))
        n = self.cse.get(key)
        if n is not None:
            return n
        n = Node(op, args, lane, cval, kind, len(self.nodes), phase)
        self.nodes.append(n)
        self.cse[key] = n
        return n

    def op(self, op, *args):
        args = tuple(_py(a) for a in args)
        if not any(isinstance(a, Node) for a in args):
            return _FOLD[op](*args)
        cv = None
        if all(not isinstance(a, Node) or a.cval is not None for a in args):
            try:
                cv = _FOLD[op](*(a.cval if isinstance(a, Node) else a for a in args))
            except (ValueError, OverflowError, ZeroDivisionError):
                cv = None
        if op == "mod" and isinstance(args[1], int) and args[1] == 1 and args[0].kind == "i":
            return 0
        lane = any(isinstance(a, Node) and a.lane for a in args)
        return self.node(op, args, lane, cv, _kind_of(op, args))

    def select(self, c, a, b):
        if a is UNDEF:  # assigned on one side only: what the other side holds
            return b
        if b is UNDEF:
            return a
        if isinstance(a, tuple) or isinstance(b, tuple):
            if not (isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b)):
                raise TraceError(f"branches give different tuples at {self.where()}")
            return tuple(self.select(c, x, y) for x, y in zip(a, b, strict=False))
        if a is UNDEF:
            return b
        if b is UNDEF:
            return a
        if isinstance(a, TArray) or isinstance(b, TArray):
            if a is b:
                return a
            raise TraceError(f"branches give different arrays at {self.where()}")
        if a is None or b is None:
            if a is b:
                return a
            raise TraceError(f"a branch gives None at {self.where()}")
        if c is True:
            return a
        if c is False:
            return b
        if _key(a) == _key(b):
            return a
        return self.op("sel", c, a, b)

    # conditions -------------------------------------------------------------------------
    def concrete(self, c):
        """``c`` as a Python bool if it is known while tracing (a guard is recorded), else
        None."""
        c = _py(c)
        if not isinstance(c, Node):
            return bool(c)
        if c.cval is None:
            return None
        self.guards.append((c, bool(c.cval)))
        return bool(c.cval)

    def concrete_bool(self, c, what):
        v = self.concrete(c)
        if v is None:
            raise TraceError(f"{what} depends on the state at {self.where()}")
        return v

    def concrete_int(self, c):
        c = _py(c)
        if not isinstance(c, Node):
            return int(c)
        if c.cval is None:
            raise TraceError(f"an index or count depends on the state or time at "
                             f"{self.where()}")
        v = int(c.cval)
        self.guards.append((self.op("eq", c, v), True))
        return v

    def mask(self):
        """The lanes a statement applies to: the enclosing branches', still in the period."""
        m = self.brk
        for c in self.masks:
            m = c if m is True else self.op("and", m, c)
        return m

    def branch_mask(self):
        """The enclosing branches' condition alone."""
        m = True
        for c in self.masks:
            m = c if m is True else self.op("and", m, c)
        return m

    def where(self):
        import sys
        f = sys._getframe(1)
        while f is not None:
            if f.f_code.co_filename.endswith(".py") and "quadtrack" in f.f_code.co_filename \
                    and "lanes" not in f.f_code.co_filename:
                return f"{f.f_code.co_filename.split('src/')[-1]}:{f.f_lineno}"
            f = f.f_back
        return "?"


def _key(a):
    if isinstance(a, Node):
        return ("n", a.id)
    if isinstance(a, Storage):
        return ("s", id(a))
    a = _py(a)
    if isinstance(a, float):
        return ("f", a.hex() if math.isfinite(a) else repr(a))
    return (type(a).__name__, repr(a))


_T: Tracer = None  # the tracer of the trace in progress (tracing is single-threaded)


# ---------------------------------------------------------------------------------------------
# shims the traced kernels see instead of math / numpy / builtins


def _un(op):
    def f(a):
        return _T.op(op, a) if isinstance(a, Node) else _FOLD[op](_py(a))
    return f


class _MathShim(types.SimpleNamespace):
    def __getattr__(self, name):
        return getattr(math, name)


_MATH = _MathShim(
    sin=_un("sin"), cos=_un("cos"), sqrt=_un("sqrt"), atan2=lambda y, x: _T.op("atan2", y, x),
    asin=_un("asin"), acos=_un("acos"), atan=_un("atan"), exp=_un("exp"), log=_un("log"),
    tanh=_un("tanh"), tan=_un("tan"), fabs=_un("abs"),
    floor=_un("floor"), copysign=lambda a, b: _T.op("copysign", a, b),
    isfinite=_un("isfinite"), isnan=_un("isnan"),
)


class _NumpyShim(types.SimpleNamespace):
    def __getattr__(self, name):
        raise TraceError(f"numpy.{name} in a traced kernel at {_T.where()}")


_NP = _NumpyShim(floor=_un("floor"), sqrt=_un("sqrt"), sin=_un("sin"), cos=_un("cos"),
                 abs=_un("abs"), isnan=_un("isnan"), isfinite=_un("isfinite"), pi=math.pi,
                 inf=math.inf, nan=math.nan, float64=float, int64=int)


def _min(*a):
    if len(a) != 2:
        if len(a) == 1:
            raise TraceError(f"min of an iterable at {_T.where()}")
        r = a[0]
        for b in a[1:]:
            r = _min(r, b)
        return r
    return _T.op("min", *a)


def _max(*a):
    if len(a) != 2:
        if len(a) == 1:
            raise TraceError(f"max of an iterable at {_T.where()}")
        r = a[0]
        for b in a[1:]:
            r = _max(r, b)
        return r
    return _T.op("max", *a)


def _int(a=0):
    if isinstance(a, Node):
        if a.cval is not None:
            return _T.concrete_int(a)
        return _T.op("int", a)
    return int(a)


def _float(a=0.0):
    if isinstance(a, Node):
        return _T.op("float", a)
    return float(a)


def _bool(a=False):
    if isinstance(a, Node):
        return _T.op("ne", a, 0)
    return bool(a)


def _select(c, a, b):
    return _T.select(_py(c), a, b)


def _kbit(k, j):
    j = _py(j)
    if not isinstance(j, int):
        raise TraceError(f"kbit of a bit index that is not a number at {_T.where()}")
    return _T.op("kbit", k, j)


def _abs(a):
    return _T.op("abs", a) if isinstance(a, Node) else abs(a)


# helpers the rewritten source calls -----------------------------------------------------------


def _qt_snapshot(loc, names, defined_only=False):
    out = {n: loc.get(n, UNDEF) for n in names}
    if defined_only:
        out = {n: v for n, v in out.items() if v is not UNDEF}
    return out


def _qt_concrete(c):
    return _T.concrete(c)


def _qt_push(c):
    _T.masks.append(c)


def _qt_flip():
    c = _T.masks.pop()
    _T.masks.append(_T.op("not", c))


def _qt_pop():
    _T.masks.pop()


def _qt_merge(c, a, b):
    return _T.select(c, a, b)


def _qt_ifexp(c, fa, fb):
    v = _T.concrete(c)
    if v is not None:
        return fa() if v else fb()
    return _T.select(c, fa(), fb())


def _qt_and(*fs):
    """``a and b and ...`` (each operand a thunk, evaluated in order as Python would): a known
    false operand ends it; known true ones drop out; the rest are combined per lane."""
    r = True
    for f in fs:
        v = f()
        cv = _T.concrete(v)
        if cv is False:
            return False
        if cv is True:
            continue
        r = v if r is True else _T.op("and", r, v)
    return r


def _qt_or(*fs):
    """``a or b or ...``, the dual of :func:`_qt_and`."""
    r = False
    for f in fs:
        v = f()
        cv = _T.concrete(v)
        if cv is True:
            return True
        if cv is False:
            continue
        r = v if r is False else _T.op("or", r, v)
    return r


def _qt_not(a):
    a = _py(a)
    if isinstance(a, Node):
        return _T.op("not", a)
    return not a


def _qt_range(*args):
    if any(isinstance(_py(a), Node) and _py(a).cval is None for a in args):
        return _SymRange(args)
    return range(*(_T.concrete_int(a) if isinstance(a, Node) else a for a in args))


class _SymRange:
    def __init__(self, args):
        self.args = args


def _qt_is_symrange(r):
    return isinstance(r, _SymRange)


def _qt_loop_enter(r, carried):
    """Start tracing the template of a symbolic loop: returns the index and the carried
    locals, each as a value loaded from memory at the start of a period."""
    if _T.loop is not None:
        raise TraceError(f"a second loop of symbolic length at {_T.where()}")
    if _T.masks:
        raise TraceError(f"a loop of symbolic length inside a branch at {_T.where()}")
    if len(r.args) != 1:
        raise TraceError(f"range(start, stop) of symbolic length at {_T.where()}")
    carry = Storage("carry", "state", np.zeros(len(carried) + 1))
    _T.storages.append(carry)
    names = list(carried)
    for i, n in enumerate(names):  # prologue: the values entering the loop
        v = carried[n]
        if v is UNDEF or isinstance(v, (TArray, tuple)) or v is None:
            raise TraceError(f"local {n!r} carried by the period loop is not a number at "
                             f"{_T.where()}")
        carry.write((None, i), v)
    alive_slot = len(names)
    _T.loop = {"stop": r.args[0], "carry": carry, "names": names, "alive": alive_slot}
    _end_phase("pro")
    _T.phase = "body"
    _T.brk = True
    out = {n: carry.read((None, i)) for i, n in enumerate(names)}
    _T.loop["alive_in"] = carry.read((None, alive_slot))
    index = _T.node("k", (), lane=False, cval=None, kind="i")
    return index, out


def _qt_loop_leave(carried):
    lp = _T.loop
    carry = lp["carry"]
    for st in _T.storages:  # lanes that broke keep the outputs they had at their break
        if st.role != "state" or st is carry or st.name not in _T.keep:
            continue
        for f, v in list(st.cur.items()):
            for m, snap in _T.breaks:
                old = snap.get((st, f))
                if old is None:
                    old = _T.node("ldm", (st, f, "body"), lane=True, cval=None)
                v = _T.select(m, old, v)
            st.cur[f] = v
    _T.breaks = []
    brk, _T.brk = _T.brk, True  # carried locals were masked where they were assigned
    for i, n in enumerate(lp["names"]):
        carry.write((None, i), carried[n])
    alive = _T.op("ne", lp["alive_in"], 0.0)
    alive_out = alive if brk is True else _T.op("and", alive, brk)
    lp["alive_out"] = alive_out
    _end_phase("body")
    _T.phase = "epi"
    return {n: carry.read((None, i)) for i, n in enumerate(lp["names"])}


def _qt_break():
    """A ``break`` of the period loop: the lanes that take it stop (later writes are masked)."""
    m = _T.mask()
    if m is True:
        raise TraceError(f"an unconditional break in the period loop at {_T.where()}")
    _T.brk = _T.op("not", m) if _T.brk is True else _T.op("and", _T.brk, _T.op("not", m))
    # the memory as the lanes taking it leave it (applied when the period ends: one select per
    # element written after the break, instead of one per write)
    _T.breaks.append((m, {(st, f): v for st in _T.storages if st.role == "state"
                          for f, v in st.cur.items()}))


def _qt_depth():
    return len(_T.masks)


def _qt_break_fixed(depth):
    """A ``break`` of a loop of fixed length: only on a condition known while tracing."""
    if len(_T.masks) != depth:
        raise TraceError(f"a break on the state in a loop of fixed length at {_T.where()}")
    raise _Break


class _Break(Exception):  # noqa: N818 (control flow, not an error)
    pass


def _qt_assign(new, old):
    """An assignment to a local the period loop carries: masked like a memory write."""
    m = _T.mask()
    if m is True or old is UNDEF:
        return new
    return _T.select(m, new, old)


def _end_phase(phase):
    """Close a phase: remember each written element's final value; later phases read memory."""
    stores = {}
    for st in _T.storages:
        if st.role != "state":
            continue
        for flat, v in st.cur.items():
            if (st, flat) in _T.written[phase]:
                stores[(st, flat)] = v
        st.cur = {}
    for st in _T.storages:
        st.forward = {}
        st.writes = []
    _T.__dict__.setdefault("stores", {})[phase] = stores


# ---------------------------------------------------------------------------------------------
# source rewriting


_HELPERS = {
    "__qt_concrete": _qt_concrete, "__qt_push": _qt_push, "__qt_flip": _qt_flip,
    "__qt_pop": _qt_pop, "__qt_merge": _qt_merge, "__qt_ifexp": _qt_ifexp,
    "__qt_and": _qt_and, "__qt_or": _qt_or, "__qt_not": _qt_not, "__qt_range": _qt_range,
    "__qt_is_symrange": _qt_is_symrange, "__qt_loop_enter": _qt_loop_enter,
    "__qt_loop_leave": _qt_loop_leave, "__qt_break": _qt_break,
    "__qt_depth": _qt_depth, "__qt_break_fixed": _qt_break_fixed, "__qt_assign": _qt_assign,
    "__qt_UNDEF": UNDEF, "__qt_snapshot": _qt_snapshot, "__qt_Break": _Break,
}


def _ends_in_return(stmts) -> bool:
    if not stmts:
        return False
    last = stmts[-1]
    if isinstance(last, ast.Return):
        return True
    if isinstance(last, ast.If):
        return _ends_in_return(last.body) and _ends_in_return(last.orelse)
    return False


def _append_to_tails(stmts: list, rest: list) -> list:
    """``rest`` appended to every path of ``stmts`` that does not return."""
    if _ends_in_return(stmts):
        return stmts
    if stmts and isinstance(stmts[-1], ast.If) and _has_return([stmts[-1]]):
        last = stmts[-1]
        last.body = _append_to_tails(last.body, _copy(rest))
        last.orelse = _append_to_tails(last.orelse, _copy(rest))
        return stmts
    return stmts + _copy(rest)


def _lift_returns(stmts: list) -> list:
    """An ``if`` with a ``return`` inside takes the statements after it into its paths that do
    not return, so that every ``return`` is the last statement of its path."""
    out: list = []
    for i, s in enumerate(stmts):
        if isinstance(s, ast.If):
            s.body = _lift_returns(s.body)
            s.orelse = _lift_returns(s.orelse)
            if _has_return([s]) and i + 1 < len(stmts):
                rest = _lift_returns(stmts[i + 1:])
                s.body = _append_to_tails(s.body, rest)
                s.orelse = _append_to_tails(s.orelse, rest)
                out.append(s)
                return out
        out.append(s)
    return out


def _has_return(stmts) -> bool:
    return any(isinstance(n, ast.Return) for s in stmts for n in ast.walk(s))


_RET = "_qt_ret_"


class _Returns(ast.NodeTransformer):
    """``return e`` -> ``_qt_ret_ = e`` (valid once every return ends its path)."""

    def visit_Return(self, n):
        a = ast.Assign([ast.Name(_RET, ast.Store())],
                       n.value if n.value is not None else ast.Constant(None))
        return ast.copy_location(a, n)

    def visit_For(self, n):
        if _has_return(n.body):
            raise TraceError("a return inside a loop")
        return n

    visit_While = visit_For


def _lam(e):
    return ast.Lambda(args=ast.arguments(posonlyargs=[], args=[], kwonlyargs=[],
                                         kw_defaults=[], defaults=[]), body=e)


class _Rewrite(ast.NodeTransformer):
    def __init__(self):
        self.counter = itertools.count()
        self.in_symloop: list[set] = []  # names the enclosing symbolic loop may carry
        self.loops: list[str | None] = []  # enclosing loops: a depth variable, or None (symbolic)

    def fresh(self, base):
        return f"__qt_{base}{next(self.counter)}"

    def visit_FunctionDef(self, fn):
        fn.decorator_list = []
        fn.body = _lift_returns(fn.body)
        self.generic_visit(fn)
        has_ret = _has_return(fn.body)
        fn.body = [_Returns().visit(s) for s in fn.body]
        fn.body = self._block(fn.body)
        if has_ret:
            fn.body = (ast.parse(f"{_RET} = None").body + fn.body
                       + ast.parse(f"return {_RET}").body)
        return fn

    # expressions ------------------------------------------------------------------------
    def visit_IfExp(self, n):
        self.generic_visit(n)
        return ast.Call(ast.Name("__qt_ifexp", ast.Load()),
                        [n.test, _lam(n.body), _lam(n.orelse)], [])

    def visit_BoolOp(self, n):
        self.generic_visit(n)
        f = "__qt_and" if isinstance(n.op, ast.And) else "__qt_or"
        return ast.Call(ast.Name(f, ast.Load()), [_lam(v) for v in n.values], [])

    def visit_UnaryOp(self, n):
        self.generic_visit(n)
        if isinstance(n.op, ast.Not):
            return ast.Call(ast.Name("__qt_not", ast.Load()), [n.operand], [])
        return n

    # statements -------------------------------------------------------------------------
    def _block(self, stmts):
        out = []
        for s in stmts:
            r = s
            if isinstance(s, ast.If):
                r = self._if(s)
            elif isinstance(s, ast.For):
                r = self._for(s)
            elif isinstance(s, ast.While):
                raise TraceError("a while loop")
            elif isinstance(s, ast.Break):
                if not self.loops:
                    raise TraceError("break outside a loop")
                d = self.loops[-1]
                r = ast.parse("__qt_break()" if d is None else f"__qt_break_fixed({d})").body
            elif isinstance(s, ast.Continue):
                raise TraceError("continue")
            elif self.in_symloop and isinstance(s, (ast.Assign, ast.AugAssign)):
                r = self._masked_assign(s)
            if isinstance(r, list):
                for x in r:
                    ast.copy_location(x, s)
                    ast.fix_missing_locations(x)
                out.extend(r)
            else:
                out.append(r)
        return out

    def _masked_assign(self, s):
        carried = self.in_symloop[-1]
        targets = s.targets if isinstance(s, ast.Assign) else [s.target]
        names = [t.id for t in targets if isinstance(t, ast.Name) and t.id in carried]
        if not names:
            return s
        name = names[0]
        if len(targets) != 1:
            raise TraceError("a chained assignment in the period loop")
        tmp = self.fresh("old")
        before = ast.parse(f"{tmp} = locals().get({name!r}, __qt_UNDEF)").body[0]
        return [before, s, *ast.parse(f"{name} = __qt_assign({name}, {tmp})").body]

    def _if(self, s):
        names = [n for n in _assigned(s.body + s.orelse) if not n.startswith("__qt_")]
        body = self._block(s.body)
        orelse = self._block(s.orelse)
        c = self.fresh("c")
        v = self.fresh("v")
        snap, sa, sb = self.fresh("s"), self.fresh("a"), self.fresh("b")
        pre = ast.parse(f"{c} = 0\n{v} = __qt_concrete({c})").body
        pre[0].value = s.test
        concrete = ast.If(ast.Name(v, ast.Load()), body or [ast.Pass()], orelse or [])
        get = f"__qt_snapshot(locals(), {names!r})"
        sym: list = ast.parse(f"__qt_push({c})\n{snap} = {get}").body
        sym += _copy(body) or [ast.Pass()]
        sym += ast.parse(f"{sa} = {get}").body
        for n in names:
            sym += ast.parse(f"if {snap}[{n!r}] is not __qt_UNDEF: {n} = {snap}[{n!r}]").body
        sym += ast.parse("__qt_flip()").body
        sym += _copy(orelse) or [ast.Pass()]
        sym += ast.parse(f"{sb} = {get}\n__qt_pop()").body
        for n in names:
            sym += ast.parse(f"{n} = __qt_merge({c}, {sa}[{n!r}], {sb}[{n!r}])").body
        test = ast.Compare(ast.Name(v, ast.Load()), [ast.IsNot()], [ast.Constant(None)])
        return [*pre, ast.If(test, [concrete], sym)]

    def _for(self, s):
        if not (isinstance(s.iter, ast.Call) and isinstance(s.iter.func, ast.Name)
                and s.iter.func.id == "range"):
            raise TraceError("a loop over something else than range()")
        if not isinstance(s.target, ast.Name):
            raise TraceError("a loop with a tuple target")
        r = self.fresh("r")
        depth = self.fresh("d")
        pre = ast.parse(f"{r} = __qt_range()").body
        pre[0].value.args = s.iter.args
        # a loop of known length: executed as it is (a break on a known condition ends it)
        self.loops.append(depth)
        pbody = self._block(_copy(s.body))
        self.loops.pop()
        plain = ast.parse(f"{depth} = __qt_depth()\ntry:\n    pass\n"
                          f"except __qt_Break:\n    pass").body
        plain[1].body = [ast.For(s.target, ast.Name(r, ast.Load()), pbody, [])]
        # a loop of symbolic length: the template of one period
        tgt = s.target.id
        names = [n for n in _assigned(s.body) if not n.startswith("__qt_")]
        self.in_symloop.append(set(names))
        self.loops.append(None)
        body = self._block(_copy(s.body))
        self.loops.pop()
        self.in_symloop.pop()
        cv, idx = self.fresh("carry"), self.fresh("k")
        sym = ast.parse(
            f"{cv} = __qt_snapshot(locals(), {names!r}, True)\n"
            f"{idx}, {cv} = __qt_loop_enter({r}, {cv})\n").body
        for n in names:
            sym += ast.parse(f"if {n!r} in {cv}: {n} = {cv}[{n!r}]").body
        sym += ast.parse(f"{tgt} = {idx}").body
        sym += body
        sym += ast.parse(
            f"{cv} = __qt_snapshot(locals(), list({cv}))\n"
            f"{cv} = __qt_loop_leave({cv})\n").body
        for n in names:
            sym += ast.parse(f"if {n!r} in {cv}: {n} = {cv}[{n!r}]").body
        test = ast.Call(ast.Name("__qt_is_symrange", ast.Load()), [ast.Name(r, ast.Load())], [])
        return [*pre, ast.If(test, sym, plain)]


def _assigned(stmts) -> list[str]:
    names: list[str] = []

    class V(ast.NodeVisitor):
        def visit_Name(self, n):
            if isinstance(n.ctx, ast.Store) and n.id not in names:
                names.append(n.id)

        def visit_Lambda(self, n):
            pass

    for s in stmts:
        V().visit(s)
    return names


def _copy(stmts):
    return [_clone(s) for s in stmts]


def _clone(n):
    """A deep copy of an AST (its nodes and lists; the leaves are immutable): what
    ``copy.deepcopy`` gives, without its memo and reduce protocol (a third of a first trace's
    time went into copying the branches)."""
    if isinstance(n, list):
        return [_clone(x) for x in n]
    if not isinstance(n, ast.AST):
        return n
    cls = type(n)
    new = cls.__new__(cls)
    d = n.__dict__
    new.__dict__.update({k: _clone(v) if isinstance(v, (list, ast.AST)) else v
                         for k, v in d.items()})
    return new


# ---------------------------------------------------------------------------------------------
# traced copies of the kernels


class _ModuleProxy:
    def __init__(self, mod, converter):
        self._mod = mod
        self._conv = converter

    def __getattr__(self, name):
        return self._conv.wrap(getattr(self._mod, name))


class _Converter:
    """Traced copies of kernels (memoised), each executing in a copy of its module's globals
    where kernels, ``math``, ``numpy`` and the builtins are replaced by their traced forms."""

    def __init__(self, cache: Path | None = None):
        self.funcs: dict[int, Any] = {}
        self.globs: dict[str, dict] = {}
        self.cache = cache  # where rewritten kernels are kept between processes

    def wrap(self, v):
        if isinstance(v, CPUDispatcher):
            return self.convert(v)
        if v is _vmath.select:  # the numba intrinsic: a select node
            return _select
        if v is _vmath.kbit:
            return _kbit
        if isinstance(v, types.ModuleType):
            if v is math:
                return _MATH
            if v is np:
                return _NP
            if v.__name__.startswith("quadtrack"):
                return _ModuleProxy(v, self)
        return v

    def module_globals(self, mod_name):
        g = self.globs.get(mod_name)
        if g is not None:
            return g
        import sys
        src = sys.modules[mod_name].__dict__
        g = {}
        self.globs[mod_name] = g
        for k, v in src.items():
            if isinstance(v, CPUDispatcher):
                g[k] = _Lazy(self, v)
            else:
                g[k] = self.wrap(v)
        g.update(_HELPERS)
        g.update(min=_min, max=_max, abs=_abs, int=_int, float=_float, bool=_bool)
        return g

    def convert(self, disp):
        key = id(disp)
        f = self.funcs.get(key)
        if f is not None:
            return f
        py = disp.py_func
        code = _rewritten(py, self.cache)
        g = self.module_globals(py.__module__)
        ns: dict = {}
        exec(code, g, ns)
        f = ns[py.__name__]
        self.funcs[key] = f
        return f


#: the rewritten source of each kernel, compiled (it depends on the source alone; rewriting
#: copies every branch's statements, nested branches' copies again, and is most of a first
#: trace's time: memoised per process, and kept in the cache folder for later processes)
_CODE: dict = {}
_FILE_HASH: dict[str, str] = {}


def _code_key(py) -> str | None:
    """What a kernel's rewritten code depends on: the Python version (the code objects'
    format), this module (the rewriter), the kernel's file and its place in it."""
    file = py.__code__.co_filename
    try:
        for f in (__file__, file):
            if f not in _FILE_HASH:
                with open(f, "rb") as fh:
                    _FILE_HASH[f] = hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return None
    h = hashlib.sha256(f"{sys.version}\0{_FILE_HASH[__file__]}\0{file}\0{_FILE_HASH[file]}\0"
                       f"{py.__qualname__}\0{py.__code__.co_firstlineno}".encode())
    return h.hexdigest()[:24]


def _rewritten(py, cache: Path | None = None):
    """The compiled module of ``py``'s definition rewritten for tracing (:class:`_Rewrite`);
    ``cache``: a folder that keeps it for later processes (``marshal``, as ``.pyc`` files keep
    code; an unreadable or foreign file there is rewritten again)."""
    code = _CODE.get(py.__code__)
    if code is not None:
        return code
    key = _code_key(py) if cache is not None else None
    path = cache / f"quadtrack_rewritten_{key}.marshal" if key is not None else None
    if path is not None:
        try:
            code = marshal.loads(path.read_bytes())
        except (OSError, EOFError, ValueError, TypeError):
            code = None
        if isinstance(code, types.CodeType):
            _CODE[py.__code__] = code
            touch(path)
            return code
    src = textwrap.dedent(inspect.getsource(py))
    file = inspect.getsourcefile(py)
    first = py.__code__.co_firstlineno
    tree = ast.parse(src)
    ast.increment_lineno(tree, first - 1)
    try:
        tree = _Rewrite().visit(tree)
    except TraceError as err:
        raise TraceError(f"{err} in {py.__qualname__} ({file}:{first})") from None
    ast.fix_missing_locations(tree)
    code = _CODE[py.__code__] = compile(tree, file, "exec")
    if path is not None:
        try:  # best effort: a concurrent writer writes the same code
            write_atomic(path, marshal.dumps(code))
        except OSError:
            pass
    return code


class _Lazy:
    def __init__(self, conv, disp):
        self.conv = conv
        self.disp = disp

    def __call__(self, *a, **k):
        return self.conv.convert(self.disp)(*a, **k)


def trace(fn: CPUDispatcher, make_args, keep: frozenset = frozenset(),
          code_cache: Path | None = None) -> Tracer:
    """Execute kernel ``fn`` on the traced arguments ``make_args()`` returns (TArrays, nodes,
    numbers); returns the tracer with its nodes, phases, stores and guards (``tracer.result``
    holds the return value). ``keep`` names the state storages read after the run: a lane that
    stops keeps those as they were (the rest of its memory is dead from then on).
    ``code_cache``: a folder keeping the kernels' rewritten code for later processes."""
    global _T
    t = Tracer()
    t.keep = set(keep)
    t.code_cache = code_cache
    _T = t
    try:
        args = make_args()
        conv = _Converter(code_cache)
        f = conv.convert(fn)
        try:
            res = f(*args)
        except RecursionError as err:
            raise TraceError(f"recursion while tracing: {err}") from None
        if t.loop is None:
            _end_phase("pro")
            t.phase = "epi"
        t.result = res
        _end_phase("epi")
        return t
    finally:
        _T = None


def evaluate(values, env) -> list:
    """The traced ``values`` (nodes or numbers) computed in plain Python for one run: ``env``
    maps each storage's name to that run's flat values (memory at the start of the phase) and
    ``"k"`` to the period. What a lane computes, without compiling it (for tests)."""
    memo: dict[int, Any] = {}

    def ev(a):
        if not isinstance(a, Node):
            return a
        if a.id in memo:
            return memo[a.id]
        if a.op in ("ldp", "ldu", "ldm"):
            v = _py(env[a.args[0].name][a.args[1]])
        elif a.op in ("ldd", "ldr"):
            v = _py(env[a.args[0].name][int(ev(a.args[1]))])
        elif a.op == "k":
            v = env["k"]
        else:
            v = _FOLD[a.op](*(ev(x) for x in a.args))
        memo[a.id] = v
        return v

    return [ev(v) for v in values]


def guard_inputs(guards) -> list[tuple[str, int]] | None:
    """The storage elements (name, flat index) the guard nodes read, sorted; ``None`` when one
    reads at an index computed at run time (then the guards cannot be keyed by their inputs)."""
    seen: set[int] = set()
    out: set[tuple[str, int]] = set()
    stack = [g for g in guards if isinstance(g, Node)]
    while stack:
        n = stack.pop()
        if n.id in seen:
            continue
        seen.add(n.id)
        if n.op in ("ldp", "ldu", "ldm"):
            if not isinstance(n.args[1], int):
                return None
            out.add((n.args[0].name, n.args[1]))
        elif n.op in ("ldd", "ldr", "k"):
            return None
        else:
            stack.extend(a for a in n.args if isinstance(a, Node))
    return sorted(out)


def compact_guards(guards) -> dict | None:
    """The guard nodes as plain data (JSON-serialisable: the engine caches them on disk with
    the program they select): ``{"nodes": [[op, args], ...], "roots": [...]}`` in topological
    order, an argument ``{"n": i}`` (node ``i``) or a number, a load ``["ld", name, flat]``.
    ``None`` when a guard reads at a time-dependent index (not cacheable)."""
    if guard_inputs(guards) is None:
        return None
    index: dict[int, int] = {}
    nodes: list = []
    stack = [(g, False) for g in reversed(guards) if isinstance(g, Node)]
    while stack:
        n, ready = stack.pop()
        if n.id in index:
            continue
        if n.op in ("ldp", "ldu", "ldm"):
            index[n.id] = len(nodes)
            nodes.append(["ld", n.args[0].name, int(n.args[1])])
            continue
        if not ready:
            stack.append((n, True))
            stack.extend((a, False) for a in reversed(n.args)
                         if isinstance(a, Node) and a.id not in index)
            continue
        args = [{"n": index[a.id]} if isinstance(a, Node) else _py(a) for a in n.args]
        index[n.id] = len(nodes)
        nodes.append([n.op, args])
    roots = [index[g.id] if isinstance(g, Node) else {"c": _py(g)} for g in guards]
    return {"nodes": nodes, "roots": roots}


def evaluate_compact(prog: dict, env) -> tuple:
    """:func:`evaluate_guards` of guards in the form :func:`compact_guards` gives."""
    vals: list = []
    for node in prog["nodes"]:
        if node[0] == "ld":
            vals.append(_py(env[node[1]][node[2]]))
        else:
            vals.append(_FOLD[node[0]](*(vals[a["n"]] if isinstance(a, dict) else a
                                         for a in node[1])))
    return tuple(bool(vals[r] if isinstance(r, int) else r["c"]) for r in prog["roots"])


def evaluate_guards(guards, env) -> tuple:
    """Evaluate the guard nodes ``guards`` for one run: ``env`` maps each storage (by name) to
    that run's flat values. Returns their truth values, to compare with the traced run's."""
    return tuple(bool(v) for v in evaluate(guards, env))
