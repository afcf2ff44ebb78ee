"""ftsm-fast: the paper's NSFTSM controller with disturbance observer as verified, fast kernels.

The public API (docs/getting_started.md, "Public API"; ``from ftsm_fast import *`` gives exactly
these):
:func:`load_model` and :class:`Model` (a generated model's checked kernels), :func:`run_scenario`
(one closed-loop run with its trajectory), :func:`simulate_batch` (many runs in parallel,
metrics only), :func:`load_campaign` and :func:`run_campaign` (Monte-Carlo campaigns on Dask),
:func:`load_tuning` and :func:`run_tune` (gains tuned by Optuna over campaigns), and
:class:`SpecError` (every invalid description, spec or argument). The simulation and
campaign entry points are imported on first use.
"""

from ftsm_fast.core.loader import Model, load_model
from ftsm_fast.core.validation import SpecError
from ftsm_fast.core.version import __version__ as __version__  # (re-exported, not in __all__)

__all__ = ["Model", "SpecError", "load_campaign", "load_model", "load_tuning", "run_campaign",
           "run_scenario", "run_tune", "simulate_batch"]

#: The entry points imported on first use: name → module.
_LAZY = {"run_scenario": "ftsm_fast.sim.experiments", "simulate_batch": "ftsm_fast.sim.experiments",
         "load_campaign": "ftsm_fast.campaign", "run_campaign": "ftsm_fast.campaign",
         "load_tuning": "ftsm_fast.tuning", "run_tune": "ftsm_fast.tuning"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ftsm_fast' has no attribute {name!r}")
