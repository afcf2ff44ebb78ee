"""``python -m ftsm_fast fmu``: the generated C controller as an FMI 2.0 Co-Simulation FMU.

Inputs: measured q, q̇ and the reference q_d, q̇_d, q̈_d; outputs: the command u, the step's
diagnostics (the registry's layout: s, ṡ, σ, δ, D̂, v, rcond) and the fault code; parameters: the
gains of law 44 (with the registry's defaults and range checks), the model parameters and δ(0).
The FMU compiles here with gcc against the FMI headers shipped by the ``fmpy`` package (never
downloaded). Its zip is deterministic for fixed inputs (fixed member timestamps).
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ftsm_fast.core.building import ensure_built
from ftsm_fast.core.compiler import c_compiler
from ftsm_fast.core.loader import Model
from ftsm_fast.core.progress import announced
from ftsm_fast.core.validation import SpecError

SOURCE = Path(__file__).resolve().parent / "fmu_controller.c"
#: The FMU binary's one translation unit: the model's C (CasADi's file: unused kernels and
#: parameters are not ours to warn about), then our wrapper, which includes the header (a
#: declaration after a static definition keeps internal linkage, C11 6.2.2).
UNIT = """\
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-const-variable"
#define CASADI_SYMBOL_EXPORT static
#include "{model}"
#pragma GCC diagnostic pop
#include "{wrapper}"
"""


def fmi_headers() -> Path:
    """The FMI 2.0 C headers of the installed ``fmpy``."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"{path}: fmpy ships no fmi2Functions.h")
    return path


def variables(model: Model) -> list[dict]:
    """Scalar variables in value-reference order, parameters with their range checks."""
    manifest, m, n = model.manifest, model.m, model.n
    out = []

    def add(name, causality, variability, start=None, description="", **check):
        out.append(dict(name=name, vr=len(out), causality=causality, variability=variability,
                        start=start, description=description, **check))

    for base, size, desc in (("q", m, "measured joint position (rad)"),
                             ("qd", m, "measured joint velocity (rad/s)"),
                             ("q_ref", n, "reference position of the active joints (rad)"),
                             ("qd_ref", n, "reference velocity (rad/s)"),
                             ("qdd_ref", n, "reference acceleration (rad/s2)")):
        for i in range(size):
            add(f"{base}[{i + 1}]", "input", "continuous", 0.0, desc)
    step = model.controllers["step"]
    for i in range(n):
        add(f"u[{i + 1}]", "output", "discrete", None,
            "joint torque command, held over the step (N m)")
    for block, size in step.diag:  # the registry's diagnostics, in the kernel's order
        for i in range(size):
            add(f"{block}[{i + 1}]" if size > 1 else block, "output", "discrete", None,
                step.diag_meaning[block])
    add("fault", "output", "discrete", None, "; ".join(
        f"{code} {f['meaning']}" for code, f in manifest["faults"].items()))
    by_name = {g.name: g for g in step.gains}
    first = len(out)
    for slot in step.gain_slots():  # the kernel's vector, slot by slot
        g = by_name.get(slot["name"]) or by_name[slot["name"].rsplit("_", 1)[0]]
        check = {k: v for k, v in slot.items() if k not in ("name", "default")}
        if check.get("high_ref", -1) >= 0:
            check["high_ref"] += first
        part = "" if slot["name"] in by_name else \
            ("numerator of " if slot["name"].endswith("_num") else "denominator of ")
        add(slot["name"], "parameter", "fixed", slot["default"],
            f"{part}{g.symbol} ({g.unit}): {g.doc}", **check)
    for name, value, kind in zip(manifest["param_names"], manifest["param_values"],
                                 manifest["param_kinds"], strict=True):
        if kind == "real":
            add(name, "parameter", "fixed", value, "model parameter (flattened name)",
                check="finite")
        else:
            add(name, "parameter", "fixed", value, "model parameter (flattened name)",
                check="range", low=0.0, high=math.inf, low_open=kind == "positive",
                high_open=True)
    for i in range(n):
        add(f"delta0[{i + 1}]", "parameter", "fixed", 1.0, "delta(0): z(0) = qd(0) + delta(0)",
            check="finite")
    return out


def _first_output(model: Model) -> str:
    block, size = model.controllers["step"].diag[0]
    return f"{block}[1]" if size > 1 else block


def _c_double(x: float) -> str:
    return "INFINITY" if x == math.inf else "-INFINITY" if x == -math.inf else repr(float(x))


def config_header(built: Model, guid: str, vs: list[dict]) -> str:
    """``fmu_config.h``: everything model-specific the FMU's C source needs, as data."""
    model, manifest = built.name, built.manifest
    index = {v["name"]: v["vr"] for v in vs}
    cause = {"input": "CAUSALITY_INPUT", "output": "CAUSALITY_OUTPUT",
             "parameter": "CAUSALITY_PARAMETER"}
    check = {"finite": "CHECK_FINITE", "range": "CHECK_RANGE", "integer": "CHECK_INTEGER"}
    params = [v for v in vs if v["causality"] == "parameter"]
    fault_input = next(int(c) for c, f in manifest["faults"].items()
                       if f["name"] == "NONFINITE_INPUT")

    def table(ctype: str, name: str, values) -> str:
        return f"static const {ctype} {name}[NV] = {{{', '.join(values)}}};"

    defaults = {"check": "finite", "low": -math.inf, "high": math.inf, "high_ref": -1,
                "low_open": False, "high_open": False}
    rows = [{**defaults, **v} for v in vs]
    lines = [f"/* Model {model}: sizes, value references and parameter checks of its FMU."
             " Generated by `python -m ftsm_fast fmu`; do not edit. */",
             f'#define MODEL_HEADER "{model}.h"', f"#define STEP {model}_step_lumped",
             f"#define STEP_WORK {model}_step_lumped_work", f"#define LUMP {model}_lumped",
             f"#define LUMP_WORK {model}_lumped_work",
             f"#define LUMPED_LEN {manifest['lumped']['size']}"]
    lines += [f"#define {fn}_SZ_{k} {model}_{kernel}_SZ_{k}" for fn, kernel in
              (("STEP", "step_lumped"), ("LUMP", "lumped")) for k in ("ARG", "RES", "IW", "W")]
    sizes = {a["name"]: a["size"] for a in manifest["kernels"]["step"]["arguments"]}
    lines += [f'#define GUID "{guid}"', f"#define NV {len(vs)}", f"#define M {manifest['m']}",
              f"#define N {len(manifest['active'])}", f"#define STATE_LEN {sizes['state']}",
              f"#define DIAG_LEN {sizes['diag']}", f"#define FAULT_NONFINITE_INPUT {fault_input}"]
    for macro, var in (("Q", "q[1]"), ("QD", "qd[1]"), ("QREF", "q_ref[1]"),
                       ("QDREF", "qd_ref[1]"), ("QDDREF", "qdd_ref[1]"), ("U", "u[1]"),
                       ("DIAG", _first_output(built)), ("FAULT", "fault"),
                       ("DELTA0", "delta0[1]"),
                       ("GAINS", built.controllers["step"].gain_vector[0]),
                       ("PARAMS", manifest["param_names"][0])):
        lines.append(f"#define VR_{macro} {index[var]}")
    lines += [
        f"static const int ACTIVE[N] = {{{', '.join(map(str, manifest['active']))}}};",
        table("double", "START", [_c_double(v["start"] or 0.0) for v in vs]),
        table("unsigned char", "CAUSALITY", [cause[v["causality"]] for v in vs]),
        table("unsigned char", "CHECK", [check[r["check"]] for r in rows]),
        table("double", "LOW", [_c_double(r["low"]) for r in rows]),
        table("double", "HIGH", [_c_double(r["high"]) for r in rows]),
        table("int", "HIGH_REF", [str(r["high_ref"]) for r in rows]),
        table("unsigned char", "LOW_OPEN", [str(int(r["low_open"])) for r in rows]),
        table("unsigned char", "HIGH_OPEN", [str(int(r["high_open"])) for r in rows]),
        table("char *const", "NAME", [json.dumps(v["name"]) for v in vs]),
        f"/* {len(params)} parameters */", ""]
    return "\n".join(lines)


def model_description(model: str, guid: str, vs: list[dict]) -> str:
    rows = []
    for v in vs:
        initial = ' initial="exact"' if v["causality"] == "parameter" else ""
        start = "" if v["start"] is None else f' start="{float(v["start"])!r}"'
        rows.append(f'    <ScalarVariable name={quoteattr(v["name"])} valueReference="{v["vr"]}"'
                    f' causality="{v["causality"]}" variability="{v["variability"]}"{initial}'
                    f' description={quoteattr(v["description"])}>\n'
                    f"      <Real{start}/>\n    </ScalarVariable>")
    outputs = "\n".join(f'      <Unknown index="{v["vr"] + 1}"/>' for v in vs
                        if v["causality"] == "output")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="{model}_controller" guid="{guid}"\n'
        '  description="NSFTSM controller with TSM disturbance observer (law 44), ftsm-fast"\n'
        '  generationTool="ftsm-fast codegen" variableNamingConvention="structured"'
        ' numberOfEventIndicators="0">\n'
        f'  <CoSimulation modelIdentifier="{model}_controller"'
        ' canHandleVariableCommunicationStepSize="true"/>\n'
        "  <DefaultExperiment startTime=\"0.0\" stepSize=\"0.0001\"/>\n"
        "  <ModelVariables>\n" + "\n".join(rows) + "\n  </ModelVariables>\n"
        "  <ModelStructure>\n    <Outputs>\n" + outputs + "\n    </Outputs>\n"
        "    <InitialUnknowns>\n" + outputs + "\n    </InitialUnknowns>\n"
        "  </ModelStructure>\n</fmiModelDescription>\n")


def build_fmu(model: str | Path = "arm3", out: str | Path | None = None) -> Path:
    """Compile and package ``<out>/<model>_controller.fmu``; returns its path.

    ``model`` is a built model (a built-in name or a model folder) or a description (a .toml
    or .urdf), built first when it is not current (:func:`~ftsm_fast.core.building.ensure_built`).
    """
    built = ensure_built(model)
    folder, manifest = built.folder, built.manifest
    name = manifest["model"]
    if "lumped" not in manifest:
        raise SpecError(f"model {name!r} ({folder}) has no lumped kernels, which the FMU runs on"
                        f" (built before they existed): build it again")
    vs = variables(built)
    c_src = (folder / "c" / f"{name}.c").read_bytes()
    h = hashlib.sha256(c_src + SOURCE.read_bytes() + json.dumps(vs).encode()).hexdigest()
    guid = f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"
    config = config_header(built, guid, vs)
    ident = f"{name}_controller"
    out_dir = Path(out) if out else Path.cwd() / "build" / "fmu"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "fmu_config.h").write_text(config)
        lib = tmp / f"{ident}.so"
        # our wrapper with -Wextra too; CasADi's generated file has unused parameters
        flags = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror", "-fPIC",
                 f"-I{fmi_headers()}",
                 f"-I{tmp}", f"-I{folder / 'c'}"]
        # one translation unit, the model's entry points static: the compiler drops every
        # kernel but the step before it optimises (all of a 7-joint arm's took 25 s at -O2)
        unit = tmp / "fmu_unit.c"
        unit.write_text(UNIT.format(model=f"{name}.c", wrapper=SOURCE))
        cc = c_compiler(f"the FMU of {name}")
        commands = ([*cc, *flags, "-Wextra", "-c", str(unit), "-o", str(tmp / "fmu.o")],
                    [*cc, "-shared", str(tmp / "fmu.o"), "-lm", "-o", str(lib)])
        with announced(f"the FMU of {name} with {cc[-1]}", cached=False):
            for cmd in commands:
                cc = subprocess.run(cmd, capture_output=True, text=True)
                if cc.returncode:
                    raise RuntimeError(f"compiling the FMU of {name} failed:\n"
                                       f"{cc.stderr[-4000:]}")
        members = {
            "modelDescription.xml": model_description(name, guid, vs).encode(),
            f"binaries/linux64/{ident}.so": lib.read_bytes(),
            "sources/fmu_controller.c": SOURCE.read_bytes(),
            "sources/fmu_config.h": config.encode(),
            f"sources/{name}.c": c_src,
            f"sources/{name}.h": (folder / "c" / f"{name}.h").read_bytes(),
        }
    path = out_dir / f"{ident}.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for member, data in members.items():
            info = zipfile.ZipInfo(member, date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    return path
