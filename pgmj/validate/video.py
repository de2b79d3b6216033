"""``pgmj validate video``: poses measured in rendered, encoded and decoded videos.

The check treats a video as a camera recording. It renders an episode through
`pgmj.video` to an MP4 file, decodes the file with imageio, and measures
what the frames show by image processing alone, with the camera's intrinsics
(fovy, frame size) and pose taken from the model:

- Car (f1tenth/drive, slip tyre by default, `pgmj.video.FigureEight` at `EIGHTS`: nominal a_y 1.5 and
  3.5 m/s², top-down camera ``top_down_close``, `CAR_CAMERA`):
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
- Cart-pole (cartpole/balance_continuous with `pgmj.video.CartPoleLQR`, side
  camera ``fixed``, from θ0 = 0.2 rad): the yellow pole's pixels (yellowness
  min(R, G) − B, excluding the orange cart by G/R), cast onto the pole's
  plane y = 0, and a weighted line fit; θ = atan2(dx, dz).

Library functions: `check_car_video`, `check_cartpole_video`,
`extract_car_poses`, `extract_pole_angles`, `PinholeCamera`.
"""

import dataclasses
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from pgmj import render, video

import mujoco  # noqa: E402  (after pgmj.render chose the GL backend)

from pgmj import tasks, vehicle  # noqa: E402
from pgmj.tasks.f1tenth import DEFAULT_TYRE  # noqa: E402
from pgmj.validate.goals import Goal, exit_status, format_verdicts, judge  # noqa: E402

# Marker plates: (name, colour, x range along the chassis, as fractions of the body's top face)
MARKER_THICKNESS = 0.002  # m
CAR_CAMERA = "top_down_close"  # 6.2 m over the figure of eight: ~1 cm a pixel at 640×480
REAR_RGBA = (0.0, 0.0, 1.0, 1.0)
FRONT_RGBA = (0.0, 1.0, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Markers:
    """Where the two plates sit in the chassis frame (rear-axle origin, x forward)."""

    rear_centre: float   # m ahead of the rear axle
    front_centre: float  # m ahead of the rear axle
    height: float        # world z of the plates' top faces when the car stands on the floor


def marked_car_model(tyre: str = DEFAULT_TYRE):
    """The f1tenth model of `tyre` with the two marker plates on the chassis; returns (MjModel, Markers).

    The plates cover the body box's top face, split at its middle: a blue rear
    half, a green front half, 2 mm thick, each a little wider than the body so
    the red body does not show around them from above. Generalised coordinates
    are unchanged, so any qpos of the task's model renders on this one.
    """
    spec = mujoco.MjSpec.from_file(str(tasks.model_path(vehicle.model_filename(tyre))))
    plain = spec.compile()
    body_id = mujoco.mj_name2id(plain, mujoco.mjtObj.mjOBJ_GEOM, "body")
    body_pos, body_size = plain.geom_pos[body_id].copy(), plain.geom_size[body_id].copy()
    top = body_pos[2] + body_size[2]
    x0, x1 = body_pos[0] - body_size[0], body_pos[0] + body_size[0]
    middle = 0.5 * (x0 + x1)
    chassis = spec.body("chassis")
    for name, rgba, (a, b) in (("marker_rear", REAR_RGBA, (x0, middle)), ("marker_front", FRONT_RGBA, (middle, x1))):
        material = spec.add_material(name=name, rgba=rgba, emission=1.0, specular=0.0, shininess=0.0,
                                     reflectance=0.0)
        chassis.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=[0.5 * (b - a), body_size[1] + 0.01, MARKER_THICKNESS / 2],
                         pos=[0.5 * (a + b), 0.0, top + MARKER_THICKNESS / 2], material=name,
                         contype=0, conaffinity=0, mass=0.0, density=0.0, group=1)
        del material
    model = spec.compile()
    if model.nq != plain.nq or model.nv != plain.nv:
        raise RuntimeError("adding the marker plates changed the car's degrees of freedom")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rear = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "marker_rear")
    front = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "marker_front")
    chassis_z = data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")][2]
    # the task places the chassis origin at the wheel radius (pgmj.tasks.f1tenth.Physics.place)
    from pgmj.vehicle import F1TENTH
    height = data.geom_xpos[rear][2] - chassis_z + F1TENTH.wheel_radius + MARKER_THICKNESS / 2
    return model, Markers(float(model.geom_pos[rear][0]), float(model.geom_pos[front][0]), float(height))


class PinholeCamera:
    """A world-fixed MuJoCo camera as a pinhole: pixels <-> rays, from the model alone.

    MuJoCo's camera looks along its −z axis with y up; fovy is the vertical
    field of view, so the focal length is f = (H/2) / tan(fovy/2) pixels, square
    pixels, and the principal point is the image centre. Pixel (col, row) has
    its centre at (col + ½, row + ½), row 0 at the top.
    """

    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int):
        self.id = render.camera_id(model, camera)
        if model.cam_bodyid[self.id] != 0 or model.cam_mode[self.id] != mujoco.mjtCamLight.mjCAMLIGHT_FIXED:
            raise ValueError(f"camera {camera!r} moves with the model; the video check needs a world-fixed camera")
        if np.any(model.cam_sensorsize[self.id] > 0):
            raise ValueError(f"camera {camera!r} uses sensor-size intrinsics; the check supports fovy cameras")
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self.position = data.cam_xpos[self.id].copy()
        self.rotation = data.cam_xmat[self.id].reshape(3, 3).copy()  # columns: camera x, y, z in the world
        self.width, self.height = width, height
        self.focal = 0.5 * height / math.tan(math.radians(model.cam_fovy[self.id]) / 2)

    def rays(self, col, row) -> np.ndarray:
        """World directions (N, 3) through pixel coordinates (col, row) (continuous, centre = +½)."""
        col, row = np.asarray(col, dtype=np.float64), np.asarray(row, dtype=np.float64)
        camera_frame = np.stack([(col - self.width / 2) / self.focal, -(row - self.height / 2) / self.focal,
                                 -np.ones_like(col)], axis=-1)
        return camera_frame @ self.rotation.T

    def to_plane(self, col, row, axis: int, value: float) -> np.ndarray:
        """The world points where the rays through (col, row) meet the plane x[axis] = value."""
        rays = self.rays(col, row)
        t = (value - self.position[axis]) / rays[..., axis]
        return self.position + t[..., None] * rays

    def project(self, points) -> np.ndarray:
        """World points (N, 3) -> pixel coordinates (N, 2) as (col, row)."""
        local = (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation
        col = self.width / 2 + self.focal * local[..., 0] / -local[..., 2]
        row = self.height / 2 - self.focal * local[..., 1] / -local[..., 2]
        return np.stack([col, row], axis=-1)


def decode_frames(path) -> np.ndarray:
    """All frames of a video file, decoded by imageio, (N, H, W, 3) uint8."""
    import imageio.v2 as imageio
    with imageio.get_reader(str(path)) as reader:
        return np.array([frame[..., :3] for frame in reader])


def _weighted_centroid(weight: np.ndarray, min_weight=0.12, seed_weight=0.5, margin=3):
    """The weight-weighted pixel centroid (col, row) of the blob around the strong pixels, or None."""
    strong = np.nonzero(weight > seed_weight)
    if len(strong[0]) == 0:
        return None
    r0, r1 = max(strong[0].min() - margin, 0), min(strong[0].max() + margin + 1, weight.shape[0])
    c0, c1 = max(strong[1].min() - margin, 0), min(strong[1].max() + margin + 1, weight.shape[1])
    w = weight[r0:r1, c0:c1]
    w = np.where(w > min_weight, np.minimum(w, 1.0), 0.0)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    total = w.sum()
    return (float((w * cols).sum() / total) + 0.5, float((w * rows).sum() / total) + 0.5)


def extract_car_poses(frames: np.ndarray, camera: PinholeCamera, markers: Markers) -> np.ndarray:
    """Rear-axle poses (N, 3) = (x, y, θ) measured from frames (N, H, W, 3); NaN where a plate is unseen."""
    poses = np.full((len(frames), 3), np.nan)
    for k, frame in enumerate(frames):
        rgb = frame.astype(np.float32)
        red = rgb[..., 0]
        rear = _weighted_centroid((rgb[..., 2] - red) / 255.0)
        front = _weighted_centroid((rgb[..., 1] - red) / 255.0)
        if rear is None or front is None:
            continue
        points = camera.to_plane(np.array([rear[0], front[0]]), np.array([rear[1], front[1]]), 2, markers.height)
        direction = points[1, :2] - points[0, :2]
        theta = math.atan2(direction[1], direction[0])
        forward = np.array((math.cos(theta), math.sin(theta)))
        axle = points[0, :2] - markers.rear_centre * forward
        poses[k] = (axle[0], axle[1], theta)
    return poses


def extract_pole_angles(frames: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """Pole angles θ (N,) measured from side-camera frames; θ > 0 leans toward +x; NaN if unseen."""
    angles = np.full(len(frames), np.nan)
    for k, frame in enumerate(frames):
        rgb = frame.astype(np.float32)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        yellowness = (np.minimum(r, g) - b) / 255.0
        weight = np.where((yellowness > 0.15) & (g > 0.85 * r), yellowness, 0.0)
        rows, cols = np.nonzero(weight)
        if len(rows) < 10:
            continue
        w = weight[rows, cols]
        points = camera.to_plane(cols + 0.5, rows + 0.5, 1, 0.0)[:, [0, 2]]  # (x, z) on the pole's plane
        mean = (w[:, None] * points).sum(0) / w.sum()
        centred = points - mean
        covariance = (w[:, None, None] * centred[:, :, None] * centred[:, None, :]).sum(0) / w.sum()
        eigenvalues, eigenvectors = np.linalg.eigh(covariance)
        dx, dz = eigenvectors[:, -1]
        if dz < 0:
            dx, dz = -dx, -dz
        angles[k] = math.atan2(dx, dz)
    return angles


def _wrap(angle):
    return np.angle(np.exp(1j * np.asarray(angle)))


def pose_errors(measured: np.ndarray, reference: np.ndarray) -> dict:
    """RMS position (m) and heading (deg) errors over the frames where `measured` is finite."""
    seen = np.isfinite(measured).all(axis=1)
    position = np.hypot(*(measured[seen, :2] - reference[seen, :2]).T)
    heading = np.degrees(_wrap(measured[seen, 2] - reference[seen, 2]))
    return {"position_rms_m": float(np.sqrt(np.mean(position ** 2))), "position_max_m": float(position.max()),
            "heading_rms_deg": float(np.sqrt(np.mean(heading ** 2))), "heading_max_deg": float(np.abs(heading).max()),
            "frames_seen": int(seen.sum()), "frames": int(len(seen))}


TRACK_WINDOW = 9  # frames: 0.09 s at 100 Hz, over which the car turns at most 0.09 rad


def tracked(poses: np.ndarray, window: int = TRACK_WINDOW) -> np.ndarray:
    """The measured poses smoothed over time by a local quadratic fit (Savitzky-Golay) of x, y and unwrapped θ.

    A per-frame measurement is noisy at a fraction of a pixel (4:2:0 chroma has
    half the pixels); a tracker averages it over neighbouring frames. The
    check reports the raw per-frame errors first and these beside them.
    """
    from scipy.signal import savgol_filter
    if len(poses) < window or not np.isfinite(poses).all():
        return poses.copy()
    smooth = poses.copy()
    smooth[:, 2] = np.unwrap(smooth[:, 2])
    smooth = savgol_filter(smooth, window, 2, axis=0)
    smooth[:, 2] = _wrap(smooth[:, 2])
    return smooth


def _distance_travelled(poses: np.ndarray) -> float:
    return float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())


# (name, radius m, speed m/s): the figures of eight, nominal a_y = speed²/radius ≈ 1.5 and 3.5 m/s²
EIGHTS = (("eight_1.5", 1.5, 1.5), ("eight_3.5", 1.5, 2.29))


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
    policy = video.FigureEight(env.action_spec(), radius=radius, speed=speed, run_up=0.0, control_timestep=dt)
    steps = round((seconds if seconds is not None else 2 * policy.circle_time) / dt)
    episode = video.record_episode(env, "f1tenth", policy, max_steps=steps)
    model, markers = marked_car_model(tyre)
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
    distance = _distance_travelled(episode.truth)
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
    policy = video.CartPoleLQR(env.action_spec())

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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    paths = {name: np.array(value) for name, value in result["paths"].items()}
    figure, (axes, errors) = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw={"width_ratios": [1, 1.4]})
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
        errors.plot(time, np.degrees(_wrap(measured[:, 2] - reference[:, 2])), color=colour, lw=0.6, ls=":",
                    label=f"{name}: heading (°)")
    errors.set_xlabel("time (s)")
    errors.legend(loc="upper left", fontsize=7, ncol=2)
    t, b = result["vs_truth"], result["vs_bicycle"]
    figure.suptitle(f"{result['width']}x{result['height']} {result['preset']}: video vs truth "
                    f"{100 * t['position_rms_m']:.2f} cm, {t['heading_rms_deg']:.2f}° RMS; "
                    f"vs bicycle {100 * b['position_rms_per_metre']:.3f} cm/m, {b['heading_rms_deg']:.2f}° RMS",
                    fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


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
         "<=", 1.0, "°"))) + (
    Goal("cartpole.angle", "cart-pole: video vs MuJoCo, RMS pole angle", "<=", 1.0, "°"),)


def figures(car_results, cartpole_result) -> dict:
    """The measured figures keyed as `GOALS`: car results in `EIGHTS` order, then the cart-pole's."""
    out = {}
    for (name, _, _), r in zip(EIGHTS, car_results):
        out[f"{name}.position"] = 100 * r["vs_truth"]["position_rms_m"]
        out[f"{name}.heading"] = r["vs_truth"]["heading_rms_deg"]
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
    (out / "video_check.md").write_text(text + "\n")
    summary = [{k: v for k, v in r.items() if k not in ("paths", "angles")} for r in cars + poles]
    (out / "video_check.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(text)
    print(f"wrote {out / 'video_check.md'}, {out / 'video_check.json'} and the path PNGs in {out}")
    return exit_status([v for _, vs in verdicts for v in vs])
