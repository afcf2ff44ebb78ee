"""A lower bound on the step's time: its operation counts after CSE times the machine's measured
throughput cost of each operation (a C microbenchmark of add, mul, div, sqrt, sin, exp, pow, fabs).
It ignores loads, stores and branches, so measured ÷ bound ≥ 1 shows the remaining overhead."""

from __future__ import annotations

import subprocess

from benchmarks import cbuild


def op_costs() -> dict[str, float]:
    out = subprocess.run([str(cbuild.op_costs())], capture_output=True, text=True,
                         check=True).stdout
    return {name: float(ns) for name, ns in (line.split() for line in out.splitlines())}


def bound_ns(ops: dict[str, int], costs: dict[str, float]) -> float:
    return float(sum(count * costs[name] for name, count in ops.items()))
