"""Plants for the sampled-data loop, as Numba functions over the generated dynamics kernels.

The compiled ``accel`` of each model's generated ``sim_loop.py`` implements them (emitted from
``codegen/emit/templates`` so Numba can cache it); it writes the joint accelerations (m) for the
active torques u_a (n) held by the zero-order hold:

* ``paper``  — eqs. 88–91 as the paper simulates them: q̈_a = M0 u + D + f with
  f = −B⁻¹(C [q̇_a, 0] + g) and D = −B⁻¹(f_s sgn(q̇) + f_d q̇ + τ1 [1 … 1]) (eq. 90 with sgn(q̇) of
  eq. 69 instead of the printed sign(q)); the passive joint is held (q̈_p = 0) and the brake's
  reaction torque is ignored, exactly as eqs. 88–91 do.
* ``locked`` — a physically locked brake: joint p is rigid, its torque is the constraint reaction,
  so the active joints obey B_aa q̈_a + n_a(q, [q̇_a, 0]) + friction_a + τ1 = u. The paper's M0 in
  the controller then differs from the plant (B_aa⁻¹ ≠ M0): the mismatch is disturbance.
* ``free``   — no brake: the passive joint moves, u_p = 0: q̈ = B⁻¹(u − n − friction − τ1 1).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ftsm_fast.numba_cache import ensure_cache_for

ensure_cache_for(__file__)
PLANTS = ("paper", "locked", "free")


@njit(cache=True)
def solve_spd_inplace(A, b, k):
    """Solve the leading k×k SPD block A x = b in place (Cholesky; b becomes x). No allocation."""
    for j in range(k):
        d = A[j, j]
        for p in range(j):
            d -= A[j, p] * A[j, p]
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, k):
            v = A[i, j]
            for p in range(j):
                v -= A[i, p] * A[j, p]
            A[i, j] = v / d
    for i in range(k):
        v = b[i]
        for p in range(i):
            v -= A[i, p] * b[p]
        b[i] = v / A[i, i]
    for i in range(k - 1, -1, -1):
        v = b[i]
        for p in range(i + 1, k):
            v -= A[p, i] * b[p]
        b[i] = v / A[i, i]


def plant_code(kind: str) -> int:
    """Integer code of a plant name, as the compiled loop selects it."""
    if kind not in PLANTS:
        raise ValueError(f"unknown plant {kind!r} (known: {', '.join(PLANTS)})")
    return PLANTS.index(kind)
