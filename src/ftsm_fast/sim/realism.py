"""Realistic plants: sensors and actuators of the compiled loop, and plants drawn around the
nominal model (the controller keeps the nominal parameters).

Sensors and actuators become a :class:`ftsm_fast.sim.closed_loop.Realism` through
:func:`realism`; :func:`draw_parameters` draws a plant's parameter vector for one run from its
relative spreads, with an optional payload at the tip; :func:`run_seeds` derives every random
stream of a run from (seed, run) alone.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np

from ftsm_fast.core.loader import Model
from ftsm_fast.core.parameters import INERTIA_ENTRIES
from ftsm_fast.core.validation import integer, number
from ftsm_fast.sim.closed_loop import Realism

#: q̇ as the controller gets it: measured, or the backward difference of the measured q.
VELOCITY = ("direct", "difference")
DISTRIBUTIONS = ("uniform", "normal")
#: At most this many samples of measurement delay.
MAX_DELAY = 1000
#: Normal draws are truncated to |ν| <= this (by redrawing), so a spread <= 1 / NORMAL_CUTOFF
#: keeps a positive parameter positive.
NORMAL_CUTOFF = 3.0
#: Group names of :func:`draw_parameters`' spreads: every mass parameter of the model.
MASS_GROUP = "masses"
#: The realism options, one table for every reader (:func:`realism`'s keywords, the failure
#: plan of :func:`ftsm_fast.sim.experiments.failure_plan`, a campaign's [realism] table, the command
#: line's flags): the sensors' and actuators', then an actuator failure mid-run's.
SENSOR_OPTIONS = ("torque_limit", "lag", "noise_q", "noise_qd", "quantization", "delay",
                  "velocity", "seed")
FAILURE_OPTIONS = ("failure_joint", "failure_time", "detection_delay")
REALISM_OPTIONS = SENSOR_OPTIONS + FAILURE_OPTIONS
#: The unit of each number a campaign may sweep (realism options, uncertainty fields): the
#: axis label of its figures. A parameter's spread is relative (a fraction of its value).
SWEEP_UNITS = {"realism.torque_limit": "N m", "realism.lag": "s", "realism.noise_q": "rad",
               "realism.noise_qd": "rad/s", "realism.quantization": "rad",
               "realism.delay": "samples", "realism.failure_time": "s",
               "realism.detection_delay": "s", "uncertainty.payload": "kg"}


def sweep_unit(field: str) -> str:
    """The unit of sweep ``field`` (``"uncertainty.payload"`` → ``"kg"``; a parameter's or the
    masses' spread → ``"relative spread"``)."""
    if field.startswith("uncertainty.") and field not in SWEEP_UNITS:
        return "relative spread"
    return SWEEP_UNITS.get(field, "1")


class RealismError(ValueError):
    """A realism or uncertainty option is out of its range (the message names it)."""


def _number(label: str, value, low: float = 0.0, high: float = math.inf) -> float:
    return number(label, value, low=low, high=high, error=RealismError)


def torque_limits(model: Model, torque_limit) -> np.ndarray:
    """|u| bounds per joint (m,): None (no limit), one number for every joint, n numbers (the
    active joints; a passive joint's actuator, which drives only before a failure, then has
    none), m numbers, or ``"effort"`` (the robot file's effort limit of each joint; one that has
    none is unlimited, except an active joint: refused)."""
    m, n = model.m, model.n
    limits = np.full(m, np.inf)
    if torque_limit is None:
        return limits
    if isinstance(torque_limit, str):
        if torque_limit != "effort":
            raise RealismError(f"torque_limit = {torque_limit!r}: a number, {n} or {m} numbers"
                               " or 'effort'")
        joints = model.manifest.get("joints") or []
        efforts = [joints[i].get("effort") if i < len(joints) else None for i in range(m)]
        missing = [i + 1 for i in model.active if not efforts[i]]
        if missing:
            raise RealismError(f"torque_limit = 'effort': model {model.name} records no effort"
                               f" limit for joint(s) {missing}; give the limits as numbers")
        return np.array([e if e else np.inf for e in efforts], float)
    if isinstance(torque_limit, list | tuple | np.ndarray):
        values = list(np.ravel(torque_limit)) if isinstance(torque_limit, np.ndarray) \
            else list(torque_limit)
    else:  # one value for every joint (a number, or refused by _number naming it)
        values = [torque_limit] * m
    if len(values) not in (n, m):
        raise RealismError(f"torque_limit holds {len(values)} values; model {model.name} has"
                           f" {n} active joints of {m}")
    checked = [_number(f"torque_limit[{i}]", v, 1e-12) for i, v in enumerate(values)]
    joints = model.active if len(values) == n else range(m)
    for i, v in zip(joints, checked, strict=True):
        limits[i] = v
    return limits


def realism(model: Model, *, torque_limit=None, lag: float = 0.0, noise_q: float = 0.0,
            noise_qd: float = 0.0, quantization: float = 0.0, delay: int = 0,
            velocity: str = "direct", seed: int = 0) -> Realism:
    """The loop's sensors and actuators (every option's default is "off").

    Parameters
    ----------
    model : Model
        The controller's model (its active joints).
    torque_limit : None, float, sequence of n or m floats, or "effort"
        Saturation |u_j| <= limit of each joint (N·m, or N for a prismatic joint;
        :func:`torque_limits`).
    lag : float
        First-order actuator time constant, s (0: none).
    noise_q, noise_qd : float
        σ of the Gaussian noise on the measured q (rad) and q̇ (rad/s).
    quantization : float
        Encoder resolution, rad (0: none).
    delay : int
        Samples between measurement and control, 0…MAX_DELAY.
    velocity : str
        ``"direct"`` (q̇ measured) or ``"difference"`` (backward difference of the measured,
        quantised q; ``noise_qd`` then does not apply).
    seed : int
        Seed of the noise, in [0, 2**32).
    """
    if velocity not in VELOCITY:
        raise RealismError(f"velocity = {velocity!r} must be one of {', '.join(VELOCITY)}")
    delay = integer("delay (samples)", delay, 0, MAX_DELAY, error=RealismError)
    seed = integer("seed", seed, 0, 2**32 - 1, error=RealismError)
    if velocity == "difference" and noise_qd:
        raise RealismError("noise_qd applies to velocity = 'direct' only (the difference of the"
                           " measured q carries noise_q and the quantisation)")
    return Realism(torque_limits(model, torque_limit), _number("lag", lag, 0.0, 10.0),
                   np.array([_number("noise_q", noise_q, 0.0, 10.0),
                             _number("noise_qd", noise_qd, 0.0, 100.0)]),
                   _number("quantization", quantization, 0.0, 1.0), delay,
                   VELOCITY.index(velocity), seed)


def mass_parameters(model: Model) -> list[str]:
    """The model's mass parameters: m_l<i>, m_m<i> of a planar arm, m<i> of a chain."""
    return [p for p in model.param_names
            if p.startswith(("m_l", "m_m")) or (p[0] == "m" and p[1:].isdigit())]


def spread_table(model: Model, spreads: Mapping[str, float], distribution: str,
                 source: str = "uncertainty") -> dict[str, float]:
    """Relative spread of every parameter that varies, by flattened name (``"masses"`` stands
    for :func:`mass_parameters`; a name given itself overrides its group)."""
    if distribution not in DISTRIBUTIONS:
        raise RealismError(f"{source}: distribution = {distribution!r} must be one of"
                           f" {', '.join(DISTRIBUTIONS)}")
    kinds = dict(zip(model.param_names, model.manifest["param_kinds"], strict=True))
    table: dict[str, float] = {}
    high = 1.0 / NORMAL_CUTOFF
    items = sorted(spreads.items(), key=lambda kv: kv[0] != MASS_GROUP)  # the group first
    for name, spread in items:
        names = mass_parameters(model) if name == MASS_GROUP else [name]
        if name != MASS_GROUP and name not in kinds:
            raise RealismError(f"{source}: unknown parameter {name!r} (known: {MASS_GROUP},"
                               f" {', '.join(model.param_names)})")
        for p in names:
            # a positive parameter must stay > 0: a uniform spread below 1, a normal one at
            # most 1/NORMAL_CUTOFF (the draws are truncated there)
            value = _number(f"{source}.{name}", spread)
            if kinds[p] != "real" and distribution == "normal" and value > high:
                raise RealismError(f"{source}.{name} = {spread!r}: a normal spread of a"
                                   f" {kinds[p]} parameter ({p}) must be <= {high:.4g}")
            if kinds[p] != "real" and value > 1.0 or \
                    kinds[p] == "positive" and distribution == "uniform" and value >= 1.0:
                raise RealismError(f"{source}.{name} = {spread!r}: a uniform spread of a"
                                   f" {kinds[p]} parameter ({p}) must be < 1 (<= 1 if it may"
                                   " be 0)")
            table[p] = value
    _refuse_nonphysical_spreads(model, table, distribution, source)
    return table


def _refuse_nonphysical_spreads(model: Model, table: Mapping[str, float], distribution: str,
                                source: str) -> None:
    """Refuse spreads that can draw a chain body whose inertia no rigid body has (not positive
    semidefinite): each inertia entry is scaled by a factor in [1 − c·spread, 1 + c·spread]
    (c = 1 uniform, NORMAL_CUTOFF normal), so the drawn inertias fill a box whose corners are
    the extremes; the positive semidefinite matrices are a convex cone, so every draw is
    physical exactly when every corner is (at most 2⁶ per body)."""
    reach = 1.0 if distribution == "uniform" else NORMAL_CUTOFF
    for i, inertia in enumerate(model.body_inertias(model.params)):
        ranges = []
        for (a, b), key in INERTIA_ENTRIES.items():
            spread = table.get(f"{key}{i + 1}", 0.0) * reach
            ranges.append([(a, b, 1.0 + sign * spread) for sign in ((-1.0, 1.0) if spread
                                                                   else (1.0,))])
        for corner in itertools.product(*ranges):
            drawn = inertia.copy()
            for a, b, factor in corner:
                drawn[a, b] = drawn[b, a] = inertia[a, b] * factor
            moments = np.linalg.eigvalsh(drawn)
            if moments.min() < -1e-9 * max(float(np.abs(moments).max()), 1e-300):
                spread = {n: table[n] for n in (f"{key}{i + 1}" for key in
                                                INERTIA_ENTRIES.values()) if n in table}
                raise RealismError(f"{source}: the spreads {spread} can draw an inertia of body"
                                   f" {i + 1} that is not positive semidefinite (principal"
                                   f" moments {np.array2string(moments, precision=4)} at a"
                                   " corner of the spreads): no rigid body has it; reduce"
                                   " the spreads of its off-diagonal entries")


def run_seeds(seed: int, run: int) -> tuple[np.random.Generator, int]:
    """(generator of run ``run``'s plant draw, its noise seed), from (seed, run) only: the same
    for every controller and every sweep level (common random numbers: the controllers, and the
    levels of a sweep, meet the same draws, scaled by each level's spreads), every worker count
    and batch size."""
    # SeedSequence([seed, run]).spawn(2), child by child: a campaign's check of every recorded
    # noise seed (:func:`noise_seed`) then costs one child, not two
    plant_seq = np.random.SeedSequence([seed, run], spawn_key=(0,))
    return np.random.default_rng(plant_seq), noise_seed(seed, run)


def noise_seed(seed: int, run: int) -> int:
    """The noise seed of run ``run`` (the second of :func:`run_seeds`)."""
    return int(np.random.SeedSequence([seed, run], spawn_key=(1,)).generate_state(1, np.uint32)[0])


def draw_parameters(model: Model, table: Mapping[str, float], distribution: str,
                    rng: np.random.Generator, payload: float = 0.0) -> np.ndarray:
    """One plant's parameter vector (P,): each parameter p of ``table`` scaled by
    1 + spread·ν (ν uniform on [−1, 1], or standard normal truncated at ±NORMAL_CUTOFF), in the
    order of ``model.param_names``, then a payload of mass ``payload``·w (w uniform on [0, 1])
    at the tip (:func:`add_payload`). Every ν and w is drawn whatever varies, so a run's draws
    are the same at every spread and payload: only their scale changes."""
    params = model.params.copy()
    for i, p in enumerate(model.param_names):
        if distribution == "uniform":
            nu = rng.uniform(-1.0, 1.0)
        else:
            nu = rng.standard_normal()
            while abs(nu) > NORMAL_CUTOFF:
                nu = rng.standard_normal()
        if p in table:
            params[i] *= 1.0 + table[p] * nu
    mass = payload * rng.uniform(0.0, 1.0)
    return add_payload(model, params, mass) if mass > 0 else params


def add_payload(model: Model, params: np.ndarray, mass: float) -> np.ndarray:
    """``params`` with a point mass ``mass`` (kg) rigidly added to the last link: at its tip
    (distance a_m along the link) for a planar arm, at the origin of the last body's frame for
    a chain; the link's mass, centre of mass and inertia about it are recombined by the
    parallel-axis theorem."""
    names = list(model.param_names)
    out = params.copy()
    m = model.m
    if model.manifest.get("family") == "chain":
        i_m = names.index(f"m{m}")
        m0 = out[i_m]
        c = np.array([out[names.index(f"c{x}{m}")] for x in "xyz"])
        total = m0 + mass
        c_new = m0 * c / total
        inertia = model.body_inertias(out)[m - 1]

        def shift(mass_: float, r: np.ndarray) -> np.ndarray:
            return mass_ * (float(r @ r) * np.eye(3) - np.outer(r, r))

        inertia = inertia + shift(m0, c - c_new) + shift(mass, -c_new)
        out[i_m] = total
        for x, v in zip("xyz", c_new, strict=True):
            out[names.index(f"c{x}{m}")] = v
        for (a, b), key in INERTIA_ENTRIES.items():
            out[names.index(f"{key}{m}")] = inertia[a, b]
        return out
    i_m, i_l = names.index(f"m_l{m}"), names.index(f"l{m}")
    i_I, i_a = names.index(f"I_l{m}"), names.index(f"a{m}")
    m0, l0, a = out[i_m], out[i_l], out[i_a]
    total = m0 + mass
    l_new = (m0 * l0 + mass * a) / total
    out[i_I] += m0 * (l0 - l_new) ** 2 + mass * (a - l_new) ** 2
    out[i_m], out[i_l] = total, l_new
    return out

