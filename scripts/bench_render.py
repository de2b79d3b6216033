"""Render and export frames/s: pgmj's presets against dm_control's ``physics.render``, same run, same states.

    python scripts/bench_render.py [--frames 60] [--rounds 3] [--scenes cartpole,car]

For each scene (the cart-pole's side camera ``fixed``; the car's ``top_down``)
and size (640x480, 320x240) it renders the same recorded states with

- dm_control: ``physics.render(height, width, camera_id)`` after setting qpos;
- pgmj: `pgmj.rendering.renderer.Renderer` with each preset (``fast``, ``antialiased``,
  ``quality``), one context and scene reused for every frame;

and reports two rates: *render* (frames to numpy arrays) and *export* (the
same frames encoded to an H.264 MP4 by imageio-ffmpeg, as ``pgmj video``
does). The measurements alternate in rounds, and the table gives each
one's median over the rounds, so load from other processes on the machine
hits both sides alike. Ratios are pgmj / dm_control.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pgmj  # noqa: F401  (chooses the GL backend first)
import mujoco
from pgmj import scripted, tasks, video
from pgmj.rendering import renderer as render

SIZES = ((640, 480), (320, 240))
PRESETS = ("fast", "antialiased", "quality")


def recorded_states(scene: str, frames: int):
    if scene == "cartpole":
        env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
        domain, camera = "cartpole", "fixed"
    else:
        env = tasks.load("f1tenth", "drive")
        domain, camera = "f1tenth", "top_down"
    policy = scripted.scripted_policy(domain, "balance" if domain == "cartpole" else "drive", env.action_spec(),
                                   env.control_timestep())
    episode = video.record_episode(env, domain, policy, max_steps=frames - 1)
    return env.physics, episode.qpos, camera


def time_dm_control(physics, states, camera, width, height, writer_path=None) -> float:
    camera_id = render.camera_id(physics.model.ptr, camera)
    physics.render(height, width, camera_id=camera_id)  # context and buffers made outside the timing
    writer = video.AtomicVideoWriter(writer_path, 30.0) if writer_path else None
    start = time.perf_counter()
    for qpos in states:
        physics.data.qpos[:] = qpos
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        frame = physics.render(height, width, camera_id=camera_id)
        if writer:
            writer.append(frame)
    if writer:
        writer.close()
    return len(states) / (time.perf_counter() - start)


def time_pgmj(state_renderer, states, camera, writer_path=None) -> float:
    camera_id = state_renderer.renderer.camera_id(camera)
    state_renderer.frame(states[0], camera_id)
    writer = video.AtomicVideoWriter(writer_path, 30.0) if writer_path else None
    start = time.perf_counter()
    for qpos in states:
        frame = state_renderer.frame(qpos, camera_id)
        if writer:
            writer.append(frame)
    if writer:
        writer.close()
    return len(states) / (time.perf_counter() - start)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--scenes", default="cartpole,car")
    parser.add_argument("--presets", default=",".join(PRESETS))
    args = parser.parse_args(argv)
    presets = args.presets.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "bench.mp4"
        for scene in args.scenes.split(","):
            physics, states, camera = recorded_states(scene, args.frames)
            for width, height in SIZES:
                renderers = {p: video.StateRenderer(physics.model.ptr, width, height, p) for p in presets}
                samples = {key: [] for key in [("dm_control", kind) for kind in ("render", "export")]
                           + [(p, kind) for p in presets for kind in ("render", "export")]}
                for _ in range(args.rounds):
                    samples["dm_control", "render"].append(time_dm_control(physics, states, camera, width, height))
                    samples["dm_control", "export"].append(
                        time_dm_control(physics, states, camera, width, height, out))
                    for p in presets:
                        samples[p, "render"].append(time_pgmj(renderers[p], states, camera))
                        samples[p, "export"].append(time_pgmj(renderers[p], states, camera, out))
                for r in renderers.values():
                    r.close()
                median = {key: statistics.median(values) for key, values in samples.items()}
                for who in ("dm_control",) + tuple(presets):
                    rows.append((scene, f"{width}x{height}", who, median[who, "render"], median[who, "export"],
                                 median[who, "render"] / median["dm_control", "render"],
                                 median[who, "export"] / median["dm_control", "export"]))
                print(f"  done {scene} {width}x{height}", file=sys.stderr)
    print(f"frames/s, median of {args.rounds} rounds of {args.frames} frames; backend MUJOCO_GL="
          f"{os.environ.get('MUJOCO_GL')}")
    print("| scene | size | renderer | render fps | export fps (H.264) | render ratio | export ratio |")
    print("|---|---|---|---|---|---|---|")
    for scene, size, who, fps_render, fps_export, ratio_render, ratio_export in rows:
        print(f"| {scene} | {size} | {who} | {fps_render:.1f} | {fps_export:.1f} | {ratio_render:.2f}x "
              f"| {ratio_export:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
