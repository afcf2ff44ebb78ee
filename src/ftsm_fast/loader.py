"""Load a generated model: ``load_model(name, backend, params)``.

The Numba backend imports ``ftsm_fast.generated.<name>.kernels``; the CasADi backend loads the
saved ``.casadi`` functions. Both expose the same NumPy-returning methods, so they can be swapped
and compared. Nothing here imports SymPy.
"""

from __future__ import annotations

import importlib
import json
from functools import cached_property
from importlib import resources
from typing import Any

import numpy as np

from ftsm_fast.spec import SpecError, validate_params

BACKENDS = ("numba", "casadi")


def _generated(name: str):
    root = resources.files("ftsm_fast.generated")
    path = root / name / "manifest.json"
    if not path.is_file():
        known = sorted(p.name for p in root.iterdir() if (p / "manifest.json").is_file())
        raise SpecError(f"unknown generated model '{name}' (built: {', '.join(known)};"
                        " run 'python -m codegen build --model NAME' to add one)")
    return root / name


class Model:
    """A generated model bound to a backend and a parameter vector.

    Attributes
    ----------
    name, backend : str
    m, n : int
        Number of joints and of active joints.
    active, passive : tuple of int
        0-based joint indices.
    param_names : tuple of str
        Flattened parameter names (``a1, l1, m_l1, …, g0, f_s, f_d``).
    params : ndarray
        The parameter vector used by every call (float64, C-contiguous).
    manifest : dict
        The build manifest (op counts, gains order, tool versions).
    """

    def __init__(self, name: str, backend: str, params: dict[str, float] | None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.name, self.backend = name, backend
        self._dir = _generated(name)
        self.manifest: dict[str, Any] = json.loads((self._dir / "manifest.json").read_text())
        self.m = int(self.manifest["m"])
        self.active = tuple(self.manifest["active"])
        self.passive = tuple(self.manifest["passive"])
        self.n = len(self.active)
        self.param_names = tuple(self.manifest["param_names"])
        self.params = np.ascontiguousarray(
            validate_params(self.param_names, tuple(self.manifest["param_values"]), params),
            dtype=np.float64)

    # -- raw kernels --------------------------------------------------------------------------
    @cached_property
    def kernels(self):
        """The generated Numba module (``backend="numba"``): njit kernels writing into outputs."""
        return importlib.import_module(f"ftsm_fast.generated.{self.name}.kernels")

    def function(self, kernel: str):
        """The saved ``casadi.Function`` of a kernel (available with either backend)."""
        import casadi

        cache = self.__dict__.setdefault("_functions", {})
        if kernel not in cache:
            path = self._dir / f"{kernel}.casadi"
            if not path.is_file():
                raise KeyError(f"model {self.name!r} has no kernel {kernel!r}")
            with resources.as_file(path) as p:
                cache[kernel] = casadi.Function.load(str(p))
        return cache[kernel]

    @property
    def step_kernel(self):
        """The observer + law 44 step: a Numba function or a ``casadi.Function``."""
        return self.kernels.step if self.backend == "numba" else self.function("step")

    # -- NumPy conveniences (allocate; not for the real-time loop) -----------------------------
    def _call(self, kernel: str, shape: tuple[int, ...], *args: np.ndarray) -> np.ndarray:
        args = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in args)
        if self.backend == "numba":
            out = np.empty(int(np.prod(shape)))
            getattr(self.kernels, kernel)(*args, self.params, out)
            return out.reshape(shape)
        res = self.function(kernel)(*args, self.params)
        return np.asarray(res, dtype=np.float64).reshape(shape)

    def mass_matrix(self, q) -> np.ndarray:
        """B(q) (m×m)."""
        return self._call("mass_matrix", (self.m, self.m), q)

    def mass_matrix_inv(self, q) -> np.ndarray:
        """B(q)⁻¹ (m×m)."""
        return self._call("mass_matrix_inv", (self.m, self.m), q)

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, q̇) from Christoffel symbols (m×m)."""
        return self._call("coriolis", (self.m, self.m), q, qd)

    def gravity(self, q) -> np.ndarray:
        """g(q) (m)."""
        return self._call("gravity", (self.m,), q)

    def bias(self, q, qd) -> np.ndarray:
        """n(q, q̇) = C q̇ + g (m)."""
        return self._call("bias", (self.m,), q, qd)

    def f(self, q, qd) -> np.ndarray:
        """f(q, q̇) = −B⁻¹ n (m), eq. 6."""
        return self._call("f", (self.m,), q, qd)

    def forward_dynamics(self, q, qd, u) -> np.ndarray:
        """q̈ = B⁻¹ (u − n) for joint torques u (m)."""
        return self._call("forward_dynamics", (self.m,), q, qd, u)

    def M0(self, q) -> np.ndarray:
        """M0 = B⁻¹[active, active] (n×n), eqs. 7–8."""
        return self._call("M0", (self.n, self.n), q)

    def Mprime(self, q) -> np.ndarray:
        """M′ = B⁻¹[:, active] (m×n), eq. 51."""
        return self._call("Mprime", (self.m, self.n), q)


def load_model(name: str = "arm3", backend: str = "numba",
               params: dict[str, float] | None = None) -> Model:
    """Load generated model ``name`` with ``backend`` ("numba" or "casadi").

    ``params`` overrides parameter values by flattened name (``m_l1``, ``k_r3``, ``g0``, …);
    an unknown name or a non-positive mass, length or inertia raises :class:`SpecError`.
    """
    return Model(name, backend, params)
