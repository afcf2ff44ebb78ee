"""``python -m benchmarks.regressor_ops [--json PATH] [--md PATH]``: do a chain's dynamics cost
fewer operations as its base regressor times the base parameters than as the lumped kernels
emit them?

For each robot (UR5, Panda) the base regressor Y_b(q, q̇, q̈) of the build (Newton–Euler's
columns, :mod:`codegen.regressor`) gives, with the base parameters β as the kernel's input (as
the lumped kernels take their lumped vector):

* the mass matrix: column j of B is ∂(Y_b β)/∂q̈_j = (Y_b(q, 0, e_j) − Y_b(q, 0, 0)) β, exact
  because Y_b is linear in q̈ (its lower triangle, mirrored);
* the gravity vector g = Y_b(q, 0, 0) β;
* the inverse dynamics τ = Y_b(q, q̇, q̈) β (friction columns included: a few operations);

each optimised by the same CSE as every kernel (:func:`codegen.emit.cse.optimize`) and counted
by :func:`codegen.emit.cse.op_counts`, beside the built lumped kernels' counts (the manifest).
The issue's target was −30 % forward-dynamics operations from the regressor form where it has
fewer; this measures whether it has.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from importlib import resources

import numpy as np
import sympy as sp

ROBOTS = ("ur5", "panda")


def _product(reg, kept, beta, sub_state, chain):
    """Y_b β with the state symbols replaced by ``sub_state``; the regressor's intermediates
    defined anew in ``chain`` (each substitution its own names)."""
    sub = dict(sub_state)
    for sym, expr in reg.defs:
        sub[sym] = chain.define(sp.Symbol(f"{chain.prefix}{sym.name}", real=True),
                                expr.xreplace(sub))
    Y = reg.Y.extract(list(range(len(reg.q))), kept).xreplace(sub)
    return [sum((Y[i, k] * beta[k] for k in range(len(kept))), sp.Integer(0))
            for i in range(Y.rows)]


def regressor_form_ops(robot: str) -> dict:
    """Operation counts of B, g and τ from the base regressor (see the module docstring) and of
    the built lumped kernels, for the built-in ``robot``."""
    from codegen.emit.cse import op_counts, optimize
    from codegen.ir import Intermediates, Kernel, vec
    from codegen.regressor import (
        COULOMB_SCALE,
        base_parameters,
        derive_regressor,
        evaluate,
    )
    from ftsm_fast.core.loader import load_model
    from ftsm_fast.core.manifest import model_folder, read_manifest
    from ftsm_fast.core.standard import standard_values
    from ftsm_fast.describe.descriptions import load_spec

    start = time.perf_counter()
    manifest = read_manifest(model_folder(robot)[0])
    with resources.as_file(resources.files("ftsm_fast") / "robots" / f"{robot}.toml") as path:
        spec = load_spec(path)
    reg = derive_regressor(spec)
    base = base_parameters(reg, manifest["param_values"])
    kept = base.kept
    m = len(reg.q)
    q, qd, qdd = vec("q", m), vec("qd", m), vec("qdd", m)
    params = vec("params", len(reg.params))
    beta = vec("beta", len(kept))
    vc = sp.Symbol(COULOMB_SCALE, real=True)
    fixed = dict(zip([*reg.params, reg.vc], [*params, vc], strict=True))
    zero = [sp.Integer(0)] * m

    def state(qd_values, qdd_values):
        return {**fixed, **dict(zip(reg.q, q, strict=True)),
                **dict(zip(reg.qd, qd_values, strict=True)),
                **dict(zip(reg.qdd, qdd_values, strict=True))}

    # the values every form is checked at: our model's kernels against the regressor form
    model = load_model(robot)
    rng = np.random.default_rng(7)
    x = {"q": rng.uniform(-np.pi, np.pi, (1, m)), "qd": rng.uniform(-2, 2, (1, m)),
         "qdd": rng.uniform(-5, 5, (1, m)), "params": np.asarray(model.params)[None, :],
         COULOMB_SCALE: np.full(1, 0.1)}
    x["beta"] = (base.K @ standard_values("chain", model.param_names, model.params))[None, :]
    tau = np.empty(m)  # the kernel: Model.inverse_dynamics adds the description's friction
    model.kernels.inverse_dynamics(x["q"][0], x["qd"][0], x["qdd"][0], model.params, tau)
    expected = {"gravity": model.gravity(x["q"][0]),
                "mass_matrix": model.mass_matrix(x["q"][0]).ravel(), "inverse_dynamics": tau}
    error = {}

    def count(name, outputs, chain, inputs):
        program = optimize(Kernel(name, name, inputs, [("out", outputs)], chain.defs))
        (value,) = evaluate(program, {k: x[k] for k, _ in inputs})
        error[name] = float(np.abs(value[0] - expected[name]).max()
                            / max(np.abs(expected[name]).max(), 1.0))
        return sum(op_counts(program).values())

    ins = [("q", q), ("params", params), ("beta", beta)]
    chain = Intermediates("_g")
    g = _product(reg, kept, beta, state(zero, zero), chain)
    ops = {"gravity": count("gravity", g, chain, ins)}
    chain = Intermediates("_B")
    g_B = _product(reg, kept, beta, state(zero, zero), chain)
    columns = []
    for j in range(m):
        e_j = [sp.Integer(1 if i == j else 0) for i in range(m)]
        sub_chain = Intermediates(f"_B{j + 1}")
        col = _product(reg, kept, beta, state(zero, e_j), sub_chain)
        chain.defs += sub_chain.defs
        columns.append([a - b for a, b in zip(col, g_B, strict=True)])
    # B is symmetric: its lower triangle (column j, rows i ≥ j) mirrored, as the lumped kernel
    B = [columns[min(i, j)][max(i, j)] for i in range(m) for j in range(m)]
    ops["mass_matrix"] = count("mass_matrix", B, chain, ins)
    chain = Intermediates("_t")
    tau = _product(reg, kept, beta, state(qd, qdd), chain)
    ops["inverse_dynamics"] = count("inverse_dynamics", tau, chain,
                                    [("q", q), ("qd", qd), ("qdd", qdd), *ins[1:],
                                     (COULOMB_SCALE, [vc])])
    built = {k: sum(manifest["kernels"][f"{k}_lumped"]["ops"].values()) for k in ops}
    assert max(error.values()) < 1e-12, error  # the counts are of the right expressions
    return {"robot": robot, "base_parameters": len(kept), "regressor_form_ops": ops,
            "lumped_kernel_ops": built,
            "ratio": {k: ops[k] / built[k] for k in ops},
            "max_relative_difference_from_our_kernels": error,
            "seconds": time.perf_counter() - start}


def markdown(rows: list[dict]) -> str:
    """The table of the performance page (operation counts: the same on every machine)."""
    lines = ["| robot | base parameters | kernel | regressor form (ops) | lumped kernel (ops) |"
             " ratio | values agree to |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        for k, v in r["regressor_form_ops"].items():
            agree = max(r["max_relative_difference_from_our_kernels"][k], 1e-16)
            lines.append(f"| {r['robot']} | {r['base_parameters']} | {k} | {v} |"
                         f" {r['lumped_kernel_ops'][k]} | {r['ratio'][k]:.2f} |"
                         f" 1e{int(np.ceil(np.log10(agree)))} |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from ftsm_fast.cli import output_file

    parser = argparse.ArgumentParser(prog="python -m benchmarks.regressor_ops",
                                     description=__doc__)
    parser.add_argument("--json", default=None, type=output_file, help="write the results")
    parser.add_argument("--md", default=None, type=output_file, help="write the table")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    rows = []
    for robot in ROBOTS:
        print(f"regressor form: {robot}", file=sys.stderr, flush=True)
        rows.append(regressor_form_ops(robot))
    print(markdown(rows))
    if args.md:
        with open(args.md, "w") as fh:
            fh.write(markdown(rows) + "\n")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    from ftsm_fast.cli import run as run_cli

    run_cli(main)
