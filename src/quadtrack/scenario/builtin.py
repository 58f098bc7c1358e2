"""Built-in scenarios (``paper``, ``f450-realistic``) and loading a scenario by name or file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from quadtrack._config import toml_table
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


def scenario_toml(scenario: Scenario) -> str:
    """The full TOML of ``scenario``: every key with its value (what ``--set`` accepts);
    :func:`load_scenario` of it gives the same scenario."""
    out: list[str] = [f"# quadtrack scenario {scenario.name!r}: every field, SI units, radians"]
    toml_table(scenario.to_dict(), "", out)
    return "\n".join(out) + "\n"
