"""The benchmark run: correctness first, then interleaved timing, bound, real time, scaling."""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata

import numpy as np

from benchmarks import cbuild, lower_bound, variants
from benchmarks.campaign import campaign_section
from benchmarks.first_use import first_use
from benchmarks.inputs import recorded_inputs
from benchmarks.robots import BUILT_IN, ROBOTS, robots
from benchmarks.robots import RATIOS as ROBOT_RATIOS
from benchmarks.scaling import scaling
from benchmarks.stats import summarize
from ftsm_fast import load_model

#: Samples per round for each variant: (quick, full). Compiled variants get ≥ 1e6 in a full run.
COUNTS = {
    "numba_py": (4_000, 20_000), "py_call": (4_000, 20_000), "numba_loop": (20_000, 100_000),
    "numba_loop_unchecked": (20_000, 100_000), "numba_loop_raw": (20_000, 100_000),
    "c_loop": (20_000, 100_000), "c_loop_raw": (20_000, 100_000),
    "casadi_numpy": (100, 500), "casadi_buffer": (4_000, 20_000), "lambdify": (200, 1_000),
    "pinocchio_numpy": (200, 1_000),
}
CHECK_SAMPLES = 500
TOLERANCE = 1e-9


class IncorrectVariant(RuntimeError):
    """A variant computed a different step: its timing would be worthless."""


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(),
            **{name: metadata.version(name) for name in ("numpy", "numba", "casadi", "sympy",
                                                        "pin")}}


def check(variant_objs, x) -> dict:
    """Every variant against the compiled Numba step, u and observer state, 1e-9 relative."""
    _, u_ref, o_ref = variant_objs["numba_loop"].run(x, CHECK_SAMPLES)
    scale = max(float(np.max(np.abs(u_ref))), 1.0)
    errors = {}
    for name, v in variant_objs.items():
        _, u, o = v.run(x, CHECK_SAMPLES)
        k = len(u)
        err = max(float(np.max(np.abs(u - u_ref[:k]))) / scale,
                  float(np.max(np.abs(o - o_ref[:k]))) / max(float(np.max(np.abs(o_ref))), 1.0))
        errors[name] = err
        if not err <= TOLERANCE:
            raise IncorrectVariant(f"{name} differs from the generated step by {err:.3g} "
                                   f"(relative, first {CHECK_SAMPLES} samples)")
    return errors


def time_variants(objs: dict, x, rounds: int, counts: dict[str, int], progress,
                  keep: dict | None = None) -> dict:
    """Per-call latency statistics of every variant, timed interleaved in rounds; ``keep``
    receives the raw latencies (ns) by variant."""
    lat: dict[str, list] = {k: [] for k in objs}
    for r in range(rounds):
        progress(f"timing round {r + 1}/{rounds} (interleaved): {', '.join(objs)}")
        for name, v in objs.items():
            lat[name].append(v.run(x, counts[name])[0])
    raw = {k: np.concatenate(v) for k, v in lat.items()}
    if keep is not None:
        keep.update(raw)
    return {k: summarize(v) for k, v in raw.items()}


def pinocchio_cpp(peer, samples: int, progress) -> dict | None:
    """Pinocchio's C++ computeMinverse + nonLinearEffects on arm3 (no law), or None unbuilt."""
    if peer is None:
        progress("pinocchio_cpp skipped: no cached build of benchmarks/csrc/pin_peer.cpp "
                 "(--quick never compiles it; a full run does, ~100 s) or no pin headers")
        return None
    import subprocess

    model = load_model("arm3")
    out = subprocess.run([str(peer), str(samples), str(model.m),
                          *map(repr, model.params.tolist())],
                         capture_output=True, text=True, check=True).stdout
    vals = dict(line.split() for line in out.splitlines())
    return {"median_ns": float(vals["minv_nle_ns"]), "p99_ns": None, "p999_ns": None,
            "max_ns": None, "note": "computeMinverse + nonLinearEffects only (no law), "
                                    "median of per-sample steady_clock timings"}


def step_section(stats: dict, errors: dict) -> dict:
    """The step's timings against its lower bound, the entry check's cost and the ratios."""
    costs = lower_bound.op_costs()
    kernels = load_model("arm3").manifest["kernels"]
    ops, ops_raw = kernels["step_lumped"]["ops"], kernels["step"]["ops"]
    bound, bound_raw = lower_bound.bound_ns(ops, costs), lower_bound.bound_ns(ops_raw, costs)
    base = stats["numba_py"]["median_ns"]
    med = {k: v["median_ns"] for k, v in stats.items() if v is not None}
    return {
        "kernel": "generated/arm3 step_lumped (observer + law 44, fault guard; the lumped twin of"
                  " step), scenario A1 inputs; *_raw variants: step itself",
        "lower_bound_ns": bound, "lower_bound_raw_ns": bound_raw, "op_costs_ns": costs,
        "ops": ops, "ops_raw": ops_raw,
        "ops_over_ops_raw": sum(ops.values()) / sum(ops_raw.values()),
        "measured_over_bound": {"numba_loop": med["numba_loop"] / bound,
                                "c_loop": med["c_loop"] / bound,
                                "numba_loop_raw": med["numba_loop_raw"] / bound_raw,
                                "c_loop_raw": med["c_loop_raw"] / bound_raw},
        # lumping's gain in time, and Numba against C on the same kernel (target ≤ 1.3)
        "raw_over_lumped": {"numba_loop": med["numba_loop_raw"] / med["numba_loop"],
                            "c_loop": med["c_loop_raw"] / med["c_loop"]},
        "numba_loop_over_c_loop": med["numba_loop"] / med["c_loop"],
        # the Python call against the C step it wraps (target ≤ 2) and the CasADi buffer route
        "py_call_over_c_loop": stats["py_call"]["median_ns"] / stats["c_loop"]["median_ns"],
        "py_call_over_casadi_buffer": stats["py_call"]["median_ns"]
        / stats["casadi_buffer"]["median_ns"],
        # what the entry checks (lengths, value ranges) cost: checked minus unchecked, same run
        "entry_checks_ns": stats["numba_loop"]["median_ns"]
        - stats["numba_loop_unchecked"]["median_ns"],
        "variants": stats,
        "median_over_numba_py": {k: v["median_ns"] / base for k, v in stats.items()
                                 if v is not None},
        "correctness_max_rel_error": errors,
    }


#: Repeats of every timed figure that is not a per-call sample (its median is reported, with
#: the min and max beside it).
REPEATS = 5


def spread(values) -> dict:
    """Median, min and max of one figure's repeats."""
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "repeats": int(v.size)}


def closed_loop_section(repeats: int = REPEATS) -> dict:
    """10 s of A1 at 10 kHz after a warm-up, plant RK4 included: every sample recorded
    (``ns_per_sample``), and only every 100th (a 100 Hz log: the loop's own cost); the median
    of ``repeats`` runs of each, with their min and max."""
    from ftsm_fast.sim.experiments import run_scenario

    run_scenario("A1", duration=0.1)
    ns = {1: [], 100: []}
    for _ in range(repeats):
        for every in (1, 100):
            t0 = time.perf_counter()
            run_scenario("A1", record_every=every)
            ns[every].append((time.perf_counter() - t0) / 1e5 * 1e9)
    recorded, unrecorded = spread(ns[1]), spread(ns[100])
    return {"scenario": "A1", "rate_hz": 10_000, "duration_s": 10.0,
            "wall_s": recorded["median"] * 1e5 / 1e9,
            "ns_per_sample": recorded["median"], "ns_per_sample_spread": recorded,
            "ns_per_sample_unrecorded": unrecorded["median"],
            "ns_per_sample_unrecorded_spread": unrecorded}


def _busy(n):
    """A compiled loop that releases the GIL: what the machine gives two threads at all."""
    s = 0.0
    for j in range(n):
        s += np.sin(j * 1e-9)
    return s


def parallel_capacity(cores: int, n: int = 20_000_000) -> float:
    """Throughput of ``cores`` threads over one thread on a plain compiled loop (one repeat)."""
    from concurrent.futures import ThreadPoolExecutor

    from numba import njit

    busy = njit(nogil=True)(_busy)
    busy(10)
    rates = {}
    for threads in (1, cores):
        t0 = time.perf_counter()
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(busy, [n // threads] * threads))
        rates[threads] = 1.0 / (time.perf_counter() - t0)
    return rates[cores] / rates[1]


def batch_section(runs: int = 16, duration: float = 1.0, repeats: int = REPEATS) -> dict:
    """``ftsm_fast.simulate_batch``: ``runs`` runs of A1 (plant masses spread ±20 %), one thread
    against one per core, after a warm-up; beside what the machine gives a plain compiled loop
    on as many threads. Each repeat times all three back to back and forms its ratios; the
    medians of ``repeats`` are reported, with their min and max."""
    import ftsm_fast

    arm = load_model("arm3")
    rng = np.random.default_rng(0)
    P = np.tile(arm.params, (runs, 1))
    for k, name in enumerate(arm.param_names):
        if name.startswith(("m_l", "m_m")):
            P[:, k] *= rng.uniform(0.8, 1.2, runs)
    cores = os.cpu_count() or 1
    ftsm_fast.simulate_batch("A1", plant_params=P[:2], duration=0.01)
    rates = {1: [], cores: []}
    speedup, capacity = [], []
    for _ in range(repeats):
        for threads in (1, cores):
            t0 = time.perf_counter()
            ftsm_fast.simulate_batch("A1", plant_params=P, duration=duration, threads=threads)
            rates[threads].append(runs / (time.perf_counter() - t0))
        speedup.append(rates[cores][-1] / rates[1][-1])
        capacity.append(parallel_capacity(cores))
    return {"scenario": "A1", "runs": runs, "duration_s": duration, "cores": cores,
            "runs_per_s_1": spread(rates[1])["median"],
            "runs_per_s_all": spread(rates[cores])["median"],
            "speedup_all_over_1": spread(speedup)["median"],
            "speedup_all_over_1_spread": spread(speedup),
            "machine_parallel_capacity": spread(capacity)["median"],
            "machine_parallel_capacity_spread": spread(capacity),
            "speedup_over_capacity": spread(np.divide(speedup, capacity))["median"]}


def run(quick: bool, progress=print, rounds: int | None = None,
        counts: dict[str, int] | None = None, scaling_ms=None, closed_loop: bool = True,
        with_robots: bool = True, latencies: dict | None = None) -> dict:
    """The whole benchmark; ``counts``/``rounds``/``scaling_ms`` override the sizes (tests);
    ``latencies`` receives every variant's raw per-call times (for the figures)."""
    t_start = time.perf_counter()
    x = recorded_inputs(1.0)
    progress("checking every variant against the generated step")
    objs = {V.name: V() for V in variants.ALL}
    errors = check(objs, x)
    counts = counts or {k: v[0 if quick else 1] for k, v in COUNTS.items()}
    stats = time_variants(objs, x, rounds or (5 if quick else 10), counts, progress, latencies)
    peer = cbuild.pinocchio_peer(allow_compile=not quick)
    stats["pinocchio_cpp"] = pinocchio_cpp(peer, 20_000 if quick else 100_000, progress)
    result = {
        "machine": machine(),
        "command": "python -m benchmarks" + (" --quick" if quick else ""),
        "step": step_section(stats, errors),
        "real_time": {k: stats[k] for k in ("numba_loop", "c_loop", "numba_py")},
    }
    ms = scaling_ms or ((2, 3) if quick else (2, 3, 4, 5, 6))
    progress(f"scaling m = {ms[0]}…{ms[-1]}")
    result["scaling"] = scaling(ms, 20_000 if quick else 100_000, peer, progress)
    result["closed_loop"] = closed_loop_section() if closed_loop else None
    if closed_loop:
        c_step = stats["c_loop"]["median_ns"]
        result["closed_loop"]["over_c_loop"] = result["closed_loop"]["ns_per_sample"] / c_step
        result["closed_loop"]["unrecorded_over_c_loop"] = \
            result["closed_loop"]["ns_per_sample_unrecorded"] / c_step
    if closed_loop:
        progress("batch: simulate_batch on 1 thread and on every core")
        result["batch"] = batch_section(16, 0.5 if quick else 1.0)
        # --quick: one cluster (every core) and smaller finishes; the full run measures both
        result["campaign"] = campaign_section(200 if quick else 1000, progress,
                                              memory_runs=(2_000, 20_000) if quick
                                              else (20_000, 200_000), one_worker=not quick)
    if with_robots:
        progress("robots: " + ", ".join(ROBOTS if not quick else BUILT_IN))
        result["robots"] = robots(20_000 if quick else 100_000,
                                  cbuild.pinocchio_chain_peer(allow_compile=not quick), progress,
                                  builds=not quick,
                                  codegen_peer=cbuild.pinocchio_codegen_peer(
                                      allow_compile=not quick))
        flags = " ".join(cbuild.OPT_FLAGS)
        for entry in result["robots"].values():
            entry["compile_flags"] = {
                "ours": f"Numba {metadata.version('numba')} (LLVM, NUMBA_OPT"
                        f" {os.environ.get('NUMBA_OPT', '3')})",
                "pinocchio": f"g++ {flags}", "pinocchio_codegen": f"g++ {flags}; generated C:"
                                                                   f" gcc {flags}"}
    if with_robots and not quick:  # cold starts take their time: `python -m benchmarks.first_use`
        progress("first use: the Panda, fresh processes, empty caches")
        result["first_use"] = first_use(quick, progress)
    result["wall_s"] = time.perf_counter() - t_start
    return result


def markdown(res: dict) -> str:
    """The Markdown tables of docs/benchmarks.md (included by docs/performance.md)."""
    st = res["step"]
    lines = [f"Machine: {res['machine']['cpu']}, {res['machine']['cores']} cores; "
             f"`{res['command']}`.", "",
             "| variant | median ns | p99 ns | p99.9 ns | max ns | kHz at median | "
             "kHz at p99.9 | × numba_py |", "|---|---|---|---|---|---|---|---|"]

    def f(v, digits: int = 0):
        return "—" if v is None else f"{v:,.{digits}f}"

    for name, v in st["variants"].items():
        if v is None:
            lines.append(f"| {name} | skipped (not built; see `python -m benchmarks`) "
                         "| | | | | | |")
            continue
        lines.append(f"| {name} | {f(v['median_ns'])} | {f(v['p99_ns'])} | {f(v['p999_ns'])} | "
                     f"{f(v['max_ns'])} | {f(v.get('khz_at_median'))} | "
                     f"{f(v.get('khz_at_p999'))} | {st['median_over_numba_py'][name]:.3g} |")
    lines += ["", f"Entry checks of the step (argument lengths, value ranges):"
              f" {st['entry_checks_ns']:+.0f} ns (numba_loop minus numba_loop_unchecked, medians"
              " of the same run)"]
    lines += ["", f"Python call (`py_call`) ÷ C step (`c_loop`): {st['py_call_over_c_loop']:.2f};"
              f" ÷ `casadi_buffer`: {st['py_call_over_casadi_buffer']:.2f} (medians of the same"
              " run)"]
    lines += ["", f"Lower bound of the step (lumped twin): {st['lower_bound_ns']:.0f} ns "
              f"({', '.join(f'{k} {v}' for k, v in st['ops'].items() if v)}); of the raw step:"
              f" {st['lower_bound_raw_ns']:.0f} ns"
              f" ({', '.join(f'{k} {v}' for k, v in st['ops_raw'].items() if v)}); operations"
              f" lumped ÷ raw: {st['ops_over_ops_raw']:.2f}; measured ÷ its bound: "
              + ", ".join(f"{k} {v:.2f}" for k, v in st["measured_over_bound"].items()), ""]
    lines += [f"Raw ÷ lumped (medians of the same run): numba_loop"
              f" {st['raw_over_lumped']['numba_loop']:.2f}, c_loop"
              f" {st['raw_over_lumped']['c_loop']:.2f}; Numba ÷ C on the lumped step:"
              f" {st['numba_loop_over_c_loop']:.2f}", ""]
    lines += ["| real time | samples | worst ns | std ns | p99.9 − median ns | misses 1 kHz | "
              "4 kHz | 10 kHz |", "|---|---|---|---|---|---|---|---|"]
    for name, v in res["real_time"].items():
        d = v["deadline_misses"]
        lines.append(f"| {name} | {v['samples']:,} | {v['max_ns']:,.0f} | {v['jitter_ns']:,.0f} |"
                     f" {v['p999_minus_median_ns']:,.0f} | {d['1kHz']} | {d['4kHz']} | "
                     f"{d['10kHz']} |")
    lines += ["", "| m | passive | derive s | build s | ops B⁻¹ / f / step | ns B⁻¹ | ns f | "
              "ns step | Pinocchio aba ns | Pinocchio Minv+nle ns |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["scaling"]:
        ops = " / ".join(str(r["ops"][k]) for k in ("mass_matrix_inv", "f", "step"))
        lines.append(f"| {r['m']} | {r['passive']} | {r['derive_s']:.2f} | {r['build_s']:.2f} |"
                     f" {ops} | "
                     f"{r['ns']['mass_matrix_inv']:.0f} | {r['ns']['f']:.0f} | "
                     f"{r['ns']['step']:.0f} | {f(r['pinocchio_aba_ns'])} | "
                     f"{f(r['pinocchio_minv_nle_ns'])} |")
    if res.get("robots"):
        lines += ["", "| robot | dof | build s | build MiB | ops fd / id / B⁻¹ / step / step"
                  " (1 passive) | fd kept (ldl / aba ops) | ns fd | ns id | ns B⁻¹ | ns step |"
                  " ns step (1 passive) | Pinocchio aba ns | Pinocchio Minv+nle ns |"
                  " codegen aba / rnea / Minv ns |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, r in res["robots"].items():
            o = r["ops"]
            fd = r["formulations"]["forward_dynamics"]
            routes = " / ".join(str(v) for v in (fd["ops"] or {}).values())
            cg = " / ".join(f(r[f"ns_pinocchio_codegen_{k}"]) for k in ("aba", "rnea", "minv"))
            lines.append(
                f"| {name} | {r['dof']} | {f(r['build_s'], 1)} | {f(r['build_peak_mib'])} |"
                f" {o['forward_dynamics']} / {o['inverse_dynamics']} / {o['mass_matrix_inv']} /"
                f" {o['step']} / {o['step_passive'] or '—'} | {fd['kept']} ({routes}) |"
                f" {r['ns_forward_dynamics']:.0f} | {r['ns_inverse_dynamics']:.0f} |"
                f" {r['ns_mass_matrix_inv']:.0f} | {r['ns_step']:.0f} |"
                f" {f(r['ns_step_passive'])} | {f(r['ns_pinocchio_aba'])} |"
                f" {f(r['ns_pinocchio_minv_nle'])} | {cg} |")
        rounds = next(iter(res["robots"].values()))["rounds"]
        lines += ["", f"Ratios: the median over {rounds} interleaved rounds of each round's"
                  " ratio [min–max]; target in the header.", "",
                  "| robot | fd ÷ aba | fd ÷ codegen aba (≤ 0.5) | id ÷ codegen rnea (≤ 0.7) |"
                  " B⁻¹ ÷ codegen Minv (≤ 1) | step (1 passive) ÷ fd (≤ 1.5) |",
                  "|---|---|---|---|---|---|"]
        for name, r in res["robots"].items():
            cells = []
            for key in ROBOT_RATIOS:
                sp_ = r["spread"].get(key)
                cells.append("—" if sp_ is None else
                             f"{sp_['median']:.2f} [{sp_['min']:.2f}–{sp_['max']:.2f}]")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        flags = next(iter(res["robots"].values()))["compile_flags"]
        lines += ["", "Compile flags: " + "; ".join(f"{k}: {v}" for k, v in flags.items())]
    if res.get("first_use"):
        fu = res["first_use"]
        cold, warm, tg = fu["cold_s"], fu["warm_s"], fu["targets_s"]

        def verdict(key, value):
            return "—" if value is None else ("met" if value <= tg[key] else "missed")

        lines += ["", f"First use of the {fu['robot']} (7 joints; fresh processes, empty"
                  " caches, then again):", "",
                  "| | first s | again s | target s | |", "|---|---|---|---|---|",
                  f"| codegen build | {f(fu['build_s'], 1)} | | {tg['build']:g} |"
                  f" {verdict('build', fu['build_s'])} |"]
        for key, label in (("simulate", "simulate track"),
                           ("simulate_first_install", "simulate track, first robot of an"
                                                      " install (closed loop compiled too)"),
                           ("py_call", "py_call"), ("fmu", "codegen fmu")):
            target = tg.get(key)
            lines.append(f"| {label} | {cold[key]:.1f} | {warm[key]:.1f} |"
                         f" {'—' if target is None else f'{target:g}'} |"
                         f" {'' if target is None else verdict(key, cold[key])} |")
        lines.append(f"| load + one Numba step | {cold['load_step']:.1f} |"
                     f" {warm['load_step']:.1f} | {tg['warm_load_step']:g} (again) |"
                     f" {verdict('warm_load_step', warm['load_step'])} |")
        lines.append(f"| load + one C step (py_call), again | | {warm['py_call']:.1f} |"
                     f" {tg['warm_py_call']:g} (again) |"
                     f" {verdict('warm_py_call', warm['py_call'])} |")
    if res["closed_loop"]:
        c = res["closed_loop"]
        rec, unrec = c["ns_per_sample_spread"], c["ns_per_sample_unrecorded_spread"]
        lines += ["", f"Closed loop: {c['duration_s']:g} s of scenario {c['scenario']} at "
                  f"{c['rate_hz'] / 1000:g} kHz in {c['wall_s']:.3f} s "
                  f"({c['ns_per_sample']:.0f} ns per sample, {rec['min']:.0f}–{rec['max']:.0f}"
                  f" over {rec['repeats']} runs, plant RK4 included, every sample"
                  f" recorded; {c['over_c_loop']:.2f}× the C step of the same run);"
                  f" {c['ns_per_sample_unrecorded']:.0f} ns per sample"
                  f" ({unrec['min']:.0f}–{unrec['max']:.0f}) recording every 100th"
                  f" ({c['unrecorded_over_c_loop']:.2f}× the C step)."]
    if res.get("batch"):
        b = res["batch"]
        sp, cap = b["speedup_all_over_1_spread"], b["machine_parallel_capacity_spread"]
        lines += ["", f"Batch (`ftsm_fast.simulate_batch`, {b['runs']} runs of {b['scenario']},"
                  f" {b['duration_s']:g} s each): {b['runs_per_s_1']:.1f} runs/s on 1 thread,"
                  f" {b['runs_per_s_all']:.1f} runs/s on {b['cores']} threads"
                  f" ({b['speedup_all_over_1']:.2f}×, {sp['min']:.2f}–{sp['max']:.2f} over"
                  f" {sp['repeats']} repeats; a plain compiled loop gets"
                  f" {b['machine_parallel_capacity']:.2f}× ({cap['min']:.2f}–{cap['max']:.2f})"
                  f" from {b['cores']} threads in the same repeats; ratio of the two"
                  f" {b['speedup_over_capacity']:.2f})."]
    if res.get("campaign"):
        c = res["campaign"]
        w1, wn = c.get("workers_1"), c[f"workers_{c['cores']}"]
        sp = c["spec"]
        if w1 is None:  # --quick: the cluster of every core only
            one = "1 worker not measured (`--quick`),"
            overhead = (f"; the plain compiled loop {1000 * c['plain_loop_s_per_run']:.2f} ms"
                        " per run")
            warm, finish = f"{wn['warm_workers_s']:.2f} s", f"{wn['finish_s']:.2f} s"
        else:
            one = f"{c['runs_per_s_1']:.0f} runs/s on 1 worker,"
            overhead = (f" (scaling efficiency {c['scaling_efficiency']:.2f}); per run"
                        f" {100 * c['overhead_1']:+.1f} % over the plain compiled loop of the"
                        f" same plants ({1000 * c['plain_loop_s_per_run']:.2f} ms per run)")
            warm = f"{w1['warm_workers_s']:.2f} s / {wn['warm_workers_s']:.2f} s"
            finish = f"{w1['finish_s']:.2f} s / {wn['finish_s']:.2f} s"
        lines += ["", f"Campaign (`ftsm_fast.campaign.run_campaign`, {sp['runs']} runs of"
                  f" {sp['scenario']}, {sp['duration']:g} s at {sp['rate'] / 1000:g} kHz, local"
                  f" cluster): {one} {c['runs_per_s_all']:.0f} runs/s on {c['cores']}{overhead}."
                  f" Not counted: the workers' one-time load of the compiled loop ({warm}) and"
                  f" writing runs.parquet, summary.json and the figures ({finish})."]
        fm = c.get("finish_memory")
        if fm:
            small, large = fm["runs"]
            lines += ["", f"Campaign finish (runs.parquet, summary, figures) in a fresh process:"
                      f" peak memory {fm[f'runs_{small}']['peak_rss_mib']:.0f} MiB for"
                      f" {small} runs, {fm[f'runs_{large}']['peak_rss_mib']:.0f} MiB for"
                      f" {large} ({fm['large_over_small']:.2f}×)."]
    return "\n".join(lines)
