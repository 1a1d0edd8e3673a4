"""The final step of the 10 × 32 sweeps (README, 32 candidates a generation): best and mean bodies, and the start.

    python docs/report/sweep-pop32/finals.py FINALS

FINALS is the ``--out`` of ``coevo final RUN --controller sde --iterations 30 --episodes 8 --finetunes 4 --seed S
--set sim.threads=1 --set train.learn_threads=1`` for each sweep (RUN, S its seed), the same with ``--body mean``, and
for ``sde`` (the start body, S = 0, 1, 2). Writes ``final_bodies.csv`` and ``differences.csv`` next to this file and
prints them.
"""

import sys
from pathlib import Path

import coevo.results
from coevo.analysis.comparison import differences, final_bodies

finals = coevo.results.load(sys.argv[1], "finals")
here = Path(__file__).parent
for name, table in (("final_bodies", final_bodies(finals)), ("differences", differences(finals))):
    table.to_csv(here / f"{name}.csv", index=False)
    print(table.round(3).to_string(index=False))
