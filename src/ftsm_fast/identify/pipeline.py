"""``python -m ftsm_fast identify SPEC.toml --out DIR``: a model's dynamic parameters from logs.

The pipeline: read the spec (:mod:`ftsm_fast.identify.spec`) → read each log, mask, filter
zero-phase and differentiate (:mod:`ftsm_fast.identify.logs`) → with ``--cv``, choose the
filter, friction columns, estimator and offsets by cross-validation
(:mod:`ftsm_fast.identify.crossval`) → stack the base regressor of the structure model
(:mod:`codegen.regressor`, a generated kernel) → fit (:mod:`ftsm_fast.identify.fit`) → write
``DIR/model`` (a built model whose default parameters are the estimates, friction included),
``DIR/report.json``, ``DIR/report.md``, figures and, with ``--cv``, ``DIR/cv.json`` and
``DIR/cv.md``; with the spec's ``dfki``, ``DIR/model_parameters.yml``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ftsm_fast.core.outputs import claim, finite_json, json_text
from ftsm_fast.core.progress import announced
from ftsm_fast.identify.logs import load_samples
from ftsm_fast.identify.spec import IdentifySpec, read_spec

#: The files ``identify`` writes into DIR beside model/ and description/ (report.json and
#: report.md always; the rest by the spec and the options).
OUTPUTS = ("report.json", "report.md", "cv.json", "cv.md", "model_parameters.yml",
           "validation_torque.png", "residual_histogram.png")


def _structure(spec: IdentifySpec, root: Path, coupled: bool):
    """The structure model built into ``root`` and loaded, and its description; with
    ``coupled``, the spec's ``rotor_coupling`` joints carry a coupling (a robot TOML around
    the structure's, written into ``root``)."""
    from ftsm_fast.core.building import ensure_built
    from ftsm_fast.core.validation import SpecError
    from ftsm_fast.describe.descriptions import load_spec

    desc = load_spec(spec.model)
    unknown = [j for j in spec.rotor_coupling if j not in desc.joint_names]
    if spec.rotor_coupling and (desc.family != "chain" or unknown):
        raise SpecError(f"{spec.path}: field 'rotor_coupling' names joints of a chain's"
                        f" structure (joints: {', '.join(desc.joint_names)}), got"
                        f" {list(spec.rotor_coupling)!r}")
    if desc.family != "chain" and spec.coulomb_law != "tanh":
        raise SpecError(f"{spec.path}: field 'coulomb_law' = {spec.coulomb_law!r}: a planar"
                        " arm's model carries the tanh law only (a chain's carries any)")
    path = spec.model
    if coupled and spec.rotor_coupling:
        import tomllib

        from ftsm_fast.describe.toml_writer import robot_toml

        doc = tomllib.loads(path.read_text()) if path.suffix == ".toml" else {
            "name": desc.name}
        doc["urdf"] = str(Path(desc.files[0] if desc.files else desc.source).resolve())
        joints = doc.setdefault("joint", {})
        for j in spec.rotor_coupling:
            joints.setdefault(j, {})["rotor_coupling"] = 0.0
        path = Path(root) / "coupled_structure.toml"
        path.write_text(robot_toml(doc, ["the structure, its rotors coupled (identify)"]))
        desc = load_spec(path)
    return ensure_built(path, Path(root) / ("coupled" if coupled else "plain"),
                        replace=True), desc


def identify(spec_path: str | Path, out: str | Path, cv: bool = False,
             compare: str | None = None, log=None) -> dict:
    """Run the pipeline of ``spec_path`` into ``out``; returns the report (also written).

    ``cv``: choose the spec's ``[cv]`` choices by cross-validation first (``DIR/cv.json``,
    ``DIR/cv.md``; the report's ``cv``). ``compare="dfki"``: the cross-validation (of the spec's
    own choices alone without ``cv``) also refits DFKI's identification per fold and scores it
    and the spec's ``dfki`` file. ``log(line)`` hears the cross-validation's progress."""
    import dataclasses

    from ftsm_fast.core.validation import SpecError
    from ftsm_fast.identify import crossval
    from ftsm_fast.identify import fit as fits
    from ftsm_fast.identify import report as report_mod

    start = time.perf_counter()
    spec = read_spec(spec_path)
    if compare is not None and (compare != "dfki" or spec.dfki is None):
        raise SpecError(f"{spec.path}: --compare {compare} needs the spec's field 'dfki' (the"
                        " lab's model_parameters.yml of this double pendulum)"
                        if compare == "dfki" else f"--compare takes dfki, got {compare!r}")
    if compare:
        from ftsm_fast.identify.dfki import require_package

        require_package()  # before any work
    reference = None
    if spec.dfki is not None:
        from ftsm_fast.describe.double_pendulum import read_parameters

        reference = read_parameters(spec.dfki)
    if (cv or compare) and len(crossval.folds(spec)) < 2:
        raise SpecError(f"{spec.path}: cross-validation leaves one log (or group) out: field"
                        " 'data' needs at least two")
    out = claim(out, "python -m ftsm_fast identify")
    for name in OUTPUTS:  # a previous run's, which this one may not write again
        (out / name).unlink(missing_ok=True)
    timings: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        with announced("the structure model's kernels (a build of spec.model)", cached=False):
            t0 = time.perf_counter()
            couplings = (False, True) if spec.rotor_coupling and (cv or compare) else (
                bool(spec.rotor_coupling) and spec.couple,)
            built = {c: _structure(spec, Path(tmp), c) for c in couplings}
            structures = {c: b[0] for c, b in built.items()}
            timings["structure build"] = time.perf_counter() - t0
        structure = structures[couplings[-1]]
        m = structure.m
        joints = structure.manifest["joints"]
        effort = np.array([np.inf if j["effort"] is None else j["effort"] for j in joints])
        velocity = np.array([np.inf if not j.get("velocity") else j["velocity"]
                             for j in joints])
        table = None
        if cv or compare:
            t0 = time.perf_counter()
            if structure.manifest["family"] != "chain":  # (a planar model: tanh only)
                spec.cv["coulomb_law"] = ("tanh",)
            grid = None if cv else [crossval.own_choice(spec)]
            table = crossval.cross_validate(spec, structures, effort, velocity, grid,
                                            reference if compare else None, log)
            if cv:
                spec = crossval.with_choice(spec, table["choices"][table["best"]]["choice"])
            (out / "cv.json").write_text(json_text(finite_json(table), allow_nan=False))
            (out / "cv.md").write_text(crossval.markdown(table, [j["name"] for j in joints]))
            timings["cross-validation"] = time.perf_counter() - t0
        structure, desc = built[bool(spec.rotor_coupling) and spec.couple]
        t0 = time.perf_counter()
        samples = load_samples(spec.data, spec, m, effort, velocity)
        held = load_samples(spec.validate, spec, m, effort, velocity) if spec.validate else None
        timings["read and filter"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        problem = fits.Problem.of(structure, spec, samples)
        timings["stack"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = fits.estimate(problem, spec, structure, samples)
        samples.masked["outliers"] = result.outliers
        timings["fit"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        model_dir, why = report_mod.write_model(spec, desc, structure, problem, result, out)
        timings["model build"] = time.perf_counter() - t0
        timings["total"] = time.perf_counter() - start
        report = report_mod.report(spec, structure, desc, problem, result, samples, held,
                                   model_dir, why, timings)
    if table is not None:
        best = table["choices"][table["best"]]
        report["cv"] = {"choice": crossval.own_choice(spec) if cv else best["choice"],
                        "chosen_by_cv": cv, "held_out_rmse": {
                            k: best[k] for k in ("mean", "min", "max")},
                        **({"peers": {k: {x: v[x] for x in ("mean", "min", "max")}
                                      for k, v in table["peers"].items()}}
                           if "peers" in table else {}),
                        "free_simulation": table["free_simulation"]}
    if reference is not None and model_dir is not None:
        from ftsm_fast.core.loader import load_model
        from ftsm_fast.identify import dfki

        model = load_model(model_dir)
        p = dfki.from_model(model, reference)
        dfki.write_parameters(p, out / "model_parameters.yml")
        report["dfki_parameters"] = {**dataclasses.asdict(p), "source": "model_parameters.yml",
                                     "max_rigid_body_torque_difference": dfki.mapping_error(
                                         model, p)}
    trace = report.pop("validation_trace", None)  # the figures' data, not the report's
    (out / "report.json").write_text(json_text(finite_json(report), allow_nan=False))
    (out / "report.md").write_text(report_mod.markdown(report))
    report_mod.figures(report, trace, out)
    return report
