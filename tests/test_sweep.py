"""The sweep service on real Ray (local, and two nodes on loopback), real MyoLeg, real rsl-rl, real Parquet."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import psutil
import pytest

from coevo.cli import main
from coevo.errors import InputError
from coevo.experiment import load
from coevo.results import load as load_table
from coevo.search import cluster
from coevo.search.driver import sweep
from coevo.search.final import finetune_seed

pytestmark = pytest.mark.shared_ray  # one local Ray for the module's sweeps and studies (conftest)

TINY = [
    "sim.num_envs=4",
    "sim.threads=1",
    "task.max_episode_steps=20",
    "train.steps_per_env=8",
    "train.network.actor_hidden=[32,32]",
    "train.network.critic_hidden=[32,32]",
    "train.ppo.epochs=1",
    "train.ppo.mini_batches=2",
    "sweep.generations=2",
    "sweep.population=3",
    "sweep.pretrain_iterations=2",
    "sweep.finetune_iterations=1",
    "sweep.eval_episodes=2",
    "sweep.workers=2",
    "sweep.worker_envs=2",
]


def tiny(basis, *more):
    return load("ppo", [*TINY, f"design.basis={basis}", *more])


def keys(run):
    c = load_table(run, "candidates")
    return sorted(zip(c.generation, c.candidate, strict=True)), c


@pytest.fixture(scope="module")
def default_sweep(small_basis_file, tmp_path_factory):
    """One tiny sweep of the default inner loop, read by the tests below that need no other (one sweep fewer)."""
    cfg = tiny(small_basis_file)
    assert cfg.sweep.update == "checked" and cfg.sweep.check_own_body  # what test_a_check_without_the_own_body reads
    run = tmp_path_factory.mktemp("default") / "sweep"
    return run, sweep(cfg, run)


def test_local_sweep_writes_every_table_once(default_sweep, small_basis_file, tmp_path):
    run, result = default_sweep
    assert result["generations"] == 2 and not result["interrupted"]
    got, cand = keys(run)
    assert got == [(g, i) for g in range(2) for i in range(3)]  # every (generation, candidate) once
    assert (cand.status == "ok").all() and np.isfinite(cand.fitness).all() and (cand.env_steps > 0).all()
    assert cand.z.map(len).eq(15).all() and cand.sigma.map(len).eq(40).all()
    assert np.isfinite(cand.gait_speed).all() and cand.gait_duty_factor.between(0, 1).all()  # gait after fine-tuning
    gens = load_table(run, "generations")
    assert gens.generation.tolist() == [0, 1] and (gens.evaluations == 3).all()
    from coevo.rl.train import host_platform  # each row names the platform that computed it (here all one host)

    assert (cand.platform == host_platform()).all() and (gens.platform == host_platform()).all()
    assert gens.env_steps.is_monotonic_increasing and (gens.sigma > 0).all()
    best = json.loads((run / "best_design.json").read_text())
    assert best["fitness"] == pytest.approx(cand.fitness.max())
    mean = json.loads((run / "mean_design.json").read_text())  # CMA-ES's mean after the last generation
    assert mean["generation"] == 1 and mean["z"] == pytest.approx(gens.mean_z.iloc[-1])  # inside the box here
    assert mean["sigma"] == pytest.approx(gens.sigma.iloc[-1])
    # The best design is a file the rest of coevo reads: eval (with the pretrained controller) and a sweep's start.
    assert main(["eval", str(run / "controller"), "--design", str(run / "best_design.json"), "--episodes", "1"]) == 0
    # The sweep's own shared controller after its last generation is a checkpoint too (the newest only), with its basis.
    assert sorted(p.name for p in (run / "shared").iterdir()) == ["basis.npz", "model_2.pt"]
    for design in ("best_design.json", "mean_design.json"):
        assert main(["eval", str(run / "shared"), "--design", str(run / design), "--episodes", "1"]) == 0
    rollout = ["rollout", "--design", str(run / "best_design.json"), "--steps", "3", "--set", "sim.num_envs=1"]
    assert main([*rollout, "--set", f"design.basis={small_basis_file}"]) == 0
    assert sweep(tiny(small_basis_file, f"sweep.start={run / 'best_design.json'}", "sweep.generations=1",
                      f"sweep.controller={run / 'controller'}"), tmp_path / "again")["generations"] == 1  # fmt: skip
    # The comparison's last step: this sweep's best body, the design policy's body of its controller run (the start
    # controller's own body: kind start), and the unmodified body, each fine-tuned from the same controller for the
    # same budget and evaluated (coevo final).
    finals = tmp_path / "finals"
    # PPO's config, as the sweep's: a deterministic evaluation makes a repeated fine-tuning's figure its seed's alone.
    args = ["final", "--config", "ppo", "--out", str(finals), "--controller", str(run / "controller"),
            "--iterations", "2", "--episodes", "2",
            *[f"--set={s}" for s in [*TINY, f"design.basis={small_basis_file}"]]]  # fmt: skip
    for source in (str(run), str(run / "controller"), "unmodified", "unmodified"):  # the last a rerun: replaced
        assert main([*args, source]) == 0
    rows = load_table(finals, "finals").set_index("kind")
    assert sorted(rows.index) == ["start", "sweep", "unmodified"]
    assert rows.loc["sweep", "z"].tolist() == pytest.approx(json.loads((run / "best_design.json").read_text())["z"])
    assert rows.loc["sweep", "body"] == "best" and rows.loc["unmodified", "body"] == ""
    assert not len(rows.loc["unmodified", "z"]) and rows.loc["unmodified", "method"] == "fixed"
    # 2 iterations of 2 envs x 8 steps each, plus two evaluations of 2 episodes
    assert (rows.env_steps >= 2 * 2 * 8 + 4).all() and np.isfinite(rows.return_mean).all()
    assert rows.controller.nunique() == 1 and (rows.finetune_iterations == 2).all()
    # Several fine-tunings of one body: each its own seed, scored on the same episodes; the row is their mean, and
    # each repeat is the single final of its seed (the first evaluation, the same for all, is measured once).
    assert main([*args, "unmodified", "--finetunes", "2", "--label", "twice"]) == 0
    assert main([*args, "unmodified", "--seed", str(finetune_seed(0, 1)), "--label", "alone"]) == 0
    rows = load_table(finals, "finals").set_index("entrant")
    once, twice, alone = rows.loc["unmodified-fixed"], rows.loc["twice"], rows.loc["alone"]
    assert twice.finetunes == 2 and np.isnan(once.finetune_sd) and once.finetunes == 1
    assert twice.finetune_returns.tolist() == pytest.approx([once.return_mean, alone.return_mean], abs=1e-9)
    assert twice.return_mean == pytest.approx(np.mean(twice.finetune_returns))
    assert twice.finetune_sd == pytest.approx(np.std(twice.finetune_returns, ddof=1))
    assert twice.return_before == pytest.approx(once.return_before)
    assert once.env_steps < twice.env_steps < once.env_steps + alone.env_steps
    for bad in (["nothing"], ["unmodified", "--iterations", "-1"], ["unmodified", "--finetunes", "0"]):
        assert main([*args, *bad]) == 2  # one-line errors, exit status 2
    with pytest.raises(SystemExit, match="2"):  # argparse's own one-line error
        main([*args, str(run), "--body", "luckiest"])


def test_a_sweep_and_a_final_make_a_missing_basis_and_a_final_takes_either_body(tmp_path, capsys):
    """A shipped config sweeps on a fresh clone: the basis it names is made (the shipped controllers' file).

    And ``coevo final --body mean`` fine-tunes CMA-ES's mean after the last generation instead of the best body.
    """
    from coevo.rl.shipped import shipped_controllers

    shipped = (shipped_controllers()["sde"] / "basis.npz").read_bytes()
    basis, run = tmp_path / "fresh" / "basis.npz", tmp_path / "sweep"
    sweep(tiny(basis, "sweep.generations=1", "sweep.population=4", "sweep.pretrain_iterations=1"), run,
          stream=sys.stderr)  # fmt: skip
    assert basis.read_bytes() == shipped and (run / "basis.npz").read_bytes() == shipped
    err = capsys.readouterr().err
    assert "copying the shipped controllers' basis" in err
    assert "CMA-ES over the 15-D spectral latent, σ0 0.3 (each evolved multiplier moves 0.106 RMS)" in err
    other, finals = tmp_path / "other" / "basis.npz", tmp_path / "finals"  # coevo final's config names another
    args = ["final", "--out", str(finals), "--controller", str(run / "controller"), "--iterations", "1",
            "--episodes", "1", *[f"--set={s}" for s in [*TINY, f"design.basis={other}"]]]  # fmt: skip
    assert main([*args, str(run), "--body", "mean"]) == 0
    assert other.read_bytes() == shipped
    mean, best = (json.loads((run / f"{b}_design.json").read_text())["z"] for b in ("mean", "best"))
    _, cand = keys(run)
    assert all(z != pytest.approx(mean) for z in cand.z.map(list))  # 2 of 4 recombined: no candidate's body
    (run / "mean_design.json").unlink()  # a sweep made before the file was written: the mean in its state
    assert main([*args, str(run), "--body", "mean", "--label", "from-state"]) == 0
    assert main([*args, str(run)]) == 0  # the default body: the best
    rows = load_table(finals, "finals").set_index("entrant")
    assert rows.body.to_dict() == {"sweep-sde-mean": "mean", "from-state": "mean", "sweep-sde": "best"}
    assert rows.z["sweep-sde-mean"].tolist() == pytest.approx(mean) == rows.z["from-state"].tolist()
    assert rows.z["sweep-sde"].tolist() == pytest.approx(best)
    (run / "sweep_state.pt").rename(tmp_path / "state.pt")  # a folder copied without its state: no mean body
    assert main([*args, str(run), "--body", "mean", "--label", "stateless"]) == 2
    assert "neither mean_design.json nor sweep_state.pt" in capsys.readouterr().err
    basis.unlink()  # the configured path means nothing now: the sweep's shared controller carries the sweep's copy
    assert (run / "shared" / "basis.npz").read_bytes() == shipped
    assert main(["eval", str(run / "shared"), "--design", str(run / "best_design.json"), "--episodes", "1"]) == 0


def test_fixed_body_sweep_is_the_baseline_without_search(tmp_path):
    run = tmp_path / "fixed"
    sweep(load("ppo+fixed", [*TINY, "sweep.generations=1", "sweep.pretrain_iterations=0"]), run)
    _, cand = keys(run)
    assert len(cand) == 3 and cand.z.map(len).eq(0).all()
    assert load_table(run, "generations").sigma.tolist() == [0.0]


def _busy_workers(root_pid):
    """Ray workers started below ``root_pid`` (its local Ray) that are running a candidate now."""
    found = []
    for p in psutil.Process(root_pid).children(recursive=True):
        try:
            if any("CandidateWorker.evaluate_candidate" in part for part in p.cmdline()):
                found.append(p)
        except psutil.Error:
            continue
    return found


def _kill_a_worker_mid_candidate(stop):
    while not stop.is_set():
        for p in _busy_workers(os.getpid()):
            p.send_signal(signal.SIGKILL)
            return
        time.sleep(0.05)


def test_a_worker_killed_mid_candidate_is_retried(small_basis_file, tmp_path):
    stop = threading.Event()
    killer = threading.Thread(target=_kill_a_worker_mid_candidate, args=(stop,), daemon=True)
    killer.start()
    try:
        sweep(tiny(small_basis_file, "sweep.generations=1", "sweep.finetune_iterations=3"), tmp_path / "s")
    finally:
        stop.set()
    got, cand = keys(tmp_path / "s")
    assert got == [(0, i) for i in range(3)]  # no row lost or duplicated
    assert (cand.attempt == 2).any()  # the killed candidate ran again
    assert cand.status.isin(["ok", "diverged"]).all()


def test_a_candidate_out_of_attempts_is_a_failed_row_and_the_sweep_goes_on(small_basis_file, tmp_path):
    stop = threading.Event()
    killer = threading.Thread(target=_kill_a_worker_mid_candidate, args=(stop,), daemon=True)
    killer.start()
    try:
        result = sweep(tiny(small_basis_file, "sweep.generations=1", "sweep.finetune_iterations=3",
                            "sweep.attempts=1"), tmp_path / "s")  # fmt: skip
    finally:
        stop.set()
    assert result["generations"] == 1
    got, cand = keys(tmp_path / "s")
    assert got == [(0, i) for i in range(3)]
    failed, ok = cand[cand.status == "failed"], cand[cand.status != "failed"]
    assert len(failed) == 1 and (failed.error != "").all() and failed.fitness.isna().all()
    # A failed candidate has no figures, so no platform computed them; the others name their worker's.
    assert (failed.platform == "").all() and (ok.platform != "").all()
    assert load_table(tmp_path / "s", "generations").failures.tolist() == [1]


def test_a_killed_driver_resumes_with_every_key_once(small_basis_file, tmp_path):
    run = tmp_path / "s"
    args = [sys.executable, "-m", "coevo.cli", "sweep", "--local", "--out", str(run), "--config", "ppo",
            *[f"--set={s}" for s in [*TINY, f"design.basis={small_basis_file}", "sweep.generations=3"]]]  # fmt: skip
    # Its own process group: the driver and the local Ray it started are killed together, by group id.
    proc = subprocess.Popen(
        args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy(), start_new_session=True
    )
    try:
        deadline = time.time() + 240
        while not (run / "generations" / "gen-00000.parquet").exists():
            assert proc.poll() is None and time.time() < deadline, "the sweep did not reach its first generation"
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # mid-sweep: generation 1 is in flight
        proc.wait()
    assert main(["sweep", "--resume", str(run), "--local"]) == 0
    got, _ = keys(run)
    assert got == [(g, i) for g in range(3) for i in range(3)]
    assert load_table(run, "generations").generation.tolist() == [0, 1, 2]


def test_resume_needs_a_sweep_state_and_a_sound_one(small_basis_file, tmp_path):
    cfg = tiny(small_basis_file)
    with pytest.raises(InputError, match="not a sweep folder"):
        sweep(cfg, tmp_path / "none", resume=True)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "sweep_state.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="truncated or corrupted sweep state"):
        sweep(cfg, tmp_path / "bad", resume=True)


def test_ctrl_c_records_the_candidates_in_flight_and_resume_completes(small_basis_file, tmp_path):
    run = tmp_path / "s"
    sets = [*TINY, f"design.basis={small_basis_file}", "sweep.finetune_iterations=3"]
    args = [sys.executable, "-m", "coevo.cli", "sweep", "--local", "--out", str(run), "--config", "ppo",
            *[f"--set={s}" for s in sets]]  # fmt: skip
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(), start_new_session=True
    )
    try:
        deadline = time.time() + 240
        while not _busy_workers(proc.pid):
            assert proc.poll() is None and time.time() < deadline, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)  # Ctrl-C while candidates are in flight
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "(interrupted)" in out
    recorded = load_table(run, "candidates")
    assert len(recorded) >= 1 and set(recorded.generation) == {0}
    assert not list(run.rglob(".*.tmp"))  # nothing half-written
    assert not (run / "sweep_state.pt").exists()  # no generation completed: resume starts it again
    assert main(["sweep", "--resume", str(run), "--local"]) == 0
    got, _ = keys(run)
    assert got == [(g, i) for g in range(2) for i in range(3)]


@pytest.mark.own_ray  # the bench measures on a Ray of its own
def test_bench_sweep_json(small_basis_file, capsys):
    sets = [f"--set={s}" for s in [*TINY, f"design.basis={small_basis_file}"]]
    assert main(["bench", "sweep", "--config", "ppo", "--generations", "2", "--seconds", "0.3", "--json", *sets]) == 0
    figures = json.loads(capsys.readouterr().out)
    one, two = figures["sweeps"]
    assert one["workers"] == 1 and two["workers"] == 2 and one["candidates"] == two["candidates"] == 3
    assert 0 <= one["overhead_fraction"] < 1 and one["candidates_per_hour"] > 0
    assert figures["scaling_efficiency"] == pytest.approx(figures["worker_speedup"] / figures["raw_scaling"])
    put = figures["broadcast"]  # Adam's moments are two more arrays per weight: about three times the bytes
    assert 2.5 < put["carried"]["mb"] / put["fresh"]["mb"] < 3.5 and put["carried"]["put_ms"] > 0


def test_a_sweep_starts_from_a_train_runs_design_policy_mean(small_basis_file, tmp_path):
    from coevo.rl.evaluate import load_controller
    from coevo.rl.train import design_space, train
    from coevo.search.driver import _start_z

    cfg = tiny(
        small_basis_file, "train.iterations=2", "task.max_episode_steps=10", "train.design_policy.min_episodes=1"
    )
    train(cfg, tmp_path / "run")
    space = design_space(cfg)
    run = str(tmp_path / "run")
    z = _start_z(load("ppo", [*TINY, f"design.basis={small_basis_file}", f"sweep.start={run}"]), space, "random")
    np.testing.assert_allclose(z, load_controller(run).default_z())
    assert np.abs(z).sum() > 0  # the design policy moved, so this is not z = 0
    # Unset, the start is the body the shared controller was trained on: its design policy's mean.
    unset = load("ppo", [*TINY, f"design.basis={small_basis_file}"])
    np.testing.assert_allclose(_start_z(unset, space, run), z)
    assert not _start_z(unset, space, "random").any()  # random weights: the unmodified body
    # A direct sweep from it starts at the same body: the direct space holds every body exactly.
    direct = design_space(load("ppo+direct"))
    zd = _start_z(load("ppo+direct", [*TINY, f"sweep.start={run}"]), direct, "random")
    np.testing.assert_allclose(direct.decode(zd).triads, space.decode(z).triads, atol=1e-9)
    fixed = load("ppo+fixed", [*TINY, f"sweep.start={run}"])
    assert _start_z(fixed, design_space(fixed), run).shape == (0,)


@pytest.mark.own_ray  # its Ray's workers get a broken environment
def test_a_worker_that_cannot_start_stops_the_sweep_with_its_error(small_basis_file, tmp_path):
    # A node whose install is broken: here every worker process gets an environment in which MuJoCo cannot import.
    import ray

    from coevo.search.dispatch import WorkerStartError

    cluster.ensure_token_file()  # the token a sweep's local Ray reads (conftest set the loopback settings)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=200 * 1024**2,
             runtime_env={"env_vars": {"MUJOCO_GL": "no-such-backend"}})  # fmt: skip
    start = time.time()
    try:
        with pytest.raises(WorkerStartError, match="sweep worker .* could not start: .*MUJOCO_GL"):
            sweep(tiny(small_basis_file, "sweep.pretrain_iterations=0"), tmp_path / "broken")
        assert time.time() - start < 120  # stopped, not restarting the worker forever
        assert ray.is_initialized()  # a Ray the sweep did not start is left as it was (a study's task runs sweeps)
    finally:
        ray.shutdown()


LEVERS = ["sweep.finetune_optimizer=carried", "sweep.finetune_warmup=1", "sweep.finetune_critic_iterations=1",
          "sweep.finetune_std=frozen", "sweep.update=checked", "sweep.check_bodies=2",
          "sweep.eval_policy=sampled", "task.random_start=true"]  # fmt: skip


def test_fine_tuning_levers_train_are_recorded_and_resume_to_the_same_rows(small_basis_file, tmp_path):
    import torch

    whole = tmp_path / "whole"
    sweep(tiny(small_basis_file, *LEVERS), whole)
    _, cand = keys(whole)
    assert (cand.status == "ok").all()
    # Each candidate ran 1 critic-only and 1 fine-tuning iteration of 2 envs x 8 steps, and two evaluations.
    assert (cand.env_steps >= 2 * 2 * 8 + 2 * 2).all()
    gens = load_table(whole, "generations")
    assert gens.accepted.notna().all() and np.isfinite(gens.check_incumbent).all()
    # Whether or not a generation's check adopted its best candidate, the best design is the best fitness seen.
    assert json.loads((whole / "best_design.json").read_text())["fitness"] == pytest.approx(cand.fitness.max())
    for _, row in gens.iterrows():  # the check compared the incumbent and the best candidate on the 2 best bodies
        elite = cand[cand.generation == row.generation].nlargest(2, "fitness")
        assert row.check_incumbent == pytest.approx(elite.return_before.mean())
        assert row.accepted == (row.check_candidate >= row.check_incumbent)
    assert np.isfinite(gens.finetune_gain).all()
    assert gens.finetune_gain.tolist() == pytest.approx(
        (cand.fitness - cand.return_before).groupby(cand.generation).mean().tolist()
    )
    # The carried Adam moments are in the sweep state, with the weights.
    state = torch.load(whole / "sweep_state.pt", weights_only=True)
    opt = state["weights"]["optimizer"]
    assert any(k.startswith("exp_avg_sq.") for k in opt)
    assert all(float(v.max()) > 0 for k, v in opt.items() if k.startswith("step."))
    # Stopped after one generation and resumed, the sweep gives the same rows.
    part = tmp_path / "part"
    sweep(tiny(small_basis_file, *LEVERS, "sweep.generations=1"), part)
    sweep(tiny(small_basis_file, *LEVERS), part, resume=True)
    _, again = keys(part)
    cols = ["generation", "candidate", "fitness", "return_before", "env_steps"]
    assert again[cols].sort_values(cols[:2]).values.tolist() == cand[cols].sort_values(cols[:2]).values.tolist()
    assert load_table(part, "generations").accepted.tolist() == gens.accepted.tolist()


def test_fixed_evaluation_seeds_meet_every_generation_with_the_same_starts(tmp_path):
    # The fixed body and a frozen controller: whatever differs between candidates' return_before is the seeds.
    before = {}
    for seeds in ("generation", "fixed"):
        cfg = load("ppo+fixed", [*TINY, "sweep.update=frozen", "task.random_start=true", f"sweep.eval_seeds={seeds}"])
        sweep(cfg, tmp_path / seeds)
        c = load_table(tmp_path / seeds, "candidates")
        before[seeds] = c.groupby("generation").return_before.agg(["min", "max"])
    fixed, drawn = before["fixed"], before["generation"]
    assert (fixed["min"] == fixed["max"]).all() and fixed["min"].nunique() == 1  # one figure in every generation
    assert (drawn["min"] == drawn["max"]).all()  # within a generation the seeds are shared either way
    assert drawn["min"].nunique() == 2  # across generations the starts are drawn anew
    assert drawn["min"].iloc[0] == fixed["min"].iloc[0]  # generation 0 meets the same starts in both


def test_a_check_from_fresh_seeds_evaluates_both_controllers_anew(small_basis_file, tmp_path):
    # No fine-tuning: the best candidate's weights are the incumbent's, so a paired check must score them equal.
    same = ["sweep.update=checked", "sweep.finetune_iterations=0", "task.random_start=true", "sweep.eval_seeds=fixed"]
    gens, cands = {}, {}
    for seeds in ("fitness", "fresh"):
        sweep(tiny(small_basis_file, *same, f"sweep.check_seeds={seeds}"), tmp_path / seeds)
        gens[seeds] = load_table(tmp_path / seeds, "generations")
        cands[seeds] = load_table(tmp_path / seeds, "candidates")
    for seeds, g in gens.items():
        assert g.check_candidate.tolist() == pytest.approx(g.check_incumbent.tolist()), seeds
        assert g.accepted.all(), seeds
    # The fitness's seeds: the incumbent's figures are the candidates' return_before; fresh ones score it elsewhere.
    before = {s: c.groupby("generation").return_before.mean().tolist() for s, c in cands.items()}
    assert gens["fitness"].check_incumbent.tolist() == pytest.approx(before["fitness"])
    assert before["fresh"] == pytest.approx(before["fitness"])  # the fitness itself is untouched by the check
    assert all(abs(a - b) > 1e-6 for a, b in zip(gens["fresh"].check_incumbent, before["fresh"], strict=True))
    # Its env steps count: both controllers on all 3 bodies afresh; on the fitness's seeds nothing runs, since the
    # candidate's weights are the incumbent's and its figure on each body is that body's return_before.
    check = {s: gens[s].env_steps.diff().iloc[-1] - cands[s].query("generation == 1").env_steps.sum() for s in gens}
    assert check["fresh"] > check["fitness"] == 0
    # Without fine-tuning the fitness is the evaluation before, run once: its 2 episodes' steps, not twice that.
    for c in cands.values():
        assert c.fitness.tolist() == c.return_before.tolist()
        assert c.env_steps.tolist() == (c.length_mean * 2).round().astype(int).tolist()


def test_the_walking_config_sweeps_the_walking_controller_scored_by_its_sampled_policy(tmp_path, capsys):
    """``--config walking`` picks the shipped sde-sac and scores each body with it as it is, its policy sampled."""
    from coevo.rl.shipped import shipped_controllers

    basis = shipped_controllers()["sde-sac"] / "basis.npz"
    short = ["sim.threads=1", "task.max_episode_steps=30", "sweep.generations=1", "sweep.population=3",
             "sweep.workers=1", "sweep.eval_episodes=2", "sweep.update=checked", f"design.basis={basis}"]  # fmt: skip
    result = sweep(load("walking", short), tmp_path / "w", stream=sys.stderr)
    assert "scoring every body with the shipped sde-sac controller" in capsys.readouterr().err
    assert result["controller"] == str(shipped_controllers()["sde-sac"] / "model_0.pt")
    c, g = load_table(tmp_path / "w", "candidates"), load_table(tmp_path / "w", "generations")
    assert c.fitness.tolist() == c.return_before.tolist() and g.accepted.tolist() == [True]
    assert c.env_steps.sum() == g.env_steps.iloc[0]  # the check re-ran nothing: the weights never changed
    # Sampled: the two episodes of a body differ (every deterministic episode from init is the same one).
    assert (c.return_std > 0).all() and c.fitness.nunique() == 3


def test_a_check_without_the_own_body_leaves_out_the_figure_the_candidate_was_picked_for(
    default_sweep, small_basis_file, tmp_path
):
    runs = {"true": default_sweep[0], "false": tmp_path / "false"}  # the default checks on the own body too
    sweep(tiny(small_basis_file, "sweep.check_own_body=false"), runs["false"])
    gens, cands = {}, {}
    for own, run in runs.items():
        gens[own] = load_table(run, "generations").sort_values("generation")
        cands[own] = load_table(run, "candidates")
    for own, g in gens.items():
        for _, row in g.iterrows():
            c = cands[own][cands[own].generation == row.generation]
            others = c.drop(c.fitness.idxmax())
            counted = c if own == "true" else others
            assert row.check_incumbent == pytest.approx(counted.return_before.mean()), own
            assert row.accepted == (row.check_candidate >= row.check_incumbent)
    # Generation 0 is the same sweep either way: the full check is the reduced one plus the best fitness itself.
    c0 = cands["true"].query("generation == 0")
    assert c0.fitness.tolist() == cands["false"].query("generation == 0").fitness.tolist()
    full, reduced = gens["true"].iloc[0], gens["false"].iloc[0]
    n = len(c0)
    assert n * full.check_candidate == pytest.approx(c0.fitness.max() + (n - 1) * reduced.check_candidate)


def test_a_check_on_the_own_body_alone_is_refused():
    from coevo.config import ConfigError

    with pytest.raises(ConfigError, match="check_bodies.*check_own_body") as err:
        load("ppo", ["sweep.check_own_body=false", "sweep.check_bodies=1"])
    assert "\n" not in str(err.value)
    load("ppo", ["sweep.check_own_body=false", "sweep.check_bodies=2"])  # one body besides its own is enough


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("sweep.check_seeds=random", "check_seeds"),
        ("sweep.eval_seeds=random", "eval_seeds"),
        ("sweep.finetune_optimizer=kept", "finetune_optimizer"),
        ("sweep.finetune_std=fixed", "finetune_std"),
        ("sweep.update=trust", "sweep.update"),
        ("sweep.check_bodies=0", "check_bodies"),
        ("sweep.finetune_warmup=-1", "finetune_warmup"),
        ("sweep.eval_policy=noisy", "eval_policy"),
    ],  # fmt: skip
)
def test_a_bad_fine_tuning_lever_is_a_one_line_error(setting, message):
    from coevo.config import ConfigError

    with pytest.raises(ConfigError, match=message) as err:
        load("ppo", [setting])
    assert "\n" not in str(err.value)


def test_a_candidate_is_evaluated_once_where_every_episode_is_the_same():
    from coevo.experiment import eval_episodes
    from coevo.rl.evaluate import evaluate, load_controller

    assert eval_episodes(load(overrides=["terrain=walk"])) == 8  # the default: SAC's policy sampled
    assert eval_episodes(load("ppo", ["terrain=walk"])) == 1
    assert eval_episodes(load("ppo", ["terrain=stair"])) == 1
    assert eval_episodes(load("ppo", ["terrain=rough"])) == 8
    assert eval_episodes(load("ppo", ["terrain=stair", "task.random_terrain_scale=true"])) == 8
    assert eval_episodes(load("ppo", ["terrain=rough", "sweep.eval_episodes=3"])) == 3
    assert eval_episodes(load("ppo", ["terrain=walk", "task.random_start=true"])) == 8
    assert eval_episodes(load("ppo", ["terrain=walk", "sweep.eval_policy=sampled"])) == 8
    assert eval_episodes(load("ppo", ["terrain=walk", "sweep.eval_policy=expected"])) == 1
    # Why one is enough on walk and stair: a deterministic policy runs the same episode whatever the seed. (A batch's
    # rows may still part by the rounding of batched matrix products, README "A deterministic episode is not one
    # number", so the seeds are compared at equal batch sizes.)
    ctl = load_controller("sde-ppo")
    triads = ctl.space.decode(ctl.default_z()).triads
    for terrain, policy in (("walk", "mean"), ("stair", "mean"), ("walk", "expected")):
        for episodes in (1, 3):
            a, b = (evaluate(ctl, triads, terrain, episodes=episodes, seed=s, policy=policy) for s in (0, 40))
            assert [e["return"] for e in a["per_episode"]] == [e["return"] for e in b["per_episode"]]
    rough = evaluate(ctl, triads, "rough", episodes=3, seed=0)
    assert len({e["return"] for e in rough["per_episode"]}) == 3


def test_a_candidates_figures_are_its_seeds_not_its_workers_history(small_basis_file):
    # Why a sweep repeats on one platform whichever worker takes which candidate: a worker reused for another body
    # gives the figures a fresh one gives (random starts, so the episodes are not all the same).
    from coevo.config import to_dict
    from coevo.rl.train import design_space, host_platform
    from coevo.search.worker import CandidateWorker

    cfg = tiny(small_basis_file, "task.random_start=true")
    space = design_space(cfg)
    used, fresh = CandidateWorker(to_dict(cfg), 0, space), CandidateWorker(to_dict(cfg), 1, space)
    try:
        weights = used.shared_state()  # its freshly initialised controller, the same start for both
        za, zb = np.full(space.dim, 0.5), np.full(space.dim, -0.5)
        used.evaluate_candidate(weights, za, 7, 11)
        figures = ["fitness", "return_before", "return_std", "length_mean", "env_steps"]
        after_another = used.evaluate_candidate(weights, zb, 7, 12)
        first = fresh.evaluate_candidate(weights, zb, 7, 12)
        assert [after_another[k] for k in figures] == [first[k] for k in figures]
        # The fine-tuning's seed is what moves them (so the equality above could fail).
        assert fresh.evaluate_candidate(weights, zb, 7, 13)["fitness"] != first["fitness"]
    finally:
        used.close()
        fresh.close()
    assert first["platform"] == host_platform() and "numpy" in first["platform"] and "torch" in first["platform"]


def test_replay_of_a_frozen_sweep_under_its_start_controller_repeats_every_return_before(
    small_basis_file, tmp_path, capsys
):
    from coevo.analysis.inner_loop import update_effects
    from coevo.analysis.replay import replay, replay_summary

    run = tmp_path / "frozen"
    sweep(tiny(small_basis_file, "sweep.update=frozen", "sweep.audit_update=true"), run)
    table = replay(run, run / "controller", stream=None)
    cand = load_table(run, "candidates")
    assert len(table) == len(cand) == 2 * 3
    # The audit: an update that left the weights as they were needs no evaluation; its figure is return_before.
    c1 = cand.query("generation == 1")
    assert c1.return_previous.tolist() == c1.return_before.tolist()
    gens = load_table(run, "generations")
    assert (gens.audit_env_steps == 0).all() and update_effects(gens).empty
    # The shared controller never changed, and each body meets its candidate's own starts: the same returns.
    assert table.frozen.tolist() == table.return_before.tolist()
    assert table.fitness.tolist() != table.frozen.tolist()  # fine-tuning moved the candidates' own figures
    summary = replay_summary(table)
    assert summary["per_generation"]["frozen"] == pytest.approx(summary["per_generation"]["return_before"])
    assert summary["edge_min"] == summary["edge_mean"] == 0.0  # no update: never above or below the frozen one
    assert summary["frozen_sd_within_generation"] == pytest.approx(
        table.groupby("generation").frozen.std(ddof=1).mean()
    )
    # The verb: one generation, the rows to Parquet, the summary as JSON.
    out = tmp_path / "replay.parquet"
    assert main(["replay", str(run), "--controller", str(run / "controller"), "--generations", "1",
                 "--out", str(out), "--json"]) == 0  # fmt: skip
    figures = json.loads(capsys.readouterr().out)
    assert figures["generations"] == 1 and figures["bodies"] == 3
    assert pd.read_parquet(out).frozen.tolist() == table.frozen[:3].tolist()


def test_an_audited_sweep_scores_the_controller_before_each_update_on_the_next_bodies(small_basis_file, tmp_path):
    from coevo.analysis.inner_loop import inner_loop_summary, update_effects
    from coevo.analysis.replay import replay

    runs = {a: tmp_path / a for a in ("plain", "audited")}
    for audit, run in runs.items():
        sweep(tiny(small_basis_file, "sweep.update=best", f"sweep.audit_update={audit == 'audited'}"), run)
    plain, audited = (load_table(runs[a], "candidates").sort_values(["generation", "candidate"]) for a in runs)
    cols = ["fitness", "return_before", "env_steps"]
    assert audited[cols].values.tolist() == plain[cols].values.tolist()  # the audit moves nothing of the search
    assert plain.return_previous.isna().all()
    gens = load_table(runs["audited"], "generations").sort_values("generation")
    plain_gens = load_table(runs["plain"], "generations").sort_values("generation")
    assert gens.env_steps.tolist() == plain_gens.env_steps.tolist()
    assert gens.audit_env_steps.tolist()[0] == 0 and gens.audit_env_steps.iloc[1] > 0  # counted apart, not in a budget
    # Generation 0 has no earlier controller; generation 1's is the start controller, which best replaced.
    g0, g1 = audited[audited.generation == 0], audited[audited.generation == 1]
    assert g0.return_previous.isna().all() and np.isfinite(g1.return_previous).all()
    start = replay(runs["audited"], runs["audited"] / "controller", stream=None).query("generation == 1")
    assert g1.return_previous.tolist() == pytest.approx(start.frozen.tolist())
    assert g1.return_previous.tolist() != g1.return_before.tolist()
    assert gens.update_effect.iloc[1] == pytest.approx((g1.return_before - g1.return_previous).mean())
    assert update_effects(gens).tolist() == [gens.update_effect.iloc[1]]  # the one generation after a change
    summary = inner_loop_summary(audited, gens)
    assert summary["update_effect_mean"] == gens.update_effect.iloc[1]
    assert summary["updates_worse"] == float(gens.update_effect.iloc[1] < 0)
    assert np.isnan(inner_loop_summary(plain, plain_gens)["update_effect_mean"])  # no audit, no figure
    # A resumed sweep audits from the controllers its state kept: the same rows as the uninterrupted one.
    part = tmp_path / "part"
    sweep(tiny(small_basis_file, "sweep.update=best", "sweep.audit_update=true", "sweep.generations=1"), part)
    sweep(tiny(small_basis_file, "sweep.update=best", "sweep.audit_update=true"), part, resume=True)
    again = load_table(part, "candidates").query("generation == 1").sort_values("candidate")
    assert again.return_previous.tolist() == g1.return_previous.tolist()


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--generations", "0"], "--generations"), ([], "not a sweep folder")],
)
def test_a_bad_replay_is_a_one_line_error(tmp_path, capsys, args, message):
    folder = tmp_path / "nothing"
    folder.mkdir()
    if args:  # a folder that reads as a sweep's: the bad argument is refused before it is read
        (folder / "config.yaml").write_text("{}\n")
    assert main(["replay", str(folder), "--controller", "sde-ppo", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_a_sweep_kills_a_worker_still_starting_only_once_it_is_up(tmp_path):
    # Ray can lose the CPU of an actor killed during its creation (the worker stays idle, holding it, while the
    # actor's owner lives), which hung a later sweep on the suite's shared Ray: a sweep waits for its workers first.
    import ray

    from coevo.search.driver import _stop_workers

    @ray.remote(num_cpus=1)
    class Starting:
        def __init__(self, flag: str) -> None:
            time.sleep(2.0)  # a sweep worker importing torch and MuJoCo
            open(flag, "w").close()

        def pid(self) -> int:
            return os.getpid()

    total = ray.cluster_resources()["CPU"]
    up, killed = tmp_path / "up", tmp_path / "killed"
    _stop_workers([Starting.remote(str(up))], wait_s=30.0)
    assert up.exists()  # it finished starting before it was killed
    _stop_workers([Starting.remote(str(killed))], wait_s=0.0)  # a failing sweep does not wait
    deadline = time.time() + 30
    while ray.available_resources().get("CPU", 0) < total and time.time() < deadline:
        time.sleep(0.2)
    assert ray.available_resources().get("CPU", 0) == total  # every CPU back for the next sweep
    time.sleep(3.0)
    assert not killed.exists()  # killed before its constructor ended
