"""Closed-loop harness backend: ``generated/<model>/sim_loop.py`` from ``templates/``.

The harness (plants, reference, RK4, zero-order hold) is model-independent text; only its
header — sizes, active joints, the list of step kernels — comes from the model. Emitting it next
to the kernels lets Numba cache the compiled loop on disk.
"""

from __future__ import annotations

from pathlib import Path

from ftsm_fast.spec import ArmSpec

TEMPLATE = Path(__file__).resolve().parent / "templates" / "sim_loop.py.txt"


def emit(programs, spec: ArmSpec, out_dir: Path) -> list[Path]:
    """Write ``sim_loop.py`` for ``spec``, running any of the guarded step kernels."""
    controllers = [p.kernel.name for p in programs if p.kernel.guard is not None]
    path = out_dir / "sim_loop.py"
    path.write_text(source(spec, controllers))
    return [path]


def source(spec: ArmSpec, controllers: list[str]) -> str:
    """Source of ``sim_loop.py`` for ``spec`` running any of ``controllers``."""
    dispatch = []
    for i, name in enumerate(controllers):
        dispatch.append(f"    {'if' if i == 0 else 'elif'} which == {i}:")
        dispatch.append(f"        {name}(t, q, qd, c, qr, qdr, qddr, e0, gains, params, dt, u,"
                        " c_next, diag, fault)")
    return TEMPLATE.read_text().format(
        model=spec.name, controller_imports=", ".join(controllers), m=spec.m,
        n=len(spec.active), active=tuple(spec.active),
        is_active=tuple(i in spec.active for i in range(spec.m)),
        i_fs=spec.param_names.index("f_s"), i_fd=spec.param_names.index("f_d"),
        controllers=tuple(controllers), dispatch="\n".join(dispatch))
