"""Where commands write: one rule for every command that writes a folder.

A name a spec or an argument carries that becomes a file or folder name is one path component
(:func:`path_component`): no separator, no ``..``, not absolute, so nothing a spec says can
place a file outside the folder the command was given. A command removes or replaces only
what it wrote: every output folder it makes holds the marker :data:`MARK` naming the command
(:func:`claim`), and a folder that exists, is not empty and carries no marker is refused
before anything is written (a user's ``./model`` with sources in it is never deleted).
Imports nothing of the project but :mod:`ftsm_fast.core.validation`.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from ftsm_fast.core.validation import SpecError, shown

#: The file that marks a folder as written (and so replaceable) by an ftsm-fast command.
MARK = ".ftsm-fast-output"


def path_component(source: str, field: str, value: object) -> str:
    """``value`` if it is one plain file or folder name, else a :class:`SpecError` naming
    ``source`` (the file or argument) and ``field``."""
    if not isinstance(value, str) or not value:
        raise SpecError(f"{source}: field '{field}' must be a non-empty name, got {shown(value)}")
    if (value in (".", "..") or "/" in value or "\\" in value or "\0" in value
            or Path(value).is_absolute() or not value.isprintable()):
        raise SpecError(f"{source}: field '{field}' = {shown(value)} must be a plain file name"
                        " (no path separators, '..' or control characters): it names a file"
                        " inside the output folder")
    return value


def owned(folder: Path) -> bool:
    """Whether ``folder`` carries the marker of an ftsm-fast command."""
    return (Path(folder) / MARK).is_file()


def claim(folder: str | Path, command: str, *, label: str = "--out") -> Path:
    """``folder`` made (or kept) an output folder of ``command``: created with the marker, or
    an existing folder that is empty or already marked. A folder with files of someone else's
    is a :class:`SpecError` naming ``label`` (nothing is written)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise SpecError(f"{label} {folder}: exists and is not a folder")
    if folder.is_dir() and not owned(folder) and any(folder.iterdir()):
        raise SpecError(f"{label} {folder}: the folder holds files no ftsm-fast command wrote"
                        f" (it has no {MARK} marker); {command} writes and replaces files in its"
                        " output folder, so it refuses this one: choose a new or empty folder")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / MARK).write_text(f"written by {command}; the command may replace this folder\n")
    return folder


def replace_folder(source: Path, target: Path, command: str) -> Path:
    """``target`` replaced by a copy of ``source`` (then marked): only if ``target`` is absent,
    empty or marked, else a :class:`SpecError` (nothing is removed)."""
    target = Path(target)
    if target.exists():
        claim(target, command, label="output")  # refuses a folder that is not ours
        shutil.rmtree(target)
    shutil.copytree(source, target)
    (target / MARK).write_text(f"written by {command}; the command may replace this folder\n")
    return target


def finite_json(data):
    """``data`` with every non-finite float (NaN, ±inf) as None, recursively: JSON has none
    (``json.dumps`` would write the invalid tokens NaN and Infinity)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite_json(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [finite_json(v) for v in data]
    return data


def json_text(data, **options) -> str:
    """``data`` as the JSON a person reads (stdout, a report, a summary): UTF-8 text (σ, δ,
    not \\u03c3), indented, newline-terminated; ``options`` go to :func:`json.dumps`."""
    return json.dumps(data, ensure_ascii=False, **{"indent": 1, **options}) + "\n"


def plural(n: int, word: str, many: str | None = None) -> str:
    """``n`` and the noun in its number: "1 torque", "2 torques" (``many`` where the plural is
    not ``word`` + "s")."""
    return f"{n} {word if n == 1 else many or word + 's'}"


def publish(folder: Path, stem: str, data, markdown_of) -> str:
    """``folder/<stem>.json`` (the numbers) and ``folder/<stem>.md`` (their tables, by
    ``markdown_of``): what the benchmarks with ``--out`` and the scripts of
    examples/identification write, and the docs include; returns the markdown."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{stem}.json").write_text(json_text(data))
    text = markdown_of(data)
    (folder / f"{stem}.md").write_text(text)
    return text
