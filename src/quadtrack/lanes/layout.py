"""The memory of a lane program and what of a trace is live in it (:func:`prepare`), for the
LLVM printer (:mod:`quadtrack.lanes.llvmgen`).

Memory of a block of ``L`` lanes (one float64 array ``M``, structure of arrays): every element
of every per-run array (state, buffers, accumulator, parameters, the locals the period loop
carries, the alive flag) has a slot, and lane ``l`` of slot ``s`` is ``M[s * L + l]``, so the
loop over lanes reads and writes unit-stride rows at constant offsets. Read-only per-run
streams indexed by time (sensor noise, wind) are ``S[(base + index) * L + l]``; values shared by
the block (options, reference, sensor settings) are ``U[base + index]``, and everything computed
from them and from time alone is computed once per period, outside the loop over lanes. History
rings (sensor latency) are ``R``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from quadtrack.lanes import trace as tr

__all__ = ["Layout", "Plan", "prepare"]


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
