"""``coevo report`` on tiny real runs (two methods trained a few iterations, a two-generation sweep), partial
folders, and ``coevo render``'s video."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
from test_sweep import TINY as SWEEP_TINY
from test_train import TINY as TRAIN_TINY

from coevo.analysis.report import report
from coevo.cli import main
from coevo.errors import InputError
from coevo.experiment import load
from coevo.results import load as coevo_load
from coevo.rl.train import train
from coevo.search.driver import sweep

pytestmark = pytest.mark.shared_ray  # the module's sweep runs on the suite's shared local Ray (conftest)

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def runs(tmp_path_factory, small_basis_file):
    root = tmp_path_factory.mktemp("runs")
    for method in ("default", "fixed"):
        cfg = load(method, [*TRAIN_TINY, "train.iterations=6", f"design.basis={small_basis_file}"])
        train(cfg, root / "learning" / method)
    sweep(load("ppo", [*SWEEP_TINY, f"design.basis={small_basis_file}"]), root / "sweeps" / "debug")
    return root


def _image(path):
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.01  # not a blank canvas
    return img


def test_a_report_has_every_figure_and_the_summary(runs, tmp_path):
    result = report([runs], tmp_path / "report", frames=0)
    assert result["runs"] == 4  # two training runs, the sweep, and the sweep's pretrained controller
    assert set(result["figures"]) == {"learning curves", "CMA-ES progress", "spectral basis", "evolved triads"}
    for path in result["figures"].values():
        _image(path)
    page = Path(result["page"]).read_text()
    assert page.count("data:image/png;base64,") == 4 and "Summary by method" in page
    summary = (tmp_path / "report" / "summary.csv").read_text().splitlines()
    assert len(summary) == 5 and summary[0].startswith("run,kind,experiment,method,terrain,seed")
    md = (tmp_path / "report" / "summary.md").read_text()
    assert "| train | fixed | fixed | walk | 6 |" in md and "| sweep | sweep-sde | sde | walk | 2 |" in md
    # The sweep's 2-iteration pretraining is not averaged with the 6-iteration sde run.
    assert "| train | sde | sde | walk | 2 | 1 |" in md and "| train | sde | sde | walk | 6 | 1 |" in md
    # The sweep's inner loop, from its own candidates: the mean gain of fine-tuning and the update rule.
    import pandas as pd

    inner = pd.read_csv(tmp_path / "report" / "inner_loop.csv")
    cand = coevo_load(runs / "sweeps" / "debug", "candidates")
    assert inner.gain_mean.tolist() == pytest.approx([round((cand.fitness - cand.return_before).mean(), 1)], abs=0.06)
    assert inner.update_rule.tolist() == ["checked"] and "## Sweeps: the inner loop" in md
    # What is there and complete is not reported missing.
    assert not [m for m in result["missing"] if "learning" in m or "basis" in m]
    # Each run names the platform that computed it (all this machine here), and so does each group of seeds.
    from coevo.rl.train import host_platform

    assert (pd.read_csv(tmp_path / "report" / "summary.csv").platform == host_platform()).all()
    assert host_platform() in md.split("## By run")[0]


def test_figures_differ_between_methods(runs, tmp_path):
    a = report([runs / "learning" / "default"], tmp_path / "sde", frames=0)
    b = report([runs / "learning" / "fixed"], tmp_path / "fixed", frames=0)
    ia, ib = _image(a["figures"]["learning curves"]), _image(b["figures"]["learning curves"])
    assert ia.shape != ib.shape or np.abs(ia - ib).mean() > 1e-3
    # The fixed body has no design space: its "design" is the unmodified body, a radar of ones.
    assert "evolved triads" in a["figures"]


def test_a_partial_folder_is_reported_with_what_is_missing(runs, tmp_path):
    partial = tmp_path / "partial"
    shutil.copytree(runs / "sweeps" / "debug", partial)
    shutil.rmtree(partial / "generations")
    (partial / "best_design.json").unlink()
    shutil.rmtree(partial / "controller")
    result = report([partial], tmp_path / "out", frames=0)
    missing = " ".join(result["missing"])
    assert "no generations rows yet" in missing and "no best_design.json yet" in missing
    assert "learning curves: no training run" in missing and "CMA-ES progress: no sweep with generations" in missing
    assert Path(result["page"]).is_file() and "spectral basis" in result["figures"]  # the sweep's basis.npz


def test_an_empty_or_foreign_folder_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "foreign" / "data").mkdir(parents=True)
    (tmp_path / "foreign" / "data" / "x.parquet").write_bytes(b"not ours")
    for d in ("empty", "foreign"):
        with pytest.raises(InputError, match="no coevo run below it"):
            report([tmp_path / d], tmp_path / "out")
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err


def _env():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # the CLI picks headless EGL itself
    return env | {"PATH": f"{BIN}{os.pathsep}{env.get('PATH', '')}"}


def test_render_writes_a_video_of_the_expected_frames_and_size(runs, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "walk.mp4"
    cmd = [str(BIN / "coevo"), "render", str(runs / "sweeps" / "debug" / "shared"), "--design",
           str(runs / "sweeps" / "debug" / "best_design.json"), "--seconds", "0.4", "--fps", "20", "--width", "160",
           "--height", "120", "--out", str(out), "--policy", "expected", "--json"]  # fmt: skip
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["policy"] == "expected"
    frames = list(iio.imiter(out, plugin="FFMPEG"))
    assert len(frames) == result["frames"] >= 1 and frames[0].shape == (120, 160, 3)
    # 0.4 s at 20 fps: 8 frames, fewer only if the body fell first.
    assert result["frames"] == 8 if result["end"] == "time up" else 1 <= result["frames"] <= 8
    assert result["fps"] == pytest.approx(20) and np.std(frames[0]) > 1
    assert set(result["gait"]) >= {"speed", "step_frequency", "symmetry"}
    # A .jpg name is a still of the same rollout: --frames frames side by side (fewer only if it fell first).
    still = tmp_path / "walk.jpg"
    base = [*cmd[: cmd.index("--out")], "--policy", "expected"]
    done = subprocess.run([*base, "--out", str(still), "--frames", "3", "--json"], env=_env(),
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    shown = json.loads(done.stdout)
    assert shown["image"] == str(still) and 1 <= shown["frames"] <= 3 and shown["gait"] == result["gait"]
    assert _image(still).shape == (120, 160 * shown["frames"], 3)
    bad = subprocess.run([*base, "--out", str(tmp_path / "walk.tiff")], env=_env(),
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert bad.returncode == 2 and ".jpg or .png" in bad.stderr and not (tmp_path / "walk.tiff").exists()


def test_a_report_embeds_frames_of_each_runs_best_design(runs, tmp_path):
    out = tmp_path / "with-frames"
    cmd = [str(BIN / "coevo"), "report", str(runs / "sweeps"), "--out", str(out), "--frames", "2", "--json"]
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert len(result["frames"]) == 2  # the sweep (shared controller + best design) and its pretrained controller
    for path in result["frames"].values():
        strip = _image(path)
        assert strip.shape[1] >= 320  # frames side by side
    page = Path(result["page"]).read_text()
    assert "<h2>Gaits</h2>" in page and page.count("data:image/jpeg;base64,") == 2


def test_the_readme_pandas_session_runs_on_a_real_sweep(runs, tmp_path, monkeypatch, capsys):
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Analysis with pandas", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    line = 'sweep = "results/default-sweep"'
    assert line in code  # the snippet names the folder on this line; the test points it at its own sweep
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace(line, f'sweep = "{runs / "sweeps" / "debug"}"'), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "fine-tuning adds" in out and "gait_speed" in out
    assert (tmp_path / "fitness.png").stat().st_size > 1000


def test_the_comparison_tells_a_clear_difference_from_seed_noise():
    import pandas as pd

    from coevo.analysis import comparison

    def rows(kind, method, returns, terrain="walk"):
        return [{"kind": kind, "method": method, "terrain": terrain, "seed": s, "return_mean": r,
                 "return_before": r - 5, "length_mean": 100.0, "fell_fraction": 1.0}
                for s, r in enumerate(returns)]  # fmt: skip

    finals = pd.DataFrame(
        rows("train", "sde", [1500, 1510, 1490])
        + rows("sweep", "sde", [1000, 1020, 990])
        + rows("sweep", "direct", [1300, 900, 1700])  # spread over seeds as large as the differences
        + rows("sweep", "fixed", [200, 210, 190])
    )
    bodies = comparison.final_bodies(finals).set_index("entrant")
    assert list(bodies.index) == ["design policy", "CMA-ES spectral", "CMA-ES direct", "fixed body"]
    assert bodies.loc["design policy", "return_mean"] == pytest.approx(1500)
    assert bodies.loc["CMA-ES direct", "ci95"] > 10 * bodies.loc["design policy", "ci95"]
    assert bodies["eval_se"].isna().all()  # rows without their episodes' spread: the evaluation noise is unknown
    noisy = finals.assign(return_std=400.0, episodes=[64 if m == "direct" else 16 for m in finals["method"]])
    se = comparison.final_bodies(noisy).set_index("entrant")["eval_se"]
    assert se["CMA-ES direct"] == pytest.approx(50) and se["design policy"] == pytest.approx(100)
    assert bodies["finetune_se"].isna().all()  # one fine-tuning per body: its own noise is not measured
    repeated = finals.assign(finetunes=[4 if m == "direct" else 1 for m in finals["method"]],
                             finetune_sd=[120.0 if m == "direct" else np.nan for m in finals["method"]])  # fmt: skip
    ft = comparison.final_bodies(repeated).set_index("entrant")["finetune_se"]
    assert ft["CMA-ES direct"] == pytest.approx(60) and ft.drop("CMA-ES direct").isna().all()
    diffs = comparison.differences(finals).set_index(["a", "b"])
    assert diffs.loc[("design policy", "CMA-ES spectral"), "beyond_seed_noise"]
    assert diffs.loc[("design policy", "CMA-ES spectral"), "verdict"] == "design policy > CMA-ES spectral"
    assert diffs.loc[("CMA-ES spectral", "fixed body"), "bootstrap_lo"] > 0
    assert not diffs.loc[("design policy", "CMA-ES direct"), "beyond_seed_noise"]
    assert not diffs.loc[("CMA-ES spectral", "CMA-ES direct"), "beyond_seed_noise"]
    assert diffs.loc[("design policy", "CMA-ES spectral"), "paired_seeds"] == 3
    # Paired by seed (the same evaluation starts): a small difference that every seed shows, under a shared luck of
    # the starts as large as the returns, is told apart by the paired test and not by the unpaired one.
    luck = [800, 1500, 2200]
    shared = pd.DataFrame(
        rows("train", "sde", [x + 50 for x in luck]) + rows("sweep", "sde", [luck[0], luck[1] + 8, luck[2] - 6])
    )
    pair = comparison.differences(shared).iloc[0]
    assert pair.paired_p < 0.05 and pair.welch_p > 0.5 and pair.verdict == "within seed noise"
    # Steps to threshold: the first env steps at which a run's running best reaches the level.
    runs = pd.DataFrame([{"run_id": "a", "kind": "sweep", "method": "sde", "terrain": "walk", "seed": 0},
                         {"run_id": "b", "kind": "sweep", "method": "sde", "terrain": "walk", "seed": 1}])  # fmt: skip

    def gens(*fitness):
        return pd.DataFrame({"generation": [0, 1, 2], "env_steps": [10, 20, 30], "mean_fitness": list(fitness)})

    prog = comparison.progress(runs, {"a": gens(1.0, 5.0, 3.0), "b": gens(1.0, 2.0, 4.0)})
    assert prog.loc[prog.run_id == "a", "best"].tolist() == [1.0, 5.0, 5.0]
    assert comparison.thresholds(prog, (0.8,)) == {"walk": [4.0]}
    steps = comparison.steps_to_threshold(prog, {"walk": [4.0, 4.5]}).set_index("level")
    assert steps.loc[4.0, "reached"] == 2 and steps.loc[4.0, "median_env_steps"] == 25
    assert steps.loc[4.5, "reached"] == 1 and steps.loc[4.5, "median_env_steps"] == 20


def test_searches_whose_bodies_met_another_ground_are_told_apart_by_where_they_searched():
    import pandas as pd

    from coevo.analysis.comparison import final_bodies, with_entrants

    mix = "walk:0.5+stair:0.5"
    finals = pd.DataFrame({
        "kind": ["sweep"] * 4 + ["train"], "method": ["sde"] * 5, "terrain": [mix] * 4 + ["walk"],
        "searched_on": [mix, mix, "stair", "stair", "walk"], "return_mean": [10.0, 20.0, 5.0, 7.0, 3.0],
        "return_before": 0.0, "length_mean": 10.0, "fell_fraction": 1.0,
    })  # fmt: skip
    names = with_entrants(finals)["entrant_name"].tolist()
    assert names == ["CMA-ES spectral"] * 2 + ["CMA-ES spectral (searched on stair)"] * 2 + ["design policy"]
    table = final_bodies(finals).set_index("entrant")
    assert table.loc["CMA-ES spectral", "return_mean"] == 15.0 and table.loc["CMA-ES spectral", "seeds"] == 2
    assert table.loc["CMA-ES spectral (searched on stair)", "return_mean"] == 6.0


def test_a_sweeps_best_and_mean_bodies_are_two_entrants_not_more_seeds_of_one():
    import pandas as pd

    from coevo.analysis.comparison import differences, final_bodies

    finals = pd.DataFrame({
        "kind": ["sweep"] * 4, "method": ["sde"] * 4, "terrain": "walk", "seed": [0, 1, 0, 1],
        "body": ["mean", "mean", "best", "best"], "return_mean": [10.0, 14.0, 6.0, 8.0],
        "return_before": 0.0, "length_mean": 10.0, "fell_fraction": 1.0,
    })  # fmt: skip
    table = final_bodies(finals).set_index("entrant")
    assert table.seeds.to_dict() == {"CMA-ES spectral": 2, "CMA-ES spectral (mean body)": 2}
    assert table.loc["CMA-ES spectral (mean body)", "return_mean"] == 12.0
    diff = differences(finals).iloc[0]
    assert (diff.a, diff.b, diff.difference, diff.paired_seeds) == ("CMA-ES spectral", "CMA-ES spectral (mean body)",
                                                                   -5.0, 2)  # fmt: skip


def test_the_body_by_terrain_matrix_averages_seeds_per_ground():
    import math

    import pandas as pd

    from coevo.analysis.comparison import terrain_matrix

    nan = math.nan
    finals = pd.DataFrame([
        {"entrant": "universal", "return_walk": 10.0, "return_rough": 20.0, "return_hilly": nan, "return_stair": 4.0},
        {"entrant": "universal", "return_walk": 30.0, "return_rough": 40.0, "return_hilly": nan, "return_stair": 8.0},
        {"entrant": "stair", "return_walk": 1.0, "return_rough": 2.0, "return_hilly": nan, "return_stair": 9.0},
    ])  # fmt: skip
    m = terrain_matrix(finals).set_index("entrant")
    assert list(m.columns) == ["walk", "rough", "stair", "mean", "seeds"]  # hilly was not met by any body
    assert m.loc["universal", "seeds"] == 2 and m.loc["stair", "seeds"] == 1
    assert m.loc["universal", "walk"] == 20.0 and m.loc["universal", "mean"] == pytest.approx((20 + 30 + 6) / 3)
    assert m.loc["stair", "stair"] == 9.0
    # A study's run ids carry their seed: walk-seed0 and walk-seed1 are one search, cma-walk-seed10 keeps its 10.
    study = pd.DataFrame([
        {"entrant": "walk-seed0", "seed": 0, "return_walk": 1.0, "return_stair": 3.0},
        {"entrant": "walk-seed1", "seed": 1, "return_walk": 3.0, "return_stair": 5.0},
        {"entrant": "universal-seed1", "seed": 1, "return_walk": 2.0, "return_stair": 2.0},
        {"entrant": "seed1-walk", "seed": 0, "return_walk": 7.0, "return_stair": 7.0},
    ])  # fmt: skip
    m = terrain_matrix(study).set_index("entrant")
    assert list(m.index) == ["walk", "universal", "seed1-walk"]
    assert m.loc["walk", "walk"] == 2.0 and m.loc["walk", "seeds"] == 2 and m.loc["universal", "stair"] == 2.0


def _stationary_sweep(spread: float, generations: int = 40, population: int = 8, seed: int = 1) -> pd.DataFrame:
    """A candidates table whose every generation is drawn from one distribution: nothing in it gets worse."""
    rng = np.random.default_rng(seed)
    fitness = 1000.0 + spread * rng.standard_normal((generations, population))
    return pd.DataFrame([{"generation": g, "candidate": c, "status": "ok", "fitness": fitness[g, c]}
                         for g in range(generations) for c in range(population)])  # fmt: skip


def _own_collapse(candidates: pd.DataFrame) -> float:
    from coevo.analysis.inner_loop import collapse_ratio

    means = candidates.groupby("generation", as_index=False).fitness.mean()
    return collapse_ratio(means.rename(columns={"fitness": "mean_fitness"}))


def test_the_collapse_that_sampling_alone_gives_falls_with_the_spread_and_the_length_of_a_sweep():
    from coevo.analysis.inner_loop import noise_collapse

    assert noise_collapse(_stationary_sweep(0.0)) == 1.0  # no spread: no generation mean is below another
    tight, loose = noise_collapse(_stationary_sweep(100.0)), noise_collapse(_stationary_sweep(300.0))
    assert 0.8 < tight < 1.0 and loose < tight - 0.1
    assert noise_collapse(_stationary_sweep(300.0, population=16)) > loose  # a larger generation's mean is steadier
    assert noise_collapse(_stationary_sweep(300.0, generations=20)) > loose  # fewer generations, fewer dips
    assert np.isnan(noise_collapse(_stationary_sweep(300.0, generations=6)))  # none past generation 5
    # It is what stationary sweeps' own collapse ratios are: their median over 200 such sweeps lies at it.
    own = [_own_collapse(_stationary_sweep(300.0, seed=s)) for s in range(200)]
    assert float(np.median(own)) == pytest.approx(loose, abs=0.03)


def test_the_chance_of_a_collapse_from_sampling_alone_is_uniform_when_nothing_gets_worse_and_small_when_it_does():
    from coevo.analysis.inner_loop import collapse_p

    # Sweeps that never get worse: their own collapse is a typical draw of sampling, so its chance is spread evenly
    # (10 x 32). With 8 candidates each generation's spread is itself uncertain, which widens the simulated series:
    # the chance errs high there (conservative), so a small one is rarer than it would be.
    def chances(**shape: int) -> np.ndarray:
        sweeps = (_stationary_sweep(300.0, seed=s, **shape) for s in range(200))
        return np.array([collapse_p(c, _own_collapse(c)) for c in sweeps])

    of_32 = chances(generations=10, population=32)
    assert 0.4 < of_32.mean() < 0.6 and 0.03 < (of_32 < 0.1).mean() < 0.15
    of_8 = chances()
    assert 0.5 < of_8.mean() < 0.7 and (of_8 < 0.1).mean() < 0.1
    # A sweep with a real fall (every generation from 20 on 30 % lower): sampling alone almost never goes there.
    fell = _stationary_sweep(100.0)
    fell.loc[fell.generation >= 20, "fitness"] *= 0.7
    assert collapse_p(fell, _own_collapse(fell)) < 0.01
    assert collapse_p(fell, 1.0) == 1.0 and np.isnan(collapse_p(fell, float("nan")))
    assert np.isnan(collapse_p(_stationary_sweep(300.0, generations=6), 0.5))  # none past generation 5
