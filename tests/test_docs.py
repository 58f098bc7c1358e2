"""Every command README.md and docs/*.md show is run, and what they print beside it is checked.

The commands are read from the documents' shell blocks (```bash, or a plain block whose lines
start with ``quadtrack`` or ``$ ``), so a command added to a doc without a plan here fails
:func:`test_every_documented_command_has_a_plan`. Each runs in one scratch folder, in order,
through the CLI's ``main`` (one process: the kernels load once), with the quick flags its
``--help`` documents where the documented one flies for minutes (``--runs`` of a campaign,
``--seeds`` of a bench, ``--trials`` of a tuning, ``--no-figures``); a Dask address is replaced
by a local cluster's. Lines a doc prints after ``$ command`` must appear in what it printed.
Marked ``docs``: ``pytest -m "not docs"`` leaves it out.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from quadtrack.cli import main

pytestmark = pytest.mark.docs

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _blocks(text: str):
    for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M):
        yield m.group(1), m.group(2)


def documented() -> list[tuple[str, str, list[str]]]:
    """``(doc, command, shown)``: every command of a shell block, with the output lines the
    doc shows after a ``$ command`` line."""
    out = []
    for path in DOCS:
        for lang, body in _blocks(path.read_text()):
            if lang not in ("", "bash", "sh", "console"):
                continue
            lines = body.splitlines()
            prompt = any(ln.startswith("$ ") for ln in lines)
            for i, ln in enumerate(lines):
                if prompt:
                    if not ln.startswith("$ "):
                        continue
                    cmd, shown = ln[2:], []
                    for nxt in lines[i + 1:]:
                        if nxt.startswith("$ "):
                            break
                        shown.append(nxt)
                elif re.match(r"(quadtrack|python3?|pip|pytest)\b", ln.strip()) and not \
                        ln.startswith("quadtrack: "):
                    cmd, shown = ln.strip(), []
                else:
                    continue
                cmd = re.sub(r"\s+#.*$", "", cmd).strip()
                out.append((path.name, cmd, shown))
    return out


# The set-up commands are what .ci/run runs (a fresh venv, the install, the tests); the test
# checks that it does. A synopsis (docs/tune.md) is checked against --help.
SETUP = {
    "python3 -m venv .venv && . .venv/bin/activate && pip install . && quadtrack reproduce",
    "python3 -m venv .venv && . .venv/bin/activate && pip install '.[test]' && pytest",
}
SYNOPSIS_PREFIX = "quadtrack tune CONTROLLER [--suite quick]"
#: Documented commands that are not the CLI's, and the test that runs each as written (the
#: dispatch generator rewrites a source file: it runs on a copy of the package there).
ELSEWHERE = {"python -m quadtrack.control.dispatchgen": "test_new_controller.py"}

#: Quick flags per verb, appended to the documented command (each is in that verb's --help).
QUICK = {
    "reproduce": [],
    "run": ["--no-figures"],
    "campaign": ["--runs", "3", "--no-figures"],
    "bench": ["--seeds", "1", "--no-figures"],
    "tune": ["--trials", "2", "--no-validate", "--no-figures"],  # trials: not in the folder name
    "replay": ["--no-figures"],
}
#: Commands whose quick flags differ from their verb's: the README's campaign is replayed at
#: run 17, so it keeps 18 of its runs (the paper plant: 54 flights in about 4 s).
QUICK_FOR = {
    "quadtrack campaign my_campaign.toml --out results/mass": ["--runs", "18", "--no-figures"],
}
#: Where a documented command is larger still than its quick flags make it (the standard suite
#: with every controller, on a one-worker cluster): the controllers it is cut to.
FEWER = {
    "quadtrack bench --suite standard": ["--controllers", "RAS-BSC,PID"],
    "quadtrack bench --suite standard --seeds 10": ["--controllers", "RAS-BSC"],
    "quadtrack bench --suite standard --scheduler tcp://host:8786": ["--controllers", "RAS-BSC"],
    "quadtrack bench": ["--controllers", "RAS-BSC,PID,INDI"],
}


def _quick(argv: list[str], cmd: str) -> list[str]:
    """``argv`` with its verb's quick flags: a flag the doc gives a value (``--seeds 10``)
    takes the quick one instead."""
    quick = QUICK_FOR.get(cmd, QUICK.get(argv[1], []))
    for k, flag in enumerate(quick):
        if not flag.startswith("--") or flag not in argv:
            continue
        i = argv.index(flag)
        takes_value = k + 1 < len(quick) and not quick[k + 1].startswith("--")
        argv = argv[:i] + argv[i + 1 + takes_value:]
    return argv + quick


def _run(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv[1:])
    return code, out.getvalue() + err.getvalue()


def _shown_in(shown: list[str], printed: str) -> None:
    """Each stretch of shown lines between ``...`` appears in ``printed`` (whitespace and line
    wraps aside)."""
    flat = " ".join(printed.split())
    stretch: list[str] = []
    for ln in [*shown, "..."]:
        if ln.strip() == "...":
            want = " ".join(" ".join(stretch).split())
            assert want in flat, f"the doc shows\n{want}\nbut the command printed\n{printed}"
            stretch = []
        else:
            stretch.append(ln)


def test_every_documented_command_has_a_plan():
    cmds = documented()
    assert len(cmds) >= 30
    for doc, cmd, _ in cmds:
        if cmd in SETUP or cmd.startswith(SYNOPSIS_PREFIX):
            continue
        if cmd in ELSEWHERE:
            assert f'"{cmd}"' in (ROOT / "tests" / ELSEWHERE[cmd]).read_text(), cmd
            continue
        argv = shlex.split(cmd)
        assert argv[0] == "quadtrack", f"{doc}: no plan for {cmd!r}"
        assert argv[1] in QUICK or argv[1] in {"controllers", "stability", "report",
                                                "margins", "scenario"}, (doc, cmd)


def test_the_setup_commands_are_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python3 -m venv .venv" in ci and "pip install '.[test]'" in ci
    assert re.search(r"^pytest\b", ci, flags=re.M)
    got = {cmd for _, cmd, _ in documented() if cmd in SETUP}
    assert got == SETUP


def test_the_tune_synopsis_names_only_real_options(capsys):
    (syn,) = [c for _, c, _ in documented() if c.startswith(SYNOPSIS_PREFIX)]
    assert main(["tune", "--help"]) == 0
    helptext = capsys.readouterr().out
    text = (ROOT / "docs" / "tune.md").read_text()
    block = text[text.index(syn):text.index("```", text.index(syn))]
    for opt in set(re.findall(r"--[a-z][a-z-]*", block)):
        assert opt in helptext, opt


def _reproduce_output() -> list[str]:
    """The README's output of ``quadtrack reproduce`` (Tables 3-4, saturation, the score)."""
    readme = (ROOT / "README.md").read_text()
    block = next(b for lang, b in _blocks(readme)
                 if lang == "" and b.startswith("Table 3 - convergence time"))
    return block.splitlines()


REPRODUCE_OUTPUT = _reproduce_output()


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    """A folder holding the files the docs' commands read: the README's campaign spec, the
    suite of docs/bench.md, the Python controller of docs/python-controller.md."""
    d = tmp_path_factory.mktemp("docs")
    readme = (ROOT / "README.md").read_text()
    spec = next(b for lang, b in _blocks(readme) if lang == "toml" and 'name = "mass"' in b)
    (d / "my_campaign.toml").write_text(spec)
    bench = (ROOT / "docs" / "bench.md").read_text()
    suite = next(b for lang, b in _blocks(bench) if lang == "toml" and "[[families]]" in b)
    (d / "my-suite.toml").write_text(suite)
    pc = (ROOT / "docs" / "python-controller.md").read_text()
    mod = next(b for lang, b in _blocks(pc) if lang == "python" and b.startswith("# mypd.py"))
    (d / "mypd.py").write_text(mod)
    return d


def test_every_documented_command_runs_and_prints_what_the_doc_shows(scratch, monkeypatch):
    import sys

    monkeypatch.chdir(scratch)
    monkeypatch.syspath_prepend(str(scratch))
    monkeypatch.setattr(sys, "path", [str(scratch), *sys.path])
    cluster = None
    ran = []
    try:
        # the tunings the docs' --gains commands read come first: the README's tune step, and
        # PID's, as the synopsis of docs/tune.md writes it
        code, printed = _run(["quadtrack", "tune", "PID", *QUICK["tune"]])
        assert code == 0, printed
        order = sorted(documented(), key=lambda c: (" tune " not in f" {c[1]} "))
        for doc, cmd, shown in order:
            if cmd in SETUP or cmd.startswith(SYNOPSIS_PREFIX) or cmd in ELSEWHERE:
                continue
            argv = shlex.split(cmd)
            argv = [a.replace("DIR", "quadtrack-results/reproduce-matched") for a in argv]
            if "tcp://" in cmd:
                if cluster is None:
                    distributed = pytest.importorskip("distributed")
                    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1,
                                                       processes=True,
                                                       dashboard_address=None)
                argv = [cluster.scheduler_address if a.startswith("tcp://") else a
                        for a in argv]
            argv = _quick(argv, cmd) + FEWER.get(cmd, [])
            code, printed = _run(argv)
            if doc == "README.md" and argv[1] == "reproduce" and code == 0:
                shown = REPRODUCE_OUTPUT  # the tables the README prints for it
            expect = 2 if shown and shown[0].startswith("quadtrack: error") else 0
            assert code == expect, f"{doc}: {' '.join(argv)} exited {code}:\n{printed}"
            if shown:
                _shown_in(shown, printed)
            ran.append(" ".join(argv))
    finally:
        if cluster is not None:
            cluster.close()
    print("\n".join(ran))
    assert len(ran) >= 28
