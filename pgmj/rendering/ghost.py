"""What pgmj draws into a MuJoCo scene besides the model: polylines, segments, boxes, and `BicycleGhost`, a reference
model's predicted car drawn beside the MuJoCo car (``pgmj video`` on the car tasks)."""

import dataclasses

import mujoco
import numpy as np


def _add_geom(scene: mujoco.MjvScene, geoms=None) -> mujoco.MjvGeom | None:
    """The scene's next free geom, counted in; None when it is full. `geoms`: `_all_geoms(scene)`, fetched once."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = (_all_geoms(scene) if geoms is None else geoms)[scene.ngeom]
    scene.ngeom += 1
    return geom


def _all_geoms(scene: mujoco.MjvScene):
    """Every one of the scene's `maxgeom` geoms: MuJoCo's own property, since dm_control's scene (a
    `dm_control.mujoco.wrapper.MjvScene`, what its ``scene_callback`` gets) shows only the first ``ngeom``."""
    return mujoco.MjvScene.geoms.__get__(scene)


def add_path(scene: mujoco.MjvScene, points: np.ndarray, rgba, width_px: float = 3.0, max_segments: int = 400):
    """Draws a polyline through (N, 3) world points as MuJoCo line geoms."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 2:
        return
    stride = max(1, int(np.ceil((len(points) - 1) / max_segments)))
    points = np.concatenate([points[::stride], points[-1:]])
    add_segments(scene, points[:-1], points[1:], rgba, width_px)


def add_segments(scene: mujoco.MjvScene, starts: np.ndarray, ends: np.ndarray, rgba, width_px: float = 2.0):
    """Draws a line geom from each of `starts` (N, 3) to the same row of `ends`, as many as the scene has room for."""
    identity = np.eye(3).ravel()
    rgba = np.asarray(rgba, dtype=np.float32)
    geoms = _all_geoms(scene)
    for start, end in zip(np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64)):
        geom = _add_geom(scene, geoms)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), identity, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px, start, end)
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR


def add_box(scene: mujoco.MjvScene, centre, yaw: float, half_sizes, rgba):
    """Draws a box at `centre`, turned by `yaw` about z (a translucent rgba for a ghost)."""
    geom = _add_geom(scene)
    if geom is None:
        return
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(half_sizes, dtype=np.float64),
                        np.asarray(centre, dtype=np.float64), rotation.ravel(), np.asarray(rgba, dtype=np.float32))
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR


@dataclasses.dataclass
class BicycleGhost:
    """A reference model's prediction drawn into a car's scene.

    `predicted` holds the reference's rear-axle poses (x, y, θ), one a frame, for
    the inputs the MuJoCo car received (`pgmj.video` passes the single-track
    model's). Each frame draws the predicted path so far (a narrow cyan line),
    the car's own path so far (a wide orange line underneath), a translucent
    box, the ghost car, at the predicted pose, and, when `kinematic` is given,
    the kinematic bicycle's path so far as a thin magenta line.

    Attributes:
      predicted: (N, 3) reference poses (x, y, θ), one a frame.
      kinematic: (N, 3) kinematic-bicycle poses, drawn as a line only, or None.
      body_offset: the body box's centre ahead of the rear axle (m) and its height.
      body_half_sizes: the body box's half sizes (m).
    """

    predicted: np.ndarray
    kinematic: np.ndarray | None = None
    body_offset: tuple = (0.1651, 0.0, 0.094)
    body_half_sizes: tuple = (0.29, 0.155, 0.03)
    ghost_rgba: tuple = (0.3, 0.8, 1.0, 0.35)
    path_rgba: tuple = (0.3, 0.8, 1.0, 1.0)
    actual_rgba: tuple = (1.0, 0.35, 0.2, 1.0)
    kinematic_rgba: tuple = (0.9, 0.2, 0.9, 1.0)
    height: float = 0.01

    def __post_init__(self):
        self.predicted = np.asarray(self.predicted, dtype=np.float64)
        if self.kinematic is not None:
            self.kinematic = np.asarray(self.kinematic, dtype=np.float64)
        self._actual = []

    @classmethod
    def for_model(cls, model: mujoco.MjModel, predicted, body_geom: str = "body", **kwargs):
        """A ghost shaped like the model's body box (its geom `body_geom` on the chassis)."""
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, body_geom)
        if geom < 0:
            return cls(predicted, **kwargs)
        body = model.geom_bodyid[geom]
        # the chassis frame sits at the wheel radius above the floor: the body's world height is its own z plus that
        offset = model.geom_pos[geom] + np.array([0.0, 0.0, model.body_pos[body][2]])
        return cls(predicted, body_offset=tuple(offset), body_half_sizes=tuple(model.geom_size[geom] * 1.02), **kwargs)

    def decorator(self, frame: int, actual_pose):
        """Returns ``decorate(scene)`` for frame `frame`, the car's pose (x, y, θ) recorded."""
        self._actual.append(np.asarray(actual_pose, dtype=np.float64)[:2])

        def decorate(scene):
            upto = min(frame, len(self.predicted) - 1)
            predicted = self.predicted[:upto + 1]
            # the ghost box first, so that a full scene drops path segments, never the ghost
            x, y, theta = predicted[-1]
            dx, dy, dz = self.body_offset
            centre = (x + dx * np.cos(theta) - dy * np.sin(theta), y + dx * np.sin(theta) + dy * np.cos(theta), dz)
            add_box(scene, centre, theta, self.body_half_sizes, self.ghost_rgba)
            # the car's path wide underneath, the prediction narrow on top: both show where they agree;
            # three paths of at most 300 segments fit the renderer's 1000 extra geoms
            actual = np.array(self._actual)
            add_path(scene, np.hstack([actual, np.full((len(actual), 1), self.height)]), self.actual_rgba, 5.0,
                     max_segments=300)
            z = np.full((len(predicted), 1), 2 * self.height)
            add_path(scene, np.hstack([predicted[:, :2], z]), self.path_rgba, 2.0, max_segments=300)
            if self.kinematic is not None:
                kinematic = self.kinematic[:min(frame, len(self.kinematic) - 1) + 1, :2]
                add_path(scene, np.hstack([kinematic, np.full((len(kinematic), 1), 3 * self.height)]),
                         self.kinematic_rgba, 1.5, max_segments=300)

        return decorate
