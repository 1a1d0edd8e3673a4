"""How noisy a sweep's fitness is beside how much its candidates differ (README: The sweep's inner loop).

    python docs/inner_loop/eval_noise.py CONTROLLER [--terrain walk] [--seeds 12] [--episodes 16] [--bodies 16]
                                         [--json OUT.json | --read OUT.json]

Over seeds: the controller on its own design, sampled (`sweep.eval_policy: sampled`), `--seeds` evaluations of
`--episodes` episodes (seeds 1000 apart); for E = 1, 2, 4, ... the sd over seeds of the mean of each evaluation's
first E episodes — what one body's fitness does from generation to generation with a frozen controller.

Within a generation: `--bodies` bodies drawn as a sweep's first generation draws them (the controller's design plus
the default step sigma0 times N(0, I)), each scored by `--episodes` sampled episodes from one seed, as a
generation's candidates share theirs, and by the deterministic episode. For each E the noise that can reorder them
is the sd over bodies of the difference of two disjoint E-episode means over sqrt 2 (the part of the noise every
body meets alike, which cannot reorder them, cancels); the spread is the sd of their E-episode means. Spearman
rank correlations say how well each fitness ranks the bodies as a fresh 8 episodes do.

`--read` prints the tables again from a stored `--json`, without evaluating.
"""

import argparse
import json

import numpy as np
from scipy.stats import spearmanr


def collect(controller: str, terrain: str, seeds: int, episodes: int, bodies: int) -> dict:
    """Run the evaluations: every episode's return and length, on the controller's design and on the bodies."""
    import torch

    from coevo.rl.evaluate import evaluate, load_controller

    torch.set_num_threads(1)
    ctl = load_controller(controller)
    z0 = ctl.default_z()
    step = ctl.space.latent_step(ctl.cfg.sweep.sigma0)

    def run(z: np.ndarray, seed: int, policy: str, n: int) -> list[dict]:
        return evaluate(ctl, ctl.space.decode(z).triads, terrain, n, seed, policy=policy)["per_episode"]

    own = [run(z0, 1000 * s, "sampled", episodes) for s in range(seeds)]
    rng = np.random.default_rng(0)
    zs = [z0 + step * rng.standard_normal(z0.shape) for _ in range(bodies)]
    det = [run(z, 0, "mean", 1)[0]["return"] for z in zs]
    body = [[e["return"] for e in run(z, 0, "sampled", episodes)] for z in zs]
    return {"controller": controller, "terrain": terrain, "max_steps": ctl.cfg.task.max_episode_steps,
            "own": [[e["return"] for e in r] for r in own], "own_lengths": [[e["length"] for e in r] for r in own],
            "bodies": body, "deterministic": det, "z": [z.tolist() for z in zs], "step": float(step)}  # fmt: skip


def report(d: dict) -> None:
    """Print the two tables of the module's docstring from `collect`'s figures."""
    own, steps, body = np.array(d["own"]), np.array(d["own_lengths"]), np.array(d["bodies"])
    det = np.array(d["deterministic"])
    seeds, n = own.shape
    sizes = [e for e in (1, 2, 4, 8, 16, 32) if e <= n]
    print(f"{d['controller']} on its design ({d['terrain']}), sampled, {seeds} seeds x {n} episodes: "
          f"mean {own.mean():.1f}, sd per episode {own.std(ddof=1):.1f}, "
          f"{(steps == d['max_steps']).mean():.0%} time out")  # fmt: skip
    print("episodes E | sd of the E-episode mean over seeds | env steps per evaluation")
    for e in sizes:
        print(f"{e} | {own[:, :e].mean(axis=1).std(ddof=1):.1f} | {steps[:, :e].sum(axis=1).mean():.0f}")

    print(f"\n{len(body)} bodies of a first generation (step {d['step']:.3f}), {n} sampled episodes each, seed 0: "
          f"mean {body.mean():.1f}, sd per episode within a body {body.std(axis=1, ddof=1).mean():.1f}")  # fmt: skip
    print("episodes E | noise that reorders them | spread of their E-episode means | Spearman against episodes 9-16")
    later = body[:, 8:16].mean(axis=1) if n >= 16 else None
    for e in sizes:
        if 2 * e > n:
            break
        first, second = body[:, :e].mean(axis=1), body[:, e : 2 * e].mean(axis=1)
        rho = f"{spearmanr(first, later)[0]:.2f}" if later is not None and e <= 8 else "-"
        print(f"{e} | {np.std(first - second, ddof=1) / np.sqrt(2):.1f} | {first.std(ddof=1):.1f} | {rho}")
    rho = f"{spearmanr(det, later)[0]:.2f}" if later is not None else "-"
    print(f"deterministic | 0 | {det.std(ddof=1):.1f} (mean {det.mean():.1f}) | {rho}")


def main() -> None:
    """Evaluate (or ``--read`` a stored run) and print the tables; ``--json`` keeps every episode's return."""
    p = argparse.ArgumentParser()
    p.add_argument("controller", nargs="?")
    p.add_argument("--terrain", default="walk")
    p.add_argument("--seeds", type=int, default=12)
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--bodies", type=int, default=16)
    p.add_argument("--json")
    p.add_argument("--read")
    args = p.parse_args()
    if args.read:
        with open(args.read) as f:
            d = json.load(f)
    elif args.controller:
        d = collect(args.controller, args.terrain, args.seeds, args.episodes, args.bodies)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(d, f)
    else:
        p.error("give a CONTROLLER to evaluate, or --read a stored run")
    report(d)


if __name__ == "__main__":
    main()
