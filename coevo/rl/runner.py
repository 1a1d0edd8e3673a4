"""rsl-rl's stock ``OnPolicyRunner`` and training loop, with coevo's logger, atomic saves and safe loads.

Nothing of rsl-rl is forked or patched: the runner's ``learn`` loop runs as shipped, the algorithm comes in by
``class_name`` (:class:`coevo.rl.algorithm.DesignPPO`), and this subclass only changes where things go: the
logger writes rsl-rl's TensorBoard scalars but, instead of rsl-rl's banner, hands each iteration to a callback
(the training table and one progress line); ``save`` writes to a dot-named temporary file and renames it, so a
crash never leaves a half-written checkpoint under a checkpoint's name; loading is ``weights_only``.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
from rsl_rl.env import VecEnv  # noqa: E402
from rsl_rl.runners import OnPolicyRunner  # noqa: E402
from rsl_rl.utils.logger import Logger  # noqa: E402

from coevo.location import replace_atomically  # noqa: E402
from coevo.rl.algorithm import DesignPPO  # noqa: E402


@dataclass
class Iteration:
    """What one training iteration produced (handed to the runner's callback)."""

    it: int
    total_it: int
    collect_s: float
    learn_s: float
    losses: dict[str, float]
    learning_rate: float
    action_std: float
    episodes: dict[str, torch.Tensor]
    """Per finished episode: ``return``, ``length``, ``fell`` and every reward term (empty when none finished)."""
    diverged: int


class TrainingLogger(Logger):
    """rsl-rl's logger (TensorBoard scalars, episode buffers) with the console banner replaced by a callback."""

    def __init__(self, *args: object, on_iteration: Callable[[Iteration], None], **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.on_iteration = on_iteration

    def _store_code_state(self) -> list[str]:
        return []  # rsl-rl is an installed wheel, not a repository; rows carry coevo's own version

    def log(  # noqa: D417  (rsl-rl's signature)
        self,
        it: int,
        start_it: int,
        total_it: int,
        collect_time: float,
        learn_time: float,
        loss_dict: dict,
        learning_rate: float,
        action_std: torch.Tensor,
        rnd_weight: float | None,
        **kwargs: object,
    ) -> None:
        """Write rsl-rl's scalars (its banner silenced), then report the iteration."""
        episodes: dict[str, list[torch.Tensor]] = {}
        diverged = 0
        for extra in self.ep_extras:
            diverged += int(extra.get("Sim/diverged", 0))
            for key, value in extra.items():
                if key.startswith("Episode/"):
                    episodes.setdefault(key.removeprefix("Episode/"), []).append(torch.as_tensor(value).reshape(-1))
        with contextlib.redirect_stdout(io.StringIO()):
            super().log(it, start_it, total_it, collect_time, learn_time, loss_dict, learning_rate, action_std,
                        rnd_weight, **kwargs)  # fmt: skip
        self.on_iteration(
            Iteration(
                it,
                total_it,
                collect_time,
                learn_time,
                dict(loss_dict),
                float(learning_rate),
                float(action_std.detach().mean()),
                {k: torch.cat(v) for k, v in episodes.items()},
                diverged,
            )  # fmt: skip
        )


class Runner(OnPolicyRunner):
    """The stock runner; see the module docstring for the three things it changes."""

    alg: DesignPPO

    def __init__(
        self,
        env: VecEnv,
        cfg: dict,
        log_dir: str | Path | None,
        on_iteration: Callable[[Iteration], None],
        on_save: Callable[[], None] | None = None,
    ) -> None:
        """``log_dir`` None: no TensorBoard, no checkpoints, no callback (a sweep worker's fine-tuning).

        ``on_save`` is called after each checkpoint is complete (a run on object storage uploads then).
        """
        self.on_save = on_save
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the whole model at construction
            super().__init__(env, cfg, log_dir=None if log_dir is None else str(log_dir), device="cpu")
        old = self.logger
        self.logger = TrainingLogger(
            log_dir=old.log_dir, cfg=old.cfg, env_cfg=old.env_cfg, num_envs=old.num_envs, is_distributed=False,
            gpu_world_size=1, gpu_global_rank=0, device=old.device, on_iteration=on_iteration,
        )  # fmt: skip

    def save(self, path: str, infos: dict | None = None) -> None:
        """rsl-rl's save into a dot-named temporary file, renamed over ``path`` when complete."""
        replace_atomically(path, lambda tmp: super(Runner, self).save(str(tmp), infos))
        # An off-policy learner's buffer, beside its newest checkpoint. Asked, not assumed: the runner also hosts
        # rsl-rl's own PPO (coevo bench train's naive baseline), which keeps no buffer.
        if hasattr(self.alg, "save_replay"):
            self.alg.save_replay(Path(path).parent, self.current_learning_iteration)
        if self.on_save is not None:
            self.on_save()

    def load(
        self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
    ) -> dict:
        """Load a coevo checkpoint safely (``weights_only``); the next iteration follows the saved one."""
        from coevo.rl.checkpoint import read

        data = read(path)
        self.restore(data)
        return data.get("infos") or {}

    def restore(self, data: dict) -> str | None:
        """Continue from a checkpoint already read: models, optimisers, design policy, counters, RNG states.

        An off-policy learner also refills its replay buffer from beside the checkpoint; what happened is returned.
        """
        self.alg.load(data, None, True)
        self.current_learning_iteration = int(data["iter"]) + 1
        if hasattr(self.alg, "restore_replay"):
            return self.alg.restore_replay(Path(data["path"]).parent, int(data["iter"]))
        return None
