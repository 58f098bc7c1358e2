"""Reading TOML within bounds: every loader (scenarios, campaign specs, bench suites, gains
files) goes through :func:`read_toml` / :func:`loads`, so a hostile file is one line, never a
traceback or minutes of work.

Checked before parsing: the size (:data:`MAX_BYTES`), the nesting of arrays and inline tables
and the segments of a dotted key (:data:`MAX_DEPTH`); after: the nesting of the parsed tables.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from quadtrack.errors import InputError

__all__ = ["MAX_BYTES", "MAX_DEPTH", "loads", "read_toml"]

#: The largest TOML document a loader reads (a scenario with long fault lists is a few KB).
MAX_BYTES = 1 << 20
#: The deepest nesting (arrays, inline tables, dotted-key segments, tables) a document may have.
MAX_DEPTH = 32


def _depths(text: str) -> tuple[int, int]:
    """(deepest nesting of ``[``/``{`` outside strings and comments, most segments of a key);
    one pass, linear in the text."""
    stack: list[str] = []
    deepest = dots = most = 0
    i, n = 0, len(text)
    in_key = True  # before a key's '=' (a line's start, or an inline table's key)
    while i < n:
        c = text[i]
        if c in "\"'":
            q = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else c
            if q == '"':  # a basic string: skip its escapes
                j = i + 1
                while j < n and text[j] != '"' and text[j] != "\n":
                    j += 2 if text[j] == "\\" else 1
            else:
                j = text.find(q, i + len(q))
            i = (n if j < 0 else j) + len(q)
            continue
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c == "\n":
            if not stack:
                in_key, dots = True, 0
        elif c == "=" and in_key:
            in_key, dots = False, 0
        elif c == "." and in_key:
            dots += 1
            most = max(most, dots + 1)
        elif c in "[{":
            stack.append(c)
            deepest = max(deepest, len(stack))
            if c == "{":
                in_key, dots = True, 0
        elif c in "]}":
            if stack:
                stack.pop()
        elif c == "," and stack:
            in_key, dots = stack[-1] == "{", 0
        i += 1
    return deepest, most


def _table_depth(obj: Any, limit: int) -> int:
    stack = [(obj, 1)]
    deepest = 0
    while stack:
        o, d = stack.pop()
        deepest = max(deepest, d)
        if d > limit:
            return d
        if isinstance(o, dict):
            stack.extend((v, d + 1) for v in o.values())
        elif isinstance(o, list):
            stack.extend((v, d + 1) for v in o)
    return deepest


def loads(text: str, field: str, what: str) -> dict[str, Any]:
    """Parse ``text`` (named ``what`` in messages, under ``field``) within the bounds."""
    if len(text) > MAX_BYTES:
        raise InputError(field, what, f"is {len(text)} characters; a TOML document quadtrack "
                         f"reads has at most {MAX_BYTES}")
    deepest, most = _depths(text)
    if deepest > MAX_DEPTH or most > MAX_DEPTH:
        raise InputError(field, what, f"nests {max(deepest, most)} levels deep (arrays, inline "
                         f"tables or a dotted key); at most {MAX_DEPTH}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(field, what, f"is not valid TOML ({err})") from None
    except RecursionError:
        raise InputError(field, what, f"nests deeper than {MAX_DEPTH} levels") from None
    if _table_depth(data, MAX_DEPTH + 1) > MAX_DEPTH + 1:
        raise InputError(field, what, f"nests its tables deeper than {MAX_DEPTH} levels")
    return data


def read_toml(path: str | Path, field: str) -> dict[str, Any]:
    """Read and parse the TOML file ``path`` within the bounds; one line for a file that is
    missing, a folder, unreadable, too large, not UTF-8 or not TOML."""
    p = Path(path)
    try:
        if not p.is_file():
            raise InputError(field, str(p), "is not an existing file" if not p.exists()
                             else "is not a regular file (a folder?)")
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise InputError(field, str(p), f"is {size} bytes; a TOML file quadtrack reads has "
                             f"at most {MAX_BYTES}")
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(field, str(p), f"cannot be read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise InputError(field, str(p), f"is not UTF-8 text (byte {err.start}); TOML files "
                         "are UTF-8") from None
    return loads(text, field, str(p))
