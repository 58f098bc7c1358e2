"""Write the compiled dispatch on a controller's kind, :mod:`quadtrack.control._dispatch`, from
the registry.

    python -m quadtrack.control.dispatchgen          # rewrite it
    python -m quadtrack.control.dispatchgen --check  # exit 1 if it is not what the registry says

numba caches a kernel across processes only when the functions it calls are named in its source
(a kernel passed as an argument, or made by a closure factory, is compiled again in every
process), and the lane tracer reads the same source; so the dispatch is plain ``if kind == ...``
code, written here from each controller's :class:`~quadtrack.control.spec.ControllerSpec`
rather than by hand. Every kind is explicit: a kind no controller has commands a non-finite
input, which the engine stops on, instead of flying another controller.
"""

from __future__ import annotations

import sys
from pathlib import Path

from quadtrack.control.spec import kernel_call

__all__ = ["TARGET", "generate"]

#: The generated module.
TARGET = Path(__file__).with_name("_dispatch.py")


def generate(controllers=None) -> str:
    """The source of :mod:`quadtrack.control._dispatch` for ``controllers`` (default: the
    registry's, in kind order)."""
    if controllers is None:
        from quadtrack.control import registry

        controllers = registry.CONTROLLERS
    modules: dict[str, str] = {}  # module -> the name the dispatch calls it by
    for c in controllers:
        modules.setdefault(c.module, c.module.rsplit(".", 1)[-1])
    if len(set(modules.values())) != len(modules):
        raise ValueError("two controller modules share a name: " + ", ".join(modules))
    packages: dict[str, list[str]] = {}
    for m in modules:
        pkg, _, name = m.rpartition(".")
        packages.setdefault(pkg, []).append(name)
    lines = ['"""The compiled dispatch on a controller\'s kind. Generated from the registry by',
             "``python -m quadtrack.control.dispatchgen``: do not edit (a test regenerates it and",
             'compares)."""', "",
             "from __future__ import annotations", "",
             "import math", "",
             "from quadtrack._jit import kernel"]
    imports = [f"from {pkg} import {', '.join(sorted(names))}"
               for pkg, names in packages.items()]
    imports.append("from quadtrack.control.spec import IO_SIZE, IO_U")
    lines += sorted(imports, key=lambda line: line.split()[1])
    lines += ["", ""]

    def chain(role: str, fallback: list[str]) -> list[str]:
        out = []
        first = True
        for c in controllers:
            call = getattr(c, role)
            if not call:
                continue
            fn, args = kernel_call(call, role, c.name)
            out.append(f"    {'if' if first else 'elif'} kind == {c.kind}:  # {c.name}")
            out.append(f"        {modules[c.module]}.{fn}({', '.join(args)})")
            first = False
        if fallback:
            out.append("    else:  # no controller has this kind")
            out += ["        " + f for f in fallback]
        return out

    def predicate(name: str, doc: str, cond) -> list[str]:
        kinds = [c.kind for c in controllers if cond(c)]
        expr = " or ".join(f"kind == {k}" for k in kinds) or "False"
        return ["@kernel(inline=True)", f"def {name}(kind):", f'    """{doc}"""',
                f"    return {expr}", "", ""]

    lines += predicate("uses_estimate", "Whether controller ``kind`` flies on the ESO estimate.",
                       lambda c: c.uses_estimate)
    lines += predicate("uses_specific_force", "Whether controller ``kind`` reads the "
                       "accelerometer and the delivered input (``imu``).",
                       lambda c: "specific_force" in c.measurements)
    lines += ["@kernel(inline=True)",
              "def controller_compute(kind, y, rates, xh, ref, imu, cs, gp, cvp, umax, opts, dt, "
              "block):",
              '    """First half of a period: the command into ``block[IO_U:IO_U+4]`` (the I/O',
              "    block at the front of ``block``, the controller's own scratch after it).\"\"\"",
              "    io = block[0:IO_SIZE]",
              "    aux = block[IO_SIZE:]"]
    lines += chain("compute", ["for i in range(4):", "    io[IO_U + i] = math.nan"])
    lines += ["", "", "@kernel(inline=True)",
              "def controller_commit(kind, y, u_app, cs, gp, cvp, opts, dt, block):",
              '    """Second half of a period: the controller\'s state advances with ``u_app``."""',
              "    io = block[0:IO_SIZE]",
              "    aux = block[IO_SIZE:]"]
    lines += chain("commit", [])
    lines += ["", "", "@kernel(inline=True)",
              "def diagnostics_into(kind, cs, diag, before_commit):",
              '    """The declared diagnostics of controller ``kind`` into ``diag`` (12):',
              '    before its commit (signals of the period\'s start) and after it."""']
    body = chain("diagnose", [])
    lines += body if body else ["    pass"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = generate()
    if "--check" in argv:
        if TARGET.read_text() != text:
            print(f"{TARGET} is not what the registry says: run python -m "
                  "quadtrack.control.dispatchgen", file=sys.stderr)
            return 1
        return 0
    TARGET.write_text(text)
    print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
