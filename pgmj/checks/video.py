"""``pgmj validate video``: poses measured in rendered, encoded and decoded videos.

The check treats a video as a camera recording. It renders an episode through
`pgmj.video` to an MP4 file, decodes the file with imageio, and measures
what the frames show by image processing alone, with the camera's intrinsics
(fovy, frame size) and pose taken from the model:

- Car (f1tenth/drive, slip tyre by default, `pgmj.scripted.FigureEight` at `EIGHTS`: nominal a_y 1.5, 3.5 and
  7.2 m/s² (0.7·μ·g), top-down camera ``top_down_close``, `CAR_CAMERA`, moved over the middle of the recorded
  path, `centre_camera_over`; a frame where the frame's edge cuts a plate is unseen, and a goal asks every frame
  seen):
  two flat marker plates on the chassis, blue over the rear half and green over
  the front half of the body's top face (added with `mujoco.MjSpec` at load
  time, see `marked_car_model`: no collision, no mass, emissive, no specular, so
  their colour is flat). Each pixel's marker fraction is unmixed linearly,
  α_blue = (B − R)/255, α_green = (G − R)/255, which is 1 on the plate and 0 on
  grey floor, black tyres and the other plate, so edge pixels weigh by their
  coverage. The α-weighted centroids of the two plates, cast onto the plates'
  plane, give the heading (rear → front) and the rear axle (the plates' known
  offsets along the heading). Compared with (a) MuJoCo's rear-axle pose (the
  goals: ≤ 1 cm and ≤ 1° RMS, `GOALS`), (b) the kinematic bicycle's (KS) and
  (c) the single-track model's (ST) predictions for the same inputs.
- Cart-pole (cartpole/balance_continuous with `pgmj.scripted.CartPoleLQR`, side
  camera ``fixed``, from θ0 = 0.2 rad): the yellow pole's pixels (yellowness
  min(R, G) − B, excluding the orange cart by G/R), cast onto the pole's
  plane y = 0, and a weighted line fit; θ = atan2(dx, dz).

Library functions: `check_car_video`, `check_cartpole_video`, and (from
`pgmj.checks.video_measure`, re-exported here) `extract_car_poses`,
`extract_pole_angles`, `PinholeCamera`, `marked_car_model`.
"""

import json
import tempfile
from pathlib import Path

import numpy as np

from pgmj import scripted, video
from pgmj.rendering import renderer as render

from pgmj import tasks  # noqa: E402  (after pgmj.rendering.renderer chose the GL backend)
from pgmj.reference import vehicle  # noqa: E402
from pgmj.tasks.f1tenth import DEFAULT_TYRE  # noqa: E402
from pgmj.checks.goals import Goal, exit_status, format_verdicts, judge  # noqa: E402
from pgmj.training.files import atomic_save_figure, atomic_write_text  # noqa: E402
from pgmj.checks.video_measure import (CAR_CAMERA, FRONT_RGBA, MARKER_THICKNESS, REAR_RGBA,  # noqa: E402,F401
                                         TRACK_WINDOW, Markers, PinholeCamera, distance_travelled, wrap_angle,
                                         decode_frames, extract_car_poses, extract_pole_angles,
                                         marked_car_model, pose_errors, tracked)


# (name, radius m, speed m/s): nominal a_y 1.5 and 3.5 m/s², and 7.2 m/s² = 0.7·μ·g, past the linear range (issue 21)
EIGHTS = (("eight_1.5", 1.5, 1.5), ("eight_3.5", 1.5, 2.29), ("eight_7.2", 1.2, 2.94))


def centre_camera_over(model, camera: str, truth: np.ndarray) -> None:
    """Moves the world-fixed `camera` of `model` (in place, keeping its height and axes) over the middle of the
    recorded path's bounding box, so that the whole manoeuvre is in view: past the linear range the car runs wide
    of the nominal circles (the slip car at 7.2 m/s² reaches x = −2.5 m, where the camera over the origin cuts it).
    The camera is the video's own, known to the measurement through the model (`PinholeCamera`)."""
    from pgmj.rendering.renderer import camera_id

    xy = np.asarray(truth)[:, :2]
    model.cam_pos[camera_id(model, camera), :2] = 0.5 * (xy.min(axis=0) + xy.max(axis=0))


def _per_metre(errors, distance):
    errors["position_rms_per_metre"] = errors["position_rms_m"] / distance
    return errors


def check_car_video(width: int = 640, height: int = 480, preset: str = "antialiased", seconds: float | None = None,
                    radius: float = 1.5, speed: float = 1.5, out_dir=None, keep_video: bool = True,
                    progress: bool = False, tyre: str = DEFAULT_TYRE, shift_px: int = 0) -> dict:
    """Renders a figure of eight to MP4, measures the car in the decoded frames, returns the errors.

    The car (`tyre`) starts at `speed` (no run-up) and drives a left then a right circle of
    `radius` (lateral acceleration speed²/radius) for `seconds` (default: one full eight).
    `shift_px` moves every decoded frame that many pixels right before measuring (a broken
    video, for the tests). Returns a dict with ``vs_truth``, ``vs_bicycle`` (the kinematic
    model, KS) and ``vs_single_track`` (ST), each from `pose_errors` (the latter two also
    ``position_rms_per_metre``), ``truth_vs_bicycle``, ``truth_vs_single_track``,
    ``tracked_vs_truth``, ``tracked_vs_bicycle`` (the same for `tracked` poses),
    ``lateral_accel``, ``peak_lateral_accel``, ``distance_m``, ``video``, and the four paths (lists).
    """
    env = tasks.load("f1tenth", "drive", task_kwargs={"initial_speed": speed, "tyre": tyre})
    dt = env.control_timestep()
    policy = scripted.FigureEight(env.action_spec(), radius=radius, speed=speed, run_up=0.0, control_timestep=dt)
    steps = round((seconds if seconds is not None else 2 * policy.circle_time) / dt)
    episode = video.record_episode(env, "f1tenth", policy, max_steps=steps)
    model, markers = marked_car_model(tyre)
    centre_camera_over(model, CAR_CAMERA, episode.truth)
    out_dir = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="pgmj-video-check-"))
    path = out_dir / f"car_check_{tyre}_{width}x{height}_{preset}_{speed ** 2 / radius:.1f}.mp4"
    video.write_episodes(path, model, [episode], CAR_CAMERA, width, height, 1.0 / dt, dt, preset=preset,
                         overlay=False, ghost=False, progress=progress)
    frames = decode_frames(path)
    if shift_px:
        frames = np.roll(frames, shift_px, axis=2)
    measured = extract_car_poses(frames, PinholeCamera(model, CAR_CAMERA, width, height), markers)
    if len(measured) != episode.frames:
        raise RuntimeError(f"decoded {len(measured)} frames from {path}, rendered {episode.frames}")
    predicted = video.bicycle_prediction(episode, dt)
    single_track = video.single_track_prediction(episode, dt)
    distance = distance_travelled(episode.truth)
    smooth = tracked(measured)
    # the lateral acceleration the car had, s·θ̇ from MuJoCo's path (central differences)
    step_length = np.hypot(*np.gradient(episode.truth[:, :2], axis=0).T)
    yaw_step = np.gradient(np.unwrap(episode.truth[:, 2]))
    peak_lateral_accel = float(np.max(np.abs(step_length * yaw_step)) / dt ** 2)
    result = {"tyre": tyre, "width": width, "height": height, "preset": preset, "video": str(path),
              "control_timestep": dt, "lateral_accel": speed ** 2 / radius, "peak_lateral_accel": peak_lateral_accel,
              "distance_m": distance, "vs_truth": pose_errors(measured, episode.truth),
              "vs_bicycle": _per_metre(pose_errors(measured, predicted), distance),
              "vs_single_track": _per_metre(pose_errors(measured, single_track), distance),
              "truth_vs_bicycle": _per_metre(pose_errors(episode.truth, predicted), distance),
              "truth_vs_single_track": _per_metre(pose_errors(episode.truth, single_track), distance),
              "tracked_vs_truth": pose_errors(smooth, episode.truth),
              "tracked_vs_bicycle": _per_metre(pose_errors(smooth, predicted), distance),
              "paths": {"truth": episode.truth.tolist(), "video": measured.tolist(), "bicycle": predicted.tolist(),
                        "single_track": single_track.tolist()}}
    if not keep_video:
        path.unlink()
        result["video"] = None
    return result


def check_cartpole_video(width: int = 640, height: int = 480, preset: str = "antialiased", steps: int = 150,
                         initial_angle: float = 0.2, out_dir=None, keep_video: bool = True,
                         progress: bool = False) -> dict:
    """Renders the LQR catching the pole from `initial_angle` to MP4; returns the pole-angle errors (deg)."""
    env = tasks.load("cartpole", "balance_continuous", task_kwargs={"random": 0})
    policy = scripted.CartPoleLQR(env.action_spec())

    episode = video.record_episode(_StartAt(env, (0.0, 0.0, initial_angle, 0.0)), "cartpole", policy,
                                   max_steps=steps)
    model = env.physics.model.ptr
    out_dir = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="pgmj-video-check-"))
    path = out_dir / f"cartpole_check_{width}x{height}_{preset}.mp4"
    dt = env.control_timestep()
    video.write_episodes(path, model, [episode], "fixed", width, height, 1.0 / dt, dt, preset=preset,
                         overlay=False, ghost=False, progress=progress)
    measured = extract_pole_angles(decode_frames(path), PinholeCamera(model, "fixed", width, height))
    truth = episode.truth[:, 1]
    seen = np.isfinite(measured)
    error = np.degrees(measured[seen] - truth[seen])
    result = {"width": width, "height": height, "preset": preset, "video": str(path),
              "angle_rms_deg": float(np.sqrt(np.mean(error ** 2))), "angle_max_deg": float(np.abs(error).max()),
              "angle_range_deg": [float(np.degrees(truth.min())), float(np.degrees(truth.max()))],
              "frames_seen": int(seen.sum()), "frames": int(len(seen)),
              "angles": {"truth": truth.tolist(), "video": measured.tolist()}}
    if not keep_video:
        path.unlink()
        result["video"] = None
    return result


class _StartAt:
    """An environment whose reset puts the cart-pole at a given Gym state (x, ẋ, θ, θ̇)."""

    def __init__(self, env, gym_state):
        self._env, self._state = env, np.asarray(gym_state, dtype=np.float64)
        self.physics, self.task = env.physics, env.task

    def reset(self):
        import dm_env
        self._env.reset()
        self.physics.set_gym_state(self._state)
        return dm_env.restart(self._env.task.get_observation(self.physics))

    def step(self, action):
        return self._env.step(action)


# ------------------------------------------------------------------ report


def plot_car_paths(result: dict, path) -> None:
    """A PNG overlaying the three paths: MuJoCo's truth, the video's measurement, the bicycle's prediction."""
    from pgmj.rendering.figures import subplots

    paths = {name: np.array(value) for name, value in result["paths"].items()}
    figure, (axes, errors) = subplots(1, 2, figsize=(12, 5.5), gridspec_kw={"width_ratios": [1, 1.4]})
    axes.plot(*paths["truth"][:, :2].T, color="black", lw=2.5, label="MuJoCo (truth)")
    axes.plot(*paths["bicycle"][:, :2].T, color="tab:blue", lw=1.2, ls="--", label="kinematic bicycle (KS)")
    if "single_track" in paths:
        axes.plot(*paths["single_track"][:, :2].T, color="tab:green", lw=1.2, ls="-.", label="single-track (ST)")
    axes.plot(*paths["video"][::4, :2].T, ".", color="tab:red", ms=2.5, label="measured in the video")
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.legend(loc="best", fontsize=8)
    time = np.arange(len(paths["truth"])) * result.get("control_timestep", 0.01)
    for name, reference, colour in (("video − truth", paths["truth"], "tab:red"),
                                    ("video − bicycle", paths["bicycle"], "tab:blue"),
                                    ("truth − bicycle", None, "black")):
        measured = paths["video"] if reference is not None else paths["truth"]
        reference = reference if reference is not None else paths["bicycle"]
        errors.plot(time, 100 * np.hypot(*(measured[:, :2] - reference[:, :2]).T), color=colour, lw=0.8,
                    label=f"{name}: position (cm)")
        errors.plot(time, np.degrees(wrap_angle(measured[:, 2] - reference[:, 2])), color=colour, lw=0.6, ls=":",
                    label=f"{name}: heading (°)")
    errors.set_xlabel("time (s)")
    errors.legend(loc="upper left", fontsize=7, ncol=2)
    t, b = result["vs_truth"], result["vs_bicycle"]
    figure.suptitle(f"{result['width']}x{result['height']} {result['preset']}: video vs truth "
                    f"{100 * t['position_rms_m']:.2f} cm, {t['heading_rms_deg']:.2f}° RMS; "
                    f"vs bicycle {100 * b['position_rms_per_metre']:.3f} cm/m, {b['heading_rms_deg']:.2f}° RMS",
                    fontsize=9)
    figure.tight_layout()
    atomic_save_figure(figure, path, dpi=120)


def table(car_results, cartpole_results) -> str:
    lines = ["| check | size | preset | vs MuJoCo truth (RMS; max) | vs kinematic bicycle KS (RMS; max) "
             "| vs single-track ST (RMS; truth itself) "
             "| tracked, 9 frames: vs truth; vs bicycle (RMS; max) | frames |",
             "|---|---|---|---|---|---|---|---|"]
    for r in car_results:
        t, b, tb = r["vs_truth"], r["vs_bicycle"], r["truth_vs_bicycle"]
        s_, ts = r["vs_single_track"], r["truth_vs_single_track"]
        st, sb = r["tracked_vs_truth"], r["tracked_vs_bicycle"]
        lines.append(f"| car pose, {r['tyre']} tyre (a_y {r['lateral_accel']:.2f} m/s² nominal, "
                     f"{r['peak_lateral_accel']:.2f} peak; "
                     f"{r['distance_m']:.1f} m) "
                     f"| {r['width']}x{r['height']} | {r['preset']} "
                     f"| {100 * t['position_rms_m']:.2f} cm, {t['heading_rms_deg']:.2f}°; "
                     f"{100 * t['position_max_m']:.2f} cm, {t['heading_max_deg']:.2f}° "
                     f"| {100 * b['position_rms_per_metre']:.3f} cm/m, {b['heading_rms_deg']:.2f}°; "
                     f"{b['heading_max_deg']:.2f}° (truth itself: {100 * tb['position_rms_per_metre']:.3f} cm/m, "
                     f"{tb['heading_rms_deg']:.2f}°; {tb['heading_max_deg']:.2f}°) "
                     f"| {100 * s_['position_rms_per_metre']:.3f} cm/m, {s_['heading_rms_deg']:.2f}° "
                     f"(truth itself: {100 * ts['position_rms_per_metre']:.3f} cm/m, {ts['heading_rms_deg']:.2f}°; "
                     f"{ts['heading_max_deg']:.2f}°) "
                     f"| {100 * st['position_rms_m']:.2f} cm, {st['heading_rms_deg']:.2f}°; {st['heading_max_deg']:.2f}°; "
                     f"{100 * sb['position_rms_per_metre']:.3f} cm/m, {sb['heading_rms_deg']:.2f}°; "
                     f"{sb['heading_max_deg']:.2f}° | {t['frames_seen']}/{t['frames']} |")
    for r in cartpole_results:
        lines.append(f"| cart-pole θ (range {r['angle_range_deg'][0]:.1f}..{r['angle_range_deg'][1]:.1f}°) "
                     f"| {r['width']}x{r['height']} | {r['preset']} "
                     f"| {r['angle_rms_deg']:.3f}°; {r['angle_max_deg']:.3f}° | – | – | – "
                     f"| {r['frames_seen']}/{r['frames']} |")
    return "\n".join(lines)


GOALS = tuple(goal for name, radius, speed in EIGHTS for goal in (
    Goal(f"{name}.position", f"car, figure of eight at a_y {speed ** 2 / radius:.1f} m/s²: video vs MuJoCo, RMS position",
         "<=", 1.0, "cm"),
    Goal(f"{name}.heading", f"car, figure of eight at a_y {speed ** 2 / radius:.1f} m/s²: video vs MuJoCo, RMS heading",
         "<=", 1.0, "°"),
    Goal(f"{name}.seen", f"car, figure of eight at a_y {speed ** 2 / radius:.1f} m/s²: frames with both plates"
         " wholly in view", ">=", 100.0, "%"))) + (
    Goal("cartpole.angle", "cart-pole: video vs MuJoCo, RMS pole angle", "<=", 1.0, "°"),)


def figures(car_results, cartpole_result) -> dict:
    """The measured figures keyed as `GOALS`: car results in `EIGHTS` order, then the cart-pole's."""
    out = {}
    for (name, _, _), r in zip(EIGHTS, car_results):
        out[f"{name}.position"] = 100 * r["vs_truth"]["position_rms_m"]
        out[f"{name}.heading"] = r["vs_truth"]["heading_rms_deg"]
        out[f"{name}.seen"] = 100 * r["vs_truth"]["frames_seen"] / r["vs_truth"]["frames"]
    if cartpole_result is not None:
        out["cartpole.angle"] = cartpole_result["angle_rms_deg"]
    return out


def add_arguments(parser):
    parser.add_argument("--tyre", choices=vehicle.TYRES, default=DEFAULT_TYRE, help="the car's tyre (default slip)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--presets", default="fast,antialiased",
                        help="comma-separated render presets (quality adds shadows: slow on a CPU)")
    parser.add_argument("--seconds", type=float, help="car manoeuvre length (default: one full figure of eight)")
    parser.add_argument("--out", default="reports/video_check", help="folder for the table, PNG, JSON and videos")


def run(args) -> int:
    import sys
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    presets = [p for p in args.presets.split(",") if p]
    for preset in presets:
        if preset not in render.PRESETS:
            raise ValueError(f"unknown preset {preset!r}; valid presets: {', '.join(render.PRESETS)}")
    cars, poles, verdicts = [], [], []
    try:
        for p in presets:
            eights = [check_car_video(args.width, args.height, p, args.seconds, radius=radius, speed=speed,
                                      out_dir=out, tyre=args.tyre) for _, radius, speed in EIGHTS]
            pole = check_cartpole_video(args.width, args.height, p, out_dir=out)
            cars += eights
            poles.append(pole)
            verdicts.append((p, judge(GOALS, figures(eights, pole))))
    except render.RenderingUnavailableError as error:
        print(f"pgmj validate video: error: {error}", file=sys.stderr)
        return 2
    for r in cars:
        plot_car_paths(r, out / f"car_paths_{r['tyre']}_{r['width']}x{r['height']}_{r['preset']}_"
                                f"{r['lateral_accel']:.1f}.png")
    text = table(cars, poles)
    text += "".join(f"\n\n{format_verdicts(v, f'Goals, preset {p}, {args.width}x{args.height}')}" for p, v in verdicts)
    atomic_write_text(out / "video_check.md", text + "\n")
    summary = [{k: v for k, v in r.items() if k not in ("paths", "angles")} for r in cars + poles]
    atomic_write_text(out / "video_check.json", json.dumps(summary, indent=2) + "\n")
    print(text)
    print(f"wrote {out / 'video_check.md'}, {out / 'video_check.json'} and the path PNGs in {out}")
    return exit_status([v for _, vs in verdicts for v in vs])
