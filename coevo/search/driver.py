"""``coevo sweep``: the Ray driver running CMA-ES over the design space's latent.

Each generation: the shared controller's weights go into Ray's object store once, every candidate z goes to a
pool of long-lived workers (:class:`~coevo.search.worker.CandidateWorker` actors), results are collected as they
finish (``ray.wait``), then the shared controller follows the fine-tuned ones (``sweep.update``) and CMA-ES is
told the fitnesses. Only the driver writes: the generation's ``candidates`` and ``generations`` rows go to files
named for the generation (written atomically, so a redone generation replaces them), then the sweep state
(CMA-ES's own pickle, the shared weights, counters) is checkpointed. ``--resume`` continues after the last
complete generation, so a sweep killed at any moment ends with every (generation, candidate) once.

Failures (:mod:`coevo.search.dispatch`): a worker that dies mid-candidate is restarted by Ray and the candidate
retried on it, up to ``sweep.attempts`` tries, then recorded ``failed`` with its error; CMA-ES gets a finite
penalty for it (the generation's worst fitness minus 1, never NaN or −inf, which cma 4.5 would turn into the
median or a best-ever).
"""

from __future__ import annotations

import dataclasses
import functools
import io
import json
import math
import os
import pickle
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from coevo.config import ConfigError, from_dict, to_dict, write_config
from coevo.errors import InputError
from coevo.experiment import ExperimentConfig, NetworkConfig, method_name, upgrade_stored
from coevo.location import Location
from coevo.morphology.spaces import DesignSpace, latent_from_file
from coevo.results.store import write_part
from coevo.rl import checkpoint
from coevo.rl.basis import ensure_basis
from coevo.rl.evaluate import build_models
from coevo.rl.shipped import fitting_controller, misfit
from coevo.rl.train import (
    code_version,
    config_hash,
    design_space,
    host_platform,
    keep_basis,
    run_meta,
    stamped_run_dir,
    train,
    with_run_basis,
)
from coevo.search import cluster
from coevo.search.dispatch import dispatch
from coevo.search.worker import CandidateWorker, Weights, check_finetuning, moments, to_numpy, to_tensors
from coevo.sim.gait import METRICS as GAIT_METRICS
from coevo.sim.terrain import KINDS as TERRAIN_KINDS

STATE = "sweep_state.pt"
MEAN_DESIGN = "mean_design.json"  # CMA-ES's mean after the last generation (mean_design)
STATE_FORMAT = 1


def default_run_dir(cfg: ExperimentConfig, root: str | Path = "results") -> Path:
    """``results/<experiment>/<terrain>-seed<seed>-<UTC time>/`` (experiment: ``sweep-<method>``)."""
    return stamped_run_dir(root, cfg.sweep.experiment or f"sweep-{method_name(cfg)}", cfg.terrain, cfg.sweep.seed)


# -- starting points ---------------------------------------------------------------------------------------------
def _controller(
    cfg: ExperimentConfig, run_dir: Location, stream: TextIO | None
) -> tuple[ExperimentConfig, Weights, str]:
    """The shared controller's weights, and the config with the controller's networks."""
    sw = cfg.sweep
    path = sw.controller
    if path is None:
        expected = run_meta(cfg, design_space(cfg))
        shipped = fitting_controller(expected)
        if shipped is not None:
            path = str(shipped)
            if stream:
                verb = "fine-tuning" if sw.finetune_iterations else "scoring every body with"
                stream.write(f"sweep: {verb} the shipped {shipped.name} controller ({shipped})\n")
        elif stream and (reason := misfit(expected)):
            stream.write(f"sweep: no shipped controller fits: {reason}\n")
    if path is None and sw.pretrain_iterations:
        check_finetuning(cfg)  # the controller pretrained here is this config's learner's: refused before it trains
        # rsl-rl trains into a local folder: on object storage the controller run is staged on this node's disk
        # (what an earlier, interrupted driver stored is fetched first) and stored back when it is complete.
        stored = run_dir / "controller"
        out = stored.local or Path(tempfile.mkdtemp(prefix="coevo-controller-"))
        if stored.local is None:
            stored.copy_to(Location.of(out))
        if not checkpoint.checkpoints(out):
            if stream:
                stream.write(
                    f"sweep: training the shared controller first ({sw.pretrain_iterations} iterations, {out})\n"
                )
            pre = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, iterations=sw.pretrain_iterations,
                                                                     env_steps=None))  # fmt: skip
            train(pre, out, resume=(out / "config.yaml").exists(), stream=stream)
            if stored.local is None:
                Location.of(out).copy_to(stored)
        path = str(out)
    if path is None:
        torch.manual_seed(sw.seed)
        actor, critic = build_models(cfg)
        return cfg, to_numpy(actor, critic), "random"
    return controller_weights(cfg, path)


def controller_weights(cfg: ExperimentConfig, path: str | Path) -> tuple[ExperimentConfig, Weights, str]:
    """A checkpoint's controller as worker weights (with its Adam moments when the sweep carries them).

    Returns ``cfg`` with the controller's networks (the workers build those), the weights, and the checkpoint's
    path. ``path`` may name a shipped controller. Another observation layout, or networks that do not load, are a
    :class:`~coevo.rl.checkpoint.CheckpointError`.
    """
    from coevo.rl.shipped import resolve_controller

    data = checkpoint.read(resolve_controller(path))
    meta = data["coevo"]["meta"]
    ours = run_meta(cfg, design_space(cfg))
    if meta.get("obs_layout") != ours["obs_layout"]:
        raise checkpoint.CheckpointError(f"{data['path']}: made for another observation layout than this sweep's")
    # The sweep's workers build the controller's own networks, and it is its own learner's (SAC's is not fine-tuned).
    stored = upgrade_stored(meta["config"])["train"]
    net = from_dict(NetworkConfig, stored["network"])
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, network=net, algorithm=stored["algorithm"]))
    actor, critic = build_models(cfg)
    try:
        actor.load_state_dict(data["actor_state_dict"])
        critic.load_state_dict(data["critic_state_dict"])
    except RuntimeError as err:
        raise checkpoint.CheckpointError(f"{data['path']}: its networks do not load ({err})") from None
    weights = to_numpy(actor, critic)
    if cfg.sweep.finetune_optimizer == "carried":
        weights["optimizer"] = moments(data.get("optimizer_state_dict") or {})  # those its training ended with
    return cfg, weights, data["path"]


def _start_z(cfg: ExperimentConfig, space: DesignSpace, controller_from: str) -> np.ndarray:
    """CMA-ES's initial mean: ``sweep.start``; unset, the body the shared controller was trained on.

    That is its design policy's mean when it has one (a controller trained by SDE walks on the bodies its design
    policy chose, not necessarily on z = 0), else z = 0, the unmodified body. A design policy over another space
    gives its body projected onto this one (:meth:`DesignSpace.encode`: exact for the direct space, which holds
    every body).
    """
    from coevo.rl.evaluate import load_controller

    start = cfg.sweep.start
    if space.dim == 0:
        return np.zeros(0)
    if start is None and controller_from == "random":
        return np.zeros(space.dim)
    if start is not None and Path(start).suffix == ".json":
        return np.clip(latent_from_file(start, space), space.lower, space.upper)
    ctl = load_controller(start or controller_from)
    if ctl.design_policy is None:
        if start is not None:
            raise checkpoint.CheckpointError(f"sweep.start {start}: a controller without a design policy names no body")
        return np.zeros(space.dim)
    z = ctl.default_z()
    if ctl.space.describe() != space.describe():
        z = space.encode(ctl.space.decode(z).triads)
    return np.clip(z, space.lower, space.upper)


# -- the sweep ---------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _State:
    generation: int  # generations completed
    es: Any
    weights: Weights
    env_steps: int
    wall_s: float
    best: dict[str, Any] | None
    # sweep.audit_update: the actor and critic before the last generation's update, and whether it changed them
    # (None before the first generation, or in a state saved without them: the audit then has nothing to compare).
    previous: Weights | None = None
    changed: bool = False


def _save_torch(path: Location, blob: dict[str, Any]) -> Location:
    """``torch.save`` of ``blob`` to ``path`` (a local file or an object), written whole."""
    buf = io.BytesIO()
    torch.save(blob, buf)
    return path.write_bytes(buf.getvalue())


def _save_state(run_dir: Location, state: _State) -> None:
    blob = {
        "format": STATE_FORMAT,
        "generation": state.generation,
        "cma": torch.frombuffer(bytearray(pickle.dumps(state.es)), dtype=torch.uint8) if state.es else None,
        "weights": {n: to_tensors(m) for n, m in state.weights.items()},
        "env_steps": state.env_steps,
        "wall_s": state.wall_s,
        "best": json.dumps(state.best),
    }
    if state.previous is not None:
        blob["previous"] = {n: to_tensors(m) for n, m in state.previous.items()}
        blob["changed"] = state.changed
    _save_torch(run_dir / STATE, blob)


def save_shared(run_dir: Location, meta: dict[str, Any], weights: Weights, generation: int) -> Location:
    """The shared controller as a checkpoint ``coevo eval`` and ``coevo render`` load: ``<sweep>/shared/model_<g>.pt``.

    It carries no design policy (the sweep's designs are CMA-ES's: pair it with ``mean_design.json`` or
    ``best_design.json``); only the newest is kept. Like a shipped controller's folder it carries its basis (copied
    once by :func:`sweep`), so it is read in the sweep's space wherever the configured basis path points now.
    """
    blob = {
        "actor_state_dict": to_tensors(weights["actor"]),
        "critic_state_dict": to_tensors(weights["critic"]),
        "iter": generation,
        "coevo": {"meta": meta, "design": None},
    }
    folder = run_dir / "shared"
    path = _save_torch(folder / f"model_{generation}.pt", blob)
    for old in folder.files("model_*.pt"):
        if old.path != path.path:
            old.delete()
    return path


def load_state(run_dir: Location) -> _State:
    """The sweep state of ``run_dir`` (``sweep_state.pt``), checked: a one-line error names what is wrong."""
    path = run_dir / STATE
    if not path.is_file():
        raise InputError(f"--resume {run_dir}: no {STATE} (no generation completed yet, or not a sweep folder)")
    try:
        blob = torch.load(io.BytesIO(path.read_bytes()), weights_only=True)
        es = pickle.loads(blob["cma"].numpy().tobytes()) if blob["cma"] is not None else None
    except Exception as err:  # torch and pickle raise several types for a damaged file
        raise InputError(f"{path}: truncated or corrupted sweep state ({type(err).__name__}: {err})") from None
    if blob.get("format") != STATE_FORMAT:
        raise InputError(f"{path}: sweep state format {blob.get('format')}, this coevo reads {STATE_FORMAT}")
    weights, previous = ({n: {k: v.numpy() for k, v in m.items()} for n, m in nets.items()} if nets else None
                         for nets in (blob["weights"], blob.get("previous")))  # fmt: skip
    return _State(int(blob["generation"]), es, weights, int(blob["env_steps"]), float(blob["wall_s"]),
                  json.loads(blob["best"]), previous, bool(blob.get("changed", False)))  # fmt: skip


def _cma(space: DesignSpace, z0: np.ndarray, cfg: ExperimentConfig) -> Any:
    if space.dim == 0:
        return None  # the fixed body: every candidate is the unmodified body (the baseline's budget, no search)
    import cma

    opts = {"bounds": [space.lower.tolist(), space.upper.tolist()], "popsize": cfg.sweep.population,
            "seed": cfg.sweep.seed + 1, "verb_log": 0, "verb_disp": 0, "verbose": -9}  # fmt: skip
    return cma.CMAEvolutionStrategy(z0.tolist(), space.latent_step(cfg.sweep.sigma0), opts)


def _update(rule: str, weights: Weights, results: list[tuple[float, Weights]]) -> Weights:
    """The shared controller after a generation, from (fitness, fine-tuned weights) of its successful candidates.

    Adam's moments, when the sweep carries them (the ``optimizer`` entry), follow as the weights do. ``checked`` is
    ``best`` here; :func:`_checked` decides beforehand whether the best candidate is adopted at all.
    """
    if rule == "frozen" or not results:
        return weights
    ranked = sorted(results, key=lambda r: -r[0])
    if rule in ("best", "checked"):
        return ranked[0][1]
    if rule == "mean":
        w = np.full(len(ranked), 1 / len(ranked))
    else:  # CMA-ES's recombination weights over the best half
        mu = max(1, len(ranked) // 2)
        w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
        w /= w.sum()
        ranked = ranked[:mu]
    out: Weights = {}
    for name, arrays in ranked[0][1].items():
        out[name] = {}
        for k, v in arrays.items():
            stacked = np.stack([r[1][name][k] for r in ranked]).astype(np.float64)
            mixed = np.tensordot(w, stacked, axes=1)
            out[name][k] = mixed.round().astype(v.dtype) if v.dtype.kind in "iu" else mixed.astype(v.dtype)
    return out


def sweep(
    cfg: ExperimentConfig,
    run_dir: str | Path | Location,
    resume: bool = False,
    stream: TextIO | None = None,
    address: str | None = None,
) -> dict[str, Any]:
    """Run (or continue) the sweep of ``cfg`` in ``run_dir`` (a path or URI); returns its summary and best design."""
    import ray

    run_dir = Location.of(run_dir)
    stored_cfg, cfg = cfg, with_run_basis(cfg, run_dir)
    ensure_basis(cfg, stream)  # as coevo train does: a shipped config sweeps on a fresh clone
    space = design_space(cfg)
    method = method_name(cfg)
    if not resume and (run_dir / STATE).exists():
        raise ConfigError(
            f"{run_dir} already holds a sweep; continue it with --resume {run_dir} or choose another --out"
        )
    # A sweep stopped before its first generation completed resumes from the start (its partial rows are replaced).
    state = load_state(run_dir) if resume and (run_dir / STATE).exists() else None
    if resume and state is None and not (run_dir / "config.yaml").is_file():
        raise InputError(f"--resume {run_dir}: not a sweep folder (no {STATE}, no config.yaml)")
    run_dir.mkdir()
    write_config(stored_cfg, run_dir / "config.yaml")
    keep_basis(cfg, run_dir)
    keep_basis(cfg, run_dir / "shared")  # the shared controller's folder is read in the sweep's space anywhere
    cfg, weights, controller_from = _controller(cfg, run_dir, stream)
    check_finetuning(cfg)
    meta = run_meta(cfg, space)
    if state is None:
        state = _State(0, _cma(space, _start_z(cfg, space, controller_from), cfg), weights, 0, 0.0, None)
        if stream and space.dim:
            step = state.es.sigma0  # the step CMA-ES was given
            stream.write(f"sweep: CMA-ES over the {space.dim}-D {space.name} latent, σ0 {step:.3g} (each evolved "
                         f"multiplier moves {step * space.step_rms:.3g} RMS)\n")  # fmt: skip
    sw = cfg.sweep
    fixed_cols = {"experiment": sw.experiment or f"sweep-{method}", "run_id": run_dir.name, "method": method,
                  "terrain": cfg.terrain, "seed": sw.seed, "code_version": code_version(),
                  "config_hash": config_hash(stored_cfg), "platform": host_platform()}  # fmt: skip
    joined = cluster.join(address, num_cpus=None if address else max(os.cpu_count() or 1, sw.workers * sw.worker_cpus))
    remote = ray.remote(num_cpus=sw.worker_cpus, max_restarts=-1, max_task_retries=0)(CandidateWorker)
    cfg_dict = to_dict(cfg)
    workers = [remote.remote(cfg_dict, i, space) for i in range(sw.workers)]  # the space as data: no file needed
    session_start, session_gens = time.perf_counter(), 0
    interrupted, ended = False, False
    try:
        while not _done(cfg, state):
            g = state.generation
            gen_start = time.perf_counter()
            zs = np.asarray(state.es.ask()) if state.es is not None else np.zeros((sw.population, 0))
            ref = ray.put(state.weights)
            eval_seed = fitness_seeds(sw.seed, g, sw.eval_seeds)
            submit = functools.partial(_submit_candidate, ref, zs, eval_seed, 100_000 * (sw.seed + 1) + 100 * g)
            got = dispatch(list(range(len(zs))), submit, sw.attempts, slots=workers, ping=lambda w: w.pid.remote(),
                           label="sweep worker")  # fmt: skip
            interrupted = got.interrupted  # the candidates in flight were collected: their rows are written
            done = {i: _succeeded(o.result, o.attempts) if o.ok else _failed(o.error, o.attempts)
                    for i, o in got.outcomes.items()}  # fmt: skip
            audit_steps = 0
            if sw.audit_update and not interrupted:
                audit_steps, interrupted = _audit(done, zs, eval_seed, workers, sw.attempts, state)
            rows = [_candidate_row(fixed_cols, space, g, i, zs[i], done[i]) for i in sorted(done)]
            write_part(run_dir, "candidates", f"gen-{g:05d}", rows)
            if interrupted:
                break
            fit = [done[i].get("fitness", math.nan) for i in range(len(zs))]
            finite = [f for f in fit if math.isfinite(f)]
            penalty = (min(finite) - 1.0) if finite else 0.0
            fit = [f if math.isfinite(f) else penalty for f in fit]
            if state.es is not None:
                state.es.tell(zs.tolist(), [-f for f in fit])  # cma minimises
            ok = [(done[i]["fitness"], done[i]["weights"]) for i in range(len(zs)) if done[i]["status"] != "failed"]
            check: dict[str, Any] = {"accepted": None, "check_incumbent": math.nan, "check_candidate": math.nan}
            check_steps = 0
            if sw.update == "checked" and ok:
                fresh = sw.check_seeds == "fresh"
                check, check_steps, interrupted = _checked(done, zs, check_seeds(sw.seed, g) if fresh else eval_seed,
                                                           workers, sw.check_bodies, sw.attempts,
                                                           ref if fresh else None, sw.check_own_body,
                                                           sw.finetune_iterations > 0)  # fmt: skip
                if interrupted:  # the generation is redone on resume, its candidate rows replaced
                    break
            # A rejected check keeps the incumbent; the generation's best design is tracked all the same.
            adopted = ok if check["accepted"] is not False else []
            before = state.weights
            state.weights = _update(sw.update, state.weights, adopted)
            if sw.audit_update:  # what the next generation's audit compares the new incumbent against
                state.previous = {n: before[n] for n in ("actor", "critic")}
                state.changed = state.weights is not before
            gen_steps = sum(done[i].get("env_steps", 0) for i in done) + check_steps
            state.env_steps += gen_steps
            state.wall_s += time.perf_counter() - gen_start
            best_i = int(np.argmax(fit))
            if ok and (state.best is None or fit[best_i] > state.best["fitness"]):
                state.best = _best_design(space, zs[best_i], fit[best_i], g, best_i)
            gen_row = {
                **fixed_cols,  # the run's identity and provenance, as its candidates' rows begin
                "generation": g,
                "best_fitness": max(fit),
                "mean_fitness": float(np.mean(fit)),
                "median_fitness": float(np.median(fit)),
                "sigma": float(state.es.sigma) if state.es is not None else 0.0,
                "mean_z": (np.asarray(state.es.mean).tolist() if state.es is not None else []),
                "evaluations": len(zs),
                "failures": sum(done[i]["status"] == "failed" for i in done),
                "env_steps": state.env_steps,
                "wall_s": state.wall_s,
                "update_rule": sw.update,
                "finetune_gain": _finetune_gain(done),
                **check,
                "update_effect": _update_effect(done),
                "audit_env_steps": audit_steps,
            }
            write_part(run_dir, "generations", f"gen-{g:05d}", [gen_row])
            if state.best is not None:
                (run_dir / "best_design.json").write_text(json.dumps(state.best, indent=1) + "\n")
            if state.es is not None:
                (run_dir / MEAN_DESIGN).write_text(json.dumps(mean_design(space, state.es, g), indent=1) + "\n")
            state.generation = g + 1
            _save_state(run_dir, state)
            save_shared(run_dir, meta, state.weights, state.generation)
            session_gens += 1
            if stream is not None:
                per = (time.perf_counter() - session_start) / session_gens
                total = _total_generations(cfg, state)
                eta = time.strftime("%H:%M:%S", time.gmtime(per * max(total - state.generation, 0)))
                r = gen_row
                stream.write(
                    f"[sweep {method} {cfg.terrain}] gen {state.generation}/{total}  best {r['best_fitness']:8.2f}"
                    f"  mean {r['mean_fitness']:8.2f}  sigma {r['sigma']:.3f}  evals {len(done)} failed {r['failures']}"
                    f"  env steps {state.env_steps:,}  wall {state.wall_s:.0f} s  ETA {eta}\n"
                )
                stream.flush()
        ended = True
    finally:
        # A Ray this sweep started stops with it, and a failing sweep need not wait for workers that may never start.
        _stop_workers(workers, wait_s=30.0 if ended and not joined else 0.0)
        if joined:
            cluster.stop()
    return {
        "run_dir": str(run_dir),
        "method": method,
        "terrain": cfg.terrain,
        "generations": state.generation,
        "interrupted": interrupted,
        "env_steps": state.env_steps,
        "wall_s": state.wall_s,
        "controller": controller_from,
        "best": state.best,
    }


def _finetune_gain(done: dict[int, dict[str, Any]]) -> float:
    """Mean over the generation's evaluated candidates of (return after fine-tuning − return before)."""
    gains = [r["fitness"] - r["return_before"] for r in done.values() if r["status"] != "failed"]
    return float(np.mean(gains)) if gains else math.nan


def _audit(
    done: dict[int, dict[str, Any]], zs: np.ndarray, seed: int, workers: list, attempts: int, state: _State
) -> tuple[int, bool]:
    """``sweep.audit_update``: the controller before the last update on this generation's bodies (``return_previous``).

    Each body is scored from the fitness's own seeds, so ``return_before - return_previous`` is the update's effect on
    that body alone. An update that kept the incumbent left the same weights: their figure is ``return_before``, no
    evaluation. Before the first update (or from a state saved without the audit) there is nothing to compare
    (NaN). Returns the env steps the evaluations took (they inform no search, so they count in no budget) and
    whether they were interrupted.
    """
    import ray

    if state.previous is None:
        return 0, False
    good = [i for i in sorted(done) if done[i]["status"] != "failed"]
    if not state.changed:
        for i in good:
            done[i]["return_previous"] = done[i]["return_before"]
        return 0, False
    ref = ray.put(state.previous)
    ran, interrupted = _evaluate_as_is({i: (ref, zs[i]) for i in good}, seed, workers, attempts)
    for i, r in ran.items():
        done[i]["return_previous"] = r["return_mean"]
    return sum(r["env_steps"] for r in ran.values()), interrupted


def _update_effect(done: dict[int, dict[str, Any]]) -> float:
    """Mean over the generation's audited bodies of (its controller − the one before the last update); NaN if none."""
    diffs = [r["return_before"] - r["return_previous"] for r in done.values() if "return_previous" in r]
    return float(np.mean(diffs)) if diffs else math.nan


def fitness_seeds(seed: int, generation: int, scheme: str) -> int:
    """The first evaluation seed of a generation's candidates (episode i is seeded this + i)."""
    return 1000 * seed + (10 * generation if scheme == "generation" else 0)


def check_seeds(seed: int, generation: int) -> int:
    """The first seed of a generation's ``check_seeds: fresh`` check: a range no fitness of any sweep seed uses."""
    return 1_000_000 + 1000 * seed + 10 * generation


def final_seeds(seed: int) -> int:
    """The first evaluation seed of ``coevo final`` for ``seed``: a range no fitness or check of any sweep uses.

    A comparison's last step scores every entrant's body on starts none of the searches selected on (from random
    starts, a sweep's best body is partly the best on its own fitness episodes).
    """
    return 2_000_000 + 1000 * seed


def _checked(
    done: dict[int, dict[str, Any]],
    zs: np.ndarray,
    seed: int,
    workers: list,
    bodies: int | None,
    attempts: int,
    incumbent_ref: Any = None,
    own_body: bool = True,
    finetuned: bool = True,
) -> tuple[dict[str, Any], int, bool]:
    """Update rule ``checked``: whether the best candidate's weights beat the incumbent on the best bodies.

    Both are compared on the same bodies, seeds and episodes. Without ``incumbent_ref`` the seeds are the
    fitness's: the incumbent's figures are the candidates' ``return_before`` (it was evaluated on each body before
    fine-tuning), the best candidate's its own fitness plus an evaluation on each other elite body. With it (the
    incumbent's weights, ``check_seeds: fresh``) both are evaluated anew on every elite body from ``seed``. Without
    ``own_body`` the best candidate's own body leaves the check: there its figure is the fitness it was picked for as
    the generation's highest (from the fitness's seeds, or on walk, whose every start is the same, from any), which
    leans the comparison towards adopting it. Without fine-tuning (``finetuned`` False) the candidate's weights are
    the incumbent's, and on the fitness's seeds the check runs nothing. Returns the figures, the env steps the check
    took, and whether it was interrupted.
    """
    import ray

    good = sorted((i for i in done if done[i]["status"] != "failed"), key=lambda i: -done[i]["fitness"])
    elite = good[:bodies]  # bodies None: every body of the generation
    best = elite[0]
    if not own_body:
        # The config refuses check_bodies 1 here; if failures left the candidate's body alone, nothing is compared
        # and the incumbent stays (NaN against NaN is no win).
        elite = elite[1:]
    weights = {"candidate": ray.put(done[best]["weights"])}
    score: dict[tuple[str, int], float] = {}  # (whose weights, body) -> return
    if incumbent_ref is None:  # the fitness's seeds: the candidates' own evaluations already scored these
        score = {("candidate", best): done[best]["fitness"]} | {
            ("incumbent", e): done[e]["return_before"] for e in elite
        }
        if not finetuned:  # the candidate's weights are the incumbent's: its figure on each body is that one
            score |= {("candidate", e): done[e]["return_before"] for e in elite}
    else:
        weights["incumbent"] = incumbent_ref
    jobs = {(who, e): (weights[who], zs[e]) for who in weights for e in elite if (who, e) not in score}
    ran, interrupted = _evaluate_as_is(jobs, seed, workers, attempts)
    score |= {job: r["return_mean"] for job, r in ran.items()}
    steps = sum(r["env_steps"] for r in ran.values())
    counted = [e for e in elite if ("candidate", e) in score and ("incumbent", e) in score]  # both scored
    candidate = [score["candidate", e] for e in counted] or [math.nan]
    incumbent = [score["incumbent", e] for e in counted] or [math.nan]
    figures = {"accepted": bool(np.mean(candidate) >= np.mean(incumbent)),
               "check_incumbent": float(np.mean(incumbent)), "check_candidate": float(np.mean(candidate))}  # fmt: skip
    return figures, steps, interrupted


def _evaluate_as_is(
    jobs: dict[Any, tuple[Any, np.ndarray]], seed: int, workers: list, attempts: int
) -> tuple[dict[Any, dict[str, Any]], bool]:
    """Each job's weights (an object ref) evaluated without fine-tuning on its body ``z`` from ``seed``, on the workers.

    Returns the figures of the jobs that ran (``return_mean``, ``env_steps``) and whether the run was interrupted.
    """
    got = dispatch(list(jobs), lambda key, worker, _: worker.check.remote(*jobs[key], seed), attempts, slots=workers,
                   ping=lambda w: w.pid.remote(), label="sweep worker")  # fmt: skip
    return {key: o.result for key, o in got.outcomes.items() if o.ok}, got.interrupted


def _submit_candidate(ref: Any, zs: np.ndarray, eval_seed: int, seed0: int, i: int, worker: Any, attempt: int) -> Any:
    # The seed is per candidate, not per attempt: a retried candidate repeats itself.
    return worker.evaluate_candidate.remote(ref, zs[i], eval_seed, seed0 + i)


def _succeeded(result: dict[str, Any], attempt: int) -> dict[str, Any]:
    return {**result, "status": "diverged" if result["diverged"] else "ok", "error": "", "attempt": attempt}


def _failed(error: str, attempt: int) -> dict[str, Any]:
    return {"status": "failed", "error": error, "attempt": attempt}


def _done(cfg: ExperimentConfig, state: _State) -> bool:
    sw = cfg.sweep
    if sw.env_steps is not None:
        return state.env_steps >= sw.env_steps
    return state.generation >= sw.generations


def _stop_workers(workers: list[Any], wait_s: float) -> None:
    """Kill the sweep's worker actors once each has answered a ping (or ``wait_s`` passed).

    Ray can lose the CPU of an actor killed while its creation is under way: its worker process stays, idle, holding
    the CPU lease for as long as the actor's owner lives. Where that owner outlives the sweep (a study's task, a test
    process sharing one Ray), every later sweep on that Ray then waits for a CPU that never comes; seen when a tiny
    sweep ended before its second worker had started. A worker that is up answers at once; one that cannot get a CPU
    has no lease to lose and is killed after ``wait_s``.
    """
    import ray

    ray.wait([w.pid.remote() for w in workers], num_returns=len(workers), timeout=wait_s)
    for w in workers:
        ray.kill(w)


def _total_generations(cfg: ExperimentConfig, state: _State) -> int:
    sw = cfg.sweep
    if sw.env_steps is None or state.generation == 0:
        return sw.generations
    return max(state.generation, math.ceil(sw.env_steps / (state.env_steps / state.generation)))


def mean_design(space: DesignSpace, es: Any, generation: int) -> dict[str, Any]:
    """CMA-ES's search distribution mean after ``generation`` (``mean_design.json``), inside the box.

    cma's ``result.xfavorite``, the mean in the bounded ("phenotype") space, which cma's documentation calls the
    current best estimate of the optimum. Under a noisy fitness the highest fitness seen (``best_design.json``) is
    partly the luckiest evaluation; which of the two is the better final body depends on the space
    (:data:`coevo.experiment.DEFAULT_BODY`).
    """
    return {**space.summary(np.asarray(es.result.xfavorite, dtype=float)), "generation": generation,
            "sigma": float(es.sigma)}  # fmt: skip


def _best_design(space: DesignSpace, z: np.ndarray, fitness: float, generation: int, index: int) -> dict[str, Any]:
    return {**space.summary(z), "fitness": float(fitness), "generation": generation, "candidate": index}


def _candidate_row(fixed: dict[str, Any], space: DesignSpace, g: int, i: int, z: np.ndarray, r: dict) -> dict:
    triads = r.get("triads")
    if triads is None:
        triads = space.decode(z).triads[space.groups.representatives]
    nan = math.nan
    return {
        **fixed,
        "space": space.name,
        "generation": g,
        "candidate": i,
        "attempt": r["attempt"],
        "status": r["status"],
        "error": r["error"],
        "z": np.asarray(z, dtype=float).tolist(),
        "sigma": triads[:, 0].tolist(),
        "nu": triads[:, 1].tolist(),
        "kappa": triads[:, 2].tolist(),
        "clip_l1": r.get("clip_l1", float(space.decode(z).clip_l1)),
        "fitness": r.get("fitness", nan),
        "return_before": r.get("return_before", nan),
        "return_previous": r.get("return_previous", nan),
        "return_std": r.get("return_std", nan),
        "length_mean": r.get("length_mean", nan),
        "fell_fraction": r.get("fell_fraction", nan),
        "diverged": r.get("diverged", 0),
        "env_steps": r.get("env_steps", 0),
        "wall_s": r.get("wall_s", nan),
        "node": r.get("node", ""),
        "worker": r.get("worker", -1),
        # The worker's, which may run on another node; a failed candidate has no figures, so no platform.
        "platform": r.get("platform", ""),
        **{f"gait_{k}": (r.get("gait") or {}).get(k, nan) for k in GAIT_METRICS},
        **{f"return_{k}": (r.get("per_terrain") or {}).get(k, nan) for k in TERRAIN_KINDS},
    }
