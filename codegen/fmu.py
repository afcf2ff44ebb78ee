"""``python -m codegen fmu``: the generated C controller as an FMI 2.0 Co-Simulation FMU.

Inputs: measured q, q̇ and the reference q_d, q̇_d, q̈_d; outputs: the command u, the diagnostics
[s, ṡ, σ, δ, D̂] and the fault code; parameters: the gains of law 44, the model parameters and
δ(0). The FMU compiles here with gcc against the FMI headers shipped by the ``fmpy`` package
(never downloaded). Its zip is deterministic for fixed inputs (fixed member timestamps).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from codegen.kernels import GAINS
from ftsm_fast.spec import SpecError, load_spec

REPO = Path(__file__).resolve().parent.parent
TEMPLATE = Path(__file__).resolve().parent / "emit" / "templates" / "fmu_controller.c.txt"
#: Defaults of the gain parameters: the paper's Section IV-A values.
GAIN_DEFAULTS = dict(eps0=2.0, eps1=5.2, alpha1=2.9, k1=1.0, k2=0.4, gamma_p=5 / 3, eta_p=1.0,
                     phi=2.0, delta_dot_mode=0.0)


def fmi_headers() -> Path:
    """The FMI 2.0 C headers of the installed ``fmpy``."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"{path}: fmpy ships no fmi2Functions.h")
    return path


def variables(manifest: dict) -> list[dict]:
    """Scalar variables in value-reference order."""
    m, n = manifest["m"], len(manifest["active"])
    out = []

    def add(name, causality, variability, start=None, description=""):
        out.append(dict(name=name, vr=len(out), causality=causality, variability=variability,
                        start=start, description=description))

    for base, size, desc in (("q", m, "measured joint position (rad)"),
                             ("qd", m, "measured joint velocity (rad/s)"),
                             ("q_ref", n, "reference position of the active joints"),
                             ("qd_ref", n, "reference velocity"),
                             ("qdd_ref", n, "reference acceleration")):
        for i in range(size):
            add(f"{base}[{i + 1}]", "input", "continuous", 0.0, desc)
    for base, size, desc in (("u", n, "joint torque command, held over the step (N m)"),
                             ("s", n, "GSMC surface (eq. 29)"), ("sd", n, "its derivative"),
                             ("sigma", n, "FTSM manifold sigma2 (eq. 43)"),
                             ("delta", n, "observer auxiliary variable (eq. 16)"),
                             ("Dhat", n, "disturbance estimate (eq. 18)")):
        for i in range(size):
            add(f"{base}[{i + 1}]", "output", "discrete", None, desc)
    add("fault", "output", "discrete", None, "0 ok, 1 non-finite input, 2 ill-conditioned M0, "
        "3 non-finite output (u = 0 then)")
    for g in GAINS["step"]:
        add(g, "parameter", "fixed", GAIN_DEFAULTS[g], "gain of law 44 / the observer")
    for name, value in zip(manifest["param_names"], manifest["param_values"], strict=True):
        add(name, "parameter", "fixed", value, "model parameter (flattened name)")
    for i in range(n):
        add(f"delta0[{i + 1}]", "parameter", "fixed", 1.0, "delta(0): z(0) = qd(0) + delta(0)")
    return out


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


def build_fmu(model: str = "arm3", out: str | Path | None = None) -> Path:
    """Compile and package ``<out>/<model>_controller.fmu``; returns its path.

    ``model`` is a model built into ``generated/`` (a name, or the .toml it was built from).
    """
    if str(model).endswith(".toml"):
        model = load_spec(Path(model).resolve()).name
    gen = REPO / "generated" / str(model)
    if not (gen / "manifest.json").is_file():
        built = sorted(p.parent.name for p in (REPO / "generated").glob("*/manifest.json"))
        raise SpecError(f"model '{model}' is not built into generated/ (built: {', '.join(built)});"
                        f" run 'python -m codegen build --model {model}' first")
    manifest = json.loads((gen / "manifest.json").read_text())
    vs = variables(manifest)
    index = {v["name"]: v["vr"] for v in vs}
    m, n = manifest["m"], len(manifest["active"])
    c_src = (gen / "c" / f"{model}.c").read_bytes()
    guid_hash = hashlib.sha256(c_src + TEMPLATE.read_bytes() + json.dumps(vs).encode())
    h = guid_hash.hexdigest()
    guid = f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"
    wrapper = TEMPLATE.read_text().format(
        model=model, guid=guid, n_vars=len(vs), m=m, n=n,
        active=", ".join(map(str, manifest["active"])),
        start=", ".join(repr(float(v["start"] or 0.0)) for v in vs),
        vr_q=index["q[1]"], vr_qd=index["qd[1]"], vr_qref=index["q_ref[1]"],
        vr_qdref=index["qd_ref[1]"], vr_qddref=index["qdd_ref[1]"], vr_u=index["u[1]"],
        vr_diag=index["s[1]"], vr_fault=index["fault"], vr_gains=index[GAINS["step"][0]],
        vr_params=index[manifest["param_names"][0]], vr_delta0=index["delta0[1]"])
    ident = f"{model}_controller"
    out_dir = Path(out) if out else REPO / "build" / "fmu"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "fmu_controller.c").write_text(wrapper)
        lib = tmp / f"{ident}.so"
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-shared", "-fPIC",
                        f"-I{fmi_headers()}", f"-I{gen / 'c'}", str(tmp / "fmu_controller.c"),
                        str(gen / "c" / f"{model}.c"), "-lm", "-o", str(lib)],
                       check=True, capture_output=True, text=True)
        members = {
            "modelDescription.xml": model_description(model, guid, vs).encode(),
            f"binaries/linux64/{ident}.so": lib.read_bytes(),
            "sources/fmu_controller.c": wrapper.encode(),
            f"sources/{model}.c": c_src,
            f"sources/{model}.h": (gen / "c" / f"{model}.h").read_bytes(),
        }
    path = out_dir / f"{ident}.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    return path
