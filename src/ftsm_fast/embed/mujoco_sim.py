"""Our generated step as the controller of a MuJoCo simulation of the same arm.

The MJCF comes from the same parameters (``mjcf.mujoco_xml``); the controller runs between
``mj_step`` calls at its sample rate with zero-order hold; MuJoCo integrates with RK4 at the same
step. A braked joint is locked for real (a rigid body rotation: MuJoCo computes the brake's
reaction), so scenario A's counterpart in our simulator is the ``locked`` plant. Viscous friction
f_d is MuJoCo joint damping; f_s sgn(q̇) and the load τ1 are applied forces held over each step
(ours are evaluated at the RK4 stages, the one modelling difference). MuJoCo cannot represent the
gyroscopic coupling of geared rotors (k_r ≠ 1): building such a model is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftsm_fast.core.loader import Model, as_model, load_model
from ftsm_fast.core.scenarios import Scenario, run_settings, sample_count
from ftsm_fast.embed.mjcf import Plugin, chain_mujoco_xml, mujoco_holdable, mujoco_xml
from ftsm_fast.sim.closed_loop import load, reference
from ftsm_fast.sim.experiments import Run, scenario_for, scenario_gains
from ftsm_fast.sim.simulate import SimulationError, fault_meaning


@dataclass
class MujocoRun:
    """Samples of a MuJoCo run (same layout as :class:`ftsm_fast.sim.simulate.Trajectory`)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray
    mass_matrix_error: float  # max relative |M_mujoco − B_ours| over the run's samples
    xml: str
    controller: str


def run_mujoco(name: str, *, controller: str | None = None, duration: float = 10.0,
               rate: float | None = None, model: Model | str = "arm3",
               track_options: dict | None = None, substeps: int = 1) -> MujocoRun:
    """Run scenario ``name`` of ``model`` (a Model, built-in name or model folder) in MuJoCo with
    our step kernel as the controller. The MJCF comes from the model's own description: the planar
    parameters (arm3) or a chain's geometry in the manifest and its parameter vector. MuJoCo
    takes ``substeps`` steps of 1/(rate·substeps) per control sample, the command held."""
    import mujoco

    model = as_model(model)
    sc = scenario_for(model, name, track_options)
    controller = controller or default_controller(sc)
    settings = run_settings(rate, substeps, duration)
    _, named = scenario_gains(model, controller, sc)
    rate = settings["rate"]
    dt = 1.0 / rate
    h = dt / settings["substeps"]
    p = dict(zip(model.param_names, model.params, strict=True))
    xml, locked = robot_mjcf(model, sc, h)
    mj = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(mj)
    joints = [j for j in range(model.m) if j not in locked]  # MuJoCo dof k ↔ joint joints[k]
    data.qpos[:] = [sc.q0[j] for j in joints]
    data.qvel[:] = 0.0
    # the controller object: its z(0), e(0) and the generated C step (the lumped twin)
    ctrl = model.controller(controller, gains=named, dt=dt,
                            delta0=1.0 if sc.free else sc.delta0)  # (law 58 has no observer)
    ref_idx = ctrl.tracked
    table, tau = sc.ref_table, np.array(sc.tau, dtype=float)
    ctrl.reset(sc.q0, sc.qd0, q_ref0=sc.reference(0.0)[0], h1_0=sc.h1_0)
    qr, qdr, qddr = np.zeros(len(ref_idx)), np.zeros(len(ref_idx)), np.zeros(len(ref_idx))
    n = model.n
    steps = sample_count(duration, rate)
    rec = dict(t=np.zeros(steps), q=np.zeros((steps, model.m)), qd=np.zeros((steps, model.m)),
               q_ref=np.zeros((steps, len(ref_idx))), u=np.zeros((steps, n)))
    q, qd = np.array(sc.q0, dtype=float), np.zeros(model.m)
    B = np.zeros((mj.nv, mj.nv))
    mass_err = 0.0
    for k in range(steps):
        t = k * dt
        q[joints], qd[joints] = data.qpos, data.qvel
        reference(t, table, qr, qdr, qddr)
        u = ctrl(q, qd, t, qr, qdr, qddr)
        if ctrl.fault:
            raise SimulationError(f"controller fault {ctrl.fault}"
                                  f" ({fault_meaning(model, ctrl.fault)}) at t = {t:g} s in MuJoCo")
        rec["t"][k], rec["q"][k], rec["qd"][k], rec["q_ref"][k], rec["u"][k] = t, q, qd, qr, u
        data.ctrl[:] = u
        if k % 100 == 0:  # MuJoCo's inertia against ours on the joints MuJoCo has
            mujoco.mj_forward(mj, data)
            mujoco.mj_fullM(mj, data, B)
            ours = model.mass_matrix(q)[np.ix_(joints, joints)]
            mass_err = max(mass_err, float(np.max(np.abs(B - ours)) / np.max(np.abs(ours))))
        for i in range(settings["substeps"]):
            plant_forces(data, p["f_s"], tau, t + i * h)
            mujoco.mj_step(mj, data)
    return MujocoRun(**rec, mass_matrix_error=mass_err, xml=xml, controller=controller)


def plant_forces(data, f_s: float, tau: np.ndarray, t: float) -> None:
    """The plant's forces MuJoCo does not model, as applied forces held over one ``mj_step``
    from ``t``: Coulomb friction f_s sgn(q̇) and the load τ1(t) (``tau`` (3,), eq. of
    :func:`ftsm_fast.sim.closed_loop.load`) on every joint MuJoCo has."""
    data.qfrc_applied[:] = -(f_s * np.sign(data.qvel) + load(tau, t))


def default_controller(sc: Scenario) -> str:
    """The law a MuJoCo run of ``sc`` uses unless told: law 58 without a brake, law 44 on the
    physically locked joint with one."""
    return "step_free" if sc.free else "step_locked"


def locked_joints(model: Model, sc: Scenario) -> dict[int, float]:
    """The joints MuJoCo holds locked in scenario ``sc`` (0-based joint → position): a braked
    scenario's passive joints at q(0); none without a brake."""
    return {} if sc.free else {j: sc.q0[j] for j in model.passive}


def robot_mjcf(model: Model, sc: Scenario, dt: float,
                  plugin: Plugin | None = None) -> tuple[str, dict[int, float]]:
    """The MJCF of ``model`` for scenario ``sc`` at time step ``dt`` (a braked scenario's passive
    joints locked at q(0)), and those locked joints (0-based joint → position). ``plugin``: the
    actuators are that MuJoCo plugin's, not motors."""
    p = dict(zip(model.param_names, model.params, strict=True))
    locked = locked_joints(model, sc)
    if model.manifest["family"] == "chain":
        xml = chain_mujoco_xml(model.manifest, model.params, name=f"{model.name}_{sc.name}",
                               timestep=dt, locked=locked, damping=p["f_d"], plugin=plugin)
    else:
        xml = mujoco_xml(model.m, model.param_names, model.params, name=f"{model.name}_{sc.name}",
                         timestep=dt, locked=locked, damping=p["f_d"],
                         actuated=tuple(model.active), plugin=plugin)
    return xml, locked


def compare(name: str, duration: float, controller: str | None = None,
            model: Model | str = "arm3", track_options: dict | None = None) -> dict:
    """MuJoCo against our simulator (``locked`` plant for a braked scenario, ``free`` without a
    brake), same controller."""
    from ftsm_fast.sim.experiments import run_scenario

    model, changes, B_change = holdable_model(as_model(model))
    mj = run_mujoco(name, controller=controller, duration=duration, model=model,
                    track_options=track_options)
    free = scenario_for(model, name, track_options).free
    ours: Run = run_scenario(name, controller=mj.controller, duration=duration, model=model,
                             plant="free" if free else "locked", track_options=track_options)
    idx = ours.ref_idx
    e_mj = mj.q[:, idx] - mj.q_ref
    e_ours = ours.traj.q[:, idx] - ours.traj.q_ref
    late = mj.t >= duration / 2
    return {
        "scenario": name, "controller": mj.controller, "duration_s": duration,
        "max_abs_q_difference": float(np.max(np.abs(mj.q - ours.traj.q))),
        "rms_error_mujoco": np.sqrt((e_mj[late] ** 2).mean(axis=0)).tolist(),
        "rms_error_ours": np.sqrt((e_ours[late] ** 2).mean(axis=0)).tolist(),
        "mass_matrix_max_rel_error": mj.mass_matrix_error,
        "mujoco_inertia_changes": changes,
        "mujoco_inertia_B_relative_change": B_change,
        "run": mj,
        "ours": ours,
    }


def holdable_model(model: Model) -> tuple[Model, list[dict], float]:
    """``model``, or the same model with parameters MuJoCo can hold
    (:func:`ftsm_fast.embed.mjcf.mujoco_holdable`), what changed, and the largest relative
    change
    of B those changes make (over q = 0 and q = 0.3 + 0.1 i; 0 when every change is exact):
    both simulators of :func:`compare` then run that same arm."""
    if model.manifest["family"] != "chain":
        return model, [], 0.0
    values, changes = mujoco_holdable(model.manifest, model.params)
    if not changes:
        return model, [], 0.0
    held = load_model(model.folder, model.backend,
                      dict(zip(model.param_names, values.tolist(), strict=True)))
    change = 0.0
    if not all(c["exact"] for c in changes):
        for q in (np.zeros(model.m), 0.3 + 0.1 * np.arange(model.m)):
            B, B_held = model.mass_matrix(q), held.mass_matrix(q)
            change = max(change, float(np.abs(B_held - B).max() / np.abs(B).max()))
    return held, changes, change
