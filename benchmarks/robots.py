"""Real robots (the built-in UR5 and Panda, the iiwa of rbd-benchmarks and, untuned for, the
xArm7 of example-robot-data): build time and peak memory of a fresh build, op counts, and
compiled ns per call of our forward and inverse dynamics, B⁻¹ and step (all joints active, and
with one passive braked wrist joint), beside Pinocchio's C++ ``aba`` and ``computeMinverse`` +
``nonLinearEffects`` and Pinocchio's code generation (CppADCodeGen) of ``aba``, ``rnea`` and
``computeMinverse`` on the same URDF, parsed by Pinocchio itself.

Ours and the peers' are timed in :data:`ROUNDS` interleaved rounds (one batch of each of our
kernels, then one run of each peer), so a load that comes and goes moves both sides of a round;
every ratio is the median over the rounds of that round's ratio, with its min and max beside it.
Ours are batch times (no clock per call); the peers' are medians of per-call ``steady_clock``
timings, so theirs include a clock read per call (about 20 ns): the ratios favour the peer by
that much."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from benchmarks.scaling import kernel_timer, step_args, step_timer
from ftsm_fast import load_model
from ftsm_fast.describe.descriptions import ROBOTS_DIR, load_spec

#: The iiwa of rbd-benchmarks (the model Neuman et al. and GRiD time), benchmarks only.
IIWA = Path(__file__).resolve().parent / "robot_files" / "iiwa.urdf"
#: UFACTORY's xArm7 as example-robot-data ships it: picked after the kernels were finished, and
#: never tuned for (benchmarks only).
XARM7 = Path(__file__).resolve().parent / "robot_files" / "xarm7.urdf"
#: Robot → (its description: a built-in robot or a URDF, the joint made passive and braked for
#: the underactuated step).
ROBOTS = {"ur5": ("ur5", "wrist_2_joint"), "panda": ("panda", "panda_joint6"),
          "iiwa": (str(IIWA), "lbr_iiwa_joint_6"), "xarm7": (str(XARM7), "joint6")}
#: Interleaved rounds of ours and the peers' (module docstring).
ROUNDS = 5
#: The robots ``--quick`` times: the built-in ones, as built (the iiwa needs a build).
BUILT_IN = ("ur5", "panda")


#: Runs ``python -m codegen build`` and reports the process's own peak memory (VmHWM belongs to
#: the address space exec created; the rusage maxrss would include the forking parent's image).
_BUILD = ("import sys; from codegen.__main__ import main; code = main(sys.argv[1:]); "
          "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]; "
          "print(hwm[0].split()[1] if hwm else 'nan', file=sys.stderr); sys.exit(code)")


def build_model(source: str | Path, out: Path) -> tuple[float, float]:
    """(wall s, peak resident MiB) of ``python -m codegen build`` in a child process."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _BUILD, "build", "--model", str(source),
                           "--out", str(out)], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"build of {source} failed: {proc.stderr[-2000:]}")
    return wall, float(proc.stderr.split()[-1]) / 1024  # kB


def _passive_variant(robot: str, joint: str, folder: Path) -> Path:
    """A robot TOML around the robot's URDF (the embedded one of a built-in robot) with
    ``joint`` passive and braked."""
    source = ROBOTS[robot][0]
    if source.endswith(".urdf"):
        urdf, tip = source, ""
    else:
        with open(ROBOTS_DIR / f"{source}.toml", "rb") as fh:
            embedded = tomllib.load(fh)
        urdf = ROBOTS_DIR / embedded["urdf"]
        tip = f'tip = "{embedded["tip"]}"\n' if "tip" in embedded else ""
    path = folder / f"{robot}_passive.toml"
    path.write_text(f'name = "{robot}_passive"\nurdf = "{urdf}"\n{tip}'
                    f'passive = ["{joint}"]\nbrake = ["{joint}"]\n')
    return path


def _timers(model, reps: int) -> dict:
    """One-batch timers (ns per call) of our forward and inverse dynamics, B⁻¹ and step."""
    m, p = model.m, model.params
    q, qd = np.linspace(0.1, 0.5, m), np.linspace(0.2, -0.3, m)
    k = model.kernels
    args = [(a["name"], a["size"], a["kind"]) for a in model.arguments("step")]
    return {
        "forward_dynamics": kernel_timer(k.forward_dynamics, (q, qd, np.ones(m), p,
                                                              np.zeros(m)), reps),
        "inverse_dynamics": kernel_timer(k.inverse_dynamics, (q, qd, np.ones(m), p,
                                                              np.zeros(m)), reps),
        "mass_matrix_inv": kernel_timer(k.mass_matrix_inv, (q, p, np.zeros(m * m)), reps),
        "step": step_timer(k.step, step_args(args, p), reps, model.name),
    }


def spread(values) -> dict:
    """Median, min and max over the rounds (None where a side was not measured)."""
    if not values or any(v is None for v in values):
        return None
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


#: Pinocchio's joint model classes → the peer's type codes.
PIN_TYPES = {"JointModelRX": "RX", "JointModelRY": "RY", "JointModelRZ": "RZ",
             "JointModelRevoluteUnaligned": "RU", "JointModelPX": "PX", "JointModelPY": "PY",
             "JointModelPZ": "PZ", "JointModelPrismaticUnaligned": "PU"}


def pinocchio_text(robot: str) -> str:
    """Pinocchio's own model of the robot's URDF (its Python parser; joints off our chain
    locked at 0) as the peer's text: joint types, placements, inertias, armature, gravity."""
    import pinocchio as pin

    source = ROBOTS[robot][0]
    spec = load_spec(source)
    model = pin.buildModelFromUrdf(source if source.endswith(".urdf") else spec.files[0])
    chain = {j.name for j in spec.joints}
    locked = [model.getJointId(n) for n in list(model.names)[1:] if n not in chain]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    lines = []
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = PIN_TYPES[joint.shortname()]
        axis = joint.extract().axis if kind in ("RU", "PU") else np.zeros(3)
        place, inertia = model.jointPlacements[jid], model.inertias[jid]
        tensor = inertia.inertia
        values = [*axis, *place.rotation.ravel(), *place.translation, inertia.mass,
                  *inertia.lever, *tensor[np.triu_indices(3)],
                  model.armature[joint.idx_v], *model.gravity.linear]
        lines.append(kind + " " + " ".join(repr(float(v)) for v in values))
    return "\n".join(lines) + "\n"


def _pinocchio(peer: Path | None, robot: str, reps: int, folder: Path, m: int) -> dict:
    if peer is None:
        return {"aba": None, "minv_nle": None}
    path = folder / f"{robot}_pinocchio.txt"
    path.write_text(pinocchio_text(robot))
    out = subprocess.run([str(peer), str(reps), str(path)], capture_output=True, text=True,
                         check=True).stdout
    vals = dict(line.split() for line in out.splitlines())
    if int(vals["nv"]) != m:
        raise RuntimeError(f"{robot}: Pinocchio's reduced model has {vals['nv']} joints")
    return {"aba": float(vals["aba_ns"]), "minv_nle": float(vals["minv_nle_ns"])}


#: Where Pinocchio's code generation keeps the libraries it compiled, per robot and flags.
CODEGEN_CACHE = Path(__file__).resolve().parent / ".build" / "pin_codegen"
#: Agreement of the codegen peer's aba and rnea with our kernels at its check point.
CODEGEN_TOLERANCE = 1e-8


def _pinocchio_codegen(peer: Path | None, robot: str, reps: int, folder: Path,
                       model) -> dict | None:
    """Per-call ns of Pinocchio's generated aba, rnea and computeMinverse (the generated
    libraries compiled once per robot and flags, then reused), checked against our kernels."""
    if peer is None:
        return None
    from benchmarks.cbuild import OPT_FLAGS

    text = pinocchio_text(robot)
    flags = " ".join(OPT_FLAGS)
    work = CODEGEN_CACHE / f"{robot}-{hashlib.sha256((text + flags).encode()).hexdigest()[:12]}"
    work.mkdir(parents=True, exist_ok=True)
    path = work / "model.txt"
    path.write_text(text)
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    proc = subprocess.run([str(peer), str(reps), str(path), gcc, flags], capture_output=True,
                          text=True, cwd=work)
    if proc.returncode != 0:
        raise RuntimeError(f"{robot}: Pinocchio's code generation failed: {proc.stderr[-2000:]}")
    out = proc.stdout
    vals = dict(line.split() for line in out.splitlines())
    m = model.m
    q, qd, u = 0.1 + 0.05 * np.arange(m), 0.2 - 0.1 * np.arange(m), np.ones(m)
    acc, tau = np.empty(m), np.empty(m)
    model.kernels.forward_dynamics(q, qd, u, model.params, acc)
    model.kernels.inverse_dynamics(q, qd, u, model.params, tau)
    errors = {name: float(np.max(np.abs(np.array([float(vals[f"{name}_{i}"]) for i in range(m)])
                                         - ours)) / max(float(np.max(np.abs(ours))), 1.0))
              for name, ours in (("aba", acc), ("rnea", tau))}
    if max(errors.values()) > CODEGEN_TOLERANCE:
        raise RuntimeError(f"{robot}: Pinocchio's generated code and our kernels differ by"
                           f" {errors} (relative)")
    return {"aba": float(vals["cg_aba_ns"]), "rnea": float(vals["cg_rnea_ns"]),
            "minv": float(vals["cg_minv_ns"]), "check_rel_error": errors}


#: Our figure ÷ the peer's, the ratios the issue sets targets for (name → (ours, peer)).
RATIOS = {"forward_dynamics_over_aba": ("forward_dynamics", "aba"),
          "forward_dynamics_over_codegen_aba": ("forward_dynamics", "cg_aba"),
          "inverse_dynamics_over_codegen_rnea": ("inverse_dynamics", "cg_rnea"),
          "mass_matrix_inv_over_codegen_minv": ("mass_matrix_inv", "cg_minv"),
          "step_passive_over_forward_dynamics": ("step_passive", "forward_dynamics")}


def robots(reps: int, peer: Path | None, progress=print, names=tuple(ROBOTS),
           builds: bool = True, codegen_peer: Path | None = None) -> dict:
    """The ``robots`` section of the benchmark JSON, one entry per robot of ``names``; without
    ``builds`` (``--quick``) only the built-in models are timed, as built, and neither their
    fresh build nor the variant with a passive joint (another build) is measured (None)."""
    out = {}
    names = names if builds else tuple(n for n in names if n in BUILT_IN)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for robot in names:
            source, joint = ROBOTS[robot]
            progress(f"  robots: {robot} ({'fresh build, then ' if builds else ''}timings)")
            build_s, build_mib = build_model(source, tmp) if builds else (None, None)
            model = load_model(tmp / robot if builds else robot)
            timers = _timers(model, reps)
            passive_build_s = passive = None
            if builds:
                passive_src = _passive_variant(robot, joint, tmp)
                passive_build_s, _ = build_model(passive_src, tmp)
                passive = load_model(tmp / f"{robot}_passive")
                timers["step_passive"] = _timers(passive, reps)["step"]
            progress(f"  robots: {robot}, {ROUNDS} rounds of ours and Pinocchio's (its code"
                     f" generation {'compiled once, minutes' if codegen_peer else 'not built'})")
            rounds = []
            for _ in range(ROUNDS):
                ns = {name: timer() for name, timer in timers.items()}
                pin = _pinocchio(peer, robot, reps, tmp, model.m)
                cg = _pinocchio_codegen(codegen_peer, robot, reps, tmp, model)
                ns.update(aba=pin["aba"], minv_nle=pin["minv_nle"])
                ns.update({f"cg_{k}": None if cg is None else cg[k]
                           for k in ("aba", "rnea", "minv")})
                rounds.append(ns)
            med = {k: spread([r[k] for r in rounds]) for k in rounds[0]}
            figure = {k: None if v is None else v["median"] for k, v in med.items()}.get

            ratios = {name: spread([None if r.get(b) is None or r.get(a) is None else
                                    r[a] / r[b] for r in rounds])
                      for name, (a, b) in RATIOS.items()}
            ops = {k: sum(model.manifest["kernels"][k]["ops"].values())
                   for k in ("forward_dynamics", "inverse_dynamics", "mass_matrix_inv", "step")}
            ops["step_passive"] = None if passive is None else \
                sum(passive.manifest["kernels"]["step"]["ops"].values())
            kernels = model.manifest["kernels"]
            out[robot] = {
                "dof": model.m, "passive_joint": joint, "build_s": build_s,
                "build_peak_mib": build_mib, "build_passive_s": passive_build_s, "ops": ops,
                "formulations": {k: {"kept": kernels[k].get("formulation"),
                                     "ops": kernels[k].get("formulation_ops")}
                                 for k in ("forward_dynamics", "f")},
                "rounds": ROUNDS,
                "ns_forward_dynamics": figure("forward_dynamics"),
                "ns_mass_matrix_inv": figure("mass_matrix_inv"), "ns_step": figure("step"),
                "ns_step_passive": figure("step_passive"),
                "ns_inverse_dynamics": figure("inverse_dynamics"),
                "ns_pinocchio_aba": figure("aba"), "ns_pinocchio_minv_nle": figure("minv_nle"),
                "ns_pinocchio_codegen_aba": figure("cg_aba"),
                "ns_pinocchio_codegen_rnea": figure("cg_rnea"),
                "ns_pinocchio_codegen_minv": figure("cg_minv"),
                **{name: None if r is None else r["median"] for name, r in ratios.items()},
                "spread": {name: r for name, r in {**med, **ratios}.items() if r is not None},
                "pinocchio_codegen_check_rel_error": None if cg is None
                else cg["check_rel_error"],
            }
    return out
