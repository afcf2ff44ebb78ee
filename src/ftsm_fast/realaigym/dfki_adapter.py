"""Our generated law as a DFKI controller: :class:`GeneratedController` is a
``double_pendulum.controller.abstract_controller.AbstractController`` running the generated C
step (:class:`ftsm_fast.core.controller.Controller`), so it runs in DFKI's ``Simulator`` and
their ``benchmark_controller.py`` unchanged (``docs/examples/con_ftsm_step_free.py``). Needs
DFKI's ``double_pendulum`` package (``pip install <dfki>/src/python``).

It sees what the compiled loop's law sees (:func:`ftsm_fast.realaigym.engine.run_compiled`):
DFKI's x in our angles, the reference of the trajectory file at t, e(0) from the first
measurement, z(0) from the state at rest, the nominal parameters.
"""

from __future__ import annotations

import numpy as np

try:
    from double_pendulum.controller.abstract_controller import AbstractController
except ImportError:
    raise ImportError("ftsm_fast.realaigym.dfki_adapter runs our law in DFKI's simulator and"
                      " needs DFKI's double_pendulum package: pip install <dfki>/src/python"
                      ) from None

from ftsm_fast.describe.double_pendulum import Q1_OFFSET
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.sim.closed_loop import sampled_at


class GeneratedController(AbstractController):
    """A registry controller of the pendubot's or acrobot's generated model, as a DFKI
    controller.

    Parameters
    ----------
    robot : str
        ``"pendubot"`` or ``"acrobot"``.
    controller : str
        A registry controller of the robot's model (``python -m ftsm_fast list``).
    trajectory : path
        The reference (DFKI's trajectory CSV or ours).
    gains : dict, optional
        Gain overrides by name.
    nominal : DoublePendulum, optional
        The controller's parameters (default: the leaderboard's plant).
    dt : float
        The sample period the simulator calls it at (s).
    """

    def __init__(self, robot: str, controller: str, trajectory, gains: dict | None = None,
                 nominal=None, dt: float = P.DT) -> None:
        super().__init__()
        from ftsm_fast.core.controller import Controller
        from ftsm_fast.core.loader import load_model
        from ftsm_fast.realaigym.controllers import GeneratedLaw

        nominal = P.leaderboard_plant(robot) if nominal is None else nominal
        law = GeneratedLaw(robot, controller, dict(gains or {}), str(trajectory)).law(nominal)
        self._samples = law.samples
        self._active = law.active
        model = load_model(robot, params=dict(zip(
            load_model(robot).param_names, nominal.planar_values(), strict=True)))
        self._step = Controller(model, controller, gains=gains, dt=dt)
        R = len(law.tracked)
        self._qr, self._qdr, self._qddr = np.zeros(R), np.zeros(R), np.zeros(R)
        self._q, self._qd = np.zeros(2), np.zeros(2)
        self._cursor, self._started = 0, False
        self.faults = 0

    def init_(self) -> None:
        self._cursor, self._started = 0, False
        self.faults = 0

    def reset_(self) -> None:
        self.init_()

    def get_control_output_(self, x, t=None):
        x = np.asarray(x, dtype=float)
        self._q[0], self._q[1] = x[0] + Q1_OFFSET, x[1]
        self._qd[0], self._qd[1] = x[2], x[3]
        t = 0.0 if t is None else float(t)
        self._cursor = sampled_at(self._samples, self._cursor, t, self._qr, self._qdr,
                                  self._qddr)
        if not self._started:
            self._step.reset(self._q, np.zeros(2), 0.0, self._qr)
            self._started = True
        u = self._step(self._q, self._qd, t, self._qr, self._qdr, self._qddr)
        self.faults += int(self._step.fault != 0)
        out = np.zeros(2)
        for a, joint in enumerate(self._active):
            out[joint] = u[a]
        return out
