"""The logs of an identification: read (the spec's columns, every cell checked), masked (glitches,
saturation), filtered zero-phase and differentiated into the samples the fit stacks."""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftsm_fast.core.parameters import COULOMB_VELOCITY, coulomb_shape
from ftsm_fast.core.validation import SpecError
from ftsm_fast.identify.spec import IdentifySpec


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
            effort: np.ndarray | None = None, velocity: np.ndarray | None = None,
            friction_filter: str = "parallel", coulomb_law: str = "tanh") -> Samples:
    """Masking on the raw samples (:func:`raw_masks` against ``effort`` (m,), inf for no
    limit), the glitches repaired (:func:`repaired`); zero-phase low-pass filtering of q, q̇
    (measured, else the derivative of q) and τ with one filter; q̈ the derivative of the
    filtered q̇ — filtered once too, as a derivative commutes with a linear filter — and the
    Coulomb columns (:func:`velocity_term` of the law ``coulomb_law`` of q̇, e.g.
    tanh(q̇ / v_c); the law of the filtered q̇ with ``friction_filter`` "plain"); the edges
    trimmed; decimated.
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
    shape = functools.partial(coulomb_shape, coulomb_law, vc=COULOMB_VELOCITY)
    coulomb = velocity_term(log, filt, shape) if friction_filter == "parallel" else \
        shape(qd[keep])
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
        part = prepare(log, spec.filter, k, effort, velocity, spec.friction_filter,
                       spec.coulomb_law)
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
