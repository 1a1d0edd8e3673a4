"""Submitting a sweep or a study to a running Ray cluster as a Ray job: ``--submit``, ``make sweep``/``make paper``.

The client checks everything it can before the cluster spends anything: the config, the output root (absolute or a
URI: a relative path would land in the job's unpacked working directory and be lost), the basis. The job's working
directory holds just the validated config and, for a spectral space, the basis it names, so the driver on the head
runs exactly what was checked here (workers get the design space from the driver, so they need no file). The
client then follows the job's logs; Ctrl-C stops following, not the job, and says how to stop it.

Token authentication stays on: the client sends the cluster's token (``RAY_AUTH_MODE=token``, set here unless
given, and the token from ``RAY_AUTH_TOKEN_PATH``, ``RAY_AUTH_TOKEN`` or ``~/.ray/auth_token``).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import os
import shlex
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from coevo.config import ConfigError, write_config
from coevo.errors import InputError
from coevo.experiment import ExperimentConfig, method_name
from coevo.location import is_uri
from coevo.rl.basis import ensure_basis
from coevo.rl.train import design_space


def dashboard_address(address: str | None) -> str:
    """The cluster's job API address: ``address``, else ``RAY_API_SERVER_ADDRESS`` or ``RAY_ADDRESS``, as http URL."""
    address = address or os.environ.get("RAY_API_SERVER_ADDRESS") or os.environ.get("RAY_ADDRESS")
    if not address:
        raise ConfigError("--submit needs the cluster's dashboard address: --address http://HEAD:8265 or RAY_ADDRESS")
    return address if "://" in address else f"http://{address}"


def check_output_root(out: str | None, flag: str = "--out") -> str:
    """``out`` if the job's driver can write it where the user will find it: an absolute path or a URI."""
    if not out or not (is_uri(out) or Path(out).is_absolute()):
        raise ConfigError(
            f"{flag} {out or '(none)'}: a submitted sweep needs an absolute path on the cluster or a URI "
            "(s3://bucket/prefix); a relative one would land in Ray's unpacked working copy and be lost"
        )
    return out


def job_files(cfg: ExperimentConfig, folder: Path) -> list[str]:
    """Write the job's working directory (config, basis) into ``folder``; return the sweep's own arguments."""
    if cfg.design.space == "spectral":
        ensure_basis(cfg)  # a missing basis is made here, as coevo train does
        design_space(cfg)  # a foreign basis fails here, not on the cluster
        shutil.copyfile(cfg.design.basis, folder / "basis.npz")
        cfg = dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, basis="basis.npz"))
    for key in ("controller", "start"):
        value = getattr(cfg.sweep, key)
        if value is not None and not is_uri(value) and not Path(value).is_absolute():
            raise ConfigError(f"sweep.{key} {value}: give the job an absolute path on the cluster or a URI")
    write_config(cfg, folder / "config.yaml")
    return ["--config", "config.yaml"]


def submit(
    cfg: ExperimentConfig | None,
    out: str | None,
    address: str | None = None,
    resume: str | None = None,
    overrides: tuple[str, ...] = (),
    stream: TextIO | None = None,
) -> int:
    """Submit ``coevo sweep`` (a new sweep of ``cfg`` into ``out``, or ``--resume`` of a folder) and follow its logs.

    Returns the exit status: 0 when the job succeeded, 1 when it failed or was stopped, 130 after Ctrl-C (the job
    goes on).
    """
    api = dashboard_address(address)
    workdir = Path(tempfile.mkdtemp(prefix="coevo-job-"))
    if resume is not None:
        check_output_root(resume, "--resume")
        args = ["--resume", resume, *[a for kv in overrides for a in ("--set", kv)]]
        name = "resume"
    else:
        assert cfg is not None
        args = [*job_files(cfg, workdir), "--out", check_output_root(out)]
        name = method_name(cfg)
    return run_job(api, workdir, ["sweep", *args], f"coevo-sweep-{name}", out or resume, stream)


def submit_study(study: Any, out: str | None, address: str | None = None, resume: str | None = None,
                 stream: TextIO | None = None) -> int:  # fmt: skip
    """Submit ``coevo study`` as a Ray job and follow its logs (exit status as :func:`submit`).

    The job's working directory holds the study's resolved plan (every run's validated config) with the spectral
    bases it needs, so the driver on the head runs exactly what was checked here and needs no file of this machine.
    """
    from coevo.rl.checkpoint import file_sha256

    api = dashboard_address(address)
    workdir = Path(tempfile.mkdtemp(prefix="coevo-job-"))
    if resume is not None:
        args = ["--resume", check_output_root(resume, "--resume")]
        name = "resume"
    else:
        root = check_output_root(out)
        plan = study.to_plan()
        (workdir / "bases").mkdir()
        for run in plan["runs"]:
            design = run["config"]["design"]
            if design["space"] != "spectral":
                continue
            ensure_basis(next(r.cfg for r in study.runs if r.run_id == run["run_id"]), stream)
            local = f"bases/{file_sha256(design['basis'])[:16]}.npz"
            shutil.copyfile(design["basis"], workdir / local)
            design["basis"] = local  # the job's working directory is the driver's current one
        (workdir / "plan.json").write_text(json.dumps(plan, indent=1) + "\n")
        if study.source:
            (workdir / "study.yaml").write_text(study.source)
        args = ["plan.json", "--out", root]
        name = study.name
    return run_job(api, workdir, ["study", *args], f"coevo-study-{name}", out or resume, stream)


def run_job(api: str, workdir: Path, args: list[str], prefix: str, where: str | None, stream: TextIO | None) -> int:
    """Submit ``coevo ARGS`` with ``workdir`` as the job's working directory, follow its logs, return its status."""
    os.environ.setdefault("RAY_AUTH_MODE", "token")  # read when Ray is imported: send the token
    from ray.job_submission import JobStatus, JobSubmissionClient

    try:
        client = JobSubmissionClient(api)
    except Exception as err:  # ConnectionError, AuthenticationError, RuntimeError… all mean: no cluster for us
        raise InputError(f"--submit {api}: {type(err).__name__}: {str(err).splitlines()[0]}") from None
    job_id = f"{prefix}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    entrypoint = shlex.join(["coevo", *args])
    client.submit_job(entrypoint=entrypoint, submission_id=job_id, runtime_env={"working_dir": str(workdir)})
    shutil.rmtree(workdir, ignore_errors=True)

    def say(text: str) -> None:
        if stream is not None:
            stream.write(text)
            stream.flush()

    say(f"submitted {job_id} to {api}: {entrypoint}\n")
    try:
        asyncio.run(_follow(client, job_id, say))
    except KeyboardInterrupt:
        say(
            f"\nstopped following {job_id}; the {args[0]} keeps running on the cluster.\n"
            f"  follow it: ray job logs --follow {job_id} --address {api}\n"
            f"  stop it:   ray job stop {job_id} --address {api}\n"
        )
        return 130
    status = client.get_job_status(job_id)
    if status != JobStatus.SUCCEEDED:
        info = client.get_job_info(job_id)
        say(f"{job_id} {status.value}: {info.message or ''}\n")
        return 1
    say(f"{job_id} succeeded; results in {where}\n")
    return 0


async def _follow(client: Any, job_id: str, say: Callable[[str], None]) -> None:
    async for lines in client.tail_job_logs(job_id):
        say(lines)
