"""Gymnasium environments of the pendubot and the acrobot on the protocol's engine:
:class:`DoublePendulumEnv` (a ``gymnasium.Env``) and :class:`DoublePendulumVectorEnv` (a
``gymnasium.vector.VectorEnv`` stepping every copy in one compiled call).

A step is the protocol's (:mod:`ftsm_fast.realaigym.engine`): the motor (torque response,
noise, clip, perturbation), RK4 over ``dt`` on the generated model with per-joint friction, then
the measurement of the new state (delay, noise), which is the observation. Options carry the
leaderboard's perturbations: ``meas_noise`` (σ on both velocities, rad/s), ``u_noise`` (σ on the
actuated torque, N m), ``response`` (k), ``delay`` (s), ``perturbation`` (a random Gaussian
torque profile per episode, the leaderboard's), and the plant's ``params``
(:class:`~ftsm_fast.describe.double_pendulum.DoublePendulum`, default: the leaderboard's).

Observation: DFKI's ``state_representation=2``, [(q1 mod 2π − π)/π, (q2 mod 2π − π)/π,
clip(q̇1)/v_max, clip(q̇2)/v_max]; action: the actuated joint's torque over its limit, in
[−1, 1]. Reward (``reward="dfki"``): the shape of DFKI's quadratic reward with its end-effector
height bonus, −((y − g)ᵀQ(y − g) + R u²) + 100 when the tip is above 0.4 m, Q = diag(10, 10,
0.4, 0.3), R = 1e-4, y the state with angles wrapped into (−π, π] about the goal (DFKI's
``DQN/environment.py``; its region-of-attraction bonus needs an LQR's S and ρ, left out); or
``reward=None`` for 0 (bring your own). An episode truncates after ``max_steps``; it
terminates when the state leaves |q̇| < 1e6 (non-finite).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from numba import njit

from ftsm_fast.core.numba_cache import ensure_cache_for
from ftsm_fast.realaigym import protocol as P
from ftsm_fast.realaigym.engine import Perturbations, advance, measure

ensure_cache_for(__file__)

#: Velocity scale of the observation (rad/s; DFKI's ``max_velocity``).
MAX_VELOCITY = 20.0
#: DFKI's reward weights and its height bonus (100 above 0.4 m).
REWARD_Q = (10.0, 10.0, 0.4, 0.3)
REWARD_R = 1e-4
BONUS, BONUS_HEIGHT = 100.0, 0.4


@njit(cache=True)
def _observe(xm, out):
    for i in range(2):
        out[i] = ((xm[i] % (2 * math.pi)) - math.pi) / math.pi
        out[2 + i] = min(max(xm[2 + i], -MAX_VELOCITY), MAX_VELOCITY) / MAX_VELOCITY


@njit(cache=True)
def _reward(x, u, lengths):
    r = 0.0
    goal = (math.pi, 0.0, 0.0, 0.0)
    for i in range(4):
        y = x[i]
        if i < 2:
            y = (y - goal[i] + math.pi) % (2 * math.pi) - math.pi + goal[i]
        d = y - goal[i]
        r += REWARD_Q[i] * d * d
    r += REWARD_R * (u[0] * u[0] + u[1] * u[1])
    tip = -lengths[0] * math.cos(x[0]) - lengths[1] * math.cos(x[0] + x[1])
    return -r + (BONUS if tip >= BONUS_HEIGHT else 0.0)


def _batch_stepper(forward_dynamics):
    """:func:`_batch_step` with the plant kernel frozen in (typing a first-class function at
    every call from Python costs µs a step; compiled once per process)."""
    @njit
    def step(plant, delay, meas_sigma, u_sigma, response, draws, disturbance, dt, k, actions,
             skip, actuated, limit, states, torques, obs, rewards, alive, lengths, with_reward,
             scratch):
        _batch_step(forward_dynamics, plant, delay, meas_sigma, u_sigma, response, draws,
                    disturbance, dt, k, actions, skip, actuated, limit, states, torques, obs,
                    rewards, alive, lengths, with_reward, scratch)
    return step


@njit(cache=True)
def _batch_step(forward_dynamics, plant, delay, meas_sigma, u_sigma, response, draws,
                disturbance, dt, k, actions, skip, actuated, limit, states, torques, obs,
                rewards, alive, lengths, with_reward, scratch):
    """One step of every copy but the ``skip`` ones: command from ``actions[e]``,
    advance, measure, observe."""
    u = np.zeros(2)
    xm = np.zeros(4)
    for e in range(k.shape[0]):
        if skip[e]:
            continue
        u[0] = 0.0
        u[1] = 0.0
        u[actuated] = min(max(actions[e], -1.0), 1.0) * limit
        pert = Perturbations(delay, meas_sigma, u_sigma, response, draws[e], disturbance[e])
        alive[e] = advance(k[e], u, ((forward_dynamics,),), plant, pert, dt, states[e],
                           torques[e], scratch)
        k[e] += 1
        measure(k[e], states[e], pert, xm)
        _observe(xm, obs[e])
        x = states[e, k[e]]
        rewards[e] = _reward(x, torques[e, k[e] - 1], lengths) if with_reward else 0.0


class _Batch:
    """The compiled state of ``n`` copies of one environment (arrays per copy)."""

    def __init__(self, n: int, robot: str, params, dt: float, max_steps: int, meas_noise: float,
                 u_noise: float, response: float, delay: float, perturbation: bool,
                 reward: str | None) -> None:
        from ftsm_fast.realaigym.benchmark import plant_setup
        from ftsm_fast.realaigym.controllers import model_of, plant_kernels

        self.robot, self.n, self.dt, self.max_steps = robot, n, float(dt), int(max_steps)
        self.params = P.leaderboard_plant(robot) if params is None else params
        model = model_of(robot)
        self.plant = plant_setup(model, self.params)
        (forward_dynamics,), = plant_kernels(model)
        self._step = _batch_stepper(forward_dynamics)
        self.actuated = 1 - P.check_robot(robot)
        self.limit = float(self.params.tl[self.actuated])
        self.meas_sigma = np.array([0.0, 0.0, meas_noise, meas_noise])
        self.u_sigma = np.array([u_noise if i == self.actuated else 0.0 for i in range(2)])
        self.response, self.delay = float(response), P.delay_steps(delay, dt)
        self.perturbation = bool(perturbation)
        if reward not in ("dfki", None):
            raise ValueError(f"reward must be 'dfki' or None, got {reward!r}")
        self.with_reward = reward == "dfki"
        self.lengths = np.array(self.params.l, float)
        self.states = np.zeros((n, max_steps + 1, 4))
        self.torques = np.zeros((n, max_steps, 2))
        self.draws = np.zeros((n, max_steps, P.DRAWS_PER_STEP))
        self.disturbance = np.zeros((n, max_steps, 2))
        self.k = np.zeros(n, np.int64)
        self.obs = np.zeros((n, 4), np.float32)
        self.obs64 = np.zeros((n, 4))
        self.rewards = np.zeros(n)
        self.alive = np.ones(n, np.bool_)
        self.scratch = np.zeros((9, 4))
        self.times = np.arange(max_steps + 1) * dt

    def reset_one(self, e: int, rng: np.random.Generator) -> None:
        """Copy ``e`` back to hanging at rest, with fresh draws from ``rng``."""
        seed = int(rng.integers(0, 2**32))
        state = np.random.RandomState(seed)
        self.disturbance[e] = 0.0
        if self.perturbation:
            profile, _ = P.perturbation_profile(state, self.max_steps * self.dt, self.dt)
            self.disturbance[e] = P.disturbance_per_step(profile, self.times, self.dt)
        self.draws[e] = state.standard_normal((self.max_steps, P.DRAWS_PER_STEP))
        self.states[e] = 0.0
        self.states[e, 0] = P.X0
        self.torques[e] = 0.0
        self.k[e] = 0
        self.alive[e] = True
        pert = Perturbations(self.delay, self.meas_sigma, self.u_sigma, self.response,
                             self.draws[e], self.disturbance[e])
        xm = np.zeros(4)
        measure(0, self.states[e], pert, xm)
        _observe(xm, self.obs64[e])

    def step(self, actions: np.ndarray, skip: np.ndarray) -> None:
        self._step(self.plant, self.delay, self.meas_sigma,
                    self.u_sigma, self.response, self.draws, self.disturbance, self.dt, self.k,
                    actions, skip, self.actuated, self.limit, self.states, self.torques, self.obs64,
                    self.rewards, self.alive, self.lengths, self.with_reward, self.scratch)


def _spaces():
    return (gym.spaces.Box(-1.0, 1.0, (4,), np.float32), gym.spaces.Box(-1.0, 1.0, (1,),
                                                                        np.float32))


class DoublePendulumEnv(gym.Env):
    """The pendubot or the acrobot as a Gymnasium environment (module docstring).

    Parameters
    ----------
    robot : str
        ``"pendubot"`` or ``"acrobot"``.
    params : DoublePendulum, optional
        The plant (default: the leaderboard's).
    dt : float
        Step (s; the protocol's 0.002).
    max_steps : int
        Steps per episode (5000: the protocol's 10 s).
    meas_noise, u_noise, response, delay, perturbation
        The leaderboard's perturbations (module docstring; all off by default).
    reward : {"dfki", None}
    """

    metadata = {"render_modes": []}

    def __init__(self, robot: str = "pendubot", params=None, *, dt: float = P.DT,
                 max_steps: int = 5000, meas_noise: float = 0.0, u_noise: float = 0.0,
                 response: float = 1.0, delay: float = 0.0, perturbation: bool = False,
                 reward: str | None = "dfki") -> None:
        self._b = _Batch(1, robot, params, dt, max_steps, meas_noise, u_noise, response,
                         delay, perturbation, reward)
        self.observation_space, self.action_space = _spaces()
        self._action = np.zeros(1)
        self._skip = np.zeros(1, np.bool_)

    @property
    def state(self) -> np.ndarray:
        """The true state (DFKI's angles: q1 = 0 hanging), shape (4,)."""
        return self._b.states[0, self._b.k[0]].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._b.reset_one(0, self.np_random)
        return self._b.obs64[0].astype(np.float32), {}

    def step(self, action):
        b = self._b
        if b.k[0] >= b.max_steps:
            raise RuntimeError("step after the episode's end: call reset()")
        self._action[0] = float(np.asarray(action, dtype=float).reshape(-1)[0])
        b.step(self._action, self._skip)
        truncated = bool(b.k[0] >= b.max_steps)
        return (b.obs64[0].astype(np.float32), float(b.rewards[0]), not bool(b.alive[0]),
                truncated, {})


class DoublePendulumVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of :class:`DoublePendulumEnv` stepped in one compiled call, each
    reset automatically at its episode's end (Gymnasium's next-step autoreset: the step after
    an episode ends returns the reset observation with reward 0). Other arguments as
    :class:`DoublePendulumEnv`'s."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, robot: str = "pendubot", params=None, **options) -> None:
        self.num_envs = int(num_envs)
        defaults = {"dt": P.DT, "max_steps": 5000, "meas_noise": 0.0, "u_noise": 0.0,
                    "response": 1.0, "delay": 0.0, "perturbation": False, "reward": "dfki"}
        unknown = set(options) - set(defaults)
        if unknown:
            raise TypeError(f"unknown option {sorted(unknown)[0]!r} (known: {', '.join(defaults)})")
        o = {**defaults, **options}
        self._b = _Batch(self.num_envs, robot, params, o["dt"], o["max_steps"],
                         o["meas_noise"], o["u_noise"], o["response"], o["delay"],
                         o["perturbation"], o["reward"])
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space,
                                                         self.num_envs)
        self._ended = np.zeros(self.num_envs, np.bool_)
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._rng = np.random.default_rng(seed)
        for e in range(self.num_envs):
            self._b.reset_one(e, self._rng)
        self._ended[:] = False
        return self._b.obs64.astype(np.float32), {}

    def step(self, actions):
        b = self._b
        a = np.ascontiguousarray(np.asarray(actions, dtype=float).reshape(self.num_envs, -1)
                                 [:, 0])
        ended = self._ended
        for e in np.flatnonzero(ended):  # next-step autoreset: these only reset
            b.reset_one(e, self._rng)
        b.step(a, ended)
        rewards = np.where(ended, 0.0, b.rewards)
        terminated = ~b.alive & ~ended
        truncated = (b.k >= b.max_steps) & ~ended
        self._ended = terminated | truncated
        return b.obs64.astype(np.float32), rewards, terminated, truncated, {}
