"""``python -m codegen build``: derive → optimise → emit into ``<root>/<model>/``.

The output is deterministic (byte-identical on rerun); ``build --check`` rebuilds into a temporary
folder and compares every file, so a stale ``generated/`` is detected whatever made it stale: a
model file, the generator's code or a tool version.

A build is atomic: everything is written into a staging folder beside the target, the manifest
(with the SHA-256 of every other file) last, and the folder is then renamed into place. A build
killed at any moment leaves either the previous model or the new one, never a mixture, and the
loader refuses a folder whose files do not match its manifest.
"""

from __future__ import annotations

import fcntl
import filecmp
import hashlib
import json
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from importlib import metadata
from pathlib import Path

from codegen.controllers import FAULTS, OBSERVER_GAINS, controllers_for, trackers_for
from codegen.derive import derive_any
from codegen.emit import BACKENDS
from codegen.emit.cse import Compiled, Program, op_counts, optimize
from codegen.formulations import choose
from codegen.ir import RCOND_MIN, arguments
from codegen.kernels import KernelBuilder
from codegen.lumping import LUMP_KERNEL, SUFFIX
from codegen.regressor import base_parameters, derive_regressor, regressor_kernel
from ftsm_fast.core.outputs import plural
from ftsm_fast.core.parameters import COULOMB_VELOCITY
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.descriptions import ROBOTS_DIR, load_spec

REPO = Path(__file__).resolve().parent.parent
GENERATED = REPO / "generated"
CODEGEN = Path(__file__).resolve().parent
#: Where an installed generator (not a source checkout) writes without --out: the working folder.
USER_MODELS = "models"


def default_root(model: str | Path | None = None) -> Path:
    """Where a build goes without ``--out``: an embedded model (or ``None``: the committed,
    built-in models) into generated/ of a source checkout; a user's description, and anything an
    installed generator builds, into ./models of the working folder, never into the package."""
    embedded = model is None or _is_embedded(model)
    if embedded and (REPO / "pyproject.toml").is_file() and GENERATED.is_dir():
        return GENERATED
    return Path.cwd() / USER_MODELS


def _is_embedded(model: str | Path) -> bool:
    return Path(model).suffix not in (".toml", ".urdf")


PACKAGE_INIT = '"""Committed output of `python -m codegen build` (ftsm_fast.generated)."""\n'
USER_INIT = ('"""Models built by `python -m codegen build`; load one with'
             ' ftsm_fast.load_model(<this folder>/<name>)."""\n')
MANIFEST = "manifest.json"


def _generator_hash() -> str:
    """Hash of the generator's own sources: editing the generator makes generated/ stale.

    Every module of codegen but its command line (``__main__``, which only parses arguments)."""
    h = hashlib.sha256()
    for path in sorted(CODEGEN.rglob("*.py")):
        if path == CODEGEN / "__main__.py":
            continue
        h.update(path.relative_to(CODEGEN).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _source_ref(model: str | Path) -> str:
    """How the manifest names the model source: embedded name or a repo-relative path."""
    path = Path(model)
    if _is_embedded(model):
        return str(model)
    path = path.resolve()
    try:
        return path.relative_to(REPO).as_posix()
    except ValueError:
        return path.as_posix()


def file_hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every file below ``folder`` but the manifest and bytecode caches."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != MANIFEST and "__pycache__" not in p.parts}


def _refuse_shadowing(spec, source: str, target: Path, replace: bool) -> None:
    """A user's description never silently replaces another model of the same name: neither a
    built-in model in generated/ nor a model built from another file in the same root."""
    if target.is_dir() and not (target / MANIFEST).exists() and any(target.iterdir()):
        raise SpecError(f"{target} exists and holds no built model (no {MANIFEST}): building"
                        f" '{spec.name}' there would delete it; choose another --out or rename"
                        " the model")
    if replace:
        return
    embedded = ROBOTS_DIR / f"{spec.name}.toml"
    if (target.parent.resolve() == GENERATED.resolve() and embedded.is_file()
            and Path(spec.source).resolve() != embedded.resolve()):
        raise SpecError(f"{spec.source}: model name '{spec.name}' is the name of a built-in model;"
                        " rename the model, or pass --replace to overwrite the built-in one")
    manifest = target / MANIFEST
    if manifest.is_file():
        try:
            built_from = json.loads(manifest.read_text()).get("source")
        except (OSError, ValueError):
            return  # an unreadable manifest marks a broken folder: rebuilding it is the fix
        if built_from != source:
            raise SpecError(f"{target} holds model '{spec.name}' built from {built_from!r};"
                            f" building it from {source!r} would replace it: pass --replace,"
                            " or rename the model")


def _refuse_singular_mass_matrix(spec, staging: Path) -> None:
    """B must be positive definite: evaluated (the emitted CasADi function, the description's
    parameters) at a generic posture, so a chain body that moves no mass or inertia about its
    joint is refused at build time, naming the joints, instead of faulting at run time."""
    import casadi as ca
    import numpy as np

    fn = ca.Function.load(str(staging / "mass_matrix.casadi"))
    q = 0.3 + 0.1 * np.arange(spec.m)
    B = np.array(fn(q, np.array(spec.param_values))).reshape(spec.m, spec.m)
    if not np.all(np.isfinite(B)):  # the readers bound every number; this is the last guard
        raise SpecError(f"{spec.source}: the mass matrix B is not finite at q ="
                        f" {q.round(3).tolist()}: the description's products of lengths,"
                        " masses and inertias overflow float64 (values too large)")
    eig = np.linalg.eigvalsh(B)
    if np.all(np.isfinite(eig)) and eig.min() > 1e-12 * max(eig.max(), 1e-300):
        return
    names = [j.name for j in spec.joints] if hasattr(spec, "joints") else \
        [f"joint{i + 1}" for i in range(spec.m)]
    idle = [names[i] for i in range(spec.m) if not B[i, i] > 1e-12 * max(abs(B).max(), 1e-300)]
    detail = (f"joints {idle} move no mass or inertia about their axes" if idle else
              "the chain's inertias are degenerate")
    raise SpecError(f"{spec.source}: the mass matrix B is singular (eigenvalues"
                    f" {eig.round(15).tolist()} at q = {q.round(3).tolist()}): {detail}; give"
                    " the links an <inertial> (or a mass and inertia in the table) or an armature")


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def manifest_of(spec, source: str, programs, folder: Path, options: dict, reg, base,
                formulations: dict[str, dict[str, int]] | None = None) -> dict:
    """The build manifest: the model, the registry of its controllers, every kernel's
    arguments, operation count and formulation (with what each one counted where there were
    several: ``formulations``, :func:`codegen.formulations.choose`), and the hash of every
    file written."""
    m, n = spec.m, len(spec.active)
    controllers = controllers_for(spec.passive)
    return {
        "model": spec.name,
        "source": source,
        "options": options,
        "input_sha256": hashlib.sha256(b"".join(Path(f).read_bytes()
                                                for f in spec.inputs)).hexdigest(),
        "generator_sha256": _generator_hash(),
        "tools": {name: metadata.version(name) for name in ("sympy", "casadi")},
        "family": spec.family,
        "m": m,
        "active": list(spec.active),
        "passive": list(spec.passive),
        **({"passive_source": spec.passive_source}
           if getattr(spec, "passive_source", "") else {}),
        "brake": list(spec.brakes),
        "joints": _joints(spec),
        "param_names": list(spec.param_names),
        "param_values": list(spec.param_values),
        "param_kinds": list(spec.param_kinds),
        "rcond_min": RCOND_MIN,
        "coulomb_velocity": COULOMB_VELOCITY,
        "coulomb_law": getattr(spec, "coulomb_law", "tanh"),
        "faults": {str(code): {"name": name, "meaning": text} for code, name, text in FAULTS},
        "controllers": {c.name: c.to_json(m, n) for c in controllers},
        "trackers": {c.name: c.to_json(m, n) for c in trackers_for(m, tuple(spec.active))},
        "observer_gains": [g.to_json() for g in OBSERVER_GAINS],
        "kernels": {
            p.kernel.name: {
                "doc": p.kernel.doc,
                "arguments": [{"name": name, "size": size, "kind": kind}
                              for name, size, kind in arguments(p.kernel)],
                "ops": p.ops,
                **({"formulation": p.kernel.formulation} if p.kernel.formulation else {}),
                **({"formulation_ops": (formulations or {})[p.kernel.name]}
                   if p.kernel.name in (formulations or {}) else {}),
            }
            for p in programs
        },
        "lumped": lumped_section(programs, spec),
        "regressor": regressor_section(reg, base),
        "files": file_hashes(folder),
    }


def lumped_section(programs, spec) -> dict:
    """The lumped vector: its size, each entry as an expression of the parameter names, and
    the twin of every kernel that reads ``params`` (:mod:`codegen.lumping`)."""
    import sympy as sp

    by_name = {p.kernel.name: p.kernel for p in programs}
    lump = by_name[LUMP_KERNEL]
    (_, params), = lump.inputs
    names = {s: sp.Symbol(n) for s, n in zip(params, spec.param_names, strict=True)}
    (_, entries), = lump.outputs
    return {"size": len(entries), "entries": [str(e.xreplace(names)) for e in entries],
            "twins": {name: name + SUFFIX for name in by_name if name + SUFFIX in by_name}}


def regressor_section(reg, base) -> dict:
    """The standard parameters (the columns of ``regressor``, :mod:`codegen.regressor`), their
    admissible signs, and the base parameters (the columns of ``base_regressor``) as expressions
    of them."""
    return {"standard": list(reg.names), "kinds": list(reg.kinds),
            "coulomb": "tanh(qd / vc)", "base": list(base.names),
            "base_expressions": base.expressions(reg.names), "base_columns": base.kept}


def _joints(spec) -> list[dict]:
    """Per joint: name, kind, torque and speed limits ``effort``, ``velocity`` (None: unlimited;
    URDF <limit>), whether it is continuous, its
    friction (viscous ``damping``, Coulomb ``friction``: URDF <dynamics>) and position limits
    ``lower``, ``upper`` (None: unlimited; URDF <limit>)."""
    if spec.family == "planar":
        return [{"name": f"joint{i + 1}", "kind": "revolute", "effort": None,
                 "velocity": None, "continuous": True, "damping": link.damping,
                 "friction": link.friction, "lower": None, "upper": None}
                for i, link in enumerate(spec.links)]
    # a chain's geometry too (folded into the kernels as numbers): what an engine of the same
    # arm (MuJoCo, ftsm_fast.embed.mjcf) needs besides the parameter vector
    return [{"name": j.name, "kind": j.kind, "effort": None if j.effort == float("inf")
             else j.effort, "velocity": None if j.velocity == float("inf") else j.velocity,
             "continuous": j.continuous, "damping": j.damping,
             "friction": j.friction, "lower": None if j.lower == float("-inf") else j.lower,
             "upper": None if j.upper == float("inf") else j.upper,
             "rotation": [list(r) for r in j.rotation], "translation": list(j.translation),
             "axis": list(j.axis)} for j in spec.joints]


def _init_text(root: Path) -> str:
    """The root's __init__.py: the committed package's, or a user folder's."""
    return PACKAGE_INIT if root.resolve() == GENERATED.resolve() else USER_INIT


def compile_all(kernels: list, model: str, workers: int = 1) -> list[Compiled]:
    """Every kernel optimised (:func:`~codegen.emit.cse.optimize`) and printed by every backend
    (:func:`compiled`), in order; on ``workers`` processes when more than one (CSE is most of a
    build). A worker sends back the backends' text and the operation counts, never the SymPy
    trees, which cost as much to pickle as to optimise."""
    if workers <= 1 or threading.active_count() > 1:
        return [compiled(optimize(k), model) for k in kernels]
    # fork, so the kernels reach the workers without pickling; only from a process that runs no
    # other thread, which a fork would copy in whatever state it is in
    _FORKED[:] = [kernels, model]
    # the largest first (by their definitions and outputs), so no worker is left with a big one
    # at the end; the results go back in the kernels' order
    size = [len(k.defs) + sum(len(es) for _, es in k.outputs) for k in kernels]
    order = sorted(range(len(kernels)), key=lambda i: -size[i])
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            done = dict(zip(order, pool.map(_compile_forked, order), strict=True))
    finally:
        _FORKED.clear()
    return [Compiled(kernels[i], *done[i]) for i in range(len(kernels))]


def compiled(program: Program, model: str) -> Compiled:
    """``program``'s operation counts and every backend's part of it."""
    return Compiled(program.kernel, op_counts(program),
                    {backend.__name__: backend.part(program, model) for backend in BACKENDS})


#: The kernels and the model name :func:`compile_all` hands to its forked workers.
_FORKED: list = []


def _compile_forked(i: int):
    kernels, model = _FORKED
    out = compiled(optimize(kernels[i]), model)
    return out.ops, out.parts  # the parent has the kernel itself


class _Stages:
    """What a build is doing, said on stderr as it happens (``progress``): the stage when it
    starts, its time when it ends, and at the start a rough total for the model's size."""

    def __init__(self, name: str, m: int, progress: bool) -> None:
        self.name, self.progress, self.t = name, progress, time.perf_counter()
        # measured on 2 cores: ~1 s for 3 joints, 9 s for 7, 23 s for the xArm7's unfolded frames
        low = 0.15 * m * m
        self.say(f"{plural(m, 'joint')}: roughly {max(low, 1):.0f}–{max(3 * low, 3):.0f} s (derive,"
                 " simplify, emit)")

    def say(self, text: str) -> None:
        if self.progress:
            import sys

            print(f"build {self.name}: {text}", file=sys.stderr, flush=True)

    def __call__(self, stage: str):
        now = time.perf_counter()
        self.say(f"{stage} (at {now - self.t:.1f} s)")


def build(model: str | Path = "arm3", out: str | Path | None = None, *,
          replace: bool = False, name: str | None = None, tip: str | None = None,
          init_text: str | None = None, workers: int = 1, progress: bool = False,
          if_stale: bool = False) -> str:
    """Build one model into ``<out>/<name>/`` (default :func:`default_root`); return a summary.

    ``model`` is an embedded name, a planar or robot TOML, or a URDF (``name`` and ``tip`` apply
    to a URDF). ``replace`` allows overwriting a model of the same name built from another
    description, or taking a built-in model's name. ``init_text`` is the root's __init__.py
    (default: by the root, see :func:`_init_text`; ``check`` passes the checked root's).
    ``workers``: processes for the kernels' CSE (:func:`compile_all`); the output is the same.
    ``progress``: each stage said on stderr as it starts (:class:`_Stages`). ``if_stale``:
    leave a target built from the same inputs by the same generator as it is (:func:`current`).
    The summary's last line is ``model folder: <target>``.
    """
    start = time.perf_counter()
    spec = load_spec(model, name=name, tip=tip)  # paths are relative to the working folder
    source = _source_ref(model)
    root = Path(out) if out else default_root(model)
    target = root / spec.name
    _refuse_shadowing(spec, source, target, replace)
    options = {k: v for k, v in (("name", name), ("tip", tip)) if v is not None}
    if if_stale and current(spec, source, options, target):
        return f"{spec.name} is up to date\nmodel folder: {target}"
    root.mkdir(parents=True, exist_ok=True)
    # One build of a model at a time in one root: concurrent builds queue on this lock (released
    # by the kernel if a build is killed), so none removes another's staging folder.
    with open(root / f".lock-{spec.name}", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for leftover in root.glob(f".staging-{spec.name}-*"):  # left by a killed build
            shutil.rmtree(leftover, ignore_errors=True)
        # (a staging name holding "<model>.c" would confuse CasADi's code generator)
        staging = Path(tempfile.mkdtemp(prefix=f".staging-{spec.name}-", dir=root))
        try:
            staging.chmod(0o755)
            (staging / "__init__.py").write_text(
                f'"""Generated kernels of model {spec.name!r}."""\n')
            stage = _Stages(spec.name, spec.m, progress)
            stage("deriving the dynamics (SymPy)")
            t0 = time.perf_counter()
            sym = derive_any(spec)
            t_derive = time.perf_counter() - t0
            stage("deriving the regressor and its base parameters")
            reg = derive_regressor(spec)
            regressor = optimize(regressor_kernel(reg))
            base = base_parameters(reg, spec.param_values, program=regressor)
            stage("simplifying the kernels (common subexpressions)")
            builder = KernelBuilder(sym)
            *programs, base_program = compile_all(builder.raw_kernels() + [
                regressor_kernel(
                    reg, base.kept, name="base_regressor",
                    doc="Y_b(q, q̇, q̈): τ = Y_b β for the base parameters β (row-major m × B;"
                        " manifest \"regressor\" gives each as an expression of π_std).")],
                spec.name, workers)
            # the cheapest formulation of each kernel, then the lumped twins of those alone
            programs, formulations = choose(programs)
            programs += compile_all(builder.lumped_kernels([p.kernel for p in programs]),
                                    spec.name, workers)
            programs += [compiled(regressor, spec.name), base_program]
            stage("emitting Numba, CasADi and C")
            for backend in BACKENDS:
                backend.emit(programs, spec, staging)
            stage("checking the mass matrix")
            _refuse_singular_mass_matrix(spec, staging)
            manifest = manifest_of(spec, source, programs, staging, options, reg, base,
                                   formulations)
            (staging / MANIFEST).write_text(json.dumps(manifest, indent=1, ensure_ascii=False)
                                            + "\n")
            _write_text_atomic(root / "__init__.py", init_text or _init_text(root))
            if target.exists():
                old = root / f".staging-{spec.name}-old"
                shutil.rmtree(old, ignore_errors=True)
                os.rename(target, old)
                os.rename(staging, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(staging, target)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    total = time.perf_counter() - start
    names = spec.joint_names
    passive = ", ".join(f"{i + 1} ({names[i]}{', braked' if spec.brakes[i] else ''})"
                        for i in spec.passive) or "none"
    why = getattr(spec, "passive_source", "")
    passive += f", from {why}" if why and spec.passive else ""
    lines = [f"built {spec.name} (m = {plural(spec.m, 'joint')}; passive: {passive}) into"
             f" {target}",
             f"  derivation {t_derive:.2f} s, total {total:.2f} s"]
    for p in programs:
        ops = p.ops
        routes = ", ".join(f"{f} {n}" for f, n in formulations.get(p.kernel.name, {}).items())
        lines.append(f"  {p.kernel.name:<18} {sum(ops.values()):>5} ops  "
                     + " ".join(f"{k}={v}" for k, v in ops.items() if v)
                     + (f"  ({p.kernel.formulation} of {routes})" if routes else ""))
    return "\n".join([*lines, f"model folder: {target}"])


def current(spec, source: str, options: dict, target: Path) -> bool:
    """Whether ``target`` holds the build of ``spec`` (from ``source`` with ``options``) by this
    generator: same input files, same generator sources, every written file as its manifest
    hashed it (so a model edited or half-written after its build is built again)."""
    try:
        manifest = json.loads((target / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    inputs = hashlib.sha256(b"".join(Path(f).read_bytes() for f in spec.inputs)).hexdigest()
    return (manifest.get("input_sha256") == inputs
            and manifest.get("generator_sha256") == _generator_hash()
            and manifest.get("source") == source and manifest.get("options", {}) == options
            and manifest.get("files") == file_hashes(target))


def _files(root: Path) -> set[Path]:
    """Relative paths of the files below root, without bytecode caches and staging folders."""
    return {p.relative_to(root) for p in root.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts
            and not p.relative_to(root).parts[0].startswith(".")}


def _build_job(job: tuple) -> str:
    model, out, options = job
    return build(model, out, **options)


def build_many(jobs: list[tuple[str | Path, dict]], out: str | Path | None = None,
               workers: int | None = None):
    """:func:`build` each ``(model, options)`` of ``jobs`` into ``out``, in parallel processes
    (``workers``, default one per CPU core up to the number of jobs; SymPy builds one model on
    one core), yielding each build's summary in job order. A failed build raises its error."""
    cores = workers or os.cpu_count() or 1
    workers = min(len(jobs), cores)
    if workers <= 1:  # one model: its kernels' CSE on every core instead
        for model, options in jobs:
            yield build(model, out, workers=cores, **options)
        return
    # spawn, not fork: the parent may hold threads (Numba's, a test runner's) a fork would copy
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield from pool.map(_build_job, [(model, out, options) for model, options in jobs])


def check(model: str | Path | None = None, out: str | Path | None = None, *,
          name: str | None = None, tip: str | None = None) -> list[str]:
    """Rebuild into a temporary folder and list the files of the output root that differ.

    The root is the one :func:`build` writes into for the same arguments (``out``, else
    :func:`default_root` of ``model``), and ``model`` is read as :func:`build` reads it: a path
    relative to the working folder. With no model, every model found in the root is rebuilt
    from the source its manifest records (``arm3`` when there is none; a recorded relative
    path is relative to the repository). Missing, extra and changed files are all reported.
    """
    root = Path(out) if out else default_root(model)
    if model is not None:
        options = {k: v for k, v in (("name", name), ("tip", tip)) if v is not None}
        sources = [(model, options)]
    else:
        manifests = [json.loads(p.read_text()) for p in sorted(root.glob(f"*/{MANIFEST}"))]
        sources = [(m["source"] if _is_embedded(m["source"]) else REPO / m["source"],
                    m.get("options", {})) for m in manifests] or [("arm3", {})]
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        for _ in build_many([(src, dict(options, replace=True, init_text=_init_text(root)))
                             for src, options in sources], fresh):
            pass
        want = _files(fresh)
        models = {p.parts[0] for p in want if len(p.parts) > 1}
        have = {p for p in _files(root) if len(p.parts) == 1 or p.parts[0] in models} \
            if root.is_dir() else set()
        stale = [p for p in want if p not in have
                 or not filecmp.cmp(fresh / p, root / p, shallow=False)]
        stale += [p for p in have - want]
    return sorted(str(Path(root.name) / p) for p in stale)
