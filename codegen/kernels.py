"""The kernel set of a model, built from its symbolic derivation into the IR of
:mod:`codegen.ir`: dynamics, observer, the registry's step kernels (with their fault guards and
value checks), then the lumped vector's kernel and every kernel's lumped twin.
"""

from __future__ import annotations

import copy

import sympy as sp

from codegen import laws
from codegen.controllers import OBSERVER_GAINS, Controller, controllers_for, trackers_for
from codegen.ir import Check, Guard, Intermediates, Kernel, flat, ldl, ldl_inverse, ldl_solve, vec
from codegen.lumping import lump
from codegen.model import Dynamics
from ftsm_fast.core.parameters import COULOMB_SLOPE


def value_checks(ctrl: Controller, gains: dict[str, sp.Symbol], params: list[sp.Symbol],
                 param_kinds: tuple[str, ...], dt: sp.Symbol,
                 t: sp.Symbol | None = None) -> tuple[Check, ...]:
    """The registry's gain ranges, physical parameters (by
    :data:`~ftsm_fast.core.validation.PARAM_KINDS`), dt > 0 and t >= 0 (the time since the run
    started: before it, the surfaces' exponential offsets grow without bound) as checks on
    kernel inputs."""
    out = []

    def bounds(value, g) -> None:
        for side, strict, loose in (("low", "gt", "ge"), ("high", "lt", "le")):
            b = getattr(g, side)
            if b is None:
                continue
            bound = gains[b] if isinstance(b, str) else sp.Float(b)
            out.append(Check(strict if getattr(g, f"{side}_open") else loose, value, bound))

    for g in ctrl.gains:
        if g.kind == "odd_rational":
            num, den = gains[f"{g.name}_num"], gains[f"{g.name}_den"]
            out += [Check("integer", num), Check("ge", den, sp.Integer(1)), Check("odd", den)]
            bounds(num / den, g)
        elif g.kind == "choice":
            out += [Check("integer", gains[g.name]),
                    Check("ge", gains[g.name], sp.Float(min(g.choices))),
                    Check("le", gains[g.name], sp.Float(max(g.choices)))]
        else:
            bounds(gains[g.name], g)
    for sym, kind in zip(params, param_kinds, strict=True):
        if kind != "real":
            out.append(Check("gt" if kind == "positive" else "ge", sym, sp.Integer(0)))
    out.append(Check("gt", dt, sp.Integer(0)))
    if t is not None:
        out.append(Check("ge", t, sp.Integer(0)))
    return tuple(out)


class KernelBuilder:
    """Builds every kernel of one model from the symbolic derivation."""

    def __init__(self, model: Dynamics) -> None:
        self.model = model
        self.m = model.m
        self.active = list(model.spec.active)
        self.passive = list(model.spec.passive)
        self.n = len(self.active)
        # Kernel argument symbols. The model's own symbols are substituted by array entries.
        self.q, self.qd = vec("q", self.m), vec("qd", self.m)
        self.params = vec("params", len(model.params))
        self.to_args = dict(zip(list(model.q) + list(model.qd) + list(model.params),
                                self.q + self.qd + self.params, strict=True))

    # -- shared pieces --------------------------------------------------------------------------
    def _in_args(self, chain: Intermediates, *matrices: sp.Matrix, sub: dict | None = None,
                 defs: list | None = None):
        """``matrices`` of the model in kernel arguments: the model's own intermediates they
        need (:attr:`Dynamics.defs`, then ``defs``) go into ``chain`` first, under ``sub``
        (default: the model's symbols → the kernel's argument entries)."""
        sub = dict(self.to_args if sub is None else sub)
        needed = {s for M in matrices for e in M for s in e.free_symbols}
        used = []
        for sym, expr in reversed(self.model.defs + (defs or [])):
            if sym in needed:
                used.append((sym, expr))
                needed |= expr.free_symbols
        for sym, expr in reversed(used):
            sub[sym] = chain.define(sym, expr.xreplace(sub))
        return [M.xreplace(sub) for M in matrices]

    def _dynamics(self, chain: Intermediates, qd_used: list[sp.Symbol] | None = None):
        """B, n = C q̇ + g (with q̇ := qd_used) as chained definitions, and the LDLᵀ of B."""
        sub = dict(self.to_args)
        if qd_used is not None:
            sub.update(dict(zip(self.model.qd, qd_used, strict=True)))
        B, bias = self._in_args(chain, self.model.B, self.model.bias, sub=sub)
        B = chain.matrix("b", B)
        nb = chain.vector("n", list(bias))
        L, D = ldl(chain, B, "B")
        return B, nb, L, D

    def _schur(self, chain: Intermediates, B: sp.Matrix) -> sp.Matrix:
        """S = M0⁻¹ = B_aa − B_ap B_pp⁻¹ B_pa (the inverse of a principal block of B⁻¹)."""
        a, p = self.active, self.passive
        Baa = B.extract(a, a)
        if not p:
            return Baa
        Bpp, Bpa = B.extract(p, p), B.extract(p, a)
        Lp, Dp = ldl(chain, Bpp, "P")
        X = sp.Matrix.hstack(*[ldl_solve(chain, Lp, Dp, Bpa[:, j], f"P{j}")
                               for j in range(len(a))])
        return chain.matrix("S", Baa - Bpa.T * X)

    def _rcond(self, chain: Intermediates, S: sp.Matrix, tag: str) -> sp.Expr:
        """min LDLᵀ pivot / max diagonal of SPD S: never below 1/cond(S), so a value under
        RCOND_MIN proves cond(S) > 1/RCOND_MIN (no false faults), scale-free and cheap."""
        _, D = ldl(chain, S, tag)
        return sp.Min(*D) / sp.Max(*[S[i, i] for i in range(S.rows)]) if S.rows > 1 else \
            sp.Integer(1)

    # -- dynamics kernels ------------------------------------------------------------------------
    def dynamics_kernels(self) -> list[Kernel]:
        qp = [("q", self.q), ("params", self.params)]
        qqp = [("q", self.q), ("qd", self.qd), ("params", self.params)]
        model = self.model

        def direct(name: str, doc: str, args, M: sp.Matrix) -> Kernel:
            c = Intermediates("_")
            (M,) = self._in_args(c, M)
            return Kernel(name, doc, args, [("out", flat(M))], c.defs)

        out = [direct("mass_matrix", "B(q), eq. 1 (row-major m×m).", qp, model.B)]
        c = Intermediates("_")
        B, _, L, D = self._dynamics(c)
        c.defs = [d for d in c.defs if not str(d[0]).startswith("_n")]
        out.append(Kernel("mass_matrix_inv", "B(q)⁻¹ via LDLᵀ (row-major m×m).", qp,
                          [("out", flat(ldl_inverse(c, L, D, "I")))], c.defs))
        out.append(direct("coriolis", "C(q, q̇) from Christoffel symbols (row-major m×m).", qqp,
                          model.C))
        out.append(direct("gravity", "g(q).", qp, model.g))
        out.append(direct("bias", "n(q, q̇) = C q̇ + g (eq. 4).", qqp, model.bias))
        c = Intermediates("_")
        _, nb, L, D = self._dynamics(c)
        f_doc = "f(q, q̇) = −B⁻¹ n (eq. 6)."
        out.append(Kernel("f", f_doc, qqp, [("out", list(-ldl_solve(c, L, D, nb, "F")))], c.defs,
                          formulation="ldl"))
        c = Intermediates("_")
        u = vec("u", self.m)
        _, nb, L, D = self._dynamics(c)
        acc = ldl_solve(c, L, D, sp.Matrix(u) - nb, "F")
        fd_doc = "q̈ = B⁻¹ (u − n) for joint torques u (m)."
        fd_args = [("q", self.q), ("qd", self.qd), ("u", u), ("params", self.params)]
        out.append(Kernel("forward_dynamics", fd_doc, fd_args, [("out", list(acc))], c.defs,
                          formulation="ldl"))
        if model.forward_dynamics is not None:  # the recursive route beside it
            out += [self._articulated("f", f_doc, qqp, [sp.Integer(0)] * self.m),
                    self._articulated("forward_dynamics", fd_doc, fd_args, u)]
        out.append(self._inverse_dynamics())
        c = Intermediates("_")
        B, _, L, D = self._dynamics(c)
        c.defs = [d for d in c.defs if not str(d[0]).startswith("_n")]
        Binv = ldl_inverse(c, L, D, "I")
        blocks = model.blocks(Binv)
        out.append(Kernel("M0", "M0 = B⁻¹[active, active] (eqs. 7–8; row-major n×n).", qp,
                          [("out", flat(blocks["M0"]))], c.defs))
        out.append(Kernel("Mprime", "M′ = B⁻¹[:, active] (eq. 51; row-major m×n).", qp,
                          [("out", flat(blocks["Mprime"]))], list(c.defs)))
        return out

    def _articulated(self, name: str, doc: str, args, tau) -> Kernel:
        """Kernel ``name`` by the derivation's articulated-body algorithm at joint forces
        ``tau`` (the kernel's u, or zeros for f)."""
        own, expr, defs = self.model.forward_dynamics
        c = Intermediates("_")
        sub = dict(self.to_args) | dict(zip(own, tau, strict=True))
        (acc,) = self._in_args(c, expr, sub=sub, defs=defs)
        return Kernel(name, doc, args, [("out", list(acc))], c.defs, formulation="aba")

    def _inverse_dynamics(self) -> Kernel:
        """τ = B q̈ + n: the derivation's Newton–Euler where it has one, else the product."""
        qdd = vec("qdd", self.m)
        c = Intermediates("_")
        if self.model.inverse_dynamics is None:
            tau = self._in_args(c, self.model.B * sp.Matrix(qdd) + self.model.bias)[0]
        else:
            own, expr, defs = self.model.inverse_dynamics
            sub = dict(self.to_args) | dict(zip(own, qdd, strict=True))
            (tau,) = self._in_args(c, expr, sub=sub, defs=defs)
        return Kernel("inverse_dynamics", "τ = B(q) q̈ + n(q, q̇): the joint torques of an"
                      " acceleration qdd (m), friction not included.",
                      [("q", self.q), ("qd", self.qd), ("qdd", qdd), ("params", self.params)],
                      [("out", list(tau))], c.defs)

    # -- braked case: observer + laws 31/44 and baselines, one control sample each -------------
    def _braked_inputs(self, ctrl: Controller):
        n = self.n
        t, dt = sp.Symbol("t", real=True), sp.Symbol("dt", real=True)
        g = vec("gains", len(ctrl.gain_vector))
        ins = [("t", [t]), ("q", self.q), ("qd", self.qd), ("state", vec("state", 2 * n)),
               ("q_ref", vec("q_ref", n)), ("qd_ref", vec("qd_ref", n)),
               ("qdd_ref", vec("qdd_ref", n)), ("e0", vec("e0", n)), ("gains", g),
               ("params", self.params), ("dt", [dt])]
        return ins, dict(zip(ctrl.gain_vector, g, strict=True)), t, dt

    def _errors(self, chain: Intermediates, q_ref, qd_ref, joints) -> tuple[sp.Matrix, sp.Matrix]:
        """e = q − q_d and ė = q̇ − q̇_d of the tracked joints, as named intermediates: the
        measured error is formed first, so s = e − e(0)e^(−φt) rounds the same in every backend."""
        e = [chain.let(f"e{k}", self.q[i] - q_ref[k]) for k, i in enumerate(joints)]
        ed = [chain.let(f"ed{k}", self.qd[i] - qd_ref[k]) for k, i in enumerate(joints)]
        return sp.Matrix(e), sp.Matrix(ed)

    def _paper_model(self, chain: Intermediates):
        """M0⁻¹ (Schur complement) and f_a = (−B⁻¹ n)_a: the paper's blocks of B⁻¹."""
        B, nb, L, D = self._dynamics(chain)
        f = -ldl_solve(chain, L, D, nb, "F")
        return self._schur(chain, B), sp.Matrix([f[i] for i in self.active])

    def _locked_model(self, chain: Intermediates):
        """M0⁻¹ = B_aa and f_a = −B_aa⁻¹ n_a(q, [q̇_a, 0]): a physically locked passive joint."""
        a = self.active
        qd_locked = [self.qd[i] if i in a else sp.Integer(0) for i in range(self.m)]
        B, nb, _, _ = self._dynamics(chain, qd_locked)
        S = B.extract(a, a)
        La, Da = ldl(chain, S, "A")
        return S, -ldl_solve(chain, La, Da, sp.Matrix([nb[i] for i in a]), "F")

    def braked_step_kernel(self, ctrl: Controller) -> Kernel:
        """One sample of observer + braked law ``ctrl``; inputs and outputs are those of ``step``.

        Outputs: u (n), state_next = [z_next, δ] (2n: δ is kept for the backward difference of
        δ̇), diag in the registry's layout (``ctrl.diag``), fault. The observer state advances by
        explicit Euler of ż = D̂ + f + M0 u over the sample (M0 u = v).
        """
        law = laws.BRAKED_LAWS[ctrl.law]
        ins, gains, t, dt = self._braked_inputs(ctrl)
        arg = dict(ins)
        n, kind, width = self.n, ctrl.switching, gains.get("width")
        c = Intermediates("_")
        S, f_a = (self._locked_model if ctrl.assumes == "locked" else self._paper_model)(c)
        z, delta_prev = sp.Matrix(arg["state"][:n]), sp.Matrix(arg["state"][n:])
        qd_a = sp.Matrix([self.qd[i] for i in self.active])
        e, ed = self._errors(c, arg["q_ref"], arg["qd_ref"], self.active)
        delta, Dhat = laws.observer(z, qd_a, gains["eps0"], gains["eps1"], kind, width, dt)
        delta = c.vector("delta", delta)
        Dhat = c.vector("Dhat", Dhat)
        terms = laws.Terms(e=e, ed=ed, e0=sp.Matrix(arg["e0"]), t=t, f=f_a,
                           qdd_d=sp.Matrix(arg["qdd_ref"]), Dhat=Dhat,
                           delta_dot=gains["delta_dot_mode"] * (delta - delta_prev) / dt,
                           gains=gains)
        s, sd = (c.vector(name, x) for name, x in zip(("s", "sd"), law.surface(terms),
                                                       strict=True))
        sigma = c.vector("sigma", law.manifold(s, sd, gains))
        reach = (c.vector("reach", laws.reaching_law(sigma, gains["eps0"], gains["alpha1"],
                                                     kind, width, dt)) if law.reaches else None)
        v = c.vector("v", law.acceleration(terms, s, sd, reach))
        u = S * v
        rcond = self._rcond(c, S, "R")
        named = {"s": s, "sd": sd, "sigma": sigma, "delta": delta, "Dhat": Dhat, "v": v,
                 "rcond": [rcond]}
        return self._step(ctrl, ins, c, gains, dt, u, list(z + dt * (Dhat + f_a + v)) +
                          list(delta), named, rcond)

    def _step(self, ctrl: Controller, ins, chain: Intermediates, gains, dt, u, state_next,
              named: dict, rcond) -> Kernel:
        """A guarded step kernel: outputs u, state_next, the registry's diagnostics (picked by
        name from ``named``) and the conditioning measure; safe values and value checks."""
        outs = [("u", list(u)), ("state_next", list(state_next)),
                ("diag", [x for block in ctrl.diag for x in named[block]]), ("rcond", [rcond])]
        return Kernel(ctrl.name, f"One control sample: {ctrl.doc}; fault-guarded.", ins, outs,
                      chain.defs, scalar_inputs=("t", "dt"), guard=Guard(
                          finite_inputs=tuple(nm for nm, _ in ins), rcond_output="rcond",
                          safe={"u": 0.0, "state_next": ("state",), "diag": 0.0},
                          checks=value_checks(ctrl, gains, self.params,
                                              self.model.spec.param_kinds, dt, ins[0][1][0])))

    def observer_kernel(self) -> Kernel:
        n, a = self.n, self.active
        z, u, dt = vec("z", n), vec("u", n), sp.Symbol("dt", real=True)
        g = vec("gains", len(OBSERVER_GAINS))
        c = Intermediates("_")
        _, nb, L, D = self._dynamics(c)
        f = -ldl_solve(c, L, D, nb, "F")
        Binv = ldl_inverse(c, L, D, "I")
        M0 = self.model.blocks(Binv)["M0"]
        qd_a = sp.Matrix([self.qd[i] for i in a])
        delta, Dhat = laws.observer(sp.Matrix(z), qd_a, g[0], g[1])
        zdot = Dhat + sp.Matrix([f[i] for i in a]) + M0 * sp.Matrix(u)
        return Kernel("observer", "TSM disturbance observer eqs. 16–18, explicit Euler sample.",
                      [("q", self.q), ("qd", self.qd), ("z", z), ("u", u), ("gains", g),
                       ("params", self.params), ("dt", [dt])],
                      [("z_next", list(sp.Matrix(z) + dt * zdot)), ("Dhat", list(Dhat)),
                       ("delta", list(delta))], c.defs, scalar_inputs=("dt",))

    # -- no-brake case: law 58 --------------------------------------------------------------------
    def free_step_kernel(self, ctrl: Controller) -> Kernel:
        m = self.m
        t, dt = sp.Symbol("t", real=True), sp.Symbol("dt", real=True)
        g = vec("gains", len(ctrl.gain_vector))
        gains = dict(zip(ctrl.gain_vector, g, strict=True))
        h1 = sp.Symbol("state_0", real=True)  # ĥ1, the controller's one state
        q_ref, qd_ref, qdd_ref, e0 = (vec(x, m) for x in ("q_ref", "qd_ref", "qdd_ref", "e0"))
        ins = [("t", [t]), ("q", self.q), ("qd", self.qd), ("state", [h1]), ("q_ref", q_ref),
               ("qd_ref", qd_ref), ("qdd_ref", qdd_ref), ("e0", e0), ("gains", g),
               ("params", self.params), ("dt", [dt])]
        c = Intermediates("_")
        _, nb, L, D = self._dynamics(c)
        f = -ldl_solve(c, L, D, nb, "F")
        Binv = ldl_inverse(c, L, D, "I")
        Mp = c.matrix("Mp", self.model.blocks(Binv)["Mprime"])
        e, ed = self._errors(c, q_ref, qd_ref, range(m))
        s1, sd1 = (c.vector(name, x) for name, x in zip(
            ("s", "sd"), laws.surface(e, ed, sp.Matrix(e0), gains["phi"], t), strict=True))
        sigma = c.vector("sigma", [laws.sigma3(s1[i], sd1[i], gains["k3"], gains["k4"],
                                               gains["gamma_pp"]) for i in range(m)])
        offset = laws.surface_accel_offset(sp.Matrix(e0), gains["phi"], t)
        w = c.vector("w", laws.law58_w(s1, sd1, f, sp.Matrix(qdd_ref), offset, sigma, h1, gains))
        # Least-squares u3 = (M′ᵀM′)⁻¹ M′ᵀ w (M′ has full column rank n).
        G = c.matrix("G", Mp.T * Mp)
        Lg, Dg = ldl(c, G, "G")
        u = ldl_solve(c, Lg, Dg, Mp.T * w, "U")
        state_next = h1 + dt * laws.h1_rate(sigma, gains["k4"])
        rcond = self._rcond(c, G, "R")
        named = {"s1": s1, "sd1": sd1, "sigma3": sigma, "w": w, "rcond": [rcond]}
        return self._step(ctrl, ins, c, gains, dt, u, [state_next], named, rcond)

    # -- trajectory trackers: full state through one actuator -----------------------------------
    def tracker_kernel(self, ctrl: Controller) -> Kernel:
        """One sample of a tracker (:data:`~codegen.controllers.TRACKERS`): the TSM observer on
        every joint and the coupled surface's law (:func:`codegen.laws.tracker_u`).

        Inputs: t, q, qd (m), state = z (m), q_ref, qd_ref, qdd_ref (m), k_ref (2m: the
        surface row [K_q, K_v] at t), u_ref (1: the trajectory's torque), phase (1: 0 along the
        trajectory, 1 after it), friction (2m: b and cf of each joint, the plant's nominal
        b q̇ + cf atan(100 q̇) in the law's drift f), gains, params, dt. Outputs: u (1),
        state_next = z of the next sample (explicit Euler of ż = D̂ + f + b u), diag
        (``ctrl.diag``), rcond: the
        surface's normalised input gain K_v·b / (‖K_v‖ ‖b‖), fault 2 below rcond_min (σ has
        lost its grip on the actuator), 1 where the linear feedback acts.

        The gain ``feedback`` f ∈ {0, 1, 2} weighs the linear feedback u_ref − K x̃ against the
        NFTSM law by w = phase f (2 − f) + f (f − 1)/2: 0 (f = 0), the phase (f = 1: the LQR
        catch after the trajectory), 1 (f = 2: TVLQR throughout).
        """
        m, a = self.m, self.active[0]
        t, dt = sp.Symbol("t", real=True), sp.Symbol("dt", real=True)
        g = vec("gains", len(ctrl.gain_vector))
        gains = dict(zip(ctrl.gain_vector, g, strict=True))
        z = vec("state", m)
        q_ref, qd_ref, qdd_ref = (vec(x, m) for x in ("q_ref", "qd_ref", "qdd_ref"))
        k_ref = vec("k_ref", 2 * m)
        u_ref, phase = sp.Symbol("u_ref_0", real=True), sp.Symbol("phase_0", real=True)
        fr = vec("friction", 2 * m)
        ins = [("t", [t]), ("q", self.q), ("qd", self.qd), ("state", z), ("q_ref", q_ref),
               ("qd_ref", qd_ref), ("qdd_ref", qdd_ref), ("k_ref", k_ref), ("u_ref", [u_ref]),
               ("phase", [phase]), ("friction", fr), ("gains", g), ("params", self.params),
               ("dt", [dt])]
        c = Intermediates("_")
        _, nb, L, D = self._dynamics(c)
        joint_friction = sp.Matrix([fr[i] * self.qd[i] + fr[m + i] * sp.atan(
            COULOMB_SLOPE * self.qd[i]) for i in range(m)])
        f = c.vector("f", -ldl_solve(c, L, D, nb + joint_friction, "F"))
        unit = sp.Matrix([1 if i == a else 0 for i in range(m)])
        b = c.vector("b", ldl_solve(c, L, D, unit, "A"))
        e, ed = self._errors(c, q_ref, qd_ref, range(m))
        Kq, Kv = sp.Matrix(k_ref[:m]), sp.Matrix(k_ref[m:])
        p = c.let("p", (Kq.T * e)[0, 0])
        v = c.let("v", (Kv.T * ed)[0, 0])
        pd = c.let("pd", (Kq.T * ed)[0, 0])
        sigma = c.let("sigma", laws.coupled_surface(p, v, gains["k1"], gains["gamma_p"]))
        delta, Dhat = laws.observer(sp.Matrix(z), sp.Matrix(self.qd), gains["obs_eps0"],
                                    gains["obs_eps1"], "sat", gains["obs_width"])
        Dhat = c.vector("Dhat", gains["observer"] * Dhat)
        reach = c.let("reach", laws.reaching_law(sp.Matrix([sigma]), gains["eps0"],
                                                 gains["alpha1"], ctrl.switching,
                                                 gains["width"])[0])
        fb = gains["feedback"]
        w = c.let("w", phase * fb * (2 - fb) + fb * (fb - 1) / 2)
        # where the linear feedback acts alone (w = 1) the law's division is by 1, not K_v·b
        u_smc = laws.tracker_u(p, pd, Kv, f, b, Dhat, sp.Matrix(qdd_ref), reach, gains,
                               blend=w)
        u = c.let("u", (1 - w) * u_smc + w * (u_ref - p - v))
        rcond = (1 - w) * (Kv.T * b)[0, 0] / sp.sqrt((Kv.T * Kv)[0, 0] * (b.T * b)[0, 0]) + w
        named = {"surface": [sigma], "position_part": [p], "velocity_part": [v],
                 "Dhat": list(Dhat), "rcond": [rcond]}
        return self._step(ctrl, ins, c, gains, dt, [u], list(sp.Matrix(z) + dt * (
            Dhat + f + b * u)), named, rcond)

    def fully_actuated(self) -> KernelBuilder:
        """This builder with every joint active: the same arm before an actuator failed."""
        full = copy.copy(self)
        full.active, full.passive, full.n = list(range(self.m)), [], self.m
        return full

    def step_kernel(self, ctrl: Controller) -> Kernel:
        """The step kernel of ``ctrl``: law 58, or a braked law on this partition (on every
        joint for the fully actuated law, whose model is then the paper's with M0 = B⁻¹)."""
        if ctrl.free:
            return self.free_step_kernel(ctrl)
        if ctrl.full:
            return self.fully_actuated().braked_step_kernel(ctrl)
        return self.braked_step_kernel(ctrl)

    def raw_kernels(self) -> list[Kernel]:
        """Every kernel of the model that reads the raw parameters: dynamics (every formulation
        of a kernel that has several, :mod:`codegen.formulations`), observer, the registry's
        steps and trackers."""
        out = self.dynamics_kernels()
        out.append(self.observer_kernel())
        out += [self.step_kernel(ctrl) for ctrl in controllers_for(tuple(self.passive))]
        out += [self.tracker_kernel(ctrl) for ctrl in trackers_for(self.m, tuple(self.active))]
        return out

    def lumped_kernels(self, kernels: list[Kernel]) -> list[Kernel]:
        """The lumped vector's kernel and the lumped twin of each of ``kernels`` (one
        formulation per name: the vector holds what those twins read, nothing more;
        :mod:`codegen.lumping`)."""
        return lump(kernels, self.params)

    def all_kernels(self) -> list[Kernel]:
        """:meth:`raw_kernels`, then the lumped kernels of the first formulation of each."""
        raw = self.raw_kernels()
        first = [k for i, k in enumerate(raw) if all(o.name != k.name for o in raw[:i])]
        return raw + self.lumped_kernels(first)
