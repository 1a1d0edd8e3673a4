"""Per sweep run with ``sweep.audit_update``: the generation means' collapse beside each update's own effect.

    python docs/report/sweep-audit/audit.py [--out DIR] results/sweep40d/seed0:results/sweep40d/replay0.parquet ...

Each argument is a sweep folder, optionally with ``:`` and the Parquet rows of ``coevo replay SWEEP --controller sde
--out FILE`` (the start controller frozen on the same bodies). Writes ``sweeps.csv`` (one row per sweep) and
``generations.csv`` (one row per sweep and generation) to DIR (default: next to this file), and prints the first.
"""

import argparse
from pathlib import Path

import pandas as pd

import coevo.results
from coevo.analysis.inner_loop import collapse_ratio, finetune_gains, inner_loop_summary

parser = argparse.ArgumentParser()
parser.add_argument("--out", type=Path, default=Path(__file__).parent)
parser.add_argument("sweeps", nargs="+")
args = parser.parse_args()
rows, per_gen = [], []
for arg in args.sweeps:
    run, _, replayed = arg.partition(":")
    cand = coevo.results.load(run, "candidates")
    gens = coevo.results.load(run, "generations").sort_values("generation")
    s = inner_loop_summary(cand, gens)
    row = {
        "seed": int(gens.seed.iloc[0]),
        "population": int(cand.groupby("generation").size().max()),
        "env_steps": s["env_steps"],
        "audit_env_steps": int(gens.audit_env_steps.sum()),
        "adopted": round(s["accepted"], 3),
        "collapse": round(s["collapse_ratio"], 3),
        "collapse_noise": round(s["collapse_noise"], 3),
        "collapse_p": round(s["collapse_p"], 3),
        "updates_audited": int((gens.audit_env_steps > 0).sum()),
        "update_effect_mean": round(s["update_effect_mean"], 1),
        "update_effect_ci95": round(s["update_effect_ci95"], 1),
        "updates_worse": round(s["updates_worse"], 3),
        "gain_mean": round(s["gain_mean"], 1),
        "gain_fifths": " / ".join(f"{v:+.1f}" for v in finetune_gains(cand).gain_mean),
        "mean_first": round(float(gens.mean_fitness.iloc[0]), 1),
        "mean_last5": round(float(gens.mean_fitness.iloc[-5:].mean()), 1),
    }
    g = gens[["seed", "generation", "mean_fitness", "accepted", "check_incumbent", "check_candidate",
              "update_effect", "audit_env_steps"]]  # fmt: skip
    spread = cand[cand.status != "failed"].groupby("generation").fitness.std().rename("sd_fitness")
    g = g.merge(spread.reset_index(), on="generation")
    if replayed:
        frozen = pd.read_parquet(replayed).groupby("generation")[["frozen", "return_before"]].mean().reset_index()
        ratio = {c: collapse_ratio(frozen.rename(columns={c: "mean_fitness"})) for c in ("frozen", "return_before")}
        edge = frozen.return_before - frozen.frozen
        row |= {"collapse_frozen": round(ratio["frozen"], 3), "collapse_before": round(ratio["return_before"], 3),
                "edge_mean": round(float(edge.mean()), 1), "edge_below": int((edge < 0).sum())}  # fmt: skip
        g = g.merge(frozen.rename(columns={"return_before": "mean_return_before"}), on="generation")
    rows.append(row)
    per_gen.append(g)
table = pd.DataFrame(rows)
args.out.mkdir(parents=True, exist_ok=True)
table.to_csv(args.out / "sweeps.csv", index=False)
pd.concat(per_gen).to_csv(args.out / "generations.csv", index=False)
print(table.T.to_string())
