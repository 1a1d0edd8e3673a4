"""The sweep-product tables (README, The sweep's product): each sweep's final controller on its best and mean bodies.

python docs/report/sweep-product/tables.py ROOT OUT, where ROOT holds the sweeps (fixed-s<S>, generation-s<S>,
drawn40-s1) and in each RUN/eval-best.json and RUN/eval-mean.json from
coevo eval RUN/shared --design RUN/<body>_design.json --random-start --policy expected --episodes 32 --seed 5000 --json
"""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

root, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)


def ep(run: str, body: str) -> tuple[np.ndarray, dict]:
    """The 32 episodes' returns of ``run``'s final controller on its ``body``, and the evaluation."""
    d = json.loads((root / run / f"eval-{body}.json").read_text())
    return np.array([e["return"] for e in d["per_episode"]]), d


runs = (
    [("fixed", s, 12, f"fixed-s{s}") for s in (0, 1, 2)]
    + [("generation", s, 12, f"generation-s{s}") for s in (0, 1, 2)]
    + [("generation", 1, 40, "drawn40-s1")]
)
rows, diffs = [], []
for eval_seeds, seed, gens, run in runs:
    if not (root / run / "eval-mean.json").exists():
        continue
    best = json.loads((root / run / "best_design.json").read_text())
    for body in ("best", "mean"):
        r, d = ep(run, body)
        rows.append(
            {
                "eval_seeds": eval_seeds,
                "sweep_seed": seed,
                "generations": gens,
                "body": body,
                "return_mean": d["return_mean"],
                "length_mean": d["length_mean"],
                "episodes": d["episodes"],
                "best_generation": best["generation"],
                "best_fitness": best["fitness"],
            }
        )
    x, _ = ep(run, "mean")
    y, _ = ep(run, "best")
    dd = x - y
    diffs.append(
        {
            "eval_seeds": eval_seeds,
            "sweep_seed": seed,
            "generations": gens,
            "mean_minus_best": dd.mean(),
            "ci95": stats.t.ppf(0.975, len(dd) - 1) * dd.std(ddof=1) / np.sqrt(len(dd)),
            "starts_better": int((dd > 0).sum()),
            "p_paired": stats.ttest_rel(x, y).pvalue,
        }
    )
pd.DataFrame(rows).to_csv(out / "product.csv", index=False, float_format="%.2f")
pd.DataFrame(diffs).to_csv(out / "mean_minus_best.csv", index=False, float_format="%.4g")
print(pd.DataFrame(rows).to_string())
print(pd.DataFrame(diffs).to_string())
for e in ("fixed", "generation"):
    dd = np.concatenate(
        [
            ep(f"{e}-s{s}", "mean")[0] - ep(f"{e}-s{s}", "best")[0]
            for s in (0, 1, 2)
            if (root / f"{e}-s{s}" / "eval-mean.json").exists()
        ]
    )
    print(
        e,
        "pooled",
        len(dd),
        round(dd.mean(), 1),
        "±",
        round(stats.t.ppf(0.975, len(dd) - 1) * dd.std(ddof=1) / np.sqrt(len(dd)), 1),
        int((dd > 0).sum()),
        "p",
        stats.ttest_1samp(dd, 0).pvalue,
    )
