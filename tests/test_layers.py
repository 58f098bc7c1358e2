"""Layering: compiled code never depends on the top layers, and the top layers hold no compiled
code, so the kernel cache can leave them out of its hash (``quadtrack._jit.UNCOMPILED``)."""

from __future__ import annotations

import ast
from pathlib import Path

import quadtrack
from quadtrack._jit import UNCOMPILED

PKG = Path(quadtrack.__file__).resolve().parent


def _name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """The quadtrack modules ``path`` imports at module level (what a kernel's globals can
    come from; an import inside a function is not visible to compiled code)."""
    out = set()
    body = ast.parse(path.read_text()).body
    nodes = [n for top in body if not isinstance(top, ast.FunctionDef | ast.ClassDef)
             for n in ast.walk(top)]
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(
                "quadtrack"):
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("quadtrack")}
    return out


MODULES = {_name(p): p for p in PKG.rglob("*.py")}
TOP = {f"quadtrack.{u.removesuffix('.py')}" for u in UNCOMPILED}


def _is_top(mod: str) -> bool:
    return any(mod == t or mod.startswith(t + ".") for t in TOP)


def _compiles(path: Path) -> bool:
    """Whether the module defines a compiled function (a ``kernel`` / ``njit`` decorator or
    call at module level); source it writes for elsewhere (the lane engine's) does not count."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                f = d.func if isinstance(d, ast.Call) else d
                name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", "")
                if name in ("kernel", "njit", "jit", "vectorize", "guvectorize"):
                    return True
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", "")
            if name in ("kernel", "njit", "jit"):
                return True
    return False


def test_compiled_code_does_not_depend_on_the_top_layers():
    kernels = [m for m, p in MODULES.items() if _compiles(p)]
    assert len(kernels) > 10
    offenders = []
    for start in kernels:
        seen, todo = {start}, [start]
        while todo:
            mod = todo.pop()
            for dep in _imports(MODULES[mod]):
                if dep in MODULES and dep not in seen:
                    if _is_top(dep):
                        offenders.append(f"{start} -> ... {mod} -> {dep}")
                    seen.add(dep)
                    todo.append(dep)
    assert offenders == []


def test_top_layers_hold_no_kernels():
    offenders = [m for m, p in MODULES.items() if _is_top(m) and _compiles(p)]
    assert offenders == []
    assert _compiles(PKG / "sim" / "loop.py")  # the rule sees a kernel where there is one
