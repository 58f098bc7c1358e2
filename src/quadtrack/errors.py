"""Exceptions raised by quadtrack.

Every error a user can cause with bad input is an :class:`InputError`: it names the field (a dotted
path such as ``vehicle.mass``), the offending value and the reason, in one line. The CLI prints that
line and exits with status 2.
"""

from __future__ import annotations

from typing import Any

__all__ = ["InputError", "MissingExtraError", "NonFiniteCommand", "QuadtrackError", "require"]


class QuadtrackError(Exception):
    """Base class of every exception quadtrack raises on purpose."""


class NonFiniteCommand(QuadtrackError, ArithmeticError):  # noqa: N818 (names the event)
    """A controller would produce a non-finite command from finite inputs (it is never
    returned; the controller's state is left as it was)."""


class InputError(QuadtrackError, ValueError):
    """A user-supplied value is invalid.

    Parameters
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"eso.omega1"``.
    value : Any
        The value that was given.
    reason : str
        What is wrong with it, e.g. ``"must be > 0"``.
    source : str, optional
        Where the value came from (a file name, ``--set``), prefixed to the message.
    """

    def __init__(self, field: str, value: Any, reason: str, source: str | None = None):
        self.field = field
        self.value = value
        self.reason = reason
        self.source = source
        super().__init__(self._message())

    def _message(self) -> str:
        text = f"{self.field} = {_show(self.value)}: {self.reason}" if self.field else self.reason
        return f"{self.source}: {text}" if self.source else text

    def within(self, prefix: str) -> InputError:
        """Return the same error with ``prefix.`` put in front of the field path."""
        field = f"{prefix}.{self.field}" if self.field else prefix
        return InputError(field, self.value, self.reason, self.source)

    def from_source(self, source: str) -> InputError:
        """Return the same error attributed to ``source`` (a file name, say)."""
        return InputError(self.field, self.value, self.reason, source)


def _show(value: Any, limit: int = 120) -> str:
    """The value as the message shows it: its repr, cut to ``limit`` characters (a
    400-digit number, a megabyte string stay one readable line)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        return f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, list | tuple):
        text = "[" + ", ".join(_show(v, limit) for v in value[:20]) + (
            ", ..." if len(value) > 20 else "") + "]"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + " ..."


class MissingExtraError(QuadtrackError, ImportError):
    """A step needs an optional part of quadtrack that is not installed (the CLI prints the
    one line, with the ``pip install`` that adds it, and exits with status 2)."""

    def __init__(self, what: str, package: str, extra: str) -> None:
        self.what, self.package, self.extra = what, package, extra
        super().__init__(f"{what} needs {package}, an optional part of quadtrack: "
                         f"pip install 'quadtrack[{extra}]' (or, from a clone, "
                         f"pip install '.[{extra}]')")


#: The optional extras: what each holds (``pyproject.toml``'s optional dependencies).
EXTRAS = {"plotly": "html", "optuna": "tune", "cmaes": "tune", "dask": "dask",
          "distributed": "dask"}


def require(package: str, what: str) -> None:
    """Raise :class:`MissingExtraError` naming ``what`` when ``package`` cannot be imported."""
    import importlib.util

    if importlib.util.find_spec(package) is None:
        raise MissingExtraError(what, package, EXTRAS.get(package, package))
