"""The identification spec (``python -m ftsm_fast identify SPEC.toml``): its fields, checked.

Spec fields (TOML; paths relative to the spec):

``model``
    The structure: a URDF or robot TOML of the logged robot (its joint conventions are the
    logs'), or a planar TOML (its link lengths). Its inertial values are the prior of the
    physical fit (``regularization``).
``data``, ``validate``
    Lists of CSV files (``.csv`` or ``.csv.gz``): fitted, and held out for validation.
``[columns]``
    ``time`` (s), ``q`` (rad or m), ``qd`` (optional: q is differentiated when absent), ``tau``
    (N m or N): each a list of column names, one per joint in chain order.
``[filter]``
    ``cutoff_hz`` (default 5.0) and ``order`` (default 3) of the Butterworth low-pass, applied
    forwards and backwards (zero phase) to q, q̇, q̈ and τ alike; ``trim_s`` (default 0.5)
    dropped at both ends of every log (the filter's edges); ``decimate`` (default 1: every
    sample; after filtering); ``saturation`` (default 0.98: samples where the torque of some
    joint reaches, in absolute value, that fraction of the joint's effort limit are masked);
    ``outliers`` (default 5.0: samples whose first-fit residual exceeds that many standard
    deviations on some joint are masked).
``friction``
    Friction columns per joint: a subset of ``["viscous", "coulomb"]`` (default both).
``coulomb_law``
    The shape of the joints' Coulomb friction the model carries
    (:data:`~ftsm_fast.core.parameters.COULOMB_LAWS`: ``"tanh"``, the default, ``"atan"``,
    DFKI's, or ``"sign"``), its columns' and the written model's.
``friction_filter``
    How the Coulomb columns meet the filter: ``"parallel"`` (default: tanh(q̇ / v_c) of the
    measured q̇, filtered as τ is: the measured τ holds the friction of the true velocity,
    filtered) or ``"plain"`` (tanh of the filtered q̇: as a plant evaluates the model).
``offset``
    A constant torque offset per joint (sensor bias) in the fit (default false); reported, not
    part of the model.
``fit``
    ``"ols"``, ``"wls"`` (weights per joint from the first fit's residuals), ``"iv"`` (IDIM-IV:
    weighted, instruments from the model's free simulation; :func:`ftsm_fast.identify.fit.
    instrumental`) or ``"physical"`` (default: weighted, every body physically consistent;
    :func:`ftsm_fast.identify.fit.physical`).
``regularization``
    The physical fit's pull towards the prior on what the data cannot see (default 1e-6).
``name``
    The identified model's name (default ``<structure>_identified``).
``[cv]``
    The choices ``--cv`` compares (:mod:`ftsm_fast.identify.crossval`), each a list:
    ``cutoff_hz``, ``friction_filter``, ``coulomb_law``, ``fit``, ``offset``,
    ``rotor_coupling`` (true: the
    ``rotor_coupling`` joints coupled; defaults
    :data:`CV_GRID`); ``groups``: one name per ``data`` log (its design,
    its day): the folds leave one group out (default: one log, one group).
``rotor_coupling``
    Joints (by name) whose rotor rides on the previous body: the structure models each one's
    coupling κ = k_r I_m (:mod:`ftsm_fast.describe.chain`; DFKI's plant has it), estimated with
    the rest (default none; a chain structure only). It never adds a base parameter (κ
    regroups into inertias and armatures); it lets the physical fit hold a set such as DFKI's,
    whose link 2 is below m r² about its joint without it.
``dfki``
    A DFKI ``model_parameters.yml`` of the logged double pendulum: its gear ratio, lengths, g
    and torque limits are those of the parameter set ``identify`` writes
    (``DIR/model_parameters.yml``) and of the lab's identification refit by ``--compare dfki``,
    which also scores the file's own parameters on the same held-out samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ftsm_fast.core.parameters import COULOMB_LAWS
from ftsm_fast.core.validation import SpecError, check_table, field_number, read_toml
from ftsm_fast.describe.spec import check_model_name

SPEC_FIELDS = ("model", "data", "validate", "columns", "filter", "friction", "friction_filter",
               "coulomb_law", "offset", "fit", "regularization", "name", "cv", "dfki",
               "rotor_coupling")
COLUMN_FIELDS = ("time", "q", "qd", "tau")
FILTER_FIELDS = ("cutoff_hz", "order", "trim_s", "decimate", "saturation", "glitch",
                 "max_masked", "outliers")
FILTER_DEFAULTS = {"cutoff_hz": 5.0, "order": 3, "trim_s": 0.5, "decimate": 1,
                   "saturation": 0.98, "glitch": 20.0, "max_masked": 0.25, "outliers": 5.0}
FITS = ("ols", "wls", "iv", "physical")
FRICTION_FILTERS = ("parallel", "plain")
FRICTION = {"viscous": "fv", "coulomb": "fc"}


@dataclass
class IdentifySpec:
    """A validated identification spec (see the module docstring)."""

    path: Path
    model: Path
    data: list[Path]
    validate: list[Path]
    columns: dict[str, list[str] | None]
    filter: dict[str, float]
    friction: tuple[str, ...] = ("viscous", "coulomb")
    friction_filter: str = "parallel"
    coulomb_law: str = "tanh"
    offset: bool = False
    fit: str = "physical"
    regularization: float = 1e-6
    name: str | None = None
    cv: dict = field(default_factory=dict)
    groups: list[str] | None = None
    rotor_coupling: tuple[str, ...] = ()
    #: whether this fit models the ``rotor_coupling`` joints' couplings (a choice of ``--cv``)
    couple: bool = True
    dfki: Path | None = None
    raw: dict = field(default_factory=dict)


def _files(source: str, key: str, value, base: Path, required: bool) -> list[Path]:
    if value is None and not required:
        return []
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{source}: field '{key}' must be a non-empty list of CSV paths, got"
                        f" {value!r}")
    out = []
    for v in value:
        path = (base / v).resolve()
        if not path.is_file():
            raise SpecError(f"{source}: field '{key}': no file {v!r} (relative to the spec)")
        out.append(path)
    return out


def read_spec(path: str | Path) -> IdentifySpec:
    """The spec at ``path``, every field checked (a :class:`SpecError` naming it)."""
    path = Path(path)
    data = read_toml(path, "identification spec")
    source = str(path)
    check_table(source, data, SPEC_FIELDS)
    model = data.get("model")
    if not isinstance(model, str) or Path(model).suffix not in (".urdf", ".toml"):
        raise SpecError(f"{source}: field 'model' must name a URDF, a robot TOML or a planar"
                        f" TOML, got {model!r}")
    model_path = (path.parent / model).resolve()
    if not model_path.is_file():
        raise SpecError(f"{source}: field 'model': no file {model!r} (relative to the spec)")
    columns = data.get("columns")
    check_table(f"{source}: [columns]", columns, COLUMN_FIELDS)
    cols: dict[str, list[str] | None] = {}
    for key in COLUMN_FIELDS:
        value = columns.get(key)
        if value is None and key == "qd":
            cols[key] = None
            continue
        value = [value] if key == "time" and isinstance(value, str) else value
        if key == "time" and not (isinstance(value, list) and len(value) == 1):
            raise SpecError(f"{source}: [columns] field 'time' must be one column name, got"
                            f" {value!r}")
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise SpecError(f"{source}: [columns] field '{key}' must be a list of column names"
                            f" (one per joint), got {value!r}")
        cols[key] = value
    mapped = [(key, n) for key, names in cols.items() if names for n in names]
    for k, (key, n) in enumerate(mapped):  # one column, one signal of one joint
        other = next((o for o, m in mapped[:k] if m == n), None)
        if other is not None:
            raise SpecError(f"{source}: [columns] maps column {n!r} twice ('{other}' and"
                            f" '{key}'): every signal of every joint needs its own column")
    filt = dict(FILTER_DEFAULTS)
    raw_filter = data.get("filter", {})
    check_table(f"{source}: [filter]", raw_filter, FILTER_FIELDS)
    for key, value in raw_filter.items():
        filt[key] = field_number(f"{source}: [filter]", key, value,
                                 kind="nonnegative" if key == "trim_s" else "positive")
    if filt["max_masked"] > 1:
        raise SpecError(f"{source}: [filter] field 'max_masked' is a share of a log's samples,"
                        f" at most 1, got {filt['max_masked']!r}")
    for key, high in (("order", 10), ("decimate", 10_000)):
        if filt[key] != int(filt[key]) or not 1 <= filt[key] <= high:
            raise SpecError(f"{source}: [filter] field '{key}' must be a whole number from 1 to"
                            f" {high}, got {filt[key]!r}")
        filt[key] = int(filt[key])
    friction = data.get("friction", ["viscous", "coulomb"])
    if not isinstance(friction, list) or not set(friction) <= set(FRICTION):
        raise SpecError(f"{source}: field 'friction' must be a list from {list(FRICTION)}, got"
                        f" {friction!r}")
    fit = data.get("fit", "physical")
    if fit not in FITS:
        raise SpecError(f"{source}: field 'fit' must be one of {', '.join(FITS)}, got {fit!r}")
    coulomb_law = data.get("coulomb_law", "tanh")
    if coulomb_law not in COULOMB_LAWS:
        raise SpecError(f"{source}: field 'coulomb_law' must be one of"
                        f" {', '.join(COULOMB_LAWS)}, got {coulomb_law!r}")
    friction_filter = data.get("friction_filter", "parallel")
    if friction_filter not in FRICTION_FILTERS:
        raise SpecError(f"{source}: field 'friction_filter' must be one of"
                        f" {', '.join(FRICTION_FILTERS)}, got {friction_filter!r}")
    offset = data.get("offset", False)
    if not isinstance(offset, bool):
        raise SpecError(f"{source}: field 'offset' must be true or false, got {offset!r}")
    name = data.get("name")
    if name is not None:  # it names DIR/description/<name>.toml and the model: checked first
        check_model_name(name, source)
    fitted = _files(source, "data", data.get("data"), path.parent, True)
    held = _files(source, "validate", data.get("validate"), path.parent, False)
    for key, paths in (("data", fitted), ("validate", held)):
        twice = sorted({p.name for p in paths if paths.count(p) > 1})
        if twice:
            raise SpecError(f"{source}: field '{key}' lists {', '.join(twice)} twice")
    seen = sorted({p.name for p in held if p in fitted})
    if seen:
        raise SpecError(f"{source}: field 'validate' holds {', '.join(seen)}, which 'data' fits:"
                        " a held-out log must be one the fit has not seen")
    grid, groups = _cv_table(source, data.get("cv", {}), len(fitted))
    coupling = data.get("rotor_coupling", [])
    if not (isinstance(coupling, list) and all(isinstance(j, str) and j for j in coupling)
            and len(set(coupling)) == len(coupling)):
        raise SpecError(f"{source}: field 'rotor_coupling' must be a list of distinct joint"
                        f" names, got {coupling!r}")
    if not coupling:  # nothing to couple: the choice has one value
        grid["rotor_coupling"] = (False,)
    dfki = data.get("dfki")
    if dfki is not None:
        if not isinstance(dfki, str) or not (path.parent / dfki).is_file():
            raise SpecError(f"{source}: field 'dfki' must name a DFKI model_parameters.yml"
                            f" (relative to the spec), got {dfki!r}")
        dfki = (path.parent / dfki).resolve()
    return IdentifySpec(
        path=path, model=model_path, data=fitted, validate=held,
        columns=cols, filter=filt, friction=tuple(friction), friction_filter=friction_filter,
        coulomb_law=coulomb_law,
        offset=offset, fit=fit,
        regularization=field_number(source, "regularization", data.get("regularization", 1e-6),
                                    kind="nonnegative"), name=name, cv=grid, groups=groups,
        dfki=dfki, rotor_coupling=tuple(coupling), raw=data)


#: The choices ``--cv`` compares by default (``[cv]`` replaces any of them).
CV_GRID = {"cutoff_hz": (3.0, 5.0, 8.0), "friction_filter": FRICTION_FILTERS,
           "coulomb_law": ("tanh", "atan"), "fit": FITS, "offset": (False, True),
           "rotor_coupling": (False, True)}


def _cv_table(source: str, table: dict, logs: int) -> tuple[dict, list[str] | None]:
    """The ``[cv]`` table's grid (:data:`CV_GRID`, each list checked as its spec field is) and
    its groups (one name per ``data`` log, at least two groups), or a SpecError naming it."""
    check_table(f"{source}: [cv]", table, (*CV_GRID, "groups"))
    grid = dict(CV_GRID)
    allowed = {"friction_filter": FRICTION_FILTERS, "fit": FITS, "offset": (False, True),
               "rotor_coupling": (False, True), "coulomb_law": COULOMB_LAWS}
    for key, values in table.items():
        if key == "groups":
            continue
        if not isinstance(values, list) or not values:
            raise SpecError(f"{source}: [cv] field '{key}' must be a non-empty list, got"
                            f" {values!r}")
        if key == "cutoff_hz":
            values = [field_number(f"{source}: [cv]", key, v, kind="positive") for v in values]
        else:
            bad = [v for v in values if v not in allowed[key] or type(v) is not type(
                allowed[key][0])]
            if bad:
                raise SpecError(f"{source}: [cv] field '{key}' takes values from"
                                f" {list(allowed[key])}, got {bad[0]!r}")
        grid[key] = tuple(dict.fromkeys(values))
    groups = table.get("groups")
    if groups is not None:
        if not (isinstance(groups, list) and len(groups) == logs
                and all(isinstance(g, str) and g for g in groups)):
            raise SpecError(f"{source}: [cv] field 'groups' must name the group of each of the"
                            f" {logs} 'data' logs, in order, got {groups!r}")
        if len(set(groups)) < 2:
            raise SpecError(f"{source}: [cv] field 'groups' names one group: leaving it out"
                            " leaves nothing to fit")
    return grid, groups
