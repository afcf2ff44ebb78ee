"""The generated kernels of a verified model folder as Python objects: the Numba module executed
from the verified bytes of ``kernels.py`` (its bytecode cached by hash), and the saved CasADi
functions with their arguments checked (:class:`CheckedFunction`). :mod:`ftsm_fast.core.loader`
verifies the folder first; nothing here reads a file the manifest does not hash."""

from __future__ import annotations

import marshal
import os
import sys
import types
from pathlib import Path

import numpy as np

from ftsm_fast.core.manifest import ModelError, cache_folder, read_verified
from ftsm_fast.core.validation import as_vector


def kernel_module(folder: Path, manifest: dict, name: str):
    """Execute the verified bytes of kernels.py as a module (never a file the import system
    might find first, such as a ``kernels/`` package beside it)."""
    module = sys.modules.get(name)
    if module is not None and getattr(module, "__ftsm_sha256__", None) == \
            manifest["files"]["kernels.py"]:
        return module
    module = types.ModuleType(name)
    module.__file__ = str(folder / "kernels.py")
    module.__ftsm_sha256__ = manifest["files"]["kernels.py"]
    code = kernel_bytecode(folder, manifest, module.__file__)
    # Registered before it runs, as the import system does: Numba records the module's name in
    # its cache and re-imports it by that name when another process loads the cached kernels.
    sys.modules[name] = module
    try:
        exec(code, module.__dict__)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def kernel_bytecode(folder: Path, manifest: dict, filename: str):
    """The code object of the verified kernels.py, cached as marshalled bytecode named by the
    source's SHA-256 (as the import system's .pyc, which an exec'd source never gets): compiling
    a 7-joint arm's 1.3 MB source took 1.5 s in every process."""
    source = read_verified(folder, manifest, "kernels.py")
    digest = manifest["files"]["kernels.py"][:16]
    cached = cache_folder(folder) / f"kernels.{digest}.{sys.implementation.cache_tag}.bin"
    try:
        return marshal.loads(cached.read_bytes())
    except (OSError, EOFError, ValueError, TypeError):
        pass
    code = compile(source, filename, "exec")
    tmp = cached.with_name(f"{cached.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(marshal.dumps(code))
        os.replace(tmp, cached)  # atomic: a concurrent process reads none or all of it
    except OSError:
        tmp.unlink(missing_ok=True)
    return code


def casadi_module():
    """The ``casadi`` module, or a ModelError naming the extra that installs it."""
    try:
        import casadi
    except ModuleNotFoundError:
        raise ModelError("backend='casadi' needs CasADi: pip install 'ftsm-fast[casadi]'"
                         ) from None
    return casadi


class CheckedFunction:
    """A saved ``casadi.Function`` whose inputs are checked before the call.

    CasADi's own rules would read an empty array as zeros and broadcast a length-1 array to any
    length; this wrapper refuses both, naming the argument. Called like the ``casadi.Function``
    (positionally, by keyword, or ``.call(dict)``); the raw function is ``.function``.
    """

    def __init__(self, function, arguments: list[dict]) -> None:
        self.function = function
        self.inputs = [(a["name"], a["size"]) for a in arguments if a["kind"] in ("in", "scalar")]

    def _check(self, name: str, size: int, value):
        prefix = f"{self.function.name()}: "
        if size == 1 and np.ndim(value) == 0:
            return as_vector(prefix + name, [value], 1, finite=False)[0]
        return as_vector(prefix + name, value, size, finite=False)

    def call(self, args: dict) -> dict:
        """Inputs by name → outputs by name, as float64 NumPy vectors."""
        if not isinstance(args, dict):
            raise ValueError(f"{self.function.name()}: call() takes a dict of inputs by name,"
                             f" got {type(args).__name__}")
        known = dict(self.inputs)
        unknown = set(args) - set(known)
        missing = set(known) - set(args)
        if unknown or missing:
            raise ValueError(f"{self.function.name()}: unknown inputs {sorted(unknown)}, missing"
                             f" {sorted(missing)}; expected {list(known)}")
        res = self.function.call({k: self._check(k, known[k], v) for k, v in args.items()})
        return {k: np.asarray(v, dtype=np.float64).ravel() for k, v in res.items()}

    def __call__(self, *args, **kwargs):
        """Inputs positionally (or by name) → the outputs as a tuple of float64 NumPy vectors."""
        if args and kwargs:
            raise ValueError(f"{self.function.name()}: pass inputs positionally or by name")
        if kwargs:
            return tuple(self.call(kwargs).values())
        if len(args) != len(self.inputs):
            raise ValueError(f"{self.function.name()}: {len(args)} inputs given, expected"
                             f" {len(self.inputs)}: {[n for n, _ in self.inputs]}")
        res = self.function(*[self._check(n, s, v) for (n, s), v in zip(self.inputs, args,
                                                                         strict=True)])
        res = res if isinstance(res, tuple) else (res,)
        return tuple(np.asarray(r, dtype=np.float64).ravel() for r in res)
