"""``coevo study``: a grid of training runs and sweeps as Ray tasks, resumable, into one results root.

A study file (YAML; shipped ones in ``coevo/studies/``) names a base config, overrides for every run, and the runs:
grids over config keys (every combination is one run) and named extra rows. ``design`` in a grid or a row names a
shipped config (or a file) whose changes from the defaults are laid over the base (``design: [sde, fixed,
direct]``); every other key is a dotted config key. A run's ``kind`` is ``train`` (``coevo train``), ``sweep``
(``coevo sweep``) or, in a study with a ``final:`` step, ``start``: no search, only that step on the start
controller's own body (the reference a comparison's searches must beat). Everything is validated before any run
starts.

Each run is a Ray task taking its CPUs (a training run's sim threads; a sweep's workers come as its own actors), so
a cluster packs runs by its resources. A run's folder under the root is named from its grid cell, and the study's
plan (every run's effective config) is stored in the root, so running the study again, or ``--resume ROOT``,
finds its runs: complete ones are skipped, partial ones continue from their newest checkpoint as ``coevo train
--resume`` does (the rows after it are redone, never duplicated). A run whose attempt fails (its worker killed, its
node lost, an error) is tried again up to ``attempts`` times, then recorded failed; the others go on. The
``runs`` table (``<root>/runs/<run id>.parquet``, one file per run, replaced as its state changes) is the
study's index.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import re
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Any, TextIO

import yaml

from coevo.config import ConfigError, from_dict, to_dict
from coevo.errors import InputError
from coevo.experiment import DEFAULT_BODY, SWEEP_BODIES, ExperimentConfig, changes, load, method_name, resolve_layers
from coevo.location import Location, is_uri
from coevo.results.store import load as load_table
from coevo.results.store import write_part
from coevo.sim.terrain import terrain_spec

PLAN = "study-plan.json"
PLAN_FORMAT = 1
KINDS = ("train", "sweep", "start")  # start: no search, the final step alone on the start controller's own body
_STUDY_KEYS = {"name", "description", "base", "set", "kind", "budget", "attempts", "parallel", "grid", "grids", "runs",
               "final"}  # fmt: skip
_FINAL_KEYS = {"iterations", "episodes", "controller", "terrain", "finetunes", "body"}
_GRID_KEYS = {"name", "axes", "kind", "budget", "set", "prefix"}
_ROW_KEYS = {"name", "design", "kind", "budget", "set"}


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One run of a study: its id (its folder's name), grid cell, kind, budget and effective config."""

    run_id: str
    group: str  # the grid (or "runs" for a named row) it comes from
    cell: dict[str, Any]
    kind: str  # train | sweep | start (the final step alone, on the start controller's own body)
    cfg: ExperimentConfig

    @property
    def budget(self) -> int:
        """Env steps the run is given (a train run's iterations times its batch, a sweep's env-step budget)."""
        if self.kind == "start":
            return 0  # it searches nothing: its final step is every run's
        if self.kind == "train":
            t = self.cfg.train
            return t.total_iterations(self.cfg.sim.num_envs) * t.steps_per_env * self.cfg.sim.num_envs
        sw = self.cfg.sweep
        if sw.env_steps is not None:
            return sw.env_steps
        return 0  # a sweep by generations: its env steps are known once it ran

    @property
    def cpus(self) -> int:
        """CPUs the run's task asks Ray for: a training (or start) run's threads; none for a sweep's driver."""
        if self.kind != "sweep":
            return max(self.cfg.sim.threads, self.cfg.train.learn_threads)
        return 0  # its workers are actors asking for their own CPUs; a driver holding one could starve them

    @property
    def cost(self) -> int:
        """CPUs the run keeps busy: a training (or start) run's, or a sweep's workers'."""
        if self.kind != "sweep":
            return self.cpus
        return self.cfg.sweep.workers * self.cfg.sweep.worker_cpus

    @property
    def seed(self) -> int:
        """The run's seed (``sweep.seed`` for a sweep, else ``train.seed``)."""
        return self.cfg.sweep.seed if self.kind == "sweep" else self.cfg.train.seed

    def to_plan(self) -> dict[str, Any]:
        """The run as the study's stored plan holds it."""
        return {"run_id": self.run_id, "group": self.group, "cell": self.cell, "kind": self.kind,
                "config": to_dict(self.cfg)}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class FinalStep:
    """A study's ``final:`` step: each run's final body fine-tunes the same start controller, then is evaluated.

    It is :func:`coevo.search.final.final` on the run's folder (a sweep's best design, a training run's design
    policy mean, a fixed run's unmodified body), with the run's seed, into the study root's ``finals`` table.
    """

    iterations: int | None = None  # None: 50 PPO iterations for a PPO start controller, 0 for SAC's (final.final)
    episodes: int = 8
    controller: str | None = None  # a checkpoint, run folder or shipped name (None: sweep.controller, else shipped)
    terrain: str | None = None  # the ground (a terrain or a mix) every final body meets (None: each run's own)
    finetunes: int = 1  # fine-tunings per final body, each with its own seed: the row is their mean
    body: str = DEFAULT_BODY  # a sweep's final body: best (the highest fitness seen) | mean (CMA-ES's at the end)


def _final_step(value: Any, where: str) -> FinalStep | None:
    if value is None:
        return None
    tree = _mapping(value, f"{where}: final")
    _check_keys(tree, _FINAL_KEYS, f"{where}: final")
    step = FinalStep(**tree)
    for key, least in (("iterations", 0), ("episodes", 1), ("finetunes", 1)):
        got = getattr(step, key)
        if key == "iterations" and got is None:
            continue
        if not isinstance(got, int) or isinstance(got, bool) or got < least:
            raise ConfigError(f"{where}: final.{key} must be an integer >= {least}, got {got!r}")
    if step.body not in SWEEP_BODIES:
        raise ConfigError(f"{where}: final.body must be one of {', '.join(SWEEP_BODIES)}, got {step.body!r}")
    if step.controller is not None:
        from coevo.rl.shipped import resolve_controller

        try:
            resolve_controller(step.controller)
        except InputError as err:
            raise ConfigError(f"{where}: final.controller: {err}") from None
    if step.terrain is not None:
        try:
            step = dataclasses.replace(step, terrain=terrain_spec(step.terrain))  # one canonical text in the plan
        except InputError as err:
            raise ConfigError(f"{where}: final.terrain: {err}") from None
    return step


@dataclasses.dataclass(frozen=True)
class Study:
    """A validated study: its name, attempts per run and runs in order."""

    name: str
    attempts: int
    runs: tuple[StudyRun, ...]
    source: str  # the study file's text, kept in the root beside the plan
    parallel: int | None = None  # CPUs' worth of runs in flight at most (None: the cluster's CPUs now)
    final: FinalStep | None = None  # every run's final body through `coevo final` once the run is complete

    def to_plan(self) -> dict[str, Any]:
        """The study as stored in its root (``study-plan.json``)."""
        return {"format": PLAN_FORMAT, "name": self.name, "attempts": self.attempts, "parallel": self.parallel,
                "final": None if self.final is None else dataclasses.asdict(self.final),
                "runs": [r.to_plan() for r in self.runs]}  # fmt: skip


# -- study files -------------------------------------------------------------------------------------------------
def shipped_studies() -> dict[str, Path]:
    """Studies shipped in ``coevo/studies/``, by name (``paper``, ``debug``)."""
    folder = Path(str(resources.files("coevo") / "studies"))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def resolve_study(name_or_path: str | Path) -> Path:
    """A study file, or the name of a shipped study."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_studies()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise ConfigError(f"study file not found: {name_or_path} (shipped studies: {', '.join(shipped)})")


def _slug(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "+".join(_slug(v) for v in value)
    text = Path(value).stem if isinstance(value, str) and value.endswith((".yaml", ".yml")) else str(value)
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", text)


def cell_id(cell: dict[str, Any]) -> str:
    """A run's folder name from its grid cell: ``design=sde, terrain=walk, train.seed=0`` is ``sde-walk-seed0``."""
    parts = []
    for key, value in cell.items():
        if key in ("design", "terrain"):
            parts.append(_slug(value))
        else:
            parts.append(f"{key.rsplit('.', 1)[-1]}{_slug(value)}")
    return "-".join(parts)


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a mapping, got {value!r}")
    return value


def _check_keys(tree: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(tree) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}'; allowed: {', '.join(sorted(allowed))}")


def _resolve_ref(value: Any, folder: Path, what: str, where: str) -> str:
    """A config a study names (``base``, a cell's ``design``): a file beside the study, a shipped name, or ``A+B``."""
    if not isinstance(value, str):
        raise ConfigError(f"{where}: {what} must name a shipped config or a file, got {value!r}")
    if (folder / value).is_file():
        return str(folder / value)
    ref = "+".join(str(folder / part) if (folder / part).is_file() else part for part in value.split("+"))
    try:
        resolve_layers(ref)
    except ConfigError:
        raise ConfigError(f"{where}: {what} {value!r} is not a shipped config or a file") from None
    return ref


def load_study(name_or_path: str | Path) -> Study:
    """Read and validate a study file (or shipped study); every run's config is built, so errors come first.

    Each error is one line naming the study and the cell: an unknown key or a wrong value in any cell, an unknown
    shipped config, an empty grid, a cell that appears twice.
    """
    path = resolve_study(name_or_path)
    text = path.read_text()
    if path.suffix == ".json":  # a resolved plan (a study root's, or the one `--submit` sends with the job)
        try:
            plan = json.loads(text)
            runs = tuple(_plan_runs(plan, Location.of(path)))
            return Study(plan["name"], int(plan["attempts"]), runs, "", plan.get("parallel"), _plan_final(plan))
        except (ValueError, KeyError, TypeError) as err:
            raise ConfigError(f"{path}: damaged study plan ({type(err).__name__}: {err})") from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"study file {path} is not valid YAML: {str(err).splitlines()[0]}") from None
    where = f"study {path.stem}"
    tree = _mapping(tree, where)
    _check_keys(tree, _STUDY_KEYS, where)
    name = str(tree.get("name", path.stem))
    where = f"study {name}"
    folder = path.parent
    base = tree.get("base", "default")
    base_file = _resolve_ref(base, folder, "base", where)
    common = _mapping(tree.get("set"), f"{where}: set")
    attempts = tree.get("attempts", 2)
    if not isinstance(attempts, int) or isinstance(attempts, bool) or attempts < 1:
        raise ConfigError(f"{where}: attempts must be an integer >= 1, got {attempts!r}")
    parallel = tree.get("parallel")
    if parallel is not None and (not isinstance(parallel, int) or isinstance(parallel, bool) or parallel < 1):
        raise ConfigError(f"{where}: parallel must be an integer >= 1 (CPUs of runs in flight), got {parallel!r}")
    final_step = _final_step(tree.get("final"), where)
    if "grid" in tree and "grids" in tree:
        raise ConfigError(f"{where}: give 'grid' (one) or 'grids' (a list), not both")
    grids = [{"name": "grid", "axes": tree["grid"]}] if "grid" in tree else tree.get("grids") or []
    if not isinstance(grids, list):
        raise ConfigError(f"{where}: grids must be a list of {{name, axes, kind, budget, set}}")
    rows = tree.get("runs") or []
    if not isinstance(rows, list):
        raise ConfigError(f"{where}: runs must be a list of {{name, design, kind, budget, set}}")

    specs: list[tuple[str, str, dict[str, Any], str, Any, dict[str, Any]]] = []  # id, group, cell, kind, budget, set
    for n, grid in enumerate(grids):
        gwhere = f"{where}: grid {n + 1}"
        grid = _mapping(grid, gwhere)
        _check_keys(grid, _GRID_KEYS, gwhere)
        group = str(grid.get("name", f"grid{n + 1}"))
        gwhere = f"{where}: grid {group}"
        axes = _mapping(grid.get("axes"), f"{gwhere}: axes")
        if not axes:
            raise ConfigError(f"{gwhere}: empty grid (no axes)")
        prefix = _slug(grid.get("prefix", ""))  # two grids over the same cells (a train and a sweep grid) differ by it
        for key, values in axes.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(f"{gwhere}: axis {key!r} needs a non-empty list of values, got {values!r}")
        for combo in itertools.product(*axes.values()):
            cell = dict(zip(axes, combo, strict=True))
            specs.append((prefix + cell_id(cell), group, cell, grid.get("kind"), grid.get("budget"),
                          _mapping(grid.get("set"), f"{gwhere}: set")))  # fmt: skip
    for n, row in enumerate(rows):
        rwhere = f"{where}: run {n + 1}"
        row = _mapping(row, rwhere)
        _check_keys(row, _ROW_KEYS, rwhere)
        if not row.get("name"):
            raise ConfigError(f"{rwhere}: a named run needs a 'name'")
        cell = {"design": row["design"]} if "design" in row else {}
        extra = _mapping(row.get("set"), f"{rwhere}: set")
        specs.append((_slug(row["name"]), "runs", {**cell, **extra}, row.get("kind"), row.get("budget"), {}))
    if not specs:
        raise ConfigError(f"{where}: no runs (give a grid, grids or runs)")

    seen: dict[str, str] = {}
    runs = []
    for run_id, group, cell, kind, budget, extra in specs:
        cwhere = f"{where}: run {run_id} ({', '.join(f'{k}={v}' for k, v in cell.items())})"
        if run_id in seen:
            raise ConfigError(f"{cwhere}: appears twice (in {seen[run_id]} and {group})")
        seen[run_id] = group
        kind = kind or tree.get("kind", "train")
        if kind not in KINDS:
            raise ConfigError(f"{cwhere}: kind must be one of {', '.join(KINDS)}, got {kind!r}")
        if budget is None and kind == tree.get("kind", "train"):
            budget = tree.get("budget")  # the study's budget is for runs of the study's kind
        if kind == "start" and final_step is None:
            raise ConfigError(f"{cwhere}: a start run is the final step alone on the start body; give final:")
        if kind == "start" and budget is not None:
            raise ConfigError(f"{cwhere}: a start run has no budget (it searches nothing; final: sets its step)")
        if budget is not None and (not isinstance(budget, int) or isinstance(budget, bool) or budget < 1):
            raise ConfigError(f"{cwhere}: budget must be a positive number of env steps, got {budget!r}")
        values = dict(common)
        values.update(extra)
        if "design" in cell:
            values.update(changes(_resolve_ref(cell["design"], folder, "design", cwhere)))
        values.update({k: v for k, v in cell.items() if k != "design"})
        if budget is not None:
            values[f"{kind}.env_steps"] = budget
        try:
            cfg = load(base_file, values=values)
        except ConfigError as err:
            raise ConfigError(f"{cwhere}: {err}") from None
        runs.append(StudyRun(run_id, group, cell, kind, cfg))
    return Study(name, attempts, tuple(runs), text, parallel, final_step)


# -- the root: plan and runs table ------------------------------------------------------------------------------
def _plan_runs(plan: dict[str, Any], where: Location) -> list[StudyRun]:
    if plan.get("format") != PLAN_FORMAT:
        raise InputError(f"{where}: study plan format {plan.get('format')}, this coevo reads {PLAN_FORMAT}")
    return [StudyRun(r["run_id"], r["group"], r["cell"], r["kind"], from_dict(ExperimentConfig, r["config"]))
            for r in plan["runs"]]  # fmt: skip


def _plan_final(plan: dict[str, Any]) -> FinalStep | None:
    return None if plan.get("final") is None else FinalStep(**plan["final"])


def read_plan(root: str | Path | Location) -> Study:
    """The study stored in a results root (``--resume ROOT``)."""
    root = Location.of(root)
    path = root / PLAN
    if not path.is_file():
        raise InputError(f"--resume {root}: no {PLAN} there (not a study root)")
    try:
        plan = json.loads(path.read_text())
        runs = _plan_runs(plan, path)
    except (ValueError, KeyError, TypeError) as err:
        raise InputError(f"{path}: damaged study plan ({type(err).__name__}: {err})") from None
    source = (root / "study.yaml").read_text() if (root / "study.yaml").is_file() else ""
    return Study(plan["name"], int(plan["attempts"]), tuple(runs), source, plan.get("parallel"), _plan_final(plan))


def _merge_plan(study: Study, stored: Study | None, root: Location) -> Study:
    """The study to run in ``root``: a root holding this study already keeps its runs; a changed run is refused.

    ``stored`` is the root's plan (:func:`read_plan`), None for a new root.
    """
    if stored is None:
        return study
    ours = {r.run_id: r for r in study.runs}
    for old in stored.runs:
        new = ours.get(old.run_id)
        if new is not None and (to_dict(new.cfg) != to_dict(old.cfg) or new.kind != old.kind):
            raise ConfigError(
                f"{root}: run {old.run_id} is stored with another config than this study gives it; "
                "continue the stored study with --resume ROOT, or choose another --out"
            )
    kept = [r for r in stored.runs if r.run_id not in ours]  # runs of an earlier version of the study stay listed
    return dataclasses.replace(study, runs=(*kept, *study.runs))


def _archive_finals(root: Location) -> Location:
    """Move the root's finals table below ``_finals-<n>/`` (the first free n), out of the table a report reads.

    A folder whose name starts with ``_`` is skipped by every load of the root (as pyarrow skips it), and
    ``coevo.results.load(root / "_finals-<n>", "finals")`` reads the table as it was.
    """
    n = 1
    while (root / f"_finals-{n}").files("finals/*.parquet"):
        n += 1
    archive = root / f"_finals-{n}"
    (archive / "finals").mkdir()
    for part in root.files("finals/*.parquet"):
        (archive / "finals" / part.name).write_bytes(part.read_bytes())  # a copy first: a crash here loses no row
        part.delete()
    return archive


def _row(study: Study, run: StudyRun, root: Location, status: str, **fields: Any) -> dict[str, Any]:
    from coevo.rl.train import code_version, config_hash

    return {
        "experiment": study.name,
        "run_id": run.run_id,
        "method": method_name(run.cfg),
        "terrain": run.cfg.terrain,
        "seed": run.seed,
        "group": run.group,
        "cell": json.dumps(run.cell),
        "kind": run.kind,
        "status": status,
        "attempts": fields.get("attempts", 0),
        "node": fields.get("node", ""),
        "wall_s": fields.get("wall_s", math.nan),
        "env_steps": int(fields.get("env_steps", 0)),
        "budget": run.budget,
        "final_return": fields.get("final_return", math.nan),
        "final_body_return": fields.get("final_body_return", math.nan),
        "folder": str(root / run.run_id),
        "error": fields.get("error", ""),
        "code_version": code_version(),
        "config_hash": config_hash(run.cfg),
        "platform": fields.get("platform", ""),
    }


def runs_table(root: str | Path | Location) -> Any:
    """The study's ``runs`` table (a DataFrame, one row per run), empty when none was written yet."""
    import pandas as pd

    root = Location.of(root)
    return load_table(root, "runs") if root.files("runs/*.parquet") else pd.DataFrame()


# -- one run, on a Ray worker -----------------------------------------------------------------------------------
def execute(
    kind: str, cfg_tree: dict[str, Any], folder: str, final_step: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Run (or continue) one study run in ``folder`` (a path or URI); returns its figures.

    A training run with a checkpoint continues from it; one that has none (an attempt killed before its first
    checkpoint) starts again, its partial rows dropped first. A sweep continues after its last generation. With a
    ``final_step`` (:class:`FinalStep` as a dict), the complete run's final body then goes through ``coevo final``
    into the root's ``finals`` table (done again whole if an attempt died in it); a start run is that step alone,
    on the start controller's own body.
    """
    from coevo.rl.train import host_platform, train
    from coevo.search.driver import STATE, sweep

    os.environ.pop("WORLD_SIZE", None)  # else rsl-rl turns on multi-GPU mode
    cfg = from_dict(ExperimentConfig, cfg_tree)
    where = Location.of(folder)
    start = time.perf_counter()
    if kind == "start":  # no search: its figures are the final step's (load_study refuses one without it)
        figures: dict[str, Any] = {"env_steps": 0}
    elif kind == "train":
        resume = bool(where.files("model_*.pt"))
        if not resume:
            for stale in where.files("training/*.parquet"):
                stale.delete()
        result = train(cfg, where, resume=resume, stream=sys.stderr)
        figures = {"env_steps": result["env_steps"], "final_return": result["final_return"]}
    else:
        resume = (where / STATE).is_file() or (where / "config.yaml").is_file()
        result = sweep(cfg, where, resume=resume, stream=sys.stderr)
        best = result["best"] or {}
        figures = {"env_steps": result["env_steps"], "final_return": best.get("fitness", math.nan)}
    if final_step is not None:
        from coevo.search.final import START, final

        step = FinalStep(**final_step)
        if kind == "start":
            source = START
        elif where.local is None:
            raise InputError(f"{folder}: a study's final step reads its runs from a local or shared folder")
        else:
            source = str(where.local)
        seed = cfg.sweep.seed if kind == "sweep" else cfg.train.seed
        if step.terrain is not None:  # e.g. every search's body on the same mix (a universal body's matrix)
            cfg = dataclasses.replace(cfg, terrain=step.terrain)
        row = final(cfg, source, where.parent, step.iterations, step.episodes, seed=seed, label=where.name,
                    controller=step.controller, finetunes=step.finetunes, body=step.body)  # fmt: skip
        figures["final_body_return"] = row["return_mean"]
        if kind == "start":
            figures["final_return"] = row["return_before"]  # the start controller on its own body, as it came
    return {**figures, "wall_s": time.perf_counter() - start, "node": _node(), "platform": host_platform()}


def _node() -> str:
    import ray

    return ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""


# -- the driver --------------------------------------------------------------------------------------------------
def _place_bases(study: Study, root: Location, stream: TextIO | None) -> None:
    """Give every spectral run's folder its basis (built here where missing), so any node can run it."""
    from coevo.rl.basis import ensure_basis
    from coevo.rl.train import keep_basis

    for run in study.runs:
        ensure_basis(run.cfg, stream)  # a no-op for other spaces and for a basis that exists
        keep_basis(run.cfg, root / run.run_id)


def _clock(seconds: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(seconds)) if math.isfinite(seconds) else "--:--:--"


def run_study(
    study: Study,
    root: str | Path | Location,
    resume: bool = False,
    address: str | None = None,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """Run the study's runs not yet complete in ``root`` (a path or URI); returns the study's summary.

    ``address``: the Ray cluster to join (else ``RAY_ADDRESS``, else a local Ray on loopback). One progress line
    per change of state goes to ``stream``.
    """
    import ray

    from coevo.search import cluster
    from coevo.search.dispatch import Event, Outcome, dispatch

    root = Location.of(root if is_uri(root) else str(Location.of(root).path))  # tasks need an absolute folder
    refinal = None
    if resume:
        study = read_plan(root)
    else:
        stored = read_plan(root) if (root / PLAN).is_file() else None
        study = _merge_plan(study, stored, root)
        before = None if stored is None else stored.final
        if study.final is not None and before != study.final and root.files("finals/*.parquet"):
            refinal = _archive_finals(root)
        root.mkdir()
        (root / PLAN).write_text(json.dumps(study.to_plan(), indent=1) + "\n")
        if study.source:
            (root / "study.yaml").write_text(study.source)
    table = runs_table(root)
    finished = set(table.run_id[table.status == "ok"]) if len(table) else set()
    searched: set[str] = set()  # complete runs that go again for their final step alone: no env steps to count
    if refinal is not None:
        # A changed final step: every complete run goes again, and its search, complete, does nothing but that step.
        if stream is not None:
            stream.write(f"[study {study.name}] the final step changed: the {len(finished)} complete runs do it "
                         f"again (their searches are done); the earlier finals are kept in {refinal}\n")  # fmt: skip
        searched, finished = finished, set()
    todo = [r for r in study.runs if r.run_id not in finished]
    by_id = {r.run_id: r for r in study.runs}
    _place_bases(study, root, stream)
    for run in todo:
        write_part(root, "runs", run.run_id, [_row(study, run, root, "pending")])

    state = {"running": 0, "failed": 0, "done": len(finished), "steps": 0}
    session_start = time.perf_counter()
    total_budget = sum(r.budget for r in todo if r.run_id not in searched)

    def outcome_row(run: StudyRun, o: Outcome) -> dict[str, Any]:
        if o.ok:
            return _row(study, run, root, "ok", attempts=o.attempts, **o.result)
        return _row(study, run, root, "failed", attempts=o.attempts, wall_s=o.wall_s, error=o.error)

    def say(event: Event) -> None:
        run = by_id[event.key]
        note = ""
        if event.kind == "started":
            state["running"] += 1
            write_part(root, "runs", run.run_id, [_row(study, run, root, "running", attempts=event.attempt)])
            note = f"started {run.run_id} (attempt {event.attempt})"
        elif event.kind == "retry":
            state["running"] -= 1
            note = f"{run.run_id} failed on attempt {event.attempt}, again: {event.outcome.error}"
        else:
            state["running"] -= 1
            o = event.outcome
            if o.ok:
                state["done"] += 1
                state["steps"] += 0 if run.run_id in searched else o.result["env_steps"]
                note = f"{run.run_id} done: return {o.result['final_return']:.1f}, {o.result['wall_s']:.0f} s"
            else:
                state["failed"] += 1
                note = f"{run.run_id} FAILED after {o.attempts} attempts: {o.error}"
            write_part(root, "runs", run.run_id, [outcome_row(run, o)])
        if stream is not None:
            left = len(study.runs) - state["done"] - state["failed"] - state["running"]
            elapsed = time.perf_counter() - session_start
            rate = state["steps"] / elapsed if state["steps"] else math.nan
            eta = max(total_budget - state["steps"], 0) / rate if rate == rate else math.nan
            stream.write(
                f"[study {study.name}] done {state['done']} / running {state['running']} / failed {state['failed']}"
                f" / left {left}  env steps {state['steps']:,}  ETA {_clock(eta)}  {note}\n"
            )
            stream.flush()

    most = max((r.cost for r in todo), default=1)
    joined = cluster.join(address, num_cpus=None if address else max(os.cpu_count() or 1, most))
    interrupted = False
    try:
        if todo:
            task = ray.remote(max_retries=0)(execute)

            def submit(run_id: str, _slot: Any, _attempt: int) -> Any:
                run = by_id[run_id]
                step = None if study.final is None else dataclasses.asdict(study.final)
                return task.options(num_cpus=run.cpus).remote(run.kind, to_dict(run.cfg), str(root / run_id), step)

            def capacity() -> int:
                return study.parallel or int(ray.cluster_resources().get("CPU", 1))

            got = dispatch([r.run_id for r in todo], submit, study.attempts, capacity=capacity,
                           cost=lambda k: by_id[k].cost, on_event=say, on_interrupt="abandon")  # fmt: skip
            interrupted = got.interrupted
            if interrupted:
                # Every run's row again: a Ctrl-C can land between a run's outcome and the write of its row.
                for run in todo:
                    o = got.outcomes.get(run.run_id)
                    write_part(root, "runs", run.run_id, [_row(study, run, root, "pending") if o is None
                                                          else outcome_row(run, o)])  # fmt: skip
    finally:
        if joined:
            cluster.stop()
    table = runs_table(root)
    return {
        "study": study.name,
        "root": str(root),
        "runs": len(study.runs),
        "ok": int((table.status == "ok").sum()),
        "failed": int((table.status == "failed").sum()),
        "skipped": len(finished),
        "interrupted": interrupted,
        "env_steps": state["steps"],
        "wall_s": time.perf_counter() - session_start,
    }


# -- the verb ----------------------------------------------------------------------------------------------------
def study_command(
    name: str | None,
    out: str | None,
    resume: str | None,
    address: str | None,
    plan_only: bool = False,
    stream: TextIO | None = None,
    with_estimate: bool = False,
) -> tuple[dict[str, Any], str]:
    """``coevo study``: validate, then plan (with its cost estimate) or run; returns the figures and their text."""
    study = read_plan(resume) if resume else load_study(name)
    root = resume or out or f"results/study-{study.name}"
    if plan_only or with_estimate:
        figures, text = plan_summary(study, root)
        if with_estimate:
            est = estimate(study, measured_rate(), os.cpu_count() or 1)
            figures["estimate"] = est
            text += (
                f"\nestimate at {est['env_steps_per_s_per_cpu']:,.0f} env steps/s per CPU (measured now): "
                f"{est['cpu_hours']:.1f} CPU-hours\n"
                f"  this machine ({est['here_cpus']} CPUs): {est['here_hours']:.1f} h\n"
                f"  cluster/aws.yaml at its largest ({est['aws_vcpus']} vCPUs, if one steps like a core here): "
                f"{est['aws_hours']:.1f} h, about ${est['aws_usd']:.0f} on demand"
            )
        return figures, text
    result = run_study(study, root, resume=bool(resume), address=address, stream=stream)
    text = (
        f"study {result['study']}: {result['ok']} of {result['runs']} runs complete, {result['failed']} failed"
        f" ({result['skipped']} were already), {result['env_steps']:,} env steps in {result['wall_s']:.0f} s"
        + (" (interrupted: --resume ROOT continues)" if result["interrupted"] else "")
        + f"\nresults root: {result['root']} (runs table: coevo.results.load(ROOT, 'runs'))"
    )
    return result, text


def plan_summary(study: Study, root: str) -> tuple[dict[str, Any], str]:
    """The runs of a study and what they cost, without running anything."""
    rows = [{"run_id": r.run_id, "group": r.group, "kind": r.kind, "method": method_name(r.cfg),
             "terrain": r.cfg.terrain, "seed": r.seed, "budget": r.budget, "cpus": r.cost}
            for r in study.runs]  # fmt: skip
    steps = sum(r["budget"] for r in rows)
    head = f"{'run':<28}{'group':<10}{'kind':<7}{'method':<14}{'terrain':<8}{'seed':>5}{'env steps':>12}{'cpus':>6}"
    lines = [f"study {study.name}: {len(rows)} runs, {steps:,} env steps, into {root}", head]
    lines += [f"{r['run_id']:<28}{r['group']:<10}{r['kind']:<7}{r['method']:<14}{r['terrain']:<8}{r['seed']:>5}"
              f"{r['budget']:>12,}{r['cpus']:>6}" for r in rows]  # fmt: skip
    return {"study": study.name, "root": root, "runs": rows, "env_steps": steps}, "\n".join(lines)


# -- what a study costs ------------------------------------------------------------------------------------------
#: ``coevo train``'s env steps per CPU second (one sim thread, the default networks) over raw ``mj_step``'s physics
#: steps per CPU second divided by ``task.frame_skip`` (an env step is that many physics steps): the learning update,
#: inference, resets and the reward are the difference. Measured here in one sitting (README, Studies): an sde run,
#: 1,108,992 env steps in 981.8 CPU s (1,130/s), and raw mj_step at 17,178 physics steps per CPU s (1,718 env steps).
#: Per CPU second, so a shared machine measures it as a quiet one does.
TRAIN_SHARE = 0.66

#: The AWS cluster of ``cluster/aws.yaml`` at its largest: head c6i.2xlarge (CPU 0) and 4 workers c6i.8xlarge (32
#: vCPUs each), at us-east-1 on-demand list prices (USD per hour).
AWS = {"workers": 4, "worker_vcpus": 32, "worker_usd_h": 1.36, "head_usd_h": 0.34}


def estimate(study: Study, steps_per_s: float, cpus: int) -> dict[str, float]:
    """Hours and CPU-hours of a study at ``steps_per_s`` env steps per second per CPU, here and on ``AWS``.

    A run of c CPUs is taken to go as fast as one of one (one sim thread per CPU is how the shipped studies run);
    wall time is the CPU-hours spread over the CPUs, or the longest run if that is longer. A sweep by generations
    (no env-step budget) counts nothing: give it a budget to have it counted.
    """
    hours = [r.budget / steps_per_s / 3600 for r in study.runs]
    cpu_hours = sum(h * max(r.cost, 1) for h, r in zip(hours, study.runs, strict=True))
    longest = max(hours, default=0.0)
    vcpus = AWS["workers"] * AWS["worker_vcpus"]
    aws_h = max(cpu_hours / vcpus, longest)
    return {
        "env_steps_per_s_per_cpu": steps_per_s,
        "cpu_hours": cpu_hours,
        "here_cpus": cpus,
        "here_hours": max(cpu_hours / cpus, longest),
        "aws_vcpus": vcpus,
        "aws_hours": aws_h,
        "aws_usd": aws_h * (AWS["workers"] * AWS["worker_usd_h"] + AWS["head_usd_h"]),
    }


def measured_rate(terrain: str = "walk", seconds: float = 1.0) -> float:
    """Training env steps per second per CPU here, from one second of raw ``mj_step`` (see TRAIN_SHARE)."""
    from coevo.sim.bench import bench_raw
    from coevo.sim.task import TaskConfig

    return bench_raw(terrain, seconds, 1).cpu / TaskConfig().frame_skip * TRAIN_SHARE
