"""Lumped parameters: every kernel's twin ``K_lumped(…, lumped(params), …)`` computes what ``K(…,
params, …)`` computes, on every backend, at random states and parameters; each lumped entry is
the expression the manifest prints; the twins of the planar arm are exactly the raw kernels
(symbolically); and a twin does fewer operations than its kernel."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from ftsm_fast import load_model
from ftsm_fast.core.gains import gain_vector
from tests.helpers.randoms import random_params, random_state

#: Relative agreement of a twin with its kernel (the issue's bound), scaled by max(|raw|, 1) and,
#: for the kernels that solve with B, by cond(B): both routes round differently before the solve.
RTOL = 1e-13
SOLVES = ("mass_matrix_inv", "f", "forward_dynamics", "M0", "Mprime", "observer")


def _inputs(model, kernel: str, rng, q, qd) -> dict:
    """Finite inputs of ``kernel`` by argument name: the state given, a step's default gains
    (the observer's ε0, ε1), the model's parameters, random references and controller state."""
    out = {}
    for a in model.arguments(kernel):
        name, size = a["name"], a["size"]
        if a["kind"] in ("out", "fault"):
            continue
        if name in ("q", "qd"):
            out[name] = q if name == "q" else qd
        elif name == "params":
            out[name] = model.params
        elif name in ("t", "dt"):
            out[name] = 0.7 if name == "t" else 1e-3
        elif name == "gains":
            out[name] = gain_vector(model, kernel) if kernel in model.controllers else \
                np.array([2.0, 5.2])
        else:
            out[name] = rng.uniform(-2.0, 2.0, size)
    return out


def _call(model, kernel: str, inputs: dict) -> dict[str, np.ndarray]:
    if model.backend == "casadi":
        return model.kernel(kernel).call(inputs)
    outs = {a["name"]: buf for a, buf in zip(
        [a for a in model.arguments(kernel) if a["kind"] in ("out", "fault")],
        model.output_buffers(kernel), strict=True)}
    ins = [inputs[a["name"]] for a in model.arguments(kernel) if a["kind"] in ("in", "scalar")]
    getattr(model.kernels, kernel)(*ins, *outs.values())
    return outs


@pytest.mark.parametrize("backend", ["numba", "casadi"])
@pytest.mark.parametrize("name", ["arm3", pytest.param("ur5", marks=pytest.mark.slow)])
def test_every_twin_equals_its_kernel_at_random_states_and_parameters(name, backend, rng):
    nominal = load_model(name)
    for trial in range(6):
        params = dict(zip(nominal.param_names, nominal.params, strict=True)) if trial == 0 else \
            random_params(rng, nominal.m) if name == "arm3" else \
            {k: v * rng.uniform(0.5, 1.5) for k, v in zip(nominal.param_names, nominal.params,
                                                          strict=True)}
        model = load_model(name, backend=backend, params=params)
        lumped = model.lumped
        assert lumped.shape == (model.manifest["lumped"]["size"],)
        assert np.all(np.isfinite(lumped))
        q, qd = random_state(rng, model.m)
        for kernel, twin in model.manifest["lumped"]["twins"].items():
            inputs = _inputs(model, kernel, rng, q, qd)
            raw = _call(model, kernel, inputs)
            lumped_inputs = {("lumped" if k == "params" else k): (lumped if k == "params" else v)
                             for k, v in inputs.items()}
            got = _call(model, twin, lumped_inputs)
            assert list(got) == list(raw), twin
            cond = np.linalg.cond(model.mass_matrix(q)) if kernel in SOLVES or \
                kernel in model.controllers else 1.0
            for out, ref in raw.items():
                if out == "fault":
                    assert got[out][0] == ref[0] == 0, (twin, out)
                    continue
                scale = max(np.max(np.abs(ref)), 1.0)
                err = np.max(np.abs(got[out] - ref)) / scale
                assert err <= RTOL * cond, (name, backend, twin, out, err, cond)


@pytest.mark.parametrize("name", ["arm3", "ur5"])
def test_each_lumped_entry_is_the_expression_the_manifest_prints(name, rng):
    """The manifest's text of each entry, parsed by SymPy from the parameter names alone (not
    the generated code), evaluates to the lumped kernel's output."""
    model = load_model(name)
    symbols = {n: sp.Symbol(n) for n in model.param_names}
    entries = [sp.sympify(text, locals=symbols) for text in model.manifest["lumped"]["entries"]]
    values = {symbols[n]: v * rng.uniform(0.5, 1.5) for n, v in zip(
        model.param_names, model.params, strict=True)}
    params = np.array([float(values[symbols[n]]) for n in model.param_names])
    want = np.array([float(e.xreplace(values)) for e in entries])
    got = model.lump(params)
    assert np.allclose(got, want, rtol=1e-14, atol=1e-300)


def test_planar_twins_are_the_raw_kernels_exactly():
    """Substituting each entry's expression back into the arm's twins gives the raw kernels'
    own expressions: B, n, C and g, term for term (a symbolic identity, no rounding)."""
    from codegen.kernels import KernelBuilder
    from codegen.lumping import lump
    from codegen.model import derive
    from ftsm_fast.describe.descriptions import load_spec

    kb = KernelBuilder(derive(load_spec("arm3")))
    raw = {k.name: k for k in kb.dynamics_kernels()}
    lumper_kernel, *twins = lump(list(raw.values()), kb.params)
    (_, entries), = lumper_kernel.outputs
    (_, symbols), = [i for i in twins[0].inputs if i[0] == "lumped"]
    back = dict(zip(symbols, entries, strict=True))
    for twin in twins:
        kernel = raw[twin.name.removesuffix("_lumped")]
        if kernel.name not in ("mass_matrix", "coriolis", "gravity", "bias"):
            continue
        assert not twin.defs and not kernel.defs
        (_, got), = twin.outputs
        (_, want), = kernel.outputs
        for g, w in zip(got, want, strict=True):
            assert g.free_symbols.isdisjoint(kb.params)
            assert sp.expand(g.xreplace(back) - w) == 0, twin.name


@pytest.mark.parametrize("kernel, most", [("step", 0.75), ("f", 0.6), ("forward_dynamics", 0.6),
                                          ("mass_matrix", 0.35)])
def test_twins_of_the_paper_arm_do_fewer_operations(kernel, most):
    """The build's own op counts (manifest): the parameter-only work left the hot kernels."""
    ops = load_model("arm3").manifest["kernels"]
    raw, twin = sum(ops[kernel]["ops"].values()), sum(ops[kernel + "_lumped"]["ops"].values())
    assert twin <= most * raw, (kernel, twin, raw)



def test_lump_refuses_bad_parameters_naming_them():
    from ftsm_fast.core.validation import SpecError

    model = load_model("arm3")
    bad = model.params.copy()
    bad[model.param_names.index("m_l2")] = -1.0
    with pytest.raises(SpecError, match="m_l2"):
        model.lump(bad)
    with pytest.raises(ValueError, match="params"):
        model.lump(model.params[:-1])
    with pytest.raises(KeyError, match="no lumped twin"):
        model.lumped_twin("lumped")


def test_the_models_lumped_vector_follows_its_parameters_changed_in_place():
    model = load_model("arm3")
    before = model.lumped.copy()
    model.params[model.param_names.index("m_l2")] *= 2.0
    assert not np.array_equal(model.lumped, before)
    assert np.array_equal(model.lumped, model.lump(model.params))


def test_lump_refuses_a_parameter_beyond_the_magnitude_bound():
    model = load_model("arm3")
    huge = model.params.copy()
    huge[model.param_names.index("k_r1")] = 1e200  # k_r1² I_m1 would overflow
    with pytest.raises(ValueError, match=r"'k_r1' = 1e\+200 must lie in \[-1e\+09, 1e\+09\]"):
        model.lump(huge)
