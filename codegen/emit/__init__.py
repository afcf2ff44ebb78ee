"""Emitters: one shared optimisation pass, one expression walker, one module per backend.

The pipeline for every model: the kernel IR (:mod:`codegen.ir`, built by
:mod:`codegen.kernels`) → :func:`codegen.emit.cse.optimize` (trigonometric reduction + CSE) →
one :class:`~codegen.emit.cse.Program` per kernel → each backend in :data:`BACKENDS`, which
prints the programs through
:func:`codegen.emit.walker.walk`. The walker alone decides which expression nodes exist and in
which order every floating-point operation happens, so all backends compute the same bits.

Every backend module implements two functions::

    part(program: Program, model: str) -> object
    emit(compiled: list[Compiled], spec: ArmSpec, out_dir: Path) -> list[Path]

``part`` prints one optimised program into something picklable (text, a serialised function);
it runs where the program was optimised, in a build's worker process, so only that comes back
(a :class:`~codegen.emit.cse.Compiled` holds it by backend). ``emit`` writes the backend's files
for one model into ``out_dir`` (the build's staging folder) from the parts of every kernel and
returns their paths; the build then hashes every file into the manifest and renames the folder
into place.

Adding a backend (say, JAX or Rust):

1. Write ``codegen/emit/<name>_backend.py`` with a class implementing the walker's
   :class:`~codegen.emit.walker.Ops` (one method per operation: ``add``, ``sub``, ``mul``,
   ``div``, ``neg``, ``pow``, ``call`` for sqrt/sin/cos/atan/tanh/exp/abs/sign, ``max``, ``min``,
   ``symbol``, ``number``), and ``part`` and ``emit`` as above. The argument list of each
   kernel, with sizes and kinds, is :func:`codegen.ir.arguments`; step kernels carry a
   :class:`~codegen.ir.Guard` (finite inputs, the conditioning output, safe values) that the
   backend implements in its idiom, with the fault codes of :mod:`codegen.controllers`.
2. Add the module to :data:`BACKENDS` below.
3. Rebuild (``python -m codegen build``), commit ``generated/``, and add a test that the new
   backend agrees with the Numba kernels (``tests/codegen/test_backends_agree.py`` shows how).
"""

from codegen.emit import casadi_backend, numba_backend

BACKENDS = (numba_backend, casadi_backend)
