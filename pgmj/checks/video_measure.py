"""What a video of the car or the cart-pole shows, by image processing alone (`pgmj.checks.video`'s
measurements): the marker plates on the car, the camera as a pinhole, the poses and pole angles
extracted from decoded frames, their errors against a reference, and a tracker that smooths them."""

import dataclasses
import math

import numpy as np

from pgmj.rendering import renderer as render

import mujoco  # noqa: E402  (after pgmj.rendering.renderer chose the GL backend)

from pgmj.tasks.models import model_path  # noqa: E402
from pgmj.reference import vehicle  # noqa: E402
from pgmj.tasks.f1tenth import DEFAULT_TYRE  # noqa: E402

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
    spec = mujoco.MjSpec.from_file(str(model_path(vehicle.model_filename(tyre))))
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
    from pgmj.reference.vehicle import F1TENTH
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
    """The weight-weighted pixel centroid (col, row) of the blob around the strong pixels, or None: where there
    is no blob, or where the blob reaches the frame's edge (the frame cuts the plate, so its centroid would be
    pulled inward: such a frame is unseen, not mismeasured)."""
    strong = np.nonzero(weight > seed_weight)
    if len(strong[0]) == 0:
        return None
    r0, r1 = max(strong[0].min() - margin, 0), min(strong[0].max() + margin + 1, weight.shape[0])
    c0, c1 = max(strong[1].min() - margin, 0), min(strong[1].max() + margin + 1, weight.shape[1])
    w = weight[r0:r1, c0:c1]
    w = np.where(w > min_weight, np.minimum(w, 1.0), 0.0)
    edges = ((r0 == 0, w[0]), (r1 == weight.shape[0], w[-1]), (c0 == 0, w[:, 0]), (c1 == weight.shape[1], w[:, -1]))
    if any(at_frame and line.any() for at_frame, line in edges):
        return None
    rows, cols = np.mgrid[r0:r1, c0:c1]
    total = w.sum()
    return (float((w * cols).sum() / total) + 0.5, float((w * rows).sum() / total) + 0.5)


def extract_car_poses(frames: np.ndarray, camera: PinholeCamera, markers: Markers) -> np.ndarray:
    """Rear-axle poses (N, 3) = (x, y, θ) measured from frames (N, H, W, 3); NaN where a plate is unseen or cut by the
    frame's edge."""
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


def wrap_angle(angle):
    return np.angle(np.exp(1j * np.asarray(angle)))


def pose_errors(measured: np.ndarray, reference: np.ndarray) -> dict:
    """RMS position (m) and heading (deg) errors over the frames where `measured` is finite."""
    seen = np.isfinite(measured).all(axis=1)
    position = np.hypot(*(measured[seen, :2] - reference[seen, :2]).T)
    heading = np.degrees(wrap_angle(measured[seen, 2] - reference[seen, 2]))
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
    smooth[:, 2] = wrap_angle(smooth[:, 2])
    return smooth


def distance_travelled(poses: np.ndarray) -> float:
    return float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())


# (name, radius m, speed m/s): the figures of eight, nominal a_y = speed²/radius ≈ 1.5 and 3.5 m/s²
