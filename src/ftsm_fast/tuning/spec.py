"""A tune spec: a campaign spec of one controller (the runs of one trial) plus a ``[tune]``
table (the gains to search, the objectives, the sampler's seed, the number of trials, the
validation), validated before any work; every error names the file and the field
(docs/tuning.md)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from pathlib import Path

from ftsm_fast.campaign.spec import Campaign, campaign_from_dict, model_of
from ftsm_fast.core.validation import SpecError, check_table, integer, load_toml, shown
from ftsm_fast.tuning.objective import OBJECTIVES
from ftsm_fast.tuning.space import Dimension, TuneError, search_space

FIELDS = ("gains", "objectives", "trials", "seed", "startup_trials", "population",
          "validation_runs", "validation_seed", "compare")
#: Fields that do not change the trials (nor, so, the study's name).
NOT_STUDY = ("trials", "validation_runs", "validation_seed", "compare")
#: Defaults of ``[tune]``: TPE's random start, NSGA-II's population, trials.
DEFAULTS = dict(objectives=["success_lower"], trials=100, startup_trials=10, population=20)
#: Validation: this many times the tuning runs, on draws of another seed.
VALIDATION_FACTOR = 4
MAX_TRIALS = 100_000


@dataclasses.dataclass(frozen=True)
class Tuning:
    """A validated tune spec (:func:`load_tuning`)."""

    campaign: Campaign           # one trial's runs (one controller, its fixed gains)
    space: tuple[Dimension, ...]
    fixed: dict                  # every gain of the controller outside the space (the spec's)
    objectives: tuple[str, ...]
    trials: int
    seed: int                    # the sampler's
    startup_trials: int          # TPE's random trials first
    population: int              # NSGA-II's
    validation_runs: int
    validation_seed: int
    compare: dict = dataclasses.field(default_factory=dict)  # label → every gain, validated too

    def registry_gains(self) -> dict:
        """The controller's gains as the registry (and the scenario) give them, none of the
        spec's: the baseline a tune is compared with."""
        from ftsm_fast.sim.experiments import scenario_for, scenario_gains

        c = self.campaign
        model = model_of(c.model)
        return scenario_gains(model, self.controller,
                              scenario_for(model, c.scenario, c.track or None))[1]

    @property
    def controller(self) -> str:
        return self.campaign.controllers[0]

    @property
    def directions(self) -> list[str]:
        return [OBJECTIVES[o][0] for o in self.objectives]

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["campaign"] = self.campaign.to_dict()
        d["space"] = [s.to_dict() for s in self.space]
        d["objectives"] = list(self.objectives)
        return json.loads(json.dumps(d))

    @property
    def study_name(self) -> str:
        """The hash of everything that decides the trials (not how many, nor the validation):
        the name of the study in ``study.db``, so that two specs never share one."""
        d = self.to_dict()
        # (and the setting of the sampler that is not used: TPE's or NSGA-II's)
        for k in (*NOT_STUDY, "population" if len(self.objectives) == 1 else "startup_trials"):
            del d[k]
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return "tune-" + hashlib.sha256(text.encode()).hexdigest()


def load_tuning(path: str | Path) -> Tuning:
    """Read and validate a tune spec (TOML)."""
    return tuning_from_dict(load_toml(path, "a tune spec", TuneError), str(path))


def tuning_from_dict(data: dict, source: str) -> Tuning:
    """Validate a parsed tune spec (``source`` names it in errors)."""
    from ftsm_fast.sim.experiments import scenario_for, scenario_gains

    data = dict(data)
    tune = data.pop("tune", None)
    if not isinstance(tune, dict):
        raise TuneError(f"{source}: table [tune] is required (the gains to search; see"
                        " docs/tuning.md)")
    try:
        c = campaign_from_dict(data, source, check_gains=False)  # checked at the corners below
        check_table(f"{source}: table [tune]", tune, FIELDS)
    except SpecError as exc:  # (a campaign's errors, as a tune's)
        raise TuneError(str(exc)) from None
    if len(c.controllers) != 1:
        raise TuneError(f"{source}: field 'controllers' = {list(c.controllers)}: a tune tunes"
                        " one controller; give one (a tune per controller)")
    t = {**DEFAULTS, "seed": c.seed, "validation_seed": (c.seed + 1) % 2**32,
         "validation_runs": VALIDATION_FACTOR * c.runs, **tune}
    where = f"{source}: table [tune]: field"
    objectives = t["objectives"]
    if not isinstance(objectives, list) or not objectives or \
            not all(isinstance(o, str) and o in OBJECTIVES for o in objectives) or \
            len(set(objectives)) != len(objectives):
        raise TuneError(f"{where} 'objectives' = {shown(objectives)}: a list of distinct"
                        f" names among {', '.join(OBJECTIVES)}")
    trials = integer(f"{where} 'trials'", t["trials"], 1, MAX_TRIALS, error=TuneError)
    seed = integer(f"{where} 'seed'", t["seed"], 0, 2**32 - 1, error=TuneError)
    startup = integer(f"{where} 'startup_trials'", t["startup_trials"], 1, MAX_TRIALS,
                      error=TuneError)
    population = integer(f"{where} 'population'", t["population"], 2, 10_000, error=TuneError)
    vruns = integer(f"{where} 'validation_runs'", t["validation_runs"], 1, 10_000_000,
                    error=TuneError)
    vseed = integer(f"{where} 'validation_seed'", t["validation_seed"], 0, 2**32 - 1,
                    error=TuneError)
    if vseed == c.seed:
        raise TuneError(f"{where} 'validation_seed' = {vseed} is the tuning draws' seed: the"
                        " validation must meet plants the search never saw")
    model = model_of(c.model)
    sc = scenario_for(model, c.scenario, c.track or None)
    try:
        # unchecked: a fixed gain's bound may be searched (α1 fixed, ε1 searched above it);
        # every corner of the space is checked with them (search_space)
        _, fixed = scenario_gains(model, c.controllers[0], sc, c.gains.get(c.controllers[0]),
                                  check=False)
    except ValueError as exc:
        raise TuneError(f"{source}: {exc}") from None
    space = search_space(model, c.controllers[0], t.get("gains"), fixed, source)
    if set(c.gains.get(c.controllers[0], {})) & {d.gain for d in space}:
        both = sorted(set(c.gains[c.controllers[0]]) & {d.gain for d in space})
        raise TuneError(f"{source}: {', '.join(both)} given in [gains.{c.controllers[0]}] and"
                        " searched by [tune.gains]; give each in one place")
    compare = t.get("compare", {})
    check_table(f"{source}: table [tune.compare]", compare, tuple(compare)
                if isinstance(compare, dict) else ())
    compared = {}
    for label, values in compare.items():
        at = f"{source}: table [tune.compare.{label}]"
        if not re.fullmatch(r"[A-Za-z0-9_]+", label):
            raise TuneError(f"{at}: a label of letters, digits and underscores (it names a"
                            " folder of validation/)")
        check_table(at, values, tuple(values) if isinstance(values, dict) else ())
        try:
            _, compared[label] = scenario_gains(model, c.controllers[0], sc,
                                                {**c.gains.get(c.controllers[0], {}), **values})
        except ValueError as exc:
            raise TuneError(f"{at}: {exc}") from None
    return Tuning(campaign=c, space=space, fixed=fixed, objectives=tuple(objectives),
                  trials=trials, seed=seed, startup_trials=startup, population=population,
                  validation_runs=vruns, validation_seed=vseed, compare=compared)
