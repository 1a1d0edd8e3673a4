"""The CMA-ES entrants of the comparison from random starts (walk, stair): final step on the mean and on the best body.

python docs/report/compare-random-starts-mean/tables.py ROOT OUT [FT4], where ROOT is the root of study-walk-mean.yaml
or study-stair-mean.yaml (its finals: the mean bodies) with ROOT/best-finals from, per run RUN and seed S,
coevo final ROOT/RUN --body best --config ROOT/RUN/config.yaml --controller sde --iterations 30 --episodes 64
  --seed S --label RUN-best --out ROOT/best-finals
and (walk) ROOT/RUN/validate-{mean,best}.json from
coevo eval ROOT/RUN/shared --design ROOT/RUN/<body>_design.json --random-start --policy expected --episodes 16
  --seed 3000000+1000*S --json
The design policy's rows are the README's 64-episode finals of the same comparison (same final step and starts).
An optional third argument FT4 holds the spectral sweeps' bodies through the same final step with 4 fine-tunings,
coevo final ROOT/RUN --body BODY ... --finetunes 4 --label RUN-BODY --out FT4 (finetunes.csv).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from coevo.analysis.comparison import differences, final_bodies
from coevo.results.store import load

root, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
finals = load(root, "finals")  # both bodies: best-finals/ lies under the root
terrain = finals.terrain.iloc[0]  # walk (study-walk-mean.yaml) or stair (study-stair-mean.yaml)
published = {"walk": [1177.1, 1016.3, 1142.1], "stair": [991.0, 836.6, 875.8]}  # the README's design policy, 64 starts
policy = pd.DataFrame({"kind": "train", "method": "sde", "terrain": terrain, "seed": [0, 1, 2], "body": "",
                       "return_mean": published[terrain]})  # fmt: skip
bodies = final_bodies(finals)
bodies.to_csv(out / "final_bodies.csv", index=False, float_format="%.1f")
diffs = differences(pd.concat([finals, policy], ignore_index=True))
diffs.to_csv(out / "differences.csv", index=False, float_format="%.4g")
per_seed = finals.pivot_table(index=["method", "seed"], columns="body", values=["return_before", "return_mean"])
per_seed.columns = [f"{v}_{b}" for v, b in per_seed.columns]
rows = []
for (method, seed), r in per_seed.iterrows():
    run = root / f"cma-{method}-{terrain}-seed{seed}"
    row = {
        "method": method,
        "seed": seed,
        **r.to_dict(),
        "best_generation": json.loads((run / "best_design.json").read_text())["generation"],
    }
    if (run / "validate-mean.json").exists():
        val = {b: json.loads((run / f"validate-{b}.json").read_text()) for b in ("mean", "best")}
        ep = {b: np.array([e["return"] for e in v["per_episode"]]) for b, v in val.items()}
        row.update({"validate16_mean": ep["mean"].mean(), "validate16_best": ep["best"].mean(),
                    "validate8_mean": ep["mean"][:8].mean(), "validate8_best": ep["best"][:8].mean()})  # fmt: skip
    rows.append(row)
seeds = pd.DataFrame(rows)
seeds.to_csv(out / "per_seed.csv", index=False, float_format="%.1f")
pd.set_option("display.width", 250)
print(bodies[["entrant", "seeds", "final body return (mean ± 95 %)", "return_sd_over_seeds", "eval_se",
              "return_before", "length_mean"]].to_string())  # fmt: skip
print(diffs[["a", "b", "difference", "bootstrap_lo", "bootstrap_hi", "welch_p", "paired_p", "verdict"]].to_string())
print(seeds.to_string())
if len(sys.argv) > 3:
    ft = load(Path(sys.argv[3]), "finals")
    ft = ft.assign(run=ft.entrant.str.rsplit("-", n=1).str[0])[
        ["run", "body", "return_before", "return_mean", "finetune_sd", "finetune_returns"]
    ]
    ft = ft.assign(finetune_returns=ft.finetune_returns.map(lambda r: " / ".join(f"{v:.1f}" for v in r)))
    ft.sort_values(["run", "body"]).to_csv(out / "finetunes.csv", index=False, float_format="%.1f")
    print(ft.sort_values(["run", "body"]).to_string())
