"""Emitters: one shared optimisation pass (:mod:`codegen.emit.cse`) and one expression walker
(:mod:`codegen.emit.walker`) feed one module per backend.

Every backend module implements ``emit(programs, spec, out_dir) -> list[Path]``: it writes its
files for one model into ``out_dir`` and returns their paths. :data:`BACKENDS` lists them; the
build runs each in turn.
"""

from codegen.emit import casadi_backend, numba_backend

BACKENDS = (numba_backend, casadi_backend)
