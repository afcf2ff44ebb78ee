"""The project's one reader of values from files and callers: numbers, integers, tables, TOML.

Every robot description (planar TOML, robot TOML, DH table, URDF), parameter override, campaign
spec and campaign folder reads its values through these functions, so a value is refused the
same way wherever it comes from: the message names the file, the field and the value, and no
value reaches the arithmetic as a bool, a string, an integer too large for float64 (a TOML
integer of 400 digits is valid TOML), an infinity or a NaN. Imports nothing of the project.
"""

from __future__ import annotations

import math
import numbers
import tomllib
from pathlib import Path

import numpy as np

#: What a parameter may be (build-time kernels, loader, FMU): > 0, >= 0 or any finite number.
PARAM_KINDS = ("positive", "nonnegative", "real")
#: The largest magnitude of a number in a robot description or a parameter vector (SI units).
#: Larger ones are unit or typing errors, and their products (B holds m·a², the kernels
#: products of several such terms) would overflow float64 into a wrong robot.
MAX_MAGNITUDE = 1e9


class SpecError(ValueError):
    """A description, spec or argument is invalid; the message names file, field and value."""


def shown(value: object, limit: int = 60) -> str:
    """repr of a value, shortened for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def number(label: str, value: object, *, kind: str = "real", low: float = -math.inf,
           high: float = math.inf, error: type[Exception] = SpecError) -> float:
    """``value`` as a float, or ``error`` naming ``label`` (what the value is: file and field).

    A number is an int or float, not a bool; it must fit float64 and be finite, be > 0
    (``kind="positive"``) or >= 0 (``"nonnegative"``), and lie in [``low``, ``high``].
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{label} must be a number, got {shown(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise error(f"{label} = {shown(value)} is too large for float64") from None
    if not math.isfinite(x):
        raise error(f"{label} must be finite, got {shown(value)}")
    if kind == "positive" and x <= 0.0:
        raise error(f"{label} must be > 0, got {shown(value)}")
    if kind == "nonnegative" and x < 0.0:
        raise error(f"{label} must be >= 0, got {shown(value)}")
    if not low <= x <= high:
        raise error(f"{label} = {shown(value)} must lie in [{low:g}, {high:g}]")
    return x


def field_number(where: str, field: str, value: object, *, kind: str = "positive",
                 bound: float = MAX_MAGNITUDE) -> float:
    """A description's number: :func:`number` of field ``field`` of ``where``, of ``kind``
    (:data:`PARAM_KINDS`), with magnitude at most ``bound``."""
    return number(f"{where}: field '{field}'", value, kind=kind, low=-bound, high=bound)


def integer(label: str, value: object, low: int, high: int, *,
            error: type[Exception] = SpecError) -> int:
    """``value`` as an int in [low, high] (a bool, a float such as 2.0 or a string is refused),
    or ``error`` naming ``label``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
            not low <= value <= high:
        raise error(f"{label} must be an integer in {low}..{high}, got {shown(value)}")
    return int(value)


def check_table(where: str, raw: object, known: tuple[str, ...]) -> None:
    """``raw`` must be a TOML table whose keys are all in ``known``."""
    if not isinstance(raw, dict):
        raise SpecError(f"{where}: must be a table, got {shown(raw)}")
    for key in raw:
        if key not in known:
            raise SpecError(f"{where}: unknown field '{key}' (known: {', '.join(known)})")


def read_toml(path: Path, what: str) -> dict:
    """The TOML document at ``path`` (``what`` it should be, for errors), or a SpecError naming
    the file: unreadable, not UTF-8 (a byte-order mark is accepted), not TOML, nested too
    deeply."""
    try:
        text = path.read_text(encoding="utf-8-sig")  # a UTF-8 byte-order mark is not an error
    except OSError as exc:
        raise SpecError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise SpecError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise SpecError(f"{path}: not {what} (nested too deeply to parse)") from None


def load_toml(path, what: str, error: type[Exception] = SpecError) -> dict:
    """The TOML document of the file ``path``, which should be ``what`` (for errors: "a
    campaign spec"); a folder, a missing file or a file :func:`read_toml` refuses is an
    ``error`` naming the path."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a folder, not {what} (a .toml file)")
    if not path.is_file():
        raise error(f"{path}: no such {what.removeprefix('a ').removeprefix('an ')}")
    try:
        return read_toml(path, what)
    except SpecError as exc:
        if error is SpecError:
            raise
        raise error(str(exc)) from None


def as_vector(name: str, value, size: int, *, finite: bool = True) -> np.ndarray:
    """``value`` as a C-contiguous, writable float64 vector of length ``size``, or a ValueError
    naming the argument, the expected shape and what was given."""
    if value is None or isinstance(value, str | bytes | dict):
        raise ValueError(f"{name} must be an array of {size} numbers, got {shown(value)}")
    if isinstance(value, np.ma.MaskedArray):
        raise ValueError(f"{name}: masked arrays are not accepted (the mask would be ignored)")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of {size} numbers ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {arr.shape}")
    arr = np.array(arr, dtype=np.float64, order="C", copy=not (arr.dtype == np.float64
                                                               and arr.flags.c_contiguous
                                                               and arr.flags.writeable))
    if finite and not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name}[{i}] = {arr[i]}: every entry must be finite")
    return arr
