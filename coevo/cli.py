"""The ``coevo`` command line: ``basis | design | rollout | train | eval | render | sweep | report | bench`` and more.

Every verb that computes figures takes ``--json`` (one JSON object on stdout) and exits with status 2 and a
one-line error on bad input, before any work starts where the input can be checked up front.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coevo import __version__
from coevo.config import ConfigError, to_dict, write_config
from coevo.errors import InputError
from coevo.experiment import (
    DEFAULT_BODY,
    DETERMINISTIC_POLICIES,
    POLICIES,
    SWEEP_BODIES,
    ExperimentConfig,
    config_label,
    load,
)


def _config(args: argparse.Namespace) -> ExperimentConfig:
    config = args.config
    if isinstance(config, list):  # coevo bench takes --config more than once (for `learn`)
        if len(config) > 1:
            raise ConfigError(f"coevo bench {args.what} takes one --config, got {len(config)}")
        config = config[0] if config else None
    return load(config, args.set or ())


def _emit(args: argparse.Namespace, figures: dict[str, Any], text: str) -> None:
    if args.json:
        print(json.dumps(figures))
    else:
        print(text)


def cmd_basis(args: argparse.Namespace) -> None:
    """Offline phase: sample, PCA, save the basis, its metadata and a scree plot."""
    cfg = _config(args)  # a bad config is refused before the imports below (torch, rsl-rl, matplotlib: seconds)
    # The basis lands where the design space will read it (design.basis), unless --out says otherwise.
    out = Path(args.out) if args.out else Path(cfg.design.basis).parent
    if cfg.design.space != "spectral" and args.if_missing:
        print(f"a {cfg.design.space} design space needs no basis")
        return
    if (out / "basis.npz").exists() and args.if_missing:
        print(f"{out / 'basis.npz'} exists")
        return
    if (out / "basis.npz").exists() and not args.force:
        # Runs made with the old basis refer to it: replacing it must be asked for.
        raise ConfigError(f"{out / 'basis.npz'} exists; pass --force to replace it, or --out another folder")
    from coevo.results.figures import scree_plot
    from coevo.rl.basis import make_basis

    path = out / "basis.npz"
    stream = None if args.json else sys.stderr
    if stream is not None:
        stream.write(f"{path}: ")
    # make sweep (--if-missing) takes the shipped controllers' basis where the settings are theirs, so they fit it.
    basis = make_basis(cfg.basis, path, prefer_shipped=args.if_missing, stream=stream)
    plot = scree_plot(basis, out / "scree.png")
    write_config(cfg, out / "config.yaml")
    cum = basis.explained()
    rows = [(k, 100 * (cum[k - 1] - (cum[k - 2] if k > 1 else 0)), 100 * cum[k - 1]) for k in range(1, 11)]
    (out / "explained_variance.csv").write_text(
        "k,component_pct,cumulative_pct\n" + "".join(f"{k},{c:.4f},{t:.4f}\n" for k, c, t in rows)
    )
    text = [
        f"basis: {basis.n_groups} groups ({'symmetric' if basis.symmetric else 'asymmetric'}), "
        f"{cfg.basis.samples} samples, {basis.settings['resets']} resets",
        " k  component %  cumulative %",
    ]
    text += [f"{k:2d}  {c:11.2f}  {t:12.2f}" for k, c, t in rows]
    text += [f"wrote {path}", f"wrote {plot}"]
    figures = {
        "groups": basis.n_groups,
        "symmetric": basis.symmetric,
        "samples": cfg.basis.samples,
        "resets": basis.settings["resets"],
        "cumulative_explained": [t / 100 for _, _, t in rows],
        "basis": str(path),
        "scree": str(plot),
    }
    _emit(args, figures, "\n".join(text))


def _parse_z(text: str | None, dim: int) -> np.ndarray:
    if text is None:
        return np.zeros(dim)
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise ConfigError(f"--z: expected {dim} numbers separated by commas, got {text!r}") from None
    return np.array(values)


def cmd_design(args: argparse.Namespace) -> None:
    """Decode a latent z in the configured design space and print the per-group triads."""
    from coevo.morphology.spaces import make_space
    from coevo.morphology.triad import muscle_names
    from coevo.sim.myoleg import load_model

    cfg = _config(args)  # validates the config, terrain included
    model = load_model()
    names = muscle_names(model)
    space = make_space(cfg.design, names)
    z = _parse_z(args.z, space.dim)
    decoded = space.decode(z)
    group_triads = decoded.triads[space.groups.representatives]
    figures = {
        **space.describe(),
        "latent_lower": space.lower.tolist(),
        "latent_upper": space.upper.tolist(),
        "clip_l1": float(decoded.clip_l1),
        "clip_max": float(decoded.clip_max),
        "groups_triads": {g: t.tolist() for g, t in zip(space.groups.group_names, group_triads, strict=True)},
    }
    lines = [
        f"{space.name} space: dim {space.dim}, params {','.join(space.params) or '-'}, "
        f"{space.groups.n_groups} groups; clipped L1 {float(decoded.clip_l1):.4f}",
        f"{'group':<16}{'sigma':>8}{'nu':>8}{'kappa':>8}",
    ]
    lines += [
        f"{g:<16}{t[0]:8.3f}{t[1]:8.3f}{t[2]:8.3f}" for g, t in zip(space.groups.group_names, group_triads, strict=True)
    ]
    _emit(args, figures, "\n".join(lines))


def cmd_rollout(args: argparse.Namespace) -> None:
    """Run the configured task with a decoded design under a fixed policy; print per-episode statistics."""
    import time

    from coevo.experiment import make_env
    from coevo.morphology.spaces import make_space
    from coevo.morphology.triad import muscle_names
    from coevo.sim.myoleg import load_model
    from coevo.sim.rollout import fixed_policy, run_episodes, summarize

    cfg = _config(args)
    model = load_model()
    space = make_space(cfg.design, muscle_names(model))
    if args.design and args.z:
        raise ConfigError("give --design FILE or --z, not both")
    if args.design:
        from coevo.morphology.spaces import latent_from_file

        decoded = space.decode(latent_from_file(args.design, space))
    else:
        decoded = space.decode(_parse_z(args.z, space.dim))
    if args.steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {args.steps}")
    policy = fixed_policy(args.policy, cfg.sim.num_envs, model.nu, cfg.sim.seed)
    env = make_env(cfg)
    env.set_designs(decoded.triads, now=True)
    start = time.perf_counter()
    episodes, diverged = run_episodes(env, policy, args.steps, progress=not args.json)
    elapsed = time.perf_counter() - start
    env.close()
    summary = summarize(episodes)
    figures = {
        "terrain": cfg.terrain,
        "space": space.name,
        "clip_l1": float(decoded.clip_l1),
        "policy": args.policy,
        "envs": cfg.sim.num_envs,
        "steps": args.steps,
        "diverged": diverged,
        "env_steps_per_s": args.steps * cfg.sim.num_envs / elapsed,
        "summary": summary,
        "episodes": episodes,
    }
    lines = [
        f"rollout: {cfg.terrain}, {space.name} design (clipped L1 {float(decoded.clip_l1):.3f}), policy "
        f"{args.policy}, {cfg.sim.num_envs} envs x {args.steps} steps, {diverged} diverged, "
        f"{figures['env_steps_per_s']:.0f} env steps/s"
    ]
    if episodes:
        keys = list(episodes[0])

        def row(values: list[Any]) -> str:
            return "  ".join(f"{v:>15.3f}" if isinstance(v, float) else f"{v:>15}" for v in values)

        lines.append(row(["episode", *keys]))
        lines += [row([i, *e.values()]) for i, e in enumerate(episodes)]
        lines.append(row(["mean", *[summary[k] for k in keys]]))
    else:
        lines.append("no episode finished: raise --steps")
    _emit(args, figures, "\n".join(lines))


def cmd_passive(args: argparse.Namespace) -> None:
    """Plot MuJoCo's passive force-length curves for κ ∈ {0.5, 1, 2} on a few MyoLeg muscles."""
    from coevo.morphology.triad import muscle_names
    from coevo.results.figures import passive_curves, passive_plot
    from coevo.sim.myoleg import load_model

    model = load_model()
    names = set(muscle_names(model))
    unknown = [m for m in args.muscles if m not in names]
    if unknown:
        raise ConfigError(f"--muscles: unknown muscle(s) {', '.join(unknown)}")
    curves = passive_curves(model, args.muscles)
    path = passive_plot(curves, Path(args.out) / "passive_kappa.png")
    figures: dict[str, Any] = {"plot": str(path), "muscles": {}}
    lines = [f"{'muscle':<12}{'kappa':>6}{'FP(L=1.1) N':>14}{'FP(L=1.3) N':>14}"]
    for name, by_kappa in curves.items():
        figures["muscles"][name] = {}
        for kappa, (lengths, force) in by_kappa.items():
            at = np.interp([1.1, 1.3], lengths, force)
            figures["muscles"][name][str(kappa)] = {"FP_1.1": at[0], "FP_1.3": at[1]}
            lines.append(f"{name:<12}{kappa:6.2f}{at[0]:14.2f}{at[1]:14.2f}")
    lines.append(f"wrote {path}")
    _emit(args, figures, "\n".join(lines))


def cmd_config(args: argparse.Namespace) -> None:
    """Validate a config and print the effective values (or list the shipped configs)."""
    if args.list:
        from coevo.experiment import shipped_configs

        shipped = {name: _first_comment(path) for name, path in shipped_configs().items()}
        if args.json:
            print(json.dumps(shipped))
        else:
            print("\n".join(f"{name:<14}{text}" for name, text in shipped.items()))
        return
    cfg = _config(args)
    if args.json:
        print(json.dumps(to_dict(cfg)))
    else:
        import yaml

        print(yaml.safe_dump(to_dict(cfg), sort_keys=False), end="")


def _first_comment(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def cmd_bench(args: argparse.Namespace) -> None:
    """Benchmarks: ``coevo bench sim | train | learn | eval | sweep | study | render``; one function each."""
    if args.what == "learn":
        from coevo.rl.learn_bench import Entrant, run_learn_bench

        names = args.config or ["default", "legacy"]
        entrants = [Entrant(config_label(n), load(n, args.set or ())) for n in names]
        figures, text = run_learn_bench(entrants, args.env_steps, args.out)
    elif args.what == "train":
        from coevo.rl.bench import run_train_bench

        figures, text = run_train_bench(_config(args), args.iterations, args.rounds or 2, args.naive_envs)
    elif args.what == "eval":
        from coevo.rl.eval_bench import run_eval_bench

        figures, text = run_eval_bench(args.controller, args.episodes, args.rounds or 2)
    elif args.what == "render":
        from coevo.rl.render import run_render_bench

        _offscreen_gl()
        figures, text = run_render_bench(args.seconds, args.width, args.height)
    elif args.what == "study":
        from coevo.search.bench import run_study_bench

        figures, text = run_study_bench(_config(args), args.runs, args.run_iterations, args.seconds)
    elif args.what == "sweep":
        from coevo.search.bench import run_sweep_bench

        figures, text = run_sweep_bench(_config(args), args.generations, args.seconds)
    else:
        from coevo.sim.bench import run_sim_bench

        figures, text = run_sim_bench(
            envs=args.envs,
            threads=args.threads,
            seconds=args.seconds,
            task=args.task,
            rounds=args.rounds or 3,
            mix=args.mix,
        )
    _emit(args, figures, text)


def _check_resume(args: argparse.Namespace) -> None:
    """``--resume DIR`` runs the folder's own config: ``--config`` and ``--out`` would be ignored, so refuse them."""
    if args.config or args.out:
        raise ConfigError(f"--resume DIR continues that {args.command} with its own config: drop --config and --out")


def _run_folder(
    args: argparse.Namespace, default: Callable[[ExperimentConfig], Path]
) -> tuple[ExperimentConfig, str | Path]:
    """The config and folder of a run: ``--resume DIR`` (its own config) or ``--config/--set`` with ``--out``.

    The folder stays as given (a path or a URI such as ``s3://bucket/prefix``); the verb's layer resolves it.
    """
    if args.resume:
        from coevo.rl.train import resume_config

        _check_resume(args)
        return resume_config(args.resume, args.set or ()), args.resume
    cfg = _config(args)
    return cfg, args.out if args.out else default(cfg)


def cmd_train(args: argparse.Namespace) -> None:
    """SDE co-design training (or a baseline): progress on stderr, the summary and learned design on stdout."""
    from coevo.rl.train import default_run_dir, train

    cfg, run_dir = _run_folder(args, default_run_dir)
    result = train(cfg, run_dir, resume=bool(args.resume), stream=sys.stderr)
    design = result["design"]
    lines = [
        f"{result['method']} on {result['terrain']}: {result['iterations']} iterations, {result['env_steps']:,} env "
        f"steps, {result['wall_s']:.0f} s; last mean return {result['final_return']:.2f}",
        f"run folder: {result['run_dir']}",
    ]
    if design["dim"]:
        lines.append(f"learned design (mean z of the design policy), clipped L1 {design['clip_l1']:.4f}:")
        lines.append("z = " + ", ".join(f"{v:.3f}" for v in design["z"]))
        lines.append(f"{'group':<16}{'sigma':>8}{'nu':>8}{'kappa':>8}")
        lines += [f"{g:<16}{t['sigma']:8.3f}{t['nu']:8.3f}{t['kappa']:8.3f}" for g, t in design["groups"].items()]
    _emit(args, result, "\n".join(lines))


def _body(args: argparse.Namespace, ctl: Any) -> tuple[Any, str, Any]:
    """The body ``--design FILE`` or ``--z`` names (default: the controller's design policy mean).

    Returns its triads, a label for it, and its latent (None for a file).
    """
    from coevo.morphology.spaces import design_from_file

    if args.design and args.z:
        raise ConfigError("give --design FILE or --z, not both")
    if args.design == "policy":  # eval: the design policy picks each episode's body from its start state
        if ctl.design_policy is None:
            raise ConfigError(f"--design policy: {ctl.path} has no design policy")
        return None, "design policy per episode", None
    if args.design:
        return design_from_file(args.design, ctl.space), args.design, None
    z = _parse_z(args.z, ctl.space.dim) if args.z else ctl.default_z()
    source = "--z" if args.z else ("design policy mean" if ctl.space.dim else "unmodified body")
    return ctl.space.decode(z).triads, source, z


def _offscreen_gl() -> None:
    """Make sure MuJoCo renders headless.

    MuJoCo picks its OpenGL when imported (this CLI already did), so without ``MUJOCO_GL`` the command starts again
    with ``MUJOCO_GL=egl`` (Mesa's software EGL works without a GPU).
    """
    if "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = "egl"
        os.execv(sys.executable, [sys.executable, "-m", "coevo.cli", *sys.argv[1:]])


def cmd_report(args: argparse.Namespace) -> None:
    """The report page of training runs and sweeps: figures, summary table, frames of the best designs."""
    if args.frames < 0:  # before the imports below (pandas, matplotlib, torch: seconds)
        raise ConfigError(f"--frames must be >= 0, got {args.frames}")
    from coevo.analysis.report import report

    if args.frames:
        _offscreen_gl()
    out = args.out or str(Path(args.dirs[0]) / "report")
    result = report(args.dirs, out, args.frames, args.threshold)
    lines = [f"report of {result['runs']} runs: {result['page']}"]
    lines += [f"  {name}: {path}" for name, path in {**result["figures"], **result["frames"]}.items()]
    lines += [f"  missing: {m}" for m in result["missing"]]
    _emit(args, result, "\n".join(lines))


def cmd_render(args: argparse.Namespace) -> None:
    """An offscreen video of a controller walking with a body, and the gait metrics of that rollout."""
    _offscreen_gl()
    from coevo.rl.evaluate import load_controller
    from coevo.rl.render import check_gl, check_output, render
    from coevo.sim.terrain import check_terrain

    check_gl()
    if args.out:
        check_output(args.out, args.frames)  # before the controller loads
    terrain = check_terrain(args.terrain) if args.terrain else None
    ctl = load_controller(args.checkpoint)
    triads, source, _ = _body(args, ctl)
    if triads is None:
        raise ConfigError("--design policy picks a body per episode: coevo eval takes it, render needs one body")
    terrain = terrain or ctl.cfg.terrain
    out = args.out or str(Path(ctl.path).parent / f"render-{terrain}-seed{args.seed}.mp4")
    result = render(ctl, triads, terrain, out, args.seconds, args.fps, args.width, args.height, args.seed, args.policy,
                    args.frames)  # fmt: skip
    result.update(checkpoint=ctl.path, design=source, terrain=terrain, policy=args.policy)
    gait = "  ".join(f"{k} {v:.3g}" for k, v in result["gait"].items())
    shown = f"{result['fps']:.1f} fps" if "video" in result else "side by side"
    text = (
        f"{result.get('video') or result['image']}: {result['frames']} frames of {result['width']}x{result['height']}"
        f" {shown}, {result['seconds']:.2f} s ({result['end']}), {source} on {terrain}\ngait: {gait}"
    )
    _emit(args, result, text)  # fmt: skip


def cmd_eval(args: argparse.Namespace) -> None:
    """Deterministic evaluation of a checkpoint's controller on a body (default: the design policy's mean)."""
    if args.episodes < 1:  # before the imports below (torch, rsl-rl: seconds)
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    from coevo.rl.evaluate import evaluate, evaluate_in_myosuite, load_controller, record_evaluation
    from coevo.sim.terrain import terrain_spec

    terrain = terrain_spec(args.terrain) if args.terrain else None
    ctl = load_controller(args.checkpoint)
    if args.random_start:
        ctl = ctl.with_random_start()
    terrain = terrain or ctl.cfg.terrain
    triads, source, z = _body(args, ctl)
    if triads is None and args.in_myosuite:
        raise ConfigError("--in-myosuite needs one body: give --design FILE or --z, not --design policy")
    if args.policy == "sampled" and args.in_myosuite:
        raise ConfigError("--policy sampled runs in coevo's env only: drop --in-myosuite")
    run = evaluate_in_myosuite if args.in_myosuite else evaluate
    kwargs = {} if args.in_myosuite else {"threads": ctl.cfg.sim.threads}
    result = run(ctl, triads, terrain, args.episodes, args.seed, policy=args.policy, **kwargs)
    result.update(checkpoint=ctl.path, iteration=ctl.iteration, terrain=terrain, design=source,
                  simulator="myosuite" if args.in_myosuite else "coevo", policy=args.policy)  # fmt: skip
    result["recorded"] = str(record_evaluation(ctl, result, triads, z))
    gait = result["gait"] or {}
    lines = [
        f"{ctl.path} (iteration {ctl.iteration}) on {terrain}, {source}, {result['simulator']}: "
        f"{result['episodes']} episodes from seed {args.seed}",
        f"return {result['return_mean']:.3f} ± {result['return_std']:.3f}   length {result['length_mean']:.1f}   "
        f"fell {100 * result['fell_fraction']:.0f} %   diverged {result['diverged']}",
        f"{'seed':>6}{'terrain':>8}{'return':>12}{'length':>8}{'fell':>6}",
    ]
    lines += [f"{e['seed']:>6}{e['terrain']:>8}{e['return']:>12.3f}{e['length']:>8.0f}{e['fell']:>6.0f}"
              for e in result["per_episode"]]  # fmt: skip
    if len(result["per_terrain"]) > 1:
        lines += [f"{k:>8}: return {v['return_mean']:.3f} over {v['episodes']} episodes, length "
                  f"{v['length_mean']:.1f}, fell {100 * v['fell_fraction']:.0f} %"
                  for k, v in result["per_terrain"].items()]  # fmt: skip
    if gait:
        lines.append("gait: " + "  ".join(f"{k} {v:.3g}" for k, v in gait.items()))
    lines.append(f"recorded: {result['recorded']} (the evaluations table)")
    _emit(args, result, "\n".join(lines))


def cmd_sweep(args: argparse.Namespace) -> None:
    """CMA-ES over the design space on Ray: progress on stderr, the summary and best design on stdout."""
    if args.submit:
        from coevo.search.submit import submit

        if args.local:
            raise ConfigError("--submit sends the sweep to a cluster; --local runs it here: choose one")
        if args.resume:
            _check_resume(args)
        cfg = None if args.resume else _config(args)
        overrides = tuple(args.set or ()) if args.resume else ()
        raise SystemExit(submit(cfg, args.out, args.address, args.resume, overrides, stream=sys.stderr))
    from coevo.search.driver import default_run_dir, sweep

    cfg, run_dir = _run_folder(args, default_run_dir)
    address = None if args.local else args.address
    result = sweep(cfg, run_dir, resume=bool(args.resume), stream=sys.stderr, address=address)
    best = result["best"] or {}
    lines = [
        f"sweep {result['method']} on {result['terrain']}: {result['generations']} generations, "
        f"{result['env_steps']:,} env steps, {result['wall_s']:.0f} s"
        + (" (interrupted)" if result["interrupted"] else ""),
        f"run folder: {result['run_dir']}  (controller: {result['controller']})",
    ]
    if best:
        lines.append(f"best design: fitness {best['fitness']:.2f} (generation {best['generation']}), best_design.json")
    _emit(args, result, "\n".join(lines))
    if result["interrupted"]:
        raise SystemExit(130)  # Ctrl-C: the candidates in flight were recorded; --resume continues


def cmd_final(args: argparse.Namespace) -> None:
    """An entrant's final body: fine-tuned from the same start controller for a fixed budget, then evaluated."""
    from coevo.search.final import describe, final

    row = final(_config(args), args.source, args.out, args.iterations, args.episodes, args.seed, args.label,
                args.controller, args.finetunes, args.body)  # fmt: skip
    _emit(args, row, describe(row))


def cmd_replay(args: argparse.Namespace) -> None:
    """A sweep's candidate bodies under one frozen controller: how much its generation means move with bodies alone."""
    from coevo.analysis.replay import describe, replay, replay_summary

    table = replay(args.sweep, args.controller, args.generations, stream=sys.stderr)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        table.to_parquet(args.out, index=False)
    summary = replay_summary(table)
    _emit(args, summary, describe(summary))


def cmd_study(args: argparse.Namespace) -> None:
    """A grid of training runs and sweeps as Ray tasks into one results root: progress on stderr, summary on stdout."""
    from coevo.search.study import study_command

    if args.local and args.address:
        raise ConfigError("--local runs the study here; --address joins a cluster: choose one")
    if bool(args.study) == bool(args.resume):
        raise ConfigError("give a STUDY (a file or a shipped study's name), or --resume ROOT, not both")
    if args.resume and args.out:
        raise ConfigError("--resume ROOT continues that study in ROOT: drop --out")
    if args.submit:
        from coevo.search.study import load_study
        from coevo.search.submit import submit_study

        if args.local:
            raise ConfigError("--submit sends the study to a cluster; --local runs it here: choose one")
        study = None if args.resume else load_study(args.study)
        raise SystemExit(submit_study(study, args.out, args.address, args.resume, stream=sys.stderr))
    result, text = study_command(args.study, args.out, args.resume, None if args.local else args.address,
                                 plan_only=args.plan, stream=sys.stderr, with_estimate=args.estimate)  # fmt: skip
    _emit(args, result, text)
    if result.get("interrupted"):
        raise SystemExit(130)


def _common(p: argparse.ArgumentParser, config: bool = True, many_configs: bool = False) -> None:
    if config:
        p.add_argument(
            "--config",
            action="append" if many_configs else "store",
            help="YAML config file or a shipped config's name (default: default); A+B lays B over A (fixed+sac)",
        )
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (repeatable)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object on stdout")


def cmd_ship(args: argparse.Namespace) -> None:
    """A maintainer's verb: a run's newest checkpoint, its basis and a manifest into ``coevo/models/<name>/``."""
    from coevo.rl.shipped import manifest, ship

    folder = ship(args.run, args.name)
    facts = manifest(args.name)
    size = sum(p.stat().st_size for p in folder.iterdir())
    text = (
        f"shipped {args.name}: {folder} ({size / 1e6:.1f} MB), {facts['method']} on {facts['terrain']}, seed "
        f"{facts['seed']}, {facts['env_steps']:,} env steps, training return {facts['training_return']:.1f}"
    )
    _emit(args, {**facts, "folder": str(folder), "bytes": size}, text)


def _body_args(p: argparse.ArgumentParser) -> None:
    """A controller and a body, as :func:`_body` reads them (``coevo eval``, ``coevo render``)."""
    p.add_argument(
        "checkpoint",
        help="a checkpoint file, a run folder (its newest checkpoint; a sweep's shared/), or a shipped controller "
        "by name (coevo/models/: sde, fixed; sde-gaussian, fixed-gaussian from before synergies)",
    )
    p.add_argument("--design", help="JSON file with 'z' (learned_design.json, best_design.json) or per-muscle "
                   "'triads'; eval: 'policy', the design policy's mean body at each episode's start state")  # fmt: skip
    p.add_argument("--z", help="latent design values separated by commas")
    p.add_argument(
        "--terrain",
        help="walk | rough | hilly | stair, or (eval) a mix such as walk:0.5+stair:0.5, its "
        "episodes split over it (default: the checkpoint's)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="coevo", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"coevo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, fn: Callable[[argparse.Namespace], None], help: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(fn=fn)
        return p

    p = add("basis", cmd_basis, "offline phase: PCA of muscle lengths under random excitation")
    _common(p)
    p.add_argument("--out", help="output folder (default: the folder of design.basis)")
    p.add_argument("--force", action="store_true", help="replace an existing basis")
    p.add_argument("--if-missing", action="store_true", help="do nothing when the basis exists (make sweep)")

    p = add("design", cmd_design, "decode a latent design z and print its per-group triads")
    _common(p)
    p.add_argument("--z", help="latent values separated by commas (default: zeros)")

    p = add("rollout", cmd_rollout, "run the configured task with a design under a fixed policy (debugging)")
    _common(p)
    p.add_argument("--z", help="latent design values separated by commas (default: zeros, the unmodified body)")
    p.add_argument("--design", help="design JSON with 'z' (learned_design.json, best_design.json)")
    p.add_argument("--steps", type=int, default=300, help="control steps (10 ms each)")
    p.add_argument("--policy", default="random", help="random | zero | a constant excitation in [0, 1]")

    p = add("train", cmd_train, "SDE co-design training (or a baseline) with rsl-rl PPO")
    _common(p)
    p.add_argument("--out", help="run folder (default: results/<experiment>/<terrain>-seed<seed>-<time>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its newest checkpoint")

    p = add("sweep", cmd_sweep, "CMA-ES over the design latent on Ray, workers fine-tuning a shared controller")
    _common(p)
    p.add_argument("--out", help="sweep folder (default: results/sweep-<method>/<terrain>-seed<seed>-<time>)")
    p.add_argument("--resume", metavar="DIR", help="continue the sweep in DIR after its last complete generation")
    p.add_argument("--local", action="store_true", help="start Ray on this machine (loopback), ignoring RAY_ADDRESS")
    p.add_argument("--address", help="Ray cluster to join, or with --submit its dashboard (default: RAY_ADDRESS)")
    p.add_argument(
        "--submit", action="store_true", help="submit the sweep as a Ray job to the cluster and follow its logs"
    )

    p = add("final", cmd_final, "fine-tune a start controller on an entrant's final body and evaluate it")
    _common(p)
    p.add_argument("source", help="a sweep folder (best design), a train run or checkpoint (design policy mean), a "
                   "design JSON (in --config's space), 'unmodified', or 'start' (the start controller's own "
                   "body)")  # fmt: skip
    p.add_argument("--controller", help="start controller (default: sweep.controller, else the shipped one that fits)")
    p.add_argument("--iterations", type=int, help="fine-tuning PPO iterations on the body (default: 50 for a PPO "
                   "start controller, 0 for a SAC one, which is scored as it is)")  # fmt: skip
    p.add_argument("--episodes", type=int, default=8, help="evaluation episodes (of sweep.eval_policy)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fine-tuning and of the first episode")
    p.add_argument("--finetunes", type=int, default=1, help="fine-tunings, each with its own seed; the row is "
                   "their mean (default: 1)")  # fmt: skip
    p.add_argument(
        "--body",
        choices=SWEEP_BODIES,
        default=DEFAULT_BODY,
        help="a sweep's final body: the highest fitness it saw (best_design.json, the default) or CMA-ES's mean "
        "after its last generation (mean_design.json)",
    )
    p.add_argument("--label", help="the entrant's name in the finals table (default: <kind>-<method>[-mean])")
    p.add_argument("--out", default="results/final", help="folder of the finals table (a path or URI)")

    p = add("replay", cmd_replay, "a sweep's candidate bodies under one frozen controller (the bodies' share of its "
            "generation means)")  # fmt: skip
    _common(p, config=False)
    p.add_argument("sweep", help="a sweep folder")
    p.add_argument("--controller", required=True, help="the frozen controller: a checkpoint, run folder or shipped "
                   "name (the sweep's start controller replays its generation 0's return_before)")  # fmt: skip
    p.add_argument("--generations", type=int, help="replay only the first N generations")
    p.add_argument("--out", help="write the rows (one per body) to this Parquet file")

    p = add("study", cmd_study, "a grid of training runs and sweeps (a study file) as Ray tasks, resumable")
    p.add_argument(
        "study",
        nargs="?",
        help="a study file, or a shipped study (coevo/studies/: compare, debug, paper, small, terrains, universal)",
    )
    p.add_argument("--out", help="the study's results root, a path or a URI (default: results/study-<name>)")
    p.add_argument("--resume", metavar="ROOT", help="finish the study stored in ROOT (skips complete runs)")
    p.add_argument("--local", action="store_true", help="start Ray on this machine (loopback), ignoring RAY_ADDRESS")
    p.add_argument("--address", help="Ray cluster to join, or with --submit its job API (default: RAY_ADDRESS)")
    p.add_argument("--submit", action="store_true", help="submit it as a Ray job to the cluster; follow its logs")
    p.add_argument("--plan", action="store_true", help="list the runs and their budgets; run nothing")
    p.add_argument("--estimate", action="store_true", help="with --plan: hours and dollars, from a 1 s measurement")
    _common(p, config=False)

    p = add("report", cmd_report, "an HTML page of figures and tables for training runs and sweeps")
    p.add_argument("dirs", nargs="+", help="run folders, sweep folders or any folder above them (paths or URIs)")
    p.add_argument("--out", help="folder for index.html, the PNGs, summary.md and summary.csv (default: DIR/report)")
    p.add_argument("--frames", type=int, default=3, help="frames of each run's best design walking (0: none)")
    p.add_argument("--threshold", type=float, help="return for the env-steps-to-threshold column (default: half "
                   "the best final return)")  # fmt: skip
    _common(p, config=False)

    p = add("render", cmd_render, "offscreen video of a controller walking with a body, with its gait metrics")
    _body_args(p)
    p.add_argument("--seconds", type=float, default=5.0, help="length of the rollout (it stops at a fall)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the video")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument(
        "--policy",
        choices=DETERMINISTIC_POLICIES,
        default="mean",
        help="how the controller acts: its mean, or the excitation its noise applies on average",
    )
    p.add_argument("--seed", type=int, default=0, help="the env's seed (its terrain)")
    p.add_argument("--out", help="video file, .mp4 or .gif (default: <run>/render-<terrain>-seed<seed>.mp4); a .jpg or "
                   ".png one is a still: --frames frames side by side")  # fmt: skip
    p.add_argument("--frames", type=int, default=8, help="frames of a still (.jpg/.png --out), evenly over the rollout")
    _common(p, config=False)

    p = add("eval", cmd_eval, "deterministic evaluation of a trained controller on a body")
    _body_args(p)
    p.add_argument("--episodes", type=int, default=8, help="episodes, env i seeded seed + i")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--in-myosuite", action="store_true", help="run the episodes in MyoSuite's own gym env instead")
    p.add_argument("--random-start", action="store_true",
                   help="start the episodes from MyoSuite's 'random' reset (task.random_start) instead of its one "
                        "'init' state")  # fmt: skip
    p.add_argument("--policy", choices=POLICIES, default="mean",
                   help="how the controller acts: its mean; sampled, as PPO's rollouts do, with its exploration "
                        "noise (seeded by --seed); expected, the excitation that noise applies on average")  # fmt: skip
    _common(p, config=False)

    p = add("ship", cmd_ship, "copy a training run's newest checkpoint into the package as a shipped controller")
    p.add_argument("run", help="a coevo train run folder")
    p.add_argument("name", help="the controller's name (coevo eval NAME, coevo render NAME)")
    _common(p, config=False)

    p = add("passive", cmd_passive, "plot passive force-length curves for kappa in {0.5, 1, 2}")
    _common(p, config=False)
    p.add_argument("--muscles", nargs="+", default=["soleus_r", "gaslat_r", "recfem_r", "tibant_r"])
    p.add_argument("--out", default="results/figures", help="output folder")

    p = add("config", cmd_config, "validate a config and print the effective values")
    _common(p)
    p.add_argument("--list", action="store_true", help="list the shipped configs")

    p = add("bench", cmd_bench, "benchmarks: `coevo bench sim | train | learn | eval | sweep | study | render`")
    p.add_argument("what", choices=["sim", "train", "learn", "eval", "sweep", "study", "render"],
                   help="what to benchmark")  # fmt: skip
    p.add_argument("--rounds", type=int, help="rounds over all rows; each row keeps its best (sim: 3, train: 2)")
    g = p.add_argument_group("sim")
    g.add_argument("--envs", type=int, nargs="+", default=[1, 16, 64], help="batch sizes N")
    g.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="thread counts")
    g.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    g.add_argument("--task", default="walk", help="terrain of the VecEnv")
    g.add_argument("--mix", default="walk:1+rough:1+hilly:1+stair:1",
                   help="mixed-terrain rows: each terrain of this mix alone, then mixed (a name: none)")  # fmt: skip
    g = p.add_argument_group("train (the config's sim, task and train sections: --config, --set)")
    g.add_argument("--iterations", type=int, default=4, help="measured iterations per round (after one warm-up)")
    g.add_argument("--naive-envs", type=int, default=16, help="MyoSuite envs of the naive loop")
    g = p.add_argument_group(
        "learn (--config more than once: default, then legacy, today's settings before the levers)"
    )
    g.add_argument("--env-steps", type=int, default=500_000, help="budget of each config")
    g.add_argument("--out", default="results/bench-learn", help="folder of the runs (<out>/<config name>/)")
    g = p.add_argument_group("eval")
    g.add_argument("--controller", default="sde", help="a checkpoint, run folder or shipped controller's name")
    g.add_argument("--episodes", type=int, default=8, help="episodes of each evaluation")
    g = p.add_argument_group("sweep (the config's sweep section; --seconds for raw mj_step)")
    g.add_argument("--generations", type=int, default=3, help="generations per sweep, the first a warm-up")
    g = p.add_argument_group("study (the config's runs by hand, then as a study; --seconds for raw mj_step)")
    g.add_argument("--runs", type=int, default=2, help="training runs, one CPU each")
    g.add_argument("--run-iterations", type=int, default=40, help="iterations of each run")
    g = p.add_argument_group("render (--seconds per measurement)")
    g.add_argument("--width", type=int, default=640)
    g.add_argument("--height", type=int, default=480)
    _common(p, many_configs=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``coevo`` console script."""
    args = build_parser().parse_args(argv)
    try:
        args.fn(args)
    except InputError as err:  # the user's input: one line; anything else is a bug and keeps its traceback
        print(f"coevo {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"coevo {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
