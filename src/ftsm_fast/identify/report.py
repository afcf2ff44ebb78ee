"""What ``python -m ftsm_fast identify`` writes: the identified model (a robot TOML around the
structure's URDF, built), ``report.json``, ``report.md`` and the figures."""

from __future__ import annotations

import shutil
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from ftsm_fast.core.outputs import replace_folder
from ftsm_fast.core.validation import SpecError
from ftsm_fast.describe.toml_writer import robot_toml
from ftsm_fast.identify import fit as fits


def standard_estimate(problem, result) -> np.ndarray:
    """Standard values of a fit: the physical fit's, else the prior with the change of every
    base parameter put on the standard parameter it is named after (β = K π, and K is the
    identity on those: OLS and WLS determine only β; spreading a change over a regrouped sum
    would move, e.g., an armature the data never saw)."""
    if result.pi is not None:
        return result.pi
    pi = problem.prior.copy()
    pi[problem.base] += result.beta - problem.K @ problem.prior
    return pi


def estimated_bodies(problem, pi: np.ndarray, desc) -> list[dict]:
    """Per joint, what the description of the estimates ``pi`` holds: a chain's bodies
    (:func:`ftsm_fast.identify.fit.bodies`) or a planar arm's links
    (:func:`ftsm_fast.identify.fit.planar_links`);
    friction the spec leaves out of the fit stays the description's."""
    out = fits.bodies(problem.names, pi, desc.m) if problem.family == "chain" else \
        fits.planar_links(problem.names, pi, desc.m, desc.links[0].k_r)
    parts = desc.joints if problem.family == "chain" else desc.links
    for i, (body, part) in enumerate(zip(out, parts, strict=True), start=1):
        for field, key in (("fv", "damping"), ("fc", "friction")):
            if f"{field}{i}" not in problem.names:
                body[key] = getattr(part, key)
    return out


def description(spec, desc, problem, result, folder: Path) -> Path:
    """The identified description in ``folder``: a robot TOML around a copy of the structure's
    URDF, or a planar TOML."""
    folder.mkdir(parents=True, exist_ok=True)
    name = spec.name or f"{desc.name}_identified"
    bodies = estimated_bodies(problem, standard_estimate(problem, result), desc)
    comments = [f"Identified by `python -m ftsm_fast identify {spec.path.name}`"
                f" ({result.kind} fit);"]
    doc: dict = {"name": name, **{f: getattr(desc, f) for f in ("g0", "f_s", "f_d")}}
    if problem.family == "chain":
        urdf = Path(desc.files[0] if desc.files else desc.source)
        shutil.copyfile(urdf, folder / urdf.name)
        comments.append("the structure (kinematics, axes, conventions) is the URDF's.")
        doc["urdf"] = urdf.name
        if spec.coulomb_law != "tanh":
            doc["coulomb_law"] = spec.coulomb_law
        tip = tomllib.loads(spec.model.read_text()).get("tip") \
            if spec.model.suffix == ".toml" else None
        if tip is not None:  # the chain the structure runs along (fields TOML reading checked)
            doc["tip"] = tip
        for key in ("passive", "brake"):
            joints = [j.name for j in desc.joints if getattr(j, key)]
            if joints:
                doc[key] = joints
        doc["joint"] = {joint.name: {**body, **({"effort": joint.effort}
                                                if joint.effort != float("inf") else {})}
                        for joint, body in zip(desc.joints, bodies, strict=True)}
    else:
        comments.append("the geometry (link lengths a) is the structure's.")
        for key, joints in (("passive", desc.passive), ("brake", [
                i for i, b in enumerate(desc.brakes) if b])):
            if joints:
                doc[key] = [i + 1 for i in joints]
        doc["link"] = [{"a": link.a, **values}
                       for link, values in zip(desc.links, bodies, strict=True)]
    path = folder / f"{name}.toml"
    path.write_text(robot_toml(doc, comments))
    return path


def write_model(spec, desc, structure, problem, result, out: Path) -> tuple[Path | None, str]:
    """``out/description/`` and the built model ``out/model/`` (None and the reason when the
    estimates are not a physical robot: OLS/WLS estimates may not be)."""
    from ftsm_fast.core.building import ensure_built

    toml = description(spec, desc, problem, result, out / "description")
    target = out / "model"
    with tempfile.TemporaryDirectory() as tmp:
        try:
            model = ensure_built(toml, tmp, replace=True)
        except SpecError as exc:
            hint = "" if result.kind == "physical" else \
                " (fit = \"physical\" gives a physical set)"
            return None, f"no model built: {exc}{hint}"
        built = model.folder
        joints = [j["name"] for j in model.manifest["joints"]]
        if joints != [j["name"] for j in structure.manifest["joints"]]:
            return None, (f"no model built: {toml} builds the joints {joints}, the structure has"
                          f" {[j['name'] for j in structure.manifest['joints']]}")
        replace_folder(built, target, "python -m ftsm_fast identify")
    return target, ""


#: A base parameter whose standard deviation exceeds this share of its value: not identifiable.
NOT_IDENTIFIABLE_STD = 1.0
#: A parameter the physical fit keeps ≥ 0 (armature, viscous and Coulomb friction) is at its
#: bound when it is below this (SI units) and below this share of its prior: the data pushed it
#: to zero, and its value is the constraint's, not the data's.
AT_BOUND = 1e-6
#: The standard parameters the physical fit keeps ≥ 0, by their field.
NONNEGATIVE = ("ia", "fv", "fc", "im", "imk", "imkk", "mm")


def flags(problem, result, pi: np.ndarray) -> dict[str, str]:
    """What the data could not tell, by parameter name: "not identifiable" (a base parameter
    with relative std above :data:`NOT_IDENTIFIABLE_STD`) and "at bound" (a parameter held at
    0 by the physical fit's constraint, :data:`AT_BOUND`)."""
    out = {}
    for c, b, sd in zip(problem.base, result.beta, result.beta_std, strict=True):
        if b == 0 or not np.isfinite(sd) or sd > NOT_IDENTIFIABLE_STD * abs(b):
            out[problem.names[c]] = "not identifiable"
    if result.kind == "physical":
        for k, name in enumerate(problem.names):
            field = name.rstrip("0123456789")
            if field in NONNEGATIVE and pi[k] < AT_BOUND and \
                    pi[k] <= AT_BOUND * max(abs(problem.prior[k]), 1.0):
                out[name] = "at bound"
    return out


def torque_metrics(measured: np.ndarray, predicted: np.ndarray) -> dict[str, list[float]]:
    """Per joint: RMSE (N m) and R² of ``predicted`` against ``measured`` (both (N, m))."""
    err = predicted - measured
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    var = np.var(measured, axis=0)
    r2 = 1.0 - np.mean(err ** 2, axis=0) / np.where(var > 0, var, np.nan)
    return {"rmse": rmse.tolist(), "r2": r2.tolist()}


def report(spec, structure, desc, problem, result, fitted, held, model_dir, why_no_model,
           timings) -> dict:
    """The report's content (``report.json``)."""
    m = structure.m
    names = [j["name"] for j in structure.manifest["joints"]]
    pi = standard_estimate(problem, result)
    offsets = np.array([pi[problem.names.index(f"offset{j + 1}")] for j in range(m)]) \
        if spec.offset else np.zeros(m)
    kept = fitted.select(result.keep)
    flagged = flags(problem, result, pi)
    out = {
        "spec": {k: v for k, v in spec.raw.items()},
        "spec_file": spec.path.name,
        "fit": result.kind, "solver": result.solver,
        "joints": names,
        "samples": {"fit": len(kept), "validate": 0 if held is None else len(held),
                    "masked": dict(fitted.masked)},
        "filter": dict(spec.filter),
        "condition_number": result.cond,
        "residual_rms": result.sigma.tolist(),
        "base": [{"name": problem.names[c], "value": float(b), "std": float(s),
                  "relative_std_percent": float(100 * s / abs(b)) if b != 0 else None,
                  "flag": flagged.get(problem.names[c])}
                 for c, b, s in zip(problem.base, result.beta, result.beta_std, strict=True)],
        "flags": flagged,
        "standard": dict(zip(problem.names, map(float, pi), strict=True)),
        "pseudo_inertia_min_eigenvalue": fits.pseudo_inertia_eigenvalues(
            problem.names, pi, m, problem.family).tolist(),
        "bodies": dict(zip(names, estimated_bodies(problem, pi, desc), strict=True)),
        "offsets": offsets.tolist(),
        "model": None if model_dir is None else model_dir.name,
        "no_model": why_no_model,
        "timings_s": timings,
    }
    # the written model's torques: Y π of the fitted columns plus the friction the spec left
    # out at the structure's values (the model keeps it), every term filtered as the measured τ
    # was, with the fitted sensor offsets (the built model's inverse dynamics is the same
    # without the offsets: tests/identify/test_identify.py)
    def predict(samples):
        return problem.torque(structure, samples, pi)

    fitted_pred = predict(kept)
    out["metrics"] = {"fit": torque_metrics(kept.tau, fitted_pred)}
    out["run_mean_residual"] = {"fit": run_means(kept, fitted_pred, spec.data)}
    if held is not None:
        pred = predict(held)
        out["metrics"]["validate"] = torque_metrics(held.tau, pred)
        out["run_mean_residual"]["validate"] = run_means(held, pred, spec.validate)
        out["validation_trace"] = {"measured": held.tau[held.run == 0],
                                   "predicted": pred[held.run == 0],
                                   "t": held.t[held.run == 0]}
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
              f" {s['masked'].get('glitch', 0)} near a glitch,"
              f" {s['masked'].get('saturation', 0)} saturated, {s['masked'].get('outliers', 0)}"
              f" outliers. Condition number of the weighted base regressor:"
              f" {rep['condition_number']:.4g}.", ""]
    fields = list(dict.fromkeys(f for b in rep["bodies"].values() for f in b))
    rows = [[name, *("—" if f not in b else ", ".join(f"{x:.4g}" for x in b[f])
                     if isinstance(b[f], list) else f"{b[f]:.5g}" for f in fields)]
            for name, b in rep["bodies"].items()]
    units = {"mass": "mass (kg)", "com": "com (m)", "inertia": "inertia at com (kg m²)",
             "armature": "armature (kg m²)", "rotor_coupling": "rotor coupling κ (kg m²)",
             "damping": "viscous (N m s/rad)",
             "friction": "Coulomb (N m)", "l": "l (m)", "m_l": "m_l (kg)", "I_l": "I_l (kg m²)",
             "m_m": "m_m (kg)", "I_m": "I_m (kg m²)", "k_r": "k_r"}
    parts += ["## Identified bodies", "", _table(["joint", *(units[f] for f in fields)], rows),
              ""]
    rows = [[b["name"], f"{b['value']:.6g}", f"{b['std']:.3g}",
             "—" if b["relative_std_percent"] is None else f"{b['relative_std_percent']:.3g}",
             b.get("flag") or ""]
            for b in rep["base"]]
    parts += ["## Base parameters", "", _table(["base parameter", "value", "std",
                                                "relative std (%)", "flag"], rows), ""]
    others = {k: v for k, v in rep.get("flags", {}).items()
              if k not in {b["name"] for b in rep["base"]}}
    if rep.get("flags"):
        parts += [f"Flags: a base parameter with relative std above"
                  f" {100 * NOT_IDENTIFIABLE_STD:g} % is not identifiable from these logs; a"
                  " parameter the physical fit keeps ≥ 0 and holds at 0 is at bound (its value"
                  " is the constraint's)"
                  + ("; standard parameters: " + ", ".join(f"{k} {v}" for k, v in others.items())
                     if others else "") + ".", ""]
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
    t = np.asarray(trace["t"])
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(t, measured[:, j], lw=1.0, label="measured (filtered)")
        ax.plot(t, predicted[:, j], lw=1.0, ls="--", label="identified model")
        ax.set_ylabel(f"τ {rep['joints'][j]} (N m)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("t (s) in the first held-out log")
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
