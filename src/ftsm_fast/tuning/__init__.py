"""Gain tuning: a campaign spec of one controller plus a ``[tune]`` table; Optuna searches the
gains (TPE for one objective, NSGA-II for several; SQLite storage, resumable), each trial a
campaign's runs on Dask with common random numbers; the best validated on fresh draws beside the
registry's gains (docs/tuning.md).

One module per job: :mod:`~ftsm_fast.tuning.space` (the search space, admissible by
construction), :mod:`~ftsm_fast.tuning.spec` (the spec, validated), :mod:`~ftsm_fast.tuning.
objective` (a trial's metrics), :mod:`~ftsm_fast.tuning.study` (Optuna, Dask, resume),
:mod:`~ftsm_fast.tuning.report` (validation, best.toml, summary, figures).
"""

from ftsm_fast.tuning.objective import OBJECTIVES, metrics
from ftsm_fast.tuning.report import study_table, summary_markdown
from ftsm_fast.tuning.space import Dimension, TuneError, gains_of, search_space
from ftsm_fast.tuning.spec import Tuning, load_tuning, tuning_from_dict
from ftsm_fast.tuning.study import run_tune

__all__ = ["OBJECTIVES", "Dimension", "TuneError", "Tuning", "gains_of", "load_tuning",
           "metrics", "run_tune", "search_space", "study_table", "summary_markdown",
           "tuning_from_dict"]
