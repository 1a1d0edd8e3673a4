import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from coevo.morphology.spectral import SpectralBasis


def coevo(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "coevo.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=os.environ.copy(),
        timeout=300,
    )


def test_version_and_help():
    out = coevo("--version")
    assert out.returncode == 0 and out.stdout.startswith("coevo ")
    help_text = coevo("--help").stdout
    for verb in ("basis", "design", "rollout", "passive", "config", "bench"):
        assert verb in help_text


def test_basis_writes_basis_plot_and_config(tmp_path):
    out = coevo("basis", "--json", "--set", "basis.samples=400", "--set", "basis.seed=5", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    figures = json.loads(out.stdout)
    assert figures["groups"] == 40 and len(figures["cumulative_explained"]) == 10
    assert sorted(figures["cumulative_explained"]) == figures["cumulative_explained"]
    basis = SpectralBasis.load(tmp_path / "basis.npz")
    assert basis.settings["seed"] == 5 and basis.settings["samples"] == 400
    assert (tmp_path / "scree.png").read_bytes()[:4] == b"\x89PNG"
    effective = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert effective["basis"]["samples"] == 400
    np.testing.assert_allclose(
        np.loadtxt(tmp_path / "explained_variance.csv", delimiter=",", skiprows=1)[:, 2],
        100 * np.array(figures["cumulative_explained"]),
        atol=1e-3,
    )
    # An existing basis is never replaced silently.
    before = (tmp_path / "basis.npz").read_bytes()
    again = coevo("basis", "--set", "basis.samples=400", "--set", "basis.seed=6", "--out", str(tmp_path))
    assert again.returncode == 2 and "--force" in again.stderr
    assert (tmp_path / "basis.npz").read_bytes() == before
    forced = coevo(
        "basis", "--json", "--force", "--set", "basis.samples=400", "--set", "basis.seed=6", "--out", str(tmp_path)
    )
    assert forced.returncode == 0 and SpectralBasis.load(tmp_path / "basis.npz").settings["seed"] == 6


def test_design_decodes_and_reports(small_basis_file):
    z = ",".join(["0.3"] + ["0"] * 14)
    out = coevo("design", "--json", "--set", f"design.basis={small_basis_file}", "--z", z)
    assert out.returncode == 0, out.stderr
    figures = json.loads(out.stdout)
    assert figures["dim"] == 15 and len(figures["groups_triads"]) == 40
    sigmas = [t[0] for t in figures["groups_triads"].values()]
    assert max(sigmas) > 1.0 and all(t[1] == 1.0 for t in figures["groups_triads"].values())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["design", "--set", "design.space=direct", "--z", "1,2"], "length 240"),
        (["design", "--set", "design.basis=/nonexistent/b.npz"], "basis file not found"),
        (["design", "--set", "design.space=fixed", "--z", "a,b"], "--z: expected"),
        (["config", "--set", "design.kk=1"], "unknown config key 'design.kk'"),
        (["basis", "--set", "basis.samples=5"], "basis.samples"),
        (["passive", "--muscles", "nosuch_r"], "unknown muscle"),
    ],
)
def test_bad_input_is_one_line_and_status_2(args, message, tmp_path):
    out = coevo(*args, cwd=tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_passive_json(tmp_path):
    out = coevo("passive", "--json", "--out", str(tmp_path), "--muscles", "soleus_r")
    assert out.returncode == 0, out.stderr
    fig = json.loads(out.stdout)["muscles"]["soleus_r"]
    assert fig["2.0"]["FP_1.3"] > fig["1.0"]["FP_1.3"] > fig["0.5"]["FP_1.3"] > 0
    assert (tmp_path / "passive_kappa.png").exists()


def test_config_list_json():
    out = coevo("config", "--list", "--json")
    assert out.returncode == 0, out.stderr
    listed = json.loads(out.stdout)
    assert "sigma_only" in listed and "strength" in listed["sigma_only"]


def test_rollout_reports_episodes(tmp_path):
    z = ",".join(["0.5"] * 80)  # every muscle 1.5x stronger
    out = coevo(
        "rollout",
        "--json",
        "--set",
        "design.space=direct",
        "--set",
        "design.params=[sigma]",
        "--set",
        "sim.num_envs=2",
        "--set",
        "terrain=rough",
        "--z",
        z,
        "--steps",
        "60",
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    fig = json.loads(out.stdout)
    assert fig["space"] == "direct" and fig["clip_l1"] == 0 and fig["diverged"] == 0
    assert fig["summary"]["episodes"] == len(fig["episodes"]) >= 2  # random excitation falls within ~30 steps
    assert {"return", "length", "fell", "vel_reward"} <= set(fig["episodes"][0])
    assert all(0 < e["length"] <= 60 for e in fig["episodes"])


@pytest.mark.parametrize(("policy", "message"), [("fast", "--policy: expected"), ("1.5", "must lie in [0, 1]")])
def test_rollout_bad_policy(policy, message, tmp_path):
    out = coevo("rollout", "--set", "design.space=fixed", "--policy", policy, "--steps", "5", cwd=tmp_path)
    assert out.returncode == 2 and message in out.stderr
