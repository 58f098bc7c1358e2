"""The lane-batched engine (issue 13): the tracer turns scalar kernels into branch-free lane
programs that compute what the kernels compute; the engine flies runs in lane blocks and agrees
with the scalar engine."""

from __future__ import annotations

import builtins
import dataclasses
import json
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from quadtrack._jit import kernel
from quadtrack.analysis.streaming import G_SAT, metrics_from_accumulator
from quadtrack.campaign.batch import fly_batch
from quadtrack.control.geometric import SE3Gains
from quadtrack.disturbance.sinusoid import D_PHASE
from quadtrack.lanes import trace as tr
from quadtrack.lanes.engine import _Program, fly_lanes
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sim.engine import pack
from quadtrack.sim.loop import B_POSITION
from quadtrack.sim.status import DIVERGED, OK
from quadtrack.vehicle.params import V_MASS


@kernel(inline=True)
def _clip(v, lo, hi):
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@kernel(inline=True)
def _sign_and_scale(v, p):
    s = 1.0
    if v < 0.0:
        s = -1.0
        v = -v
    return s, v * p


@kernel
def _toy(x, p, out):
    a = x[0] * p[0]
    if p[1] > 0.0:  # a parameter: a guard
        a = a + 1.0
    b = _clip(x[1], -1.0, 1.0)
    c = math.sin(a) if x[2] > 0.0 else math.cos(a)
    total = 0.0
    for i in range(3):
        if x[i] > 0.5 and not x[i] > 2.0:
            total += x[i]
        elif x[i] < -1.0 or x[i] != x[i]:
            total -= 1.0
    s, q = _sign_and_scale(x[3], p[2])
    out[0] = a
    out[1] = b
    out[2] = c
    out[3] = total
    out[4] = s * q + min(x[0], x[1]) - max(abs(x[2]), 0.25)
    if x[0] < 0.0:
        out[5] = math.atan2(x[1], x[0])
    else:
        out[5] = math.sqrt(x[0])
        if x[1] > 0.0:
            out[5] += 1.0


@kernel
def _break_on_state(x, out):
    for i in range(3):
        if x[i] > 0.0:
            break
        out[i] = 1.0


@kernel
def _return_in_loop(x):
    for i in range(3):
        if x[i] > 0.0:
            return i
    return -1


def _trace_toy(p):
    holder = {}

    def make():
        x = tr.TArray.of("x", "state", np.zeros(4))
        pa = tr.TArray.of("p", "param", p)
        out = tr.TArray.of("out", "state", np.zeros(6))
        holder["out"] = out
        return x, pa, out

    t = tr.trace(_toy, make)
    stores = t.stores["pro"]
    return t, [stores.get((holder["out"].st, i), 0.0) for i in range(6)]


def test_traced_program_computes_what_the_kernel_computes():
    """Branches on the state become selects, early returns and short-circuit conditions keep
    their meaning: the traced values equal the compiled kernel's, bit for bit, on 400 random
    states (nan included)."""
    p = np.array([1.3, 1.0, 0.7])
    t, outs = _trace_toy(p)
    assert all(n.op != "sel" or n.lane for n in t.nodes if isinstance(n, tr.Node))
    assert sum(n.op == "sel" for n in t.nodes) >= 6  # the branches on x were merged
    rng = np.random.default_rng(3)
    xs = rng.normal(0.0, 1.5, (400, 4))
    xs[::37, 1] = np.nan
    xs[::41, 0] = 0.0
    for x in xs:
        want = np.zeros(6)
        _toy(x, p, want)
        got = np.array(tr.evaluate(outs, {"x": x, "p": p, "out": np.zeros(6)}), dtype=float)
        np.testing.assert_array_equal(got, want)


def test_guards_tell_which_runs_a_program_serves():
    p = np.array([1.3, 1.0, 0.7])
    t, _ = _trace_toy(p)
    guards = [g for g, _ in t.guards]
    sig = tuple(v for _, v in t.guards)
    assert tr.evaluate_guards(guards, {"p": p}) == sig
    assert tr.evaluate_guards(guards, {"p": np.array([9.0, 2.0, -1.0])}) == sig  # same branch
    assert tr.evaluate_guards(guards, {"p": np.array([1.3, -1.0, 0.7])}) != sig  # the other
    # the engine keys the guards' outcome by the values they read (here p[1] alone)
    assert tr.guard_inputs(guards) == [("p", 1)]
    prog = _Program(key=(), guards=guards, signature=sig, layout=None, module=None,
                    inputs=tr.guard_inputs(guards))
    cases = [([1.3, 1.0, 0.7], True), ([9.0, 2.0, -1.0], True), ([1.3, -1.0, 0.7], False),
             ([5.0, -1.0, 2.0], False), ([0.0, 2.0, 0.0], True)]
    for v, want in cases:
        run = SimpleNamespace(p=np.array(v))
        assert prog.serves(run, {"p": run.p})[0] is want
    assert len(prog.memo) == 3  # p[1] = 1, 2, -1: the fourth and fifth runs were looked up
    # and as plain data (the disk cache of programs), through JSON
    compact = json.loads(json.dumps(tr.compact_guards(guards)))
    for v, _ in cases:
        env = {"p": np.array(v)}
        assert tr.evaluate_compact(compact, env) == tr.evaluate_guards(guards, env)


def test_untraceable_constructs_are_named():
    def make():
        return tr.TArray.of("x", "state", np.zeros(3)), tr.TArray.of("out", "state", np.zeros(3))

    with pytest.raises(tr.TraceError, match="break on the state"):
        tr.trace(_break_on_state, make)
    with pytest.raises(tr.TraceError, match="return inside a loop"):
        tr.trace(_return_in_loop, lambda: (tr.TArray.of("x", "state", np.zeros(3)),))


def _paper_runs(duration=12.0, substeps=4):
    sc = load_scenario("paper").with_overrides({"simulation.duration": duration,
                                                 "simulation.substeps": substeps})
    base = pack(sc, "RAS-BSC")
    runs = []
    for k in range(21):  # the plant's mass from -20 % to +20 %
        v = base.vehicle.copy()
        v[V_MASS] *= 0.8 + 0.02 * k
        runs.append(dataclasses.replace(base, vehicle=v))
    b = base.bounds.copy()
    b[B_POSITION] = 0.05  # leaves its bounds within the first second: stops early
    runs.insert(5, dataclasses.replace(base, bounds=b))
    return runs


@pytest.fixture(scope="module")
def paper_lanes():
    runs = _paper_runs()
    rep: dict = {}
    final: list = []
    out = fly_batch(runs, final, engine="lanes", report=rep)
    return runs, out, final, rep


def test_lane_engine_agrees_with_the_scalar_engine(paper_lanes):
    """RAS-BSC on the paper's plant, 22 runs in two lane blocks (one padded), one of them
    stopping early: status and periods equal, final states within 1e-9 relative of the scalar
    engine (measured: 2.5e-11), every stored metric within 1e-9 (measured: 8e-15)."""
    runs, (st, per, acc, _), final, rep = paper_lanes
    assert rep["lanes"] == len(runs) and rep["scalar"] == 0
    sfinal: list = []
    st2, per2, acc2, _ = fly_batch(runs, sfinal, engine="scalar")
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    assert st[5] == DIVERGED and per[5] < per[0] / 5 and (st[np.arange(22) != 5] == OK).all()
    for a, b in zip(final, sfinal, strict=False):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(acc), np.isnan(acc2))
    # the accumulators (their last-input entries are moments near 0: an absolute floor)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10)
    worst = 0.0
    for r, a, b in zip(runs, acc, acc2, strict=False):  # the metrics a campaign stores
        ma = metrics_from_accumulator(a, r.metrics, "ok")
        mb = metrics_from_accumulator(b, r.metrics, "ok")
        for k, v in mb.items():
            if isinstance(v, float) and math.isfinite(v) and v != 0.0:
                worst = max(worst, abs(ma[k] - v) / abs(v))
            elif isinstance(v, float):
                assert ma[k] == v or (math.isnan(ma[k]) and math.isnan(v)), k
    assert worst <= 1e-9


def test_lane_engine_is_deterministic_and_lanes_are_independent(paper_lanes, monkeypatch):
    """The same runs give bit-identical results run after run, and a run's result does not
    depend on its lane, on its block's other runs or on the block's width (8 lanes, two AVX2
    registers per value, and 4; whichever the fixture flew)."""
    runs, (st, _per, acc, _), final, _ = paper_lanes
    order = list(range(len(runs)))[::-1]
    f2: list = []
    monkeypatch.setenv("QUADTRACK_LANES", "8")
    st2, _per2, acc2, _ = fly_batch([runs[i] for i in order], f2, engine="lanes")
    monkeypatch.setenv("QUADTRACK_LANES", "4")
    np.testing.assert_array_equal(st2, st[order])
    np.testing.assert_array_equal(acc2, acc[order])
    for j, i in enumerate(order):
        np.testing.assert_array_equal(f2[j], final[i])
    f3: list = []
    _, _, acc3, _ = fly_batch(runs[:3], f3, engine="lanes")
    np.testing.assert_array_equal(acc3, acc[:3])
    # with a run of another group (another duration) in the same call: the blocks of both
    # groups are flown together, and neither changes the other
    short = dataclasses.replace(runs[1], n_steps=runs[1].n_steps // 2)
    _, per4, acc4, _ = fly_batch([*runs[:3], short], engine="lanes")
    np.testing.assert_array_equal(acc4[:3], acc[:3])
    _, per5, acc5, _ = fly_batch([short], engine="lanes")
    np.testing.assert_array_equal(acc4[3], acc5[0])
    assert per4[3] == per5[0] < per4[1]


def test_runs_with_their_own_disturbance_phases_share_a_block():
    """The disturbance (60) is a lane value: six paper runs with random phases (what the
    robustness campaign draws) fly in two blocks of 4, not six blocks of one run, and agree
    with the scalar engine as the mass sweep does (measured: final states 9.5e-13)."""
    sc = load_scenario("paper").with_overrides({"simulation.duration": 3.0})
    base = pack(sc, "RAS-BSC")
    rng = np.random.default_rng(7)
    runs = []
    for _ in range(6):
        d = base.disturbance.copy()
        d[D_PHASE:D_PHASE + 6] = rng.uniform(0.0, 2 * math.pi, 6)
        runs.append(dataclasses.replace(base, disturbance=d))
    st, per, acc, rep = fly_lanes(runs, lanes=4)
    assert rep.blocks == 2 and rep.programs == 1 and rep.lanes == 6
    fs: list = []
    st2, per2, acc2, _ = fly_batch(runs, fs, engine="scalar")
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    fl: list = []
    fly_batch(runs, fl, engine="lanes")
    for a, b in zip(fl, fs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10)
    assert len({tuple(r.disturbance) for r in runs}) == 6  # six disturbances indeed


def _mass_sweep(sc, controller: str, n: int, first: float = 0.9, step: float = 0.05):
    """``n`` packed runs of ``sc`` with the plant's mass at ``first``, ``first + step``, ... of
    its value."""
    base = pack(sc, controller)
    runs = []
    for k in range(n):
        v = base.vehicle.copy()
        v[V_MASS] *= first + step * k
        runs.append(dataclasses.replace(base, vehicle=v))
    return runs


def _both_engines(runs):
    """``(lanes, scalar, report)``: each ``(status, periods, accumulators, final states)``."""
    fl: list = []
    fs: list = []
    rep: dict = {}
    st, per, acc, _ = fly_batch(runs, fl, engine="lanes", report=rep)
    st2, per2, acc2, _ = fly_batch(runs, fs, engine="scalar")
    return (st, per, acc, fl), (st2, per2, acc2, fs), rep


def test_lane_engine_agrees_on_the_realistic_f450():
    """The F450 with rotor dynamics, rotor-level allocation, sensor noise and latency (the
    history ring), Dryden wind: lanes agree with the scalar engine (measured: final states
    2.7e-12, metrics 7e-15 relative)."""
    sc = load_scenario("f450-realistic").with_overrides({"simulation.duration": 3.0})
    (st, per, acc, fl), (st2, per2, acc2, fs), rep = _both_engines(_mass_sweep(sc, "RAS-BSC", 5))
    assert rep["lanes"] == 5
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    for a, b in zip(fl, fs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    # every accumulator within 1e-9, the counts of saturated periods exactly: the actuation
    # reports a channel the rotors deliver as commanded (rotors.applied_inputs_into), so that
    # rounding decides no count (before it did, up to 2 of 1201 periods differed in a run;
    # here no rotor limit cuts a channel, and no period counts; test_se3s_integrals_fly_in_lanes
    # has thousands that do)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10)
    sat = slice(G_SAT, G_SAT + 4)
    np.testing.assert_array_equal(acc[:, sat], acc2[:, sat])


#: SE3's equal-bandwidth position loop (its defaults are PX4's, stiffer: with them the lightest
#: run saturates too, and its saturated moments meet ties that rounding tips)
_SLOW = {"controller_gains.SE3.kx": list(SE3Gains.procedure().kx),
         "controller_gains.SE3.kv": list(SE3Gains.procedure().kv)}


def test_se3s_integrals_fly_in_lanes():
    """SE3 with both its integrals on (the attitude's is off by default; a tuning searches it),
    without its thrust vector's limits (Lee et al.'s law), on the raw sensors and with the
    equal-bandwidth position loop (with PX4's stiffer one the lightest run saturates as well,
    and its saturated moments meet ties that rounding tips: 1e-7 apart after 3 s): lanes agree
    with the scalar engine on the F450, 0.9 to 1.4 of its model's mass, where the integrals
    carry the weight the model lacks or has too much and, from 1.2, the rotors saturate while
    the integrals hold (conditional integration; measured: final states 3.8e-12 relative).
    Until the actuation reported the channels the rotors deliver as commanded, rounding decided
    whether a saturated period integrated (the lanes ended tens of per cent away after 3 s, as
    did the scalar engine with the mass one ulp larger); the logic is tested in test_se3.py."""
    over = {"simulation.duration": 3.0, "controller_gains.SE3.ki": [0.4, 0.4, 2.0],
            "controller_gains.SE3.kI": [4.8, 4.8, 1.2], "controller_gains.SE3.tilt_max_deg": 90.0,
            "estimation.kind": "none", **_SLOW}
    sc = load_scenario("f450-bench").with_overrides(over)
    runs = _mass_sweep(sc, "SE3", 6, 0.9, 0.1)
    (st, per, acc, fl), (st2, per2, acc2, fs), rep = _both_engines(runs)
    assert rep["lanes"] == 6 and not rep.get("fallback")
    assert acc2[-1, G_SAT] > 100 and acc2[0, G_SAT] == 0  # the heaviest saturate, for long
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    for a, b in zip(fl, fs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10)
    off = load_scenario("f450-bench").with_overrides({
        "simulation.duration": 3.0, "controller_gains.SE3.ki": [0.0, 0.0, 0.0],
        "controller_gains.SE3.kI": [0.0, 0.0, 0.0], "controller_gains.SE3.tilt_max_deg": 90.0,
        "estimation.kind": "none", **_SLOW})
    plain = [dataclasses.replace(r, gains=pack(off, "SE3").gains) for r in runs]
    fo: list = []
    fly_batch(plain, fo, engine="scalar")
    assert all(abs(a[2] - b[2]) > 1e-3 for a, b in zip(fl, fo, strict=True))  # z: they act


def test_lane_campaign_local_and_on_dask_are_bit_identical(tmp_path):
    """A campaign in lanes gives the same stored results locally and on a Dask cluster of two
    worker processes (chunks of 2 runs there, one chunk of 6 locally)."""
    distributed = pytest.importorskip("distributed")
    import pandas as pd

    from quadtrack.campaign import load_campaign_spec, load_results, run_campaign

    spec = load_campaign_spec({
        "name": "lanes-dask", "scenario": "paper", "controllers": ["RAS-BSC"], "runs": 6,
        "seed": 3, "overrides": {"simulation.duration": 5.0},
        "parameters": [{"field": "mismatch.mass", "distribution": "uniform", "low": 0.9,
                        "high": 1.1}]})
    kw = {"figures": False, "progress": False, "echo": None, "engine": "lanes"}
    local = run_campaign(spec, tmp_path / "local", **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_campaign(spec, tmp_path / "dask", scheduler=client, runs_per_chunk=2, **kw)
    assert remote.flown == 6

    def frame(d):
        df = load_results(d).drop(columns=["wall_time_s"], errors="ignore")
        return df.sort_values(["run", "controller"]).reset_index(drop=True)

    pd.testing.assert_frame_equal(frame(local.out), frame(remote.out), check_exact=True)
    scalar = run_campaign(spec, tmp_path / "scalar", **dict(kw, engine="scalar"))
    a, b = frame(local.out), frame(scalar.out)
    cols = [c for c in a.columns if c.startswith(("rmse", "control_effort", "max_tilt"))]
    assert len(cols) >= 4
    for col in cols:
        np.testing.assert_allclose(a[col], b[col], rtol=1e-9, err_msg=col)


def test_an_untraceable_configuration_flies_scalar_and_says_so(tmp_path, monkeypatch):
    """When the tracer meets a construct it cannot batch, those runs fly on the scalar engine,
    with the same results, and the campaign says how many and why."""
    from quadtrack.campaign import load_campaign_spec, load_results, run_campaign
    from quadtrack.lanes import engine as le

    def refuse(*a, **k):
        raise tr.TraceError("a while loop in some_kernel (somewhere.py:1)")

    monkeypatch.setattr(le.tr, "trace", refuse)
    monkeypatch.setattr(le, "_PROGRAMS", {})
    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path / "cache"))  # no recorded program
    spec = load_campaign_spec({"name": "fallback", "scenario": "paper",
                               "controllers": ["RAS-BSC"], "runs": 3, "seed": 1,
                               "overrides": {"simulation.duration": 2.0}})
    said: list[str] = []
    res = run_campaign(spec, tmp_path / "lanes", figures=False, progress=False,
                       echo=said.append, engine="lanes")
    assert any("3 runs flown on the scalar engine (a while loop in some_kernel" in s
               for s in said)
    ref = run_campaign(spec, tmp_path / "scalar", figures=False, progress=False, echo=None,
                       engine="scalar")
    a = load_results(res.out).drop(columns=["wall_time_s"])
    b = load_results(ref.out).drop(columns=["wall_time_s"])
    import pandas as pd

    pd.testing.assert_frame_equal(a, b, check_exact=True)


@kernel
def _toy_loop(x, p, out, n):
    s = 0.0
    for k in range(n):
        a = x[0] * p[0] + x[1] * k
        b = x[2] - p[1]
        out[0] += min(a, b) - max(a, b)  # numba's min / max with nan
        out[1] += (k % 3) - (k - 5) // 3 + (k - 7) % 4  # Python's floor division and modulo
        out[2] += 1.0 if a < b else (2.0 if a != a or b != b else 0.0)
        out[3] += abs(b) + math.copysign(1.0, b) + math.floor(a) + int(min(1e6, max(-1e6, b)))
        out[4] += (math.sin(a) + math.cos(b) + math.atan2(a, b)
                   + math.asin(min(1.0, max(-1.0, 0.1 * a))) + math.acos(min(1.0, 0.2 * abs(b))))
        out[5] += math.exp(-abs(a)) + math.log(1.0 + abs(b)) + math.tanh(a) + math.sqrt(abs(a))
        out[6] += a ** 3 + (b ** -2 if b != 0.0 else 0.0)
        out[7] += 1.0 if math.isfinite(a / b) else -1.0
        s += 0.5 * out[0]
        x[0] = x[0] + 0.01 * math.sin(s)
        if out[3] > 1e3:
            break
    return s


def test_the_llvm_backend_computes_what_numba_computes(tmp_path):
    """Every operation the IR backend prints, on a toy period loop over four lanes (one with
    a nan, one that stops early): the integer, comparison and branch results equal numba's
    compile of the kernel exactly, the float results within rounding (fused multiply-adds,
    transcendentals within 2 ulp)."""
    from quadtrack.lanes import llvmgen

    W, n = 4, 25
    xs = np.array([[0.3, 0.02, 1.7], [-1.2, 0.05, np.nan], [2.5, -0.3, -4.0],
                   [40.0, 3.0, 0.0]])
    ps = np.array([[1.1, 0.4], [0.9, -0.2], [1.3, 0.1], [1.0, 0.0]])

    def make():
        return (tr.TArray.of("x", "state", xs[0]), tr.TArray.of("p", "param", ps[0]),
                tr.TArray.of("out", "state", np.zeros(8)),
                tr.TArray.of("n", "uniform", np.array([float(n)]), opaque=True)[0])

    t = tr.trace(_toy_loop, make, keep=frozenset({"x", "out"}))
    ir, lay = llvmgen.generate(t, {"x", "out"}, W)
    prog = llvmgen.compile_ir(ir, tmp_path)
    M = np.zeros(lay.m_slots * W)
    Mv = M.reshape(lay.m_slots, W)
    Mv[lay.m_base["x"]:lay.m_base["x"] + 3] = xs.T
    Mv[lay.m_base["p"]:lay.m_base["p"] + 2] = ps.T
    Mv[lay.alive] = 1.0
    U = np.zeros(max(lay.u_size, 1))
    U[lay.u_base["n"]] = n
    prog.block(M, np.zeros(8), U, np.zeros(8))
    o = lay.m_base["out"]
    for ln in range(W):
        x, out = xs[ln].copy(), np.zeros(8)
        s = _toy_loop(x, ps[ln], out, n)
        got = Mv[o:o + 8, ln]
        np.testing.assert_array_equal(got[[1, 2, 7]], out[[1, 2, 7]])  # exact
        np.testing.assert_allclose(got, out, rtol=1e-12, atol=0.0, equal_nan=True)
        np.testing.assert_allclose(Mv[lay.results[0], ln], s, rtol=1e-12, equal_nan=True)
        np.testing.assert_allclose(Mv[lay.m_base["x"], ln], x[0], rtol=1e-12)
    assert Mv[o + 2, 1] == 2.0 * n  # the nan lane took the nan branch in every period
    # the fourth lane leaves the loop early (out[3] grows past 1e3), the others run n periods
    assert Mv[o + 3, 3] > 1e3 and Mv[o + 3, 0] < 1e3


def test_a_later_process_loads_the_program_without_tracing(tmp_path, monkeypatch, caplog):
    """The LLVM backend records each program (guards, layout, object code) in the cache: a new
    process flies the same configuration without tracing, bit for bit; an entry whose object
    file is gone is traced again. Tracing and compiling is announced (the command line shows
    it), loading is not."""
    import logging

    from quadtrack.lanes import engine as le

    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(le, "_PROGRAMS", {})
    caplog.set_level(logging.INFO, logger="quadtrack.lanes")
    runs = _paper_runs(duration=1.0)[:5]
    fa: list = []
    sa, pa, aa, _ = fly_batch(runs, fa, engine="lanes")
    assert len(list((tmp_path / "lanes").glob("quadtrack_programs_*.json"))) == 1
    notes = [r.getMessage() for r in caplog.records]
    assert notes[0].startswith("lane engine: tracing and compiling")
    assert notes[1].startswith("lane engine: 1 new program ready in ")
    caplog.clear()
    trace = le.tr.trace

    def no_trace(*a, **k):
        raise AssertionError("traced")

    monkeypatch.setattr(le, "_PROGRAMS", {})  # as a new process
    monkeypatch.setattr(le.tr, "trace", no_trace)
    fb: list = []
    sb, pb, ab, _ = fly_batch(runs, fb, engine="lanes")
    assert caplog.records == []
    np.testing.assert_array_equal(sa, sb)
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(aa, ab)
    for a, b in zip(fa, fb, strict=True):
        np.testing.assert_array_equal(a, b)
    for o in (tmp_path / "lanes").glob("*.o"):
        o.unlink()
    monkeypatch.setattr(le, "_PROGRAMS", {})
    monkeypatch.setattr(le.tr, "trace", trace)
    fc: list = []
    sc, _, ac, _ = fly_batch(runs, fc, engine="lanes")
    np.testing.assert_array_equal(sc, sa)
    np.testing.assert_array_equal(ac, aa)
    assert list((tmp_path / "lanes").glob("*.o"))


def test_a_minimum_snap_reference_flies_in_lanes():
    """The bench's gates rung (a piecewise minimum-snap reference, segments chosen by time):
    traced, no fallback, within 1e-9 of the scalar engine (RAS-BSC, measured 7.0e-13 relative;
    SE3 on this rung 3.4e-12, its rotor commands at their limits: docs/lanes.md)."""
    sc = load_scenario("f450-bench").with_overrides({
        "simulation.duration": 6.0,
        "trajectory": {"kind": "min_snap", "speed": 2.0,
                       "waypoints": [[0.0, 0.0, 2.0], [4.0, 3.0, 2.5], [8.0, -3.0, 3.0]]}})
    (st, per, acc, fl), (st2, per2, acc2, fs), rep = _both_engines(_mass_sweep(sc, "RAS-BSC", 4))
    assert rep["lanes"] == 4 and not rep["fallback"]
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    for a, b in zip(fl, fs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    # accumulators: as for the paper (moments near 0: an absolute floor)
    np.testing.assert_allclose(acc, acc2, rtol=1e-9, atol=1e-10)


def test_the_emission_order_is_the_depth_first_set_with_consumers_moved_up():
    """``_Emitter.order``: the same nodes as the plain depth-first order, each after its
    arguments, and a consumer that is the last use of an argument right behind it (which is
    what shortens the paper program's live ranges)."""
    from quadtrack.lanes import llvmgen
    from quadtrack.lanes.engine import _OUTPUTS, _trace_args
    from quadtrack.lanes.layout import prepare
    from quadtrack.sim.loop import closed_loop

    run = pack(load_scenario("paper"), "RAS-BSC")
    t = tr.trace(closed_loop, lambda: _trace_args(run), keep=frozenset(_OUTPUTS))
    tr._T = t
    try:
        plan = prepare(t, _OUTPUTS, 4)
        em = llvmgen._Emitter(t, plan.layout)
        roots = [*plan.stores["body"].values(), plan.loop["alive_out"]]
        plain = em._depth_first(roots)
        order = em.order(roots)
    finally:
        tr._T = None
    assert sorted(n.id for n in order) == sorted(n.id for n in plain)
    pos = {n.id: i for i, n in enumerate(order)}
    for n in order:
        for x in n.args:
            x = em.resolve(x)
            if isinstance(x, tr.Node):
                assert pos[x.id] < pos[n.id]
    moved = sum(1 for a, b in zip(order, plain, strict=True) if a.id != b.id)
    assert moved > len(order) // 10  # the reordering is not a no-op on a real program


def test_a_second_trace_reuses_the_rewritten_kernels_and_prints_the_same_program(monkeypatch,
                                                                                tmp_path):
    """Rewriting a kernel for tracing depends on its source alone, so a process rewrites each
    once (``trace._CODE``), and keeps it in the cache folder for later processes; a trace that
    reuses them, from memory or from the folder, gives the same program, character for
    character, as one that rewrites every kernel afresh. A damaged file is rewritten."""
    from quadtrack.lanes import llvmgen
    from quadtrack.lanes.engine import _OUTPUTS, _trace_args
    from quadtrack.sim.loop import closed_loop

    run = pack(load_scenario("f450-realistic"), "SE3")

    def program(cache=None):
        t = tr.trace(closed_loop, lambda: _trace_args(run), keep=frozenset(_OUTPUTS),
                     code_cache=cache)
        return llvmgen.generate(t, _OUTPUTS, 4)[0]

    monkeypatch.setattr(tr, "_CODE", {})
    fresh = program()
    rewritten = dict(tr._CODE)
    assert len(rewritten) > 20  # the loop, the plant, sensors, SE3, actuation, metrics
    compile_calls = []
    real = builtins.compile
    monkeypatch.setattr(tr, "compile", lambda *a: compile_calls.append(a) or real(*a),
                        raising=False)
    assert program() == fresh
    assert compile_calls == [] and tr._CODE == rewritten
    # kept on disk: a process that has not rewritten them (an empty _CODE) reads them
    monkeypatch.setattr(tr, "_CODE", {})
    assert program(tmp_path) == fresh and len(compile_calls) == len(rewritten)
    files = sorted(tmp_path.glob("quadtrack_rewritten_*.marshal"))
    assert len(files) == len(rewritten)
    monkeypatch.setattr(tr, "_CODE", {})
    compile_calls.clear()
    assert program(tmp_path) == fresh and compile_calls == []
    files[0].write_bytes(b"not code")  # damaged: rewritten again, and the file mended
    monkeypatch.setattr(tr, "_CODE", {})
    assert program(tmp_path) == fresh and len(compile_calls) == 1
    monkeypatch.setattr(tr, "_CODE", {})
    assert program(tmp_path) == fresh and len(compile_calls) == 1


def test_programs_compile_in_processes_of_their_own_to_the_same_object_code(tmp_path,
                                                                            monkeypatch):
    """A traced program compiles in a process of its own (``lanes/_objcode.py`` as a
    script), several at once; its object code is byte for byte what compiling it in this
    process gives, which is also what the engine falls back to when no process starts."""
    import subprocess

    from quadtrack.lanes import llvmgen

    def make():
        return (tr.TArray.of("x", "state", np.zeros(3)), tr.TArray.of("p", "param", np.ones(2)),
                tr.TArray.of("out", "state", np.zeros(8)),
                tr.TArray.of("n", "uniform", np.array([5.0]), opaque=True)[0])

    t = tr.trace(_toy_loop, make, keep=frozenset({"x", "out"}))
    irs = [llvmgen.generate(t, {"x", "out"}, W)[0] for W in (4, 8)]
    started = []
    real_run = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda cmd, **k: started.append(cmd) or real_run(
        cmd, **k))
    (tmp_path / "a").mkdir()
    futures = [llvmgen.compile_async(ir, tmp_path / "a") for ir in irs]  # both at once
    progs = [f.result() for f in futures]
    assert len(started) == 2 and all(c[1].endswith("_objcode.py") for c in started)
    here = [llvmgen._compile_here(ir) for ir in irs]
    for p, obj in zip(progs, here, strict=True):
        assert (tmp_path / "a" / f"{p.name}.o").read_bytes() == obj
    # no process: compiled here, to the same file

    def no_process(*a, **k):
        raise OSError("no processes here")

    monkeypatch.setattr(subprocess, "run", no_process)
    (tmp_path / "b").mkdir()
    p = llvmgen.compile_ir(irs[0], tmp_path / "b")
    assert (tmp_path / "b" / f"{p.name}.o").read_bytes() == here[0]
    assert not list((tmp_path / "b").glob("*.tmp"))


def test_a_forked_child_forgets_the_compiles_of_its_parent(monkeypatch, tmp_path):
    """A process forked while programs compile has none of the threads that would finish
    them: it drops them (and traces them again) instead of waiting forever, and closes its
    copies of their claims' locks (without releasing the parent's)."""
    from concurrent.futures import Future

    from quadtrack.lanes import engine as le
    from quadtrack.lanes import llvmgen

    fd = os.open(tmp_path / "claim.lock", os.O_RDWR | os.O_CREAT)
    pending = _Program(key=("k",), guards=[], signature=(), layout=None, module=None,
                       compiling=(Future(), None), claim=fd)
    done = _Program(key=("k",), guards=[], signature=(), layout=None, module=object())
    monkeypatch.setattr(le, "_PROGRAMS", {("k",): [pending, done]})
    monkeypatch.setattr(le, "_HELD", {("k",)})
    monkeypatch.setattr(llvmgen, "_COMPILES", {"quadtrack_lanes_x": Future()})
    le._after_fork()
    assert le._PROGRAMS == {("k",): [done]}
    assert pending.claim is None and not le._HELD
    with pytest.raises(OSError):
        os.fstat(fd)
    pid = os.fork()
    if pid == 0:  # the child: llvmgen's hook cleared the compiles under way
        os._exit(0 if not llvmgen._COMPILES else 1)
    assert os.waitpid(pid, 0)[1] == 0


def test_a_small_batch_flies_the_wider_program_this_process_holds(monkeypatch, tmp_path):
    """Where a group would get blocks of 4 and the process (or the disk cache) holds the
    group's program for blocks of 8 only (a campaign's last, smaller batch; an earlier
    campaign of another size), it flies those: a run's results do not depend on its block's
    width, and a compile is saved. ``$QUADTRACK_LANES`` is kept."""
    from quadtrack.lanes import engine as le

    monkeypatch.delenv("QUADTRACK_LANES", raising=False)
    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path))  # nothing on disk
    run = _paper_runs(duration=1.0)[0]
    narrow = le.default_lanes(3)  # one vector register: 4 with AVX2, 8 with AVX-512

    def held(*widths):
        return {(le._key(run), w): [_Program(
            key=(), guards=[], signature=(), layout=None, module=object())] for w in widths}

    monkeypatch.setattr(le, "_PROGRAMS", held(8))
    assert le._built_width(run, narrow, le._key(run)) == 8
    monkeypatch.setattr(le, "_PROGRAMS", held(8, narrow))
    assert le._built_width(run, narrow, le._key(run)) == narrow
    monkeypatch.setattr(le, "_PROGRAMS", {})
    assert le._built_width(run, narrow, le._key(run)) == narrow
    on_disk = held(8)  # recorded by an earlier process: found through _from_disk
    monkeypatch.setattr(le, "_from_disk", lambda r, key: on_disk.get(key, [None])[0])
    assert le._built_width(run, narrow, le._key(run)) == 8
    monkeypatch.setattr(le, "_PROGRAMS", held(8))
    monkeypatch.setenv("QUADTRACK_LANES", "4")
    assert le._built_width(run, 4, le._key(run)) == 4


def test_auto_traces_only_configurations_that_repay_it(monkeypatch):
    """``auto`` flies a lane program's runs in lanes only when they hold AUTO_LANES_PERIODS
    control periods together; the runs of a configuration short of that in all fly scalar
    without being traced (no program of its shape key is built), with the same results."""
    from quadtrack.campaign import batch
    from quadtrack.lanes import engine as le

    monkeypatch.setattr(batch, "AUTO_LANES_PERIODS", 1000)
    sc = load_scenario("paper").with_overrides({"simulation.duration": 1.0})  # 400 periods
    big = [pack(sc, "RAS-BSC")] * 3  # 1200 periods: lanes
    small = pack(sc.with_overrides({"simulation.dt": 1 / 333}), "PID")  # 333: scalar
    rep: dict = {}
    st, per, acc, _ = fly_batch([*big, small], engine="auto", report=rep)
    assert rep["lanes"] == 3 and rep["scalar"] == 1
    assert rep["fallback"] == {"fewer than 1000 control periods of one lane program": 1}
    assert not any(k[0] == le._key(small) for k in le._PROGRAMS)
    st2, per2, acc2, _ = fly_batch([small], engine="scalar")
    assert st[3] == st2[0] and per[3] == per2[0]
    np.testing.assert_array_equal(acc[3], acc2[0])
    # below the threshold in all: the batch flies scalar, nothing traced
    rep = {}
    fly_batch(big[:2], engine="auto", report=rep)
    assert rep["lanes"] == 0 and rep["scalar"] == 2 and not rep["fallback"]


def test_the_lane_cache_is_bounded_and_keeps_what_was_used_last(tmp_path, monkeypatch):
    """Past its bound the lane cache loses its least recently used files (down to 80 %), not
    files being written nor others' files; loading a program marks its files used; a program
    whose files went is traced again, with the same results."""
    from quadtrack.lanes import engine as le

    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path))
    d = le.cache_dir()
    for k in range(10):  # 10 files of 100 bytes, file k used k hours ago
        f = d / f"quadtrack_lanes_old{k}.o"
        f.write_bytes(b"x" * 100)
        os.utime(f, (1e9 - 3600 * k, 1e9 - 3600 * k))
    (d / "quadtrack_lanes_x.123.tmp").write_bytes(b"x" * 500)  # being written
    (d / "notes.txt").write_bytes(b"x" * 500)  # not the engine's
    assert le.prune_cache(limit=2000) == 0  # under the bound: nothing goes
    assert le.prune_cache(limit=900) == 300  # down to 720 bytes: the 3 used longest ago
    left = sorted(f.name for f in d.glob("quadtrack_lanes_old*"))
    assert left == [f"quadtrack_lanes_old{k}.o" for k in range(7)]
    assert (d / "quadtrack_lanes_x.123.tmp").exists() and (d / "notes.txt").exists()
    # a loaded program's files are marked used
    runs = _paper_runs(duration=1.0)[:4]
    monkeypatch.setattr(le, "_PROGRAMS", {})
    st, per, acc, _ = fly_batch(runs, engine="lanes")
    mine = [*d.glob("quadtrack_programs_*.json"), *d.glob("quadtrack_lanes_*.o")]
    mine = [f for f in mine if "old" not in f.name]
    for f in mine:
        os.utime(f, (1e9, 1e9))
    monkeypatch.setattr(le, "_PROGRAMS", {})
    fly_batch(runs, engine="lanes")
    assert all(f.stat().st_mtime > 1e9 + 3600 for f in mine)
    # everything gone: traced and compiled again, the same numbers; the claims' lock files go
    # with their entries, but not one a process holds
    import fcntl

    held = d / "quadtrack_programs_held.lock"
    fd = os.open(held, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    assert list(d.glob("quadtrack_programs_*.lock")) != [held]
    le.prune_cache(limit=1)
    assert not list(d.glob("quadtrack_programs_*.json"))
    assert list(d.glob("quadtrack_programs_*.lock")) == [held]
    os.close(fd)
    monkeypatch.setattr(le, "_PROGRAMS", {})
    st2, per2, acc2, _ = fly_batch(runs, engine="lanes")
    np.testing.assert_array_equal(st, st2)
    np.testing.assert_array_equal(per, per2)
    np.testing.assert_array_equal(acc, acc2)


_BUILD_ONCE = r"""
import dataclasses, hashlib, json, logging, os, sys, time
import numpy as np
from quadtrack.campaign.batch import fly_batch
from quadtrack.lanes import engine as le
from quadtrack.scenario.builtin import load_scenario
from quadtrack.sim.engine import pack

sc = load_scenario("paper").with_overrides({"simulation.duration": 1.0})
runs = [pack(sc, "RAS-BSC")] * 3
notes = []
logging.getLogger("quadtrack.lanes").addHandler(
    type("H", (logging.Handler,), {"emit": lambda self, r: notes.append(r.getMessage())})())
logging.getLogger("quadtrack.lanes").setLevel(logging.INFO)
trace = le.tr.trace
def slow_trace(*a, **k):  # holds the claim long enough for the other process to meet it
    time.sleep(1.5)
    return trace(*a, **k)
le.tr.trace = slow_trace
open(os.path.join(sys.argv[1], f"ready.{os.getpid()}"), "w").close()
while len([f for f in os.listdir(sys.argv[1]) if f.startswith("ready.")]) < 2:
    time.sleep(0.01)
final = []
status, periods, acc, _ = fly_batch(runs, final, engine="lanes")
h = hashlib.sha256(np.ascontiguousarray(acc).tobytes() + np.concatenate(final).tobytes())
print(json.dumps({"traced": le._TRACED[0], "waited": any("waiting" in n for n in notes),
                  "digest": h.hexdigest()}))
"""


def test_processes_sharing_the_cache_build_a_program_once(tmp_path):
    """Two processes that need the same new program at once (Dask workers on one machine):
    the first claims it and builds it, the other waits for it and loads it from the cache,
    and both fly the same numbers."""
    import subprocess
    import sys

    env = dict(os.environ, QUADTRACK_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("QUADTRACK_LANES", None)
    procs = [subprocess.Popen([sys.executable, "-c", _BUILD_ONCE, str(tmp_path)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        outs.append(json.loads(out.strip().splitlines()[-1]))
    assert sorted(o["traced"] for o in outs) == [0, 1]
    assert [o["waited"] for o in outs if o["traced"] == 0] == [True]
    assert outs[0]["digest"] == outs[1]["digest"]
    assert not list((tmp_path / "cache" / "lanes").glob("*.tmp"))


def test_a_claim_goes_with_the_process_that_holds_it(tmp_path, monkeypatch):
    """A program's claim is a lock its process holds: while another process holds it this one
    is told it is busy; once that process is killed (SIGKILL: no clean-up of its own) the claim
    is free and this process takes it; a claim this process holds is not taken twice."""
    import signal
    import subprocess
    import sys

    from quadtrack.lanes import engine as le

    monkeypatch.setenv("QUADTRACK_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(le, "_HELD", set())
    key = (("shape",), 8)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('held', flush=True)\ntime.sleep(60)\n",
         str(le._claim_path(key))], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert le._claim(key) is le._BUSY
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    fd = le._claim(key)
    assert isinstance(fd, int) and key in le._HELD
    assert le._claim(key) is None  # held here already: the trace goes on without a second
    le._release(key, fd)
    assert key not in le._HELD
