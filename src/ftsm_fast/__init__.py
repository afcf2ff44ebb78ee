"""ftsm-fast: the paper's NSFTSM controller with disturbance observer as verified, fast kernels.

Public entry point: :func:`load_model`.
"""

from ftsm_fast.loader import Model, load_model
from ftsm_fast.spec import SpecError

__all__ = ["Model", "SpecError", "load_model"]
