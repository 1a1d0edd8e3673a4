"""Four candidates of the seed-1 walk sweep from random starts, fine-tuned and scored under this process's kernels.

Run it once per kernel setting and compare the printed figures (README, "Where a sweep repeats"):
    python docs/report/sweep-repeat/kernels.py default
    OPENBLAS_CORETYPE=Sandybridge python docs/report/sweep-repeat/kernels.py openblas-sandybridge
    MKL_CBWR=COMPATIBLE python docs/report/sweep-repeat/kernels.py mkl-compatible
Each line: the variant, then per candidate (return before, fitness after the sweep's fine-tuning), as JSON.
"""

import json
import sys

import numpy as np

from coevo.config import to_dict
from coevo.experiment import load
from coevo.rl.basis import ensure_basis
from coevo.rl.train import design_space, host_platform
from coevo.search.driver import _start_z, controller_weights, fitness_seeds
from coevo.search.worker import CandidateWorker

overrides = ["sim.threads=1", "train.learn_threads=1", "sweep.controller=sde", "terrain=walk", "sweep.seed=1"]
cfg, weights, path = controller_weights(load("random_starts", overrides), "sde")
ensure_basis(cfg)
space = design_space(cfg)
z0 = _start_z(cfg, space, path)  # CMA-ES's start: the shipped controller's design policy mean
rng = np.random.default_rng(0)
worker = CandidateWorker(to_dict(cfg), 0, space)
rows = []
for i in range(4):  # bodies around the start, as CMA-ES's first generation spreads them (sigma0 0.3)
    r = worker.evaluate_candidate(
        weights, z0 + 0.3 * rng.standard_normal(space.dim), fitness_seeds(1, 0, "fixed"), 1000 + i
    )
    rows.append([r["return_before"], r["fitness"]])
worker.close()
print(
    json.dumps({"variant": sys.argv[1] if len(sys.argv) > 1 else "default", "platform": host_platform(), "rows": rows})
)
