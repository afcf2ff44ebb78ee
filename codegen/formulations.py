"""The cheaper of a kernel's formulations, by counted operations.

Some kernels have more than one route to the same outputs: forward dynamics (and f = −B⁻¹ n) of a
spatial chain by the LDLᵀ of the CRBA's B, or by the articulated-body algorithm
(:mod:`codegen.spatial`). The kernel builder emits every route as a kernel of the same name, each
with its :attr:`~codegen.ir.Kernel.formulation`; after optimisation :func:`choose` keeps, per
name, the one with the fewest operations (:attr:`~codegen.emit.cse.Compiled.ops`, every class
counted as one; a tie keeps the first listed) and reports what each route counted, for the
manifest. The routes are tested equal to each other (``tests/codegen/test_formulations.py``).
"""

from __future__ import annotations

from codegen.emit.cse import Compiled


def total_ops(program: Compiled) -> int:
    return sum(program.ops.values())


def choose(programs: list[Compiled]) -> tuple[list[Compiled], dict[str, dict[str, int]]]:
    """The compiled kernels with one per name (the cheapest; order of first appearance), and per
    name with several formulations the operations each counted."""
    by_name: dict[str, list[Compiled]] = {}
    for p in programs:
        by_name.setdefault(p.kernel.name, []).append(p)
    kept, counted = [], {}
    for name, group in by_name.items():
        if len(group) == 1:
            kept.append(group[0])
            continue
        ops = [total_ops(p) for p in group]
        kept.append(group[ops.index(min(ops))])
        counted[name] = {p.kernel.formulation: n for p, n in zip(group, ops, strict=True)}
    return kept, counted
