"""Set-up of a run of the paper's scenarios: ``run_scenario`` simulates one scenario with any
controller, plant and switching function (what is measured on it: :mod:`ftsm_fast.metrics`; the
whole Section IV set: :mod:`ftsm_fast.reproduce`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftsm_fast.gains import GainError, gain_vector, named_gains
from ftsm_fast.loader import Model, load_model
from ftsm_fast.scenarios import (
    SCENARIOS,
    SWITCHING,
    Scenario,
    fits,
    initial_state,
    run_settings,
    track,
    unknown_scenario,
)
from ftsm_fast.sim import Trajectory, simulate_loop, simulate_runs
from ftsm_fast.spec import validate_params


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


def scenario_gains(model: Model, controller: str, sc: Scenario,
                   overrides: dict | None = None) -> tuple[np.ndarray, dict]:
    """(gain vector, gains by name) of ``controller`` on scenario ``sc``: the registry's
    defaults, then the scenario's overrides, then ``overrides`` (None entries ignored)."""
    entry = model.controllers.get(controller)
    if entry is None:
        raise ValueError(f"unknown controller {controller!r} (known: "
                         f"{', '.join(model.controllers)})")
    if (entry["assumes"] == "free") != sc.free:
        fits = [k for k, v in model.controllers.items() if (v["assumes"] == "free") == sc.free]
        raise ValueError(f"controller {controller!r} ({entry['doc']}) does not apply to scenario"
                         f" {sc.name} ({sc.title}); controllers for it: {', '.join(fits)}")
    values = dict(sc.gains)
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    known = {g["name"] for g in entry["gains"]}
    extra = sorted(set(values) - known - set(sc.gains))
    if extra:
        raise GainError(f"gains {extra} do not apply to controller {controller!r} (its gains:"
                        f" {', '.join(sorted(known))})")
    values = {k: v for k, v in values.items() if k in known}
    return gain_vector(model, controller, values), named_gains(model, controller, values)


def run_scenario(name: str, *, controller: str | None = None, switching: str = "sign",
                 plant: str | None = None, rate: float | None = None,
                 substeps: int | None = None, duration: float | None = None,
                 width: float | None = None, delta_dot_mode: float | None = None,
                 plant_scale: dict[str, float] | None = None, model: str = "arm3",
                 track_options: dict | None = None, record_every: int = 1) -> Run:
    """Simulate scenario ``name`` of the paper's Section IV.

    Parameters
    ----------
    name : str
        ``"A1"``, ``"A2"`` (braked, law 44) or ``"B"`` (no brake, law 58) — written for arm3 —
        or ``"track"`` for any model (:func:`ftsm_fast.scenarios.track`).
    controller : str, optional
        A step kernel of the model's registry (default: law 44's ``step`` family chosen by
        ``switching`` for A, ``step_free`` for B); it must apply to the scenario.
    switching : str
        ``"sign"`` (the paper), ``"sat"``, ``"tanh"`` or ``"implicit"``.
    plant : str, optional
        ``"paper"``, ``"locked"`` or ``"free"`` (default: the scenario's).
    rate, substeps, duration : optional
        Controller rate (Hz), RK4 steps per sample, seconds (defaults: 10 kHz, 1, 10 s;
        validated by :func:`ftsm_fast.scenarios.run_settings`).
    width, delta_dot_mode : float, optional
        Gain overrides (sat/tanh width; δ̇ mode 0 or 1), refused where the controller lacks them.
    plant_scale : dict, optional
        Plant parameter → factor by flattened name; the controller keeps the nominal values.
    model : str or path
        A built-in model or a model folder.
    track_options : dict, optional
        ``amp``, ``omega``, ``home`` of the ``track`` scenario.
    record_every : int
        Record every ``record_every``-th control sample (default 1: all); the metrics then see
        the recorded samples only.

    Returns
    -------
    Run
        The trajectory (``run.traj``: t (N,), q, qd (N, m), u (N, n), diag, state) and settings.
    """
    if switching not in SWITCHING:
        raise ValueError(f"unknown switching {switching!r} (known: {', '.join(SWITCHING)})")
    ctrl_model = load_model(model)
    sc = scenario_for(ctrl_model, name, track_options)
    controller = controller or ("step_free" if sc.free else SWITCHING[switching])
    plant = plant or sc.plant
    settings = run_settings(rate, substeps, duration)
    scale = dict(plant_scale or {})
    nominal = dict(zip(ctrl_model.param_names, ctrl_model.params.tolist(), strict=True))
    for key, factor in scale.items():
        if key not in nominal:
            raise ValueError(f"plant_scale: unknown parameter {key!r} (known: "
                             f"{', '.join(ctrl_model.param_names)})")
        if isinstance(factor, bool) or not isinstance(factor, int | float) or \
                not math.isfinite(factor):
            raise ValueError(f"plant_scale: factor of {key!r} must be a finite number, got"
                             f" {factor!r}")
    plant_params = np.array(validate_params(
        ctrl_model.param_names, tuple(nominal.values()),
        {k: nominal[k] * f for k, f in scale.items()}, source="plant_scale (scaled value)",
        kinds=tuple(ctrl_model.manifest["param_kinds"])))
    gains, named = scenario_gains(ctrl_model, controller, sc, {"width": width,
                                                               "delta_dot_mode": delta_dot_mode})
    n = ctrl_model.n
    c0 = initial_state(sc, ctrl_model.active)
    ref_idx = list(range(ctrl_model.m)) if sc.free else list(ctrl_model.active)
    traj = simulate_loop(ctrl_model, controller, plant, q0=sc.q0, qd0=sc.qd0, c0=c0,
                         ref_idx=ref_idx, ref=sc.ref_table, tau=sc.tau,
                         gains=gains, plant_params=plant_params, record_every=record_every,
                         **settings)
    settings.update(controller=controller, plant=plant, gains=named, plant_scale=scale,
                    initial_state={"q": list(sc.q0), "qd": list(sc.qd0),
                                   ("h1_hat" if sc.free else "z"): c0[: (1 if sc.free else n)]
                                   .tolist()}, integrator="RK4, zero-order hold")
    return Run(sc, controller, plant, settings, traj, ctrl_model)


def simulate_batch(name: str, *, plant_params=None, q0=None, runs: int | None = None,
                   model: str = "arm3", controller: str | None = None,
                   switching: str = "sign", plant: str | None = None, rate: float | None = None,
                   substeps: int | None = None, duration: float | None = None,
                   threads: int | None = None, track_options: dict | None = None):
    """Many runs of scenario ``name`` in one compiled call, parallel over cores: per-run
    metrics (:class:`ftsm_fast.sim.BatchResult`), no trajectories.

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
    """
    if switching not in SWITCHING:
        raise ValueError(f"unknown switching {switching!r} (known: {', '.join(SWITCHING)})")
    ctrl_model = load_model(model)
    sc = scenario_for(ctrl_model, name, track_options)
    controller = controller or ("step_free" if sc.free else SWITCHING[switching])
    settings = run_settings(rate, substeps, duration)
    sizes = [len(a) for a in (plant_params, q0) if a is not None] + ([runs] if runs else [])
    if not sizes or len(set(sizes)) != 1 or sizes[0] < 1:
        raise ValueError(f"the number of runs must be given once and be >= 1 (plant_params,"
                         f" q0 and runs give {sizes})")
    count = sizes[0]
    if plant_params is None:
        plant_params = np.tile(ctrl_model.params, (count, 1))
    kinds = tuple(ctrl_model.manifest["param_kinds"])
    names = ctrl_model.param_names
    rows = np.atleast_2d(np.asarray(plant_params, dtype=float))
    if rows.shape != (count, len(names)):
        raise ValueError(f"plant_params must have shape ({count}, {len(names)}), got {rows.shape}")
    # every value validated (as overrides of the nominal vector), naming the run and parameter
    plant_params = np.array([validate_params(
        names, tuple(ctrl_model.params), dict(zip(names, row.tolist(), strict=True)),
        source=f"plant_params[{r}]", kinds=kinds) for r, row in enumerate(rows)])
    q0 = np.tile(sc.q0, (count, 1)) if q0 is None else np.asarray(q0, float)
    gains, _ = scenario_gains(ctrl_model, controller, sc)
    ref_idx = list(range(ctrl_model.m)) if sc.free else list(ctrl_model.active)
    return simulate_runs(ctrl_model, controller, plant or sc.plant, q0=q0,
                         qd0=np.zeros_like(q0), c0=initial_state(sc, ctrl_model.active),
                         ref_idx=ref_idx, ref=sc.ref_table, tau=sc.tau, gains=gains,
                         plant_params=plant_params, threads=threads, **settings)
