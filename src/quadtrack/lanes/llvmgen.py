"""Print a traced closed loop (:mod:`quadtrack.lanes.trace`) as LLVM IR over one vector of
lanes, and compile it with llvmlite.

The IR is written with explicit vectors: every lane value is a ``<W x double>`` (``<W x i1>``
for a condition, ``<W x i64>`` for an integer), every value shared by the block a scalar, one
function ``block(M, S, U, R)`` per program, no loop over lanes to vectorise. The memory layout
is :mod:`quadtrack.lanes.layout`'s (lane ``l`` of slot ``s`` at ``M[s * W + l]``). Printing and
compiling a program takes 1-2 s (a numba source of the same trace, this module's predecessor,
took 20-80 s: numba's type inference of 4,000-7,000 generated statements).

What each operation computes is what numba compiles for the scalar kernels, written out:
IEEE ``fadd`` / ``fsub`` / ``fmul`` / ``fdiv`` (the first three with the ``contract`` flag: a
product and a sum may fuse into one rounding), ordered comparisons (``!=`` unordered, as
Python), integer ``//`` and ``%`` with Python's floor semantics, ``min`` / ``max`` as numba's
selects, ``x ** n`` for a constant integer ``n`` as numba's square-and-multiply, ``int``
truncating, ``floor`` / ``sqrt`` / ``fabs`` / ``copysign`` as LLVM intrinsics, libm for the
transcendentals of shared values (the symbols numba calls). The transcendentals of lane values
are :mod:`quadtrack._vmath`'s kernels, traced into the program. A construct this printer does
not write raises :class:`Unsupported` (a :class:`~quadtrack.lanes.trace.TraceError`): the
engine flies that configuration on the scalar engine and names the construct.

The object code is cached in the lane cache folder, named by the hash of the IR and of the CPU
it is compiled for (``$NUMBA_CPU_NAME`` / ``$NUMBA_CPU_FEATURES`` if set, as numba).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import struct
import threading
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from quadtrack.lanes import _objcode
from quadtrack.lanes import trace as tr
from quadtrack.lanes.layout import Layout, prepare

__all__ = ["IRProgram", "Unsupported", "compile_async", "compile_ir", "generate", "load_object"]


class Unsupported(tr.TraceError):
    """The trace holds an operation this backend does not print."""


_CMP_F = {"lt": "olt", "le": "ole", "gt": "ogt", "ge": "oge", "eq": "oeq", "ne": "une"}
_CMP_I = {"lt": "slt", "le": "sle", "gt": "sgt", "ge": "sge", "eq": "eq", "ne": "ne"}
_BASE = {"f": "double", "i": "i64", "b": "i1"}
_LIBM1 = {"sin", "cos", "asin", "acos", "atan", "exp", "log", "tanh", "tan"}
_EXPAND = {"sin", "cos", "atan2", "asin", "acos", "atan"}  # of lane values: _vmath, traced


def _fhex(v: float) -> str:
    return f"0x{struct.unpack('<Q', struct.pack('<d', float(v)))[0]:016X}"


def _kind(x) -> str:
    if isinstance(x, tr.Node):
        return x.kind
    x = tr._py(x)
    if isinstance(x, bool):
        return "b"
    return "i" if isinstance(x, int) else "f"


class _Emitter:
    def __init__(self, t: tr.Tracer, lay: Layout):
        self.t = t
        self.lay = lay
        self.W = lay.lanes
        self.tmp = 0
        self.sub: dict[int, object] = {}  # lane transcendental -> its traced expansion
        self.inv: dict[int, bool] = {}
        self.fixed: set[tuple] = set()  # (storage, flat) the body reads and never writes
        self.decls: set[str] = set()
        self.conv = tr._Converter(t.code_cache)
        self.kname = {"p": "0", "b": "%k", "e": "%kx"}  # the period index in each phase
        from quadtrack import _vmath

        self.vm = _vmath

    # types and names --------------------------------------------------------------------
    def ty(self, kind: str, lane: bool) -> str:
        return f"<{self.W} x {_BASE[kind]}>" if lane else _BASE[kind]

    def new(self) -> str:
        self.tmp += 1
        return f"%t{self.tmp}"

    def name(self, n: tr.Node, P: str) -> str:
        return f"%h{n.id}" if self.invariant(n) else f"%{P}{n.id}"

    def invariant(self, n: tr.Node) -> bool:
        """Computed from parameters and shared values alone: once per block, in the entry."""
        v = self.inv.get(n.id)
        if v is not None:
            return v
        stack = [n]
        while stack:
            m = stack[-1]
            if m.id in self.inv:
                stack.pop()
                continue
            if m.op in ("ldp", "ldu"):
                self.inv[m.id] = True
            elif m.op == "ldm" and m.args[2] == "body" and (m.args[0], m.args[1]) in self.fixed:
                self.inv[m.id] = True  # memory the prologue leaves and the periods only read
            elif m.op in ("ldm", "ldd", "ldr", "k") or m.id in self.sub:
                self.inv[m.id] = False
            else:
                todo = [a for a in m.args if isinstance(a, tr.Node) and a.id not in self.inv]
                if todo:
                    stack.extend(todo)
                    continue
                self.inv[m.id] = all(self.inv[a.id] for a in m.args if isinstance(a, tr.Node))
            stack.pop()
        return self.inv[n.id]

    # lane transcendentals -----------------------------------------------------------------
    def resolve(self, x):
        while isinstance(x, tr.Node) and x.lane and x.op in _EXPAND:
            r = self.sub.get(x.id)
            if r is None:
                r = self.expand(x)
                self.sub[x.id] = r
            x = r
        return x

    def expand(self, n: tr.Node):
        vm, conv = self.vm, self.conv
        a = n.args
        if n.op in ("sin", "cos"):
            s, c = conv.convert(vm.vsincos)(a[0])
            return s if n.op == "sin" else c
        if n.op == "atan2":
            return conv.convert(vm.vatan2)(a[0], a[1])
        if n.op == "atan":
            return conv.convert(vm.vatan2)(a[0], 1.0)
        return conv.convert(vm.vasin if n.op == "asin" else vm.vacos)(a[0])

    def node_id(self, x) -> int:
        """The id of the node ``x`` stands for (-1 for a number)."""
        x = self.resolve(x)
        return x.id if isinstance(x, tr.Node) else -1

    def order(self, roots) -> list[tr.Node]:
        """The nodes ``roots`` need, each after its arguments: depth first from the roots in
        their order (measured on the paper's and the F450's programs: fewer spills, and 1.2x
        the speed, of the trace's own order), and each value's consumers as soon as one of
        them is the last use of an argument (:meth:`_consume`)."""
        return self._consume(self._depth_first(roots))

    def _depth_first(self, roots) -> list[tr.Node]:
        out: list[tr.Node] = []
        done: set[int] = set()
        stack = [(r, False) for r in reversed(roots)]
        while stack:
            n, ready = stack.pop()
            n = self.resolve(n)
            if not isinstance(n, tr.Node) or n.id in done:
                continue
            if ready:
                done.add(n.id)
                out.append(n)
                continue
            stack.append((n, True))
            for x in reversed(n.args):
                x = self.resolve(x)
                if isinstance(x, tr.Node) and x.id not in done:
                    stack.append((x, False))
        return out

    def _consume(self, base: list[tr.Node]) -> list[tr.Node]:
        """``base`` (depth first) reordered: once a node is emitted, a consumer all of whose
        arguments are ready and which is the last use of one of them follows at once, as its
        consumers may in turn. Depth first alone leaves, e.g., the sines and cosines of an RK4
        stage that one state component's cone needed live until the next component's cone
        takes the rest (paper RAS-BSC, 4 lanes: mean live vector values 104 -> 84, spill stores
        929 -> 816)."""
        reg = {n.id for n in base if n.lane and not self.invariant(n)}  # what holds a register
        args: dict[int, list[tr.Node]] = {}
        every: dict[int, list[tr.Node]] = {}
        users: dict[int, list[tr.Node]] = {i: [] for i in reg}
        for n in base:
            xs = [x for x in map(self.resolve, n.args) if isinstance(x, tr.Node)]
            every[n.id] = xs
            mine = list({x.id: x for x in xs if x.id in reg}.values())
            args[n.id] = mine
            for x in mine:
                users[x.id].append(n)
        left = {i: len(u) for i, u in users.items()}  # users not yet emitted
        out: list[tr.Node] = []
        done: set[int] = set()

        def eligible(u: tr.Node) -> bool:  # (a user of a lane value is one itself)
            return (u.id not in done and all(x.id in done for x in every[u.id])
                    and any(left[x.id] == 1 for x in args[u.id]))

        for n in base:
            if n.id in done:
                continue
            work = [n]
            while work:
                m = work.pop()
                if m.id in done:
                    continue
                done.add(m.id)
                out.append(m)
                for x in args[m.id]:
                    left[x.id] -= 1
                cand = list(users.get(m.id, ()))
                for x in args[m.id]:
                    if left[x.id] == 1:
                        cand += users[x.id]
                work += [u for u in cand if eligible(u)]
        return out

    # operands ---------------------------------------------------------------------------
    def const(self, x, kind: str, lane: bool) -> str:
        x = tr._py(x)
        if kind == "f":
            v = _fhex(float(x))
        elif kind == "i":
            v = str(int(x))
        else:
            v = "true" if bool(x) else "false"
        if not lane:
            return v
        return "<" + ", ".join(f"{_BASE[kind]} {v}" for _ in range(self.W)) + ">"

    def operand(self, out: list, x, kind: str, lane: bool, P: str) -> str:
        x = self.resolve(x)
        if not isinstance(x, tr.Node):
            return self.const(x, kind, lane)
        v, k, ln = self.name(x, P), x.kind, x.lane
        if k != kind:
            w = self.new()
            src, dst = self.ty(k, ln), self.ty(kind, ln)
            if kind == "f":
                ins = "uitofp" if k == "b" else "sitofp"
                out.append(f"{w} = {ins} {src} {v} to {dst}")
            elif kind == "i":
                ins = "zext" if k == "b" else "fptosi"
                out.append(f"{w} = {ins} {src} {v} to {dst}")
            else:  # truth value
                if k == "i":
                    out.append(f"{w} = icmp ne {src} {v}, {self.const(0, 'i', ln)}")
                else:
                    out.append(f"{w} = fcmp une {src} {v}, {self.const(0.0, 'f', ln)}")
            v = w
        if lane and not ln:
            t1, t2 = self.new(), self.new()
            vt = self.ty(kind, True)
            out.append(f"{t1} = insertelement {vt} poison, {_BASE[kind]} {v}, i64 0")
            out.append(f"{t2} = shufflevector {vt} {t1}, {vt} poison, <{self.W} x i32> "
                       "zeroinitializer")
            v = t2
        return v

    def intrinsic(self, name: str, kind: str, lane: bool, nargs: int) -> str:
        t = self.ty(kind, lane)
        suffix = f"v{self.W}f64" if lane else "f64"
        fn = f"@llvm.{name}.{suffix}"
        self.decls.add(f"declare {t} {fn}({', '.join([t] * nargs)})")
        return fn

    def libm(self, name: str, nargs: int) -> str:
        self.decls.add(f"declare double @{name}({', '.join(['double'] * nargs)})")
        return f"@{name}"

    # addresses --------------------------------------------------------------------------
    def gep(self, out: list, array: str, index: str) -> str:
        a = self.new()
        out.append(f"{a} = getelementptr inbounds double, ptr %{array}, i64 {index}")
        return a

    def vload(self, out: list, d: str, array: str, index: str) -> None:
        """``d`` = the vector of lanes at ``array[index]``."""
        p = self.gep(out, array, index)
        out.append(f"{d} = load {self.ty('f', True)}, ptr {p}, align 8")

    def dyn_index(self, out: list, base, idx, P: str, scale: int) -> str:
        """``(base + idx) * scale`` as an i64 operand (``idx`` a node or a number)."""
        i = self.operand(out, idx, "i", False, P)
        s = self.new()
        out.append(f"{s} = add i64 {base}, {i}")
        if scale == 1:
            return s
        m = self.new()
        out.append(f"{m} = mul i64 {s}, {scale}")
        return m

    # one node ---------------------------------------------------------------------------
    def emit(self, out: list, n: tr.Node, P: str) -> None:
        W, lay = self.W, self.lay
        rk, rl = n.kind, n.lane
        T = self.ty(rk, rl)
        d = self.name(n, P)
        op, a = n.op, n.args

        def arg(i, kind=rk, lane=rl):
            return self.operand(out, a[i], kind, lane, P)

        if op in ("ldm", "ldp"):
            st, flat = a[0], a[1]
            if rk != "f":
                raise Unsupported(f"a {rk} load of {st.name}")
            self.vload(out, d, "M", str((lay.m_base[st.name] + flat) * W))
            return
        if op == "ldu":
            st, flat = a
            p = self.gep(out, "U", str(lay.u_base[st.name] + flat))
            if st.integer:
                v = self.new()
                out.append(f"{v} = load double, ptr {p}, align 8")
                out.append(f"{d} = fptosi double {v} to i64")
            else:
                out.append(f"{d} = load double, ptr {p}, align 8")
            return
        if op == "ldd":
            st, idx = a
            if st.role == "uniform":
                p = self.gep(out, "U", self.dyn_index(out, lay.u_base[st.name], idx, P, 1))
                out.append(f"{d} = load double, ptr {p}, align 8")
            else:
                self.vload(out, d, "S", self.dyn_index(out, f"%sb_{_ident(st.name)}", idx, P, W))
            return
        if op == "ldr":
            st, flat = a[0], a[1]
            self.vload(out, d, "R", self.dyn_index(out, lay.r_base[st.name], flat, P, W))
            return
        if op == "k":
            out.append(f"{d} = add i64 {self.kname[P]}, 0")
            return
        if op in ("add", "sub", "mul"):
            if rk == "f":
                out.append(f"{d} = f{op} contract {T} {arg(0)}, {arg(1)}")
            else:
                out.append(f"{d} = {op} {T} {arg(0, 'i')}, {arg(1, 'i')}")
            return
        if op == "div":
            out.append(f"{d} = fdiv {T} {arg(0, 'f')}, {arg(1, 'f')}")
            return
        if op in ("floordiv", "mod"):
            if rk != "i":
                raise Unsupported(f"float {op}")
            x, y = arg(0, "i"), arg(1, "i")
            q, r, xr, neg, nz, adj = (self.new() for _ in range(6))
            B = self.ty("b", rl)
            out += [f"{q} = sdiv {T} {x}, {y}", f"{r} = srem {T} {x}, {y}",
                    f"{xr} = xor {T} {r}, {y}",
                    f"{neg} = icmp slt {T} {xr}, {self.const(0, 'i', rl)}",
                    f"{nz} = icmp ne {T} {r}, {self.const(0, 'i', rl)}",
                    f"{adj} = and {B} {neg}, {nz}"]
            fixed = self.new()
            if op == "mod":
                out.append(f"{fixed} = add {T} {r}, {y}")
                out.append(f"{d} = select {B} {adj}, {T} {fixed}, {T} {r}")
            else:
                out.append(f"{fixed} = sub {T} {q}, {self.const(1, 'i', rl)}")
                out.append(f"{d} = select {B} {adj}, {T} {fixed}, {T} {q}")
            return
        if op == "pow":
            e = a[1]
            if isinstance(e, int) and not isinstance(e, bool) and 0 < abs(e) <= 64:
                self.powi(out, d, arg(0), e, T, rk)
                return
            if rk != "f":
                raise Unsupported("an integer power")
            fn = self.intrinsic("pow", "f", rl, 2)
            out.append(f"{d} = call {T} {fn}({T} {arg(0)}, {T} {arg(1)})")
            return
        if op in _CMP_F:
            ck = "f" if "f" in (_kind(a[0]), _kind(a[1])) else "i"
            ct = self.ty(ck, rl)
            x, y = arg(0, ck), arg(1, ck)
            if ck == "f":
                out.append(f"{d} = fcmp {_CMP_F[op]} {ct} {x}, {y}")
            else:
                out.append(f"{d} = icmp {_CMP_I[op]} {ct} {x}, {y}")
            return
        if op in ("and", "or"):
            out.append(f"{d} = {op} {T} {arg(0, 'b')}, {arg(1, 'b')}")
            return
        if op == "not":
            out.append(f"{d} = xor {T} {arg(0, 'b')}, {self.const(True, 'b', rl)}")
            return
        if op in ("bitor", "bitand", "lshift"):
            if rk != "i":
                raise Unsupported(f"{op} of kind {rk}")
            ins = {"bitor": "or", "bitand": "and", "lshift": "shl"}[op]
            out.append(f"{d} = {ins} {T} {arg(0, 'i')}, {arg(1, 'i')}")
            return
        if op == "neg":
            if rk == "f":
                out.append(f"{d} = fneg {T} {arg(0)}")
            else:
                out.append(f"{d} = sub {T} {self.const(0, 'i', rl)}, {arg(0, 'i')}")
            return
        if op == "pos":
            self.copy(out, d, arg(0), T, rk, rl)
            return
        if op == "sel":
            # a shared condition of lane values broadcast: x86 lowers `select i1` of vectors
            # to a branch around each (180 basic blocks in the paper's period), a vector
            # condition to one blend
            c = self.operand(out, a[0], "b", rl, P)
            ct = self.ty("b", rl)
            other = arg(2)
            if rl and isinstance(a[2], tr.Node) and a[2].op == "ldm":
                # a stopped lane keeping its slot: x86 turns `store (select m, v, load p), p`
                # into a masked store (vmaskmovpd: 6 cycles each on znver3, against 1 for a
                # blend and a store; 117 per period in the paper's program); a frozen load
                # is not a load to it
                f = self.new()
                out.append(f"{f} = freeze {T} {other}")
                other = f
            out.append(f"{d} = select {ct} {c}, {T} {arg(1)}, {T} {other}")
            return
        if op in ("min", "max"):
            # numba: min(a, b) = b if b < a else a; max(a, b) = b if b > a else a
            x, y = arg(0), arg(1)
            c = self.new()
            if rk == "f":
                out.append(f"{c} = fcmp {'olt' if op == 'min' else 'ogt'} {T} {y}, {x}")
            else:
                out.append(f"{c} = icmp {'slt' if op == 'min' else 'sgt'} {T} {y}, {x}")
            out.append(f"{d} = select {self.ty('b', rl)} {c}, {T} {y}, {T} {x}")
            return
        if op in ("sqrt", "floor") or (op == "abs" and rk == "f"):
            fn = self.intrinsic({"abs": "fabs"}.get(op, op), "f", rl, 1)
            out.append(f"{d} = call {T} {fn}({T} {arg(0, 'f')})")
            return
        if op == "abs":
            x = arg(0, "i")
            c, ng = self.new(), self.new()
            out.append(f"{c} = icmp slt {T} {x}, {self.const(0, 'i', rl)}")
            out.append(f"{ng} = sub {T} {self.const(0, 'i', rl)}, {x}")
            out.append(f"{d} = select {self.ty('b', rl)} {c}, {T} {ng}, {T} {x}")
            return
        if op == "copysign":
            fn = self.intrinsic("copysign", "f", rl, 2)
            out.append(f"{d} = call {T} {fn}({T} {arg(0, 'f')}, {T} {arg(1, 'f')})")
            return
        if op in ("isfinite", "isnan"):
            if _kind(a[0]) != "f":
                self.copy(out, d, self.const(op == "isfinite", "b", rl), T, "b", rl)
                return
            FT = self.ty("f", rl)
            x = arg(0, "f")
            if op == "isnan":
                out.append(f"{d} = fcmp uno {FT} {x}, {x}")
                return
            fn = self.intrinsic("fabs", "f", rl, 1)
            ab = self.new()
            out.append(f"{ab} = call {FT} {fn}({FT} {x})")
            out.append(f"{d} = fcmp one {FT} {ab}, {self.const(math.inf, 'f', rl)}")
            return
        if op in ("int", "float"):
            self.copy(out, d, arg(0), T, rk, rl)
            return
        if op == "kbit":  # _vmath.kbit: the bit from the significand of k + 1.5 * 2^52
            FT, IT = self.ty("f", rl), self.ty("i", rl)
            sh, bits, one = self.new(), self.new(), self.new()
            out += [f"{sh} = fadd {FT} {arg(0, 'f')}, {self.const(self.vm._KBIT_SHIFT, 'f', rl)}",
                    f"{bits} = bitcast {FT} {sh} to {IT}",
                    f"{one} = and {IT} {bits}, {self.const(1 << a[1], 'i', rl)}",
                    f"{d} = icmp ne {IT} {one}, {self.const(0, 'i', rl)}"]
            return
        if op in _LIBM1 or op == "atan2":
            nargs = 2 if op == "atan2" else 1
            fn = self.libm(op, nargs)
            xs = [arg(i, "f") for i in range(nargs)]
            if not rl:
                out.append(f"{d} = call double {fn}({', '.join('double ' + x for x in xs)})")
                return
            # a lane value without a vector form here (exp, log, tanh, tan): lane by lane
            acc = "poison"
            for j in range(W):
                es = []
                for x in xs:
                    e = self.new()
                    out.append(f"{e} = extractelement {T} {x}, i64 {j}")
                    es.append(e)
                r = self.new()
                out.append(f"{r} = call double {fn}({', '.join('double ' + e for e in es)})")
                nxt = d if j == W - 1 else self.new()
                out.append(f"{nxt} = insertelement {T} {acc}, double {r}, i64 {j}")
                acc = nxt
            return
        raise Unsupported(f"operation {op}")

    def copy(self, out, d, v, T, kind, lane):
        zero = self.const(0, kind, lane) if kind != "b" else self.const(False, "b", lane)
        if kind == "f":
            out.append(f"{d} = fadd {T} {v}, {self.const(-0.0, 'f', lane)}")
        elif kind == "i":
            out.append(f"{d} = add {T} {v}, {zero}")
        else:
            out.append(f"{d} = or {T} {v}, {zero}")

    def powi(self, out, d, x, n, T, kind):
        """numba's static power: square and multiply (its leading ``1 *`` is exact, left
        out), ``1 / x ** |n|`` for a negative ``n``."""
        mul = "fmul contract" if kind == "f" else "mul"
        res, val, e = None, x, abs(n)
        while e:
            if e & 1:
                if res is None:
                    res = val
                else:
                    r = self.new()
                    out.append(f"{r} = {mul} {T} {res}, {val}")
                    res = r
            e >>= 1
            if e:
                v2 = self.new()
                out.append(f"{v2} = {mul} {T} {val}, {val}")
                val = v2
        if n < 0:
            if kind != "f":
                raise Unsupported("a negative integer power of an integer")
            out.append(f"{d} = fdiv {T} {self.const(1.0, 'f', T.startswith('<'))}, {res}")
        else:
            self.copy(out, d, res, T, kind, T.startswith("<"))


def _lane(x) -> bool:
    return isinstance(x, tr.Node) and x.lane


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def generate(t: tr.Tracer, outputs: set[str], lanes: int) -> tuple[str, Layout]:
    """LLVM IR of ``void block(double *M, double *S, double *U, double *R)`` for the trace
    ``t`` over ``lanes`` lanes (one vector); raises :class:`Unsupported`."""
    tr._T = t
    try:
        return _generate(t, outputs, lanes)
    finally:
        tr._T = None


def _generate(t, outputs, W):
    plan = prepare(t, outputs, W)
    lay, lp = plan.layout, plan.loop
    em = _Emitter(t, lay)
    VF = em.ty("f", True)
    hoist_roots: list[tr.Node] = []

    def phase(ph: str, P: str, roots: list) -> list[str]:
        out: list[str] = []
        writes = plan.ring_writes[ph]
        extra = [x for w in writes for x in w[1:] if isinstance(x, tr.Node)]
        # depth first from the stored values in the order the trace computed them (the loop's
        # own order: controller, observer, plant), each store right after its value and after
        # the period's loads of its slot: a value stored at the end of the period would stay
        # live (spilled) across the rest of it (paper program: a third fewer spill stores)
        stores = sorted(plan.stores[ph].items(), key=lambda kv: em.node_id(kv[1]))
        nodes = em.order([v for _, v in stores] + list(roots) + extra)
        # what the block shares first: a libm call among the vector code would make LLVM spill
        # every live vector register around it (a call clobbers them all)
        nodes = [n for n in nodes if not n.lane] + [n for n in nodes if n.lane]
        pos = {n.id: i for i, n in enumerate(nodes)}
        last_load: dict[tuple, int] = {}
        for n in nodes:
            if n.op == "ldm":
                last_load[(id(n.args[0]), n.args[1])] = pos[n.id]
        after: dict[int, list] = {}
        for (st, flat), v in stores:
            at = max(pos.get(em.node_id(v), -1), last_load.get((id(st), flat), -1))
            after.setdefault(at, []).append((st, flat, v))

        def store(st, flat, v):
            x = em.operand(out, v, "f", True, P)
            p = em.gep(out, "M", str((lay.m_base[st.name] + flat) * W))
            out.append(f"store {VF} {x}, ptr {p}, align 8")

        for st, flat, v in after.get(-1, ()):
            store(st, flat, v)
        for n in nodes:
            if n.op in ("ldm", "ldr") and n.args[2] != ph:
                raise tr.TraceError(f"a value read in phase {n.args[2]} is used in {ph}")
            if em.invariant(n):
                hoist_roots.append(n)
            else:
                em.emit(out, n, P)
            for st, flat, v in after.get(pos[n.id], ()):
                store(st, flat, v)
        for st, flat, v in writes:  # history rows, in program order (a later write wins)
            x = em.operand(out, v, "f", True, P)
            p = em.gep(out, "R", em.dyn_index(out, lay.r_base[st.name], flat, P, W))
            out.append(f"store {VF} {x}, ptr {p}, align 8")
        return out

    stop = lp["stop"]
    # memory the periods read and never write (what the prologue computed, e.g. the phasors'
    # rotation): loaded, and what it alone feeds computed, once before the loop
    # (the alive flag is not among the stores: the loop writes it itself)
    ai = lp["alive_in"]
    em.fixed = ({(n.args[0], n.args[1]) for n in t.nodes if n.op == "ldm" and n.args[2] == "body"}
                - set(plan.stores["body"]) - {(ai.args[0], ai.args[1])})
    pro = phase("pro", "p", [stop])
    hi = em.operand(pro, stop, "i", False, "p")
    body = phase("body", "b", [lp["alive_out"]])
    alive = em.operand(body, lp["alive_out"], "b", True, "b")
    av = em.new()
    body.append(f"{av} = select {em.ty('b', True)} {alive}, {VF} {em.const(1.0, 'f', True)}, "
                f"{VF} {em.const(0.0, 'f', True)}")
    p = em.gep(body, "M", str(lay.alive * W))
    body.append(f"store {VF} {av}, ptr {p}, align 8")
    bits = em.new()
    body.append(f"{bits} = bitcast {em.ty('b', True)} {alive} to i{W}")
    body.append(f"%any = icmp ne i{W} {bits}, 0")
    res = list(plan.results)
    epi = phase("epi", "e", res)
    for slot, r in zip(lay.results, res, strict=True):
        x = em.operand(epi, r, "f", True, "e")
        p = em.gep(epi, "M", str(slot * W))
        epi.append(f"store {VF} {x}, ptr {p}, align 8")
    hoist: list[str] = []
    for name, ub in lay.s_ubase.items():
        a = em.gep(hoist, "U", str(ub))
        v = em.new()
        hoist.append(f"{v} = load double, ptr {a}, align 8")
        hoist.append(f"%sb_{_ident(name)} = fptosi double {v} to i64")
    # what the prologue's memory feeds is computed after the prologue, the rest before it
    late: set[int] = set()
    after_pro: list[str] = []
    for n in em.order(hoist_roots):
        if n.op == "ldm" or any(em.node_id(x) in late for x in n.args):
            late.add(n.id)
            em.emit(after_pro, n, "h")
        else:
            em.emit(hoist, n, "h")
    from quadtrack._jit import SOURCE_DIGEST

    ind = "  "
    lines = [f"; generated by quadtrack.lanes.llvmgen from the kernels of {SOURCE_DIGEST[:16]}",
             f"; {W} lanes per block", ""]
    lines += sorted(em.decls)
    lines += ["", "define void @block(ptr noalias nocapture %M, ptr noalias nocapture readonly %S,"
              " ptr noalias nocapture readonly %U, ptr noalias nocapture %R)"
              # a frame aligned for whole-vector spills (else LLVM aligns them to 16 bytes only
              # and a third of them straddle a vector boundary)
              f" nounwind alignstack({max(32, 8 * W)}) {{",
              "entry:"]
    lines += [ind + s for s in hoist + pro + after_pro]
    lines += [ind + "br label %head", "head:",
              ind + "%k = phi i64 [0, %entry], [%knext, %body]",
              ind + f"%go = icmp slt i64 %k, {hi}",
              ind + "%klast = sub i64 %k, 1",
              ind + "br i1 %go, label %body, label %exit", "body:"]
    lines += [ind + s for s in body]
    lines += [ind + "%knext = add i64 %k, 1", ind + "br i1 %any, label %head, label %exit",
              # Python's loop variable after the loop: the last period run
              "exit:",
              ind + "%kx = phi i64 [%klast, %head], [%k, %body]"]
    lines += [ind + s for s in epi]
    lines += [ind + "ret void", "}", ""]
    return "\n".join(lines), lay


# ---------------------------------------------------------------------------------------------
# compiling and calling

_LOCK = threading.Lock()
_KEEP: list = []  # execution engines of loaded programs (their code lives as long as they do)
_POOL: dict[tuple[int, int], ThreadPoolExecutor] = {}


def _host() -> tuple[str, str]:
    """The CPU and its features that programs compile for (numba's: ``$NUMBA_CPU_NAME`` /
    ``$NUMBA_CPU_FEATURES`` if set, else the host's)."""
    import llvmlite.binding as ll
    import numba

    cpu = numba.config.CPU_NAME or ll.get_host_cpu_name()
    feats = numba.config.CPU_FEATURES or ll.get_host_cpu_features().flatten()
    return cpu, feats


def _target():
    cpu, feats = _host()
    return _objcode.target_machine(cpu, feats), cpu, feats


def target_id() -> str:
    """The CPU and features object code is compiled for (part of every cache key)."""
    cpu, feats = _host()
    return f"{cpu}:{feats}"


class IRProgram:
    """A compiled lane program: :meth:`block` flies one block (the call releases the GIL);
    :func:`fly_blocks` flies many, of one or several programs, on all threads."""

    def __init__(self, fn, name: str):
        self.fn = fn
        self.name = name

    def block(self, M, S, U, R) -> None:
        self.fn(M.ctypes.data, S.ctypes.data, U.ctypes.data, R.ctypes.data)


def fly_blocks(items) -> None:
    """Fly lane blocks of one or several programs together: ``items`` are ``(program, M, S,
    U, R)`` or ``(program, M, S, U, R, prepare)``, each a block of an :class:`IRProgram` with
    its arrays (C-contiguous float64) and, if given, a callable that fills them, called by the
    thread that flies the block just before; with ``S`` None, ``prepare`` returns the block's
    ``S`` (made for its flight and dropped after it, so that the streams of blocks not in
    flight take no memory). The blocks are taken in the order given, one at a time by each of
    the numba thread count's worth of threads (the calls release the GIL): give the longest
    first."""
    import numba

    def check(arrays) -> None:
        for a in arrays:
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("lane blocks must be C-contiguous float64 arrays")

    for item in items:
        check(a for a in item[1:5] if a is not None)
        if item[2] is None and len(item) <= 5:
            raise ValueError("a lane block without streams needs a prepare that makes them")

    def fly(item) -> None:
        S = item[2]
        if len(item) > 5:
            made = item[5]()
            if S is None:
                S = made
                check((S,))
        item[0].block(item[1], S, item[3], item[4])

    threads = min(numba.get_num_threads(), len(items))
    if threads <= 1:
        for item in items:
            fly(item)
        return
    key = (os.getpid(), threads)  # a forked child has none of its parent's threads
    pool = _POOL.get(key)
    if pool is None:
        pool = _POOL[key] = ThreadPoolExecutor(threads, thread_name_prefix="quadtrack-lanes")
    list(pool.map(fly, items))


def _compile_here(ir: str) -> bytes:
    """Object code of ``ir``, compiled in this process (one compile at a time)."""
    with _LOCK:
        tm, _, _ = _target()
        return _objcode.compile_object(ir, tm)


def _compile_to(ir: str, path, cpu: str, feats: str) -> bytes:
    """Compile ``ir`` into the object file ``path`` in a process of its own (so that several
    compile at once, one per core), or here if no process can be started."""
    import subprocess
    import sys

    tmp = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
    r = None
    # (an interpreter embedded in another program has no Python of its own to start)
    if os.path.basename(sys.executable or "").lower().startswith("python"):
        try:
            r = subprocess.run([sys.executable, _objcode.__file__, cpu, feats, str(path),
                                str(tmp)], input=ir.encode(), capture_output=True, check=False,
                               timeout=600)
        except (OSError, subprocess.TimeoutExpired):
            r = None
    if r is not None and r.returncode == 0:
        return path.read_bytes()
    tmp.unlink(missing_ok=True)
    obj = _compile_here(ir)  # no process, or it failed: here (which raises LLVM's error)
    tmp.write_bytes(obj)
    os.replace(tmp, path)
    return obj


_COMPILES: dict[str, Future] = {}  # object name -> its compile, while under way
# a forked child has none of its parent's threads, so none of their compiles will finish there
os.register_at_fork(after_in_child=lambda: _COMPILES.clear())
_MAX_COMPILES = 16  # processes at once, at most (about 140 MB each for a paper program)
_CPOOL: dict[tuple[int, int], ThreadPoolExecutor] = {}  # (pid, threads) -> the compiles' threads


def compile_async(ir: str, cache) -> Future:
    """The program of ``ir`` (an :class:`IRProgram`) as a future: loaded at once from
    ``cache`` (a folder; the file is named by the hash of the IR and of the target CPU) if it
    is there, else compiled in a process of its own, as many at once as the numba thread count
    (16 at most; the caller traces the next program meanwhile)."""
    import numba

    cpu, feats = _host()
    h = hashlib.sha256(f"{ir}\0{cpu}\0{feats}".encode()).hexdigest()[:20]
    name = f"quadtrack_lanes_{h}"
    path = cache / f"{name}.o"
    with _LOCK:
        fut = _COMPILES.get(name)
        if fut is None and not path.exists():
            threads = min(max(1, numba.get_num_threads()), _MAX_COMPILES)
            pool = _CPOOL.get((os.getpid(), threads))
            if pool is None:
                pool = _CPOOL[(os.getpid(), threads)] = ThreadPoolExecutor(
                    threads, thread_name_prefix="quadtrack-compile")

            def work():
                try:
                    return load_object(_compile_to(ir, path, cpu, feats), name)
                finally:
                    with _LOCK:
                        _COMPILES.pop(name, None)

            fut = _COMPILES[name] = pool.submit(work)
    if fut is None:
        fut = Future()
        try:
            fut.set_result(load_object(path.read_bytes(), name))
        except Exception as err:  # the caller sees it as a compile's error
            fut.set_exception(err)
    return fut


def compile_ir(ir: str, cache) -> IRProgram:
    """Compile (or load from ``cache``, a folder) the IR and wait for it
    (:func:`compile_async`)."""
    return compile_async(ir, cache).result()


def load_object(obj: bytes, name: str) -> IRProgram:
    """The program in object code ``obj`` (as :func:`compile_ir` wrote it), loaded."""
    import llvmlite.binding as ll

    with _LOCK:
        tm, _, _ = _target()
        engine = ll.create_mcjit_compiler(ll.parse_assembly(""), tm)
        engine.add_object_file(ll.ObjectFileRef.from_data(obj))
        engine.finalize_object()
        addr = engine.get_function_address("block")
        if not addr:
            raise Unsupported(f"the compiled program {name} has no block function")
        _KEEP.append(engine)
        proto = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                 ctypes.c_void_p)
        return IRProgram(proto(addr), name)
