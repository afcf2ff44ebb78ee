"""A robustness campaign and its plots: law 44 against computed torque on A1 with every mass
off by up to ±50 %, 50 plants per level, on a local Dask cluster (about a minute on 2 cores).

    python examples/python/campaign.py [OUT]      # runs.parquet, summary.*, figures in OUT/quick
"""

import sys
from pathlib import Path

import ftsm_fast


def main() -> None:
    spec = Path(__file__).resolve().parent.parent / "campaigns" / "quick.toml"
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/examples") / "quick"
    campaign = ftsm_fast.load_campaign(spec)
    summary = ftsm_fast.run_campaign(campaign, out, workers=1)   # rerun: resumes, same table
    for group in summary["groups"]:
        lo, hi = group["wilson95"]
        print(f"{group['controller']:>13} masses ±{100 * group['level']:.0f} %: success"
              f" {100 * group['success_rate']:.0f} % (95 % CI {100 * lo:.0f}–{100 * hi:.0f} %)")
    print("figures:", ", ".join(summary["figures"]), "in", out)
    law44 = [g for g in summary["groups"] if g["controller"] == "step"]
    assert law44[0]["success_rate"] == 1.0      # the nominal plant: every run tracks


if __name__ == "__main__":  # Dask's worker processes import this file: run only as a script
    main()
