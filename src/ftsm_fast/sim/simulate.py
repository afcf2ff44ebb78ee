"""Sampled-data closed loop from Python: controller at a fixed rate with zero-order hold, plant
integrated between samples by RK4 substeps with the *plant's* parameters (which may differ from
the controller's nominal ones). The loop itself is compiled (:mod:`ftsm_fast.sim.closed_loop`).
"""

from __future__ import annotations

import math
import os
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np

from ftsm_fast.core.loader import Model
from ftsm_fast.core.progress import announced
from ftsm_fast.core.scenarios import sample_count
from ftsm_fast.sim.closed_loop import (
    CONTROLLER_FAULT,
    DIVERGED,
    DIVERGENCE_LIMIT,
    FREE,
    MET_FAULT,
    MET_FIXED,
    MET_REASON,
    MET_SAMPLES,
    MET_T_SETTLE,
    Control,
    Failure,
    Plant,
    Realism,
    Recording,
    ideal,
    metrics_size,
    no_failure,
    plant_code,
    run_batch_loop,
    run_loop,
)


class SimulationError(RuntimeError):
    """The simulation stopped: non-finite or diverging state, or a controller fault."""


@dataclass
class Trajectory:
    """Recorded samples of one run. Row k is the controller sample at ``t[k]``.

    ``diag`` and ``state`` hold the controller's diagnostics and state in the layout of
    ``model.controllers[controller].diag`` / ``.state``; :meth:`block` reads one by name.
    """

    t: np.ndarray          # (N,)
    q: np.ndarray          # (N, m) the plant's q at the sample
    qd: np.ndarray         # (N, m)
    q_ref: np.ndarray      # (N, R): the tracked joints' references
    u: np.ndarray          # (N, n) the actuators' torque, held over [t_k, t_k + T)
    diag: np.ndarray       # (N, D)
    state: np.ndarray      # (N, S)
    fault: np.ndarray      # (N,) step fault codes
    diag_layout: tuple[tuple[str, int], ...] = ()
    y: np.ndarray | None = None      # (N, 2m): [q, q̇] as the controller measured them
    u_cmd: np.ndarray | None = None  # (N, n): the controller's torque (before limit and lag)
    #: what the columns are: the joints' kinds ("revolute"/"prismatic"), the tracked and the
    #: actuated joints (0-based), the state layout, each diag/state block's meaning (unit last),
    #: the blocks with one entry per joint
    joint_kinds: tuple[str, ...] = ()
    ref_idx: tuple[int, ...] = ()
    active: tuple[int, ...] = ()
    state_layout: tuple[tuple[str, int], ...] = ()
    meanings: dict = field(default_factory=dict)
    per_joint: tuple[str, ...] = ()

    def block(self, name: str) -> np.ndarray:
        """Diagnostics block ``name`` (e.g. ``"sigma"``): shape (N, size)."""
        start = 0
        for block, size in self.diag_layout:
            if block == name:
                return self.diag[:, start:start + size]
            start += size
        raise KeyError(f"no diagnostics block {name!r} (blocks: "
                       f"{', '.join(b for b, _ in self.diag_layout)})")

    def to_dataframe(self):
        """Every recorded signal as a pandas DataFrame, one column per entry (``q1``, ``u2``,
        ``sigma1``, …; :func:`ftsm_fast.sim.records.signals`), the units in ``df.attrs["units"]``
        (needs pandas: the ``[io]`` extra)."""
        from ftsm_fast.sim.records import to_dataframe

        return to_dataframe(self)


@dataclass(frozen=True)
class FailurePlan:
    """An actuator failure of a run: the passive joints of the model are driven until ``time``
    (s), by the fully actuated law ``controller`` with ``gains``, initial state ``state0`` (2m)
    and reference ``ref`` (4, m) of every joint; at ``time`` their actuators give no torque
    (locked by their brakes if ``brake``), and ``detection_delay`` s later the run's controller
    takes over (:class:`ftsm_fast.sim.closed_loop.Failure`). Both instants fall on the first
    control sample at or after them."""

    time: float
    detection_delay: float
    brake: bool
    gains: np.ndarray
    state0: np.ndarray
    ref: np.ndarray
    controller: str = "step_full"

    def failure(self, model: Model, plant: Plant, dt: float) -> Failure:
        """The loop's :class:`Failure` for ``plant`` (the arm after the failure)."""
        m = model.m
        every = np.arange(m, dtype=np.int64)
        before = Plant(FREE, every, plant.params, plant.tau, plant.i_fs, plant.i_fd,
                       plant.joint_friction)
        control = Control(model.params, np.ascontiguousarray(self.gains, float),
                          np.ascontiguousarray(self.state0, float), every,
                          np.ascontiguousarray(self.ref, float))
        def first(s: float) -> int:
            """The first control sample at or after s (not sample 0: t_f > 0)."""
            return max(1, math.ceil(s / dt - 1e-9))

        n_diag, = (a["size"] for a in model.arguments("step_full") if a["name"] == "diag")
        return Failure(first(self.time), first(self.time + self.detection_delay),
                       bool(self.brake), before, control, n_diag)


def _failure(model: Model, plan: FailurePlan | None, plant: Plant, control: Control,
             dt: float) -> tuple[Failure, str | None]:
    if plan is None:
        return no_failure(plant, control), None
    return plan.failure(model, plant, dt), plan.controller


def fault_meaning(model: Model, code: int) -> str:
    """What fault ``code`` means, from the model's manifest."""
    entry = model.manifest["faults"].get(str(int(code)))
    return entry["meaning"] if entry else "unknown fault code"


def joint_friction_array(model: Model, value, source: str = "joint_friction") -> np.ndarray:
    """Per-joint friction (b_i, cf_i) of b q̇ + cf atan(100 q̇) as an (m, 2) array (None:
    none, 0 rows); anything but m pairs of finite numbers is a ValueError naming ``source``."""
    if value is None:
        return np.zeros((0, 2))
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (model.m, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{source} must be {model.m} pairs (b, cf) of finite numbers, one per"
                         f" joint (b q̇ + cf atan(100 q̇)), got {value!r}")
    return np.ascontiguousarray(arr)


def _setup(model: Model, plant: str, plant_params, tau, gains, c0, ref_idx, ref,
           ref_samples=None, joint_friction=None):
    """The loop's Plant and Control tuples (contiguous float64 / int64 arrays)."""
    names = model.param_names
    plant_setup = Plant(plant_code(plant), np.asarray(model.active, np.int64),
                        np.ascontiguousarray(plant_params, float),
                        np.ascontiguousarray(tau, float), names.index("f_s"), names.index("f_d"),
                        joint_friction_array(model, joint_friction))
    control = Control(model.params, np.ascontiguousarray(gains, float),
                      np.ascontiguousarray(c0, float), np.asarray(ref_idx, np.int64),
                      np.ascontiguousarray(ref, float),
                      np.zeros((0, 1)) if ref_samples is None
                      else np.ascontiguousarray(ref_samples, float))
    return plant_setup, control


#: (model folder, controller, law before a failure) of the loops this process has run
_LOOPS_RUN: set[tuple[str, str, str | None]] = set()

#: Default settling tolerance of the batch metrics (rad): max_i |e_i| below it from t_settle on
#: (the settling time; :func:`ftsm_fast.sim.metrics.measure`'s t_reach is when σ and δ settle).
SETTLE_TOL = 1e-3


def simulate_loop(model: Model, controller: str, plant: str, *, q0, qd0, c0, ref_idx, ref, tau,
                  gains, plant_params, rate: float, substeps: int, duration: float,
                  record_every: int = 1, realism: Realism | None = None,
                  failure: FailurePlan | None = None, ref_samples=None,
                  joint_friction=None) -> Trajectory:
    """Run the compiled loop and return the recorded trajectory; raise on divergence/fault.

    Parameters
    ----------
    model : Model
        The controller's model (its parameters are the controller's).
    controller : str
        A step kernel of ``model.controllers``.
    plant : str
        One of :data:`ftsm_fast.sim.closed_loop.PLANTS`.
    q0, qd0 : array, shape (m,)
    c0 : array, shape (S,)
        Initial controller state (``model.controllers[controller].state``).
    ref_idx : array of int, shape (R,)
        The tracked joints; ``ref`` : array, shape (4, R): amp, ω, phase, offset of each q_d.
    tau : array, shape (3,)
        τ1(t) = tau[0] cos(tau[1] t) + tau[2].
    gains : array, shape (G,); plant_params : array, shape (P,)
    rate, substeps, duration
        Controller rate (Hz), RK4 steps per sample, seconds (validated by the caller).
    record_every : int
        Record every ``record_every``-th sample (1: all; the trajectory then has
        ceil(samples / record_every) rows). The loop runs every sample regardless.
    realism : Realism, optional
        Sensors and actuators (:func:`ftsm_fast.sim.realism.realism`; default: ideal).
    failure : FailurePlan, optional
        An actuator failure mid-run (``plant`` is then the arm after it).
    ref_samples : array, shape (K, 1 + 3R), optional
        A sampled reference (columns t, q_d, q̇_d, q̈_d of the tracked joints) tracked instead
        of the sines of ``ref`` (:func:`ftsm_fast.sim.closed_loop.sampled_at`).
    joint_friction : array, shape (m, 2), optional
        The plant's per-joint friction (b_i, cf_i): b q̇ + cf atan(100 q̇) on joint i, besides
        the global f_d q̇ + f_s sgn(q̇) of ``plant_params``.
    """
    if ref_samples is not None and failure is not None:
        raise ValueError("a reference from a file with an actuator failure: the law before the"
                         " failure tracks the scenario's sines; give one of them")
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ValueError(f"record_every = {record_every!r} must be an integer >= 1")
    entry = model.controllers[controller]
    dt = 1.0 / rate
    nsteps = sample_count(duration, rate)
    m = model.m
    layout, n_diag = entry.diag, entry.diag_size
    rows = -(-nsteps // record_every)
    rec = Recording(t=np.zeros(rows), q=np.zeros((rows, m)), qd=np.zeros((rows, m)),
                    y=np.zeros((rows, 2 * m)), q_ref=np.zeros((rows, len(ref_idx))),
                    u_cmd=np.zeros((rows, model.n)), u=np.zeros((rows, model.n)),
                    diag=np.zeros((rows, n_diag)), state=np.zeros((rows, len(c0))),
                    fault=np.zeros(rows, dtype=np.int64), x_end=np.zeros(2 * m),
                    every=record_every)
    plant_setup, control = _setup(model, plant, plant_params, tau, gains, c0, ref_idx, ref,
                                  ref_samples, joint_friction)
    x0 = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])
    met = np.zeros(metrics_size(len(ref_idx), model.n))
    real = ideal(model.m) if realism is None else realism
    fail, before = _failure(model, failure, plant_setup, control, dt)
    # the first run of a loop in a process compiles it (or loads it from Numba's cache)
    first = (str(model.folder), controller, before) not in _LOOPS_RUN
    with announced(f"the closed loop of {model.name}.{controller}") if first else nullcontext():
        count, reason = run_loop(model, controller, plant_setup, control, real, fail, x0, dt,
                                 int(substeps), rec, nsteps, met, SETTLE_TOL, before)
    _LOOPS_RUN.add((str(model.folder), controller, before))
    if reason == DIVERGED:
        q, qd = rec.x_end[:m], rec.x_end[m:]
        bad = [f"{name}{i + 1}" for name, v in (("q", q), ("qd", qd)) for i in range(m)
               if not abs(v[i]) < DIVERGENCE_LIMIT]
        raise SimulationError(
            f"simulation diverged at t = {count * dt:.6g} s: {', '.join(bad)} reached |x| >= "
            f"{DIVERGENCE_LIMIT:g} (q = {np.array2string(q, precision=4)}, "
            f"qd = {np.array2string(qd, precision=4)})")
    if reason == CONTROLLER_FAULT:
        k, r = count, count // record_every
        raise SimulationError(
            f"controller fault {int(rec.fault[r])} ({fault_meaning(model, rec.fault[r])}) at"
            f" t = {k * dt:.6g} s;"
            f" q = {np.array2string(rec.q[r], precision=4)}")
    meanings = dict(entry.diag_meaning, **entry.state_meaning)
    return Trajectory(rec.t, rec.q, rec.qd, rec.q_ref, rec.u, rec.diag, rec.state, rec.fault,
                      layout, rec.y, rec.u_cmd,
                      joint_kinds=tuple(j["kind"] for j in model.manifest["joints"]),
                      ref_idx=tuple(int(i) for i in ref_idx), active=tuple(model.active),
                      state_layout=entry.state, meanings=meanings, per_joint=entry.per_joint)


@dataclass
class BatchResult:
    """Per-run metrics of :func:`simulate_runs` (R runs; no trajectories are kept).

    ``reason`` is 1 (ran to the end), 2 (diverged) or 3 (controller fault); ``samples`` the
    samples done, ``fault`` the last fault code; ``t_settle`` (R,) the time from which the
    largest tracking error stays below the reaching tolerance (NaN: not reached);
    ``rms_error`` (R, R_ref) the RMS tracking error over the second half (NaN if the run
    stopped before), ``max_abs_u`` and ``u_total_variation`` (R, n) of the actuators' torque
    per active joint.
    """

    reason: np.ndarray
    samples: np.ndarray
    fault: np.ndarray
    t_settle: np.ndarray
    rms_error: np.ndarray
    max_abs_u: np.ndarray
    u_total_variation: np.ndarray

    @property
    def diverged(self) -> np.ndarray:
        return self.reason == DIVERGED

    @property
    def faulted(self) -> np.ndarray:
        return self.reason == CONTROLLER_FAULT


def integer_seeds(seeds, runs: int) -> np.ndarray:
    """``seeds`` as an int64 array of shape (runs,) with entries in [0, 2**32), or a ValueError:
    floats (0.5 would be truncated to the seed 0 silently), bools and strings are refused."""
    arr = np.asarray(seeds) if isinstance(seeds, list | tuple | np.ndarray) else None
    if arr is None or arr.dtype.kind not in "iu" or arr.shape != (runs,):
        got = f"dtype {arr.dtype}, shape {arr.shape}" if arr is not None else repr(seeds)[:60]
        raise ValueError(f"seeds must be {runs} integers (one per run) in [0, 2**32), got"
                         f" {got}")
    if np.any(arr < 0) or np.any(arr >= 2**32):
        raise ValueError(f"seeds must lie in [0, 2**32), got {arr.min()}..{arr.max()}")
    return np.ascontiguousarray(arr, np.int64)


def simulate_runs(model: Model, controller: str, plant: str, *, q0, qd0, c0, ref_idx, ref, tau,
                  gains, plant_params, rate: float, substeps: int, duration: float,
                  threads: int | None = None, realism: Realism | None = None,
                  seeds=None, settle_tol: float = SETTLE_TOL,
                  failure: FailurePlan | None = None, joint_friction=None) -> BatchResult:
    """R closed-loop runs in one compiled call, parallel over cores; metrics only.

    Parameters as :func:`simulate_loop`, except ``q0``, ``qd0`` of shape (R, m) and
    ``plant_params`` of shape (R, P): run r starts at (q0[r], qd0[r]) on a plant with
    parameters plant_params[r] (validated by the caller), the controller keeping the model's.
    ``threads`` threads run contiguous chunks of the runs (default: one per core). A run that
    diverges or faults is a row with its ``reason``, never an exception. ``realism`` applies to
    every run, run r drawing its noise from ``seeds[r]`` (int, shape (R,); default 0…R−1);
    ``settle_tol`` (rad) defines ``t_settle``; ``failure`` and ``joint_friction`` (every
    run's) as :func:`simulate_loop`.
    """
    model.controllers[controller]  # the registry's one error for an unknown one
    q0, qd0 = np.atleast_2d(np.asarray(q0, float)), np.atleast_2d(np.asarray(qd0, float))
    plant_params = np.ascontiguousarray(np.atleast_2d(plant_params), float)
    runs = plant_params.shape[0]
    m, P = model.m, len(model.param_names)
    for label, arr, width in (("q0", q0, m), ("qd0", qd0, m), ("plant_params", plant_params, P)):
        if arr.shape != (runs, width) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{label} must be a finite array of shape ({runs}, {width}), got"
                             f" shape {arr.shape}")
    cores = os.cpu_count() or 1
    threads = cores if threads is None else threads
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 1024:
        raise ValueError(f"threads = {threads!r} must be an integer in 1..1024")
    seeds = np.arange(runs, dtype=np.int64) if seeds is None else integer_seeds(seeds, runs)
    if not (isinstance(settle_tol, int | float) and math.isfinite(settle_tol) and settle_tol > 0):
        raise ValueError(f"settle_tol = {settle_tol!r} must be a finite number > 0")
    dt = 1.0 / rate
    nsteps = sample_count(duration, rate)
    plant_setup, control = _setup(model, plant, model.params, tau, gains, c0, ref_idx, ref,
                                  joint_friction=joint_friction)
    x0s = np.ascontiguousarray(np.hstack([q0, qd0]))
    n_ref, n = len(ref_idx), model.n
    mets = np.zeros((runs, metrics_size(n_ref, n)))
    real = ideal(model.m) if realism is None else realism
    fail, before = _failure(model, failure, plant_setup, control, dt)
    run_batch_loop(model, controller, plant_setup, control, real, fail, x0s, plant_params,
                   seeds, dt, int(substeps), nsteps, mets, float(settle_tol), threads, before)
    base = MET_FIXED
    return BatchResult(reason=mets[:, MET_REASON].astype(np.int64),
                       samples=mets[:, MET_SAMPLES].astype(np.int64),
                       fault=mets[:, MET_FAULT].astype(np.int64),
                       t_settle=mets[:, MET_T_SETTLE].copy(),
                       rms_error=mets[:, base:base + n_ref],
                       max_abs_u=mets[:, base + n_ref:base + n_ref + n],
                       u_total_variation=mets[:, base + n_ref + n:])
