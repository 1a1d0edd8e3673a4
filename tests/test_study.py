"""``coevo study`` on real Ray (local, and two nodes on loopback), real MyoLeg, real rsl-rl, real Parquet."""

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import yaml
from test_sweep import TINY

from coevo.cli import main
from coevo.results import load as load_table
from coevo.search import cluster
from coevo.search.study import load_study, run_study

pytestmark = pytest.mark.shared_ray  # one local Ray for the module's sweeps and studies (conftest)

ITERATIONS = 12


@pytest.fixture
def tiny_study(small_basis_file, tmp_path):
    """A study of four tiny training runs (two designs x two seeds) over a tiny base config."""
    base = tmp_path / "tiny.yaml"
    sets = dict(s.split("=", 1) for s in TINY)
    tree: dict = {"base": "ppo"}  # PPO's rollouts and its fine-tuning in the sweeps (TINY's keys)
    for key, raw in {**sets, "design.basis": str(small_basis_file)}.items():
        node = tree
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = yaml.safe_load(raw)
    base.write_text(yaml.safe_dump(tree))
    study = {
        "name": "tiny",
        "base": "tiny.yaml",
        "set": {"train.iterations": ITERATIONS, "train.checkpoint_every": 4, "train.learn_threads": 1},
        "grid": {"design": ["sde", "fixed"], "train.seed": [0, 1]},
    }
    path = tmp_path / "tiny-study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def _every_iteration_once(root, runs):
    t = load_table(root, "training")
    for run_id in runs:
        its = sorted(t.iteration[t.run_id == run_id])
        assert its == list(range(ITERATIONS)), (run_id, its)


def test_a_study_file_becomes_runs_named_from_their_cells(tiny_study):
    study = load_study(tiny_study)
    assert [r.run_id for r in study.runs] == ["sde-seed0", "sde-seed1", "fixed-seed0", "fixed-seed1"]
    fixed = study.runs[2]
    assert fixed.cfg.design.space == "fixed" and fixed.cfg.train.seed == 0 and fixed.cfg.sim.num_envs == 4
    assert study.runs[1].cfg.design.space == "spectral" and study.runs[1].cfg.train.seed == 1
    assert fixed.budget == ITERATIONS * 4 * 8 and fixed.cpus == 1


def test_a_study_lays_configs_it_names_as_layers(tiny_study):
    # base and design take A+B as --config does; a part may be a file beside the study or a shipped name.
    tree = yaml.safe_load(tiny_study.read_text())
    tree.update(base="tiny.yaml+sac", grid={"design": ["fixed+direct"]})  # tiny.yaml is PPO's (base: ppo)
    tiny_study.write_text(yaml.safe_dump(tree))
    (run,) = load_study(tiny_study).runs
    cfg = run.cfg
    got = (cfg.train.algorithm, cfg.sim.num_envs, cfg.task.max_episode_steps, cfg.design.space)
    assert got == ("sac", 16, 20, "direct")


def test_the_shipped_studies_are_valid():
    paper = load_study("paper")
    assert len(paper.runs) == 60 and len({r.run_id for r in paper.runs}) == 60
    methods = {r.cfg.terrain: set() for r in paper.runs}
    for r in paper.runs:
        methods[r.cfg.terrain].add(r.run_id.split("-")[0])
    assert {"sde", "fixed", "direct"} <= methods["stair"]
    assert {r.cfg.design.k for r in paper.runs} == {3, 5, 7, 9}
    assert all(r.budget >= 3_000_000 for r in paper.runs)
    debug = load_study("debug")
    assert {r.kind for r in debug.runs} == {"train", "sweep"}
    # The comparison of design searches: 4 entrants x 2 terrains x 3 seeds at one budget, each through coevo final.
    compare = load_study("compare")
    assert len(compare.runs) == 30 and compare.final is not None and compare.final.episodes == 8
    assert [r.run_id for r in compare.runs if r.kind == "start"] == [f"start-{t}-seed{s}" for t in ("walk", "stair")
                                                                     for s in range(3)]  # fmt: skip
    assert len({r.budget for r in compare.runs if r.kind == "sweep"} | {300_000}) == 1
    assert {r.cfg.train.init for r in compare.runs if r.kind == "train"} == {"sde-ppo"}
    assert {r.cfg.design.space for r in compare.runs if r.kind == "sweep"} == {"spectral", "direct", "fixed"}
    # The same comparison from MyoSuite's random starts: the same runs, every one on the random_starts keys.
    rs = load_study("compare_random_starts")
    assert [r.run_id for r in rs.runs] == [r.run_id for r in compare.runs]
    # From random starts the final body meets 64 different starts; from `init` its 8 episodes are one.
    assert rs.final == dataclasses.replace(compare.final, episodes=64)
    for a, b in zip(rs.runs, compare.runs, strict=True):
        assert a.cfg.task.random_start and not b.cfg.task.random_start
        assert (a.cfg.sweep.eval_policy, a.cfg.sweep.eval_seeds) == ("expected", "fixed")
        assert (a.cfg.design, a.cfg.terrain, a.budget) == (b.cfg.design, b.cfg.terrain, b.budget)
    terrains = load_study("terrains")
    mixed = next(r for r in terrains.runs if r.run_id == "mixed")
    specialists = sum(r.budget for r in terrains.runs if r.run_id != "mixed")
    assert mixed.budget == pytest.approx(specialists, rel=0.01)  # equal total env steps, to whole iterations
    # One body for every ground: the mix's sweep and each terrain's own, 3 seeds, every final body on the mix.
    universal = load_study("universal")
    assert len(universal.runs) == 15 and {r.budget for r in universal.runs} == {300_000}
    assert {r.cfg.terrain for r in universal.runs} == {"walk", "rough", "hilly", "stair", universal.final.terrain}
    assert universal.final.terrain == "walk:0.25+rough:0.25+hilly:0.25+stair:0.25"
    assert {r.cfg.sweep.controller for r in universal.runs} == {"sde-ppo"} and universal.final.controller == "sde-ppo"


@pytest.mark.parametrize(
    ("study", "message"),
    [
        ({"grid": {"design": ["sde"], "train.sed": [0]}}, "run sde-sed0 .*unknown config key 'train.sed'"),
        ({"grid": {"design": ["sde"], "train.seed": ["zero"]}}, "run sde-seedzero .*train.seed"),
        ({"grid": {"design": ["moon"]}}, "design 'moon' is not a shipped config"),
        ({"base": "nothing", "grid": {"terrain": ["walk"]}}, "base 'nothing' is not a shipped config"),
        ({"grid": {}}, "empty grid"),
        ({"grid": {"terrain": []}}, "axis 'terrain' needs a non-empty list"),
        ({}, "no runs"),
        ({"grid": {"train.seed": [0, 0]}}, "run seed0 .*appears twice"),
        ({"grid": {"terrain": ["walk"]}, "runs": [{"name": "walk"}]}, "run walk .*appears twice"),
        ({"grid": {"terrain": ["walk"]}, "kind": "evolve"}, "kind must be one of train, sweep, start"),
        ({"grid": {"terrain": ["walk"]}, "kind": "start"}, "run walk .*a start run is the final step alone"),
        ({"grid": {"terrain": ["walk"]}, "kind": "start", "budget": 9, "final": {}}, "a start run has no budget"),
        ({"grid": {"terrain": ["walk"]}, "budget": -3}, "budget must be a positive"),
        ({"grid": {"terrain": ["walk"]}, "seeds": 3}, "unknown key 'seeds'"),
        ({"grid": {"terrain": ["walk"]}, "parallel": 0}, "parallel must be an integer >= 1"),
    ],
)
def test_bad_study_files_get_one_line_errors(study, message, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(study))
    assert main(["study", str(path), "--plan"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(message, err), err


def test_study_arguments_are_checked(tiny_study, tmp_path, capsys):
    assert main(["study"]) == 2
    assert main(["study", str(tiny_study), "--resume", str(tmp_path)]) == 2
    assert main(["study", "--resume", str(tmp_path / "none")]) == 2
    assert "no study-plan.json" in capsys.readouterr().err
    assert main(["study", "no-such-study"]) == 2


def _executing(root_pid):
    """Ray workers below ``root_pid`` running a study run now."""
    found = []
    for p in psutil.Process(root_pid).children(recursive=True):
        try:
            if any("execute" in part and part.startswith("ray::") for part in p.cmdline()):
                found.append(p)
        except psutil.Error:
            continue
    return found


@pytest.mark.own_ray  # a cluster of its own
def test_two_nodes_a_killed_run_is_retried_and_every_iteration_is_once(tiny_study, tmp_path, monkeypatch):
    from ray.cluster_utils import Cluster

    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # every Ray port on 127.0.0.1
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    root = tmp_path / "root"
    stop, killed = threading.Event(), []

    def kill_one_after_its_first_checkpoint():
        while not stop.is_set():
            for run in ("sde-seed0", "fixed-seed0"):
                if (root / run / "model_4.pt").exists():
                    for p in _executing(os.getpid()):
                        p.send_signal(signal.SIGKILL)
                        killed.append(run)
                        return
            time.sleep(0.02)

    try:
        c.add_node(num_cpus=1)
        c.wait_for_nodes()
        killer = threading.Thread(target=kill_one_after_its_first_checkpoint, daemon=True)
        killer.start()
        result = run_study(load_study(tiny_study), root, address=c.address)
    finally:
        stop.set()
        cluster.stop()
        c.shutdown()
    assert killed, "no run was killed"
    assert result["ok"] == 4 and result["failed"] == 0
    runs = load_table(root, "runs")
    assert sorted(runs.run_id) == ["fixed-seed0", "fixed-seed1", "sde-seed0", "sde-seed1"]
    assert (runs.status == "ok").all() and (runs.attempts >= 1).all()
    assert (runs.attempts == 2).sum() >= 1  # the killed run ran again
    assert runs.node.nunique() == 2  # runs on both nodes
    from coevo.rl.train import host_platform  # each row names the platform its finished attempt ran on (both: here)

    assert (runs.platform == host_platform()).all()
    _every_iteration_once(root, runs.run_id)
    assert (runs.env_steps == ITERATIONS * 32).all()


def test_an_attempt_killed_before_its_first_checkpoint_starts_again(tiny_study, tmp_path):
    """What a worker killed during its first iteration leaves: its config and the training table's folder (the
    writer opens it before the first iteration), no checkpoint. The next attempt starts the run afresh instead of
    refusing a folder that "already holds a run" (the two-node kill test's flake: its killer kills every run then
    executing, and one may have been in its first iteration)."""
    from coevo.config import to_dict, write_config
    from coevo.results.store import TableWriter
    from coevo.search.study import execute

    run = load_study(tiny_study).runs[0]
    folder = tmp_path / run.run_id
    folder.mkdir()
    write_config(run.cfg, folder / "config.yaml")
    TableWriter(folder, "training")
    assert not list(folder.glob("model_*.pt"))
    figures = execute(run.kind, to_dict(run.cfg), str(folder))
    assert figures["env_steps"] == ITERATIONS * 32
    t = load_table(folder, "training")
    assert sorted(t.iteration) == list(range(ITERATIONS))


def test_a_killed_driver_resumes_and_skips_finished_runs(tiny_study, tmp_path):
    root = tmp_path / "root"
    args = [sys.executable, "-m", "coevo.cli", "study", str(tiny_study), "--local", "--out", str(root)]
    proc = subprocess.Popen(
        args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy(), start_new_session=True
    )
    try:
        deadline = time.time() + 300
        while True:  # until one run is finished and another is partway
            assert proc.poll() is None and time.time() < deadline, "the study did not get going"
            table = load_table(root, "runs") if (root / "runs").exists() else None
            if table is not None and (table.status == "ok").sum() >= 1 and list(root.glob("*/model_4.pt")):
                break
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its local Ray with it
        proc.wait()
    finished = load_table(root, "runs").query("status == 'ok'").run_id.tolist()
    stamps = {r: sorted((p.name, p.stat().st_mtime_ns) for p in (root / r / "training").iterdir()) for r in finished}
    assert main(["study", "--resume", str(root), "--local", "--json"]) == 0
    runs = load_table(root, "runs")
    assert (runs.status == "ok").all() and len(runs) == 4
    _every_iteration_once(root, runs.run_id)
    for r in finished:  # a finished run is not touched again
        assert sorted((p.name, p.stat().st_mtime_ns) for p in (root / r / "training").iterdir()) == stamps[r]
    plan = json.loads((root / "study-plan.json").read_text())
    assert [r["run_id"] for r in plan["runs"]] == ["sde-seed0", "sde-seed1", "fixed-seed0", "fixed-seed1"]
    # Running the study again finds its runs: nothing is left to do.
    assert run_study(load_study(tiny_study), root)["skipped"] == 4


def test_a_changed_run_in_an_existing_root_is_refused(tiny_study, tmp_path):
    root = tmp_path / "root"
    (root).mkdir()
    study = load_study(tiny_study)
    (root / "study-plan.json").write_text(json.dumps(study.to_plan()))
    text = yaml.safe_load(tiny_study.read_text())
    text["set"]["train.ppo.gamma"] = 0.9
    tiny_study.write_text(yaml.safe_dump(text))
    with pytest.raises(Exception, match="run sde-seed0 is stored with another config"):
        run_study(load_study(tiny_study), root)


@pytest.mark.own_ray  # the bench measures on a Ray of its own
def test_bench_study_json(small_basis_file, capsys):
    sets = [f"--set={s}" for s in [*TINY, f"design.basis={small_basis_file}"]]
    assert main(["bench", "study", "--run-iterations", "2", "--seconds", "0.3", "--json", *sets]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["runs"] == 2 and len(figures["by_hand_s"]) == 2 and len(figures["task_s"]) == 2
    assert figures["study_s"] > max(figures["task_s"]) > 0 and figures["speedup"] > 0
    assert figures["raw_scaling"] > 0 and figures["overhead_fraction"] > 0


def test_make_paper_without_a_cluster_refuses_with_this_machines_estimate():
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "LOCAL")}
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run(["make", "-s", "--no-print-directory", "paper"], cwd=root, env=env, capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    said = run.stdout + run.stderr
    assert run.returncode != 0 and "LOCAL=1" in said, said
    assert "CPU-hours" in said and "this machine (" in said and "about $" in said


def test_ctrl_c_leaves_finished_runs_complete_and_the_rest_pending(tiny_study, tmp_path):
    root = tmp_path / "root"
    args = [sys.executable, "-m", "coevo.cli", "study", str(tiny_study), "--local", "--out", str(root)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
                            start_new_session=True)  # fmt: skip
    try:
        deadline = time.time() + 300
        while not ((root / "runs").exists() and (load_table(root, "runs").status == "ok").any()):
            assert proc.poll() is None and time.time() < deadline, proc.communicate()
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)  # Ctrl-C with runs in flight
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "interrupted: --resume ROOT continues" in out
    runs = load_table(root, "runs")
    assert set(runs.status) <= {"ok", "pending"} and (runs.status == "ok").sum() >= 1
    _every_iteration_once(root, runs.run_id[runs.status == "ok"])


@pytest.mark.own_ray  # the runs it abandons stop with its Ray
def test_a_ctrl_c_between_a_runs_outcome_and_its_row_still_records_the_run(tiny_study, tmp_path, monkeypatch):
    # The race the subprocess test above can meet: Ctrl-C lands while the first finished run's "ok" row is written.
    import coevo.search.study as study_module

    real, hit = study_module.write_part, []

    def interrupted_once(root, table, name, rows):
        if rows[0]["status"] == "ok" and not hit:
            hit.append(name)
            raise KeyboardInterrupt
        return real(root, table, name, rows)

    monkeypatch.setattr(study_module, "write_part", interrupted_once)
    root = tmp_path / "root"
    result = run_study(load_study(tiny_study), root)
    assert result["interrupted"] and hit
    runs = load_table(root, "runs").set_index("run_id")
    assert runs.status[hit[0]] == "ok" and np.isfinite(runs.final_return[hit[0]])  # written from its outcome
    assert set(runs.status) <= {"ok", "pending"}


def test_a_comparison_study_gives_every_runs_final_body_the_same_final_step(tiny_study, small_basis_file, tmp_path):
    from coevo.analysis.report import report
    from coevo.experiment import load
    from coevo.rl.train import train
    from coevo.search.driver import final_seeds, fitness_seeds

    # The start controller every entrant shares (a tiny one made here).
    ctl = tmp_path / "ctl"
    train(load(str(tmp_path / "tiny.yaml"), ["train.iterations=2", "train.learn_threads=1"]), ctl)
    study = {
        "name": "cmp",
        "base": "tiny.yaml",
        "set": {"train.learn_threads": 1, "sweep.controller": str(ctl), "sweep.generations": 1},
        "final": {"iterations": 1, "episodes": 2, "controller": str(ctl)},
        "grids": [
            {"name": "sde", "kind": "train", "axes": {"design": ["sde"], "train.seed": [0]},
             "set": {"train.iterations": 2, "train.init": str(ctl)}},
            {"name": "cma", "kind": "sweep", "prefix": "cma-", "axes": {"design": ["sde", "fixed"], "sweep.seed": [0]}},
            {"name": "start", "kind": "start", "prefix": "start-", "axes": {"train.seed": [0]}},
        ],
    }  # fmt: skip
    path = tmp_path / "cmp.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    root = tmp_path / "root"
    ids = ["sde-seed0", "cma-sde-seed0", "cma-fixed-seed0", "start-seed0"]
    assert [r.run_id for r in load_study(path).runs] == ids
    assert load_study(path).runs[3].budget == 0  # the start run searches nothing
    assert run_study(load_study(path), root)["ok"] == 4
    finals = load_table(root, "finals").set_index("entrant")
    runs = load_table(root, "runs").set_index("run_id")
    assert sorted(finals.index) == sorted(runs.index)
    assert finals.controller.map(lambda p: str(Path(p).parent)).eq(str(ctl)).all()  # one start controller
    assert (finals.finetune_iterations == 1).all() and (finals.episodes == 2).all()
    # Scored on starts no search selected on: the final's evaluation seeds are none of a sweep's fitness seeds.
    assert finals.eval_seed.tolist() == [final_seeds(s) for s in finals.seed]
    schemes = ("fixed", "generation")
    used = {fitness_seeds(s, g, m) + e for s in range(3) for g in range(9) for m in schemes for e in (0, 1)}
    assert not set(finals.eval_seed) & used
    assert finals.sigma.map(len).eq(80).all()  # every muscle's triad, whatever the space
    for run_id, row in runs.iterrows():
        assert row.final_body_return == pytest.approx(finals.loc[run_id, "return_mean"])
    assert finals.loc["cma-sde-seed0", "z"].tolist() == pytest.approx(
        json.loads((root / "cma-sde-seed0" / "best_design.json").read_text())["z"]  # the default final body
    )
    # The start run: the start controller's own body (its design policy's mean) through the same step, no search.
    from coevo.rl.evaluate import load_controller

    start = finals.loc["start-seed0"]
    assert start.kind == "start" and start.source == start.controller  # named as the start controller is
    assert start.z.tolist() == pytest.approx(load_controller(str(ctl)).default_z().tolist())
    assert runs.loc["start-seed0", "final_return"] == pytest.approx(start.return_before)
    assert runs.loc["start-seed0", "env_steps"] == 0 and not (root / "start-seed0" / "training").exists()
    # The design policy's run continued the controller: its own iteration count, the controller's weights to start.
    assert load_table(root / "sde-seed0", "training").iteration.tolist() == [0, 1]
    # Running it again redoes nothing, finals included.
    stamp = sorted(p.stat().st_mtime_ns for p in (root / "finals").iterdir())
    assert run_study(load_study(path), root)["skipped"] == 4
    assert sorted(p.stat().st_mtime_ns for p in (root / "finals").iterdir()) == stamp
    # A changed final step redoes every run's final alone (the searches, complete, do nothing more); the earlier
    # finals move to _finals-1/, whole, where no load of the root finds them.
    first = load_table(root, "finals").set_index("entrant")
    study["final"]["finetunes"] = 2
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    redo = run_study(load_study(path), root)
    assert redo["ok"] == 4 and redo["env_steps"] == 0  # no search ran again (a final step's steps are its row's)
    again = load_table(root, "finals").set_index("entrant")
    assert sorted(again.index) == sorted(first.index) and (again.finetunes == 2).all()
    kept = load_table(root / "_finals-1", "finals").set_index("entrant")  # the same table, moved
    assert kept.return_mean.sort_index().tolist() == first.return_mean.sort_index().tolist()
    assert again.return_before.sort_index().tolist() == first.return_before.sort_index().tolist()
    assert (again.finetune_returns.map(lambda r: r[0]) == again.return_mean.index.map(first.return_mean)).all()
    assert len(load_table(root / "cma-sde-seed0", "generations")) == 1
    assert load_table(root / "sde-seed0", "training").iteration.tolist() == [0, 1]
    redone = load_table(root, "runs").set_index("run_id").loc[runs.index]  # the searches' own figures stay
    for key in ("final_return", "env_steps"):
        assert redone[key].tolist() == pytest.approx(runs[key].tolist(), nan_ok=True), key
    # The report compares the entrants.
    out = report([str(root)], tmp_path / "report", frames=0)
    assert {"study progress", "study final radars"} <= set(out["figures"])
    bodies = (tmp_path / "report" / "study_final_bodies.csv").read_text()
    for name in ("design policy", "CMA-ES spectral", "fixed body", "start body"):
        assert name in bodies
    assert (tmp_path / "report" / "study_differences.csv").is_file()


def test_a_final_step_on_a_mix_puts_every_body_on_every_ground(tiny_study, tmp_path):
    # final.terrain: a walk sweep's best body is fine-tuned and evaluated on walk and stair (a universal matrix's row).
    from coevo.experiment import load
    from coevo.rl.train import train

    ctl = tmp_path / "ctl"
    train(load(str(tmp_path / "tiny.yaml"), ["train.iterations=2", "train.learn_threads=1"]), ctl)
    study = {
        "name": "mix", "base": "tiny.yaml", "kind": "sweep",
        "set": {"train.learn_threads": 1, "sweep.controller": str(ctl), "sweep.generations": 1,
                "task.terrain_obs": False},
        "final": {"iterations": 1, "episodes": 2, "controller": str(ctl), "terrain": "walk+stair"},
        "grid": {"design": ["fixed"], "sweep.seed": [3]},
    }  # fmt: skip
    path = tmp_path / "mix.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    assert load_study(path).final.terrain == "walk:0.5+stair:0.5"  # canonical in the plan
    root = tmp_path / "root"
    assert run_study(load_study(path), root)["ok"] == 1
    row = load_table(root, "finals").iloc[0]
    assert row.entrant == "fixed-seed3" and row.seed == 3 and row.terrain == "walk:0.5+stair:0.5"
    assert load_table(root, "runs").iloc[0].terrain == "walk"  # the search ran on its own ground
    assert np.isfinite(row.return_walk) and np.isfinite(row.return_stair) and np.isnan(row.return_rough)
    # The report names the search by where it searched and draws the body x terrain matrix.
    from coevo.analysis.report import report

    out = report([str(root)], tmp_path / "report", frames=0)
    assert "study body x terrain" in out["figures"]
    assert "fixed body (searched on walk)" in (tmp_path / "report" / "study_final_bodies.csv").read_text()
    matrix = (tmp_path / "report" / "study_body_x_terrain.csv").read_text()
    assert matrix.splitlines()[0] == "entrant,walk,stair,mean,seeds" and matrix.splitlines()[1].startswith("fixed,")


@pytest.mark.parametrize(
    ("final", "message"),
    [
        ({"iterations": -1}, "final.iterations must be an integer >= 0"),
        ({"episodes": 0}, "final.episodes must be an integer >= 1"),
        ({"finetunes": 0}, "final.finetunes must be an integer >= 1"),
        ({"body": "luckiest"}, "final.body must be one of best, mean, got 'luckiest'"),
        ({"controller": "nowhere"}, "final.controller: checkpoint not found: nowhere"),
        ({"rounds": 3}, "final: unknown key 'rounds'"),
        ({"terrain": "moon"}, "final.terrain: .*unknown terrain 'moon'"),
    ],
)
def test_a_bad_final_step_is_a_one_line_error(final, message, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"grid": {"terrain": ["walk"]}, "final": final}))
    assert main(["study", str(path), "--plan"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err), err
