"""ftsm-fast: the paper's NSFTSM controller with disturbance observer as verified, fast kernels.

Public entry points: :func:`load_model`; :func:`simulate_batch` (many closed-loop runs in
parallel, metrics only; imported on first use).
"""

from ftsm_fast.loader import Model, load_model
from ftsm_fast.spec import SpecError

__all__ = ["Model", "SpecError", "load_model", "simulate_batch"]


def __getattr__(name: str):
    if name == "simulate_batch":
        from ftsm_fast.experiments import simulate_batch

        return simulate_batch
    raise AttributeError(f"module 'ftsm_fast' has no attribute {name!r}")
