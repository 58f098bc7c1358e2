"""Print a traced closed loop (:mod:`quadtrack.lanes.trace`) as a numba kernel over a lane block
(the numba backend; :func:`prepare`, the layout and what is live, serves both backends, see
:mod:`quadtrack.lanes.llvmgen`).

Memory of a block of ``L`` lanes (one float64 array ``M``, structure of arrays): every element
of every per-run array (state, buffers, accumulator, parameters, the locals the period loop
carries, the alive flag) has a slot, and lane ``l`` of slot ``s`` is ``M[s * L + l]``, so the
loop over lanes reads and writes unit-stride rows at constant offsets (LLVM proves the lanes
independent and vectorises). Read-only per-run streams indexed by time (sensor noise, wind) are
``S[(base + index) * L + l]``; values shared by the block (options, reference, sensor settings) are
``U[base + index]`` and everything computed from them and from time alone is computed once per
period, outside the loop over lanes.

The kernel::

    prologue (every lane)
    for k in range(n_steps + 1):
        uniform part of the period (reference, time, ...)
        for l in range(L):
            load what the period reads, compute, store what later periods read
            (a lane that has stopped keeps its memory: every store is masked by its alive flag)
        stop when no lane is alive
    epilogue (every lane): the return values

Transcendentals of lane values use :mod:`quadtrack._vmath` (branch-free, vectorisable, within
2 ulp of libm); those of uniform values keep ``math`` (libm, as the scalar kernels). The block
kernel is compiled with fused multiply-adds (``kernel(fma=True)``: a product and a sum contract
into one instruction with one rounding; on this machine's AVX2 CPU, a quarter fewer
instructions and 1.25x the throughput): it agrees with the scalar kernels to rounding, like the
transcendentals, not bit for bit.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

from quadtrack.lanes import trace as tr

__all__ = ["Layout", "Plan", "generate", "prepare"]

_BIN = {"add": "+", "sub": "-", "mul": "*", "div": "/", "floordiv": "//", "mod": "%",
        "pow": "**", "lt": "<", "le": "<=", "gt": ">", "ge": ">=", "eq": "==", "ne": "!=",
        "bitor": "|", "bitand": "&", "lshift": "<<", "and": "&", "or": "|"}
_LANE_FN = {"sin": "vsin", "cos": "vcos", "atan2": "vatan2", "asin": "vasin", "acos": "vacos",
            "sqrt": "math.sqrt", "floor": "np.floor", "abs": "abs", "min": "min", "max": "max",
            "copysign": "math.copysign", "isfinite": "math.isfinite", "isnan": "math.isnan",
            "int": "int", "float": "float", "exp": "math.exp", "log": "math.log",
            "tanh": "math.tanh", "tan": "math.tan"}
_UNIFORM_FN = dict(_LANE_FN, sin="math.sin", cos="math.cos", atan2="math.atan2",
                   asin="math.asin", acos="math.acos")


@dataclass
class Layout:
    """Where each traced storage lives: ``M`` slot bases, ``S`` bases, ``U`` bases."""

    lanes: int
    m_base: dict[str, int] = field(default_factory=dict)
    s_ubase: dict[str, int] = field(default_factory=dict)  #: U index of each stream's S base
    r_base: dict[str, int] = field(default_factory=dict)
    r_slots: int = 0
    u_base: dict[str, int] = field(default_factory=dict)
    m_slots: int = 0
    u_size: int = 0
    alive: int = -1  #: M slot of the alive flag
    results: list[int] = field(default_factory=list)  #: M slots of the return values


def _const(v) -> str:
    v = tr._py(v)
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, float):
        if math.isnan(v):
            return "math.nan"
        if math.isinf(v):
            return "math.inf" if v > 0 else "(-math.inf)"
        return repr(v)
    if isinstance(v, int):
        return repr(v)
    raise tr.TraceError(f"a constant of type {type(v).__name__} in the traced program")


def generate(t: tr.Tracer, outputs: set[str], lanes: int) -> tuple[str, Layout]:
    """Python source of the lane kernels ``block(M, S, U)`` and ``blocks(Ms, Ss, U)`` for the
    trace ``t``; ``outputs`` names the state storages read back after the run."""
    tr._T = t
    try:
        return _generate(t, outputs, lanes)
    finally:
        tr._T = None


@dataclass
class Plan:
    """What a backend prints: the layout, each phase's live stores (a stopped lane's outputs and
    carried locals masked in the body), the live history-ring writes, the return values and
    the period loop's nodes."""

    layout: Layout
    stores: dict[str, dict]
    ring_writes: dict[str, list]
    results: tuple
    loop: dict


def prepare(t: tr.Tracer, outputs: set[str], L: int) -> Plan:
    """Lay out the trace ``t``'s storages for blocks of ``L`` lanes and select what is live.
    ``tr._T`` must be ``t`` (the alive masking adds nodes)."""
    if t.loop is None:
        raise tr.TraceError("the traced kernel has no loop of symbolic length")
    lay = Layout(lanes=L)
    for st in t.storages:
        if st.role in ("state", "param"):
            lay.m_base[st.name] = lay.m_slots
            lay.m_slots += st.size
        elif st.role == "stream":  # its base in S is read from U (lengths vary by run)
            lay.s_ubase[st.name] = -1
        elif st.role == "ring":
            lay.r_base[st.name] = lay.r_slots
            lay.r_slots += st.size
        else:
            lay.u_base[st.name] = lay.u_size
            lay.u_size += st.size
    for name in lay.s_ubase:
        lay.s_ubase[name] = lay.u_size
        lay.u_size += 1
    lp = t.loop
    lay.alive = lay.m_base["carry"] + lp["alive"]
    res = t.result if isinstance(t.result, tuple) else (t.result,)
    lay.results = [lay.m_slots + i for i in range(len(res))]
    lay.m_slots += len(res)

    def live(key):
        st, _ = key
        return (st.name in outputs or key in t.read_first["body"] or key in t.read_first["epi"])

    stores = {ph: {k: v for k, v in t.stores.get(ph, {}).items() if live(k)}
              for ph in ("pro", "body")}
    stores["epi"] = {k: v for k, v in t.stores.get("epi", {}).items() if k[0].name in outputs}
    # body: a lane that was not alive at the start of the period keeps its outputs and carried
    # locals (the rest of a stopped lane's memory is dead: it computes on, unread)
    alive_in = t.op("ne", lp["alive_in"], 0.0)
    for key, v in list(stores["body"].items()):
        st, flat = key
        if st.name not in outputs and st.name != "carry":
            continue
        old = t.node("ldm", (st, flat, "body"), lane=True, cval=None)
        stores["body"][key] = t.select(alive_in, v, old)
    # rings nobody reads back (sensors without latency): their stores are dead
    roots_all = (list(stores["pro"].values()) + list(stores["body"].values())
                 + list(stores["epi"].values()) + list(res) + [lp["alive_out"], lp["stop"]])
    seen: set[int] = set()
    stack = [r for r in roots_all if isinstance(r, tr.Node)]
    live_rings: set[str] = set()
    while stack:
        n = stack.pop()
        if n.id in seen:
            continue
        seen.add(n.id)
        if n.op == "ldr":
            live_rings.add(n.args[0].name)
        stack.extend(a for a in n.args if isinstance(a, tr.Node))
    ring_writes = {ph: [w for w in t.ring_writes[ph] if w[0].name in live_rings]
                   for ph in t.ring_writes}
    return Plan(lay, stores, ring_writes, res, lp)


def _generate(t, outputs, L):
    plan = prepare(t, outputs, L)
    lay, stores, ring_writes, res, lp = (plan.layout, plan.stores, plan.ring_writes,
                                         plan.results, plan.loop)

    from quadtrack._jit import SOURCE_DIGEST

    lines = [f"# generated by quadtrack.lanes from the kernels of {SOURCE_DIGEST[:16]}",
             "import math", "", "import numba", "import numpy as np", "from numba import prange",
             "", "from quadtrack._jit import kernel",
             "from quadtrack._vmath import select, vacos, vasin, vatan2, vcos, vsin, vsincos",
             "", f"L = {L}", "", "", "@kernel(fma=True)", "def block(M, S, U, R):"]

    pre = {"pro": "p", "body": "b", "epi": "e"}
    # a loop variable per loop over lanes: numba keeps a Python loop variable alive after its
    # loop, and LLVM then refuses to vectorise a loop that reuses it ("value used outside")
    lvar = {"pro": "lp", "body": "lb", "epi": "le"}

    def emit_phase(phase, roots):
        P, lv = pre[phase], lvar[phase]
        need: dict[int, tr.Node] = {}
        writes = ring_writes[phase]
        stack = [r for r in roots if isinstance(r, tr.Node)]
        stack += [x for w in writes for x in w[1:] if isinstance(x, tr.Node)]
        while stack:
            n = stack.pop()
            if n.id in need:
                continue
            if n.op in ("ldm", "ldr") and n.args[2] != phase:
                raise tr.TraceError(f"a value read in phase {n.args[2]} is used in {phase}")
            need[n.id] = n
            for a in n.args:
                if isinstance(a, tr.Node):
                    stack.append(a)
        order = sorted(need.values(), key=lambda n: n.id)
        pairs: dict[tuple, list] = {}
        for n in order:
            if n.lane and n.op in ("sin", "cos"):
                pairs.setdefault(tr._key(n.args[0]), [None, None])[n.op == "cos"] = n
        for sn, cn in pairs.values():
            if sn is not None and cn is not None:
                sincos[sn.id] = sincos[cn.id] = (sn, cn)
        uni = [n for n in order if not n.lane]
        lane = [n for n in order if n.lane]
        lane_lines = []
        done: set[int] = set()
        for n in lane:
            if n.id in sincos:
                sn, cn = sincos[n.id]
                if sn.id in done:
                    continue  # computed with its partner
                done.add(sn.id)
                x = n.args[0]
                xs = f"{P}{x.id}" if isinstance(x, tr.Node) else _const(x)
                lane_lines.append(f"{P}{sn.id}, {P}{cn.id} = vsincos({xs})")
                continue
            if n.op == "ldr":  # a history row, staged into M before the loop over lanes
                slot = lay.m_slots
                lay.m_slots += 1
                st, flat = n.args[0], n.args[1]
                fx = f"{P}{flat.id}" if isinstance(flat, tr.Node) else _const(flat)
                src = f"R[({lay.r_base[st.name]} + {fx}) * {L} + q]"
                staging.append(f"for q in range(L):\n    M[{slot * L} + q] = {src}")
                lane_lines.append(f"{P}{n.id} = M[{slot * L} + {lv}]")
                continue
            if n.op == "ldd" and n.args[0].role == "stream":
                # staged into M before the loop over lanes, which then touches M alone (LLVM
                # would need a run-time overlap check per access pair of two arrays)
                slot = lay.m_slots
                lay.m_slots += 1
                st, idx = n.args
                src = f"S[(sb_{_ident(st.name)} + {P}{idx.id}) * {L} + q]"
                staging.append(f"for q in range(L):\n    M[{slot * L} + q] = {src}")
                lane_lines.append(f"{P}{n.id} = M[{slot * L} + {lv}]")
                continue
            lane_lines.append(_stmt(n, lay, True, P, lv))
        post: list[str] = []
        for st, flat, v in writes:  # history writes: via M, copied to R after the loop
            slot = lay.m_slots
            lay.m_slots += 1
            vx = f"{P}{v.id}" if isinstance(v, tr.Node) else _const(v)
            fx = f"{P}{flat.id}" if isinstance(flat, tr.Node) else _const(flat)
            lane_lines.append(f"M[{slot * L} + {lv}] = {vx}")
            post += ["for q in range(L):",
                     f"    R[({lay.r_base[st.name]} + {fx}) * {L} + q] = M[{slot * L} + q]"]
        uni_lines = [_stmt(n, lay, False, P, lv) for n in uni]
        for blk in staging:
            uni_lines.extend(blk.split("\n"))
        staging.clear()
        return uni_lines, lane_lines, post

    def ref(v, phase):
        return f"{pre[phase]}{v.id}" if isinstance(v, tr.Node) else _const(v)

    sincos: dict[int, tuple] = {}  # sin and cos of one argument: one vsincos
    staging: list[str] = []

    def m_at(key, phase):
        st, flat = key
        return f"M[{(lay.m_base[st.name] + flat) * L} + {lvar[phase]}]"

    for name, ub in lay.s_ubase.items():
        lines.append(f"    sb_{_ident(name)} = int(U[{ub}])")
    # prologue
    stop = lp["stop"]
    pu, pl, pp = emit_phase("pro", [*list(stores["pro"].values()), stop])
    lines += ["    " + s for s in pu]
    lines.append("    for lp in range(L):")
    lines += ["        " + s for s in pl]
    for key, v in stores["pro"].items():
        lines.append(f"        {m_at(key, 'pro')} = {ref(v, 'pro')}")
    lines.append("        pass")
    lines += ["    " + s for s in pp]
    # the period loop
    bu, bl, bp = emit_phase("body", [*list(stores["body"].values()), lp["alive_out"]])
    lines.append(f"    hi = int({ref(stop, 'pro')})")
    lines.append("    for k in range(hi):")
    lines += ["        " + s for s in bu]
    lines.append("        n_alive = 0")
    lines.append("        for lb in range(L):")
    lines += ["            " + s for s in bl]
    for key, v in stores["body"].items():
        lines.append(f"            {m_at(key, 'body')} = {ref(v, 'body')}")
    alive = ref(lp['alive_out'], 'body')
    lines.append(f"            M[{lay.alive * L} + lb] = select({alive}, 1.0, 0.0)")
    lines.append(f"            n_alive += select({alive}, 1, 0)  # an integer sum vectorises")
    lines += ["        " + s for s in bp]
    lines.append("        if n_alive == 0:")
    lines.append("            break")
    # epilogue
    eu, el, ep = emit_phase("epi", list(stores["epi"].values()) + [r for r in res])
    lines += ["    " + s for s in eu]
    lines.append("    for le in range(L):")
    lines += ["        " + s for s in el]
    for key, v in stores["epi"].items():
        lines.append(f"        {m_at(key, 'epi')} = {ref(v, 'epi')}")
    for slot, r in zip(lay.results, res, strict=False):
        lines.append(f"        M[{slot * L} + le] = {ref(r, 'epi')}")
    lines += ["    " + s for s in ep]
    lines += ["", "", "@kernel(parallel=True)", "def blocks(Ms, Ss, U, Rs):",
              "    for b in prange(Ms.shape[0]):", "        block(Ms[b], Ss[b], U, Rs[b])", ""]
    src = "\n".join(lines)
    return src, lay


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def _powi(x: str, n: int) -> str:
    """``x ** n`` for an integer ``n`` as the products numba's static power forms (square and
    multiply, in its order; its leading ``1 *`` is exact and left out), with no loop."""
    res, val, e = None, x, abs(n)
    while e:
        if e & 1:
            res = val if res is None else f"({res} * {val})"
        e >>= 1
        if e:
            val = f"({val} * {val})"
    return f"(1.0 / {res})" if n < 0 else res


def _stmt(n: tr.Node, lay: Layout, lane: bool, P: str, lv: str) -> str:
    """``P<id> = <expression>`` of node ``n`` (``lv``: the loop variable over lanes)."""
    L = lay.lanes

    def a(i):
        x = n.args[i]
        return f"{P}{x.id}" if isinstance(x, tr.Node) else _const(x)

    op = n.op
    if op == "ldm" or op == "ldp":
        st, flat = n.args[0], n.args[1]
        e = f"M[{(lay.m_base[st.name] + flat) * L} + {lv}]"
    elif op == "ldu":
        st, flat = n.args
        e = f"U[{lay.u_base[st.name] + flat}]"
        if st.integer:
            e = f"int({e})"
    elif op == "ldd":  # a stream's or a history's row is staged by emit_phase
        st, idx = n.args
        if st.role == "uniform":
            e = f"U[{lay.u_base[st.name]} + {P}{idx.id}]"
        else:
            e = f"M[({lay.m_base[st.name]} + {P}{idx.id}) * {L} + {lv}]"
    elif op == "k":
        e = "k"
    elif op == "sel":
        e = f"select({a(0)}, {a(1)}, {a(2)})"
    elif op == "not":
        e = f"(not {a(0)})"
    elif op == "neg":
        e = f"(-{a(0)})"
    elif op == "pos":
        e = a(0)
    elif op == "pow" and isinstance(n.args[1], int) and not isinstance(n.args[1], bool) \
            and 0 < abs(n.args[1]) <= 64:
        e = _powi(a(0), n.args[1])
    elif op in _BIN:
        e = f"({a(0)} {_BIN[op]} {a(1)})"
    elif op in ("min", "max") and len(n.args) == 2:
        # numba's min / max: select(b < a, b, a) / select(b > a, b, a), written with the select
        # instruction (numba calls a helper for them, which keeps the loop scalar)
        cmp = "<" if op == "min" else ">"
        e = f"select({a(1)} {cmp} {a(0)}, {a(1)}, {a(0)})"
    elif op == "atan":
        e = f"vatan2({a(0)}, 1.0)" if lane else f"math.atan({a(0)})"
    else:
        fn = (_LANE_FN if lane else _UNIFORM_FN)[op]
        e = f"{fn}({', '.join(a(i) for i in range(len(n.args)))})"
    return f"{P}{n.id} = {e}"


def source_hash(src: str) -> str:
    return hashlib.sha256(src.encode()).hexdigest()[:20]
