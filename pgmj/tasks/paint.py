"""A track drawn: its paint in the car's MJCF (edges and dashed centreline as flat visual-only meshes, the LiDAR's
walls), and the racing line drawn into a frame's scene (`track_decoration`). Visual only: no geom here collides,
and the physics steps bit for bit as without them (tests/test_race_video.py)."""

import math

import numpy as np

from pgmj.tasks.track import Track, racing_line

PAINT_SPACING = 0.5  # m of edge between the paint's strip ends (at least 72 a line): smooth in the tightest bend
PAINT_HALF_WIDTH = 0.02  # m: half the paint's width
PAINT_HEIGHT = 0.003  # m: the paint's top over the floor


def strip_mesh(name, quads, height) -> str:
    """One MJCF mesh of boxes `height` high, each given by its four ground corners (a wall)."""
    vertices, faces = [], []
    for corners in quads:
        base = len(vertices)
        for z in (0.0, height):
            vertices += [(x, y, z) for x, y in corners]
        # the box's 12 triangles (bottom, top, four sides), corners 0-3 below and 4-7 above
        for a, b, c in ((0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
                        (1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7)):
            faces.append((base + a, base + b, base + c))
    vertex = " ".join(f"{v:.4f}" for xyz in vertices for v in xyz)
    face = " ".join(str(i) for f in faces for i in f)
    return f'    <mesh name="{name}" vertex="{vertex}" face="{face}" inertia="shell"/>'






def paint_mesh(name, quads, height=PAINT_HEIGHT) -> str:
    """One MJCF mesh of flat quads facing up at `height` m, each given by its four ground corners (Q, 4, 2)
    counter-clockwise from above: the paint, drawn from the cameras above it. Written as integers of 0.1 mm with
    the mesh's ``scale`` (formatting floats was most of the model's build)."""
    quads = np.asarray(quads, dtype=np.float64)
    vertices = np.concatenate((quads, np.full(quads.shape[:2] + (1,), height)), axis=2).reshape(-1, 3)
    faces = (4 * np.arange(len(quads))[:, None, None] + np.array([[0, 1, 2], [0, 2, 3]])).ravel()
    vertex = " ".join(map(str, np.rint(vertices * 1e4).astype(np.int64).ravel().tolist()))
    face = " ".join(map(str, faces.tolist()))
    return f'    <mesh name="{name}" vertex="{vertex}" face="{face}" scale="1e-4 1e-4 1e-4" inertia="shell"/>'


def track_meshes(track: Track, spacing=PAINT_SPACING) -> tuple:
    """The track's two edges (at its own right and left widths) and dashed centreline, drawn as two visual-only
    meshes of flat strips; returns (asset, worldbody) XML. Two geoms rather than one box per dash: each geom costs
    MuJoCo's kinematics and broad phase every physics step (measured: 180 box geoms made the car's step 1.8x
    slower)."""
    n = len(track.points)
    segments = max(72, 2 * math.ceil(track.length / (2 * spacing)))  # even: the dashes alternate around the loop
    idx = np.linspace(0, n, segments, endpoint=False).astype(int)
    normal = np.stack((-track.tangent[:, 1], track.tangent[:, 0]), axis=1)

    def strips(offset, every=1):
        """The quads of the line `offset` m left of the centreline, from each `every`-th sample of `idx` to the next."""
        i, j = idx[::every], np.roll(idx, -1)[::every]
        a = track.points[i] + offset[i, None] * normal[i]
        b = track.points[j] + offset[j, None] * normal[j]
        along = (b - a) / np.hypot(*(b - a).T)[:, None]
        across = np.stack((-along[:, 1], along[:, 0]), axis=1) * PAINT_HALF_WIDTH
        return np.stack((a - across, b - across, b + across, a + across), axis=1)

    paint = {"track_edge": np.concatenate((strips(track.widths[:, 1]), strips(-track.widths[:, 0]))),
             "track_centre": strips(np.zeros(n), every=2)}
    assets = "\n".join(paint_mesh(material, quads) for material, quads in paint.items())
    geoms = "\n".join(f'    <geom name="{material}" type="mesh" mesh="{material}" contype="0" '
                      f'conaffinity="0" material="{material}"/>' for material in paint)
    return assets, geoms


def track_decoration(track: Track, painted: bool = True):
    """``decorate(scene)`` (also a dm_control ``scene_callback``) drawing `track`'s racing line into a frame, and its
    edges too where the model has no paint of it (`painted` False): `pgmj.rendering.track_view.track_lines`. The
    line is computed at the first frame drawn, so that an episode recorded and never drawn does not wait for it."""
    from pgmj.rendering import track_view

    lines = []

    def decorate(*args):
        if not lines:
            lines.append(track_view.track_lines(racing_line(track).points, () if painted else track.edge_lines()))
        lines[0](*args)

    return decorate


def wall_meshes(track: Track, height=0.3, thickness=0.05, spacing=0.5) -> tuple:
    """Walls along both edges (a box every ~`spacing` m, one mesh an edge) for the LiDAR's rays to hit;
    visual-only (contype 0), as the paint. Returns (asset, worldbody) XML."""
    n = len(track.points)
    idx = np.linspace(0, n, max(8, int(track.length / spacing)), endpoint=False).astype(int)
    normal = np.stack((-track.tangent[:, 1], track.tangent[:, 0]), axis=1)
    walls = {}
    for side, name, column in ((1, "wall_left", 1), (-1, "wall_right", 0)):
        quads = []
        for k, i in enumerate(idx):
            j = idx[(k + 1) % len(idx)]
            inner_i = track.points[i] + side * track.widths[i, column] * normal[i]
            inner_j = track.points[j] + side * track.widths[j, column] * normal[j]
            outer_i, outer_j = inner_i + side * thickness * normal[i], inner_j + side * thickness * normal[j]
            quads.append((inner_i, inner_j, outer_j, outer_i))
        walls[name] = quads
    assets = "\n".join(strip_mesh(name, quads, height) for name, quads in walls.items())
    geoms = "\n".join(f'    <geom name="{name}" type="mesh" mesh="{name}" contype="0" conaffinity="0" rgba="0.6 0.6 0.65 1"/>'
                      for name in walls)
    return assets, geoms
