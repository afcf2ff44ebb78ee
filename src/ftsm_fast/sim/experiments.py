"""Set-up of a run of the paper's scenarios: ``run_scenario`` simulates one scenario with any
controller, plant and switching function (what is measured on it: :mod:`ftsm_fast.sim.metrics`; the
whole Section IV set: :mod:`ftsm_fast.paper.reproduce`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftsm_fast.core.gains import GainError, gain_vector, named_gains
from ftsm_fast.core.loader import Model, as_model
from ftsm_fast.core.registry import ControllerEntry
from ftsm_fast.core.scenarios import (
    SCENARIOS,
    SWITCHING,
    Scenario,
    fits,
    run_settings,
    sample_count,
    track,
    unknown_scenario,
    with_start,
)
from ftsm_fast.core.validation import number
from ftsm_fast.sim.realism import FAILURE_OPTIONS, RealismError
from ftsm_fast.sim.realism import realism as make_realism
from ftsm_fast.sim.simulate import SETTLE_TOL, FailurePlan, Trajectory, simulate_loop, simulate_runs


@dataclass
class Run:
    """One simulation and its settings."""

    scenario: Scenario
    controller: str
    plant: str
    settings: dict
    traj: Trajectory
    model: Model

    @property
    def ref_idx(self) -> list[int]:
        return list(range(self.model.m)) if self.scenario.free else list(self.model.active)


def scenario_for(model: Model, name: str, track_options: dict | None = None) -> Scenario:
    """Scenario ``name`` for ``model``: one of the paper's (if written for its joints) or
    ``track`` with ``track_options``."""
    if name == "track":
        return track(model.m, model.active, tuple(model.manifest["brake"]),
                     **(track_options or {}))
    if track_options:
        raise ValueError(f"track options {sorted(track_options)} apply to scenario 'track' only")
    if name not in SCENARIOS:
        raise unknown_scenario(name)
    sc = SCENARIOS[name]
    if not fits(sc, model.m, model.n):
        raise ValueError(f"scenario {name} is written for the paper's arm (m = {len(sc.q0)});"
                         f" model {model.name} has m = {model.m}, n = {model.n}: use 'track'")
    return sc




def failure_plan(model: Model, sc: Scenario, options: dict, duration: float,
                 rate: float) -> FailurePlan | None:
    """The actuator failure that ``options`` (``failure_joint`` (1-based), ``failure_time``
    (s), ``detection_delay`` (s, default 0)) describe for scenario ``sc``, or None.

    The failing joint must be the model's passive joint: its build holds the fully actuated
    law ``step_full`` (every joint driven) for before the failure and the underactuated laws
    for after it. Before the failure that joint holds its initial position; its brake (if the
    model has one and the scenario does not release it) locks it when it fails.
    """
    given = {k: options[k] for k in FAILURE_OPTIONS if k in options}
    if not given:
        return None
    joint, t_f = given.get("failure_joint"), given.get("failure_time")
    delay = given.get("detection_delay", 0.0)
    passive = [i + 1 for i in range(model.m) if i not in model.active]
    if joint is None or t_f is None:
        raise RealismError("an actuator failure needs failure_joint and failure_time")
    if isinstance(joint, bool) or not isinstance(joint, int) or [joint] != passive:
        raise RealismError(f"failure_joint = {joint!r}: model {model.name} is built with"
                           f" passive joint(s) {passive}; the failing joint must be its one"
                           " passive joint (build the model with that joint passive)")
    for label, value in (("failure_time", t_f), ("detection_delay", delay)):
        x = number(label, value, error=RealismError)
        if not (0.0 < x < duration if label == "failure_time" else 0.0 <= x < duration):
            raise RealismError(f"{label} = {value!r} must be a time in"
                               f" {'(' if label == 'failure_time' else '['}0, {duration:g}) s"
                               f" (the run lasts {duration:g} s)")
    samples = sample_count(duration, rate)
    if math.ceil((t_f + delay) * rate - 1e-9) > samples - 1:
        raise RealismError(f"failure_time + detection_delay = {t_f + delay:g} s: the controller"
                           f" would take over at or after the last of the run's {samples}"
                           f" samples ({duration:g} s at {rate:g} Hz)")
    if "step_full" not in model.controllers:
        raise RealismError(f"model {model.name} has no fully actuated law step_full (rebuild"
                           " it with python -m codegen build)")
    m = model.m
    q0, qd0 = np.array(sc.q0, float), np.array(sc.qd0, float)
    rows = iter(sc.ref_table.T)
    ref = np.array([next(rows) if (sc.free or i in model.active) else (0.0, 0.0, 0.0, q0[i])
                    for i in range(m)]).T
    return FailurePlan(time=float(t_f), detection_delay=float(delay),
                       brake=bool(model.manifest["brake"][joint - 1]) and not sc.free,
                       gains=gain_vector(model, "step_full"),
                       state0=model.controllers["step_full"].initial_state(qd0, 1.0), ref=ref)


def split_realism(model: Model, sc: Scenario, realism: dict | None, duration: float,
                  plant: str | None, rate: float):
    """(sensor/actuator options, failure plan, plant) of a run's realism options; with a
    failure the default plant is the locked one (a brake) or the free one (none)."""
    options = dict(realism or {})
    plan = failure_plan(model, sc, {k: options.pop(k) for k in FAILURE_OPTIONS
                                    if k in options}, duration, rate)
    if plant is None:
        plant = sc.plant if plan is None else ("locked" if plan.brake else "free")
    return options, plan, plant


def start_state(entry: ControllerEntry, sc: Scenario) -> np.ndarray:
    """The controller state at t = 0 of scenario ``sc`` (its q̇(0), δ(0) and law 58's ĥ1(0);
    :meth:`~ftsm_fast.core.registry.ControllerEntry.initial_state`)."""
    return entry.initial_state(sc.qd0, 1.0 if sc.free else np.array(sc.delta0), sc.h1_0)


def post_failure_state(sc: Scenario, c0: np.ndarray, n: int) -> np.ndarray:
    """The controller state to take over with after a failure: [δ(0), 0] (the loop adds the
    q̇_a measured then to z), ĥ1(0) for law 58."""
    return c0 if sc.free else np.concatenate([np.array(sc.delta0, float), np.zeros(n)])


#: The default switching of law 44 on ``track`` (any robot): the implicit law. Measured with
#: the paper's gains at 10 kHz over the last 2 s of 4 s (``python -m ftsm_fast simulate track
#: --model ur5 [--switching sign]``): the UR5's total variation of u 18.6 N·m against
#: 6.5e6 N·m with sign() and RMS error 6.8e-6 rad against 1.1e-5 rad; the Panda's 19.2 N·m
#: against 2.2e6 N·m, 6.8e-6 rad against 5.1e-5 rad.
TRACK_SWITCHING = "implicit"


def _prepare(name, model, controller, switching, plant, rate, substeps, duration,
             track_options, realism):
    """What every run of scenario ``name`` needs first: (model, scenario, controller, run
    settings, sensor/actuator options, failure plan, plant), each validated."""
    chosen_switching = switching is not None
    if switching is None:  # the paper's sign() on its scenarios; the implicit law on track
        switching = TRACK_SWITCHING if name == "track" else "sign"
    if switching not in SWITCHING:
        raise ValueError(f"unknown switching {switching!r} (known: {', '.join(SWITCHING)})")
    ctrl_model = as_model(model)
    sc = scenario_for(ctrl_model, name, track_options)
    # a braked joint is locked in track (scenarios.track): the law of that plant, unless the
    # switching was chosen
    braked = name == "track" and (plant or sc.plant) == "locked" and not chosen_switching
    controller = controller or ("step_free" if sc.free else "step_locked" if braked
                                else SWITCHING[switching])
    settings = run_settings(rate, substeps, duration)
    real_options, plan, plant = split_realism(ctrl_model, sc, realism, settings["duration"],
                                              plant, settings["rate"])
    return ctrl_model, sc, controller, settings, real_options, plan, plant


def scenario_gains(model: Model, controller: str, sc: Scenario,
                   overrides: dict | None = None, *, check: bool = True
                   ) -> tuple[np.ndarray | None, dict]:
    """(gain vector, gains by name) of ``controller`` on scenario ``sc``: the registry's
    defaults, then the scenario's overrides, then ``overrides`` (None entries ignored).
    ``check=False`` (a tune, whose searched gains replace some of these): the names are
    checked, the values not (then the vector is None)."""
    entry = model.controllers[controller]
    if entry.assumes == "full":
        raise ValueError(f"controller {controller!r} is the fully actuated law that runs"
                         " before an actuator fails; name the law for after the failure and"
                         " give the failure options (failure_joint, failure_time)")
    if entry.free != sc.free:
        fits = [k for k, v in model.controllers.items() if v.free == sc.free]
        raise ValueError(f"controller {controller!r} ({entry.doc}) does not apply to scenario"
                         f" {sc.name} ({sc.title}); controllers for it: {', '.join(fits)}")
    values = dict(sc.gains)
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    known = {g.name for g in entry.gains}
    extra = sorted(set(values) - known - set(sc.gains))
    if extra:
        raise GainError(f"gains {extra} do not apply to controller {controller!r} (its gains:"
                        f" {', '.join(sorted(known))})")
    values = {k: v for k, v in values.items() if k in known}
    if not check:
        defaults = {k: float(v) for k, v in entry.defaults.items()}
        return None, {**defaults, **{k: float(v) for k, v in values.items()}}
    return gain_vector(model, controller, values), named_gains(model, controller, values)


def run_scenario(name: str, *, controller: str | None = None, switching: str | None = None,
                 plant: str | None = None, rate: float | None = None,
                 substeps: int | None = None, duration: float | None = None,
                 width: float | None = None, delta_dot_mode: float | None = None,
                 plant_scale: dict[str, float] | None = None, model: Model | str = "arm3",
                 track_options: dict | None = None, record_every: int = 1,
                 realism: dict | None = None, plant_params=None,
                 gains: dict | None = None, reference=None, q0=None, qd0=None,
                 joint_friction=None) -> Run:
    """Simulate scenario ``name`` of the paper's Section IV.

    Parameters
    ----------
    name : str
        ``"A1"``, ``"A2"`` (braked, law 44) or ``"B"`` (no brake, law 58) — written for arm3 —
        or ``"track"`` for any model (:func:`ftsm_fast.core.scenarios.track`).
    controller : str, optional
        A step kernel of the model's registry (default: law 44's ``step`` family chosen by
        ``switching`` for A, ``step_free`` for B); it must apply to the scenario.
    switching : str, optional
        ``"sign"``, ``"sat"``, ``"tanh"`` or ``"implicit"`` (default: ``"sign"``, the paper's,
        on A1 and A2; ``"implicit"`` on ``track``, :data:`TRACK_SWITCHING`).
    plant : str, optional
        ``"paper"``, ``"locked"`` or ``"free"`` (default: the scenario's).
    rate, substeps, duration : optional
        Controller rate (Hz), RK4 steps per sample, seconds (defaults: 10 kHz, 1, 10 s;
        validated by :func:`ftsm_fast.core.scenarios.run_settings`).
    width, delta_dot_mode : float, optional
        Gain overrides (sat/tanh width; δ̇ mode 0 or 1), refused where the controller lacks them.
    gains : dict, optional
        Further gain overrides by name (``width`` and ``delta_dot_mode`` win over these).
    plant_scale : dict, optional
        Plant parameter → factor by flattened name; the controller keeps the nominal values.
    plant_params : array, shape (P,), optional
        The plant's whole parameter vector instead (validated; not with ``plant_scale``).
    model : Model, str or path
        A loaded :class:`~ftsm_fast.core.loader.Model` (its parameters are the controller's nominal
        ones), a built-in model's name or a model folder.
    track_options : dict, optional
        ``amp``, ``omega``, ``home`` of the ``track`` scenario.
    record_every : int
        Record every ``record_every``-th control sample (default 1: all); the metrics then see
        the recorded samples only.
    realism : dict, optional
        Sensors and actuators: the keyword arguments of :func:`ftsm_fast.sim.realism.realism`
        (torque_limit, lag, noise_q, noise_qd, quantization, delay, velocity, seed), and an
        actuator failure mid-run (:func:`failure_plan`: failure_joint, failure_time,
        detection_delay; the default plant is then the locked one, or the free one without a
        brake).
    reference : path or array, optional
        A reference to track instead of the scenario's sines: a CSV file
        (:func:`ftsm_fast.core.scenarios.read_reference`: ``time``, ``pos<i>``/``q<i>``,
        ``vel<i>``/``qd<i>``, optionally ``acc<i>``/``qdd<i>``, every joint; DFKI's trajectory
        format and ``ftsm_fast excite``'s both read), or its samples, shape (K, 1 + 3R) of the
        tracked joints. The run starts at its first sample unless ``q0``/``qd0`` say otherwise.
    q0, qd0 : array, shape (m,), optional
        The initial state (default: the scenario's; at rest).
    joint_friction : array, shape (m, 2), optional
        The plant's per-joint friction (b_i, cf_i): b q̇ + cf atan(100 q̇) on joint i
        (DFKI's double-pendulum law), besides the global f_d, f_s (default: none).

    Returns
    -------
    Run
        The trajectory (``run.traj``: t (N,), q, qd (N, m), u (N, n), diag, state) and settings.
    """
    ctrl_model, sc, controller, settings, real_options, plan, plant = _prepare(
        name, model, controller, switching, plant, rate, substeps, duration, track_options,
        realism)
    entry = ctrl_model.controllers[controller]
    if reference is not None or q0 is not None or qd0 is not None:
        sc = with_start(sc, ctrl_model.m, entry.tracked, reference=reference, q0=q0, qd0=qd0)
    scale = dict(plant_scale or {})
    nominal = dict(zip(ctrl_model.param_names, ctrl_model.params.tolist(), strict=True))
    for key, factor in scale.items():
        if key not in nominal:
            raise ValueError(f"plant_scale: unknown parameter {key!r} (known: "
                             f"{', '.join(ctrl_model.param_names)})")
        scale[key] = number(f"plant_scale: factor of {key!r}", factor, error=ValueError)
    if plant_params is not None:
        if scale:
            raise ValueError("give plant_scale or plant_params, not both")
        plant_params = ctrl_model.checked_params(plant_params, "plant_params")
    else:
        scaled = dict(nominal, **{k: nominal[k] * f for k, f in scale.items()})
        plant_params = ctrl_model.checked_params(list(scaled.values()),
                                                 "plant_scale (scaled value)")
    overrides = dict(gains or {})
    overrides.update({k: v for k, v in (("width", width), ("delta_dot_mode", delta_dot_mode))
                      if v is not None})
    gains, named = scenario_gains(ctrl_model, controller, sc, overrides)
    n = ctrl_model.n
    c0 = start_state(entry, sc)
    ref_idx = list(entry.tracked)
    real = make_realism(ctrl_model, **real_options)
    traj = simulate_loop(ctrl_model, controller, plant, q0=sc.q0, qd0=sc.qd0,
                         c0=c0 if plan is None else post_failure_state(sc, c0, n),
                         ref_idx=ref_idx, ref=sc.ref_table, tau=sc.tau,
                         gains=gains, plant_params=plant_params, record_every=record_every,
                         realism=real, failure=plan, ref_samples=sc.samples,
                         joint_friction=joint_friction, **settings)
    settings.update(controller=controller, plant=plant, gains=named, plant_scale=scale,
                    realism=dict(realism or {}),
                    joint_friction=None if joint_friction is None
                    else np.asarray(joint_friction, float).tolist(),
                    initial_state={"q": list(sc.q0), "qd": list(sc.qd0),
                                   ("h1_hat" if sc.free else "z"): c0[: (1 if sc.free else n)]
                                   .tolist()}, integrator="RK4, zero-order hold")
    if reference is not None:
        settings["reference"] = "samples" if isinstance(reference, np.ndarray) else str(reference)
    return Run(sc, controller, plant, settings, traj, ctrl_model)


def simulate_batch(name: str, *, plant_params=None, q0=None, runs: int | None = None,
                   model: Model | str = "arm3", controller: str | None = None,
                   switching: str | None = None, plant: str | None = None,
                   rate: float | None = None,
                   substeps: int | None = None, duration: float | None = None,
                   threads: int | None = None, track_options: dict | None = None,
                   realism: dict | None = None, seeds=None, gains: dict | None = None,
                   joint_friction=None,
                   settle_tol: float | None = None):
    """Many runs of scenario ``name`` in one compiled call, parallel over cores: per-run
    metrics (:class:`ftsm_fast.sim.simulate.BatchResult`), no trajectories.

    Parameters
    ----------
    name, model, controller, switching, plant, rate, substeps, duration, track_options
        As :func:`run_scenario`.
    plant_params : array, shape (R, P), optional
        The plant's parameters of each run (flattened order ``Model.param_names``); each row
        is validated as a parameter vector. Default: the model's, for every run.
    q0 : array, shape (R, m), optional
        Initial joint positions of each run (default: the scenario's); runs start at rest.
    runs : int, optional
        R when neither array gives it.
    threads : int, optional
        Numba threads for this call (default: all cores).
    realism : dict, optional
        As :func:`run_scenario` (its ``seed`` is replaced by ``seeds``).
    seeds : array of int, shape (R,), optional
        Noise seed of each run (default 0…R−1).
    gains : dict, optional
        Gain overrides by name (validated against the controller's ranges).
    settle_tol : float, optional
        Tolerance of the settling time, rad (default :data:`ftsm_fast.sim.simulate.SETTLE_TOL`).
    joint_friction : array, shape (m, 2), optional
        Every plant's per-joint friction (b_i, cf_i), as :func:`run_scenario`.
    """
    ctrl_model, sc, controller, settings, real_options, plan, plant = _prepare(
        name, model, controller, switching, plant, rate, substeps, duration, track_options,
        realism)
    real_options.pop("seed", None)  # each run's own: ``seeds``
    sizes = [len(a) for a in (plant_params, q0) if a is not None] + ([runs] if runs else [])
    if not sizes or len(set(sizes)) != 1 or sizes[0] < 1:
        raise ValueError(f"the number of runs must be given once and be >= 1 (plant_params,"
                         f" q0 and runs give {sizes})")
    count = sizes[0]
    if plant_params is None:
        plant_params = np.tile(ctrl_model.params, (count, 1))
    rows = np.atleast_2d(np.asarray(plant_params, dtype=float))
    if rows.shape != (count, len(ctrl_model.param_names)):
        raise ValueError(f"plant_params must have shape ({count},"
                         f" {len(ctrl_model.param_names)}), got {rows.shape}")
    # every value validated, naming the run and the parameter
    plant_params = np.array([ctrl_model.checked_params(row, f"plant_params[{r}]")
                             for r, row in enumerate(rows)])
    q0 = np.tile(sc.q0, (count, 1)) if q0 is None else np.asarray(q0, float)
    gain_values, _ = scenario_gains(ctrl_model, controller, sc, gains)
    entry = ctrl_model.controllers[controller]
    ref_idx = list(entry.tracked)
    real = make_realism(ctrl_model, **real_options)
    c0 = start_state(entry, sc)
    return simulate_runs(ctrl_model, controller, plant, q0=q0, qd0=np.zeros_like(q0),
                         c0=c0 if plan is None else post_failure_state(sc, c0, ctrl_model.n),
                         ref_idx=ref_idx, ref=sc.ref_table, tau=sc.tau, gains=gain_values,
                         plant_params=plant_params, threads=threads, realism=real,
                         joint_friction=joint_friction,
                         seeds=seeds, settle_tol=SETTLE_TOL if settle_tol is None else settle_tol,
                         failure=plan, **settings)
