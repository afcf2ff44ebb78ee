"""Least-squares fits of τ = Y π: ordinary and weighted on the base parameters, and the
physically consistent fit on the standard parameters.

* OLS / WLS (Gautier 1997): β̂ = argmin ‖W (Y_b β − τ)‖², W = diag(1/σ_j) per joint j with σ_j
  the residual standard deviation of joint j after an OLS fit (WLS). The covariance of β̂ is
  σ̂² ((W Y_b)ᵀ W Y_b)⁻¹, σ̂² the weighted residual variance; each estimate's relative standard
  deviation is 100 σ(β̂_k)/|β̂_k| %.
* Physical (Wensing, Kim and Slotine 2017; Sousa and Cortesão 2014): the standard parameters π
  with every body's pseudo-inertia J = [[½ tr(I_o) 1 − I_o, h], [hᵀ, m]] ⪰ 0 (a mass
  distribution has it: masses ≥ 0, inertias about the centre of mass positive semidefinite with
  the triangle inequalities), armature and friction ≥ 0; min ‖W (Y π − τ)‖² + λ Σ_k ‖(W Y)_k‖²
  (π_k − π0_k)², π0 the structure model's values: the λ term decides only what the data leaves
  undetermined. A semidefinite program, solved by Clarabel through CVXPY. A planar arm's link
  has [[m, mx], [mx, j]] ⪰ 0 (I_l = j − mx²/m ≥ 0) and its rotor [[im, imk], [imk, imkk]] ⪰ 0;
  as its description takes only positive values, m, mx, mm, imk, imkk and I_l are kept above
  10⁻⁶ of the prior's (:func:`planar_links` then makes each rotor one rotor).

Samples whose OLS residual exceeds ``outliers`` standard deviations on a joint are masked before
the final fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dataclass_field

import numpy as np

from ftsm_fast.core.parameters import coulomb_shape
from ftsm_fast.core.standard import (
    CHAIN_FIELDS,
    FRICTION_FIELDS,
    PLANAR_FIELDS,
    random_states,
    standard_values,
)
from ftsm_fast.core.validation import SpecError


def _field(name: str) -> str:
    return name.rstrip("0123456789")


@dataclass
class Problem:
    """The stacked fit: ``Y`` (N, m, P) the standard regressor with the spec's columns,
    ``tau`` (N, m), ``names`` (P,), ``base`` (indices into names: the base columns), ``K``
    (B × P: β = K π), ``prior`` (P,) the structure's standard values."""

    Y: np.ndarray
    tau: np.ndarray
    names: tuple[str, ...]
    base: list[int]
    K: np.ndarray
    prior: np.ndarray
    m: int
    columns: list[int]  # of the model's standard regressor
    offset: bool
    family: str = "chain"
    #: the standard columns the spec leaves out of the fit (friction) and their values, the
    #: structure's: known torques, subtracted from τ before the fit and kept in the model
    fixed: list[int] = dataclass_field(default_factory=list)
    fixed_values: np.ndarray = dataclass_field(default_factory=lambda: np.zeros(0))
    #: a chain's joint axes (m, 3), each in the previous body's frame (the rotor couplings'
    #: constraints)
    axes: np.ndarray | None = None

    def regressor(self, model, samples) -> np.ndarray:
        """The problem's regressor (N, m, P) on ``samples`` (:func:`observation`)."""
        return observation(model, samples, self.columns, self.offset)

    def known_torque(self, model, samples) -> np.ndarray:
        """The torque (N, m) of the columns left out of the fit, at the structure's values."""
        if not self.fixed:
            return np.zeros((len(samples), self.m))
        return observation(model, samples, self.fixed, False) @ self.fixed_values

    def torque(self, model, samples, pi: np.ndarray) -> np.ndarray:
        """τ (N, m) of the model written for standard values ``pi`` on ``samples``: the fitted
        columns' Y π plus the known torque of those left out (the model keeps them)."""
        return self.regressor(model, samples) @ pi + self.known_torque(model, samples)

    @staticmethod
    def of(model, spec, samples) -> Problem:
        """The problem of ``samples`` on ``model`` (the structure) for ``spec``'s columns."""
        section = model.manifest["regressor"]
        names = list(section["standard"])
        friction = {"viscous": "fv", "coulomb": "fc"}
        dropped = {f for k, f in friction.items() if k not in spec.friction}
        cols = [c for c, n in enumerate(names) if _field(n) not in dropped]
        K = regrouping(model)[:, cols]
        base = [cols.index(c) for c in section["base_columns"] if c in cols]
        K = K[[k for k, c in enumerate(section["base_columns"]) if c in cols]]
        fr = model.friction
        values = standard_values(model.manifest["family"], model.param_names, model.params,
                                 {"fv": fr["viscous"], "fc": fr["coulomb"]})
        prior = values[cols]
        fixed = [c for c in range(len(names)) if c not in cols and values[c] != 0.0]
        names = [names[c] for c in cols]
        m = model.m
        Y = observation(model, samples, cols, spec.offset)
        if spec.offset:
            names += [f"offset{j + 1}" for j in range(m)]
            base += list(range(len(cols), len(cols) + m))
            K = np.block([[K, np.zeros((len(K), m))], [np.zeros((m, len(cols))), np.eye(m)]])
            prior = np.concatenate([prior, np.zeros(m)])
        axes = np.array([np.asarray(j["rotation"]) @ np.asarray(j["axis"])
                         for j in model.manifest["joints"]]) \
            if model.manifest["family"] == "chain" else None
        problem = Problem(Y, samples.tau, tuple(names), base, K, prior, m, cols, spec.offset,
                          model.manifest["family"], fixed, values[fixed], axes)
        problem.tau = samples.tau - problem.known_torque(model, samples)
        return problem

    def select(self, rows: np.ndarray) -> Problem:
        """The problem of the samples ``rows`` (a mask or indices of the stacked samples)."""
        import dataclasses

        return dataclasses.replace(self, Y=self.Y[rows], tau=self.tau[rows])

    def predict(self, pi: np.ndarray, Y: np.ndarray | None = None) -> np.ndarray:
        """τ = Y π for standard values ``pi`` (default: on the fitted samples), shape (N, m)."""
        return (self.Y if Y is None else Y) @ pi


def observation(model, samples, columns: list[int], offset: bool) -> np.ndarray:
    """Y (N, m, P) of ``model`` on ``samples``, its standard ``columns`` (then one offset column
    per joint with ``offset``); the Coulomb columns those of the samples (filtered as τ was,
    :func:`ftsm_fast.identify.logs.velocity_term`)."""
    Y = model.regressor(samples.q, samples.qd, samples.qdd)
    names = model.manifest["regressor"]["standard"]
    for j in range(model.m):
        Y[:, j, names.index(f"fc{j + 1}")] = samples.coulomb[:, j]
    Y = Y[:, :, columns]
    if offset:
        Y = np.concatenate([Y, np.broadcast_to(np.eye(model.m), (len(Y), model.m, model.m))],
                           axis=2)
    return Y


def regrouping(model) -> np.ndarray:
    """K (B × P_std) with β = K π_std for ``model``'s base parameters: Y = Y_b K at every state,
    solved at random states (exact: the base columns are independent)."""
    m = model.m
    states = random_states(m, 20 * m, seed=7)
    Y = model.regressor(states["q"], states["qd"], states["qdd"]).reshape(-1, len(
        model.manifest["regressor"]["standard"]))
    Yb = Y[:, model.manifest["regressor"]["base_columns"]]
    K, *_ = np.linalg.lstsq(Yb, Y, rcond=None)
    K[np.abs(K) < 1e-9] = 0.0
    return K


@dataclass
class Result:
    """A fit: ``pi`` (P,) standard values (None for OLS/WLS: only β is determined), ``beta``
    (B,) base values, ``beta_std`` (B,) their standard deviations, ``sigma`` (m,) the residual
    standard deviation per joint (the WLS weights' inverse), ``cond`` the condition number of
    the (weighted) base regressor, ``outliers`` masked samples, ``keep`` the samples used."""

    kind: str
    pi: np.ndarray | None
    beta: np.ndarray
    beta_std: np.ndarray
    sigma: np.ndarray
    cond: float
    outliers: int
    keep: np.ndarray
    solver: str = ""


def _lstsq(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """β̂, its covariance from the residual and cond(A)."""
    beta, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ beta
    dof = max(len(y) - A.shape[1], 1)
    s = np.linalg.svd(A, compute_uv=False)
    cov = (r @ r / dof) * np.linalg.pinv(A.T @ A)
    return beta, cov, float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def estimate(problem: Problem, spec, model=None, samples=None) -> Result:
    """The fit ``spec.fit`` of ``problem`` (see the module docstring); IDIM-IV simulates
    ``model`` (the structure) over ``samples`` (those ``problem`` stacks)."""
    N, m = problem.tau.shape
    Yb = problem.Y[:, :, problem.base]
    A, y = Yb.reshape(N * m, -1), problem.tau.reshape(-1)
    beta, _, _ = _lstsq(A, y)
    r = (y - A @ beta).reshape(N, m)
    sigma = r.std(axis=0)
    keep = np.all(np.abs(r) <= spec.filter["outliers"] * sigma, axis=1)
    Yb, tau = Yb[keep], problem.tau[keep]
    n = len(tau)
    if n * m < 2 * Yb.shape[2]:
        raise SpecError(f"{spec.path}: {n} of {N} samples left after masking outliers beyond"
                        f" [filter] outliers = {spec.filter['outliers']:g} standard deviations:"
                        f" too few for {Yb.shape[2]} base parameters")
    if spec.fit == "ols":
        w = np.ones(m)
    else:  # WLS weights from the first fit's residuals on the kept samples
        beta, _, _ = _lstsq(Yb.reshape(n * m, -1), tau.reshape(-1))
        w = 1.0 / np.maximum((tau - Yb @ beta).std(axis=0), 1e-12)
    Aw = (Yb * w[None, :, None]).reshape(n * m, -1)
    yw = (tau * w).reshape(-1)
    beta, cov, cond = _lstsq(Aw, yw)
    pi, solver = None, ""
    if spec.fit == "iv":
        beta, cov, solver = instrumental(problem.select(keep), model, samples.select(keep),
                                         beta, w, spec.coulomb_law)
    if spec.fit == "physical":
        pi, solver = physical(problem, keep, w, spec.regularization)
        beta = problem.K @ pi
    resid = tau - Yb @ beta
    return Result(spec.fit, pi, beta, np.sqrt(np.diag(cov)), np.sqrt(np.mean(resid ** 2, axis=0)),
                  cond, int((~keep).sum()), keep, solver)


#: IDIM-IV: the free-simulation windows the instruments come from (s), and the iterations.
IV_WINDOW_S = 0.5
IV_ITERATIONS = 3


def instrumental(problem: Problem, model, samples, beta: np.ndarray, w: np.ndarray,
                 law: str = "tanh") -> tuple[np.ndarray, np.ndarray, str]:
    """IDIM-IV (Janot, Vandanjon and Gautier 2014): β = (Zᵀ A)⁻¹ Zᵀ y, the instruments Z the
    base regressor at the states the model of the previous β simulates (free, driven by the
    measured τ, :mod:`ftsm_fast.identify.freesim`, windows of :data:`IV_WINDOW_S` s restarted
    from the measured state: the double pendulum is chaotic, and the logs' controllers are
    not known to us, so no closed-loop simulation), weighted by ``w`` (m,) as A is. Z carries
    none of the measurement noise that biases OLS; a sample no window covers, or of a
    diverged window, is its own instrument. Returns β, its covariance and a status line."""
    from ftsm_fast.identify.freesim import forward, simulate

    Y, tau = problem.Y[:, :, problem.base], problem.tau
    n, m = tau.shape
    A = (Y * w[None, :, None]).reshape(n * m, -1)
    y = (tau * w).reshape(-1)
    base = problem.base

    def regressor(q, qd, qdd):
        s = States(q, qd, qdd, coulomb_shape(law, qd, model.friction["vc"]))
        return problem.regressor(model, s)[:, :, base]

    for _ in range(IV_ITERATIONS):
        def torque(q, qd, qdd, b=beta):
            return regressor(q, qd, qdd) @ b

        Z = Y.copy()  # every log's windows in one batch
        free = simulate(torque, samples.t, samples.q, samples.qd, tau, IV_WINDOW_S)
        ok = ~free.diverged
        idx = free.index[ok].reshape(-1)
        qs, vs = free.q[ok].reshape(-1, m), free.qd[ok].reshape(-1, m)
        Z[idx] = regressor(qs, vs, forward(torque, qs, vs, tau[idx]))
        Zw = (Z * w[None, :, None]).reshape(n * m, -1)
        beta = np.linalg.lstsq(Zw.T @ A, Zw.T @ y, rcond=None)[0]
    r = y - A @ beta
    G = np.linalg.pinv(Zw.T @ A)
    cov = (r @ r / max(len(y) - A.shape[1], 1)) * G @ (Zw.T @ Zw) @ G.T
    return beta, cov, f"IDIM-IV: {IV_ITERATIONS} iterations, windows of {IV_WINDOW_S:g} s"


@dataclass
class States:
    """Samples-like states for :func:`observation` (q, q̇, q̈ and the Coulomb columns, (N, m)
    each): a simulation's or a test's, no log's."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    coulomb: np.ndarray

    def __len__(self) -> int:
        return len(self.q)


def physical(problem: Problem, keep: np.ndarray, w: np.ndarray,
             regularization: float) -> tuple[np.ndarray, str]:
    """The physically consistent standard parameters (module docstring), and the solver's
    status line."""
    import cvxpy as cp

    Y, tau = problem.Y[keep], problem.tau[keep]
    n, m = tau.shape
    A = (Y * w[None, :, None]).reshape(n * m, -1)
    y = (tau * w).reshape(-1)
    # ‖Aπ − y‖² = ‖Rπ − Qᵀy‖² + const: the SDP sees P rows, not N·m
    Q, R = np.linalg.qr(A)
    z = Q.T @ y
    scale = np.sqrt(np.sum(A * A, axis=0) / n)
    scale = np.maximum(scale, 1e-3 * scale.max())
    prob, pi, params = _program(problem, regularization)
    for param, value in zip(params, (R / np.sqrt(n), z / np.sqrt(n), scale), strict=True):
        param.value = value
    prob.solve(solver=cp.CLARABEL)
    if pi.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"physical fit: the solver ended {prob.status!r}")
    return np.asarray(pi.value, dtype=float), f"Clarabel: {prob.status}"


#: The physical fits' programs, by what shapes them (a cross-validation solves one program
#: for every fold: CVXPY canonicalizes a parametrized program once).
_PROGRAMS: dict = {}


def _program(problem: Problem, regularization: float):
    """The physical fit's program of ``problem``'s parameters (names, family, prior, axes) and
    ``regularization``: (problem, π variable, (R, z, scale) parameters), built once."""
    import cvxpy as cp

    key = (problem.names, problem.family, problem.prior.tobytes(), regularization,
           None if problem.axes is None else problem.axes.tobytes())
    if key in _PROGRAMS:
        return _PROGRAMS[key]
    P, m = len(problem.names), problem.m
    R, z, scale = cp.Parameter((P, P)), cp.Parameter(P), cp.Parameter(P, nonneg=True)
    pi = cp.Variable(P)
    cost = cp.sum_squares(R @ pi - z) + regularization * cp.sum_squares(
        cp.multiply(scale, pi - problem.prior))
    index = {name: k for k, name in enumerate(problem.names)}
    cons = []
    for j in range(1, m + 1):
        cons += (_chain_constraints if problem.family == "chain" else _planar_constraints)(
            cp, pi, {f: index[f"{f}{j}"] for f in _fields(problem.family)}, problem.prior)
        cons += [pi[index[f"{f}{j}"]] >= 0 for f in FRICTION_FIELDS if f"{f}{j}" in index]
        if f"rc{j}" in index:
            cons += _coupling_constraint(cp, pi, index, j, problem.axes[j - 1])
    if len(_PROGRAMS) > 16:
        _PROGRAMS.clear()
    _PROGRAMS[key] = cp.Problem(cp.Minimize(cost), cons), pi, (R, z, scale)
    return _PROGRAMS[key]


def _nonneg(x: float) -> float:
    """0 for a value negative by less than the solver's tolerance (1e-10), else the value."""
    return 0.0 if -1e-10 <= x < 0 else x


def _fields(family: str) -> tuple[str, ...]:
    return CHAIN_FIELDS if family == "chain" else PLANAR_FIELDS


def _chain_constraints(cp, pi, k: dict, prior) -> list:
    """The body's pseudo-inertia ⪰ 0 and its armature ≥ 0."""
    mass, h = pi[k["m"]], cp.hstack([pi[k["mx"]], pi[k["my"]], pi[k["mz"]]])
    I_o = cp.bmat([[pi[k["ixx"]], pi[k["ixy"]], pi[k["ixz"]]],
                   [pi[k["ixy"]], pi[k["iyy"]], pi[k["iyz"]]],
                   [pi[k["ixz"]], pi[k["iyz"]], pi[k["izz"]]]])
    sigma = 0.5 * cp.trace(I_o) * np.eye(3) - I_o
    J = cp.bmat([[sigma, cp.reshape(h, (3, 1), order="F")],
                 [cp.reshape(h, (1, 3), order="F"), cp.reshape(mass, (1, 1), order="F")]])
    return [0.5 * (J + J.T) >> 0, pi[k["ia"]] >= 0]


def _coupling_constraint(cp, pi, index: dict, j: int, axis: np.ndarray) -> list:
    """Joint j's rotor coupling κ = k_r I_m with its armature k_r² I_m and the rotor's I_m,
    which body j−1 carries: κ² = armature × I_m ≤ armature × (body j−1's inertia about the axis
    through its origin), [[ia_j, κ_j], [κ_j, aᵀ I_o,j−1 a]] ⪰ 0; on the base (j = 1) the rotor
    turns with nothing: κ_1 = 0."""
    kappa = pi[index[f"rc{j}"]]
    if j == 1:
        return [kappa == 0]
    b = {f: pi[index[f"{f}{j - 1}"]] for f in ("ixx", "ixy", "iyy", "ixz", "iyz", "izz")}
    x, y, z = (float(v) for v in axis)
    about = (x * x * b["ixx"] + y * y * b["iyy"] + z * z * b["izz"]
             + 2 * (x * y * b["ixy"] + x * z * b["ixz"] + y * z * b["iyz"]))
    M = cp.bmat([[cp.reshape(pi[index[f"ia{j}"]], (1, 1), order="F"),
                  cp.reshape(kappa, (1, 1), order="F")],
                 [cp.reshape(kappa, (1, 1), order="F"), cp.reshape(about, (1, 1), order="F")]])
    return [0.5 * (M + M.T) >> 0]


def _planar_constraints(cp, pi, k: dict, prior) -> list:
    """The link's [[m, mx], [mx, j − δ]] ⪰ 0 (I_l ≥ δ) and the rotor's [[im, imk], [imk,
    imkk]] ⪰ 0, every value the description needs positive above 10⁻⁶ of the prior's."""
    floor = {f: 1e-6 * abs(prior[k[f]]) for f in ("m", "mx", "mm", "imk", "imkk")}
    i_l = prior[k["j"]] - prior[k["mx"]] ** 2 / prior[k["m"]]
    link = cp.bmat([[pi[k["m"]], pi[k["mx"]]], [pi[k["mx"]], pi[k["j"]] - 1e-6 * i_l]])
    rotor = cp.bmat([[pi[k["im"]], pi[k["imk"]]], [pi[k["imk"]], pi[k["imkk"]]]])
    return [0.5 * (link + link.T) >> 0, 0.5 * (rotor + rotor.T) >> 0,
            *(pi[k[f]] >= floor[f] for f in floor)]


def planar_links(names: tuple[str, ...], pi: np.ndarray, m: int, k_r1: float) -> list[dict]:
    """Per link of a planar arm: the description's fields (``a`` aside) of standard values
    ``pi``, and the joint's friction. Each rotor becomes one rotor: k_r = imkk/imk and
    I_m = imk²/imkk (≤ im for a fitted [[im, imk], [imk, imkk]] ⪰ 0), the rest of rotor i's im
    moved into link i−1's j (the two have one column: τ is unchanged). Rotor 1 sits on the base
    and shows only k_r² I_m: it keeps the description's gear ratio ``k_r1``."""
    index = {name: k for k, name in enumerate(names)}
    v = [{f: float(pi[index[f"{f}{j}"]]) if f"{f}{j}" in index else 0.0
          for f in (*PLANAR_FIELDS, *FRICTION_FIELDS)} for j in range(1, m + 1)]
    rotors = []
    for i, link in enumerate(v):
        if i == 0:
            rotors.append((link["imkk"] / k_r1 ** 2, k_r1))
            continue
        I_m = link["imk"] ** 2 / link["imkk"]
        v[i - 1]["j"] += link["im"] - I_m
        rotors.append((I_m, link["imkk"] / link["imk"]))
    return [{"l": link["mx"] / link["m"], "m_l": link["m"],
             "I_l": link["j"] - link["mx"] ** 2 / link["m"], "m_m": link["mm"], "I_m": I_m,
             "k_r": k_r, "damping": _nonneg(link["fv"]), "friction": _nonneg(link["fc"])}
            for link, (I_m, k_r) in zip(v, rotors, strict=True)]


def pseudo_inertia_eigenvalues(names: tuple[str, ...], pi: np.ndarray, m: int,
                               family: str = "chain") -> np.ndarray:
    """The smallest eigenvalue of every body's pseudo-inertia, shape (m,): ≥ 0 (to the solver's
    tolerance) for a physical parameter set (a planar arm: the smaller of its link's
    [[m, mx], [mx, j]] and its rotor's [[im, imk], [imk, imkk]])."""
    index = {name: k for k, name in enumerate(names)}
    out = []
    for j in range(1, m + 1):
        v = {f: pi[index[f"{f}{j}"]] for f in _fields(family)}
        if family != "chain":
            out.append(min(np.linalg.eigvalsh([[v["m"], v["mx"]], [v["mx"], v["j"]]])[0],
                           np.linalg.eigvalsh([[v["im"], v["imk"]], [v["imk"], v["imkk"]]])[0]))
            continue
        I_o = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
        J = np.zeros((4, 4))
        J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
        J[:3, 3] = J[3, :3] = [v["mx"], v["my"], v["mz"]]
        J[3, 3] = v["m"]
        out.append(np.linalg.eigvalsh(J)[0])
    return np.array(out)


def bodies(names: tuple[str, ...], pi: np.ndarray, m: int) -> list[dict]:
    """Per joint: the body (mass, com (3), inertia about the com [ixx, ixy, ixz, iyy, iyz,
    izz]), armature and friction of standard values ``pi`` (a massless body keeps com 0). A
    value that must be ≥ 0 and is negative by less than the solver's tolerance (1e-10) is 0;
    one more negative is kept, and the description refuses it."""
    nonneg = _nonneg
    index = {name: k for k, name in enumerate(names)}
    out = []
    for j in range(1, m + 1):
        v = {f: float(pi[index[f"{f}{j}"]]) if f"{f}{j}" in index else 0.0
             for f in (*CHAIN_FIELDS, *FRICTION_FIELDS)}
        mass = nonneg(v["m"])
        c = np.array([v["mx"], v["my"], v["mz"]]) / mass if mass > 0 else np.zeros(3)
        I_o = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
        Ic = I_o - mass * (c @ c * np.eye(3) - np.outer(c, c))
        out.append({"mass": mass, "com": c.tolist(),
                    "inertia": [Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]],
                    "armature": nonneg(v["ia"]), "damping": nonneg(v["fv"]),
                    "friction": nonneg(v["fc"]),
                    **({"rotor_coupling": float(pi[index[f"rc{j}"]])}
                       if f"rc{j}" in index else {})})
    return out
