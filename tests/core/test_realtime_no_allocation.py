"""The compiled step allocates nothing (Numba's NRT allocation statistics), and the compiled closed
loop allocates only its fixed scratch, independent of the number of samples."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

PROBE = textwrap.dedent("""
    import numpy as np
    from numba import njit
    from numba.core.runtime import rtsys
    from ftsm_fast import load_model
    from ftsm_fast.sim.experiments import run_scenario
    from ftsm_fast.core.gains import gain_vector
    arm = load_model("arm3")
    k, p = arm.kernels, arm.params
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([0.3, -0.2, 0.0])
    for name in ("step", "step_implicit", "step_free"):
        fn = getattr(k, name)
        free = name == "step_free"
        r = 3 if free else 2
        state = np.array([0.0]) if free else np.array([1.0, 1.0, 0, 0])
        a = (0.1, q, qd, state, np.zeros(r), np.ones(r), np.ones(r), np.full(r, 0.5),
             gain_vector(arm, name), p, 1e-4, *arm.output_buffers(name))
        @njit
        def many(count, t, q, qd, c, r, rd, rdd, e0, g, p, dt, u, cn, d, f):
            for _ in range(count):
                fn(t, q, qd, c, r, rd, rdd, e0, g, p, dt, u, cn, d, f)

        many(1, *a)
        # Calling from Python boxes the array arguments (a fixed number of allocations per call);
        # the kernel itself must add none per sample: 10 and 10000 calls allocate the same.
        s0 = rtsys.get_allocation_stats()
        many(10, *a)
        s1 = rtsys.get_allocation_stats()
        many(10000, *a)
        s2 = rtsys.get_allocation_stats()
        assert s2.alloc - s1.alloc == s1.alloc - s0.alloc, (name, s0, s1, s2)
        assert a[-1][0] == 0, (name, a[-1])  # the step ran: no fault (e.g. a wrong size)
    # the closed loop: scratch once per run, nothing per sample
    run_scenario("A1", duration=0.001)
    s0 = rtsys.get_allocation_stats()
    run_scenario("A1", duration=0.001)
    s1 = rtsys.get_allocation_stats()
    run_scenario("A1", duration=0.1)
    s2 = rtsys.get_allocation_stats()
    assert s2.alloc - s1.alloc == s1.alloc - s0.alloc, (s0, s1, s2)
    print("ok")
""")


@pytest.mark.slow
def test_step_kernels_and_loop_allocate_nothing_per_sample():
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"
