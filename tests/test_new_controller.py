"""Adding a controller is its module, one registry line and the regenerated dispatch: the
template of ``docs/controllers.md`` (``docs/smc_controller.py``, a sliding-mode law) added to a
copy of the package flies the engine and ``FlightController``, reads its gains from a scenario
table, and is tunable (its certificate holds), with nothing else edited. The copy runs with
numba's JIT off (the kernels as Python), so no compiler is waited on."""

from __future__ import annotations

import difflib
import filecmp
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import quadtrack
from quadtrack.control import dispatchgen
from quadtrack.control.registry import CONTROLLERS

PKG = Path(quadtrack.__file__).resolve().parent
DOCS = Path(__file__).resolve().parents[1] / "docs"
_IGNORE = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "*.pyc")


def test_the_dispatch_is_what_the_registry_says():
    """``control/_dispatch.py`` is generated; edited by hand or stale, this fails (rerun
    ``python -m quadtrack.control.dispatchgen``)."""
    assert dispatchgen.TARGET.read_text() == dispatchgen.generate()
    # every kind explicit: the last branch is no controller's, and commands NaN
    text = dispatchgen.generate()
    assert text.count("elif kind ==") == 3 * (len(CONTROLLERS) - 1)
    assert "else:  # no controller has this kind" in text


def _run(code: str, root: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def _shell(cmd: str, root: Path) -> str:
    argv = cmd.split()
    argv[0] = sys.executable
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_DISABLE_JIT="1")
    out = subprocess.run(argv, env=env, cwd=root, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def _changed(a: Path, b: Path) -> dict[str, int]:
    """Files of tree ``b`` that differ from ``a``, with the lines added or changed."""
    out = {}
    for p in sorted(b.rglob("*.py")):
        rel = p.relative_to(b)
        q = a / rel
        if q.exists() and filecmp.cmp(p, q, shallow=False):
            continue
        old = q.read_text().splitlines() if q.exists() else []
        diff = difflib.unified_diff(old, p.read_text().splitlines(), lineterm="", n=0)
        out[rel.as_posix()] = sum(1 for line in diff
                                  if line.startswith("+") and not line.startswith("+++"))
    return out


@pytest.fixture(scope="module")
def with_smc(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pkg")
    shutil.copytree(PKG, root / "quadtrack", ignore=_IGNORE)
    shutil.copy(DOCS / "smc_controller.py", root / "quadtrack" / "control" / "smc.py")
    reg = root / "quadtrack" / "control" / "registry.py"
    text = reg.read_text()
    last = '    "quadtrack.control.indi",\n'
    assert text.count(last) == 1
    reg.write_text(text.replace(last, last + '    "quadtrack.control.smc",\n'))
    _shell("python -m quadtrack.control.dispatchgen", root)  # as docs/controllers.md says
    return root


def test_a_sliding_mode_controller_is_one_module_one_line_and_the_dispatch(with_smc):
    changed = _changed(PKG, with_smc / "quadtrack")
    assert set(changed) == {"control/smc.py", "control/registry.py", "control/_dispatch.py"}
    assert changed["control/registry.py"] == 1
    assert changed["control/smc.py"] == len((DOCS / "smc_controller.py").read_text()
                                             .splitlines())


def test_the_new_controller_flies_is_read_from_a_scenario_and_is_tunable(with_smc):
    out = _run("""
import numpy as np
import quadtrack as q
from quadtrack.analysis.margins import MARGIN_CONTROLLERS, hover_margins
from quadtrack.control.registry import CONTROLLER_NAMES, controller_spec
from quadtrack.tune.constraints import TUNABLE, certify
assert CONTROLLER_NAMES[-1] == "SMC" and "SMC" in TUNABLE and "SMC" in MARGIN_CONTROLLERS
sc = q.paper_scenario().with_overrides({"simulation.duration": 20.0,
                                         "controller_gains.SMC.lam_a": [9.0, 9.0, 4.0]})
assert sc.controller_gains.of("SMC").lam_a == (9.0, 9.0, 4.0)
r = q.simulate(sc, "SMC")
def err(r):
    e = q.run_metrics(r)["rmse"]
    return float(np.sqrt(e["x_m"] ** 2 + e["y_m"] ** 2 + e["z_m"] ** 2))
from quadtrack._config import to_dict
from quadtrack.control.geometric import SE3Gains
proc = {f"controller_gains.SE3.{k}": v for k, v in to_dict(SE3Gains.procedure()).items()}
ratio = err(r) / err(q.simulate(sc.with_overrides(proc), "SE3"))
fc = q.FlightController("SMC", gains=sc.controller_gains.of("SMC"))
cmd = fc.step(0.0, [0, 0, 0], [0, 0, 0], {"position": [0, 0, 0], "velocity": [0, 0, 0],
              "heading": 0.0}, velocity=[0, 0, 0], angular_rate=[0, 0, 0])
hover = cmd.u[0] / (sc.model.mass * sc.model.gravity)
v = certify("SMC", sc.controller_gains.of("SMC"), sc.eso, sc)
print(r.status, ratio, hover, v.holds, v.figures["worst_pm_deg"])
""", with_smc).splitlines()[-1].split()
    status, ratio, hover, holds, pm = out
    assert status == "ok"
    # the paper's 20 s, from its start: measured 1.4 times the error of SE3 at the same
    # equal-bandwidth procedure (the other cascade on measured velocity and rates)
    assert float(ratio) < 2.0
    assert float(hover) == pytest.approx(1.0, rel=1e-12)  # at rest on the reference: m g
    assert holds == "True" and float(pm) >= 45.0
