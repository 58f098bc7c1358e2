"""Built-in scenarios (``paper``, ``f450-realistic``) and loading a scenario by name or file."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from quadtrack.errors import InputError
from quadtrack.scenario.paper import Scenario

__all__ = ["BUILTIN_SCENARIOS", "load_scenario"]

BUILTIN_SCENARIOS = ("paper", "f450-realistic", "f450-bench")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a TOML scenario file.

    Parameters
    ----------
    name_or_path : str or path
        ``"paper"``, ``"f450-realistic"``, or the path of a ``.toml`` file.
    """
    name = str(name_or_path)
    if name in BUILTIN_SCENARIOS:
        text = resources.files("quadtrack").joinpath(f"scenarios/{name}.toml").read_text()
        import tomllib

        return Scenario.from_dict(tomllib.loads(text), source=f"built-in scenario {name!r}")
    path = Path(name)
    if not path.exists():
        raise InputError("scenario", name, "is neither a built-in scenario ("
                         + ", ".join(BUILTIN_SCENARIOS) + ") nor an existing file")
    return Scenario.from_toml(path)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string is a JSON string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _toml_table(d: dict, prefix: str, out: list[str]) -> None:
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict)
               and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
    for k, v in scalars.items():
        out.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            out += ["", f"[{prefix}{k}]"]
            _toml_table(v, f"{prefix}{k}.", out)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                out += ["", f"[[{prefix}{k}]]"]
                _toml_table(item, f"{prefix}{k}.", out)


def scenario_toml(scenario: Scenario) -> str:
    """The full TOML of ``scenario``: every key with its value (what ``--set`` accepts);
    :func:`load_scenario` of it gives the same scenario."""
    out: list[str] = [f"# quadtrack scenario {scenario.name!r}: every field, SI units, radians"]
    _toml_table(scenario.to_dict(), "", out)
    return "\n".join(out) + "\n"
