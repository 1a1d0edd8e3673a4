"""SAC's learning curves beside coevo's PPO marks: ``docs/learning/sac.png`` (fixed), ``sac_sde.png`` (SDE).

    python docs/learning/plot_sac.py                        # the fixed body: the reference runs and coevo's SAC
    python docs/learning/plot_sac.py --figure sde           # SDE: coevo's SAC, seeds 0 and 1
    python docs/learning/plot_sac.py --coevo results/sac-coevo/fixed-s0 sac-coevo-fixed-s0   # keep a coevo run's rows

Reads the progress rows kept in ``docs/learning/sac-*/progress.csv`` (written by ``sac_reference.py``, or by
``--coevo`` from a ``coevo train`` run's training table: R over the last 150 k env steps every 10 k, as the
reference script's rows). PPO's marks are the README's table "Learning on walk with synergies" (seed 0, and seed 1
for SDE), not rerun here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

HERE = Path(__file__).parent
# Per figure: the kept runs (folder: label), PPO's marks (label: (R at MARKS, marker, colour)), the title, the file.
# PPO's marks are R over the last 150 k env steps at 0.5 M ... 3 M, from the README.
FIGURES = {
    "fixed": (
        {
            "sac-fixed-s0": "SB3 SAC on coevo's env (MyoSuite 3's walk)",
            "sac-fixed-s1": "SB3 SAC on coevo's env, seed 1",
            "sac-myosuite28-s0": "SB3 SAC on MyoSuite 2.8's own myoLegWalk-v0",
            "sac-coevo-fixed-s0": "coevo's own SAC (coevo train --config sac), coevo's env",
        },
        {
            "coevo PPO, fixed, synergies": ([633, 946, 1127, 1394, 1671, 1820], "o", "black"),
            "coevo PPO, fixed, Gaussian per muscle": ([527, 847, 942, 985, 1038, 1054], "s", "grey"),
        },
        "walk, fixed body: SAC (one run each) against coevo's PPO (seed 0)",
        "sac.png",
    ),
    "sde": (
        {
            "sac-coevo-sde-s0": "coevo's SAC (the default), sde, seed 0",
            "sac-coevo-sde-s1": "coevo's SAC (the default), sde, seed 1",
        },
        {
            "coevo PPO (--config ppo), sde, seed 0": ([638, 994, 1181, 1533, 1747, 1811], "o", "black"),
            "coevo PPO (--config ppo), sde, seed 1": ([493, 702, 818, 910, 1088, 1308], "s", "grey"),
        },
        "walk, SDE co-design: coevo's SAC against coevo's PPO",
        "sac_sde.png",
    ),
}
MARKS = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


def coevo_progress(run: Path, every: int = 10_000, width: int = 150_000) -> pd.DataFrame:
    """A ``coevo train`` run's progress rows, as ``sac_reference.py`` writes them.

    Per ``every`` env steps: the mean return and length of the episodes that finished in the ``width`` env steps
    before (weighted by each iteration's episodes), their count, and the iterations' mean env steps/s.
    """
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    out = []
    for mark in range(every, int(rows["env_steps"].max()) + 1, every):
        window = rows[(rows["env_steps"] > mark - width) & (rows["env_steps"] <= mark) & (rows["episodes"] > 0)]
        if window.empty:
            continue
        weights = window["episodes"]
        out.append({"env_steps": mark, "R_150k": round(float(np.average(window["return_mean"], weights=weights)), 1),
                    "length": round(float(np.average(window["length_mean"], weights=weights)), 1),
                    "episodes": int(weights.sum()),
                    "steps_per_s": round(float(window["env_steps_per_s"].mean()), 1)})  # fmt: skip
    return pd.DataFrame(out)


def main() -> None:
    """Draw the figure's kept SAC runs' R(150 k) against env steps, and PPO's marks as points."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coevo", nargs=2, metavar=("RUN", "NAME"), help="keep a coevo train run's progress rows")
    parser.add_argument("--figure", choices=sorted(FIGURES), default="fixed", help="which body's runs (default: fixed)")
    args = parser.parse_args()
    if args.coevo:
        folder = HERE / args.coevo[1]
        folder.mkdir(exist_ok=True)
        coevo_progress(Path(args.coevo[0])).to_csv(folder / "progress.csv", index=False)
    runs, ppo, title, out = FIGURES[args.figure]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for name, label in runs.items():
        path = HERE / name / "progress.csv"
        if path.exists():
            rows = pd.read_csv(path)
            ax.plot(rows["env_steps"] / 1e6, rows["R_150k"], label=label)
    for label, (values, marker, colour) in ppo.items():
        ax.plot(MARKS, values, marker=marker, linestyle=":", color=colour, label=label)
    ax.axhline(4000, color="tab:red", linewidth=0.8, linestyle="--", label="issue 13's target: 4,000 at 3 M")
    ax.axvline(3.0, color="tab:red", linewidth=0.8, linestyle=":")
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel("training return, last 150 k env steps")
    ax.set_title(title)
    ax.set_xlim(0, None)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(HERE / out, dpi=110)


if __name__ == "__main__":
    main()
