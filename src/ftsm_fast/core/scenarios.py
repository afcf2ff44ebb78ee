"""The paper's Section IV scenarios, Lemma 1's convergence-time bound, and the run settings.

Values the paper leaves unstated are chosen here, each with its reason (docs/paper.md, "Values the
paper leaves unstated"):

* z(0) = q̇(0) + δ(0) with δ(0) = [1, 1]: the paper's own V3(0) = 6.38 / 3.3 uses δ(0) = [1, 1].
* ĥ1(0) = 0 (case B): the adaptive estimate starts from no knowledge of the bound.
* controller rate 10 kHz, plant RK4 with one step per sample (1e-4 s), 10 s per run: the top of a
  1–10 kHz loop; halving the RK4 step changes the trajectory by < 1e-8 rad (a test checks it).
* δ̇ := 0 (delta_dot_mode 0): see :mod:`codegen.laws`; the backward difference is an option.
* g0 = 9.81 m/s² (the paper prints only "g"); a3 = 1 m (never enters a printed entry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ftsm_fast.core.validation import integer, number, shown

TWO_PI = 2.0 * math.pi
H_A = 2.3  # the disturbance bound h of Assumption 2 (α1 = ε1 − h), Section IV-A
SWITCHING = {"sign": "step", "sat": "step_sat", "tanh": "step_tanh", "implicit": "step_implicit"}
DEFAULTS = dict(rate=10_000.0, substeps=1, duration=10.0)
#: Bounds of a run's settings, checked before any work: a controller rate up to 1 MHz, up to 1000
#: RK4 steps per sample, at most MAX_SAMPLES recorded samples (about 0.5 GB for arm3) and at most
#: MAX_RK4_STEPS plant steps in all (about 2 minutes here): one run is bounded in memory and time.
MAX_RATE = 1e6
MAX_SUBSTEPS = 1000
MAX_SAMPLES = 2_000_000
MAX_RK4_STEPS = 200_000_000


def sample_count(duration: float, rate: float) -> int:
    """Samples in ``duration`` s at ``rate`` Hz: duration·rate rounded half up (as C's lround)."""
    return math.floor(duration * rate + 0.5)


def run_settings(rate: float | None = None, substeps: int | None = None,
                 duration: float | None = None) -> dict:
    """Validated run settings; None takes the default (0 is refused, never read as "default").

    Raises ValueError naming the setting: rate (Hz) and duration (s) finite and > 0, substeps an
    integer in 1..MAX_SUBSTEPS, and between 1 and MAX_SAMPLES samples.
    """
    rate = DEFAULTS["rate"] if rate is None else rate
    substeps = DEFAULTS["substeps"] if substeps is None else substeps
    duration = DEFAULTS["duration"] if duration is None else duration
    rate = number("rate (Hz)", rate, kind="positive", high=MAX_RATE, error=ValueError)
    duration = number("duration (s)", duration, kind="positive", error=ValueError)
    substeps = integer("substeps", substeps, 1, MAX_SUBSTEPS, error=ValueError)
    samples = sample_count(duration, rate)
    if samples < 1:
        raise ValueError(f"duration = {duration:g} s is shorter than one sample at rate"
                         f" {rate:g} Hz")
    if samples > MAX_SAMPLES:
        raise ValueError(f"duration = {duration:g} s at rate {rate:g} Hz is {samples:.3g} samples;"
                         f" at most {MAX_SAMPLES:.3g} are recorded in one run")
    if samples * substeps > MAX_RK4_STEPS:
        raise ValueError(f"{samples:.3g} samples × {substeps} substeps is {samples * substeps:.3g}"
                         f" RK4 steps; at most {MAX_RK4_STEPS:.3g} in one run (fewer substeps or"
                         " a shorter run)")
    return dict(rate=float(rate), substeps=substeps, duration=float(duration))


def sine(amp: float = 1.0, omega: float = TWO_PI, phase: float = 0.0, offset: float = 0.0):
    """q_d(t) = amp sin(ω t + phase) + offset (cos is a phase of π/2, a constant has amp 0)."""
    return (amp, omega, phase, offset)


@dataclass(frozen=True)
class Scenario:
    """One of the paper's simulations."""

    name: str
    title: str
    figures: str
    free: bool
    q0: tuple[float, ...]
    ref: tuple[tuple[float, float, float, float], ...]
    tau: tuple[float, float, float]  # τ1(t) = amp cos(ω t) + offset
    gains: dict = field(default_factory=dict)  # overrides of the registry's defaults (none)
    plant: str = "paper"
    paper_t_bound: float | None = None
    delta0: tuple[float, ...] = (1.0, 1.0)
    h1_0: float = 0.0
    #: the initial velocity (default: at rest, as every scenario of the paper)
    qd_start: tuple[float, ...] | None = None
    #: a sampled reference (:func:`read_reference`) instead of the sines: shape (K, 1 + 3R),
    #: columns t, q_d, q̇_d, q̈_d of the tracked joints
    samples: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def qd0(self) -> tuple[float, ...]:
        return self.qd_start if self.qd_start is not None else (0.0,) * len(self.q0)

    @property
    def ref_table(self) -> np.ndarray:
        """The reference as the closed loop takes it: shape (4, R), rows amp, ω, phase, offset."""
        return np.array(self.ref, dtype=float).T

    def reference(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at time t (float: shapes (R,)) or times t (shape (N,): (N, R)):
        the closed loop's :func:`ftsm_fast.sim.closed_loop.reference_at`, operation for operation
        (libm's sin and cos, no fused multiply-add: the same bits, a test checks it), so this
        description module needs nothing of the runtime."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if self.samples is not None:  # the closed loop's sampled_at: linear, at rest outside
            R = (self.samples.shape[1] - 1) // 3
            ts = self.samples[:, 0]
            inside = (times >= ts[0]) & (times <= ts[-1])
            out = np.stack([np.column_stack([np.interp(times, ts, self.samples[:, 1 + b * R + i])
                                             * (1.0 if b == 0 else inside)
                                             for i in range(R)]) for b in range(3)])
            return tuple(o if np.ndim(t) else o[0] for o in out)
        out = np.zeros((3, times.size, len(self.ref)))
        for k, tk in enumerate(times.tolist()):
            for i, (amp, omega, phase, offset) in enumerate(self.ref):
                arg = omega * tk + phase
                sin = math.sin(arg)
                out[:, k, i] = (amp * sin + offset, amp * omega * math.cos(arg),
                                -amp * omega * omega * sin)
        return tuple(o if np.ndim(t) else o[0] for o in out)


SCENARIOS: dict[str, Scenario] = {
    "A1": Scenario("A1", "braked, law 44, tau1 = 1", "Figs. 2-4", False, (0.5, 0.0, 0.0),
                   (sine(), sine()), (0.0, 0.0, 1.0), paper_t_bound=0.62),
    "A2": Scenario("A2", "braked, law 44, tau1 = cos(0.2 pi t)", "Figs. 5-8", False,
                   (0.5, 0.5, 1.0), (sine(), sine(phase=math.pi / 2)),
                   (1.0, 0.2 * math.pi, 0.0), paper_t_bound=0.51),
    "B": Scenario("B", "no brake, law 58, tau1 = 0.5", "Figs. 9-12", True, (0.5, 0.0, 0.5),
                  (sine(), sine(), sine(amp=0.0, offset=1.0)), (0.0, 0.0, 0.5), plant="free"),
}


#: Defaults of the ``track`` scenario of any model: amplitude (rad, or m for a prismatic joint),
#: angular frequency (rad/s: a period of 4 s) and seconds per run; the home posture is q = 0.
TRACK = dict(amp=0.2, omega=0.5 * math.pi, duration=4.0)


def track(m: int, active: tuple[int, ...], brakes: tuple[bool, ...], *,
          amp: float | None = None, omega: float | None = None,
          home: tuple[float, ...] | None = None) -> Scenario:
    """Scenario ``track`` of any model: every active joint follows home_i + amp sin(ω t) from rest
    at home, no load τ1. With every passive joint braked, an A-type run on the plant a real
    brake is — the braked joint locked (``locked``), driven by law 44 on that plant
    (``step_locked``, :func:`ftsm_fast.sim.experiments.run_scenario`) — the paper's plant of eqs.
    88–91 (``--plant paper``) only on request; with none passive, law 44 on the robot; with a
    passive joint that has no brake, a B-type run (law 58 on the free plant, tracking every
    joint: the passive ones hold home).
    """
    amp = number("track: amp", TRACK["amp"] if amp is None else amp, kind="nonnegative",
                 error=ValueError)
    omega = number("track: omega", TRACK["omega"] if omega is None else omega,
                   kind="nonnegative", error=ValueError)
    if home is None:
        home = (0.0,) * m
    elif not isinstance(home, list | tuple | np.ndarray) or \
            (isinstance(home, np.ndarray) and home.ndim != 1) or len(home) != m:
        raise ValueError(f"track: home must be a list of {m} joint positions (one per joint),"
                         f" got {shown(home)}")
    home = tuple(number(f"track: home[{i}]", h.item() if isinstance(h, np.generic) else h,
                        error=ValueError) for i, h in enumerate(home))
    free = any(not brakes[i] for i in range(m) if i not in active)
    tracked = range(m) if free else active
    ref = tuple(sine(amp, omega, 0.0, home[i]) if i in active else sine(0.0, 0.0, 0.0, home[i])
                for i in tracked)
    return Scenario("track", f"every active joint tracks home + {amp:g} sin({omega:.4g} t)",
                    "no paper figure", free, home, ref, (0.0, 0.0, 0.0),
                    plant="free" if free else "locked" if len(active) < m else "paper",
                    delta0=(1.0,) * len(active))


#: The column names a reference file may use for joint i (1-based): DFKI's trajectory format
#: (``pos``, ``vel``, ``acc``) or ours (``q``, ``qd``, ``qdd``: what ``ftsm_fast excite`` writes).
REFERENCE_COLUMNS = (("pos", "q"), ("vel", "qd"), ("acc", "qdd"))


def read_reference(path, m: int, tracked: tuple[int, ...]) -> np.ndarray:
    """A reference from a CSV file: a ``time`` column (s, increasing) and per joint i
    (1-based, all ``m`` joints) its position ``pos<i>`` or ``q<i>``, velocity ``vel<i>`` or
    ``qd<i>`` and optionally acceleration ``acc<i>`` or ``qdd<i>`` (else the derivative of the
    velocity); other columns (DFKI's torques and gains) are ignored. Returns the samples of the
    ``tracked`` joints, shape (K, 1 + 3R) (:attr:`Scenario.samples`); every error names the file
    and the column."""
    from pathlib import Path

    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise ValueError(f"--reference {path}: cannot read it ({exc.strerror})") from None
    header = [h.strip() for h in (lines[0] if lines else "").split(",")]

    def column(names: tuple[str, ...], i: int, required: bool) -> int | None:
        found = [header.index(f"{n}{i}") for n in names if f"{n}{i}" in header]
        if len(found) > 1:
            raise ValueError(f"--reference {path}: both {' and '.join(f'{n}{i}' for n in names)}:"
                             " which is the reference? keep one")
        if not found and required:
            wanted = " or ".join(f"{n}{i}" for n in names)
            raise ValueError(f"--reference {path}: no column {wanted} (columns:"
                             f" {', '.join(header)})")
        return found[0] if found else None
    if "time" not in header:
        raise ValueError(f"--reference {path}: no column 'time' (columns: {', '.join(header)})")
    cols = [header.index("time")]
    for b, names in enumerate(REFERENCE_COLUMNS):
        cols += [column(names, i + 1, b < 2) for i in range(m)]
    acc = cols[1 + 2 * m:]
    if any(c is None for c in acc) and any(c is not None for c in acc):
        missing = [f"acc{i + 1}" for i, c in enumerate(acc) if c is None]
        raise ValueError(f"--reference {path}: accelerations for some joints only (no"
                         f" {', '.join(missing)}): give every joint's or none (then they are the"
                         " derivative of the velocities)")
    if len(lines) < 3:
        raise ValueError(f"--reference {path}: needs at least 2 rows of finite numbers")
    try:
        table = np.loadtxt(lines[1:], delimiter=",", ndmin=2,
                           usecols=[c for c in cols if c is not None])
    except (ValueError, IndexError) as exc:
        raise ValueError(f"--reference {path}: a cell is not a number ({exc})") from None
    if len(table) < 2 or not np.isfinite(table).all():
        raise ValueError(f"--reference {path}: needs at least 2 rows of finite numbers")
    t = table[:, 0]
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"--reference {path}: column 'time' does not increase at data row"
                         f" {int(np.argmax(np.diff(t) <= 0)) + 2}")
    q, qd = table[:, 1:1 + m], table[:, 1 + m:1 + 2 * m]
    qdd = table[:, 1 + 2 * m:1 + 3 * m] if acc[0] is not None else np.gradient(qd, t, axis=0)
    idx = list(tracked)
    return np.ascontiguousarray(np.column_stack([t, q[:, idx], qd[:, idx], qdd[:, idx]]))


def with_start(sc: Scenario, m: int, tracked: tuple[int, ...], *, reference=None, q0=None,
               qd0=None) -> Scenario:
    """``sc`` with a reference from a file (:func:`read_reference`; the run starts at its first
    sample unless ``q0`` is given) and an initial state ``q0``, ``qd0`` (m,)."""
    changes: dict = {}
    if reference is not None:
        samples = reference if isinstance(reference, np.ndarray) else \
            read_reference(reference, m, tracked)
        R = len(tracked)
        changes["samples"] = samples
        if q0 is None:  # at the reference's first posture, the untracked joints at theirs
            start = list(sc.q0)
            for k, j in enumerate(tracked):
                start[j] = float(samples[0, 1 + k])
            changes["q0"] = tuple(start)
        if qd0 is None:
            start = list(sc.qd0)
            for k, j in enumerate(tracked):
                start[j] = float(samples[0, 1 + R + k])
            changes["qd_start"] = tuple(start)
    for key, value in (("q0", q0), ("qd_start", qd0)):
        if value is None:
            continue
        if len(value) != m:
            raise ValueError(f"--{'qd0' if key == 'qd_start' else 'q0'}: {m} joint values (one"
                             f" per joint), got {len(value)}")
        label = "qd0" if key == "qd_start" else "q0"
        changes[key] = tuple(number(f"--{label}[{i}]", v, error=ValueError)
                             for i, v in enumerate(value))
    return replace(sc, **changes) if changes else sc


def fits(sc: Scenario, m: int, n: int) -> bool:
    """Is scenario ``sc`` written for a model with m joints, n of them active?"""
    return len(sc.q0) == m and len(sc.ref) == (m if sc.free else n) and \
        (sc.free or len(sc.delta0) == n)


def unknown_scenario(name: str) -> KeyError:
    return KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}, track")


def initial_manifold(sc: Scenario, active: tuple[int, ...],
                     g: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """σ2(0) and δ(0) as Section IV computes them from law 44's gains ``g`` (phi, k2, eta_p):
    s(0) = 0, ṡ(0) = q̇(0) − q̇_d(0) + φ e(0)."""
    qd_ref0 = sc.reference(0.0)[1]
    q0, qd0 = np.array(sc.q0)[list(active)], np.array(sc.qd0)[list(active)]
    e0 = q0 - sc.reference(0.0)[0]
    sd0 = qd0 - qd_ref0 + g["phi"] * e0
    sigma0 = g["k2"] * np.abs(sd0) ** g["eta_p"] * np.sign(sd0)  # s(0) = 0
    return sigma0, np.array(sc.delta0)


def lemma1_bound(sigma0: np.ndarray, delta0: np.ndarray, eps0: float, alpha1: float) -> float:
    """t_s of eq. 10 for V3 = ½‖σ2‖² + ½‖δ‖² with α'' = 2ε0, β'' = √2 α1, ρ = ½ (eqs. 47–50).

    The paper prints β'' = 2α1 after eq. 50 but uses √2 α1 = 4.10 in its numbers, which is what
    eq. 49 gives (Lemma 2: ‖σ‖ + ‖δ‖ ≥ (‖σ‖² + ‖δ‖²)^½ = √2 V3^½).
    """
    V0 = 0.5 * float(sigma0 @ sigma0) + 0.5 * float(delta0 @ delta0)
    a, b, rho = 2.0 * eps0, math.sqrt(2.0) * alpha1, 0.5
    return 1.0 / (a * (1.0 - rho)) * math.log((a * V0 ** (1.0 - rho) + b) / b)
