"""``coevo final``: the last step of a comparison of design searches, the same for every entrant.

An entrant is whatever found a body: a sweep (the highest fitness it saw, or with ``body="mean"`` CMA-ES's mean
after its last generation), a ``coevo train`` run or checkpoint (its design
policy's mean), a design JSON, ``unmodified`` (the fixed body, no search) or ``start`` (the start controller's own
design: the body every search began from, the no-search reference). Its final body gets the same fresh
fine-tuning budget from the same start controller, then deterministic evaluation episodes, so entrants are
compared on their bodies and not on the controllers their searches happened to end with. It is the sweep worker's
own step (:class:`~coevo.search.worker.CandidateWorker`: evaluate, fine-tune on the body, evaluate), run in this
process with a budget of its own. One row goes to the ``finals`` table of the output folder, named for the entrant
and seed, so a rerun replaces it.

One fine-tuning is a draw: on one body, 30 iterations with another seed move its return by an sd of 50-130 (README,
From random starts). ``finetunes`` > 1 repeats the step with other fine-tuning seeds (:func:`finetune_seed`), each
from the same start controller and scored on the same episodes, and the row's return is their mean, with each one's
return and their sd beside it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from coevo.config import ConfigError, load_config, to_dict
from coevo.experiment import DEFAULT_BODY, SWEEP_BODIES, ExperimentConfig, body_tag, method_name, upgrade_stored
from coevo.location import Location
from coevo.morphology.spaces import DesignConfig, DesignSpace, latent_from_file
from coevo.results.store import write_part
from coevo.rl.basis import ensure_basis
from coevo.rl.shipped import controller_name, fitting_controller
from coevo.rl.train import (
    code_version,
    config_hash,
    design_space,
    host_platform,
    run_meta,
    with_run_basis,
)
from coevo.search.driver import MEAN_DESIGN, STATE, controller_weights, final_seeds, load_state, mean_design
from coevo.search.worker import CandidateWorker, fine_tunes_sac
from coevo.sim.gait import METRICS as GAIT_METRICS
from coevo.sim.terrain import KINDS as TERRAIN_KINDS

UNMODIFIED = "unmodified"
START = "start"  # the source that is the start controller itself, whichever that is (--controller, sweep.controller)


@dataclasses.dataclass(frozen=True)
class Entrant:
    """An entrant's final body: where it came from, its method, its design space and latent."""

    source: str
    kind: str  # sweep | train | design | unmodified | start (a train source that is the start controller itself)
    method: str
    space: DesignSpace
    z: np.ndarray
    body: str = ""  # a sweep's: best | mean (SWEEP_BODIES)
    checkpoint: str = ""  # a train source's checkpoint file, to tell whether it is the start controller


def entrant(source: str, cfg: ExperimentConfig, body: str = DEFAULT_BODY) -> Entrant:
    """The final body ``source`` names (see the module docstring); a design JSON is read in ``cfg``'s space.

    ``body`` picks a sweep's: ``best`` (``best_design.json``, the default) or ``mean`` (``mean_design.json``; for
    a sweep made before that file was written, the mean in its ``sweep_state.pt``). Other sources name one body
    each. Why best is the default: :data:`coevo.experiment.DEFAULT_BODY`.
    """
    if body not in SWEEP_BODIES:
        raise ConfigError(f"body must be one of {', '.join(SWEEP_BODIES)}, got {body!r}")
    from coevo.rl.evaluate import load_controller

    if source == UNMODIFIED:
        fixed = dataclasses.replace(cfg, design=DesignConfig(space="fixed"))
        return Entrant(source, "unmodified", "fixed", design_space(fixed), np.zeros(0))
    path = Path(source)
    if path.is_dir() and ((path / STATE).exists() or (path / "best_design.json").exists()):
        if not (path / "best_design.json").exists():
            raise ConfigError(f"{source}: a sweep without best_design.json (no generation completed)")
        stored = load_config(ExperimentConfig, path / "config.yaml", migrate=upgrade_stored)
        space = design_space(with_run_basis(stored, Location.of(path)))
        if body == "best" or space.dim == 0:  # the fixed body's sweep has one body
            z = latent_from_file(path / "best_design.json", space)
        elif (path / MEAN_DESIGN).exists():
            z = latent_from_file(path / MEAN_DESIGN, space)
        elif not (path / STATE).exists():  # e.g. a sweep folder copied without its state
            raise ConfigError(f"{source}: a sweep with neither {MEAN_DESIGN} nor {STATE} names no mean body "
                              "(--body best takes best_design.json)")  # fmt: skip
        else:
            state = load_state(Location.of(path))
            z = np.asarray(mean_design(space, state.es, state.generation - 1)["z"])
        return Entrant(source, "sweep", method_name(stored), space, z, body)
    if path.suffix == ".json":
        if not path.is_file():
            raise ConfigError(f"design file not found: {source}")
        space = design_space(cfg)
        return Entrant(source, "design", method_name(cfg), space, latent_from_file(path, space))
    ctl = load_controller(source)  # a train run or checkpoint (or a shipped controller's name)
    if ctl.space.dim and ctl.design_policy is None:
        raise ConfigError(f"{source}: a checkpoint without a design policy names no body (give its design JSON)")
    return Entrant(source, "train", method_name(ctl.cfg), ctl.space, ctl.default_z(), checkpoint=str(ctl.path))


#: ``coevo final``'s fine-tuning of a PPO start controller on each final body, in PPO iterations.
FINETUNE_ITERATIONS = 50


def finetune_seed(seed: int, repeat: int) -> int:
    """The fine-tuning seed of ``coevo final``'s ``repeat``-th fine-tuning for ``seed`` (repeat 0: ``seed`` itself).

    10 000 apart, so an entrant's seeds (0, 1, 2, ...) never share a repeat's seed.
    """
    return seed + 10_000 * repeat


def final(
    cfg: ExperimentConfig,
    source: str,
    out: str | Path | Location,
    iterations: int | None = None,
    episodes: int = 8,
    seed: int = 0,
    label: str | None = None,
    controller: str | None = None,
    finetunes: int = 1,
    body: str = DEFAULT_BODY,
) -> dict[str, Any]:
    """Fine-tune the start controller on ``source``'s final body for ``iterations``, evaluate ``episodes``; record.

    ``iterations`` None: :data:`FINETUNE_ITERATIONS` for a PPO controller, 0 for SAC's (scored as it is: the
    fine-tuning is PPO's, refused for a SAC controller).

    ``source`` is an entrant (:func:`entrant`), or :data:`START`: the start controller's own design, a row of kind
    ``start`` (as the start controller's run or name given as ``source`` is).

    ``seed`` seeds the fine-tuning; the evaluation episodes are seeded from :func:`final_seeds` (``eval_seed`` in
    the row), starts that no sweep's fitness or check used. ``finetunes`` fine-tunings (seeds
    :func:`finetune_seed`), each from the start controller and scored on those episodes: the row holds their mean
    (``return_mean``; length, falls and gait likewise), each one's return (``finetune_returns``) and their sd.

    ``body`` picks a sweep's final body (:func:`entrant`). ``cfg`` is the comparison's config: its terrain,
    ``sim``/``task``/``train`` sections and the sweep's fine-tuning levers (``sweep.worker_envs``,
    ``sweep.finetune_*``). The start controller is ``controller`` (a checkpoint, run folder or shipped name), else
    ``sweep.controller``, else the shipped controller that fits ``cfg``. Returns the row written to
    ``<out>/finals/``.
    """
    if iterations is not None and iterations < 0:
        raise ConfigError(f"--iterations must be >= 0, got {iterations}")
    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    if finetunes < 1:
        raise ConfigError(f"--finetunes must be >= 1, got {finetunes}")
    ensure_basis(cfg)  # the comparison's config names the space the start controller must fit
    entry = None if source == START else entrant(source, cfg, body)  # the start body's entrant is known below
    start = controller or cfg.sweep.controller
    if start is None:
        shipped = fitting_controller(run_meta(cfg, design_space(cfg)))
        if shipped is None:
            raise ConfigError("no start controller: give --controller (a checkpoint, run folder or shipped name)")
        start = str(shipped)
    cfg, weights, start_path = controller_weights(cfg, start)
    if iterations is None:
        iterations = 0 if cfg.train.algorithm == "sac" else FINETUNE_ITERATIONS
    elif fine_tunes_sac(cfg.train.algorithm, iterations):
        raise ConfigError(f"--iterations {iterations}: the start controller {start} is SAC's, and the fine-tuning is "
                          "PPO's: give 0 (the controller as it is) or leave it out")  # fmt: skip
    if entry is None:  # the start controller's own design, named as the start controller is in the row
        entry = dataclasses.replace(entrant(start_path, cfg, body), source=controller_name(start_path))
    if entry.kind == "train" and Path(entry.checkpoint).resolve() == Path(start_path).resolve():
        # The start controller's own design: the body every search began from, no search at all (the reference a
        # comparison's searches must beat), told apart from a design policy that trained on after it.
        entry = dataclasses.replace(entry, kind="start")
    sw = dataclasses.replace(cfg.sweep, finetune_iterations=iterations, eval_episodes=episodes)
    worker = CandidateWorker(to_dict(dataclasses.replace(cfg, sweep=sw)), 0, entry.space)
    eval_seed = final_seeds(seed)
    try:  # the start controller on the body is the same every time: only the first measures it
        results = [worker.evaluate_candidate(weights, entry.z, eval_seed, finetune_seed(seed, r), before=r == 0)
                   for r in range(finetunes)]  # fmt: skip
    finally:
        worker.close()
    result = _mean_result(results)
    triads = entry.space.decode(np.asarray(entry.z, dtype=float)).triads  # every muscle's, whatever the space
    tag = body_tag(entry.body)
    label = label or f"{entry.kind}-{entry.method}" + (f"-{tag}" if tag else "")
    row = {
        "experiment": "final", "run_id": label, "method": entry.method, "terrain": cfg.terrain, "seed": seed,
        "entrant": label, "source": entry.source, "kind": entry.kind, "body": entry.body,
        "controller": controller_name(start_path), "space": entry.space.name,
        "z": np.asarray(entry.z, dtype=float).tolist(),
        "sigma": triads[:, 0].tolist(), "nu": triads[:, 1].tolist(), "kappa": triads[:, 2].tolist(),
        "finetune_iterations": iterations, "episodes": episodes, "eval_seed": eval_seed, "finetunes": finetunes,
        "finetune_returns": [float(r["fitness"]) for r in results], "finetune_sd": result["finetune_sd"],
        "return_before": result["return_before"],
        "return_mean": result["fitness"], "return_std": result["return_std"], "length_mean": result["length_mean"],
        "fell_fraction": result["fell_fraction"], "diverged": result["diverged"], "env_steps": result["env_steps"],
        "wall_s": result["wall_s"],
        **{f"gait_{k}": (result.get("gait") or {}).get(k, math.nan) for k in GAIT_METRICS},
        **{f"return_{k}": result["per_terrain"].get(k, math.nan) for k in TERRAIN_KINDS},
        "code_version": code_version(), "config_hash": config_hash(cfg), "platform": host_platform(),
    }  # fmt: skip
    write_part(Location.of(out), "finals", f"{_slug(label)}-seed{seed}", [row])
    return row


def _mean_result(results: list[dict[str, Any]]) -> dict[str, Any]:
    """One figure from the repeated fine-tunings: means of the outcomes, sums of the costs (one: its own figures)."""
    fitness = [r["fitness"] for r in results]
    mean = {k: float(np.mean([r[k] for r in results])) for k in ("fitness", "return_std", "length_mean",
                                                                  "fell_fraction")}  # fmt: skip
    gaits = [r["gait"] or {} for r in results]
    return {
        **mean,
        "return_before": results[0]["return_before"],
        "finetune_sd": float(np.std(fitness, ddof=1)) if len(fitness) > 1 else math.nan,
        "diverged": sum(r["diverged"] for r in results),
        "env_steps": sum(r["env_steps"] for r in results),
        "wall_s": sum(r["wall_s"] for r in results),
        "gait": {k: _finite_mean([g.get(k, math.nan) for g in gaits]) for k in GAIT_METRICS},
        "per_terrain": {k: float(np.mean([r["per_terrain"][k] for r in results])) for k in results[0]["per_terrain"]},
    }


def _finite_mean(values: list[float]) -> float:
    kept = [v for v in values if math.isfinite(v)]
    return float(np.mean(kept)) if kept else math.nan


def _repeats(row: dict[str, Any]) -> str:
    n = row["finetunes"]
    return "" if n == 1 else f" (mean of {n} fine-tunings, sd {row['finetune_sd']:.1f})"


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in label)


def _body(row: dict[str, Any]) -> str:
    return f", {row['body']} body" if row["body"] else ""


def describe(row: dict[str, Any]) -> str:
    """The row as the CLI prints it."""
    return (
        f"{row['entrant']} ({row['kind']}{_body(row)}, {row['space']}) on {row['terrain']}, seed {row['seed']}: return "
        f"{row['return_before']:.1f} before -> {row['return_mean']:.1f} ± {row['return_std']:.1f} after "
        f"{row['finetune_iterations']} fine-tuning iterations{_repeats(row)}, length {row['length_mean']:.0f}, fell "
        f"{100 * row['fell_fraction']:.0f} %, {row['env_steps']:,} env steps\n"
        + json.dumps({k: row[k] for k in ("controller", "source")})
    )
