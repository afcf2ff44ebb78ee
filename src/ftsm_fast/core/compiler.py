"""The one C compiler policy of every route that compiles C here (py_call, the MuJoCo plugin,
the FMU): ``$CC`` split as a shell splits it (``CC="ccache gcc"`` works), else the compiler
Python itself was built with, else ``cc``; one error when it is not on ``PATH``."""

from __future__ import annotations

import os
import shlex
import shutil
import sysconfig


class CompilerError(RuntimeError):
    """C cannot be compiled here (no C compiler, no Python headers)."""


def c_compiler(purpose: str) -> list[str]:
    """The compiler command and its own flags, e.g. ``["ccache", "gcc"]``.

    Parameters
    ----------
    purpose : str
        What is compiled, for the error (e.g. ``"the FMU of arm3"``).

    Raises
    ------
    CompilerError
        ``$CC`` is set but empty of words, or its first word is not on ``PATH``.
    """
    text = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    try:
        words = shlex.split(text)
    except ValueError as exc:
        raise CompilerError(f"{purpose} needs a C compiler: CC={text!r} is not a command"
                            f" ({exc})") from None
    if not words or shutil.which(words[0]) is None:
        raise CompilerError(f"{purpose} needs a C compiler: {text!r} is not on PATH (set CC to"
                            f" one, e.g. CC=gcc)")
    return words
