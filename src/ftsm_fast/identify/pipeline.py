"""``python -m ftsm_fast identify SPEC.toml --out DIR``: a model's dynamic parameters from logs.

The pipeline: read the spec (:func:`read_spec`) → read each log (CSV, columns mapped in the
spec) → filter zero-phase and differentiate (:func:`prepare`) → stack the base regressor of the
structure model (:mod:`codegen.regressor`, a generated kernel) → fit
(:mod:`ftsm_fast.identify.fit`) →
write ``DIR/model`` (a built model whose default parameters are the estimates, friction
included), ``DIR/report.json``, ``DIR/report.md`` and figures.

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
``offset``
    A constant torque offset per joint (sensor bias) in the fit (default false); reported, not
    part of the model.
``fit``
    ``"ols"``, ``"wls"`` (weights per joint from the first fit's residuals) or ``"physical"``
    (default: weighted, every body physically consistent; :func:`ftsm_fast.identify.fit.physical`).
``regularization``
    The physical fit's pull towards the prior on what the data cannot see (default 1e-6).
``name``
    The identified model's name (default ``<structure>_identified``).
"""

from __future__ import annotations

import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftsm_fast.core.outputs import claim, finite_json, json_text
from ftsm_fast.core.parameters import COULOMB_VELOCITY
from ftsm_fast.core.progress import announced
from ftsm_fast.core.validation import SpecError, check_table, field_number, read_toml
from ftsm_fast.describe.spec import check_model_name

SPEC_FIELDS = ("model", "data", "validate", "columns", "filter", "friction", "offset", "fit",
               "regularization", "name")
COLUMN_FIELDS = ("time", "q", "qd", "tau")
FILTER_FIELDS = ("cutoff_hz", "order", "trim_s", "decimate", "saturation", "glitch",
                 "max_masked", "outliers")
FILTER_DEFAULTS = {"cutoff_hz": 5.0, "order": 3, "trim_s": 0.5, "decimate": 1,
                   "saturation": 0.98, "glitch": 20.0, "max_masked": 0.25, "outliers": 5.0}
FITS = ("ols", "wls", "physical")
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
    offset: bool = False
    fit: str = "physical"
    regularization: float = 1e-6
    name: str | None = None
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
    return IdentifySpec(
        path=path, model=model_path, data=fitted, validate=held,
        columns=cols, filter=filt, friction=tuple(friction), offset=offset, fit=fit,
        regularization=field_number(source, "regularization", data.get("regularization", 1e-6),
                                    kind="nonnegative"), name=name, raw=data)


# -- logs ---------------------------------------------------------------------------------------
@dataclass
class Samples:
    """Filtered samples of one or more logs: q, qd, qdd, tau of shape (N, m); ``coulomb``
    (N, m) the Coulomb columns filtered as τ was (:func:`prepare`); ``run`` (N,) the index of the
    log each came from."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    coulomb: np.ndarray
    run: np.ndarray
    masked: dict[str, int] = field(default_factory=dict)
    t: np.ndarray | None = None  # (N,) each sample's time in its log (s)

    def __len__(self) -> int:
        return len(self.q)

    def select(self, keep: np.ndarray) -> Samples:
        return Samples(self.q[keep], self.qd[keep], self.qdd[keep], self.tau[keep],
                       self.coulomb[keep], self.run[keep], dict(self.masked),
                       None if self.t is None else self.t[keep])


#: The fewest samples a log may have (the filter pads, differentiates and trims).
MIN_ROWS = 20


def _log_lines(path: Path) -> list[str]:
    """The lines of a log, decompressed (``.gz``) and decoded as UTF-8 (a byte that is not, in
    a column the spec does not map, is harmless: replaced); an unreadable file is one
    :class:`SpecError` naming it."""
    import gzip
    import zlib

    try:
        raw = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
    except (OSError, EOFError, zlib.error) as exc:  # BadGzipFile is an OSError
        kind = "a truncated gzip file" if isinstance(exc, EOFError) else "unreadable"
        raise SpecError(f"{path}: {kind} ({type(exc).__name__}: {exc})") from None
    return raw.decode("utf-8-sig", errors="replace").splitlines()


def read_log(path: Path, columns: dict, m: int) -> dict[str, np.ndarray]:
    """A log's columns by the spec's mapping: ``time`` (N,), ``q``, ``qd`` (or None), ``tau``
    (N, m); only the mapped columns are read (others may hold text). A missing or repeated
    column, a wrong count, a cell that is not a finite number, fewer than :data:`MIN_ROWS`
    rows, a time that does not increase or an unreadable file is a :class:`SpecError` naming
    the file (and the row)."""
    lines = _log_lines(path)
    header = [h.strip() for h in (lines[0] if lines else "").split(",")]
    wanted: list[str] = []
    for key, names in columns.items():
        if names is None:
            continue
        if key != "time" and len(names) != m:
            raise SpecError(f"{path}: [columns] '{key}' names {len(names)} columns, the model"
                            f" has {m} joints")
        missing = [n for n in names if n not in header]
        if missing:
            raise SpecError(f"{path}: no column {missing[0]!r} (columns: {', '.join(header)})")
        for n in names:  # which of two columns of one name is meant, no reader can know
            at = [k + 1 for k, h in enumerate(header) if h == n]
            if len(at) > 1:
                raise SpecError(f"{path}: column {n!r} (mapped in [columns] '{key}') appears"
                                f" {len(at)} times in the header, at positions"
                                f" {', '.join(map(str, at))}: rename or remove the duplicates")
        wanted += [n for n in names if n not in wanted]
    try:
        with warnings.catch_warnings():  # an empty log: refused below, by its row count
            warnings.simplefilter("ignore", UserWarning)
            table = np.loadtxt(lines[1:], delimiter=",", ndmin=2,
                               usecols=[header.index(n) for n in wanted])
    except (ValueError, IndexError) as exc:
        raise SpecError(f"{path}: a column the spec maps holds a cell that is not a number, or a"
                        f" row is short ({exc})") from None
    if len(table) < MIN_ROWS:
        raise SpecError(f"{path}: {len(table)} rows of data; a log needs at least {MIN_ROWS}")
    bad = np.argwhere(~np.isfinite(table))
    if len(bad):
        row, col = bad[0]
        raise SpecError(f"{path}: column {wanted[col]!r}, data row {row + 1}: {table[row, col]}"
                        " is not a finite number")
    out: dict[str, np.ndarray | None] = {}
    for key, names in columns.items():
        values = None if names is None else table[:, [wanted.index(n) for n in names]]
        out[key] = values[:, 0] if key == "time" and values is not None else values
    steps = np.diff(out["time"])
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 2
        raise SpecError(f"{path}: column {columns['time'][0]!r} does not increase at data row"
                        f" {row}")
    uneven = np.abs(steps / np.median(steps) - 1.0) > 0.5
    if uneven.mean() > 0.01:  # the filter and the derivatives assume a uniform rate
        raise SpecError(f"{path}: column {columns['time'][0]!r}: {uneven.sum()} of"
                        f" {len(steps)} sample intervals differ from the median"
                        f" {np.median(steps):.6g} s by more than half: resample the log first")
    return out


def low_pass(log: dict, filt: dict):
    """The spec's zero-phase filter for this log's sample rate: a function of (N, k) arrays
    (second-order sections: stable at any order; SciPy's ``sosfiltfilt``)."""
    from scipy.signal import butter, sosfiltfilt

    dt = float(np.median(np.diff(log["time"])))
    sos = butter(filt["order"], filt["cutoff_hz"] * 2 * dt, output="sos")
    # padded by three periods of the cut-off (SciPy's default, a few samples, leaves an edge
    # transient longer than the trim at a low cut-off: 2 % of q̈ 0.28 s from the end at 5 Hz)
    pad = min(len(log["time"]) - 1, int(3.0 / (filt["cutoff_hz"] * dt)))

    def low(x):
        return sosfiltfilt(sos, x, axis=0, padlen=pad)
    return low


def kept(log: dict, filt: dict) -> np.ndarray:
    """The samples of a log that are kept: the edges trimmed, decimated."""
    t = log["time"]
    keep = (t >= t[0] + filt["trim_s"]) & (t <= t[-1] - filt["trim_s"])
    return keep & (np.arange(len(t)) % filt["decimate"] == 0)


def velocity_term(log: dict, filt: dict, fn) -> np.ndarray:
    """``fn`` of the measured velocity (the derivative of the measured q where none was
    logged), filtered as τ is: the measured τ holds ``fn`` of the true velocity, filtered. A term
    nonlinear in q̇ (a Coulomb sign) does not commute with the filter: fn(filtered q̇) would miss
    what the filter makes of each sign change (parallel filtering, Gautier and Poignet 2001)."""
    qd = log["qd"] if log["qd"] is not None else np.gradient(log["q"], log["time"], axis=0)
    return low_pass(log, filt)(fn(qd))[kept(log, filt)]


def glitches(x: np.ndarray, threshold: float, half: int = 5) -> np.ndarray:
    """True where a raw sample of ``x`` (N, k) is a glitch on some column: further than
    ``threshold`` robust deviations from the running median of 2 ``half`` + 1 samples. The
    deviation is the largest of 1.4826 × the median absolute residual (a Gaussian's σ), the
    residuals' 90th percentile ÷ 1.645 (the same σ, and not 0 where a quantised velocity
    leaves most residuals 0) and the signal's resolution (the 5th percentile of its non-zero
    steps: an encoder's count). One 1e6 spike moves none of them."""
    from scipy.ndimage import median_filter

    r = np.abs(x - median_filter(x, size=(2 * half + 1, 1), mode="nearest"))
    steps = np.abs(np.diff(x, axis=0))
    resolution = np.array([np.percentile(c[c > 0], 5) if np.any(c > 0) else 0.0
                           for c in steps.T])
    scale = np.maximum.reduce([1.4826 * np.median(r, axis=0),
                               np.percentile(r, 90, axis=0) / 1.645, resolution])
    return np.any(r > threshold * np.where(scale > 0, scale, np.inf), axis=1)


def raw_masks(log: dict, filt: dict, effort: np.ndarray,
              velocity: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The raw samples masked before any filtering, by reason (N,) each: ``glitch`` (a q, q̇ or
    τ cell an outlier by :func:`glitches`, or a |τ| beyond the joint's effort limit or a |q̇|
    beyond its ``velocity`` limit (m,): no actuator gives it, and a burst of such samples
    longer than the running median's half-window would pass the outlier test) and
    ``saturation`` (|τ| at ``saturation`` of the limit: the torque the drive clipped, not the
    model's)."""
    tau = np.abs(log["tau"])
    signals = [log[k] for k in ("q", "qd", "tau") if log[k] is not None]
    glitch = glitches(np.hstack(signals), filt["glitch"]) | np.any(tau > effort, axis=1)
    if velocity is not None and log["qd"] is not None:
        glitch |= np.any(np.abs(log["qd"]) > velocity, axis=1)
    saturated = np.any(tau >= filt["saturation"] * effort, axis=1) & ~glitch
    return {"glitch": glitch, "saturation": saturated}


def repaired(log: dict, bad: np.ndarray) -> dict:
    """The log with the samples ``bad`` (N,) replaced by linear interpolation of their good
    neighbours in time, so the filter sees no spike (the samples themselves, and those the
    filter mixes them into, are masked afterwards: :func:`prepare`)."""
    if not bad.any():
        return log
    t, good = log["time"], ~bad
    out = dict(log)
    for key in ("q", "qd", "tau"):
        if log[key] is not None:
            out[key] = np.column_stack([np.interp(t, t[good], col[good]) for col in log[key].T])
    return out


def prepare(log: dict, filt: dict, run: int = 0,
            effort: np.ndarray | None = None, velocity: np.ndarray | None = None) -> Samples:
    """Masking on the raw samples (:func:`raw_masks` against ``effort`` (m,), inf for no
    limit), the glitches repaired (:func:`repaired`); zero-phase low-pass filtering of q, q̇
    (measured, else the derivative of q) and τ with one filter; q̈ the derivative of the
    filtered q̇ — filtered once too, as a derivative commutes with a linear filter — and the
    Coulomb columns (:func:`velocity_term` of tanh(q̇ / v_c)); the edges trimmed; decimated.
    A kept sample within half a period of the cut-off of a masked raw one is masked (the
    filter mixes samples over about that span); ``masked`` counts the kept samples lost to
    each reason."""
    t = log["time"]
    effort = np.full(log["tau"].shape[1], np.inf) if effort is None else effort
    masks = raw_masks(log, filt, effort, velocity)
    log = repaired(log, masks["glitch"])
    low = low_pass(log, filt)
    q = low(log["q"])
    qd = low(log["qd"]) if log["qd"] is not None else np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    tau = low(log["tau"])
    keep = kept(log, filt)
    coulomb = velocity_term(log, filt, lambda v: np.tanh(v / COULOMB_VELOCITY))
    from scipy.ndimage import maximum_filter1d

    half = min(int(np.ceil(0.5 / (filt["cutoff_hz"] * float(np.median(np.diff(t)))))), len(t))
    valid = np.ones(keep.sum(), dtype=bool)
    masked = {}
    for reason, raw in masks.items():  # (a dilation: memory of the log's length, any cut-off)
        near = maximum_filter1d(raw.astype(np.uint8), 2 * half + 1, mode="constant")[keep] > 0
        masked[reason] = int((near & valid).sum())
        valid &= ~near
    return Samples(q[keep][valid], qd[keep][valid], qdd[keep][valid], tau[keep][valid],
                   coulomb[valid], np.full(valid.sum(), run), masked, t[keep][valid])


def load_samples(paths: list[Path], spec: IdentifySpec, m: int,
                 effort: np.ndarray | None = None,
                 velocity: np.ndarray | None = None) -> Samples:
    """Every log of ``paths`` read and prepared (:func:`prepare`), concatenated; a log of which
    more than ``max_masked`` of the kept samples are masked is refused, naming it and why."""
    parts = []
    for k, path in enumerate(paths):
        log = read_log(path, spec.columns, m)
        rate = 1.0 / float(np.median(np.diff(log["time"])))
        if not spec.filter["cutoff_hz"] < 0.5 * rate:
            raise SpecError(f"{spec.path}: [filter] cutoff_hz = {spec.filter['cutoff_hz']:g} is"
                            f" not below the Nyquist frequency {0.5 * rate:g} Hz of {path.name}")
        if len(log["time"]) < 4 * rate * spec.filter["trim_s"] or len(log["time"]) < 20:
            raise SpecError(f"{path}: {len(log['time'])} samples: too short to filter and trim"
                            f" {spec.filter['trim_s']:g} s at both ends")
        part = prepare(log, spec.filter, k, effort, velocity)
        lost = sum(part.masked.values())
        if lost + len(part) == 0:
            raise SpecError(f"{path}: no sample is left after trimming [filter] trim_s ="
                            f" {spec.filter['trim_s']:g} s at both ends and keeping every"
                            f" [filter] decimate = {spec.filter['decimate']}th")
        if lost > spec.filter["max_masked"] * (lost + len(part)):
            raise SpecError(
                f"{path}: {lost} of {lost + len(part)} samples masked ("
                + ", ".join(f"{n} {reason}" for reason, n in part.masked.items())
                + f"), more than [filter] max_masked = {spec.filter['max_masked']:g}: a glitch"
                " is a sample further than [filter] glitch robust deviations from its"
                " neighbours' median, or a torque beyond the effort limit; saturation is"
                " |τ| ≥ [filter] saturation × the limit")
        parts.append(part)
    out = Samples(*(np.concatenate([getattr(s, a) for s in parts])
                    for a in ("q", "qd", "qdd", "tau", "coulomb", "run")))
    out.masked = {r: sum(p.masked[r] for p in parts) for r in parts[0].masked}
    out.t = np.concatenate([p.t for p in parts])
    return out


# -- the pipeline -------------------------------------------------------------------------------
def _structure(spec: IdentifySpec, root: Path):
    """The structure model built into ``root`` and loaded, and its description."""
    from ftsm_fast.core.building import ensure_built
    from ftsm_fast.describe.descriptions import load_spec

    return ensure_built(spec.model, root, replace=True), load_spec(spec.model)


def identify(spec_path: str | Path, out: str | Path) -> dict:
    """Run the pipeline of ``spec_path`` into ``out``; returns the report (also written)."""
    from ftsm_fast.identify import fit as fits
    from ftsm_fast.identify import report as report_mod

    start = time.perf_counter()
    spec = read_spec(spec_path)
    out = claim(out, "python -m ftsm_fast identify")
    timings: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        with announced("the structure model's kernels (a build of spec.model)", cached=False):
            t0 = time.perf_counter()
            structure, desc = _structure(spec, Path(tmp))
            timings["structure build"] = time.perf_counter() - t0
        m = structure.m
        t0 = time.perf_counter()
        joints = structure.manifest["joints"]
        effort = np.array([np.inf if j["effort"] is None else j["effort"] for j in joints])
        velocity = np.array([np.inf if not j.get("velocity") else j["velocity"]
                             for j in joints])
        samples = load_samples(spec.data, spec, m, effort, velocity)
        held = load_samples(spec.validate, spec, m, effort, velocity) if spec.validate else None
        timings["read and filter"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        problem = fits.Problem.of(structure, spec, samples)
        timings["stack"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = fits.estimate(problem, spec)
        samples.masked["outliers"] = result.outliers
        timings["fit"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        model_dir, why = report_mod.write_model(spec, desc, structure, problem, result, out)
        timings["model build"] = time.perf_counter() - t0
        timings["total"] = time.perf_counter() - start
        report = report_mod.report(spec, structure, desc, problem, result, samples, held,
                                   model_dir, why, timings)
    trace = report.pop("validation_trace", None)  # the figures' data, not the report's
    (out / "report.json").write_text(json_text(finite_json(report), allow_nan=False))
    (out / "report.md").write_text(report_mod.markdown(report))
    report_mod.figures(report, trace, out)
    return report
