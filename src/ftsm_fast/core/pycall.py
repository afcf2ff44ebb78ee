"""A step kernel called from Python at almost the cost of the C step: ``Model.py_call(controller)``.

The model's generated C (CasADi codegen, the same operations as the Numba kernels) and
``pycall.c`` are compiled once per model and kernel with the system C compiler into a CPython
extension, as one translation unit in which only that kernel survives (seconds, not the half
minute that all of a 7-joint arm's kernels take), cached beside the model (``__pycache__``) or
in the user's cache folder. The returned
:class:`PyStep` holds NumPy views of the compiled step's own packed input and output buffers,
sized (and checked against the manifest) once, when it is made: ``step.q[:] = …`` writes into
the input buffer, ``step.run()`` runs one sample (no argument: nothing is converted, checked or
allocated per call; a fault is the ``fault`` output, never an exception), ``step.u`` reads the
output buffer.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from ftsm_fast.core.compiler import CompilerError, c_compiler
from ftsm_fast.core.manifest import cache_folder, read_verified
from ftsm_fast.core.progress import announced

SOURCE = Path(__file__).resolve().parent / "pycall.c"


def _compile(model, kernel: str):
    """The compiled extension module of ``kernel`` (cached; rebuilt when any input changes)."""
    name, folder = model.name, model.folder
    c_src = read_verified(folder, model.manifest, f"c/{name}.c")
    cc = c_compiler(f"py_call of {name!r} (compiled once from its generated C)")
    include = sysconfig.get_paths()["include"]
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    lump = ["-DLUMP"] if "lumped" in model.manifest else []  # older models have none
    tool = f"{' '.join(cc)} {include} {sys.version} {suffix}"
    key = hashlib.sha256(" ".join(lump).encode() + c_src + SOURCE.read_bytes() + kernel.encode()
                         + tool.encode()).hexdigest()[:16]
    modname = f"_ftsm_pycall_{name}_{kernel}_{key}"
    target = cache_folder(folder) / f"{modname}{suffix}"
    if not target.is_file():
        if not (Path(include) / "Python.h").is_file():
            raise CompilerError(f"py_call needs Python's C headers (Python.h), not found in"
                                f" {include} (install the python3-dev package)")
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)  # compile the verified bytes, never files that changed since
            (tmp / f"{name}.c").write_bytes(c_src)
            out = tmp / target.name
            cmd = [*cc, "-std=c99", "-O2", "-shared", "-fPIC", f"-I{include}", f"-I{tmp}",
                   f"-DMODEL={name}", f"-DKERNEL={kernel}", f"-DMODNAME={modname}", *lump,
                   str(SOURCE), "-lm", "-o", str(out)]
            with announced(f"the py_call extension of {name}.{kernel} ({cc[-1]})", after=1.0):
                proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise CompilerError(f"compiling the py_call extension of {name}.{kernel} failed"
                                    f" ({cc}):\n{proc.stderr[-3000:]}")
            os.replace(out, target)  # atomic: a concurrent process sees none or all of it
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[modname] = module
    return module


class PyStep:
    """A step kernel bound to packed buffers (see the module docstring).

    Attributes
    ----------
    run : callable
        ``run()`` computes one sample from the input buffer into the output buffer.
    inputs, outputs : ndarray
        The packed float64 buffers, in the kernel's argument order (``Model.arguments``):
        views of the extension's memory (they cannot be resized; writes go straight to C).
    t, q, qd, state, q_ref, qd_ref, qdd_ref, e0, gains, lumped, dt : ndarray
        Views of ``inputs`` (``t`` and ``dt`` have shape (1,)); ``lumped`` (L,) starts as the
        model's lumped vector (``Model.lumped``; for other parameters write
        ``model.lump(params)`` into it), ``gains`` as the registry's defaults. Made with
        ``lumped=False``, the raw step: ``params`` (P,) in place of ``lumped``.
    u, state_next, diag, fault : ndarray
        Views of ``outputs``; ``fault[0]`` is the fault code as a float (0.0: no fault).
    """

    def __setattr__(self, name: str, value) -> None:
        # ``step.q = q`` would rebind the name and leave the compiled step's buffer as it was:
        # run() would silently compute from the old values
        if name in self.__dict__.get("_views", ()) or \
                (name in ("inputs", "outputs") and name in self.__dict__):
            raise AttributeError(f"PyStep.{name} is a view of the compiled step's buffer and"
                                 f" cannot be rebound; write into it: step.{name}[:] = value")
        object.__setattr__(self, name, value)

    def __init__(self, model, controller: str, lumped: bool = True) -> None:
        from ftsm_fast.core.gains import gain_vector

        model.controllers[controller]  # the registry's one error for an unknown one
        if not isinstance(lumped, bool):
            raise TypeError(f"py_call: lumped must be True or False, got {lumped!r}")
        compiled = model.lumped_twin(controller) if lumped else controller
        args = model.arguments(compiled)
        ins = [a for a in args if a["kind"] in ("scalar", "in")]
        outs = [a for a in args if a["kind"] in ("out", "fault")]
        self.kernel = compiled
        extension = _compile(model, compiled)
        self.run = extension.Stepper()
        n_in, n_out = sum(a["size"] for a in ins), sum(a["size"] for a in outs)
        if (self.run.n_inputs, self.run.n_outputs) != (n_in, n_out):  # checked once, here
            raise RuntimeError(f"{model.name}.{compiled}: the compiled step has"
                               f" {self.run.n_inputs} + {self.run.n_outputs} entries, the"
                               f" manifest {n_in} + {n_out}")
        # views of the extension's own memory: they keep it alive and cannot be resized
        block = np.frombuffer(self.run, dtype=np.float64)
        self.inputs, self.outputs = block[:n_in], block[n_in:]
        views = {}
        for buffer, group in ((self.inputs, ins), (self.outputs, outs)):
            offset = 0
            for a in group:
                views[a["name"]] = buffer[offset:offset + a["size"]]
                offset += a["size"]
        object.__setattr__(self, "_views", views)
        self.__dict__.update(views)
        if lumped:  # by the extension's own C `lumped`: no Numba kernel is loaded for it
            extension.lump(np.ascontiguousarray(model.params, dtype=np.float64), self.lumped)
        else:
            self.params[:] = model.params
        self.gains[:] = gain_vector(model, controller)
