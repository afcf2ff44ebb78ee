"""Plants for the sampled-data loop, as Numba functions over the generated dynamics kernels.

All share one signature ``accel(q, qd, u_a, tau1, params, qdd, work)`` that writes the joint
accelerations (m) for the active torques u_a (n) held by the zero-order hold:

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


def make_plant(kernels, kind: str, m: int, active: tuple[int, ...], i_fs: int, i_fd: int):
    """Build the ``accel`` function of plant ``kind`` for a generated kernels module."""
    if kind not in PLANTS:
        raise ValueError(f"unknown plant {kind!r} (known: {', '.join(PLANTS)})")
    forward_dynamics, mass_matrix, bias = (kernels.forward_dynamics, kernels.mass_matrix,
                                           kernels.bias)
    act = np.array(active, dtype=np.int64)
    is_active = np.zeros(m, dtype=np.bool_)
    is_active[act] = True
    n = len(active)
    free = kind == "free"
    locked = kind == "locked"

    @njit
    def friction_and_load(qd, tau1, params, out):
        """f_d q̇ + f_s sgn(q̇) + τ1 on every joint (eq. 69)."""
        fs, fd = params[i_fs], params[i_fd]
        for i in range(m):
            out[i] = fd * qd[i] + fs * np.sign(qd[i]) + tau1

    @njit
    def accel(q, qd, u_a, tau1, params, qdd, work):
        # work rows: 0 torque, 1 velocity used, 2 B (flat), 3 n, 4..4+n−1 B_aa, 4+n rhs
        torque, qd_used = work[0, :m], work[1, :m]
        for i in range(m):
            qd_used[i] = qd[i] if (free or is_active[i]) else 0.0
        friction_and_load(qd_used, tau1, params, torque)
        for i in range(m):
            torque[i] = -torque[i]
        for j in range(n):
            torque[act[j]] += u_a[j]
        if locked:
            mass_matrix(q, params, work[2, : m * m])
            nb = work[3, :m]
            bias(q, qd_used, params, nb)
            Baa, rhs = work[4 : 4 + n, :n], work[4 + n, :n]
            for a in range(n):
                rhs[a] = torque[act[a]] - nb[act[a]]
                for b in range(n):
                    Baa[a, b] = work[2, act[a] * m + act[b]]
            solve_spd_inplace(Baa, rhs, n)
            qdd[:] = 0.0
            for a in range(n):
                qdd[act[a]] = rhs[a]
            return
        forward_dynamics(q, qd_used, torque, params, qdd)
        if not free:
            for i in range(m):
                if not is_active[i]:
                    qdd[i] = 0.0

    return accel, (5 + n, max(m * m, m))
