"""The compiled step allocates nothing (Numba's NRT allocation statistics), and the compiled closed
loop allocates only its fixed scratch, independent of the number of samples."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

PROBE = textwrap.dedent("""
    import numpy as np
    from numba import njit
    from numba.core.runtime import rtsys
    from ftsm_fast import load_model
    from ftsm_fast.experiments import run_scenario
    k = load_model("arm3").kernels
    q, qd = np.array([0.1, 0.2, 0.3]), np.array([0.3, -0.2, 0.0])
    g = np.array([2, 5.2, 2.9, 1, 0.4, 5 / 3, 1, 2, 0.0])
    p = load_model("arm3").params
    args = (0.1, q, qd, np.array([1.0, 1.0, 0, 0]), np.zeros(2), np.ones(2), np.ones(2),
            np.full(2, 0.5), g, p, 1e-4, np.zeros(2), np.zeros(4), np.zeros(10),
            np.zeros(1, dtype=np.int64))
    for name in ("step", "step_implicit", "step_free"):
        fn = getattr(k, name)
        if name == "step_free":
            a = (0.1, q, qd, np.array([0.0]), np.zeros(3), np.ones(3), np.ones(3),
                 np.full(3, 0.5), np.array([5.0, 0.1, 9 / 7, 2.0]), p, 1e-4, np.zeros(2),
                 np.zeros(1), np.zeros(9), np.zeros(1, dtype=np.int64))
        else:
            a = args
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


def test_step_kernels_and_loop_allocate_nothing_per_sample():
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"
