"""A reference learner beside coevo's PPO: Stable-Baselines3's SAC on coevo's walk env (the fixed body).

The public anchors on ``myoLegWalk-v0`` (DESIGN.md, Learning anchors) were made with SAC; a user reproducing
DynSyn's end-to-end SAC baseline (SB3 SAC, 16 envs, VecNormalize) reported ~1e4 at 3 M env steps where coevo's PPO
reaches ~1.8 k. This script asks whether the learner is what limits coevo: SB3's SAC with its default settings on
the same env (MyoSuite's task, reward and termination, bit-identical to MyoSuite's own), the same env-step budget.

How SAC's actions become excitations matters: SB3 squashes them into [-1, 1]. The anchors' MyoSuite (1.x–2.x) then
applied its muscle sigmoid, excitation = 1 / (1 + exp(−5 (a − 0.5))), so SAC's first actions (a ≈ 0) excite every
muscle at ~0.08; rescaled linearly onto [0, 1] (``--actions linear``) they start every muscle at 0.5, a
co-contracted body. ``--actions sigmoid`` (the default) does what the anchors' env did, on the policy's side: the
env and the task are MyoSuite 3's, unchanged (coevo's PPO has the same mapping as ``train.network.distribution:
sigmoid``).

Not part of coevo (SB3 is not a dependency):

    pip install --no-deps stable-baselines3==2.9.2
    python docs/learning/sac_reference.py --out results/sac/s0 --env-steps 500000 --seed 0

It writes ``episodes.csv`` (every finished episode: env steps so far, return, length, fell), ``progress.csv`` (one
row per ~10 k env steps: R over the last 150 k, length, SAC's entropy coefficient, env steps/s), ``model.zip`` and
``vecnormalize.pkl`` at each checkpoint (every 100 k env steps; ``--save-replay`` adds the replay buffer, which
at SB3's default of 1e6 transitions is ~3 GB), and at the end ``eval.json``: ``coevo eval``'s evaluation of the
deterministic policy (``coevo.rl.evaluate.evaluate``, 8 episodes from MyoSuite's ``init`` start, walk's one reset,
with gait metrics; ``--eval-policy sampled``: actions drawn as SAC explores, torch seeded ``--seed``, into
``eval-sampled.json``; ``--in-myosuite``: the same episodes in MyoSuite 3's own gym env, one after another, into
``eval-myosuite.json``; ``--resume --env-steps 0`` evaluates a checkpoint without training). ``--resume`` continues
from the checkpoint (with its replay buffer where one was saved, else an empty one); SIGTERM stops a run at its next
step with a checkpoint that includes the replay buffer.

``--env myosuite`` runs the same learner on MyoSuite's own ``myoLegWalk-v0``, as issue 296 did (``gym.make``, SB3's
``Monitor`` and a ``DummyVecEnv`` of 16; MyoSuite 2.x applies its muscle sigmoid itself, so ``--actions`` does not
apply). MyoSuite 2.8 pins MuJoCo 3.1.2 and gymnasium 0.29.1, so it goes in an environment of its own, where coevo is
not imported:

    python3 -m venv myo28 && myo28/bin/pip install myosuite==2.8.0 stable-baselines3==2.9.2
    myo28/bin/python docs/learning/sac_reference.py --env myosuite --out results/sac/myosuite28-s0 --env-steps 3000000

Time-outs (1000 steps) are stored as terminal transitions: the env resets finished episodes inside ``step`` and
does not hand back the final observation, so a time-out is not bootstrapped. That errs low on episodes that reach
the time-out, which none does early on. (MyoSuite's env in SB3's ``DummyVecEnv`` does bootstrap them.)
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

# coevo is imported where its env is made: ``--env myosuite`` runs beside MyoSuite 2.8, whose MuJoCo (3.1.2) is
# not coevo's.


def excitation(actions: np.ndarray, mapping: str) -> np.ndarray:
    """The muscle excitations of SAC's actions: MyoSuite 1.x–2.x's muscle sigmoid on [-1, 1], or as they are."""
    if mapping == "sigmoid":
        return 1.0 / (1.0 + np.exp(-5.0 * (actions - 0.5)))
    return actions


class CoevoWalk(VecEnv):
    """coevo's batched MyoLeg env (one body for all envs) behind SB3's VecEnv contract."""

    def __init__(self, num_envs: int, seed: int, threads: int, actions: str, terrain: str = "walk") -> None:
        from coevo.sim.batch import SimConfig
        from coevo.sim.task import TaskConfig
        from coevo.sim.vecenv import MyoLegVecEnv

        self.env = MyoLegVecEnv(terrain, SimConfig(num_envs=num_envs, threads=threads, seed=seed), TaskConfig())
        obs_dim = self.env.get_observations()["policy"].shape[1]
        self.actions = actions
        low = -1.0 if actions == "sigmoid" else 0.0
        super().__init__(
            num_envs,
            spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
            spaces.Box(low, 1.0, (self.env.num_actions,), np.float32),
        )
        self._actions = None

    def reset(self) -> np.ndarray:
        """Reset every env; the policy observations."""
        return self.env.reset()["policy"].numpy().copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Take SAC's actions for the next step."""
        self._actions = excitation(actions, self.actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """One control step of every env; finished episodes are reset inside and reported in their info."""
        obs, reward, dones, extras = self.env.step(torch.as_tensor(self._actions))
        dones = dones.numpy().copy()
        infos = [{} for _ in range(self.num_envs)]
        log = extras["log"]
        for j, i in enumerate(np.flatnonzero(dones)):
            infos[i]["episode"] = {
                "r": float(log["Episode/return"][j]),
                "l": int(log["Episode/length"][j]),
                "fell": bool(log["Episode/fell"][j]),
            }
        return obs["policy"].numpy().copy(), reward.numpy().astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the simulations."""
        self.env.close()

    def get_attr(self, attr_name: str, indices: object = None) -> list:
        """SB3's attribute access, one batch for all envs."""
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name: str, value: object, indices: object = None) -> None:
        """SB3's attribute access, one batch for all envs."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: object, indices: object = None, **kwargs: object) -> list:
        """SB3's method call, one batch for all envs."""
        return [getattr(self, method_name)(*args, **kwargs)] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type, indices: object = None) -> list[bool]:
        """No env is wrapped."""
        return [False] * self.num_envs

    def seed(self, seed: int | None = None) -> list[None]:
        """Seeds are coevo's (``SimConfig.seed``): nothing to do."""
        return [None] * self.num_envs


def myosuite_walk(num_envs: int) -> VecEnv:
    """Issue 296's env: MyoSuite's own ``myoLegWalk-v0`` (MyoSuite 2.x: its muscle sigmoid is inside), Monitored."""
    from myosuite.utils import gym
    from stable_baselines3.common.monitor import Monitor

    return DummyVecEnv([lambda: Monitor(gym.make("myoLegWalk-v0")) for _ in range(num_envs)])


class Record(BaseCallback):
    """Episodes to episodes.csv, a progress row every ``every`` env steps, a checkpoint every ``save_every``."""

    def __init__(self, out: Path, every: int, save_every: int, total: int, replay: bool) -> None:
        super().__init__()
        self.replay = replay
        self.out, self.every, self.save_every, self.total = out, every, save_every, total
        self.episodes: list[tuple[int, float, int, bool]] = []
        self._next_row = self._next_save = 0
        self._t0 = time.perf_counter()
        self._steps0 = 0
        self.stopped = False
        signal.signal(signal.SIGTERM, self._stop)

    def _stop(self, signum: int, frame: object) -> None:
        self.stopped = True

    def _on_training_start(self) -> None:
        path = self.out / "episodes.csv"
        if path.exists():  # resumed: keep the episodes before the checkpoint only
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["env_steps"]) <= self.num_timesteps]
            self.episodes = [(int(r["env_steps"]), float(r["return"]), int(r["length"]), r["fell"] == "1")
                             for r in rows]  # fmt: skip
        progress = self.out / "progress.csv"
        if progress.exists():  # resumed: rows past the checkpoint are redone, so none is written twice
            lines = progress.read_text().splitlines(keepends=True)
            keep = [lines[0]] + [x for x in lines[1:] if int(x.split(",")[0]) <= self.num_timesteps]
            progress.write_text("".join(keep))
        self._steps0 = self.num_timesteps
        self._next_row = self.num_timesteps + self.every
        self._next_save = self.num_timesteps + self.save_every
        self._write_episodes()

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is not None:  # MyoSuite's Monitor: an episode that did not time out fell
                fell = ep.get("fell", not info.get("TimeLimit.truncated", False))
                self.episodes.append((self.num_timesteps, ep["r"], ep["l"], fell))
        if self.num_timesteps >= self._next_row:
            self._next_row += self.every
            self._progress()
        if self.num_timesteps >= self._next_save:
            self._next_save += self.save_every
            self.save()
        if self.stopped:  # SIGTERM: a checkpoint with the replay buffer, so --resume continues the same run
            self.replay = True
            self.save()
            print(f"[sac] stopped at {self.num_timesteps:,} env steps: continue with --resume", file=sys.stderr)
            return False
        return True

    def _window(self, width: int = 150_000) -> tuple[float, float, int]:
        recent = [(r, n) for s, r, n, _ in self.episodes if s > self.num_timesteps - width]
        if not recent:
            return float("nan"), float("nan"), 0
        return float(np.mean([r for r, _ in recent])), float(np.mean([n for _, n in recent])), len(recent)

    def _progress(self) -> None:
        ret, length, n = self._window()
        rate = (self.num_timesteps - self._steps0) / (time.perf_counter() - self._t0)
        ent = float(torch.exp(self.model.log_ent_coef.detach()).item()) if self.model.log_ent_coef is not None else 0
        row = {"env_steps": self.num_timesteps, "R_150k": round(ret, 1), "length": round(length, 1),
               "episodes": n, "ent_coef": round(ent, 5), "steps_per_s": round(rate, 1)}  # fmt: skip
        path = self.out / "progress.csv"
        new = not path.exists()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row), lineterminator="\n")  # as the trim on resume rewrites them
            if new:
                w.writeheader()
            w.writerow(row)
        eta = (self.total - self.num_timesteps) / max(rate, 1e-9)
        print(f"[sac] env steps {self.num_timesteps:,}/{self.total:,}  R(150k) {ret:8.1f}  length {length:6.1f}  "
              f"ent {ent:.4f}  {rate:,.0f}/s  ETA {eta / 60:.1f} min", file=sys.stderr, flush=True)  # fmt: skip

    def _write_episodes(self) -> None:
        tmp = self.out / ".episodes.csv"
        with tmp.open("w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["env_steps", "return", "length", "fell"])
            w.writerows([(s, f"{r:.4f}", n, int(fell)) for s, r, n, fell in self.episodes])
        os.replace(tmp, self.out / "episodes.csv")

    def save(self) -> None:
        """A checkpoint: the model, the observation normaliser, the episodes (and the replay buffer if asked)."""
        self.model.save(self.out / "model.zip")
        self.model.get_vec_normalize_env().save(str(self.out / "vecnormalize.pkl"))
        if self.replay:
            self.model.save_replay_buffer(self.out / "replay.pkl")
        self._write_episodes()


def evaluate_myosuite(model: SAC, norm: VecNormalize, episodes: int, sampled: bool = False) -> dict:
    """The policy (its mean, or ``sampled``) in MyoSuite's own ``myoLegWalk-v0``, ``episodes`` one after another."""
    from myosuite.utils import gym

    env = gym.make("myoLegWalk-v0")
    ret, length, fell = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=i)
        total, n, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(norm.normalize_obs(obs[None]), deterministic=not sampled)
            obs, r, terminated, truncated, _ = env.step(action[0])
            total, n, done = total + float(r), n + 1, terminated or truncated
        ret.append(total)
        length.append(n)
        fell.append(bool(terminated))
    env.close()
    return {"return": ret, "length": length, "fell": fell,
            "mean_return": float(np.mean(ret)), "mean_length": float(np.mean(length))}  # fmt: skip


class SacController:
    """SAC's policy behind coevo's controller contract (``cfg``, ``act``): coevo's evaluation and renderer run it."""

    def __init__(self, model: SAC, norm: VecNormalize, mapping: str) -> None:
        from coevo.experiment import ExperimentConfig

        self.cfg = ExperimentConfig()  # the default task on walk: the env the policy was trained on
        self.model, self.norm, self.mapping = model, norm, mapping

    def act(self, obs: dict, policy: str = "mean") -> torch.Tensor:
        """The excitations of the policy's mean (``mean``) or of actions drawn as SAC explores (``sampled``).

        SAC draws from torch's global generator, which coevo's evaluation seeds for a sampled policy.
        """
        if policy not in ("mean", "sampled"):
            raise ValueError(f"SAC's policy acts as its mean or sampled, not {policy!r}")
        action, _ = self.model.predict(self.norm.normalize_obs(obs["policy"].numpy()), deterministic=policy == "mean")
        return torch.as_tensor(excitation(action, self.mapping), dtype=torch.float32)


def main() -> None:
    """Train, checkpoint, evaluate."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--env-steps", type=int, default=500_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--threads", type=int, default=1, help="sim threads")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--gradient-steps", type=int, default=1, help="per vector step (of --envs env steps)")
    p.add_argument(
        "--actions",
        choices=["sigmoid", "linear"],
        default="sigmoid",
        help="sigmoid: SAC acts in [-1, 1] through MyoSuite 1.x-2.x's muscle sigmoid, as the anchors did; "
        "linear: SB3 rescales [-1, 1] onto the excitations' [0, 1]",
    )
    p.add_argument(
        "--env",
        choices=["coevo", "myosuite"],
        default="coevo",
        help="coevo: coevo's MyoLegVecEnv (MyoSuite 3's walk); myosuite: MyoSuite's own myoLegWalk-v0 in "
        "SB3's DummyVecEnv, as issue 296 ran it (MyoSuite 2.8, in an environment of its own)",
    )
    p.add_argument("--resume", action="store_true")
    p.add_argument("--save-replay", action="store_true", help="checkpoint the replay buffer too (GBs)")
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--frames", type=Path, help="also write 8 frames of the deterministic policy's first 10 s (JPEG; "
                   "needs MUJOCO_GL=egl or osmesa, as coevo render does)")  # fmt: skip
    p.add_argument("--in-myosuite", action="store_true", help="evaluate in MyoSuite 3's own gym env, one episode "
                   "after another, as coevo eval --in-myosuite does (eval-myosuite.json)")  # fmt: skip
    p.add_argument(
        "--eval-policy",
        choices=["mean", "sampled"],
        default="mean",
        help="mean: the deterministic policy (eval.json); sampled: actions drawn as in training, torch seeded "
        "--seed (eval-sampled.json)",
    )
    args = p.parse_args()
    if args.env == "myosuite" and args.actions != "sigmoid":
        p.error("--env myosuite applies MyoSuite's own action mapping (its muscle sigmoid): --actions does not apply")
    if args.in_myosuite and (args.env == "myosuite" or args.eval_policy == "sampled"):
        p.error("--in-myosuite runs coevo's env's policy in MyoSuite 3's own env, deterministically: not with "
                "--env myosuite or --eval-policy sampled")  # fmt: skip
    if args.env == "myosuite" and args.frames is not None:
        p.error("--frames draws coevo's env (through coevo's renderer): not with --env myosuite")
    torch.set_num_threads(args.torch_threads)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.env == "myosuite":
        env = myosuite_walk(args.envs)
    else:
        env = CoevoWalk(args.envs, args.seed, args.threads, args.actions)
    if args.resume:
        norm = VecNormalize.load(str(args.out / "vecnormalize.pkl"), env)
        model = SAC.load(args.out / "model.zip", env=norm, device="cpu")
        if (args.out / "replay.pkl").exists():
            model.load_replay_buffer(args.out / "replay.pkl")
    else:
        norm = VecNormalize(env, norm_obs=True, norm_reward=False)
        model = SAC("MlpPolicy", norm, seed=args.seed, device="cpu", gradient_steps=args.gradient_steps, verbose=0)
    (args.out / "args.json").write_text(json.dumps({k: str(v) for k, v in vars(args).items()}, indent=1))
    record = Record(args.out, every=10_000, save_every=100_000, total=args.env_steps, replay=args.save_replay)
    left = args.env_steps - model.num_timesteps
    if left > 0:
        model.learn(left, callback=record, reset_num_timesteps=not args.resume)
        if record.stopped:
            return
        record.save()
    norm.training = False
    sampled = args.eval_policy == "sampled"
    name = "eval" + ("-myosuite" if args.in_myosuite else "") + ("-sampled" if sampled else "") + ".json"
    body = np.ones((env.action_space.shape[0], 3))  # the fixed body: every muscle's triad at the model's own
    if args.env == "myosuite":
        torch.manual_seed(args.seed)
        result = evaluate_myosuite(model, norm, args.eval_episodes, sampled)
    else:  # coevo eval's evaluation, episodes from MyoSuite's init, with gait metrics
        from coevo.rl.evaluate import evaluate, evaluate_in_myosuite

        controller = SacController(model, norm, args.actions)
        if args.in_myosuite:
            result = evaluate_in_myosuite(controller, body, "walk", args.eval_episodes)
        else:
            result = evaluate(controller, body, "walk", args.eval_episodes, policy=args.eval_policy,
                              noise_seed=args.seed)  # fmt: skip
    result["env_steps"] = int(model.num_timesteps)
    result["policy"] = args.eval_policy
    (args.out / name).write_text(json.dumps(result, indent=1))
    if args.frames is not None:
        from coevo.rl.render import strip

        shown = strip(SacController(model, norm, args.actions), body, "walk", args.frames, 10.0)
        print(f"[sac] frames: {args.frames} ({shown['seconds']:.1f} s, {shown['end']})", file=sys.stderr)
    mean = result.get("return_mean", result.get("mean_return"))
    length = result.get("length_mean", result.get("mean_length"))
    print(f"[sac] eval ({name}): {mean:.1f}, {length:.0f} steps", file=sys.stderr)


if __name__ == "__main__":
    main()
