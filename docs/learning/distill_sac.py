r"""SAC's walking policy distilled into a coevo controller, a checkpoint for ``coevo eval``, ``render``, ``train.init``.

``sac_reference.py``'s SAC walks at 4 M env steps on the fixed body; coevo's PPO does not. This script asks what a
coevo controller that walks does next, e.g. under PPO's fine-tuning in the sweep's inner loop, by copying SAC's
policy into coevo's own checkpoint format (DAgger, Ross et al. 2011):

1. The student is coevo's actor for ``--base``'s config (``train.network.distribution: sigmoid``, relu, 256 × 256:
   the same excitation mapping and layers as SAC's actor). It starts from SAC's weights and observation statistics;
   its inputs for the design group (constant on one body) get zero weights (``start_student``).
2. Each round, 16 envs run the student, a quarter each with pre-activation noise of std 0, 0.05, 0.1 and 0.2 so that
   their states spread; SAC's deterministic action labels every state visited; the student is fitted to all labels
   so far (mean squared error in the pre-activation, which is SAC's action in [-1, 1]).
3. The round whose student's noisy episodes last longest (then whose deterministic one earns most) is kept, and
   the critic is fitted to the discounted returns (``train.ppo.gamma``) of its episodes, so that PPO starting from
   this checkpoint starts with a value function of this policy.

The checkpoint is ``--base``'s (made by ``coevo train`` with the same config, one iteration) with the distilled
actor, the fitted critic and a fresh optimiser state; it evaluates every round with ``coevo eval``'s evaluation.

    coevo train --config ppo+fixed --set train.network.distribution=sigmoid --set train.network.activation=relu \\
        --set train.iterations=1 --set sim.num_envs=16 --set train.network.init_noise_std=0.1 --out results/distill/base
    python docs/learning/distill_sac.py --sac results/sac/fixed-s0 --base results/distill/base/model_0.pt \\
        --out results/distill/fixed-s0
"""

from __future__ import annotations

import argparse
import copy
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np
import torch
from rsl_rl.models import MLPModel
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecNormalize
from tensordict import TensorDict

from coevo.rl import checkpoint
from coevo.rl.evaluate import build_models, evaluate, load_controller
from coevo.rl.exploration import SigmoidGaussianDistribution
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

NOISE = (0.0, 0.05, 0.1, 0.2)  # pre-activation noise std per quarter of the envs


def teacher(sac: Path) -> tuple[SAC, VecNormalize]:
    """SAC's model and its observation normaliser (frozen) from a ``sac_reference.py`` run folder."""
    model = SAC.load(sac / "model.zip", device="cpu")
    with open(sac / "vecnormalize.pkl", "rb") as f:  # VecNormalize.load wants an env: the statistics suffice
        norm = pickle.load(f)
    norm.training = False
    return model, norm


def labels(model: SAC, norm: VecNormalize, obs: np.ndarray) -> np.ndarray:
    """SAC's deterministic actions in [-1, 1] (the student's pre-activations) at policy observations ``obs``."""
    action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    return action.astype(np.float32)


def start_student(actor: MLPModel, model: SAC, norm: VecNormalize) -> None:
    """Copy SAC's actor into coevo's: its weights, and its observation statistics as rsl-rl's normaliser holds them.

    SAC divides an observation's deviation by sqrt(var + 1e-8), rsl-rl's normaliser by sqrt(var) + 1e-2, and that
    normaliser goes on updating its statistics as PPO runs; so it takes SAC's mean and variance as they are, and
    each input's first-layer weights are rescaled by the ratio of the two divisors: the same function of the
    observation (but for VecNormalize's clip at ±10 standard deviations). The design group enters with zero
    weights and keeps the statistics of the bodies ``--base``'s run met (one body's for ``fixed``).
    """
    sac = model.policy.actor.state_dict()
    sd = actor.state_dict()
    p = len(norm.obs_rms.mean)
    var = torch.as_tensor(norm.obs_rms.var, dtype=torch.float32)
    scale = (var.sqrt() + 1e-2) / (var + 1e-8).sqrt()
    w0 = torch.zeros_like(sd["mlp.0.weight"])
    w0[:, :p] = sac["latent_pi.0.weight"] * scale
    sd["mlp.0.weight"], sd["mlp.0.bias"] = w0, sac["latent_pi.0.bias"]
    sd["mlp.2.weight"], sd["mlp.2.bias"] = sac["latent_pi.2.weight"], sac["latent_pi.2.bias"]
    sd["mlp.4.weight"], sd["mlp.4.bias"] = sac["mu.weight"], sac["mu.bias"]
    mean, full_var = sd["obs_normalizer._mean"].clone(), sd["obs_normalizer._var"].clone()
    mean[0, :p] = torch.as_tensor(norm.obs_rms.mean, dtype=torch.float32)
    full_var[0, :p] = var
    sd["obs_normalizer._mean"], sd["obs_normalizer._var"], sd["obs_normalizer._std"] = mean, full_var, full_var.sqrt()
    sd["obs_normalizer.count"] = torch.tensor(int(norm.obs_rms.count), dtype=sd["obs_normalizer.count"].dtype)
    actor.load_state_dict(sd)


def rollout(
    actor: MLPModel, model: SAC, norm: VecNormalize, env: MyoLegVecEnv, gamma: float, rng: torch.Generator
) -> tuple[torch.Tensor, ...]:
    """One episode per env (to its first end) of the noisy student; states, labels and discounted returns."""
    env.reseed(int(torch.randint(0, 2**31, (1,), generator=rng)))
    obs = env.reset()
    noise = torch.as_tensor(np.repeat(NOISE, env.num_envs // len(NOISE)), dtype=torch.float32)[:, None]
    done = np.zeros(env.num_envs, bool)
    states, design, targets, rewards, alive = [], [], [], [], []
    for _ in range(env.max_episode_length):
        with torch.no_grad():
            u = actor.mlp(actor.get_latent(obs))
        states.append(obs["policy"].clone())
        design.append(obs["design"].clone())
        targets.append(torch.as_tensor(labels(model, norm, obs["policy"].numpy())))
        alive.append(torch.as_tensor(~done))
        u = u + noise * torch.randn(u.shape, generator=rng)
        obs, r, d, _ = env.step(SigmoidGaussianDistribution.squash(u))
        rewards.append(r.clone())
        done |= d.numpy()
        if done.all():
            break
    alive_t = torch.stack(alive)
    rew = torch.stack(rewards) * alive_t
    ret = torch.zeros_like(rew)
    acc = torch.zeros(env.num_envs)
    for t in range(len(rewards) - 1, -1, -1):
        acc = rew[t] + gamma * acc * alive_t[t]
        ret[t] = acc
    m = alive_t.reshape(-1)
    flat = lambda xs: torch.stack(xs).reshape(-1, xs[0].shape[-1])[m]  # noqa: E731
    lengths = alive_t.sum(0).float()
    return flat(states), flat(design), flat(targets), ret.reshape(-1)[m], lengths


def fit(net: MLPModel, inputs: TensorDict, target: torch.Tensor, epochs: int, lr: float, rng: torch.Generator) -> float:
    """Mean-squared-error fit of ``net``'s MLP output (on its normalised latent) to ``target``; the last loss."""
    params = [p for n, p in net.named_parameters() if n.startswith("mlp.")]
    opt = torch.optim.Adam(params, lr=lr)
    n = target.shape[0]
    loss = torch.tensor(float("nan"))
    for _ in range(epochs):
        for idx in torch.randperm(n, generator=rng).split(512):
            out = net.mlp(net.get_latent(inputs[idx]))
            loss = torch.nn.functional.mse_loss(out.squeeze(-1), target[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.detach())


def main() -> None:
    """Distil, save, evaluate."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--sac", type=Path, required=True, help="a sac_reference.py run folder (model.zip, vecnormalize.pkl)"
    )
    p.add_argument("--base", type=Path, required=True, help="a coevo train checkpoint of the student's config")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    rng = torch.Generator().manual_seed(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    model, norm = teacher(args.sac)
    ctl = load_controller(args.base)
    actor = ctl.actor
    _, critic = build_models(ctl.cfg)
    data = checkpoint.read(args.base)
    critic.load_state_dict(data["critic_state_dict"])
    env = MyoLegVecEnv("walk", SimConfig(num_envs=16, threads=1, seed=args.seed), ctl.cfg.task)
    start_student(actor, model, norm)
    critic.obs_normalizer.load_state_dict(actor.obs_normalizer.state_dict())
    body = np.ones((env.num_actions, 3))
    gamma = ctl.cfg.train.ppo.gamma
    pool: list[tuple[torch.Tensor, ...]] = []
    rows = []
    best: tuple[tuple[float, float], int, dict, tuple[torch.Tensor, ...]] | None = None
    path = args.out / "model_0.pt"
    for k in range(args.rounds + 1):
        t0 = time.perf_counter()
        actor.eval()
        result = evaluate(ctl, body, "walk", 8)
        s, d, y, ret, lengths = rollout(actor, model, norm, env, gamma, rng)
        row = {"round": k, "eval_return": round(result["return_mean"], 1), "eval_length": result["length_mean"],
               "rollout_length": [int(x) for x in lengths]}  # fmt: skip
        # A walking policy is a knife's edge (one round's fit may fall where the one before walked): the round kept
        # is the one whose noisy episodes last longest, then whose deterministic one earns most.
        score = (float(lengths.mean()), result["return_mean"])
        if best is None or score > best[0]:
            best = (score, k, copy.deepcopy(actor.state_dict()), (s, d, ret))
        if k < args.rounds:
            pool.append((s, d, y))
            S, D, Y = (torch.cat([x[i] for x in pool]) for i in range(3))
            actor.train()
            loss = fit(actor, TensorDict({"policy": S, "design": D}, batch_size=[len(Y)]), Y, args.epochs, args.lr, rng)
            row.update(samples=len(Y), loss=loss)
        row["s"] = round(time.perf_counter() - t0, 1)
        rows.append(row)
        print(f"[distill] {json.dumps(row)}", file=sys.stderr, flush=True)
    actor.load_state_dict(best[2])
    s, d, ret = best[3]  # the kept student's own episodes teach the critic
    critic.train()
    vloss = fit(critic, TensorDict({"policy": s, "design": d}, batch_size=[len(ret)]), ret, 20, 1e-3, rng)
    out = copy.deepcopy(data)
    out["actor_state_dict"] = actor.state_dict()
    out["critic_state_dict"] = critic.state_dict()
    out["optimizer_state_dict"] = {"state": {}, "param_groups": data["optimizer_state_dict"]["param_groups"]}
    out["infos"] = {
        "distilled_from": f"SB3 SAC at {model.num_timesteps:,} env steps",
        "rounds": rows,
        "kept_round": best[1],
        "critic_loss": vloss,
    }
    torch.save(out, path)
    (args.out / "config.yaml").write_text((args.base.parent / "config.yaml").read_text())
    (args.out / "distill.json").write_text(
        json.dumps({"rounds": rows, "kept_round": best[1], "critic_loss": vloss}, indent=1)
    )
    print(f"[distill] {path}: round {best[1]} kept, critic loss {vloss:.1f}", file=sys.stderr)


if __name__ == "__main__":
    main()
