"""A campaign spec: the TOML file (or a folder's spec.json) → a validated :class:`Campaign`,
the model's side included (its controllers apply to the scenario; every level's realism and
spreads are admissible). Every error names the file and the field."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from pathlib import Path

from ftsm_fast.core.scenarios import SCENARIOS, run_settings, sample_count
from ftsm_fast.core.validation import SpecError, check_table, integer, load_toml, number, shown
from ftsm_fast.sim.closed_loop import PLANTS
from ftsm_fast.sim.realism import (
    DISTRIBUTIONS,
    REALISM_OPTIONS,
    RealismError,
    realism,
    spread_table,
)

FIELDS = ("model", "scenario", "plant", "controllers", "runs", "seed", "duration", "rate",
          "substeps", "success_rms", "settle_tol", "uncertainty", "realism", "sweep", "gains",
          "track", "joint_friction")
REALISM_FIELDS = tuple(k for k in REALISM_OPTIONS if k != "seed")  # (each run's own seed)
#: Realism options a sweep cannot take (not numbers on a scale).
NOT_SWEPT = ("distribution", "torque_limit", "velocity", "failure_joint")
#: Realism options that are integers.
INTEGER_OPTIONS = ("delay", "failure_joint")
#: Defaults of the optional fields (a campaign's runs are 5 s at 1 kHz unless it says).
DEFAULTS = dict(model="arm3", plant=None, seed=0, duration=5.0, rate=1000.0, substeps=1)
MAX_RUNS = 10_000_000
#: The fewest samples per run a campaign accepts (its metrics are over the second half).
MIN_SAMPLES = 10


class CampaignError(SpecError):
    """A campaign spec or folder that cannot be run (the message names the file and field)."""


@dataclasses.dataclass(frozen=True)
class Campaign:
    """A validated campaign spec (:func:`load_campaign`); JSON-able by :meth:`to_dict`."""

    model: str
    scenario: str
    plant: str | None
    controllers: tuple[str, ...]
    runs: int
    seed: int
    duration: float
    rate: float
    substeps: int
    success_rms: float
    settle_tol: float
    uncertainty: dict           # parameter (or "masses") → spread; "distribution", "payload"
    realism: dict               # REALISM_FIELDS given
    sweep_field: str | None     # "uncertainty.<name>" or "realism.<option>"
    levels: tuple[float, ...]   # the swept values ((nan,) without a sweep)
    gains: dict                 # controller → gain overrides
    track: dict                 # amp, omega, home of scenario track
    model_sha256: str = ""      # of the model's manifest.json: a rebuilt model is another one
    #: every plant's per-joint friction (b_i, cf_i) of b q̇ + cf atan(100 q̇), or None
    joint_friction: tuple | None = None

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["levels"] = [None if math.isnan(v) else v for v in self.levels]
        if self.joint_friction is None:  # (a spec without it hashes as before it existed)
            del d["joint_friction"]
        else:
            d["joint_friction"] = [list(p) for p in self.joint_friction]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Campaign:
        d = dict(d)
        d["controllers"] = tuple(d["controllers"])
        d["levels"] = tuple(math.nan if v is None else float(v) for v in d["levels"])
        if d.get("joint_friction") is not None:
            d["joint_friction"] = tuple(tuple(p) for p in d["joint_friction"])
        return cls(**d)

    def at_level(self, level: int) -> tuple[dict, dict]:
        """(uncertainty, realism) of sweep level ``level`` (index into ``levels``)."""
        unc, real = dict(self.uncertainty), dict(self.realism)
        if self.sweep_field is not None:
            table, key = self.sweep_field.split(".", 1)
            value = self.levels[level]
            (unc if table == "uncertainty" else real)[key] = \
                int(value) if key in INTEGER_OPTIONS else value
        return unc, real

    @property
    def total_runs(self) -> int:
        return len(self.controllers) * len(self.levels) * self.runs


def _where(source: str, field: str) -> str:
    return f"{source}: field '{field}'"


def _int(source: str, field: str, value, low: int, high: int) -> int:
    return integer(_where(source, field), value, low, high, error=CampaignError)


def _positive(source: str, field: str, value) -> float:
    return number(_where(source, field), value, kind="positive", error=CampaignError)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign spec (TOML); every error names the file and the field."""
    return campaign_from_dict(load_toml(path, "a campaign spec", CampaignError), str(path))


def campaign_from_dict(data: dict, source: str, *, check_gains: bool = True) -> Campaign:
    """Validate a parsed spec (``source`` names it in errors), the model's side included: its
    controllers apply to the scenario, its parameters, every level's realism and spreads;
    ``check_gains=False`` (a tune) leaves the gains' values to the tune's own check (its
    searched gains replace the defaults a campaign would check them with)."""
    from ftsm_fast.sim.experiments import scenario_for, scenario_gains, split_realism

    check_table(source, data, FIELDS)
    for field in ("scenario", "controllers", "runs", "success_rms"):
        if field not in data:
            raise CampaignError(f"{_where(source, field)} is required")
    d = {**DEFAULTS, **data}
    if not isinstance(d["model"], str) or not d["model"]:
        raise CampaignError(f"{_where(source, 'model')} must be a model name or folder")
    scenario = d["scenario"]
    if scenario not in (*SCENARIOS, "track"):
        raise CampaignError(f"{_where(source, 'scenario')} = {scenario!r}: one of"
                            f" {', '.join(SCENARIOS)}, track")
    if d["plant"] is not None and d["plant"] not in PLANTS:
        raise CampaignError(f"{_where(source, 'plant')} = {d['plant']!r}: one of"
                            f" {', '.join(PLANTS)}")
    ctrls = d["controllers"]
    if not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) for c in ctrls) \
            or len(set(ctrls)) != len(ctrls):
        raise CampaignError(f"{_where(source, 'controllers')} must be a non-empty list of"
                            f" distinct step kernel names, got {ctrls!r}")
    runs = _int(source, "runs", d["runs"], 1, MAX_RUNS)
    seed = _int(source, "seed", d["seed"], 0, 2**32 - 1)
    try:
        settings = run_settings(d["rate"], d["substeps"], d["duration"])
    except ValueError as exc:
        raise CampaignError(f"{source}: {exc}") from None
    samples = sample_count(settings["duration"], settings["rate"])
    if samples < MIN_SAMPLES:
        raise CampaignError(f"{source}: fields 'duration' and 'rate': {samples} samples per run;"
                            f" a run's metrics (RMS error over its second half) need at least"
                            f" {MIN_SAMPLES}")
    success = _positive(source, "success_rms", d["success_rms"])
    reach = _positive(source, "settle_tol", d.get("settle_tol", success))
    unc = d.get("uncertainty", {})
    check_table(f"{source}: table [uncertainty]", unc, tuple(unc) if isinstance(unc, dict)
                else ())
    unc = dict(unc)
    unc.setdefault("distribution", "uniform")
    unc.setdefault("payload", 0.0)
    real = d.get("realism", {})
    check_table(f"{source}: table [realism]", real, REALISM_FIELDS)
    gains = d.get("gains", {})
    if isinstance(gains, str):  # a gains file (tune's best.toml), relative to the command's folder
        from ftsm_fast.core.gains import GainError, read_gains_file

        try:
            gains = read_gains_file(gains)
        except GainError as exc:
            raise CampaignError(f"{_where(source, 'gains')}: {exc}") from None
    check_table(f"{source}: table [gains]", gains, tuple(ctrls))
    for c, g in gains.items():
        check_table(f"{source}: table [gains.{c}]", g, tuple(g) if isinstance(g, dict) else ())
    track = d.get("track", {})
    check_table(f"{source}: table [track]", track, ("amp", "omega", "home"))
    if track and scenario != "track":
        raise CampaignError(f"{source}: table [track] applies to scenario 'track' only")
    sweep_field, levels = None, (math.nan,)
    if "sweep" in d:
        sweep = d["sweep"]
        check_table(f"{source}: table [sweep]", sweep, ("field", "levels"))
        sweep_field = sweep.get("field")
        table, _, key = str(sweep_field).partition(".")
        if table not in ("uncertainty", "realism") or not key or \
                (table == "realism" and key not in REALISM_FIELDS) or key in NOT_SWEPT:
            swept = ", ".join(k for k in REALISM_FIELDS if k not in NOT_SWEPT)
            raise CampaignError(f"{source}: table [sweep]: field 'field' = {sweep_field!r}:"
                                " 'uncertainty.<parameter>', 'uncertainty.masses',"
                                f" 'uncertainty.payload' or 'realism.<{swept}>'")
        raw = sweep.get("levels")
        if not isinstance(raw, list) or not raw:
            raise CampaignError(f"{source}: table [sweep]: field 'levels' must be a non-empty"
                                f" list of distinct numbers, got {shown(raw)}")
        values = [number(f"{source}: table [sweep]: field 'levels' entry {k + 1}", v,
                         error=CampaignError) for k, v in enumerate(raw)]
        if len(set(values)) != len(values):
            raise CampaignError(f"{source}: table [sweep]: field 'levels' repeats a level:"
                                f" {shown(raw)}")
        if key in INTEGER_OPTIONS and any(v != int(v) for v in values):
            raise CampaignError(f"{source}: table [sweep]: field 'levels' of {sweep_field}"
                                f" must be integers, got {shown(raw)}")
        given = d.get(table, {})
        if isinstance(given, dict) and key in given:
            raise CampaignError(f"{source}: table [{table}]: field '{key}' is swept by [sweep];"
                                " give it in one place only")
        levels = tuple(values)
    campaign = Campaign(
        model=d["model"], scenario=scenario, plant=d["plant"], controllers=tuple(ctrls),
        runs=runs, seed=seed, duration=settings["duration"], rate=settings["rate"],
        substeps=settings["substeps"], success_rms=success, settle_tol=reach, uncertainty=unc,
        realism=dict(real), sweep_field=sweep_field, levels=levels,
        gains={c: dict(g) for c, g in gains.items()}, track=dict(track))
    # the model's side: everything a task would meet, checked once here
    try:
        model = model_of(campaign.model)
        campaign = dataclasses.replace(campaign, model_sha256=manifest_sha256(model))
        if "joint_friction" in d:
            from ftsm_fast.sim.simulate import joint_friction_array

            pairs = joint_friction_array(model, d["joint_friction"],
                                         _where(source, "joint_friction"))
            campaign = dataclasses.replace(campaign, joint_friction=tuple(
                tuple(float(x) for x in p) for p in pairs))
        sc = scenario_for(model, scenario, campaign.track or None)
        for c in campaign.controllers:
            scenario_gains(model, c, sc, campaign.gains.get(c), check=check_gains)
        for i in range(len(levels)):
            u, r = campaign.at_level(i)
            where = f"{source}: level {i + 1} ({_level_text(campaign, i)})"
            try:
                plant_table(model, u, where)
                sensors, _, _ = split_realism(model, sc, r, campaign.duration, campaign.plant,
                                              campaign.rate)
                realism(model, **sensors)
            except RealismError as exc:
                raise CampaignError(f"{where}: {exc}") from None
    except (ValueError, KeyError) as exc:
        if isinstance(exc, CampaignError):
            raise
        raise CampaignError(f"{source}: {exc}") from None
    return campaign


@functools.lru_cache(maxsize=8)
def model_of(name: str):
    """The loaded model of a campaign's ``model`` field: loaded once per process (the client
    validates the spec with it and times a run; each worker runs its batches on it)."""
    from ftsm_fast.core.loader import load_model

    return load_model(name)


def manifest_sha256(model) -> str:
    """The hash of a loaded model's manifest.json (which hashes every generated file)."""
    return hashlib.sha256((model.folder / "manifest.json").read_bytes()).hexdigest()


def _level_text(c: Campaign, level: int) -> str:
    return "no sweep" if c.sweep_field is None else f"{c.sweep_field} = {c.levels[level]:g}"


def plant_table(model, unc: dict, source: str) -> tuple[dict, str, float]:
    """(spread table, distribution, payload) of an uncertainty table."""
    dist = unc.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise RealismError(f"[uncertainty] distribution = {dist!r} must be one of"
                           f" {', '.join(DISTRIBUTIONS)}")
    payload = number("[uncertainty] payload (kg)", unc.get("payload", 0.0), low=0.0,
                     high=1e4, error=RealismError)
    spreads = {k: v for k, v in unc.items() if k not in ("distribution", "payload")}
    return spread_table(model, spreads, dist, "[uncertainty]"), dist, float(payload)


def read_spec(out: str | Path) -> dict:
    """The campaign spec.json of folder ``out`` as written (a dict with a Campaign's fields),
    or a CampaignError naming the file. :func:`read_campaign` validates its values too."""
    spec_file = Path(out) / "spec.json"
    if not spec_file.is_file():
        raise CampaignError(f"{out}: no campaign here (no spec.json)")
    try:
        spec = json.loads(spec_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CampaignError(f"{spec_file}: not a campaign's spec.json ({exc})") from None
    fields = {f.name for f in dataclasses.fields(Campaign)}
    optional = {"joint_friction"}  # written only when given (Campaign.to_dict)
    if not isinstance(spec, dict) or not fields - optional <= set(spec) <= fields:
        missing = sorted(fields - optional - set(spec)) if isinstance(spec, dict) \
            else sorted(fields)
        raise CampaignError(f"{spec_file}: not a campaign's spec.json (fields missing:"
                            f" {', '.join(missing) or 'none'}; written by another version?)")
    return spec


def read_campaign(out: str | Path) -> Campaign:
    """The campaign of folder ``out``: its spec.json validated by the code that validates a
    spec file (:func:`campaign_from_dict`, every error naming spec.json and the field), and
    equal to what that spec gives."""
    spec_file = Path(out) / "spec.json"
    spec = read_spec(out)
    data = {k: spec[k] for k in FIELDS if k in spec and k != "plant"}
    if spec["plant"] is not None:
        data["plant"] = spec["plant"]
    if spec["sweep_field"] is not None:
        levels = spec["levels"]
        data["sweep"] = {"field": spec["sweep_field"], "levels": levels}
        table, _, key = str(spec["sweep_field"]).partition(".")
        if isinstance(data.get(table), dict):  # a level's value is the level's, not the table's
            data[table] = {k: v for k, v in data[table].items() if k != key}
    for table in ("uncertainty", "realism", "gains", "track"):
        if data.get(table) == {}:
            del data[table]
    c = campaign_from_dict(data, str(spec_file))
    now = json.loads(json.dumps(dict(c.to_dict(), model_sha256=spec["model_sha256"])))
    changed = sorted(k for k in now if now[k] != spec[k])
    if changed:
        raise CampaignError(f"{spec_file}: fields {', '.join(changed)} are not what a spec with"
                            " these values gives (edited by hand?)")
    return dataclasses.replace(c, model_sha256=spec["model_sha256"])
