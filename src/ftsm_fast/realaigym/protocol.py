"""The RealAIGym simulation-robustness leaderboard (v2) as data: its nominal plant, its six
criteria with their sweeps, the cases they expand to, the draws of its random ones and its
success check. Facts carried over from DFKI's ``benchmark_controller.py``, ``sim_parameters.py``
and ``double_pendulum.analysis.benchmark`` / ``simulation.simulation`` (BSD-3; DFKI's code is
the reference of what "the same" means, :mod:`ftsm_fast.realaigym.engine` the loop).

Where DFKI's code differs from what its parameters suggest, the protocol follows the code:

* the benchmark's plant is built without a gear ratio, so it is always DoublePendulumPlant's
  default, gr = 6 (:data:`PLANT_GEAR_RATIO`), whatever the parameter file says;
* its actuation matrix zeroes the torque of a joint whose limit is 0, so a perturbation of the
  passive joint has no effect (half of every perturbation profile is void);
* the simulator's clock accumulates t += dt, so the number of steps (``while t < t_final``)
  and the perturbation sample of a step (``int(t / dt)``) follow that float sum, and a delay of
  d seconds lags ``int(d / dt)`` steps, truncated (the sweep's 0.002 i s lag exactly i);
* the success check looks at the final state only, angles wrapped (q1 mod 2π, q2 into
  [−π, π)), within ε = (0.35, 0.35, 1.0, 1.0) of the goal (π, 0, 0, 0) (strictly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftsm_fast.describe.double_pendulum import DoublePendulum, check_robot, read_parameters

#: DFKI's parameter set of the leaderboard's plant (design C.1, model 1.0; vendored).
NOMINAL_FILE = Path(__file__).resolve().parents[1] / "robots" / "dfki" / "model_1.0.yml"
#: The leaderboard's torque limit on the actuated joint (N m).
TORQUE_LIMIT = 6.0
#: The gear ratio of the benchmark's plant (module docstring).
PLANT_GEAR_RATIO = 6.0
DT = 0.002
T_FINAL = 10.0
X0 = (0.0, 0.0, 0.0, 0.0)
GOAL = (math.pi, 0.0, 0.0, 0.0)
EPSILON = (0.35, 0.35, 1.0, 1.0)
#: Points per sweep and repetitions per point of the noise criteria.
N_VAR, REPETITIONS = 21, 10
#: The model parameters varied one at a time, in the leaderboard's order.
MODEL_PARAMETERS = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2")
#: Random Gaussian torque perturbations: profiles, pulses per joint, their least spacing (s),
#: width σ range (s) and amplitude range (N m).
PERTURBATION = {"repetitions": 50, "per_joint": 3, "min_t_dist": 1.0,
                "sigma_minmax": (0.05, 0.1), "amp_minmax": (0.5, 5.0)}
#: The six criteria in the leaderboard's order (scores.yml keys), and the quick check.
CRITERIA = ("model", "measurement_noise", "u_noise", "u_responsiveness", "delay",
            "perturbation")
NOMINAL = "nominal"
#: Criteria whose cases draw random numbers (scored with Wilson intervals).
RANDOM = ("measurement_noise", "u_noise", "perturbation")
#: Standard normals per step in DFKI's order: measurement (4), torque (2), process noise (4).
DRAWS_PER_STEP = 10


def leaderboard_plant(robot: str, nominal: DoublePendulum | None = None) -> DoublePendulum:
    """The leaderboard's nominal plant of ``robot`` (``sim_parameters.py``): ``nominal``
    (default: model 1.0) with motor inertia, damping and Coulomb friction zeroed and the torque
    limit :data:`TORQUE_LIMIT` on the actuated joint only."""
    passive = check_robot(robot)
    base = read_parameters(NOMINAL_FILE) if nominal is None else nominal
    tl = tuple(0.0 if i == passive else TORQUE_LIMIT for i in range(2))
    return base.replace(Ir=0.0, b=(0.0, 0.0), cf=(0.0, 0.0), tl=tl)


def _relative(x0: float) -> np.ndarray:
    """DFKI's ``get_par_list(x0, 0.75, 1.25, 21)``: 75 % … 125 % of x0 (0 … 125 % if x0 = 0,
    that is 21 zeros)."""
    low = 0.75 if x0 != 0 else 0.0
    return np.linspace(low, 1.25, N_VAR) * x0


def sweeps(plant: DoublePendulum) -> dict[str, np.ndarray]:
    """Every criterion's swept values (``benchmark_controller.py``), model parameters as
    ``model.<name>``."""
    out = {
        "model.Ir": np.linspace(0.0, 1e-4, N_VAR),
        "model.m1r1": _relative(plant.m[0] * plant.r[0]),
        "model.I1": _relative(plant.I[0]),
        "model.b1": np.linspace(-0.1, 0.1, N_VAR),
        "model.cf1": np.linspace(-0.2, 0.2, N_VAR),
        "model.m2r2": _relative(plant.m[1] * plant.r[1]),
        "model.m2": _relative(plant.m[1]),
        "model.I2": _relative(plant.I[1]),
        "model.b2": np.linspace(-0.1, 0.1, N_VAR),
        "model.cf2": np.linspace(-0.2, 0.2, N_VAR),
        "measurement_noise": np.linspace(0.0, 0.5, N_VAR),
        "u_noise": np.linspace(0.0, 1.1, N_VAR),
        "u_responsiveness": np.linspace(0.1, 2.0, N_VAR),
        "delay": np.linspace(0.0, 0.04, N_VAR),
    }
    return out


def varied(plant: DoublePendulum, parameter: str, value: float) -> DoublePendulum:
    """``plant`` with one model parameter at ``value`` as the benchmarker sets it: m1r1 and
    m2r2 move the centre of mass (r_i = value / m_i, I_i kept), m2 the mass alone."""
    m, r, b, cf, inertia = list(plant.m), list(plant.r), list(plant.b), list(plant.cf), \
        list(plant.I)
    if parameter == "Ir":
        return plant.replace(Ir=float(value))
    i = int(parameter[-1]) - 1
    stem = parameter[:-1]
    if stem in ("m1r", "m2r"):
        r[i] = float(value) / m[i]
    elif stem == "m":
        m[i] = float(value)
    elif stem == "I":
        inertia[i] = float(value)
    elif stem == "b":
        b[i] = float(value)
    elif stem == "cf":
        cf[i] = float(value)
    else:
        raise ValueError(f"unknown model parameter {parameter!r} (known:"
                         f" {', '.join(MODEL_PARAMETERS)})")
    return plant.replace(m=tuple(m), r=tuple(r), b=tuple(b), cf=tuple(cf), I=tuple(inertia))


@dataclass(frozen=True)
class Case:
    """One simulation of the protocol: its criterion, the sweep point (``parameter`` for the
    model criterion) and value, the repetition, and the seed of its draws (every case has one;
    only the random criteria use it)."""

    criterion: str
    parameter: str
    index: int
    value: float
    repetition: int
    seed: int

    @property
    def case_id(self) -> str:
        """``criterion[.parameter]/index/repetition``: unique within a benchmark."""
        head = f"{self.criterion}.{self.parameter}" if self.parameter else self.criterion
        return f"{head}/{self.index}/{self.repetition}"


def case_seed(base_seed: int, ordinal: int) -> int:
    """The seed of the case at ``ordinal`` of a benchmark seeded ``base_seed`` (SeedSequence:
    independent streams; a 32-bit value, what NumPy's legacy seeding takes)."""
    return int(np.random.SeedSequence([base_seed, ordinal]).generate_state(1)[0])


def cases(plant: DoublePendulum, criteria: tuple[str, ...] = CRITERIA,
          base_seed: int = 0) -> list[Case]:
    """Every case of ``criteria`` (:data:`CRITERIA`, :data:`NOMINAL`) in the leaderboard's
    order: 210 model, 210 measurement noise, 210 torque noise, 21 torque response, 21 delay,
    50 perturbation cases. Seeds follow the case's place in the full protocol, so a subset of
    criteria draws what the full run draws."""
    sw = sweeps(plant)
    out: list[tuple[int, Case]] = []
    ordinal = 0

    def add(criterion: str, parameter: str, index: int, value: float, rep: int) -> None:
        nonlocal ordinal
        if criterion in criteria:
            out.append((ordinal, Case(criterion, parameter, index, float(value), rep,
                                      case_seed(base_seed, ordinal))))
        ordinal += 1

    add(NOMINAL, "", 0, 0.0, 0)
    for p in MODEL_PARAMETERS:
        for i, v in enumerate(sw[f"model.{p}"]):
            add("model", p, i, v, 0)
    for criterion in ("measurement_noise", "u_noise"):
        for i, v in enumerate(sw[criterion]):
            for rep in range(REPETITIONS):
                add(criterion, "", i, v, rep)
    for criterion in ("u_responsiveness", "delay"):
        for i, v in enumerate(sw[criterion]):
            add(criterion, "", i, v, 0)
    for rep in range(PERTURBATION["repetitions"]):
        add("perturbation", "", 0, 0.0, rep)
    return [c for _, c in out]


def clock(t_final: float = T_FINAL, dt: float = DT) -> np.ndarray:
    """The simulator's times t_0 = 0, t_(k+1) = t_k + dt while t_k < t_final (the float sum,
    as DFKI's loop accumulates it); N steps give N + 1 times."""
    times = [0.0]
    t = 0.0
    while t < t_final:
        t += dt
        times.append(t)
    return np.array(times)


def delay_steps(delay: float, dt: float = DT) -> int:
    """The steps a measurement lags for a delay of ``delay`` s (``int(delay / dt)``)."""
    return int(delay / dt)


def perturbation_profile(rng: np.random.RandomState, t_final: float = T_FINAL,
                         dt: float = DT) -> tuple[np.ndarray, dict]:
    """A random Gaussian torque perturbation (the leaderboard's v2 definition): 2 × 3 pulses
    a_j exp(−(t − μ_j)² / (2 σ_j²)) on the grid t = 0, dt, … < t_final; the pulse centres
    ascend with gaps of ``min_t_dist`` plus a uniform share of the spare time, then are dealt to
    the joints at random; σ uniform in ``sigma_minmax``, |a| uniform in ``amp_minmax`` with a
    random sign. Draws from ``rng`` in the order DFKI's generator does (centres, shuffle, σ,
    amplitudes), so a seed gives DFKI's profile too.

    Returns the profile, shape (2, len(grid)), and the pulses' ``mu``, ``sigma``, ``amplitude``
    (each 2 × 3).
    """
    per, gap = PERTURBATION["per_joint"], PERTURBATION["min_t_dist"]
    n = 2 * per
    spare = (t_final - (n + 1) * gap) / n
    centres: list[float] = []
    for _ in range(n):
        centres.append((centres[-1] if centres else 0.0) + gap + rng.rand() * spare)
    rng.shuffle(centres)
    mu = np.reshape(centres, (2, per))
    lo, hi = PERTURBATION["sigma_minmax"]
    sigma = lo + rng.rand(2, per) * (hi - lo)
    a_lo, a_hi = PERTURBATION["amp_minmax"]
    amplitude = rng.uniform(-(a_hi - a_lo), a_hi - a_lo, size=(2, per))
    amplitude += a_lo * np.sign(amplitude)
    grid = np.arange(0, t_final, dt)
    profile = np.zeros((2, grid.size))
    for j in range(2):
        profile[j] = np.sum([amplitude[j, i] * np.exp(-np.power(grid - mu[j, i], 2.0)
                                                      / (2 * sigma[j, i] ** 2.0))
                             for i in range(per)], axis=0)
    return profile, {"mu": mu, "sigma": sigma, "amplitude": amplitude}


def disturbance_per_step(profile: np.ndarray, times: np.ndarray, dt: float = DT) -> np.ndarray:
    """The perturbation torque added at each step k (shape (N, 2)): the profile's sample
    ``int(t_k / dt)`` while that is inside it, else 0."""
    index = (times[:-1] / dt).astype(np.int64)  # int(t / dt): both truncate the same quotient
    out = np.zeros((times.size - 1, 2))
    inside = index < profile.shape[1]
    out[inside] = profile[:, index[inside]].T
    return out


def wrap_top(x: np.ndarray) -> np.ndarray:
    """DFKI's ``wrap_angles_top``: q1 into [0, 2π), q2 into [−π, π), velocities kept
    (``x`` (4,) or rows of states (N, 4))."""
    y = np.array(x, dtype=float, copy=True)
    y[..., 0] = y[..., 0] % (2 * np.pi)
    y[..., 1] = (y[..., 1] + np.pi) % (2 * np.pi) - np.pi
    return y


def inside(states: np.ndarray) -> np.ndarray:
    """Per state (``states`` (4,) or (N, 4), DFKI's x): within ε of the goal, wrapped, strictly
    (the leaderboard's check)."""
    return np.all(np.abs(wrap_top(states) - np.array(GOAL)) < np.array(EPSILON), axis=-1)


def success(x_final: np.ndarray) -> bool:
    """The leaderboard's success check of a final state (DFKI's x, shape (4,))."""
    return bool(inside(np.asarray(x_final, dtype=float)))


def swingup_time(times: np.ndarray, states: np.ndarray) -> float:
    """The first time from which every later state passes the check (NaN if the final one
    does not): how long the swing-up took."""
    ok = inside(states)
    if not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    return float(times[bad[-1] + 1]) if bad.size else float(times[0])


def robot_file(robot: str) -> str:
    """The text of the embedded description ``robots/<robot>.toml``: the leaderboard's plant
    (:func:`leaderboard_plant`) as a planar arm, written by the one TOML writer (a test checks
    the committed file against it)."""
    from ftsm_fast.describe.toml_writer import robot_toml

    plant = leaderboard_plant(robot)
    return robot_toml(plant.description(robot), (
        f"DFKI's double pendulum run as a {robot} on RealAIGym's robustness leaderboard (v2):",
        "design C.1, model 1.0 (robots/dfki/model_1.0.yml, BSD-3), with the leaderboard's motor",
        "inertia 0 (sim_parameters.py), as a planar arm (ftsm_fast.describe.double_pendulum).",
        "Written by ftsm_fast.realaigym.protocol.robot_file; friction is the protocol plant's.",
    ))
