"""Load a generated model: ``load_model(name_or_folder, backend, params)``.

A model is a folder written by ``python -m codegen build``: a built-in one ships inside the
package (``ftsm_fast.generated.<name>``); any other is loaded from the folder ``build --out``
wrote. Before anything is imported the folder is verified against its manifest (the SHA-256 of
every file), so a model left half-written by an interrupted build, or edited by hand, is refused
with a clear error instead of crashing the process. The Numba backend imports the folder's
``kernels.py``; the CasADi backend loads the saved ``.casadi`` functions. Both expose the same
checked, NumPy-returning methods. Nothing here imports SymPy.
"""

from __future__ import annotations

import functools
import hashlib
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ftsm_fast.core.kernels import CheckedFunction, casadi_module, kernel_module
from ftsm_fast.core.manifest import (
    ModelError,
    model_folder,
    read_manifest,
    read_verified,
)
from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.core.parameters import (
    COULOMB_VELOCITY,
    INERTIA_ENTRIES,
    coulomb_shape,
    validate_params,
)
from ftsm_fast.core.registry import Controllers
from ftsm_fast.core.validation import SpecError, as_vector

BACKENDS = ("numba", "casadi")


class Model:
    """A generated model bound to a backend and a parameter vector.

    Attributes
    ----------
    name, backend : str
    folder : Path
        The model folder (verified against its manifest).
    m, n : int
        Number of joints and of active joints.
    active, passive : tuple of int
        0-based joint indices.
    param_names : tuple of str
        Flattened parameter names, size P: ``a1, l1, m_l1, …, g0, f_s, f_d`` for a planar arm,
        ``m1, cx1, …, izz1, ia1, …, g0, f_s, f_d`` for a spatial chain
        (:mod:`ftsm_fast.describe.chain`).
    params : ndarray, shape (P,)
        The parameter vector every method uses (float64, C-contiguous).
    manifest : dict
        The build manifest: kernels with the size of every argument, controllers with their
        gains (defaults, units, ranges), diagnostics layout, fault codes, op counts.
    """

    def __init__(self, model: str | Path, backend: str, params: dict[str, float] | None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "casadi":
            casadi_module()
        self.folder, self.builtin = model_folder(model)
        self.manifest: dict[str, Any] = read_manifest(self.folder)
        self.name, self.backend = self.manifest["model"], backend
        self.m = int(self.manifest["m"])
        self.active = tuple(self.manifest["active"])
        self.passive = tuple(self.manifest["passive"])
        self.n = len(self.active)
        self.controllers = Controllers(self.name, self.manifest)
        """The controller registry (name → :class:`~ftsm_fast.core.registry.ControllerEntry`)."""
        self.trackers = Controllers(self.name, self.manifest, "trackers")
        """The trajectory trackers (``manifest.json["trackers"]``; none for most models): their
        kernels also read a gain schedule, so they are not :attr:`controllers`."""
        self.param_names = tuple(self.manifest["param_names"])
        self.params = np.ascontiguousarray(
            validate_params(self.param_names, tuple(self.manifest["param_values"]), params,
                            kinds=tuple(self.manifest["param_kinds"]),
                            defaults_source=f"{self.folder / 'manifest.json'}: param_values"),
            dtype=np.float64)

    def joint_summary(self) -> str:
        """The joints by their description's names, each marked passive or braked."""
        brakes = self.manifest.get("brake", [False] * self.m)
        return ", ".join(j["name"] + (" (braked)" if brakes[k] else " (passive)"
                                      if k in self.passive else "")
                         for k, j in enumerate(self.manifest["joints"]))

    def __repr__(self) -> str:
        return (f"<Model {self.name!r} ({self.manifest['family']}, {self.backend}): {self.m}"
                f" joints [{self.joint_summary()}], {self.n} actuated; {len(self.controllers)}"
                f" controllers; {self.folder}>")

    def arguments(self, kernel: str) -> list[dict]:
        """The arguments of ``kernel`` in call order: dicts with ``name``, ``size``, ``kind``."""
        try:
            return self.manifest["kernels"][kernel]["arguments"]
        except KeyError:
            raise KeyError(f"model {self.name!r} has no kernel {kernel!r} (kernels: "
                           f"{', '.join(self.manifest['kernels'])})") from None

    def output_buffers(self, kernel: str) -> list[np.ndarray]:
        """Zeroed output arrays of ``kernel`` in call order, sized from the manifest (float64;
        int64 for ``fault``): for a step, ``u`` (n), ``state_next``, ``diag``, ``fault`` (1)."""
        return [np.zeros(a["size"], dtype=np.int64 if a["kind"] == "fault" else np.float64)
                for a in self.arguments(kernel) if a["kind"] in ("out", "fault")]

    # -- raw kernels --------------------------------------------------------------------------
    @cached_property
    def kernels(self):
        """The generated Numba module: one ``njit`` function per kernel, writing into outputs.

        Each is compiled for float64 scalars and C-contiguous float64 vectors (int64 for fault):
        other dtypes, dimensions or layouts are refused with Numba's TypeError, and every length
        is checked on entry (fault 4 for a step kernel, ValueError otherwise).
        """
        ensure_cache_for(self.folder / "kernels.py")
        name = (f"ftsm_fast.generated.{self.name}.kernels" if self.builtin else
                f"_ftsm_model_{self.name}_{hashlib.sha256(str(self.folder).encode()).hexdigest()[:10]}")
        return kernel_module(self.folder, self.manifest, name)

    def casadi_function(self, kernel: str):
        """The saved ``casadi.Function`` of ``kernel``, unchecked: CasADi's own argument rules
        apply (a scalar broadcasts, an empty array reads as zeros). :meth:`kernel` checks."""
        casadi = casadi_module()

        self.arguments(kernel)
        cache = self.__dict__.setdefault("_functions", {})
        if kernel not in cache:  # deserialised from the verified bytes
            text = read_verified(self.folder, self.manifest, f"{kernel}.casadi").decode()
            cache[kernel] = casadi.StringDeserializer(text).unpack()
        return cache[kernel]

    def kernel(self, name: str):
        """Kernel ``name`` for this backend: the Numba function (checked inside) or a
        :class:`CheckedFunction` around the ``casadi.Function``."""
        args = self.arguments(name)
        if self.backend == "numba":
            return getattr(self.kernels, name)
        return CheckedFunction(self.casadi_function(name), args)

    # -- lumped parameters ----------------------------------------------------------------------
    def lumped_twin(self, kernel: str) -> str:
        """The name of ``kernel``'s twin that reads the lumped vector in place of ``params``
        (:meth:`lump`); a model built before lumped parameters existed is refused, naming it."""
        self.arguments(kernel)  # an unknown kernel: its own error
        if "lumped" not in self.manifest:
            raise ModelError(f"model {self.name!r} ({self.folder}) has no lumped kernels (built"
                             " by an older generator): rebuild it with `python -m codegen build`")
        try:
            return self.manifest["lumped"]["twins"][kernel]
        except KeyError:
            raise KeyError(f"kernel {kernel!r} of model {self.name!r} reads no parameters and"
                           " has no lumped twin") from None

    def lump(self, params=None) -> np.ndarray:
        """The lumped vector of ``params`` (shape (P,); default: this model's), shape (L,):
        the parameter-only part of every kernel, computed once and read by each twin
        ``<kernel>_lumped`` in place of ``params``. Entry k is the expression
        ``manifest["lumped"]["entries"][k]`` of the raw parameters. Each parameter is validated
        as :func:`load_model` validates it (:class:`SpecError` naming it)."""
        self.lumped_twin("f")
        # each value checked by kind, naming it (a twin cannot)
        values = self.params if params is None else self.checked_params(params)
        out = np.empty(self.manifest["lumped"]["size"])
        if self.backend == "numba":
            self.kernels.lumped(values, out)
        else:
            out[:] = np.asarray(self.casadi_function("lumped")(values), dtype=np.float64).ravel()
        if not np.all(np.isfinite(out)):  # finite parameters, but products beyond float64
            raise ValueError("lump: the lumped vector is not finite for these parameters (values"
                             " too large for float64?)")
        return out

    def checked_params(self, params, source: str = "params") -> np.ndarray:
        """A whole parameter vector (shape (P,), order :attr:`param_names`) as float64, each
        value validated by kind and magnitude as :func:`load_model` validates overrides, and a
        chain's body inertias positive semidefinite (no rigid body has another): a
        :class:`SpecError` naming ``source`` and the parameter."""
        vector = as_vector(source, params, len(self.param_names))
        values = np.array(validate_params(
            self.param_names, tuple(self.params), dict(zip(self.param_names, vector.tolist(),
                                                           strict=True)),
            source=source, kinds=tuple(self.manifest["param_kinds"])))
        inertias = self.body_inertias(values)
        if len(inertias):
            moments = np.linalg.eigvalsh(inertias)  # (m, 3), ascending
            scale = np.maximum(np.abs(moments).max(axis=1), 1e-300)
            for i in np.flatnonzero(moments[:, 0] < -1e-9 * scale)[:1]:
                raise SpecError(f"{source}: the inertia of body {i + 1} (ixx{i + 1} … izz{i + 1})"
                                f" is not positive semidefinite (principal moments"
                                f" {np.array2string(moments[i], precision=4)}): no rigid body"
                                " has it")
        return values

    def body_inertias(self, params) -> np.ndarray:
        """The rotational inertias (about the centre of mass) of a chain's bodies in ``params``,
        shape (m, 3, 3); shape (0, 3, 3) for a planar arm (its inertias are scalars)."""
        return np.asarray(params)[self._inertia_index]

    @cached_property
    def _inertia_index(self) -> np.ndarray:
        """Indices into the parameter vector of each body's inertia entries, shape (m, 3, 3)."""
        if self.manifest.get("family") != "chain":
            return np.zeros((0, 3, 3), dtype=np.intp)
        index = {name: k for k, name in enumerate(self.param_names)}
        out = np.empty((self.m, 3, 3), dtype=np.intp)
        for i in range(self.m):
            for (a, b), key in INERTIA_ENTRIES.items():
                out[i, a, b] = out[i, b, a] = index[f"{key}{i + 1}"]
        return out

    @property
    def lumped(self) -> np.ndarray:
        """The lumped vector of :attr:`params` (see :meth:`lump`), shape (L,): computed again
        whenever :attr:`params` changed (in place too) since it was last computed."""
        cached = self.__dict__.get("_lumped")
        if cached is None or not np.array_equal(cached[0], self.params):
            cached = self.__dict__["_lumped"] = (self.params.copy(), self.lump())
        return cached[1]

    def py_call(self, controller: str = "step", lumped: bool = True):
        """The step kernel of ``controller`` as a :class:`ftsm_fast.core.pycall.PyStep`: packed
        buffers bound once, ``run()`` at almost the cost of the C step (compiled once with the
        system C compiler; see :mod:`ftsm_fast.core.pycall`); by default its lumped twin, bound to
        :attr:`lumped` (``lumped=False``: the raw step, bound to :attr:`params`)."""
        from ftsm_fast.core.pycall import PyStep

        return PyStep(self, controller, lumped)

    def controller(self, controller: str = "step", *, gains: dict | None = None, dt: float,
                   delta0=1.0):
        """The step kernel of ``controller`` with its state, for your own loop: a
        :class:`ftsm_fast.core.controller.Controller` (``ctrl.reset(q0, qd0)``, then
        ``u = ctrl(q, qd, t, q_ref, qd_ref, qdd_ref)`` every ``dt`` seconds), :meth:`py_call`'s
        compiled step underneath, on this model's parameters and ``gains`` (overrides by
        name)."""
        from ftsm_fast.core.controller import Controller

        return Controller(self, controller, gains=gains, dt=dt, delta0=delta0)

    @property
    def step_kernel(self):
        """The observer + law 44 step (see :meth:`kernel`)."""
        return self.kernel("step")

    # -- NumPy conveniences (check, allocate; not for the real-time loop) ----------------------
    def _call(self, kernel: str, shape: tuple[int, ...], **inputs) -> np.ndarray:
        args = self.arguments(kernel)
        vals = [as_vector(f"{kernel}: {a['name']}", inputs[a["name"]], a["size"])
                for a in args if a["kind"] == "in" and a["name"] != "params"]
        if self.backend == "numba":
            out = np.empty(int(np.prod(shape)))
            getattr(self.kernels, kernel)(*vals, self.params, out)
        else:
            out = np.asarray(self.casadi_function(kernel)(*vals, self.params), dtype=np.float64)
        if not np.all(np.isfinite(out)):
            if kernel != "mass_matrix":  # B⁻¹ of a B that has none is not an overflow
                self._refuse_singular(kernel, vals[0])
            names = ", ".join(a["name"] for a in args if a["kind"] == "in")
            raise ValueError(f"{kernel}: the result is not finite for these inputs: {names}"
                             " (values too large for float64?)")
        return out.reshape(shape)

    def _refuse_singular(self, kernel: str, q: np.ndarray) -> None:
        """A ValueError saying so when B(q) is singular (a kernel that solves with it then
        divides by a zero pivot); nothing when B is regular or not finite itself."""
        B = self._mass_matrix_unchecked(q)
        if not np.all(np.isfinite(B)):
            return
        eig = np.linalg.eigvalsh(0.5 * (B + B.T))
        if eig.min() > 1e-12 * max(float(np.abs(eig).max()), 1e-300):
            return
        raise ValueError(f"{kernel}: the mass matrix B is singular at this state, q ="
                         f" {np.array2string(q, precision=6)} (eigenvalues"
                         f" {np.array2string(eig, precision=3)}): B⁻¹ does not exist there"
                         " (a posture where the joints' inertias are degenerate)")

    def _mass_matrix_unchecked(self, q: np.ndarray) -> np.ndarray:
        """B(q) without the finiteness check, shape (m, m) (q: a checked float64 vector)."""
        if self.backend == "numba":
            out = np.empty(self.m * self.m)
            self.kernels.mass_matrix(q, self.params, out)
        else:
            out = np.asarray(self.casadi_function("mass_matrix")(q, self.params), dtype=float)
        return out.reshape(self.m, self.m)

    def mass_matrix(self, q) -> np.ndarray:
        """B(q), eq. 1. q: shape (m,). Returns shape (m, m)."""
        return self._call("mass_matrix", (self.m, self.m), q=q)

    def mass_matrix_inv(self, q) -> np.ndarray:
        """B(q)⁻¹. q: shape (m,). Returns shape (m, m)."""
        return self._call("mass_matrix_inv", (self.m, self.m), q=q)

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, q̇) from Christoffel symbols. q, qd: shape (m,). Returns shape (m, m)."""
        return self._call("coriolis", (self.m, self.m), q=q, qd=qd)

    def gravity(self, q) -> np.ndarray:
        """g(q). q: shape (m,). Returns shape (m,)."""
        return self._call("gravity", (self.m,), q=q)

    def bias(self, q, qd) -> np.ndarray:
        """n(q, q̇) = C q̇ + g (eq. 4). q, qd: shape (m,). Returns shape (m,)."""
        return self._call("bias", (self.m,), q=q, qd=qd)

    def f(self, q, qd) -> np.ndarray:
        """f(q, q̇) = −B⁻¹ n (eq. 6). q, qd: shape (m,). Returns shape (m,)."""
        return self._call("f", (self.m,), q=q, qd=qd)

    def forward_dynamics(self, q, qd, u) -> np.ndarray:
        """q̈ = B⁻¹ (u − n) for joint torques u. q, qd, u: shape (m,). Returns shape (m,)."""
        return self._call("forward_dynamics", (self.m,), q=q, qd=qd, u=u)

    def M0(self, q) -> np.ndarray:
        """M0 = B⁻¹[active, active] (eqs. 7–8). q: shape (m,). Returns shape (n, n)."""
        return self._call("M0", (self.n, self.n), q=q)

    def Mprime(self, q) -> np.ndarray:
        """M′ = B⁻¹[:, active] (eq. 51). q: shape (m,). Returns shape (m, n)."""
        return self._call("Mprime", (self.m, self.n), q=q)


    # -- inverse dynamics and the regressor (identification) ------------------------------------
    @property
    def friction(self) -> dict[str, np.ndarray]:
        """Per-joint friction of the description: ``viscous`` (shape (m,), N m s/rad: URDF
        <dynamics damping>), ``coulomb`` (shape (m,), N m: <dynamics friction>) and the velocity
        scale ``vc`` of its smooth sign: τ_f = viscous q̇ + coulomb tanh(q̇ / vc). (The paper's
        plant friction f_d, f_s of eq. 69, a simulation setting, is in :attr:`params`.) ``law``:
        the Coulomb shape s of τ_f = viscous q̇ + coulomb s(q̇)
        (:data:`~ftsm_fast.core.parameters.COULOMB_LAWS`; tanh(q̇ / vc) by default)."""
        joints = self.manifest["joints"]
        return {"viscous": np.array([float(j.get("damping", 0.0)) for j in joints]),
                "coulomb": np.array([float(j.get("friction", 0.0)) for j in joints]),
                "vc": float(self.manifest.get("coulomb_velocity", COULOMB_VELOCITY)),
                "law": self.manifest.get("coulomb_law", "tanh")}

    def _rows(self, what: str, *arrays) -> tuple[list[np.ndarray], bool]:
        """(N, m) float64 arrays of ``arrays`` (each (m,) or (N, m)), and whether one sample."""
        out = [np.asarray(a, dtype=np.float64) for a in arrays]
        single = all(a.ndim == 1 for a in out)
        out = [np.atleast_2d(a) for a in out]
        names = ("q", "qd", "qdd")
        for name, a in zip(names, out, strict=False):
            if a.ndim != 2 or a.shape[1] != self.m or a.shape[0] != out[0].shape[0]:
                raise ValueError(f"{what}: {name} must have shape ({self.m},) or (N, {self.m})"
                                 f" like q, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{what}: {name} is not finite")
        return [np.ascontiguousarray(a) for a in out], single

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """τ = B(q) q̈ + n(q, q̇) + τ_f(q̇): the joint torques that produce accelerations ``qdd``,
        the description's friction (:attr:`friction`) included.

        q, qd, qdd: shape (m,), or (N, m) for N samples. Returns shape (m,) or (N, m).
        """
        (q, qd, qdd), single = self._rows("inverse_dynamics", q, qd, qdd)
        tau = np.empty_like(q)
        for k in range(len(q)):
            tau[k] = self._call("inverse_dynamics", (self.m,), q=q[k], qd=qd[k], qdd=qdd[k])
        fr = self.friction
        tau += fr["viscous"] * qd + fr["coulomb"] * coulomb_shape(fr["law"], qd, fr["vc"])
        return tau[0] if single else tau

    def regressor(self, q, qd, qdd, *, base: bool = False, vc: float | None = None) -> np.ndarray:
        """Y(q, q̇, q̈) with τ = Y π_std (``base``: Y_b with τ = Y_b β), friction columns
        included: the columns are ``manifest["regressor"]["standard"]`` (or ``["base"]``).

        q, qd, qdd: shape (m,) or (N, m). Returns shape (m, P) or (N, m, P). ``vc``: the
        Coulomb columns' velocity scale (default :attr:`friction`'s).
        """
        kernel = "base_regressor" if base else "regressor"
        (q, qd, qdd), single = self._rows(kernel, q, qd, qdd)
        vc = self.friction["vc"] if vc is None else float(vc)
        if not (np.isfinite(vc) and vc > 0):
            raise ValueError(f"{kernel}: vc must be a positive finite velocity scale, got {vc!r}")
        size = self.arguments(kernel)[-1]["size"]
        out = np.empty((len(q), size))
        if self.backend == "numba":
            _batch(getattr(self.kernels, kernel))(q, qd, qdd, self.params, vc, out)
        else:
            fn = self.casadi_function(kernel)
            for k in range(len(q)):
                out[k] = np.asarray(fn(q[k], qd[k], qdd[k], self.params, vc)).ravel()
        out = out.reshape(len(q), self.m, -1)
        law = self.friction["law"]
        if law != "tanh":  # the kernel's Coulomb columns are tanh's: the model's law's instead
            names = self.manifest["regressor"]["base" if base else "standard"]
            shape = coulomb_shape(law, qd, vc)
            for j in range(self.m):
                if f"fc{j + 1}" in names:
                    out[:, j, names.index(f"fc{j + 1}")] = shape[:, j]
        return out[0] if single else out


@functools.cache
def _batch(kernel):
    """A compiled loop of the Numba ``kernel`` (q, q̇, q̈, params, v_c, out) over the rows of
    (N, m) inputs into out (N, size): one call from Python for N samples."""
    import numba

    @numba.njit(cache=False)
    def batch(q, qd, qdd, params, vc, out):
        for k in range(q.shape[0]):
            kernel(q[k], qd[k], qdd[k], params, vc, out[k])
    return batch


def load_model(model: str | Path = "arm3", backend: str = "numba",
               params: dict[str, float] | None = None) -> Model:
    """Load a generated model with ``backend`` ("numba" or "casadi").

    Parameters
    ----------
    model : str or path
        A built-in model name (``"arm3"``) or a model folder written by
        ``python -m codegen build --out ROOT`` (``ROOT/<name>``).
    backend : str
        ``"numba"`` (njit kernels writing into caller buffers) or ``"casadi"``.
    params : dict, optional
        Overrides of parameter values by flattened name (``m_l1``, ``k_r3``, ``g0``, …); an
        unknown name or a non-positive mass, length or inertia raises :class:`SpecError`.
    """
    return Model(model, backend, params)


def as_model(model: Model | str | Path) -> Model:
    """What every entry point takes as ``model``: a :class:`Model` (used as it is, its
    parameters and backend included) or a built-in name or model folder (:func:`load_model`
    with the Numba backend and the built parameters)."""
    return model if isinstance(model, Model) else load_model(model)

