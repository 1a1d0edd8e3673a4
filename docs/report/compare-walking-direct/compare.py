"""The direct entrant at the per-space first step against study-walk.yaml's entrants, seed for seed.

study-walk.yaml's finals were lost with its results folder; its per-seed final-body returns are the ones its report
printed (docs/report/compare-walking/summary.md and the README's table). The direct rerun's come from its own finals
table. Every figure is a final body scored by sde-sac over 32 episodes from the same starts per seed.

    python docs/report/compare-walking-direct/compare.py results/study-walking-direct
"""

from __future__ import annotations

import sys

import pandas as pd

from coevo.analysis.comparison import differences
from coevo.results import load

#: study-walk.yaml's final bodies, seeds 0 / 1 / 2 (kind, method, returns), every CMA-ES there at sigma0 0.3.
EARLIER = {
    ("start", "sde"): (14376.8, 13457.3, 14408.4),
    ("sweep", "sde"): (14217.1, 13772.5, 14210.2),
    ("sweep", "direct, σ0 0.3"): (12069.5, 13997.0, 12127.9),
    ("train", "sde"): (14658.5, 14405.5, 12692.1),
}


def main(root: str) -> None:
    """Print the rerun's final bodies and every difference of it to the earlier study's entrants."""
    rerun = load(root, "finals")
    earlier = pd.DataFrame(
        [
            {"kind": kind, "method": method, "terrain": "walk", "seed": seed, "return_mean": value}
            for (kind, method), values in EARLIER.items()
            for seed, value in enumerate(values)
        ]
    )
    rows = pd.concat([earlier, rerun[["kind", "method", "terrain", "seed", "return_mean"]]], ignore_index=True)
    pd.set_option("display.width", 200)
    columns = ["seed", "return_mean", "return_std", "length_mean", "fell_fraction", "gait_speed", "gait_symmetry",
               "gait_crossed_fraction", "env_steps"]  # fmt: skip
    print(rerun.sort_values("seed")[columns].to_string(index=False))
    print()
    diff = differences(rows)
    diff = diff[(diff["a"] == "CMA-ES direct") | (diff["b"] == "CMA-ES direct")]
    print(diff[["a", "b", "difference", "bootstrap_lo", "bootstrap_hi", "welch_p", "paired_p", "verdict"]]
          .to_string(index=False))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/study-walking-direct")
