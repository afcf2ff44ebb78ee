"""What the benchmark runs: one of our generated laws (compiled, :class:`GeneratedLaw`) or a
DFKI leaderboard entry, a ``con_*.py`` file that defines ``controller`` (called from Python,
:func:`load_entry`).

A generated law runs on the nominal parameters (the controller never sees the plant's
variations) and tracks a reference read from a trajectory file (DFKI's CSV format or ours,
:func:`ftsm_fast.core.scenarios.read_reference`), in our angles (q_1 shifted by
:data:`~ftsm_fast.describe.double_pendulum.Q1_OFFSET`).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import Q1_OFFSET, DoublePendulum, check_robot
from ftsm_fast.realaigym.engine import Law, Tracked


def model_of(robot: str):
    """The generated model of ``robot`` (embedded: ``generated/<robot>``)."""
    from ftsm_fast.core.building import ensure_built

    check_robot(robot)
    return ensure_built(robot)


def raw_lumped(model, plant: DoublePendulum) -> np.ndarray:
    """The lumped vector of ``plant`` without the kind checks of ``Model.lump``: the protocol's
    sweeps hold sets no body has (the m1r1 sweep's I_l,1 < 0), which the plant must still
    simulate as DFKI's does."""
    values = np.array(plant.planar_values(), dtype=float)
    out = np.empty(model.manifest["lumped"]["size"])
    model.kernels.lumped(values, out)
    return out


@dataclass(frozen=True)
class GeneratedLaw:
    """A registry controller of the robot's generated model with its gains and reference."""

    robot: str
    controller: str
    gains: dict
    trajectory: str

    def law(self, nominal: DoublePendulum) -> Law:
        """The compiled loop's :class:`~ftsm_fast.realaigym.engine.Law` on ``nominal``."""
        from ftsm_fast.core.gains import gain_vector
        from ftsm_fast.core.scenarios import read_reference

        model = model_of(self.robot)
        entry = model.controllers[self.controller]
        samples = read_reference(self.trajectory, 2, tuple(entry.tracked)).copy()
        for i, joint in enumerate(entry.tracked):
            if joint == 0:
                samples[:, 1 + i] += Q1_OFFSET
        return Law(gain_vector(model, self.controller, self.gains),
                   raw_lumped(model, nominal),
                   entry.initial_state(np.zeros(2)),
                   np.asarray(entry.tracked, np.int64), np.asarray(model.active, np.int64),
                   np.ascontiguousarray(samples), entry.diag_size)

    def kernels(self):
        """((law,), (plant kernels)): the lumped twins the compiled loop calls."""
        model = model_of(self.robot)
        return ((getattr(model.kernels, model.lumped_twin(self.controller)),),
                plant_kernels(model))


@dataclass(frozen=True)
class TrackerLaw:
    """A trajectory tracker of the robot's generated model (``model.trackers``) with its gains
    and the trajectory file whose K rows are its surface schedule
    (:func:`ftsm_fast.realaigym.trajectory_file.read_schedule`)."""

    robot: str
    tracker: str
    gains: dict
    trajectory: str

    def law(self, nominal: DoublePendulum) -> Tracked:
        """The compiled loop's :class:`~ftsm_fast.realaigym.engine.Tracked` on ``nominal``:
        q̈_d of each sample is the nominal plant's (the benchmark's gear ratio, its friction)
        under the trajectory's torque."""
        from ftsm_fast.core.gains import gain_vector
        from ftsm_fast.realaigym.protocol import PLANT_GEAR_RATIO
        from ftsm_fast.realaigym.trajectory_file import read_schedule

        model = model_of(self.robot)
        entry = model.trackers[self.tracker]
        times, states, torques, K = read_schedule(Path(self.trajectory), self.robot)
        if K is None or not np.any(K):
            raise SpecError(f"trajectory {self.trajectory}: no gain rows K of the actuated"
                            " joint; `python -m ftsm_fast swingup ROBOT --trajectory FILE"
                            " --out DIR` computes them")
        a = model.active[0]
        lumped = raw_lumped(model, nominal.replace(gr=PLANT_GEAR_RATIO))
        plant_kernel = getattr(model.kernels, model.lumped_twin("forward_dynamics"))
        schedule = np.zeros((times.size + 1, 13))
        schedule[:-1, 0] = times
        q, qd, tau, acc = np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
        for k in range(times.size):
            q[:] = states[k, 0] + Q1_OFFSET, states[k, 1]
            qd[:] = states[k, 2:]
            tau[:] = 0.0
            tau[a] = torques[k]
            tau -= np.asarray(nominal.b) * qd + np.asarray(nominal.cf) * np.arctan(100 * qd)
            plant_kernel(q, qd, tau, lumped, acc)
            schedule[k, 1:3], schedule[k, 3:5], schedule[k, 5:7] = q, qd, acc
        schedule[:-1, 7:11] = K
        schedule[:-1, 11] = torques
        # the held row, one sample after the end: the goal at rest, the last (upright LQR) row,
        # phase 1 (the LQR catch's switch)
        schedule[-1, 0] = times[-1] + (times[-1] - times[-2])
        schedule[-1, 1:5] = schedule[-2, 1:5]
        schedule[-1, 7:11] = K[-1]
        schedule[-1, 12] = 1.0
        return Tracked(gain_vector(model, self.tracker, self.gains), lumped,
                       entry.initial_state(np.zeros(2)), int(a),
                       np.array([*nominal.b, *nominal.cf], float), schedule, entry.diag_size)

    def kernels(self):
        """((tracker,), (plant kernels)): the lumped twins the compiled loop calls."""
        model = model_of(self.robot)
        return ((getattr(model.kernels, model.lumped_twin(self.tracker)),),
                plant_kernels(model))


def plant_kernels(model):
    """((forward_dynamics,),): the lumped twin of q̈ = B⁻¹(u − n) the engine's plant calls (a
    Numba first-class function in a 1-tuple)."""
    return ((getattr(model.kernels, model.lumped_twin("forward_dynamics")),),)


def default_controller(robot: str) -> str:
    """The registry controller for a passive joint without a brake: the one that assumes the
    free plant (the paper's case B, law 58)."""
    model = model_of(robot)
    free = [name for name, e in model.controllers.items() if e.assumes == "free"]
    return free[0]


@contextlib.contextmanager
def _entry_folder(folder: Path):
    """DFKI's entries import ``sim_parameters`` from their folder and open files relative to
    it: import one from there."""
    before, cwd = list(sys.path), os.getcwd()
    sys.path.insert(0, str(folder))
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(cwd)
        sys.path[:] = before


_ENTRIES: dict[str, object] = {}


def load_entry(path: str | Path):
    """The ``controller`` object a DFKI entry file defines (imported once per process, from
    its folder); needs DFKI's ``double_pendulum`` package."""
    path = Path(path).resolve()
    key = str(path)
    if key in _ENTRIES:
        return _ENTRIES[key]
    if not path.is_file():
        raise SpecError(f"--controller {path}: no such file")
    try:
        import double_pendulum  # noqa: F401
    except ImportError:
        raise SpecError(f"--controller {path.name}: a DFKI entry needs DFKI's double_pendulum"
                        " package: pip install <dfki>/src/python") from None
    spec = importlib.util.spec_from_file_location(f"_realaigym_entry_{len(_ENTRIES)}", path)
    module = importlib.util.module_from_spec(spec)
    with _entry_folder(path.parent):
        sys.modules.pop("sim_parameters", None)  # the entry's own folder's, not another's
        spec.loader.exec_module(module)
    if not hasattr(module, "controller"):
        raise SpecError(f"--controller {path}: defines no 'controller' (a DFKI entry does)")
    _ENTRIES[key] = module.controller
    return module.controller
