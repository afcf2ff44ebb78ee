"""What every command line of the project shares: argument types that validate before any work
(argparse then prints ``error: argument --rate: …`` with the usage), the refusal of an unknown
option with the subcommand's own usage and the closest valid option, the program's name and
``--version``, and a ``main`` runner that turns a closed output pipe into a quiet exit."""

from __future__ import annotations

import argparse
import difflib
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def bounded_float(low: float, high: float, unit: str = "", *,
                  inclusive_low: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in (low, high] (or [low, high])."""
    def parse(text: str) -> float:
        x = _number(text)
        above = low <= x if inclusive_low else low < x
        if not (math.isfinite(x) and above and x <= high):
            raise argparse.ArgumentTypeError(
                f"{text} must be finite and in {'[' if inclusive_low else '('}{low:g}, {high:g}]"
                f"{' ' + unit if unit else ''}")
        return x
    return parse


def finite_float(text: str) -> float:
    """An argparse type: any finite number."""
    x = _number(text)
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"{text} must be finite")
    return x


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer in [low, high]."""
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not low <= x <= high:
            raise argparse.ArgumentTypeError(f"{text} must be in [{low}, {high}]")
        return x
    return parse


def _writable_folder(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except FileExistsError:
        raise argparse.ArgumentTypeError(f"{folder} exists and is not a folder") from None
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot write into {folder} ({exc.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write into {folder} (no permission)")


def _nonempty(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is not a path (did a variable expand to"
                                         " nothing?)")
    return text


def output_folder(text: str) -> Path:
    """An argparse type: a folder that exists (created if needed) and can be written."""
    folder = Path(_nonempty(text))
    if folder.exists() and not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{folder} exists and is not a folder")
    _writable_folder(folder)
    return folder


def output_file(text: str) -> Path:
    """An argparse type: a file path whose folder can be written (checked before any work)."""
    path = Path(_nonempty(text))
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, not a file")
    _writable_folder(path.parent if str(path.parent) else Path("."))
    return path


def name_factor(low: float, high: float, what: str = "factor"
                ) -> Callable[[str], tuple[str, float]]:
    """An argparse type: ``NAME=FACTOR`` (``what`` names the number: a factor, a value) with a
    finite number in [low, high]."""
    def parse(text: str) -> tuple[str, float]:
        name, sep, value = text.partition("=")
        if not sep or not name:
            raise argparse.ArgumentTypeError(f"expects NAME={what.upper()}, got {text!r}")
        x = _number(value)
        if not (math.isfinite(x) and low <= x <= high):
            raise argparse.ArgumentTypeError(f"{text}: the {what} must be finite and in"
                                             f" [{low:g}, {high:g}]")
        return name, x
    return parse


def nonempty(text: str) -> str:
    """An argparse type: a string that is not empty."""
    return _nonempty(text)


def nonempty_path(text: str) -> Path:
    """An argparse type: a path that is not empty (whether the file is there is checked by
    the code that reads it, whose error names it)."""
    return Path(_nonempty(text))


def c_identifier(text: str) -> str:
    """An argparse type: a C identifier's characters (letters, digits, underscores)."""
    if not re.fullmatch(r"[A-Za-z0-9_]+", text):
        raise argparse.ArgumentTypeError(f"{text!r}: letters, digits and underscores only")
    return text


def parser_for(module_prog: str, script: str, description: str | None) -> argparse.ArgumentParser:
    """The top-level parser of a command line that runs as ``module_prog`` (``python -m …``) or
    as the console script ``script``, named as it was called, with ``--version``."""
    from ftsm_fast.core.version import __version__

    prog = script if Path(sys.argv[0]).name == script else module_prog
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return parser


def run(main: Callable[[], int]) -> None:
    """``sys.exit(main())``, quiet when the output is piped into e.g. ``head`` and closed."""
    try:
        sys.exit(main())
    except BrokenPipeError:  # not an error of ours
        sys.stderr.close()
        sys.exit(0)


def refuse_unknown_options(parser: argparse.ArgumentParser,
                           subcommands: dict[str, argparse.ArgumentParser],
                           argv: list[str]) -> None:
    """Exit with the subcommand's usage and the closest valid option ("did you mean
    --duration?") when ``argv`` holds an option the subcommand does not know. argparse alone
    would report it with the top-level usage, after complaining of whatever the misspelt option
    left missing. An unambiguous prefix of an option is valid, as argparse reads it."""
    command = next((k for k, tok in enumerate(argv) if tok in subcommands), None)
    if command is None:
        return
    sub = subcommands[argv[command]]
    options = [o for action in sub._actions for o in action.option_strings if o.startswith("--")]
    for tok in argv[command + 1:]:
        if tok == "--":
            break
        if not tok.startswith("--"):
            continue
        name = tok.split("=", 1)[0]
        if name in options or len([o for o in options if o.startswith(name)]) == 1:
            continue
        guess = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
        sub.error(f"unrecognized option {name}" + (f": did you mean {guess[0]}?" if guess else
                                                   f" (options: {', '.join(sorted(options))})"))

