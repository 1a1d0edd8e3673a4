"""The cluster path, rehearsed: a Ray head started as its own process with ``ray start --head`` (every port on
127.0.0.1, token auth on), ``make sweep`` with ``RAY_ADDRESS`` submitting the sweep as a Ray job, Ctrl-C on the
client, a resume submitted the same way, and clients without the token refused."""

import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import pytest
import yaml
from test_sweep import TINY, keys

from coevo.config import to_dict
from coevo.experiment import load
from coevo.results import load as load_table
from coevo.search.driver import sweep

pytestmark = pytest.mark.own_ray  # clusters of its own and jobs that find their Ray from the environment

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(home: Path) -> dict[str, str]:
    """A client's (or the head's) environment: its own HOME with the token under ~/.ray, token auth on."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_") or k == "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    env.update(HOME=str(home), RAY_AUTH_MODE="token", RAY_USAGE_STATS_ENABLED="0",
               PATH=f"{BIN}{os.pathsep}{env.get('PATH', '')}")  # fmt: skip
    return env


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    """``ray start --head`` on loopback as the README's cluster section does it; stopped by pid afterwards."""
    home = tmp_path_factory.mktemp("home")
    (home / ".ray").mkdir()
    (home / ".ray" / "auth_token").write_text(secrets.token_hex(32))
    temp = Path(tempfile.mkdtemp(prefix="rh-"))  # short: Ray's socket paths must fit in 107 characters
    gcs, dash = _free_port(), _free_port()
    cmd = [str(BIN / "ray"), "start", "--head", f"--port={gcs}", "--dashboard-host=127.0.0.1",
           f"--dashboard-port={dash}", f"--ray-client-server-port={_free_port()}",
           f"--dashboard-agent-listen-port={_free_port()}", "--num-cpus=2", f"--temp-dir={temp}",
           "--disable-usage-stats"]  # fmt: skip
    subprocess.run(cmd, env=_env(home), check=True, capture_output=True, timeout=120)
    info = {"home": home, "api": f"http://127.0.0.1:{dash}", "gcs": f"127.0.0.1:{gcs}", "temp": temp}
    try:
        # Ready when the autoscaler reports the node and the job API answers (seconds on a busy machine).
        for _ in range(60):
            status = _ray(info, "status", "--address", info["gcs"], timeout=60)
            jobs = _ray(info, "job", "list", "--address", info["api"], timeout=60)
            if "CPU" in status.stdout and jobs.returncode == 0:
                break
            time.sleep(2)
        yield info
    finally:
        # Never `ray stop` (it kills every Ray process on the machine): the head's processes name its temp folder.
        mine = [p for p in psutil.process_iter(["cmdline"]) if str(temp) in " ".join(p.info["cmdline"] or [])]
        for p in mine:
            p.terminate()
        _, alive = psutil.wait_procs(mine, timeout=10)
        for p in alive:
            p.kill()


@pytest.fixture(scope="module")
def job_config(small_basis_file, tmp_path_factory):
    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}"])
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    return path


def _ray(head, *args, home=None, timeout=300):
    env = _env(home or head["home"])
    return subprocess.run([str(BIN / "ray"), *args], env=env, capture_output=True, text=True, timeout=timeout)


def _read_until(proc, text, timeout):
    out, end = [], time.time() + timeout
    while time.time() < end:
        line = proc.stdout.readline()
        if not line:
            break
        out.append(line)
        if text in line:
            return "".join(out)
    raise AssertionError(f"{text!r} not seen in:\n{''.join(out)}")


def test_make_sweep_submits_to_the_cluster_and_ctrl_c_leaves_the_job_running(head, job_config, tmp_path):
    out = tmp_path / "results" / "sweep"
    env = _env(head["home"]) | {"RAY_ADDRESS": head["api"]}
    make = ["make", "-s", "--no-print-directory", "sweep", f"CONFIG={job_config}", f"OUT={out}"]
    proc = subprocess.Popen(make, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)  # fmt: skip
    try:
        seen = _read_until(proc, "gen 1/2", timeout=240)  # the job's own progress, followed on the client
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    said = seen + rest
    job_id = said.split("submitted ", 1)[1].split()[0]
    assert "the sweep keeps running on the cluster" in said and f"ray job stop {job_id}" in said
    assert proc.returncode != 0
    # The job went on without the client: follow it to the end with Ray's own CLI, then read its results.
    logs = _ray(head, "job", "logs", "--follow", job_id, "--address", head["api"])
    assert logs.returncode == 0, logs.stderr
    status = _ray(head, "job", "status", job_id, "--address", head["api"])
    assert "succeeded" in (status.stdout + status.stderr).lower()
    got, cand = keys(out)
    assert got == [(g, i) for g in range(2) for i in range(3)] and (cand.status == "ok").all()
    assert (out / "basis.npz").is_file() and (out / "controller").is_dir()

    # A resume submitted the same way runs in a fresh job directory: the sweep folder's own basis is used.
    resume = [str(BIN / "coevo"), "sweep", "--submit", "--resume", str(out), "--set", "sweep.generations=3"]
    done = subprocess.run(resume, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "gen 3/3" in done.stderr and "succeeded" in done.stderr
    got, _ = keys(out)
    assert got == [(g, i) for g in range(3) for i in range(3)]
    assert load_table(out, "generations").generation.tolist() == [0, 1, 2]


def test_clients_without_the_token_are_refused(head, job_config, tmp_path):
    # ray status with the token sees the head's 2 CPUs; without it (an empty ~/.ray), it is refused.
    ok = _ray(head, "status", "--address", head["gcs"], timeout=60)
    assert ok.returncode == 0 and "2.0 CPU" in ok.stdout, ok.stdout + ok.stderr
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    refused = _ray(head, "status", "--address", head["gcs"], home=stranger, timeout=60)
    assert refused.returncode != 0
    wrong = tmp_path / "wrong"
    (wrong / ".ray").mkdir(parents=True)
    (wrong / ".ray" / "auth_token").write_text(secrets.token_hex(32))
    for home in (stranger, wrong):
        env = _env(home) | {"RAY_ADDRESS": head["api"]}
        cmd = [str(BIN / "coevo"), "sweep", "--submit", "--config", str(job_config), "--out", str(tmp_path / "x")]
        run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        assert run.returncode == 2, run.stdout + run.stderr
        assert "authentication" in run.stderr.lower() and "Traceback" not in run.stderr
    assert not (tmp_path / "x").exists()


def test_make_sweep_refuses_a_relative_output_for_a_cluster(job_config):
    env = _env(Path("/nonexistent")) | {"RAY_ADDRESS": "http://127.0.0.1:9"}
    make = ["make", "-s", "--no-print-directory", "sweep", f"CONFIG={job_config}", "OUT=results/x"]
    run = subprocess.run(make, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode != 0 and "OUT must be an absolute path or a URI" in run.stdout + run.stderr


def test_a_sweep_submitted_to_or_joining_a_two_node_cluster_runs_on_both_nodes(job_config, tmp_path, monkeypatch):
    # Two nodes on loopback (ray.cluster_utils.Cluster) answer the job API once each node's dashboard agent has a
    # port of its own: with the default one, the second node's agent cannot bind and submissions get "No available
    # agent to submit job".
    from ray.cluster_utils import Cluster

    from coevo.search import cluster as coevo_cluster

    monkeypatch.setenv("PATH", f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")  # the job's `coevo`
    coevo_cluster.ensure_token_file()  # the session's token (conftest), the client's too
    dash = _free_port()
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": True,
                "dashboard_host": "127.0.0.1", "dashboard_port": dash,
                "dashboard_agent_listen_port": _free_port()})  # fmt: skip
    try:
        c.add_node(num_cpus=1, dashboard_agent_listen_port=_free_port())
        c.wait_for_nodes()
        out = tmp_path / "two-nodes"
        env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_ADDRESS": f"http://127.0.0.1:{dash}"}
        cmd = [str(BIN / "coevo"), "sweep", "--submit", "--config", str(job_config), "--out", str(out),
               "--set", "sweep.generations=1", "--set", "sweep.population=4"]  # fmt: skip
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        got, cand = keys(out)
        assert got == [(0, i) for i in range(4)]
        assert cand.node.nunique() == 2  # a worker on each node, through the same submission path
        # A driver here that joins the cluster by its address (coevo sweep --address) spreads its workers too.
        joined = tmp_path / "joined"
        sweep(load(str(job_config), ["sweep.generations=1", "sweep.population=4"]), joined, address=c.address)
        got, cand = keys(joined)
        assert got == [(0, i) for i in range(4)] and cand.node.nunique() == 2
    finally:
        coevo_cluster.stop()
        c.shutdown()


def test_a_study_submitted_to_the_cluster_runs_its_plan_there(head, job_config, tmp_path):
    # The job's working directory holds the resolved plan and the basis it needs, nothing of this machine's paths.
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"name": "submitted", "base": str(job_config),
                                     "set": {"train.iterations": 3, "train.checkpoint_every": 2},
                                     "grid": {"design": ["sde", "fixed"]}}))  # fmt: skip
    out = tmp_path / "root"
    env = _env(head["home"]) | {"RAY_ADDRESS": head["api"]}
    cmd = [str(BIN / "coevo"), "study", str(study), "--submit", "--out", str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "[study submitted] done 2" in done.stderr and "succeeded" in done.stderr
    runs = load_table(out, "runs")
    assert sorted(runs.run_id) == ["fixed", "sde"] and (runs.status == "ok").all()
    assert (out / "sde" / "basis.npz").is_file() and (out / "study-plan.json").is_file()
    relative = ["coevo", "study", str(study), "--submit", "--out", "results/x"]
    refused = subprocess.run([str(BIN / relative[0]), *relative[1:]], env=env, capture_output=True, text=True)
    assert refused.returncode == 2 and "absolute path on the cluster or a URI" in refused.stderr
