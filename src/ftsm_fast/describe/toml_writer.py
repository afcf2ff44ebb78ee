"""The one writer of robot TOML (what :func:`~ftsm_fast.describe.descriptions.load_spec` reads):
every description the project writes (an identified model, the FR3 with a passive joint) goes
through :func:`robot_toml`, so a value reads back as it was written."""

from __future__ import annotations

import math
import numbers


def toml_value(value) -> str:
    """One TOML value: a bool, an integer, a float (Python's shortest round-trip repr), a
    string, or a list of these."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in value) + "]"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, numbers.Integral):
        return repr(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"a robot TOML holds finite numbers only, got {x!r}")
        return repr(x)
    raise TypeError(f"no TOML value for {type(value).__name__} {value!r}")


def robot_toml(document: dict, comments: list[str] | tuple[str, ...] = ()) -> str:
    """The text of a robot TOML.

    Parameters
    ----------
    document : dict
        Top-level keys in order; a dict value of dicts is a table of named tables
        (``joint`` → ``[joint.<name>]``), a list of dicts an array of tables (``link`` →
        ``[[link]]``); every other value is a :func:`toml_value`.
    comments : sequence of str
        Lines written first, each as a ``#`` comment.
    """
    lines = [f"# {c}" if c else "#" for c in comments]
    tables = []
    for key, value in document.items():
        if isinstance(value, dict):
            for name, table in value.items():
                tables += ["", f"[{key}.{name}]"]
                tables += [f"{k} = {toml_value(v)}" for k, v in table.items()]
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for table in value:
                tables += ["", f"[[{key}]]"]
                tables += [f"{k} = {toml_value(v)}" for k, v in table.items()]
        else:
            lines.append(f"{key} = {toml_value(value)}")
    return "\n".join(lines + tables) + "\n"
