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


class TrackerController(AbstractController):
    """A swing-up entry (``entry.toml`` + ``trajectory.csv``; ``"ftsm"``: the one shipped for
    the robot) as a DFKI controller: the generated tracker (Numba) called each step exactly as
    :func:`ftsm_fast.realaigym.engine.run_tracker` calls it.

    Parameters
    ----------
    robot : str
        ``"pendubot"`` or ``"acrobot"``.
    entry : str
        An entry folder, or ``"ftsm"``.
    dt : float
        The sample period the simulator calls it at (s).
    """

    def __init__(self, robot: str, entry: str = "ftsm", dt: float = P.DT) -> None:
        super().__init__()
        from ftsm_fast.realaigym.benchmark import Settings
        from ftsm_fast.realaigym.controllers import TrackerLaw
        from ftsm_fast.realaigym.swingup import read_entry

        e = read_entry(entry, robot)
        nominal = Settings(robot, e.tracker, "tracker", e.gains, e.trajectory, e.params,
                           (), 0).plant()
        law = TrackerLaw(robot, e.tracker, e.gains, e.trajectory)
        self._tr = law.law(nominal)
        self._kernel = law.kernels()[0][0]
        self._dt = dt
        self._q, self._qd, self._row = np.zeros(2), np.zeros(2), np.zeros(12)
        self._c, self._c_next = self._tr.state0.copy(), self._tr.state0.copy()
        self._u, self._diag = np.zeros(1), np.zeros(self._tr.n_diag)
        self._fault = np.zeros(1, dtype=np.int64)
        self.init_()

    def init_(self) -> None:
        self._cursor = 0
        self._c[:] = self._tr.state0
        self.faults = 0

    def reset_(self) -> None:
        self.init_()

    def get_control_output_(self, x, t=None):
        from ftsm_fast.realaigym.engine import schedule_at

        x = np.asarray(x, dtype=float)
        self._q[0], self._q[1] = x[0] + Q1_OFFSET, x[1]
        self._qd[0], self._qd[1] = x[2], x[3]
        t = 0.0 if t is None else float(t)
        tr, row = self._tr, self._row
        self._cursor = schedule_at(tr.schedule, self._cursor, t, row)
        self._kernel(t, self._q, self._qd, self._c, row[0:2], row[2:4], row[4:6], row[6:10],
                     row[10:11], row[11:12], tr.friction, tr.gains, tr.lumped, self._dt, self._u,
                     self._c_next, self._diag, self._fault)
        self._c[:] = self._c_next
        self.faults += int(self._fault[0] != 0)
        out = np.zeros(2)
        out[tr.active] = self._u[0]
        return out
