"""``python -m codegen build``: derive → optimise → emit into ``generated/<model>/``.

The output is deterministic (byte-identical on rerun); ``build --check`` rebuilds into a temporary
folder and compares every file, so a stale ``generated/`` is detected whatever made it stale: a
model file, the generator's code or a tool version.
"""

from __future__ import annotations

import filecmp
import hashlib
import json
import platform
import tempfile
import time
from importlib import metadata
from pathlib import Path

from codegen.emit import casadi_backend, loop_backend, numba_backend
from codegen.emit.cse import op_counts, optimize
from codegen.kernels import GAINS, RCOND_MIN, KernelBuilder
from codegen.model import derive
from ftsm_fast.spec import load_spec

REPO = Path(__file__).resolve().parent.parent
GENERATED = REPO / "generated"
CODEGEN = Path(__file__).resolve().parent
PACKAGE_INIT = '"""Committed output of `python -m codegen build` (ftsm_fast.generated)."""\n'


def _generator_hash() -> str:
    """Hash of the generator's own sources: editing the generator makes generated/ stale."""
    h = hashlib.sha256()
    for path in sorted([*CODEGEN.rglob("*.py"), *CODEGEN.rglob("*.txt")]):
        h.update(path.relative_to(CODEGEN).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _source_ref(model: str | Path) -> str:
    """How the manifest names the model source: embedded name or a repo-relative path."""
    path = Path(model)
    if path.suffix != ".toml":
        return str(model)
    path = path.resolve()
    try:
        return path.relative_to(REPO).as_posix()
    except ValueError:
        return path.as_posix()


def build(model: str | Path = "arm3", out: str | Path | None = None) -> str:
    """Build one model into ``<out>/<name>/`` and return a short summary text."""
    start = time.perf_counter()
    spec = load_spec(model)  # an embedded name, or a .toml path (relative to the working folder)
    root = Path(out) if out else GENERATED
    target = root / spec.name
    target.mkdir(parents=True, exist_ok=True)
    (root / "__init__.py").write_text(PACKAGE_INIT)
    (target / "__init__.py").write_text(f'"""Generated kernels of model {spec.name!r}."""\n')

    t0 = time.perf_counter()
    sym = derive(spec)
    t_derive = time.perf_counter() - t0
    kernels = KernelBuilder(sym).all_kernels()
    programs = [optimize(k) for k in kernels]
    (target / "kernels.py").write_text(
        numba_backend.emit(programs, spec.name, spec.param_names, RCOND_MIN))
    casadi_backend.emit(programs, spec.name, target)
    (target / "c" / f"{spec.name}_model.h").write_text(casadi_backend.model_header(
        spec.name, spec.param_names, spec.param_values, GAINS))
    controllers = [p.kernel.name for p in programs if p.kernel.guard is not None]
    (target / "sim_loop.py").write_text(loop_backend.emit(spec, controllers))

    source_path = Path(spec.source)
    manifest = {
        "model": spec.name,
        "source": _source_ref(model),
        "input_sha256": hashlib.sha256(source_path.read_bytes()).hexdigest(),
        "generator_sha256": _generator_hash(),
        "tools": {name: metadata.version(name) for name in ("sympy", "casadi")},
        "python": platform.python_version_tuple()[0] + "." + platform.python_version_tuple()[1],
        "m": spec.m,
        "active": list(spec.active),
        "passive": list(spec.passive),
        "brake": [link.brake for link in spec.links],
        "param_names": list(spec.param_names),
        "param_values": list(spec.param_values),
        "gains": {k: list(v) for k, v in GAINS.items()},
        "rcond_min": RCOND_MIN,
        "controllers": controllers,
        "kernels": {
            p.kernel.name: {
                "inputs": {n: len(s) for n, s in p.kernel.inputs},
                "outputs": {n: len(e) for n, e in p.kernel.outputs},
                "ops": op_counts(p),
            }
            for p in programs
        },
    }
    (target / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    total = time.perf_counter() - start
    lines = [f"built {spec.name} (m={spec.m}, active {list(spec.active)}) into {target}",
             f"  derivation {t_derive:.2f} s, total {total:.2f} s"]
    for p in programs:
        ops = op_counts(p)
        lines.append(f"  {p.kernel.name:<18} {sum(ops.values()):>5} ops  "
                     + " ".join(f"{k}={v}" for k, v in ops.items() if v))
    return "\n".join(lines)


def _files(root: Path) -> set[Path]:
    """Relative paths of the files below root, without bytecode caches."""
    return {p.relative_to(root) for p in root.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def check(model: str | Path | None = None, out: str | Path | None = None) -> list[str]:
    """Rebuild into a temporary folder and list the files of ``generated/`` that differ.

    With no model, every model found in ``generated/`` is rebuilt from the source its manifest
    records (``arm3`` when there is none). Missing, extra and changed files are all reported.
    """
    root = Path(out) if out else GENERATED
    if model is not None:
        sources = [model]
    else:
        manifests = sorted(root.glob("*/manifest.json"))
        sources = [json.loads(p.read_text())["source"] for p in manifests] or ["arm3"]
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        for src in sources:
            build(REPO / src if str(src).endswith(".toml") else src, fresh)
        want = _files(fresh)
        models = {p.parts[0] for p in want if len(p.parts) > 1}
        have = {p for p in _files(root) if len(p.parts) == 1 or p.parts[0] in models} \
            if root.is_dir() else set()
        stale = [p for p in want if p not in have
                 or not filecmp.cmp(fresh / p, root / p, shallow=False)]
        stale += [p for p in have - want]
    return sorted(str(Path(root.name) / p) for p in stale)

