"""Swing-up design for the double pendulum: a trajectory by multiple shooting on our generated
CasADi dynamics (IPOPT), the TVLQR gain schedule along it from the same discretisation, and
the entry folder that scores them (``trajectory.csv`` in DFKI's format + ``entry.toml``).

Everything is in DFKI's angles (q1 from hanging) except where the generated model is called
(ours: q1 + :data:`~ftsm_fast.describe.double_pendulum.Q1_OFFSET`). The discretisation is the
leaderboard's: RK4 at ``dt`` with the torque held over each step, friction b q̇ + cf atan(100 q̇)
included, so the trajectory is a solution of the protocol's own plant at its nominal values.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.double_pendulum import Q1_OFFSET, ROBOTS, DoublePendulum
from ftsm_fast.realaigym import protocol as P

#: The entry shipped for each robot (``--entry ftsm``): tuned on the leaderboard's plant.
ENTRIES = Path(__file__).resolve().parent / "entries"
@dataclass(frozen=True)
class Design:
    """What the swing-up design takes: the trajectory's duration (s), its steps per shooting
    interval, the torque bound as a fraction of the limit (the rest is left to feedback), the
    weights of the cost h Σ u² + w_du Σ (Δu)²/h, and the TVLQR weights Q (4,), R."""

    duration: float = 5.0
    substeps: int = 5
    torque_fraction: float = 0.5
    w_du: float = 0.01
    Q: tuple[float, ...] = (10.0, 10.0, 1.0, 1.0)
    R: float = 1.0

    def to_dict(self) -> dict:
        return {"duration": self.duration, "substeps": self.substeps,
                "torque_fraction": self.torque_fraction, "w_du": self.w_du,
                "Q": list(self.Q), "R": self.R}


def _casadi_step(model, plant: DoublePendulum, dt: float):
    """x⁺ = RK4(x, u) over ``dt`` of the protocol's plant (DFKI's angles; u the actuated
    joint's torque), as a CasADi function of SX."""
    import casadi as ca

    from ftsm_fast.realaigym.controllers import raw_lumped

    a = 1 - ROBOTS[model.name] if model.name in ROBOTS else None
    fd = model.casadi_function(model.lumped_twin("forward_dynamics"))
    lumped = raw_lumped(model, plant.replace(gr=P.PLANT_GEAR_RATIO))
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    b, cf = plant.b, plant.cf

    def rhs(y):
        tau = [u if i == a else 0.0 for i in range(2)]
        tau = ca.vertcat(*[tau[i] - (b[i] * y[2 + i] + cf[i] * ca.atan(100 * y[2 + i]))
                           for i in range(2)])
        q = ca.vertcat(y[0] + Q1_OFFSET, y[1])
        return ca.vertcat(y[2], y[3], fd(q, y[2:4], tau, lumped))

    k1 = rhs(x)
    k2 = rhs(x + dt / 2 * k1)
    k3 = rhs(x + dt / 2 * k2)
    k4 = rhs(x + dt * k3)
    step = ca.Function("step", [x, u], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    return step


def optimize(model, plant: DoublePendulum, design: Design = Design(), dt: float = P.DT,
             verbose: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """The swing-up from hanging at rest (0, 0, 0, 0) to upright at rest (π, 0, 0, 0):
    multiple shooting over ``duration`` with one torque per interval of ``substeps`` RK4
    steps of ``dt``, ``|u|`` ≤ ``torque_fraction`` × the limit, cost h Σ u² + w_du Σ (Δu)²/h,
    solved by IPOPT. Returns (times (K,), states (K, 4), torques (K,) of the actuated joint,
    every dt; the last torque 0) and IPOPT's statistics."""
    import casadi as ca

    step = _casadi_step(model, plant, dt)
    h = design.substeps * dt
    N = int(round(design.duration / h))
    tl = max(plant.tl) * design.torque_fraction
    opti = ca.Opti()
    X, U = opti.variable(4, N + 1), opti.variable(1, N)
    x0, goal = np.array(P.X0), np.array(P.GOAL)
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, N] == goal)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    y = x
    for _ in range(design.substeps):
        y = step(y, u)
    shoot = ca.Function("interval", [x, u], [y]).map(N, "serial")
    opti.subject_to(X[:, 1:] == shoot(X[:, :N], U))
    opti.subject_to(opti.bounded(-tl, U, tl))
    du = U[:, 1:] - U[:, :-1]
    opti.minimize(h * ca.sumsqr(U) + design.w_du * ca.sumsqr(du) / h)
    s = np.linspace(0, 1, N + 1)
    opti.set_initial(X, np.outer(goal - x0, s) + x0[:, None])
    opti.set_initial(U, 0.0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 5 if verbose else 0,
                                                  "max_iter": 3000, "tol": 1e-8, "sb": "yes"})
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        raise SpecError(f"swingup: IPOPT found no swing-up in {design.duration} s within"
                        f" |u| <= {tl:.3g} N m ({opti.stats()['return_status']}); try a"
                        " longer --duration or a larger --torque-fraction") from exc
    Xs, Us = np.array(sol.value(X)).reshape(4, N + 1), np.array(sol.value(U)).reshape(N)
    # the dense trajectory: each interval's RK4 steps from its node (the constraint's own)
    times = np.arange(N * design.substeps + 1) * dt
    states = np.zeros((times.size, 4))
    torques = np.zeros(times.size)
    for k in range(N):
        x = Xs[:, k]
        for j in range(design.substeps):
            i = k * design.substeps + j
            states[i] = x
            torques[i] = Us[k]
            x = np.array(step(x, Us[k])).ravel()
    states[-1] = Xs[:, N]
    stats = opti.stats()
    return times, states, torques, {"return_status": stats["return_status"],
                                    "iterations": int(stats["iter_count"]),
                                    "cost": float(sol.value(opti.f))}


def tvlqr(model, plant: DoublePendulum, states: np.ndarray, torques: np.ndarray,
          design: Design = Design(), dt: float = P.DT) -> np.ndarray:
    """The TVLQR gains K_k (K, 4) of the discrete plant x⁺ = RK4(x, u) along the trajectory:
    the Riccati recursion of Q dt, R dt from S_N = the DARE's solution at the goal (so the
    last row is the upright LQR's), u_k = u_ref,k − K_k (x_k − x_ref,k). The linearisation
    keeps Coulomb friction's slope 100 cf at q̇ = 0, as DFKI's LQR does: left out, the upright
    LQR of model 2.0 (cf = 0.17, 0.11 N m) diverges in the protocol's plant, kept it balances."""
    import casadi as ca
    from scipy import linalg

    step = _casadi_step(model, plant, dt)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    y = step(x, u)
    jac = ca.Function("linearization", [x, u], [ca.jacobian(y, x), ca.jacobian(y, u)])
    Q, R = np.diag(design.Q) * dt, np.array([[design.R * dt]])
    A, B = (np.array(v) for v in jac(np.array(P.GOAL), 0.0))
    S = linalg.solve_discrete_are(A, B, Q, R)
    out = np.zeros((states.shape[0], 4))
    out[-1] = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A).ravel()
    for k in range(states.shape[0] - 2, -1, -1):
        A, B = (np.array(v) for v in jac(states[k], torques[k]))
        G = R + B.T @ S @ B
        K = np.linalg.solve(G, B.T @ S @ A)
        S = Q + A.T @ S @ A - K.T @ G @ K
        S = 0.5 * (S + S.T)
        out[k] = K.ravel()
    return out


def write_entry(folder: Path, robot: str, gains: dict, design: Design, params: str | None,
                note: str) -> Path:
    """``entry.toml``: what :func:`read_entry` needs to score the tracker on the folder's
    trajectory (its values written as TOML by hand: the standard library reads TOML only)."""
    def value(v) -> str:
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v))

    lines = [f"# {note}", f"robot = {value(robot)}", 'tracker = "track_nftsm"',
             'trajectory = "trajectory.csv"']
    if params is not None:
        lines.append(f"params = {value(params)}")
    lines += ["# after the trajectory's last sample the reference and the surface row are held:"
              " the goal at rest with the upright LQR row (the balancer)",
              'switch = "end_of_trajectory"', "", "[gains]"]
    lines += [f"{k} = {value(v)}" for k, v in gains.items()]
    lines += ["", "[design]"] + [f"{k} = {value(v)}" for k, v in design.to_dict().items()]
    path = folder / "entry.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@dataclass(frozen=True)
class Entry:
    """A swing-up entry: the robot, the tracker, its gains, the trajectory file, the
    nominal parameter file (None: the leaderboard's) and the design that made it."""

    robot: str
    tracker: str
    gains: dict
    trajectory: str
    params: str | None
    design: dict


def read_entry(where: str, robot: str) -> Entry:
    """The entry of folder ``where`` (its ``entry.toml``), or the shipped one of ``robot``
    for ``where = "ftsm"``."""
    folder = ENTRIES / robot if where == "ftsm" else Path(where)
    path = folder / "entry.toml"
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SpecError(f"--entry {where}: cannot read {path} ({exc.strerror}); make one with"
                        f" `python -m ftsm_fast swingup {robot} --out DIR`") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"--entry {path}: not TOML ({exc})") from None
    for key in ("robot", "tracker", "trajectory"):
        if not isinstance(data.get(key), str):
            raise SpecError(f"--entry {path}: field '{key}' missing or not a string")
    if data["robot"] != robot:
        raise SpecError(f"--entry {path}: robot = {data['robot']!r}, not {robot!r}")
    gains = data.get("gains", {})
    if not isinstance(gains, dict):
        raise SpecError(f"--entry {path}: [gains] must be a table")

    def rel(name: str) -> str:
        p = Path(name)
        return str(p if p.is_absolute() else folder / p)
    params = data.get("params")
    design = data.get("design", {})
    if not isinstance(design, dict):
        raise SpecError(f"--entry {path}: [design] must be a table")
    return Entry(robot, data["tracker"], dict(gains), rel(data["trajectory"]),
                 None if params is None else rel(params), dict(design))

