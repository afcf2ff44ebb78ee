"""The controller registry: every step kernel the generator builds, as data.

Each :class:`Controller` names its law (the paper's equation), the switching function of its
observer and reaching law, the plant model it assumes, and its gains with defaults, units and the
ranges the law's proof needs. The kernel builders loop over :data:`CONTROLLERS`; the build writes
the registry into ``manifest.json`` and ``c/<model>_model.h``, and everything downstream (gain
vectors, simulator, MuJoCo, FMU, C example, benchmarks, tests) reads it from there. Changing a
default gain or adding a controller is an edit of this module alone.

Defaults are the paper's Section IV values where it states them (law 44: IV-A; law 58: IV-B);
every other default is our choice, marked "ours" in its ``doc``. This module imports no SymPy:
it is plain data.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Fault codes of every step kernel (``fault[0]``): (code, name, meaning). Whenever the code is
#: not 0 the command is u = 0 and the controller state is held.
FAULTS = (
    (0, "OK", "ok"),
    (1, "NONFINITE_INPUT", "non-finite input"),
    (2, "ILL_CONDITIONED", "ill-conditioned M0 (M'ᵀM' for law 58): min LDLᵀ pivot / max diagonal"
                           " below rcond_min"),
    (3, "NONFINITE_OUTPUT", "non-finite output"),
    (4, "BAD_SIZE", "an argument has the wrong length (only fault, and u if it fits, written)"),
    (5, "BAD_VALUE", "a gain, a model parameter, dt or t outside its admissible range (the"
                     " gains' ranges of the registry; masses, lengths, inertias, gear ratios > 0;"
                     " g0, f_s, f_d >= 0; dt > 0; t >= 0, the time since the run started)"),
)
(FAULT_OK, FAULT_NONFINITE_INPUT, FAULT_ILL_CONDITIONED, FAULT_NONFINITE_OUTPUT, FAULT_BAD_SIZE,
 FAULT_BAD_VALUE) = (code for code, _, _ in FAULTS)


@dataclass(frozen=True)
class Gain:
    """One gain: its vector name, the paper's symbol, default, unit and admissible range.

    ``low``/``high`` are numbers, ``None`` (unbounded) or the name of another gain of the same
    controller (e.g. α1 < ε1). ``kind`` is ``"real"``, ``"choice"`` (one of ``choices``) or
    ``"odd_rational"``: an exponent p/q with odd q (Remark 1), stored as two vector entries
    ``<name>_num`` and ``<name>_den``.
    """

    name: str
    symbol: str
    default: float
    unit: str
    doc: str
    low: float | str | None = 0.0
    high: float | str | None = None
    low_open: bool = True
    high_open: bool = True
    kind: str = "real"
    choices: tuple[float, ...] = ()

    @property
    def slots(self) -> tuple[str, ...]:
        """The names this gain occupies in the kernel's gain vector."""
        if self.kind == "odd_rational":
            return (f"{self.name}_num", f"{self.name}_den")
        return (self.name,)

    def to_json(self) -> dict:
        out = {"name": self.name, "symbol": self.symbol, "default": self.default,
               "unit": self.unit, "doc": self.doc, "kind": self.kind, "low": self.low,
               "high": self.high, "low_open": self.low_open, "high_open": self.high_open}
        if self.choices:
            out["choices"] = list(self.choices)
        return out


def _rational_default(num: int, den: int) -> float:
    return num / den


EPS0 = Gain("eps0", "ε0", 2.0, "1/s", "observer and reaching-law rate (eqs. 17, 46); paper IV-A")
EPS1 = Gain("eps1", "ε1", 5.2, "rad/s²", "observer switching gain, must exceed ‖D‖ (eq. 17); "
            "paper IV-A")
ALPHA1 = Gain("alpha1", "α1", 2.9, "rad/s²", "reaching-law switching gain α1 = ε1 − h with "
              "h > 0 (eq. 44), hence 0 < α1 < ε1; paper IV-A", high="eps1")
PHI = Gain("phi", "φ", 2.0, "1/s", "decay rate of the GSMC offset e(0)e^(−φt) (eqs. 29, 54); "
           "paper IV")
DELTA_DOT = Gain("delta_dot_mode", "—", 0.0, "—", "δ̇ in the law: 0 → δ̇ := 0 (D̂ alone), "
                 "1 → backward difference of δ over one sample (ours; the paper is silent)",
                 kind="choice", choices=(0.0, 1.0))
WIDTH = Gain("width", "w", 0.01, "units of σ and δ", "boundary-layer width of sat/tanh "
             "switching (ours)")
LAW44_GAINS = (
    EPS0, EPS1, ALPHA1,
    Gain("k1", "k1", 1.0, "rad^(1−γ')", "weight of |s|^γ' in σ2 (eq. 43); paper IV-A"),
    Gain("k2", "k2", 0.4, "s^η' rad^(1−η')", "weight of |ṡ|^η' in σ2 (eq. 43); paper IV-A"),
    Gain("gamma_p", "γ'", 5 / 3, "1", "exponent of |s| in σ2, 1 < γ' ≤ 2 (eq. 43); paper IV-A",
         low=1.0, high=2.0, high_open=False),
    Gain("eta_p", "η'", 1.0, "1", "exponent of |ṡ| in σ2, 0 < η' ≤ 1 (eq. 43); paper IV-A",
         low=0.0, high=1.0, high_open=False),
    PHI, DELTA_DOT,
)
LAW31_GAINS = (
    EPS0, EPS1, ALPHA1,
    Gain("mu1", "μ1", 1.0, "rad^(1−γ)", "weight of s^γ in σ1 (eq. 30); ours (= k1)"),
    Gain("mu2", "μ2", 0.4, "s^η rad^(1−η)", "weight of ṡ^η in σ1 (eq. 30); ours (= k2)"),
    Gain("gamma", "γ", _rational_default(5, 3), "1", "exponent of s in σ1, 1 < γ ≤ 2, an odd-"
         "denominator rational for a real power of s < 0 (Remark 1); ours 5/3 (= γ')",
         low=1.0, high=2.0, high_open=False, kind="odd_rational"),
    Gain("eta", "η", _rational_default(1, 1), "1", "exponent of ṡ in σ1, 0 < η ≤ 1, odd "
         "denominator (Remark 1); ours 1 (= η')", low=0.0, high=1.0, high_open=False,
         kind="odd_rational"),
    PHI, DELTA_DOT,
)
LAW58_GAINS = (
    Gain("k3", "k3", 5.0, "rad^(1−γ'')", "weight of |s1|^γ'' in σ3 (eq. 55); paper IV-B"),
    Gain("k4", "k4", 0.1, "s", "weight of ṡ1 in σ3 and adaptation rate of ĥ1 (eqs. 55, 56); "
         "paper IV-B"),
    Gain("gamma_pp", "γ''", 9 / 7, "1", "exponent of |s1| in σ3, 1 < γ'' ≤ 2 (eq. 55); paper IV-B",
         low=1.0, high=2.0, high_open=False),
    PHI,
)
SMC_GAINS = (EPS0, EPS1, ALPHA1,
             Gain("lam", "λ", 2.5, "1/s", "slope of the linear surface s = ė + λe; ours: 1/k2, "
                  "the slope of σ2's linear part"), DELTA_DOT)
CTC_GAINS = (EPS0, EPS1,
             Gain("kp", "K_p", 25.0, "1/s²", "PD stiffness; ours: ω_n² with ω_n = 5 rad/s"),
             Gain("kd", "K_d", 10.0, "1/s", "PD damping; ours: 2ζω_n with ζ = 1"), DELTA_DOT)


#: Every diagnostic a step kernel can output: name → (size, meaning). Size "joint" is one entry
#: per tracked joint (n for the braked laws, m for law 58), "1" a scalar.
DIAGNOSTICS = {
    "s": ("joint", "sliding variable: GSMC s = e − e(0)e^(−φt) (eq. 29); ė + λe for the SMC"
                   " baseline, e for CTC (rad)"),
    "sd": ("joint", "its derivative ṡ (eq. 32) (rad/s)"),
    "sigma": ("joint", "manifold: σ2 (eq. 43) for law 44, σ1 (eq. 30) for law 31, s for SMC,"
                       " 0 for CTC (rad)"),
    "delta": ("joint", "observer auxiliary variable δ = z − q̇ (eq. 16) (rad/s)"),
    "Dhat": ("joint", "disturbance estimate D̂ (eq. 18) (rad/s²)"),
    "v": ("joint", "acceleration the law demands, M0 u (rad/s²)"),
    "s1": ("joint", "GSMC surface s1 of every joint (eq. 54) (rad)"),
    "sd1": ("joint", "its derivative ṡ1 (eq. 60) (rad/s)"),
    "sigma3": ("joint", "manifold σ3 (eq. 55) (rad)"),
    "w": ("joint", "acceleration law 58 demands of M'u (rad/s²)"),
    "rcond": ("1", "conditioning of the matrix the law inverts (M0⁻¹; M'ᵀM' for law 58): min"
                   " LDLᵀ pivot / max diagonal; fault 2 below rcond_min; for the trajectory"
                   " tracker the input gain K_v·b / (‖K_v‖ ‖b‖) of its surface"),
    "surface": ("1", "the tracker's coupled NFTSM surface σ = p + k1|p|^γ' sign(p) + v (rad)"),
    "position_part": ("1", "its position part p = K_q(t)·e over every joint (rad)"),
    "velocity_part": ("1", "its velocity part v = K_v(t)·ė over every joint (rad)"),
}
#: The controller state's blocks (``state``/``state_next``) and what each holds, unit last.
STATE = {
    "z": "observer state z = q̇ + δ (eq. 16) (rad/s)",
    "delta_prev": "δ of the previous sample, for δ̇ by backward difference (rad/s)",
    "h1_hat": "adaptive estimate ĥ1 of law 58 (eq. 56) (rad/s²)",
}
BRAKED_DIAG = ("s", "sd", "sigma", "delta", "Dhat", "v", "rcond")
TRACKER_DIAG = ("surface", "position_part", "velocity_part", "Dhat", "rcond")
FREE_DIAG = ("s1", "sd1", "sigma3", "rcond")


@dataclass(frozen=True)
class Controller:
    """One step kernel: observer + law, one control sample, fault-guarded.

    ``law`` is ``"44"``, ``"31"``, ``"58"`` (the paper's equations) or a baseline ``"smc"`` /
    ``"ctc"``; ``switching`` is the switching function of the observer and the reaching law;
    ``assumes`` is the plant model the law is designed on: ``"paper"`` (eqs. 88–91: M0 is a block
    of B⁻¹), ``"locked"`` (a physically locked brake: M0⁻¹ = B_aa), ``"free"`` (no brake) or
    ``"full"`` (every joint driven, M0 = B⁻¹: the arm before an actuator fails) or
    ``"trajectory"`` (a tracker of :data:`TRACKERS`: the free plant driven along a full-state
    trajectory with its surface's gain schedule, one actuator).
    Braked controllers carry the state [z, δ_prev] (2n; 2m for ``"full"``), the free controller
    [ĥ1] (1), a tracker [z] (m); ``diag`` names the diagnostics each outputs, in order
    (:data:`DIAGNOSTICS`).
    """

    name: str
    law: str
    switching: str
    assumes: str
    gains: tuple[Gain, ...]
    doc: str
    diag: tuple[str, ...] = BRAKED_DIAG  # names in DIAGNOSTICS, in output order

    @property
    def free(self) -> bool:
        """True for the no-brake case (every joint tracked, passive ones through coupling)."""
        return self.assumes == "free"

    @property
    def gain_vector(self) -> tuple[str, ...]:
        """The kernel's gain vector, in order."""
        return tuple(slot for g in self.gains for slot in g.slots)

    @property
    def full(self) -> bool:
        """True for the fully actuated law: every joint driven and tracked."""
        return self.assumes == "full"

    @property
    def tracker(self) -> bool:
        """True for a trajectory tracker (:data:`TRACKERS`): its own kernel signature."""
        return self.assumes == "trajectory"

    def state_layout(self, m: int, n: int) -> list[tuple[str, int]]:
        """Controller state (``state`` in, ``state_next`` out): name and size of each block."""
        if self.free:
            return [("h1_hat", 1)]
        if self.tracker:
            return [("z", m)]
        driven = m if self.full else n
        return [("z", driven), ("delta_prev", driven)]

    def diag_layout(self, m: int, n: int) -> list[tuple[str, int]]:
        """Diagnostics output ``diag``: name and size of each block, in order."""
        joint = self.reference_size(m, n)
        return [(name, joint if DIAGNOSTICS[name][0] == "joint" else 1) for name in self.diag]

    def reference_size(self, m: int, n: int) -> int:
        """Length of q_ref, qd_ref, qdd_ref and e0: the tracked joints."""
        return m if self.free or self.full or self.tracker else n

    def to_json(self, m: int, n: int) -> dict:
        return {"law": self.law, "switching": self.switching, "assumes": self.assumes,
                "doc": self.doc, "gains": [g.to_json() for g in self.gains],
                "gain_vector": list(self.gain_vector),
                "state": [list(b) for b in self.state_layout(m, n)],
                "state_meaning": {name: STATE[name] for name, _ in self.state_layout(m, n)},
                "diag": [list(b) for b in self.diag_layout(m, n)],
                "diag_meaning": {name: DIAGNOSTICS[name][1] for name in self.diag},
                # the blocks with one entry per tracked (diag) or driven (state) joint, whatever
                # their size: a one-joint robot's s is one entry too
                "per_joint": [name for name in self.diag if DIAGNOSTICS[name][0] == "joint"]
                + [name for name, _ in self.state_layout(m, n) if name != "h1_hat"],
                "reference_size": self.reference_size(m, n)}


_OBS = "observer (eqs. 16–18)"
CONTROLLERS: tuple[Controller, ...] = (
    Controller("step", "44", "sign", "paper", LAW44_GAINS, f"{_OBS} + law 44"),
    Controller("step_sat", "44", "sat", "paper", LAW44_GAINS + (WIDTH,),
               f"{_OBS} + law 44, sat switching"),
    Controller("step_tanh", "44", "tanh", "paper", LAW44_GAINS + (WIDTH,),
               f"{_OBS} + law 44, tanh switching"),
    Controller("step_implicit", "44", "implicit", "paper", LAW44_GAINS,
               f"{_OBS} + law 44, implicit (Acary–Brogliato) switching"),
    Controller("step_locked", "44", "sign", "locked", LAW44_GAINS,
               f"{_OBS} + law 44 on a physically locked joint (M0⁻¹ = B_aa)"),
    Controller("law31", "31", "sign", "paper", LAW31_GAINS,
               f"{_OBS} + law 31 with real roots (Remark 1)"),
    Controller("baseline_smc", "smc", "sign", "paper", SMC_GAINS,
               "observer + conventional linear-surface SMC (baseline, not in the paper)"),
    Controller("baseline_ctc", "ctc", "sign", "paper", CTC_GAINS,
               "observer + computed-torque PD (baseline, not in the paper)"),
    Controller("step_full", "44", "sign", "full", LAW44_GAINS,
               f"{_OBS} + law 44 on the fully actuated arm (every joint driven and tracked,"
               " M0 = B⁻¹): the controller before an actuator fails"),
    Controller("step_free", "58", "sign", "free", LAW58_GAINS,
               "the no-brake law 58 with the adaptive bound ĥ1 (eq. 56), M'⁺ for M'ᵀ(M'M'ᵀ)⁻¹",
               diag=FREE_DIAG),
)

TRACKER_GAINS = (
    Gain("eps0", "ε0", 10.0, "1/s", "reaching-law rate, σ̇ = −ε0 σ − α1 sat(σ/w) (eq. 46's law);"
         " ours"),
    Gain("alpha1", "α1", 0.5, "rad/s", "reaching-law switching gain (eq. 46's α1); ours",
         low_open=False),
    Gain("width", "w", 0.05, "rad", "boundary-layer width of the reaching law's sat (ours)"),
    Gain("k1", "k1", 0.0, "rad^(1−γ')", "weight of |p|^γ' sign(p) in σ (eq. 43's k1 term on the"
         " coupled position part p); ours: 0, the linear surface", low_open=False),
    Gain("gamma_p", "γ'", 5 / 3, "1", "exponent of |p| in σ, 1 < γ' ≤ 2 (eq. 43); paper IV-A",
         low=1.0, high=2.0, high_open=False),
    Gain("observer", "—", 1.0, "—", "1: the TSM observer's D̂ (eqs. 16–18) on every joint enters"
         " the law; 0: D̂ := 0 (the ablation without observer)", kind="choice",
         choices=(0.0, 1.0)),
    Gain("obs_eps0", "ε0 (observer)", 20.0, "1/s", "observer rate of D̂ = −ε0 δ − ε1 sat(δ/w_o)"
         " (eq. 18); ours"),
    Gain("obs_eps1", "ε1 (observer)", 0.5, "rad/s²", "observer switching gain (eq. 18); ours",
         low_open=False),
    Gain("obs_width", "w_o", 0.1, "rad/s", "boundary-layer width of the observer's sat (ours)"),
    Gain("feedback", "—", 0.0, "—", "0: the NFTSM law throughout, its balancer the same law on"
         " the held upright LQR row; 1: the NFTSM law along the trajectory, then the LQR catch"
         " u = −K x̃ once its phase input is 1 (after the trajectory's end); 2: TVLQR"
         " u = u_ref − K x̃ throughout (the ablation)", kind="choice", choices=(0.0, 1.0, 2.0)),
)
#: Trajectory trackers: full-state tracking through one actuator along a trajectory with a
#: time-varying surface row K(t) = [K_q, K_v] (the swing-up of an underactuated arm). Their
#: kernel reads the schedule beside the reference, so they are not step kernels: the step's
#: consumers (C ABI, FMU, plugins) do not take them (``manifest.json["trackers"]``).
TRACKERS: tuple[Controller, ...] = (
    Controller("track_nftsm", "nftsm_tv", "sat", "trajectory", TRACKER_GAINS,
               "TSM observer (eqs. 16–18) on every joint + the coupled NFTSM surface"
               " σ = p + k1|p|^γ' sign(p) + v, p = K_q(t)·e, v = K_v(t)·ė, reaching law"
               " σ̇ = −ε0 σ − α1 sat(σ/w), through the one actuator", diag=TRACKER_DIAG),
)
BY_NAME = {c.name: c for c in CONTROLLERS + TRACKERS}
#: The observer kernel's gains (not a controller: it is the observer alone).
OBSERVER_GAINS = (EPS0, EPS1)


def controllers_for(passive: tuple[int, ...]) -> tuple[Controller, ...]:
    """The controllers a model gets: the braked ones always (with no passive joint they are the
    fully actuated laws, M0 = B⁻¹), the free one and the fully actuated law 44 (the arm before
    its passive joints' actuators failed) only when a joint is passive."""
    return tuple(c for c in CONTROLLERS if not (c.free or c.full) or passive)


def trackers_for(m: int, active: tuple[int, ...]) -> tuple[Controller, ...]:
    """The trackers a model gets: with one actuated joint of several (a pendubot, an acrobot)."""
    return TRACKERS if len(active) == 1 and m > 1 else ()
