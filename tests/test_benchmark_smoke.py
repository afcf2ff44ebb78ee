"""`python -m benchmarks` with tiny counts: every variant computes the same step as ours and the
JSON has its documented shape. Correctness only: no timing assertions."""

from __future__ import annotations

from benchmarks.harness import TOLERANCE, markdown, run

VARIANTS = {"numba_py", "numba_loop", "numba_loop_unchecked", "c_loop", "casadi_numpy",
            "casadi_buffer", "lambdify", "pinocchio_numpy"}


def test_every_variant_computes_the_same_step_and_json_shape():
    res = run(quick=True, progress=lambda _: None, rounds=1, counts={k: 20 for k in VARIANTS},
              scaling_ms=(2,), closed_loop=False)
    step = res["step"]
    assert VARIANTS <= set(step["variants"])
    for name, err in step["correctness_max_rel_error"].items():
        assert err <= TOLERANCE, name
    for name in VARIANTS:  # pinocchio_cpp is None unless its C++ build is cached
        assert {"median_ns", "p99_ns", "p999_ns", "max_ns"} <= set(step["variants"][name])
    assert step["lower_bound_ns"] > 0
    assert isinstance(step["entry_checks_ns"], float)
    assert {"machine", "step", "scaling", "closed_loop"} <= set(res)
    assert res["scaling"] and {"m", "ops", "ns", "build_s"} <= set(res["scaling"][0])
    assert "| numba_loop |" in markdown(res)
