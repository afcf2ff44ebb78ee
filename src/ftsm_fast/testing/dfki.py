"""The peer of :mod:`ftsm_fast.realaigym`: one case of the protocol run in DFKI's own simulator
the way DFKI's ``benchmarker`` runs it (its plant, its ``Simulator``, its perturbation
generator), with NumPy's global generator seeded by the case's seed, which makes DFKI's draws
the ones our engine takes from the same seed. Needs DFKI's ``double_pendulum`` package."""

from __future__ import annotations

import numpy as np

from ftsm_fast.realaigym import protocol as P


def dfki_plant(p, gear_ratio: float | None = None):
    """DFKI's ``DoublePendulumPlant`` of parameter set ``p`` (a
    :class:`~ftsm_fast.describe.double_pendulum.DoublePendulum`); without ``gear_ratio``, its
    default, as DFKI's benchmarker builds it."""
    from double_pendulum.model.plant import DoublePendulumPlant

    extra = {} if gear_ratio is None else {"gear_ratio": gear_ratio}
    return DoublePendulumPlant(mass=list(p.m), length=list(p.l), com=list(p.r),
                               damping=list(p.b), gravity=p.g, coulomb_fric=list(p.cf),
                               inertia=list(p.I), motor_inertia=p.Ir,
                               torque_limit=list(p.tl), **extra)


def dfki_case(case: P.Case, nominal, controller) -> np.ndarray:
    """The states (N + 1, 4) of ``case`` on ``nominal`` (a
    :class:`~ftsm_fast.describe.double_pendulum.DoublePendulum`) with ``controller`` (a DFKI
    controller) in DFKI's simulator."""
    from double_pendulum.simulation.perturbations import get_random_gauss_perturbation_array
    from double_pendulum.simulation.simulation import Simulator

    p = P.varied(nominal, case.parameter, case.value) if case.criterion == "model" else nominal
    plant = dfki_plant(p)  # as the benchmarker builds it: DoublePendulumPlant's gear ratio
    sim = Simulator(plant=plant)
    controller.reset()
    controller.init()
    np.random.seed(case.seed)
    v = case.value
    if case.criterion == "perturbation":
        profile, *_ = get_random_gauss_perturbation_array(
            P.T_FINAL, P.DT, P.PERTURBATION["per_joint"], P.PERTURBATION["min_t_dist"],
            list(P.PERTURBATION["sigma_minmax"]), list(P.PERTURBATION["amp_minmax"]))
        sim.set_disturbances(profile)
    elif case.criterion == "measurement_noise":
        sim.set_measurement_parameters(meas_noise_sigmas=[0.0, 0.0, v, v])
    elif case.criterion == "u_noise":
        sim.set_motor_parameters(u_noise_sigmas=[v if tl != 0.0 else 0.0 for tl in p.tl])
    elif case.criterion == "u_responsiveness":
        sim.set_motor_parameters(u_responsiveness=v)
    elif case.criterion == "delay":
        sim.set_measurement_parameters(delay=v, delay_mode="posvel")
    _, states, _ = sim.simulate(t0=0.0, x0=list(P.X0), tf=P.T_FINAL, dt=P.DT,
                                controller=controller, integrator="runge_kutta")
    return np.asarray(states)
