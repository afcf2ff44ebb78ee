"""The controller inside Drake: a step kernel as a ``pydrake`` ``LeafSystem``.

:func:`controller_system` returns a system with the input ports ``state`` ([q; q̇], (2m,): a
``MultibodyPlant``'s state output port for a plant whose joints are the model's, in its order)
and ``reference`` ([q_d; q̇_d; q̈_d] of the tracked joints, (3R,); unconnected: 0), and the
output ports ``torque`` (u, (n,): the active joints' torques, for the plant's actuation input
port) and ``fault`` ((1,), the last sample's fault code). A periodic discrete update at the
controller's period runs the generated C step (``Model.py_call``: its lumped twin) and holds u
until the next one (zero-order hold). Everything the controller carries between samples is
the context's discrete state — [u (n), the controller state (S), e(0) (R), started, time
origin, fault] — so Drake's ``Simulator`` resets, clones and restores it as it does the plant's.
The first update of a run sets e(0) = q(0) − q_d(0) and z(0) = q̇(0) + δ(0) of the tracked
joints, the rest of the controller state 0, and the time origin (the step's t is the context
time minus it: the time since the run started, as in every wrapper), as
:class:`ftsm_fast.core.controller.Controller` does. An update whose state or reference is not
finite does not start the run (u = 0, fault 1): the next one tries again, so e(0) is never
NaN. A context time before the run's start is the step's fault 5.

One system's C step and its buffers are shared by all of its contexts: simulate one context of
a system at a time (make a system per thread).

Drake comes with the ``drake`` extra (``pip install "ftsm-fast[drake]"``), never the runtime.
"""

from __future__ import annotations

import numpy as np

from ftsm_fast.core.gains import gain_vector
from ftsm_fast.core.validation import number
from ftsm_fast.sim.closed_loop import reference as sine_reference


def controller_system(model, controller: str = "step", *, dt: float, gains: dict | None = None,
                      delta0: float = 1.0):
    """Controller ``controller`` of ``model`` as a Drake ``LeafSystem`` updated every ``dt`` s
    (see the module docstring for its ports and state); ``gains`` override the registry's
    defaults by name, ``delta0`` is δ(0) of every tracked joint (eq. 16)."""
    from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

    dt = number("controller_system: dt", dt, kind="positive", error=ValueError)
    delta0 = number("controller_system: delta0", delta0, error=ValueError)
    step = model.py_call(controller)
    step.gains[:] = gain_vector(model, controller, gains)
    step.dt[0] = dt
    entry = model.controllers[controller]
    m, n, R, S = model.m, model.n, entry.reference_size, entry.state_size
    U, C, E, STARTED, T0, FAULT = 0, n, n + S, n + S + R, n + S + R + 1, n + S + R + 2
    NONFINITE_INPUT = float(next(code for code, f in model.manifest["faults"].items()
                                 if f["name"] == "NONFINITE_INPUT"))

    class SlidingModeController(LeafSystem):
        """Observer + sliding-mode law ``controller`` of ``model`` (ftsm-fast), ZOH at ``dt``."""

        def __init__(self) -> None:
            super().__init__()
            self.state_port = self.DeclareVectorInputPort("state", 2 * m)
            self.reference_port = self.DeclareVectorInputPort("reference", 3 * R)
            self.DeclareDiscreteState(FAULT + 1)
            self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._sample)
            self.DeclareVectorOutputPort("torque", BasicVector(n), self._torque,
                                         {self.xd_ticket()})
            self.DeclareVectorOutputPort("fault", BasicVector(1), self._fault,
                                         {self.xd_ticket()})

        def _sample(self, context, discrete_state) -> EventStatus:
            x = discrete_state.get_mutable_vector().get_mutable_value()
            y = self.state_port.Eval(context)
            q, qd = y[:m], y[m:]
            if self.reference_port.HasValue(context):
                r = self.reference_port.Eval(context)
                step.q_ref[:], step.qd_ref[:], step.qdd_ref[:] = r[:R], r[R:2 * R], r[2 * R:]
            else:
                step.q_ref[:], step.qd_ref[:], step.qdd_ref[:] = 0.0, 0.0, 0.0
            t = context.get_time()
            if not x[STARTED] and not (np.isfinite(y).all() and np.isfinite(step.q_ref).all()
                                       and np.isfinite(step.qd_ref).all()
                                       and np.isfinite(step.qdd_ref).all()):
                x[U:U + n], x[FAULT] = 0.0, NONFINITE_INPUT  # not the start: e(0) would be NaN
                return EventStatus.Succeeded()
            if not x[STARTED]:  # the run starts: z(0), e(0) as the controller object sets them
                x[E:E + R] = entry.initial_error(q, step.q_ref)
                entry.initial_state(qd, delta0, out=x[C:C + S])
                x[STARTED], x[T0] = 1.0, t
            step.t[0] = t - x[T0]
            step.q[:], step.qd[:], step.state[:], step.e0[:] = q, qd, x[C:C + S], x[E:E + R]
            step.run()  # never raises: a fault is step.fault, with u = 0 and the state held
            x[U:U + n], x[C:C + S], x[FAULT] = step.u, step.state_next, step.fault[0]
            return EventStatus.Succeeded()

        def _torque(self, context, output) -> None:
            output.SetFromVector(context.get_discrete_state_vector().value()[U:U + n])

        def _fault(self, context, output) -> None:
            output.SetFromVector(context.get_discrete_state_vector().value()[FAULT:FAULT + 1])

    return SlidingModeController()


def sine_reference_system(table):
    """A Drake ``LeafSystem`` whose output port ``reference`` is [q_d; q̇_d; q̈_d] at the
    context's time for q_d = amplitude sin(ω t + phase) + offset (``table`` (4, R): rows
    amplitude, ω, phase, offset — a scenario's ``ref_table``), the reference every scenario
    tracks."""
    from pydrake.systems.framework import BasicVector, LeafSystem

    table = np.array(table, dtype=float)
    R = table.shape[1]
    qr, qdr, qddr = np.zeros(R), np.zeros(R), np.zeros(R)

    class SineReference(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self.DeclareVectorOutputPort("reference", BasicVector(3 * R), self._output,
                                         {self.time_ticket()})

        def _output(self, context, output) -> None:
            sine_reference(context.get_time(), table, qr, qdr, qddr)
            output.SetFromVector(np.concatenate([qr, qdr, qddr]))

    return SineReference()
