"""A step kernel with its state, for your own loop: ``Model.controller(name, gains=…, dt=…)``.

:class:`Controller` wraps :class:`ftsm_fast.core.pycall.PyStep` (the generated C step bound to
packed
buffers) with what every loop around it repeats: the initial controller state and e(0) of a run
(:meth:`Controller.reset`), the time since the run started, writing the measurements and the
reference into the step's buffers and feeding ``state_next`` back. A call is
``u = ctrl(q, qd, t, q_ref, qd_ref, qdd_ref)``; it never raises and allocates nothing: a fault is
:attr:`Controller.fault` (u = 0 then), and a measurement of the wrong length is fault 4 like the
kernel's own length check (every length is checked before anything is written, so a wrong
length leaves the last good reference in place); so is an argument NumPy would cast with a
loss: a complex, masked, string, boolean or object array, or a sequence holding anything but
real numbers. ``t`` is the loop's clock and the step's t the time since :meth:`reset`'s
``t0``: a ``t`` before it is the kernel's fault 5 (u = 0), never the growing offset of a
surface evaluated before its start. A controller holds C buffers and a run's state: copying it
(``copy.copy``, ``deepcopy``, pickle) is refused; make another with ``model.controller``.
"""

from __future__ import annotations

import numpy as np

from ftsm_fast.core.gains import gain_vector
from ftsm_fast.core.manifest import BuiltModel
from ftsm_fast.core.pycall import PyStep
from ftsm_fast.core.validation import as_vector, number

#: Fault code of a wrong-length argument (the kernels' own code, manifest["faults"]["4"]).
WRONG_LENGTH = 4.0


def _lossy(x) -> bool:
    """Whether writing ``x`` into a float64 buffer would cast something that is not a real
    number (NumPy drops an imaginary part, ignores a mask, parses strings). Allocates nothing
    for an ndarray of a real dtype, the real-time case."""
    if isinstance(x, np.ndarray):  # (a 1-D real array: a (R, 1) one would not broadcast in)
        return type(x) is not np.ndarray or x.dtype.kind not in "fiu" or x.ndim != 1
    for v in x:
        if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer
                                                            | np.floating):
            return True
    return False


class Controller:
    """The step kernel of controller ``controller`` of ``model`` with its state, sample period
    and gains.

    Parameters
    ----------
    model : BuiltModel
        The controller's model (its parameters are the controller's nominal ones; the lumped
        twin of the step runs on them).
    controller : str
        A controller of ``model.controllers`` (``"step"``: observer + law 44).
    gains : dict, optional
        Gain overrides by name, validated against the registry (``gain_vector``).
    dt : float
        The sample period (s) the loop calls the controller at, > 0.
    delta0 : float or array_like, shape (R,)
        δ(0) of every tracked joint (or one per tracked joint) in z(0) = q̇(0) + δ(0)
        (eq. 16; Section IV's 1.0).

    Attributes
    ----------
    u : ndarray, shape (n,)
        The last torque command (a view, overwritten by the next call; copy it to keep it).
    diag : ndarray, shape (D,)
        The last diagnostics, layout ``model.controllers[controller].diag`` (a view).
    state : ndarray, shape (S,)
        The controller state the next call starts from (a view).
    tracked : tuple of int
        The joints whose reference the call takes (R of them: the active joints of a braked
        law, every joint of ``step_full`` and ``step_free``).
    """

    def __init__(self, model: BuiltModel, controller: str = "step", *, gains: dict | None = None,
                 dt: float, delta0: float = 1.0) -> None:
        dt = number("controller: dt", dt, kind="positive", error=ValueError)
        self.model, self.name = model, controller
        self._step = step = PyStep(model, controller)
        step.gains[:] = gain_vector(model, controller, gains)
        step.dt[0] = dt
        self.dt = dt
        self.entry = entry = model.controllers[controller]
        R = entry.reference_size
        self.delta0 = number("controller: delta0", delta0, error=ValueError) \
            if np.ndim(delta0) == 0 else as_vector("controller: delta0", delta0, R).copy()
        self.tracked = entry.tracked
        self._layout = entry.diag
        self.u, self.diag, self.state = step.u, step.diag, step.state
        self._zeros = np.zeros(R)
        self._m, self._R = model.m, R
        self.t0 = 0.0
        self.reset(np.zeros(model.m), np.zeros(model.m))

    def reset(self, q0, qd0, t0: float = 0.0, q_ref0=None, h1_0: float = 0.0) -> None:
        """Start a run at time ``t0`` from ``q0``, ``qd0`` (m,): the controller state of t = 0
        ([z, δ_prev] = [q̇(0) + δ(0), 0] of the tracked joints, or ĥ1 = ``h1_0`` for law 58)
        and e(0) = q(0) − q_d(0) of the tracked joints (eq. 29), ``q_ref0`` (R,) defaulting to
        0 (:meth:`~ftsm_fast.core.registry.ControllerEntry.initial_state`)."""
        t0 = number("controller.reset: t0", t0, error=ValueError)  # all checked before any write
        q0 = as_vector("controller.reset: q0", q0, self.model.m)
        qd0 = as_vector("controller.reset: qd0", qd0, self.model.m)
        q_ref0 = self._zeros if q_ref0 is None else \
            as_vector("controller.reset: q_ref0", q_ref0, len(self.tracked))
        h1_0 = number("controller.reset: h1_0", h1_0, error=ValueError)
        self.entry.initial_state(qd0, self.delta0, h1_0, out=self.state)
        self._step.e0[:] = self.entry.initial_error(q0, q_ref0)
        self._step.q_ref[:], self._step.qd_ref[:], self._step.qdd_ref[:] = 0.0, 0.0, 0.0
        self.t0 = t0
        self.u[:] = 0.0
        self._step.fault[0] = 0.0

    def __call__(self, q, qd, t: float, q_ref=None, qd_ref=None, qdd_ref=None) -> np.ndarray:
        """One sample: u (n,) to hold until the next call, from the measured ``q``, ``qd`` (m,)
        at time ``t`` (s) and the tracked joints' reference ``q_ref``, ``qd_ref``, ``qdd_ref``
        (R,; one left out keeps its last value, 0 after :meth:`reset`). Never raises: on a
        fault (:attr:`fault`) u = 0 and the state is held."""
        step = self._step
        m, R = self._m, self._R
        try:  # every length checked before anything is written (NumPy would broadcast a scalar)
            if len(q) != m or len(qd) != m or (q_ref is not None and len(q_ref) != R) or \
                    (qd_ref is not None and len(qd_ref) != R) or \
                    (qdd_ref is not None and len(qdd_ref) != R):
                raise ValueError
            if _lossy(q) or _lossy(qd) or (q_ref is not None and _lossy(q_ref)) or \
                    (qd_ref is not None and _lossy(qd_ref)) or \
                    (qdd_ref is not None and _lossy(qdd_ref)) or \
                    isinstance(t, bool | np.bool_ | complex | np.complexfloating | str):
                raise TypeError
            step.t[0] = t - self.t0
            step.q[:] = q
            step.qd[:] = qd
            if q_ref is not None:
                step.q_ref[:] = q_ref
            if qd_ref is not None:
                step.qd_ref[:] = qd_ref
            if qdd_ref is not None:
                step.qdd_ref[:] = qdd_ref
        except (ValueError, TypeError, OverflowError):  # a wrong length or shape, no number,
            self.u[:] = 0.0                               # or one float64 cannot hold
            step.fault[0] = WRONG_LENGTH
            return self.u
        step.run()
        self.state[:] = step.state_next
        return self.u

    step = __call__

    def __repr__(self) -> str:
        joints = [j["name"] for j in self.model.manifest["joints"]]
        return (f"<Controller {self.name!r} (law {self.entry.law}) of"
                f" {self.model.name!r}: joints [{self.model.joint_summary()}], tracks"
                f" [{', '.join(joints[k] for k in self.tracked)}], dt = {self.dt:g} s, fault"
                f" {self.fault}>")

    def __copy__(self):
        raise TypeError("a Controller holds C buffers and a run's state, which a copy would"
                        " share: make another with model.controller(...)")

    def __deepcopy__(self, memo):
        self.__copy__()

    def __reduce__(self):
        self.__copy__()

    @property
    def fault(self) -> int:
        """The last call's fault code (0: ok; meanings in ``model.manifest["faults"]``)."""
        return int(self._step.fault[0])

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The last diagnostics by block name (``"s"``, ``"sigma"``, ``"Dhat"``, …): copies,
        so this allocates (call it outside a real-time loop)."""
        out, offset = {}, 0
        for name, size in self._layout:
            out[name] = self.diag[offset:offset + size].copy()
            offset += size
        return out
