"""Real robots (the built-in UR5 and Panda): build time and peak memory of a fresh build, op counts,
and compiled ns per call of our forward dynamics, B⁻¹ and step (all joints active, and with one
passive braked wrist joint), beside Pinocchio's C++ ``aba`` and ``computeMinverse`` +
``nonLinearEffects`` on the same URDF, parsed by Pinocchio itself."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from benchmarks.scaling import step_args, time_kernel, time_step
from ftsm_fast import load_model
from ftsm_fast.descriptions import ROBOTS_DIR, load_spec

#: Robot → the joint made passive (braked) for the underactuated step.
ROBOTS = {"ur5": "wrist_2_joint", "panda": "panda_joint6"}


#: Runs ``python -m codegen build`` and reports the process's own peak memory (VmHWM belongs to
#: the address space exec created; the rusage maxrss would include the forking parent's image).
_BUILD = ("import sys; from codegen.__main__ import main; code = main(sys.argv[1:]); "
          "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]; "
          "print(hwm[0].split()[1] if hwm else 'nan', file=sys.stderr); sys.exit(code)")


def _build(source: str | Path, out: Path) -> tuple[float, float]:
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
    """A robot TOML around the embedded URDF with ``joint`` passive and braked."""
    with open(ROBOTS_DIR / f"{robot}.toml", "rb") as fh:
        embedded = tomllib.load(fh)
    tip = f'tip = "{embedded["tip"]}"\n' if "tip" in embedded else ""
    path = folder / f"{robot}_passive.toml"
    path.write_text(f'name = "{robot}_passive"\nurdf = "{ROBOTS_DIR / embedded["urdf"]}"\n{tip}'
                    f'passive = ["{joint}"]\nbrake = ["{joint}"]\n')
    return path


def _ours(model, reps: int) -> dict:
    m, p = model.m, model.params
    q, qd = np.linspace(0.1, 0.5, m), np.linspace(0.2, -0.3, m)
    k = model.kernels
    args = [(a["name"], a["size"], a["kind"]) for a in model.arguments("step")]
    return {
        "forward_dynamics": time_kernel(k.forward_dynamics, (q, qd, np.ones(m), p, np.zeros(m)),
                                        reps),
        "mass_matrix_inv": time_kernel(k.mass_matrix_inv, (q, p, np.zeros(m * m)), reps),
        "step": time_step(k.step, step_args(args, p), reps, model.name),
    }


#: Pinocchio's joint model classes → the peer's type codes.
PIN_TYPES = {"JointModelRX": "RX", "JointModelRY": "RY", "JointModelRZ": "RZ",
             "JointModelRevoluteUnaligned": "RU", "JointModelPX": "PX", "JointModelPY": "PY",
             "JointModelPZ": "PZ", "JointModelPrismaticUnaligned": "PU"}


def pinocchio_text(robot: str) -> str:
    """Pinocchio's own model of the robot's URDF (its Python parser; joints off our chain
    locked at 0) as the peer's text: joint types, placements, inertias, armature, gravity."""
    import pinocchio as pin

    spec = load_spec(robot)
    model = pin.buildModelFromUrdf(spec.files[0])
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


def _pinocchio(peer: Path | None, robot: str, reps: int, folder: Path) -> dict:
    if peer is None:
        return {"aba": None, "minv_nle": None}
    path = folder / f"{robot}_pinocchio.txt"
    path.write_text(pinocchio_text(robot))
    out = subprocess.run([str(peer), str(reps), str(path)], capture_output=True, text=True,
                         check=True).stdout
    vals = dict(line.split() for line in out.splitlines())
    if int(vals["nv"]) != load_model(robot).m:
        raise RuntimeError(f"{robot}: Pinocchio's reduced model has {vals['nv']} joints")
    return {"aba": float(vals["aba_ns"]), "minv_nle": float(vals["minv_nle_ns"])}


def robots(reps: int, peer: Path | None, progress=print, names=tuple(ROBOTS),
           builds: bool = True) -> dict:
    """The ``robots`` section of the benchmark JSON, one entry per robot of ``names``; without
    ``builds`` (``--quick``) the built-in models are timed as built, and neither their fresh
    build nor the variant with a passive joint (another build) is measured (None)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for robot in names:
            joint = ROBOTS[robot]
            progress(f"  robots: {robot} ({'fresh build, then ' if builds else ''}timings)")
            build_s, build_mib = _build(robot, tmp) if builds else (None, None)
            model = load_model(robot)
            ns = _ours(model, reps)
            passive_build_s = ns_passive = passive = None
            if builds:
                passive_src = _passive_variant(robot, joint, tmp)
                passive_build_s, _ = _build(passive_src, tmp)
                passive = load_model(tmp / f"{robot}_passive")
                ns_passive = _ours(passive, reps)["step"]
            pin = _pinocchio(peer, robot, reps, tmp)
            ops = {k: sum(model.manifest["kernels"][k]["ops"].values())
                   for k in ("forward_dynamics", "mass_matrix_inv", "step")}
            ops["step_passive"] = None if passive is None else \
                sum(passive.manifest["kernels"]["step"]["ops"].values())
            out[robot] = {
                "dof": model.m, "passive_joint": joint, "build_s": build_s,
                "build_peak_mib": build_mib, "build_passive_s": passive_build_s, "ops": ops,
                "ns_forward_dynamics": ns["forward_dynamics"],
                "ns_mass_matrix_inv": ns["mass_matrix_inv"], "ns_step": ns["step"],
                "ns_step_passive": ns_passive,
                "ns_pinocchio_aba": pin["aba"], "ns_pinocchio_minv_nle": pin["minv_nle"],
                "forward_dynamics_over_aba": None if pin["aba"] is None
                else ns["forward_dynamics"] / pin["aba"],
                "step_passive_over_forward_dynamics": None if ns_passive is None
                else ns_passive / ns["forward_dynamics"],
            }
    return out
