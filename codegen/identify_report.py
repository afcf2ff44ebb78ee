"""What ``python -m codegen identify`` writes: the identified model (a robot TOML around the
structure's URDF, built), ``report.json``, ``report.md`` and the figures."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from codegen import fit as fits
from ftsm_fast.validation import SpecError


def standard_estimate(problem, result) -> np.ndarray:
    """Standard values of a fit: the physical fit's, else the prior moved by the least change
    that gives the fitted base parameters (β = K π: OLS and WLS determine only β)."""
    if result.pi is not None:
        return result.pi
    K = problem.K
    return problem.prior + np.linalg.pinv(K) @ (result.beta - K @ problem.prior)


def _toml_value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(v))


def description(spec, desc, problem, result, folder: Path) -> Path:
    """The identified robot TOML (and a copy of the structure's URDF) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    urdf = Path(desc.files[0] if desc.files else desc.source)
    shutil.copyfile(urdf, folder / urdf.name)
    name = spec.name or f"{desc.name}_identified"
    pi = standard_estimate(problem, result)
    lines = [f"# Identified by `python -m codegen identify {spec.path.name}` ({result.kind} fit);",
             "# the structure (kinematics, axes, conventions) is the URDF's.",
             f"name = {_toml_value(name)}", f"urdf = {_toml_value(urdf.name)}",
             f"g0 = {desc.g0!r}"]
    passive = [j.name for j in desc.joints if j.passive]
    brake = [j.name for j in desc.joints if j.brake]
    if passive:
        lines.append(f"passive = {_toml_value(passive)}")
    if brake:
        lines.append(f"brake = {_toml_value(brake)}")
    for joint, body in zip(desc.joints, fits.bodies(problem.names, pi, desc.m), strict=True):
        lines += ["", f"[joint.{joint.name}]"]
        lines += [f"{key} = {_toml_value(body[key])}" for key in
                  ("mass", "com", "inertia", "armature", "damping", "friction")]
        if joint.effort != float("inf"):
            lines.append(f"effort = {joint.effort!r}")
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_model(spec, desc, structure, problem, result, out: Path) -> tuple[Path | None, str]:
    """``out/description/`` and the built model ``out/model/`` (None and the reason when the
    estimates are not a physical robot: OLS/WLS estimates may not be)."""
    from codegen.build import build

    toml = description(spec, desc, problem, result, out / "description")
    target = out / "model"
    with tempfile.TemporaryDirectory() as tmp:
        try:
            build(toml, tmp, replace=True)
        except SpecError as exc:
            return None, f"no model built: {exc} (fit = \"physical\" gives a physical set)"
        (built,) = [p for p in Path(tmp).iterdir() if (p / "manifest.json").is_file()]
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(built, target)
    return target, ""


def torque_metrics(measured: np.ndarray, predicted: np.ndarray) -> dict[str, list[float]]:
    """Per joint: RMSE (N m) and R² of ``predicted`` against ``measured`` (both (N, m))."""
    err = predicted - measured
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    var = np.var(measured, axis=0)
    r2 = 1.0 - np.mean(err ** 2, axis=0) / np.where(var > 0, var, np.nan)
    return {"rmse": rmse.tolist(), "r2": r2.tolist()}


def report(spec, structure, problem, result, fitted, held, model_dir, why_no_model,
           timings) -> dict:
    """The report's content (``report.json``)."""
    m = structure.m
    names = [j["name"] for j in structure.manifest["joints"]]
    pi = standard_estimate(problem, result)
    offsets = np.array([pi[problem.names.index(f"offset{j + 1}")] for j in range(m)]) \
        if spec.offset else np.zeros(m)
    kept = fitted.select(result.keep)
    out = {
        "spec": {k: v for k, v in spec.raw.items()},
        "spec_file": spec.path.name,
        "fit": result.kind, "solver": result.solver,
        "joints": names,
        "samples": {"fit": len(kept), "validate": 0 if held is None else len(held),
                    "masked": dict(fitted.masked)},
        "filter": dict(spec.filter),
        "condition_number": result.cond,
        "residual_std": result.sigma.tolist(),
        "base": [{"name": problem.names[c], "value": float(b), "std": float(s),
                  "relative_std_percent": float(100 * s / abs(b)) if b != 0 else None}
                 for c, b, s in zip(problem.base, result.beta, result.beta_std, strict=True)],
        "standard": dict(zip(problem.names, map(float, pi), strict=True)),
        "pseudo_inertia_min_eigenvalue": fits.pseudo_inertia_eigenvalues(
            problem.names, pi, m).tolist(),
        "bodies": dict(zip(names, fits.bodies(problem.names, pi, m), strict=True)),
        "offsets": offsets.tolist(),
        "model": None if model_dir is None else model_dir.name,
        "no_model": why_no_model,
        "timings_s": timings,
    }
    # the estimate's torques Y π, offsets included, every term filtered as the measured τ was
    # (the built model's inverse dynamics is the same Y π: tests/test_identify.py)
    def predict(samples):
        return problem.regressor(structure, samples) @ pi

    fitted_pred = predict(kept)
    out["metrics"] = {"fit": torque_metrics(kept.tau, fitted_pred)}
    out["run_mean_residual"] = {"fit": run_means(kept, fitted_pred, spec.data)}
    if held is not None:
        pred = predict(held)
        out["metrics"]["validate"] = torque_metrics(held.tau, pred)
        out["run_mean_residual"]["validate"] = run_means(held, pred, spec.validate)
        out["validation_trace"] = {"measured": held.tau[held.run == 0],
                                   "predicted": pred[held.run == 0]}
    return out


def run_means(samples, predicted: np.ndarray, paths) -> dict[str, list[float]]:
    """Per log: the mean of predicted − measured τ per joint (a torque offset of that run)."""
    return {Path(p).name: (predicted - samples.tau)[samples.run == k].mean(axis=0).tolist()
            for k, p in enumerate(paths) if np.any(samples.run == k)}


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def markdown(rep: dict) -> str:
    """``report.md``: torque fit per joint, the identified bodies, the base parameters."""
    parts = [f"# Identification: {rep['spec_file']} ({rep['fit']} fit)", ""]
    if rep["no_model"]:
        parts += [rep["no_model"], ""]
    rows = []
    for j, name in enumerate(rep["joints"]):
        row = [name]
        for part in ("fit", "validate"):
            mt = rep["metrics"].get(part)
            row += ["—", "—"] if mt is None else [f"{mt['rmse'][j]:.4f}", f"{mt['r2'][j]:.4f}"]
        rows.append(row)
    parts += [_table(["joint", "RMSE fit (N m)", "R² fit", "RMSE held out (N m)",
                      "R² held out"], rows), ""]
    rows = [[part, log, *(f"{x:+.4f}" for x in values)]
            for part, logs in rep.get("run_mean_residual", {}).items()
            for log, values in logs.items()]
    parts += ["Mean residual (predicted − measured, N m) of every log:", "",
              _table(["part", "log", *rep["joints"]], rows), ""]
    s = rep["samples"]
    parts += [f"Samples: {s['fit']} fitted, {s['validate']} held out; masked:"
              f" {s['masked'].get('saturation', 0)} saturated, {s['masked'].get('outliers', 0)}"
              f" outliers. Condition number of the weighted base regressor:"
              f" {rep['condition_number']:.4g}.", ""]
    rows = [[name, f"{b['mass']:.5g}", ", ".join(f"{x:.4g}" for x in b["com"]),
             ", ".join(f"{x:.4g}" for x in b["inertia"]), f"{b['armature']:.4g}",
             f"{b['damping']:.4g}", f"{b['friction']:.4g}"]
            for name, b in rep["bodies"].items()]
    parts += ["## Identified bodies", "",
              _table(["joint", "mass (kg)", "com (m)", "inertia at com (kg m²)",
                      "armature (kg m²)", "viscous (N m s/rad)", "Coulomb (N m)"], rows), ""]
    rows = [[b["name"], f"{b['value']:.6g}", f"{b['std']:.3g}",
             "—" if b["relative_std_percent"] is None else f"{b['relative_std_percent']:.3g}"]
            for b in rep["base"]]
    parts += ["## Base parameters", "", _table(["base parameter", "value", "std",
                                                "relative std (%)"], rows), ""]
    return "\n".join(parts)


def figures(rep: dict, trace: dict | None, out: Path) -> list[Path]:
    """Measured against predicted torque per joint on the first held-out log (``trace``:
    ``measured`` and ``predicted``, (N, m)), and the histogram of its residuals (nothing
    without held-out logs)."""
    if trace is None:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    measured, predicted = np.asarray(trace["measured"]), np.asarray(trace["predicted"])
    m = measured.shape[1]
    fig, axes = plt.subplots(m, 1, figsize=(8, 2.2 * m), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(measured[:, j], lw=1.0, label="measured (filtered)")
        ax.plot(predicted[:, j], lw=1.0, ls="--", label="identified model")
        ax.set_ylabel(f"τ {rep['joints'][j]} (N m)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("sample of the first held-out log")
    fig.tight_layout()
    paths = [out / "validation_torque.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3))
    res = predicted - measured
    edges = np.histogram_bin_edges(res, bins=60)
    for j in range(m):
        ax.stairs(np.histogram(res[:, j], bins=edges)[0], edges, label=rep["joints"][j])
    ax.set_xlabel("held-out torque residual (N m)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "residual_histogram.png")
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)
    return paths
