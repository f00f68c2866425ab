"""benchmarks/bench_sim.py's operation counts (the generated code run as Python on counting
floats) still run, and the paper arm's generated dynamics stay as lean as they are: issue
"One house" lets a rewrite of the physics cost at most 1.3x today's operations. (The counts
had broken silently when the controller sample grew its input checks.)"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_sim.py"
TODAY = {"plant_dynamics": 240, "nominal_terms": 634}  # add + mul + div, 2026-12-22


def flops(counts: dict[str, int]) -> int:
    return sum(counts.get(k, 0) for k in ("add", "mul", "div"))


def test_op_counts_of_the_paper_arm(paper, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(BENCH.parent))  # its `from _timing import ...`
    spec = importlib.util.spec_from_file_location("bench_sim_counts", BENCH)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    try:
        spec.loader.exec_module(bench)
        counts = bench.op_counts(paper)
    finally:
        sys.modules.pop(spec.name, None)
    for key, today in TODAY.items():
        assert 0.5 * today <= flops(counts[key]) <= 1.3 * today, (key, counts[key])
    # one sine and cosine per joint but the first (its angle enters nothing of M or h)
    assert counts["plant_dynamics"]["sin"] == counts["plant_dynamics"]["cos"] == 3
    assert counts["plant_step_friction"]["tanh"] == 2 * paper.arm.n  # two stages
    assert "tanh" not in counts["plant_step_no_friction"]
    assert counts["controller_smc_rbf"]["exp"] == 100  # one per neuron
