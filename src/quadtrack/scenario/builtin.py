"""Built-in scenarios (``paper``, ``f450-realistic``) and loading a scenario by name or file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from quadtrack.errors import InputError
from quadtrack.scenario.paper import Scenario

__all__ = ["BUILTIN_SCENARIOS", "load_scenario"]

BUILTIN_SCENARIOS = ("paper", "f450-realistic")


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
