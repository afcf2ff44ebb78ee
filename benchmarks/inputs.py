"""Realistic step inputs: a recorded closed-loop run of scenario A1 (law 44 at 10 kHz)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftsm_fast.sim.experiments import run_scenario, scenario_gains

ORDER = ("t", "q", "qd", "state", "q_ref", "qd_ref", "qdd_ref", "e0", "gains", "lumped", "dt")
#: The raw step's inputs: ``params`` where its lumped twin reads ``lumped``.
ORDER_RAW = tuple("params" if name == "lumped" else name for name in ORDER)


@dataclass
class Inputs:
    """K samples of measured state and reference; constants; the first observer state."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    e0: np.ndarray
    gains: np.ndarray
    params: np.ndarray
    lumped: np.ndarray
    dt: float
    state0: np.ndarray
    gain_names: tuple[str, ...]

    @property
    def K(self) -> int:
        return len(self.t)

    def sample(self, k: int, state: np.ndarray, raw: bool = False) -> dict:
        """Named inputs of sample k (cycling) with the fed-back observer state ``state``, in
        :data:`ORDER` (the lumped twin's) or, ``raw``, :data:`ORDER_RAW` (the raw step's)."""
        k %= self.K
        values = dict(t=float(self.t[k]), q=self.q[k], qd=self.qd[k], state=state,
                      q_ref=self.q_ref[k], qd_ref=self.qd_ref[k], qdd_ref=self.qdd_ref[k],
                      e0=self.e0, gains=self.gains, params=self.params, lumped=self.lumped,
                      dt=self.dt)
        return {name: values[name] for name in (ORDER_RAW if raw else ORDER)}

    def rows(self, obs_rows: np.ndarray, raw: bool = False) -> np.ndarray:
        """Flat inputs per sample in kernel order (for the C loop)."""
        return np.array([np.concatenate([np.atleast_1d(np.asarray(v, float)) for v in
                                         self.sample(k, obs_rows[k], raw).values()])
                         for k in range(self.K)])


def recorded_inputs(duration: float = 1.0) -> Inputs:
    """Samples of A1 after t = 0: the observer converging, then sliding (both regimes)."""
    run = run_scenario("A1", duration=duration)
    tr, sc, model = run.traj, run.scenario, run.model
    q_ref, qd_ref, qdd_ref = sc.reference(tr.t)
    gains, _ = scenario_gains(model, run.controller, sc)
    return Inputs(
        t=tr.t.copy(), q=tr.q.copy(), qd=tr.qd.copy(), q_ref=q_ref, qd_ref=qd_ref,
        qdd_ref=qdd_ref, e0=np.array(sc.q0)[list(model.active)] - sc.reference(0.0)[0],
        gains=gains, params=model.params.copy(), lumped=model.lumped.copy(),
        dt=1.0 / run.settings["rate"],
        state0=tr.state[0].copy(), gain_names=model.controllers["step"].gain_vector)
