"""What drawing the race's track costs: the model's build and a frame's render, with the drawing and without.

    MUJOCO_GL=egl python scripts/bench_race_paint.py [--frames 50] [--rounds 5] [--tracks alder,ginkgo]

All in this process, alternating in rounds (each row the median over them), so load from other processes on
the machine hits both sides alike:

| row                         | with                                                        | reference (ratio's 1)                 |
|-----------------------------|-------------------------------------------------------------|---------------------------------------|
| build                       | `f1tenth.car_xml` with the paint (edges, dashed centreline) and compiled | the same scene without the paint |
| render, pgmj Renderer       | a 320 x 240 follow_car frame with the racing line (`Race.scene_decoration`) | the same frame without it |
| render, dm_control          | ``physics.render(scene_callback=...)``, as the race's Gymnasium render | ``physics.render`` without it |
| racing line, once a track   | `pgmj.tasks.track.racing_line`, computed (then cached)      | the build with the paint               |

The racing line is drawn at render time, never built into the model: the last row says why.
"""

import argparse
import statistics
import sys
import time

import numpy as np


def median_ms(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--tracks", default="alder,ginkgo")
    args = parser.parse_args(argv)

    import mujoco

    import pgmj  # noqa: F401  (chooses the GL backend first)
    from pgmj.rendering import renderer as render
    from pgmj.rendering import track_view
    from pgmj.tasks import f1tenth, load
    from pgmj.tasks.race import race_track
    from pgmj.tasks.track import Track, racing_line

    rows = []
    for name in args.tracks.split(","):
        track = race_track(name)
        samples = {"painted": [], "bare": []}
        for _ in range(args.rounds):
            samples["painted"].append(median_ms(lambda: mujoco.MjModel.from_xml_string(f1tenth.car_xml(track)), 5))
            samples["bare"].append(median_ms(
                lambda: mujoco.MjModel.from_xml_string(f1tenth.car_xml(track, paint=False)), 5))
        painted, bare = statistics.median(samples["painted"]), statistics.median(samples["bare"])
        rows.append((name, "build", painted, bare))
        fresh = Track(track.points, track.half_width, track.widths)  # a new Track: not in the line's cache
        start = time.perf_counter()
        racing_line(fresh)
        rows.append((name, "racing line, once a track", 1e3 * (time.perf_counter() - start), painted))

        env = load("f1tenth", "race", task_kwargs={"track": name, "random": 0})
        env.reset()
        for _ in range(60):
            env.step(np.array([2.0, 0.05]))
        physics = env.physics
        decoration = env.task.scene_decoration()
        renderer = render.Renderer(physics.model.ptr, 320, 240)
        camera = renderer.camera_id(track_view.FOLLOW_CAMERA)
        renderer.render(physics.data.ptr, camera, decorate=decoration)
        physics.render(240, 320, camera_id=camera, scene_callback=decoration)
        samples = {key: [] for key in ("pgmj with", "pgmj without", "dm with", "dm without")}
        for _ in range(args.rounds):
            samples["pgmj with"].append(median_ms(
                lambda: renderer.render(physics.data.ptr, camera, decorate=decoration), args.frames))
            samples["pgmj without"].append(median_ms(lambda: renderer.render(physics.data.ptr, camera), args.frames))
            samples["dm with"].append(median_ms(
                lambda: physics.render(240, 320, camera_id=camera, scene_callback=decoration), args.frames))
            samples["dm without"].append(median_ms(lambda: physics.render(240, 320, camera_id=camera), args.frames))
        renderer.close()
        median = {key: statistics.median(values) for key, values in samples.items()}
        rows.append((name, "render, pgmj Renderer", median["pgmj with"], median["pgmj without"]))
        rows.append((name, "render, dm_control", median["dm with"], median["dm without"]))

    print(f"milliseconds, medians of {args.rounds} rounds")
    print("| track | row | with (ms) | reference (ms) | ratio |")
    print("|---|---|---|---|---|")
    for name, row, with_ms, reference_ms in rows:
        print(f"| {name} | {row} | {with_ms:.2f} | {reference_ms:.2f} | {with_ms / reference_ms:.2f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
