"""How much a walk fitness moves when the body or the weights move a little (README: The sweep's inner loop).

    python docs/inner_loop/sensitivity.py CONTROLLER DESIGN.json... [--random-start] [--episodes 8]

For each design: the controller's deterministic return on it, then on 8 bodies z + eps * N(0, 1) for eps in 1e-3
and 1e-2 (mean and sd), and with --weights the same for the actor's weights scaled by 1 + eps * N(0, 1).
"""

import argparse
import copy
import json

import numpy as np
import torch

from coevo.rl.evaluate import evaluate, load_controller


def main() -> None:
    """Print the table."""
    p = argparse.ArgumentParser()
    p.add_argument("controller")
    p.add_argument("designs", nargs="+")
    p.add_argument("--random-start", action="store_true")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--weights", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    ctl = load_controller(args.controller)
    if args.random_start:
        ctl = ctl.with_random_start()

    def ret(z: np.ndarray) -> float:
        return evaluate(ctl, ctl.space.decode(z).triads, "walk", episodes=args.episodes)["return_mean"]

    print("design  return  " + "  ".join(f"body eps {e:g}: mean sd" for e in (1e-3, 1e-2)))
    for path in args.designs:
        z = np.asarray(json.load(open(path))["z"], float)
        row = [path, f"{ret(z):.0f}"]
        for eps in (1e-3, 1e-2):
            rng = np.random.default_rng(0)
            rs = [ret(z + eps * rng.standard_normal(z.shape)) for _ in range(8)]
            row.append(f"{np.mean(rs):.0f} {np.std(rs):.0f}")
        if args.weights:
            orig = copy.deepcopy(ctl.actor.state_dict())
            for eps in (1e-3, 1e-2):
                rs = []
                for k in range(8):
                    g = torch.Generator().manual_seed(k)
                    ctl.actor.load_state_dict({n: v * (1 + eps * torch.randn(v.shape, generator=g))
                                               if v.is_floating_point() and n.startswith("mlp") else v
                                               for n, v in orig.items()})  # fmt: skip
                    rs.append(ret(z))
                ctl.actor.load_state_dict(orig)
                row.append(f"weights {eps:g}: {np.mean(rs):.0f} {np.std(rs):.0f}")
        print("  ".join(row), flush=True)


if __name__ == "__main__":
    main()
