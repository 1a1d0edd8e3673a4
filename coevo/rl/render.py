"""``coevo render``: an offscreen video of a controller walking with a body, and the gait metrics of that rollout.

MuJoCo's own renderer draws env 0 of a one-env :class:`~coevo.sim.vecenv.MyoLegVecEnv` after each control step
(every ``1 / (fps * control step)``-th one) through a camera that tracks the pelvis from the side. Rendering needs
an offscreen OpenGL, chosen by ``MUJOCO_GL`` when MuJoCo is imported: ``egl`` (a GPU, or Mesa's software EGL,
``libegl1`` + ``libgl1-mesa-dri``) or ``osmesa`` (``libosmesa6``). The rollout stops at the first episode end.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from coevo.errors import InputError
from coevo.experiment import DETERMINISTIC_POLICIES, EvalPolicy
from coevo.rl.evaluate import Controller
from coevo.sim.gait import GaitProbe, GaitTrace, gait_metrics
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

GL_BACKENDS = ("egl", "osmesa", "glfw", "glx")
STILLS = (".jpg", ".png")  # render --out names that are a strip of frames, not a video


class RenderError(InputError):
    """No offscreen OpenGL is available (MUJOCO_GL), or the output cannot be written."""


def check_gl() -> None:
    """Fail with what to install or set when MuJoCo was imported without an offscreen OpenGL backend."""
    backend = os.environ.get("MUJOCO_GL", "").lower()
    if backend not in GL_BACKENDS:
        raise RenderError(
            f"rendering needs MUJOCO_GL=egl (a GPU, or Mesa's software EGL: apt install libegl1 libgl1-mesa-dri) "
            f"or MUJOCO_GL=osmesa (apt install libosmesa6); it is {backend or 'unset'!r}"
        )


def frames(
    controller: Controller,
    triads: np.ndarray,
    terrain: str,
    seconds: float,
    fps: float = 25.0,
    width: int = 640,
    height: int = 480,
    seed: int = 0,
    summary: dict[str, Any] | None = None,
    policy: EvalPolicy = "mean",
) -> Iterator[np.ndarray]:
    """RGB frames (height, width, 3) of a deterministic rollout; ``summary`` receives its gait metrics and end.

    ``policy``: the controller's ``mean`` or its ``expected`` excitation (``coevo eval --policy``).
    """
    check_gl()
    if policy not in DETERMINISTIC_POLICIES:
        raise InputError(f"render shows a deterministic rollout: the policy is mean or expected, got {policy!r}")
    if seconds <= 0 or fps <= 0 or width < 16 or height < 16:
        raise InputError(f"render: seconds and fps must be > 0 and the size at least 16x16, got {seconds}, {fps}, "
                         f"{width}x{height}")  # fmt: skip
    from coevo.experiment import terrain_obs

    # The groups the controller reads, whatever the ground it is shown on.
    task = dataclasses.replace(controller.cfg.task, terrain_obs=terrain_obs(controller.cfg))
    env = MyoLegVecEnv(terrain, SimConfig(num_envs=1, threads=1, seed=seed), task, designs=triads)
    model, data = env.batch.model(0), env.batch.datas[0]
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # the GL backend raises several types when it cannot make a context
        env.close()
        raise RenderError(f"render: MuJoCo could not make an offscreen context with MUJOCO_GL="
                          f"{os.environ.get('MUJOCO_GL')}: {err}") from None  # fmt: skip
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = model.body("pelvis").id
    camera.distance, camera.azimuth, camera.elevation = 3.0, 0.0, -10.0  # from the side: the gait in profile
    probe = GaitProbe(model)
    control_dt = task.frame_skip * probe.timestep
    every = max(1, round(1 / (fps * control_dt)))
    steps = int(round(seconds / control_dt))
    if summary is not None:
        summary["fps"] = 1 / (every * control_dt)  # known before the first frame: a video writer needs it
    trace = GaitTrace(dt=control_dt)
    probe.sample(data, trace)
    obs = env.get_observations()
    end, count = "time up", 0
    try:
        for k in range(steps):
            if k % every == 0:
                renderer.update_scene(data, camera)
                count += 1
                yield renderer.render()
            obs, _, done, extras = env.step(controller.act(obs, policy))
            if bool(done[0]):
                end = "fell" if float(extras["log"]["Episode/fell"][0]) else "episode end"
                break
            probe.sample(data, trace)
    finally:
        renderer.close()
        env.close()
        if summary is not None:
            summary.update(frames=count, seconds=(len(trace.pelvis) - 1) * control_dt, end=end, width=width,
                           height=height, gait=gait_metrics(trace))  # fmt: skip


def check_output(out: str | Path, strip_frames: int = 8) -> Path:
    """``out`` as :func:`render` writes it: a video (``.mp4``, ``.gif``) or a still of ``strip_frames`` >= 1 frames."""
    out = Path(out)
    if out.suffix not in (".mp4", ".gif", *STILLS):
        raise InputError(f"render --out {out}: name a .mp4 or .gif file (a video), or a .jpg or .png one (a still)")
    if out.suffix in STILLS and strip_frames < 1:
        raise InputError(f"render --frames must be >= 1, got {strip_frames}")
    return out


def render(
    controller: Controller,
    triads: np.ndarray,
    terrain: str,
    out: str | Path,
    seconds: float = 5.0,
    fps: float = 25.0,
    width: int = 640,
    height: int = 480,
    seed: int = 0,
    policy: EvalPolicy = "mean",
    strip_frames: int = 8,
) -> dict[str, Any]:
    """Write the rollout's video to ``out``: MP4 through imageio-ffmpeg (GIF for a ``.gif`` name or without it).

    A ``.jpg`` or ``.png`` name is a still instead: ``strip_frames`` frames evenly over the rollout, side by side
    (:func:`strip`). Returns its frame count, rate, size, how it ended and the rollout's gait metrics.
    """
    import imageio.v2 as imageio

    out = check_output(out, strip_frames)
    if out.suffix in STILLS:
        out.parent.mkdir(parents=True, exist_ok=True)
        still = strip(controller, triads, terrain, out, seconds, strip_frames, width, height, seed, policy)
        return {**still, "image": str(out)}  # a path as a video's is: text, as --json writes it
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        out = out.with_suffix(".gif")
    out.parent.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    rollout = frames(controller, triads, terrain, seconds, fps, width, height, seed, summary, policy)
    first = next(rollout)
    tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
    if out.suffix == ".mp4":
        writer = imageio.get_writer(tmp, fps=summary["fps"], codec="libx264", quality=7, macro_block_size=1,
                                    format="FFMPEG")  # fmt: skip
    else:
        writer = imageio.get_writer(tmp, duration=1000 / summary["fps"], loop=0, format="GIF")
    try:
        writer.append_data(first)
        for frame in rollout:
            writer.append_data(frame)
    finally:
        writer.close()
    os.replace(tmp, out)  # a finished video under the real name, never a truncated one
    summary["video"] = str(out)
    return summary


def strip(
    controller: Controller,
    triads: np.ndarray,
    terrain: str,
    out: str | Path,
    seconds: float,
    n: int = 8,
    width: int = 320,
    height: int = 240,
    seed: int = 0,
    policy: EvalPolicy = "mean",
) -> dict[str, Any]:
    """``n`` frames evenly over the rollout's first ``seconds``, side by side in one image at ``out``.

    Returns :func:`frames`' summary of the rollout with the image's path (``image``) and the frames it shows
    (``frames``: fewer than ``n`` where the rollout ends sooner). A ``.jpg`` name gives JPEG, which for these
    photographs is a tenth of PNG's size.
    """
    import matplotlib.image

    summary: dict[str, Any] = {}
    images = list(frames(controller, triads, terrain, seconds, 10.0, width, height, seed, summary, policy))
    images = [images[i] for i in np.unique(np.linspace(0, len(images) - 1, n).round().astype(int))]
    matplotlib.image.imsave(out, np.concatenate(images, axis=1), pil_kwargs={"quality": 85})
    return {**summary, "image": Path(out), "frames": len(images)}


def run_render_bench(seconds: float = 2.0, width: int = 640, height: int = 480) -> tuple[dict[str, Any], str]:
    """``coevo bench render``: MuJoCo's bare renderer (the ceiling) against ``coevo render``, in one run.

    The bare renderer draws the standing keyframe again and again; ``coevo render`` simulates a controller (fresh
    random weights on the unmodified body, so it may fall: the rollout is repeated until ``seconds`` of work) and
    encodes an MP4. Both at ``width`` × ``height``; reported as frames per second of wall time.
    """
    import platform
    import tempfile
    import time

    import torch

    from coevo.experiment import ExperimentConfig
    from coevo.rl.evaluate import build_models
    from coevo.rl.train import design_space
    from coevo.sim.myoleg import load_model

    check_gl()
    model = load_model()
    model.vis.global_.offwidth, model.vis.global_.offheight = max(width, 640), max(height, 480)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height, width)
    renderer.update_scene(data)
    renderer.render()  # the first frame builds the context and uploads the meshes
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        renderer.update_scene(data)
        renderer.render()
        count += 1
    bare = count / (time.perf_counter() - start)
    renderer.close()
    cfg = ExperimentConfig()
    torch.manual_seed(0)
    actor, _ = build_models(cfg)
    space = design_space(dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, space="fixed")))
    ctl = Controller(actor, cfg, space, None, "random weights", 0)
    triads = space.decode(np.zeros(0)).triads
    frames_done, start = 0, time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coevo-bench-render-") as tmp:
        while time.perf_counter() - start < seconds:
            frames_done += render(ctl, triads, "walk", Path(tmp) / "v.mp4", 2.0, 25.0, width, height)["frames"]
    ours = frames_done / (time.perf_counter() - start)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
    figures = {"machine": machine, "width": width, "height": height, "bare_renderer_fps": bare,
               "coevo_render_fps": ours, "ratio": ours / bare}  # fmt: skip
    text = "\n".join([
        f"bench render ({machine}), {width}x{height}:",
        f"  MuJoCo Renderer alone (static scene)   {bare:8.1f} frames/s",
        f"  coevo render (simulate + draw + MP4)   {ours:8.1f} frames/s   {ours / bare:.2f} x the bare renderer",
    ])  # fmt: skip
    return figures, text
