"""How a car on a track is seen: the camera that follows it, the floor's picture under the whole track, the sun
without shadows, which camera a frame of a task is drawn from by default (`track_scene` makes the first three
edits to the car's MJCF), and the racing line drawn over the paint (`track_lines`).

The model paints the track's edges (white) and dashed centreline (yellow) as visual-only meshes
(`pgmj.tasks.paint.track_meshes`). The racing line is not in the model: computing it costs 0.5-2 s a track,
hundreds of times the painted model's build (2-6 ms), which every env would pay. `track_lines` draws it into a frame's scene instead
(green, `RACING_LINE_RGBA`), as MuJoCo line geoms of the scene alone, so neither the model nor the physics knows of
it; ``pgmj video`` and the race's Gymnasium render both draw it. Under a camera that looks down it draws only the
line within the frame's reach (the follow camera sees ~10 m of it), so a frame costs a few dozen segments.

``follow_car`` rides on the car's chassis, heading up: it looks straight down from `follow_height` over a point
ahead of the car, so that the car sits in the frame's lower half with the track ahead of it and both of the
track's edges in view (the frame's short side spans `FOLLOW_VIEW_WIDTHS` track widths). At Gymnasium's default
320 x 240 the car's body is a few hundred pixels (tests/test_render.py measures it).

The car's MJCF floor is a plane 120 m square about the origin; a map (an f1tenth_racetracks CSV) can reach past
it, where a frame showed the background's black. `floor_under` sizes the plane's picture to the track (a plane
collides over its whole infinite extent whatever its size, and its origin stays put: the physics is unchanged).
The sun casts no shadow: the paint's 2 mm strips alias in its shadow map as dark speckles along the track (86 of
a 320 x 240 frame's pixels, measured on alder), and straight overhead it hides the car's own shadow under the car.
"""

import math

import mujoco
import numpy as np

from pgmj.rendering.ghost import add_segments

FOLLOW_CAMERA = "follow_car"
FOLLOW_FOVY = 45.0  # degrees: MuJoCo's default vertical field of view
FOLLOW_VIEW_WIDTHS = 2.4  # track widths (edge to edge, at the widest) across the frame's short side
FOLLOW_HEIGHT_RANGE = (3.0, 30.0)  # m
FOLLOW_AHEAD = 0.2  # of the view's height: the car sits this far below the frame's centre
FLOOR_HALF_SIZE = 60.0  # m: the car model's floor plane, half its side
FLOOR_MARGIN = 20.0  # m of floor beyond the track's farthest point
RACING_LINE_RGBA = (0.2, 0.9, 0.35, 1.0)  # green: apart from the paint's white and yellow and the ghost's colours
EDGE_RGBA = (0.95, 0.95, 0.95, 1.0)  # the paint's white (`track_edge`), for edges drawn without the paint
LINE_HEIGHT = 0.005  # m: over the paint's top (3 mm)
LINE_WIDTH_PX = 2.0
LINE_MAX_SEGMENTS = 600  # a line's segments in one frame at most (the whole line, seen from far off)
LINE_SPACING = 0.3  # m between a drawn line's vertices: within 1 cm of the line in a 1.2 m bend (sagitta L²/8r)


def follow_height(half_width: float) -> float:
    """The follow camera's height (m) over the floor for a track `half_width` m from centreline to edge."""
    view = FOLLOW_VIEW_WIDTHS * 2 * half_width
    height = view / (2 * math.tan(math.radians(FOLLOW_FOVY) / 2))
    return min(max(height, FOLLOW_HEIGHT_RANGE[0]), FOLLOW_HEIGHT_RANGE[1])


def follow_camera_xml(half_width: float, body_centre: float) -> str:
    """The ``follow_car`` camera as an MJCF element for the chassis body (whose x axis is the car's heading), over
    the point `body_centre` m ahead of the chassis origin plus `FOLLOW_AHEAD` of the view."""
    height = follow_height(half_width)
    ahead = body_centre + FOLLOW_AHEAD * 2 * height * math.tan(math.radians(FOLLOW_FOVY) / 2)
    # xyaxes: the image's x is the car's right (-y), its up the car's heading (+x): the camera looks down -z
    return (f'      <camera name="{FOLLOW_CAMERA}" pos="{ahead:.4f} 0 {height:.4f}" xyaxes="0 -1 0 1 0 0" '
            f'fovy="{FOLLOW_FOVY:g}"/>')


def default_camera(model: mujoco.MjModel) -> int:
    """The camera a task's frames are drawn from when none is asked for: the model's ``follow_car`` camera where it
    has one (the car on a track), else MuJoCo's free camera (-1), dm_control's default."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, FOLLOW_CAMERA)


def floor_under(points) -> str:
    """The floor plane's MJCF ``size`` attribute: a square about the origin reaching `FLOOR_MARGIN` past every
    point of the track (and at least the model's own `FLOOR_HALF_SIZE`)."""
    reach = float(np.max(np.abs(np.asarray(points, dtype=np.float64)))) + FLOOR_MARGIN
    half = max(FLOOR_HALF_SIZE, math.ceil(reach))
    return f'size="{half:g} {half:g} 0.1"'


def track_scene(xml: str, points, half_width: float, body_centre: float) -> str:
    """The car's MJCF `xml` with the ``follow_car`` camera on its chassis (`follow_camera_xml`), the floor's
    picture under every one of the track's `points` (`floor_under`) and a sun that casts no shadow."""
    edits = (('      <site name="rear_axle"', follow_camera_xml(half_width, body_centre) + '\n      <site name="rear_axle"'),
             ('size="60 60 0.1"', floor_under(points)),
             ('directional="true"/>', 'directional="true" castshadow="false"/>'))
    for old, new in edits:
        if old not in xml:
            raise ValueError(f"the car's MJCF has no {old!r} to edit for the track's view")
        xml = xml.replace(old, new, 1)
    return xml


def _in_reach(scene: mujoco.MjvScene, points: np.ndarray) -> np.ndarray:
    """Which `points` (n, 2) a frame of `scene` may show: under a camera that looks (nearly) straight down, those
    within the frame's half-diagonal (at any aspect up to 16:9, plus 1 m) of the point below its centre; else all."""
    camera = scene.camera[0]
    forward, position = np.asarray(camera.forward), np.asarray(camera.pos)
    if forward[2] > -0.9 or camera.frustum_near <= 0 or position[2] <= 0:
        return np.ones(len(points), dtype=bool)
    distance = position[2] / -forward[2]
    centre = position[:2] + distance * forward[:2]
    reach = 2.05 * distance * max(abs(camera.frustum_top), abs(camera.frustum_bottom)) / camera.frustum_near + 1.0
    return np.hypot(*(points - centre).T) <= reach


def _add_closed_line(scene: mujoco.MjvScene, points: np.ndarray, rgba, height: float):
    """Draws the segments of the closed line `points` (n, 2) that the frame may show."""
    ends = np.roll(points, -1, axis=0)
    shown = _in_reach(scene, points) | _in_reach(scene, ends)
    stride = max(1, math.ceil(int(shown.sum()) / LINE_MAX_SEGMENTS))
    index = np.flatnonzero(shown)
    starts = index[::stride]
    finish = np.minimum(starts + stride, len(points)) % len(points)
    add_segments(scene, np.column_stack((points[starts], np.full(len(starts), height))),
                 np.column_stack((points[finish], np.full(len(starts), height))), rgba, LINE_WIDTH_PX)


def _every(points) -> np.ndarray:
    """A closed line's points about `LINE_SPACING` apart (every k-th of a line sampled more densely)."""
    points = np.asarray(points, dtype=np.float64)
    spacing = float(np.hypot(*np.diff(points, axis=0).T).mean())
    return points[::max(1, round(LINE_SPACING / spacing))]


def track_lines(line, edges=()):
    """``decorate(scene)`` drawing the closed racing `line` (n, 2) m in `RACING_LINE_RGBA` and each closed line of
    `edges` (for a track the model has no paint of, e.g. the race's ``track="train"``) in `EDGE_RGBA`; also a
    dm_control ``scene_callback(physics, scene)``. The scene's geoms only: the model is untouched."""
    line, edges = _every(line), [_every(edge) for edge in edges]

    def decorate(*args):
        scene = args[-1]
        _add_closed_line(scene, line, RACING_LINE_RGBA, LINE_HEIGHT)
        for edge in edges:
            _add_closed_line(scene, edge, EDGE_RGBA, LINE_HEIGHT)

    return decorate
