"""The files of cluster/: the launcher YAMLs against Ray's own schema, the RayJob manifest, the Dockerfile, and
the versions they install against pyproject.toml and the Makefile."""

import copy
import re
import tomllib
from pathlib import Path

import jsonschema
import pytest
import yaml
from ray.autoscaler._private.util import prepare_config, validate_config

ROOT = Path(__file__).resolve().parents[1]
CLUSTER = ROOT / "cluster"
LAUNCHERS = ["aws.yaml", "onprem.yaml"]


def _pins() -> dict[str, str]:
    """The versions the project pins: Ray in pyproject.toml, torch in the Makefile's install."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    ray = next(re.search(r"==([\d.]+)", d).group(1) for d in deps if d.startswith("ray["))
    torch = re.search(r"pip install -q torch==([\d.]+)", (ROOT / "Makefile").read_text()).group(1)
    return {"ray": ray, "torch": torch}


@pytest.mark.parametrize("name", LAUNCHERS)
def test_launcher_configs_validate_against_rays_schema(name):
    config = yaml.safe_load((CLUSTER / name).read_text())
    validate_config(prepare_config(copy.deepcopy(config)))  # Ray's default merging, then its JSON schema
    broken = copy.deepcopy(config) | {"setup_comands": []}  # a typo is caught: the schema is strict
    with pytest.raises(jsonschema.ValidationError):
        validate_config(prepare_config(broken))


@pytest.mark.parametrize("name", LAUNCHERS)
def test_launcher_configs_install_as_the_makefile_does_and_keep_auth_on(name):
    config = yaml.safe_load((CLUSTER / name).read_text())
    setup = config["setup_commands"]
    pins = _pins()
    assert "cd ~/coevo && make install" in setup  # the Makefile's own install: CPU torch first, then the package
    check = setup[-1]
    assert f"ray.__version__ == '{pins['ray']}'" in check and f"== '{pins['torch']}'" in check
    assert config["file_mounts"]["~/.ray/auth_token"] == "~/.ray/auth_token"  # the token reaches every node
    for cmd in config["head_start_ray_commands"][1:] + config["worker_start_ray_commands"][1:]:
        assert "RAY_AUTH_MODE=token" in cmd and "coevo/.venv/bin" in cmd
    head = config["head_start_ray_commands"][-1]
    assert "--dashboard-host=127.0.0.1" in head  # reached through `ray dashboard`, never open to the world


def test_the_rayjob_manifest_has_what_kuberay_requires():
    job = yaml.safe_load((CLUSTER / "kuberay-rayjob.yaml").read_text())
    assert job["apiVersion"] == "ray.io/v1" and job["kind"] == "RayJob" and job["metadata"]["name"]
    spec = job["spec"]
    assert spec["entrypoint"].startswith("coevo sweep --config paper")
    out = spec["entrypoint"].split("--out", 1)[1].split()[0]
    assert out.startswith("s3://")  # the pods' disks go with the job: results to object storage
    cluster = spec["rayClusterSpec"]
    assert cluster["rayVersion"] == _pins()["ray"] and cluster["authOptions"]["mode"] == "token"
    head = cluster["headGroupSpec"]
    assert isinstance(head["rayStartParams"], dict) and head["template"]["spec"]["containers"][0]["image"]
    for group in cluster["workerGroupSpecs"]:
        assert group["groupName"] and isinstance(group["rayStartParams"], dict)
        assert group["minReplicas"] <= group["replicas"] <= group["maxReplicas"]
        container = group["template"]["spec"]["containers"][0]
        assert container["image"] == head["template"]["spec"]["containers"][0]["image"]
        assert container["resources"]["requests"]["cpu"]


def test_the_dockerfile_installs_with_the_makefile():
    lines = [line.strip() for line in (CLUSTER / "Dockerfile").read_text().splitlines()]
    copied = " ".join(line for line in lines if line.startswith("COPY"))
    for needed in ("pyproject.toml", "Makefile", "README.md", "coevo"):
        assert needed in copied
    assert any(line.startswith("RUN make install") for line in lines)
    python = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"]
    base = next(line for line in lines if line.startswith("FROM"))
    version = tuple(int(v) for v in re.search(r"python:(\d+)\.(\d+)", base).groups())
    assert version >= tuple(int(v) for v in python.lstrip(">=").split("."))
    # The job's basis path is the one the image builds.
    job = yaml.safe_load((CLUSTER / "kuberay-rayjob.yaml").read_text())
    assert "design.basis=/app/results/basis/basis.npz" in job["spec"]["entrypoint"]
    assert "WORKDIR /app" in lines and "RUN coevo basis --if-missing" in lines
