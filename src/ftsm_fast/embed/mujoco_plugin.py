"""The controller inside MuJoCo: a model's step kernels as a MuJoCo engine plugin.

:func:`build_plugin` compiles ``mujoco_plugin.c`` (model-independent) with the model's generated
C and a generated table of its controllers into one shared library per model,
``libftsm_fast_<model>.so``, against the headers and ``libmujoco`` of the installed ``mujoco``
wheel. Loading it (``mujoco.mj_loadPluginLibrary``, or ``simulate``'s plugin folder) registers one
actuator plugin per controller, ``ftsm_fast.<model>.<controller>``; an MJCF instantiates it in
``<extension>`` and names it on the actuators it drives (:func:`scenario_mjcf` writes the
robot's MJCF so for a scenario). From then on the controller runs inside ``mj_step``, in C, with
no Python in the control path: its sample rate, zero-order hold and state (``plugin_state``:
started, sample due, the last sample's index k, time origin, fault, u, e(0), the controller
state, the diagnostics) are
described in ``mujoco_plugin.c``. Config keys: ``gains`` (the controller's gain vector, registry
order), ``rate`` (Hz; default 1/timestep), ``params`` (the model parameters the controller assumes;
default the built ones), ``delta0``, ``reference`` (``sine``: q_d = amplitude sin(omega t +
phase) + offset per tracked joint, from those four keys; ``userdata``: q_d, q̇_d, q̈_d written
into ``mjData.userdata`` by the user), ``joints`` (the MJCF joint of each model joint, or the
position a locked joint is held at). A bad value is refused when the ``mjData`` is made.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ftsm_fast.core.compiler import c_compiler
from ftsm_fast.core.manifest import read_verified
from ftsm_fast.core.progress import announced
from ftsm_fast.embed.mjcf import Plugin

SOURCE = Path(__file__).resolve().parent / "mujoco_plugin.c"
#: Warnings are errors for our file (the model's CasADi C is wrapped in the source's pragmas).
#: No contraction into fused multiply-adds (clang's default, -ffp-contract=on): the same rounding
#: as the Numba kernels, which the tests compare with to 1e-9 through a switching law.
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-fPIC",
         "-shared")
#: AddressSanitizer and UBSan on (``build_plugin(sanitize=True)``: tests only).
SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g")


def plugin_name(model: str, controller: str) -> str:
    """The registered name of ``controller``'s plugin in ``model``'s library."""
    return f"ftsm_fast.{model}.{controller}"


def library_name(model: str) -> str:
    """The file name of ``model``'s plugin library."""
    return f"libftsm_fast_{model}.so"


def mujoco_dirs() -> tuple[Path, Path]:
    """(include folder, ``libmujoco`` file) of the installed ``mujoco`` wheel."""
    import mujoco

    root = Path(mujoco.__file__).resolve().parent
    libs = sorted(root.glob("libmujoco.so*"))
    if not (root / "include" / "mujoco" / "mjplugin.h").is_file() or not libs:
        raise FileNotFoundError(f"the mujoco package in {root} ships no mjplugin.h or libmujoco")
    return root / "include", libs[0]


def _c_list(ctype: str, name: str, values) -> str:
    values = list(values)
    return f"static const {ctype} {name}[{max(len(values), 1)}] = {{{', '.join(values) or '0'}}};"


def _c_double(x: float) -> str:
    return "INFINITY" if x == math.inf else "-INFINITY" if x == -math.inf else repr(float(x))


def config_header(model, controllers: list[str]) -> str:
    """``ftsm_plugin_config.h``: the model's sizes and defaults and each controller's kernel, sizes,
    tracked joints, default gains and the gains' range checks, as C data."""
    name, man = model.name, model.manifest
    faults = {f["name"]: int(code) for code, f in man["faults"].items()}
    entries, lines = [], [
        f"/* Model {name}: its MuJoCo plugins. Written by ftsm_fast.embed.mujoco_plugin; do not"
        " edit. */",
        f"#define FT_M {model.m}", f"#define FT_N {model.n}", f"#define FT_P {len(model.params)}",
        f"#define FT_L {man['lumped']['size']}", f"#define LUMP {name}_lumped",
        f"#define LUMP_WORK {name}_lumped_work", "#define FT_MAX_ARG 32", "#define FT_MAX_RES 32",
        f"#define FT_FAULT_NONFINITE_OUTPUT {faults['NONFINITE_OUTPUT']}",
        f"#define FT_FAULT_NONFINITE_INPUT {faults['NONFINITE_INPUT']}",
        _c_list("int", "ACTIVE", map(str, model.active)),
        _c_list("double", "PARAMS_DEFAULT", map(repr, map(float, model.params))),
        _c_list("char *const", "PARAM_NAMES", map(json.dumps, model.param_names)),
        _c_list("unsigned char", "PARAM_KIND",  # 0 any finite value, 1 > 0, 2 >= 0
                (str(("real", "positive", "nonnegative").index(k)) for k in man["param_kinds"]))]
    sizes = []
    for i, controller in enumerate(controllers):
        entry = model.controllers[controller]
        twin = model.lumped_twin(controller)
        r, s, d = entry.reference_size, entry.state_size, entry.diag_size
        offset, z = 0, -1
        for block, size in entry.state:
            z = offset if block == "z" else z
            offset += size
        gains = checks = entry.gain_slots()  # the kernel's vector, slot by slot
        sizes.append((r, s, d, len(gains)))
        lines += [
            f"/* {controller}: {entry.doc} */",
            _c_list("int", f"TRACKED_{i}", map(str, entry.tracked)),
            _c_list("double", f"GAINS_{i}", (repr(float(g["default"])) for g in gains)),
            _c_list("char *const", f"GAIN_NAMES_{i}", (json.dumps(g["name"]) for g in gains)),
            _c_list("double", f"LOW_{i}", (_c_double(c["low"]) for c in checks)),
            _c_list("double", f"HIGH_{i}", (_c_double(c["high"]) for c in checks)),
            _c_list("int", f"HIGH_REF_{i}", (str(c.get("high_ref", -1)) for c in checks)),
            _c_list("unsigned char", f"LOW_OPEN_{i}", (str(int(c["low_open"])) for c in checks)),
            _c_list("unsigned char", f"HIGH_OPEN_{i}",
                    (str(int(c["high_open"])) for c in checks)),
            _c_list("unsigned char", f"INTEGER_{i}",
                    (str(int(c["check"] == "integer")) for c in checks))]
        entries.append(
            f'  {{"{plugin_name(name, controller)}", {name}_{twin}, {name}_{twin}_work,'
            f" {name}_{twin}_sparsity_out, {r}, {s}, {d},"
            f" {len(gains)}, {z}, TRACKED_{i}, GAINS_{i}, GAIN_NAMES_{i}, LOW_{i}, HIGH_{i},"
            f" HIGH_REF_{i}, LOW_OPEN_{i}, HIGH_OPEN_{i}, INTEGER_{i}}}")
    lines += [f"#define FT_MAX_S {max(s for _, s, _, _ in sizes)}",
              f"#define FT_MAX_G {max(g for *_, g in sizes)}",
              f"#define FT_MAX_LIST {max(len(model.params), model.m, *(g for *_, g in sizes)) + 1}",
              f"#define N_LAWS {len(controllers)}",
              "static const Law LAWS[N_LAWS] = {\n" + ",\n".join(entries) + "\n};", ""]
    return "\n".join(lines)


def build_plugin(model, controllers: list[str] | tuple[str, ...] = ("step",),
                 out: str | Path | None = None, *, sanitize: bool = False) -> Path:
    """Compile ``model``'s plugin library with ``controllers`` (step kernels of
    ``model.controllers``) into ``out`` (default ``./build/mujoco``); returns its path.

    The library also holds every controller built into ``out`` before (listed in
    ``libftsm_fast_<model>.laws.json``), so the MJCF of an earlier build still loads; it is
    rebuilt only when an input changed (its hash is in a file beside it).
    ``sanitize`` builds it with AddressSanitizer and UBSan (a process loading it needs
    ``LD_PRELOAD`` of the compiler's ``libasan``).
    """
    from ftsm_fast.core.loader import as_model

    model = as_model(model)
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise ValueError(f"controllers: none given: the model {model.name!r} has the controllers"
                         f" {', '.join(model.controllers)}")
    for controller in controllers:
        model.controllers[controller]  # the registry's one error for an unknown one
    wide = [c for c in controllers
            if next(a["size"] for a in model.arguments(c) if a["name"] == "u") != model.n]
    if wide:  # step_full drives the joint that is passive here: no actuator takes its torque
        raise ValueError(f"controllers: {wide} command more joints than the model's {model.n}"
                         " active ones (the fully actuated law before a failure); a plugin"
                         " drives the active joints")
    out = Path(out) if out is not None else Path.cwd() / "build" / "mujoco"
    out.mkdir(parents=True, exist_ok=True)
    target = out / library_name(model.name)
    # one library per model and folder holds every controller built into the folder, so an MJCF
    # of an earlier build (another scenario, another controller) still finds its plugin
    record = target.with_suffix(".laws.json")
    try:
        earlier = json.loads(record.read_text()) if record.is_file() else []
    except ValueError:
        earlier = []
    controllers = list(dict.fromkeys([*(c for c in earlier if isinstance(c, str)
                                        and c in model.controllers), *controllers]))
    c_src = read_verified(model.folder, model.manifest, f"c/{model.name}.c")
    header = config_header(model, controllers)
    include, libmujoco = mujoco_dirs()
    cc, *cc_flags = c_compiler(f"the MuJoCo plugin of {model.name}")
    flags = [*FLAGS, *(SANITIZE if sanitize else ())]
    key = hashlib.sha256(c_src + SOURCE.read_bytes() + header.encode()
                         + f"{cc} {cc_flags} {flags} {libmujoco}".encode()).hexdigest()
    stamp = target.with_suffix(".sha256")
    if target.is_file() and stamp.is_file() and stamp.read_text() == key:
        return target
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)  # compile the verified bytes, never files that changed since
        (tmp / f"{model.name}.c").write_bytes(c_src)
        (tmp / "ftsm_plugin_config.h").write_text(header)
        built = tmp / target.name
        cmd = [cc, *cc_flags, *flags, f"-I{include}", f"-I{tmp}", f"-DMODEL={model.name}",
               str(SOURCE), str(libmujoco), f"-Wl,-rpath,{libmujoco.parent}", "-lm", "-o",
               str(built)]
        with announced(f"the MuJoCo plugin of {model.name} ({', '.join(controllers)}; {cc})"):
            proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            raise RuntimeError(f"compiling the MuJoCo plugin of {model.name} failed:\n"
                               f"{proc.stderr[-4000:]}")
        os.replace(built, target)
    stamp.write_text(key)
    record.write_text(json.dumps(controllers) + "\n")
    return target


def scenario_mjcf(model, scenario: str, controller: str | None = None, *,
                  rate: float | None = None, substeps: int = 1,
                  track_options: dict | None = None, gains: dict | None = None) -> str:
    """The MJCF of ``model`` running scenario ``scenario`` in MuJoCo with ``controller``'s plugin
    (default: the controller :func:`ftsm_fast.embed.mujoco_sim.run_mujoco` runs): the same robot,
    time step (1/(rate·substeps)), locked brake and gains as that Python-driven loop, the
    scenario's reference as the plugin's sine reference, q(0) as the keyframe ``start``. The plant's
    Coulomb friction and load τ1 are not in it (applied forces of the caller's loop, as there).
    """
    from ftsm_fast.core.loader import as_model
    from ftsm_fast.core.scenarios import run_settings
    from ftsm_fast.embed.mujoco_sim import default_controller, locked_joints, robot_mjcf
    from ftsm_fast.sim.experiments import scenario_for, scenario_gains

    model = as_model(model)
    sc = scenario_for(model, scenario, track_options)
    controller = controller or default_controller(sc)
    vector, _ = scenario_gains(model, controller, sc, gains)
    settings = run_settings(rate, substeps, 1.0)
    rate = settings["rate"]
    dt = 1.0 / rate  # as the Python-driven loop: the same time step and sample period
    locked = locked_joints(model, sc)
    fmt = " ".join
    table = np.asarray(sc.ref_table, dtype=float)
    config = {"gains": fmt(map(repr, map(float, vector))), "rate": repr(float(rate)),
              "params": fmt(map(repr, map(float, model.params))),
              "reference": "sine",
              **{key: fmt(map(repr, table[row].tolist()))
                 for row, key in enumerate(("amplitude", "omega", "phase", "offset"))},
              "joints": fmt(repr(float(locked[j])) if j in locked else f"joint{j + 1}"
                            for j in range(model.m))}
    if not sc.free:
        config["delta0"] = fmt(map(repr, map(float, sc.delta0)))
    qpos = tuple(float(sc.q0[j]) for j in range(model.m) if j not in locked)
    xml, _ = robot_mjcf(model, sc, dt / settings["substeps"],
                        Plugin(plugin_name(model.name, controller), config, qpos))
    return xml


def write(model, out: str | Path, scenario: str | None = None,
          controllers: list[str] | None = None, **options) -> dict[str, Path]:
    """``python -m ftsm_fast mujoco-plugin``: the library of ``controllers`` (default: the
    scenario's controller) and ``<model>_<scenario>.xml`` with the first of them wired in, into
    ``out``. ``scenario`` defaults to A2 where the paper's scenarios fit the model, else
    ``track``."""
    from ftsm_fast.core.loader import as_model
    from ftsm_fast.core.scenarios import SCENARIOS, fits
    from ftsm_fast.embed.mujoco_sim import default_controller
    from ftsm_fast.sim.experiments import scenario_for

    model = as_model(model)
    if scenario is None:
        scenario = "A2" if fits(SCENARIOS["A2"], model.m, model.n) else "track"
    controllers = list(controllers or [default_controller(scenario_for(model, scenario,
                                                         options.get("track_options")))])
    library = build_plugin(model, controllers, out)
    mjcf = Path(out) / f"{model.name}_{scenario}.xml"
    mjcf.write_text(scenario_mjcf(model, scenario, controllers[0], **options))
    return {"library": library, "mjcf": mjcf}
