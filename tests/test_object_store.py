"""Results on object storage: a real S3-compatible server (moto's server mode) on 127.0.0.1, pyarrow's S3 client."""

import json

import numpy as np
import pyarrow.dataset as ds
import pyarrow.fs as pafs
import pytest
import yaml
from test_sweep import TINY, keys

from coevo.cli import main
from coevo.config import to_dict
from coevo.errors import InputError
from coevo.experiment import load
from coevo.location import Location
from coevo.results import load as load_table
from coevo.results.store import StoreError, write_part
from coevo.search.driver import sweep

pytestmark = pytest.mark.own_ray  # the sweeps' workers read the S3 endpoint from the environment

BUCKET = "coevo-results"


@pytest.fixture(scope="module")
def s3():
    """An S3 endpoint on loopback with one bucket; the AWS variables point pyarrow (and boto3) at it."""
    boto3 = pytest.importorskip("boto3")
    from moto.server import ThreadedMotoServer

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    env = {"AWS_ENDPOINT_URL": f"http://{host}:{port}", "AWS_ACCESS_KEY_ID": "test", "AWS_SECRET_ACCESS_KEY": "test",
           "AWS_DEFAULT_REGION": "us-east-1"}  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        for k, v in env.items():
            mp.setenv(k, v)
        boto3.client("s3").create_bucket(Bucket=BUCKET)
        yield env
    server.stop()


def _gen_row(g: int, best: float) -> dict:
    return {"experiment": "e", "run_id": "r", "method": "sde", "terrain": "walk", "seed": 0, "generation": g,
            "best_fitness": best, "mean_fitness": 1.0, "median_fitness": 1.0, "sigma": 0.3, "mean_z": [0.0, 1.0],
            "evaluations": 4, "failures": 0, "env_steps": 100 * (g + 1), "wall_s": 1.0, "update_rule": "best",
            "finetune_gain": 0.0, "accepted": None, "check_incumbent": None, "check_candidate": None,
            "update_effect": None, "audit_env_steps": 0,
            "code_version": "x", "config_hash": "h", "platform": "p"}  # fmt: skip


def _objects(s3_env, prefix: str) -> list[str]:
    import boto3

    listed = boto3.client("s3").list_objects_v2(Bucket=BUCKET, Prefix=prefix)
    return sorted(o["Key"] for o in listed.get("Contents", []))


def test_tables_on_s3_replace_by_name_and_read_back_validated(s3):
    run = f"s3://{BUCKET}/unit/run"
    write_part(run, "generations", "gen-00000", [_gen_row(0, 1.0)])
    write_part(run, "generations", "gen-00001", [_gen_row(1, 2.0)])
    write_part(run, "generations", "gen-00001", [_gen_row(1, 3.0)])  # a redone generation replaces its file
    assert _objects(s3, "unit/run/") == [f"unit/run/generations/gen-0000{g}.parquet" for g in (0, 1)]
    gens = load_table(run, "generations")
    assert gens.generation.tolist() == [0, 1] and gens.best_fitness.tolist() == [1.0, 3.0]
    # Plain pyarrow reads the same objects.
    fs = pafs.S3FileSystem(endpoint_override=s3["AWS_ENDPOINT_URL"])
    table = ds.dataset(f"{BUCKET}/unit/run/generations", filesystem=fs, format="parquet").to_table()
    assert sorted(table.column("best_fitness").to_pylist()) == [1.0, 3.0]
    # A corrupted object is named, not skipped.
    (Location.of(run) / "generations" / "gen-00002.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(StoreError, match=r"s3://coevo-results/unit/run/generations/gen-00002.parquet"):
        load_table(run, "generations")
    with pytest.raises(StoreError, match="no 'candidates' table"):
        load_table(f"s3://{BUCKET}/unit", "candidates")


def test_a_sweep_writes_to_s3_and_resumes_there(s3, small_basis_file):
    run = f"s3://{BUCKET}/sweeps/debug"
    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}", "sweep.generations=1"])
    assert sweep(cfg, run)["generations"] == 1
    stored = _objects(s3, "sweeps/debug/")
    assert "sweeps/debug/sweep_state.pt" in stored and "sweeps/debug/best_design.json" in stored
    # The pretrained controller is stored beside the tables, not left on the driver's disk only.
    assert any(k.startswith("sweeps/debug/controller/model_") for k in stored)
    assert "sweeps/debug/controller/config.yaml" in stored
    # Resumed from the URI (its own config, one more generation): the controller is fetched, not trained again.
    assert main(["sweep", "--resume", run, "--set", "sweep.generations=2", "--local"]) == 0
    got, cand = keys(run)
    assert got == [(g, i) for g in range(2) for i in range(3)]
    assert (cand.status == "ok").all() and np.isfinite(cand.fitness).all()
    assert load_table(run, "generations").generation.tolist() == [0, 1]
    assert [k for k in _objects(s3, "sweeps/debug/controller/") if "model_" in k] == [
        k for k in stored if k.startswith("sweeps/debug/controller/model_")
    ]
    best = json.loads(Location.of(f"{run}/best_design.json").read_text())
    assert best["fitness"] == pytest.approx(cand.fitness.max())
    rollout = ["rollout", "--design", f"{run}/best_design.json", "--steps", "2", "--set", "sim.num_envs=1"]
    assert main([*rollout, "--set", f"design.basis={small_basis_file}"]) == 0


def test_train_writes_to_s3_and_resumes_from_there(s3, small_basis_file):
    run = f"s3://{BUCKET}/train/tiny"
    sets = [*TINY, f"design.basis={small_basis_file}", "train.checkpoint_every=2", "train.keep_checkpoints=2"]
    assert main(["train", "--out", run, *[f"--set={s}" for s in [*sets, "train.iterations=5"]]]) == 0
    stored = _objects(s3, "train/tiny/")
    assert [k for k in stored if "model_" in k] == ["train/tiny/model_2.pt", "train/tiny/model_4.pt"]  # pruned there
    assert {"train/tiny/config.yaml", "train/tiny/learned_design.json", "train/tiny/basis.npz"} <= set(stored)
    assert load_table(run, "training").iteration.tolist() == list(range(5))
    # Resumed from the URI alone (a fresh working copy, as on another node), with a larger budget.
    assert main(["train", "--resume", run, "--set", "train.iterations=8"]) == 0
    assert load_table(run, "training").iteration.tolist() == list(range(8))  # every iteration once
    assert main(["eval", run, "--episodes", "1"]) == 2  # eval reads local checkpoints: named, not a traceback


def test_a_study_on_s3_runs_and_reports_from_the_bucket(s3, small_basis_file, tmp_path):
    from coevo.analysis.report import report
    from coevo.search.study import load_study, run_study

    base = tmp_path / "tiny.yaml"
    sets = [*TINY, f"design.basis={small_basis_file}", "train.iterations=4", "train.checkpoint_every=2"]
    base.write_text(yaml.safe_dump(to_dict(load("ppo", sets))))
    study = tmp_path / "s3-study.yaml"
    study.write_text(yaml.safe_dump({"name": "s3", "base": "tiny.yaml", "grid": {"design": ["sde", "fixed"]}}))
    root = f"s3://{BUCKET}/studies/s3"
    result = run_study(load_study(study), root)
    assert result["ok"] == 2
    runs = load_table(root, "runs")
    assert sorted(runs.run_id) == ["fixed", "sde"] and (runs.status == "ok").all()
    assert all(f.startswith(root) for f in runs.folder)
    stored = _objects(s3, "studies/s3/")
    assert "studies/s3/study-plan.json" in stored and "studies/s3/sde/model_3.pt" in stored
    assert load_table(root, "training").groupby("run_id").iteration.max().tolist() == [3, 3]
    page = report([root], tmp_path / "report", frames=0)
    assert "study grid" in page["figures"] and (tmp_path / "report" / "study-grid.png").stat().st_size > 0
    assert "Study s3: grid" in (tmp_path / "report" / "summary.md").read_text()


def test_uris_that_cannot_work_are_refused_before_any_work(s3, tmp_path, capsys):
    with pytest.raises(InputError, match="nosuch://x: not a filesystem URI"):
        Location.of("nosuch://x")
    assert main(["sweep", "--resume", f"s3://{BUCKET}/nothing-here", "--local"]) == 2
    assert "no config.yaml" in capsys.readouterr().err
