"""The race filmed with its edges and racing line: the marks in a frame where the track puts them (the Gymnasium
render and ``pgmj video`` alike), the physics bit-identical with and without them, one lap filmed for the report and
the laps drawn over the track map."""

import math

import gymnasium
import mujoco
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj import cli, video
from pgmj.drivers import make_driver
from pgmj.rendering import track_view
from pgmj.rendering.figures import laps_on_track
from pgmj.tasks import base as pgmj_base
from pgmj.tasks import f1tenth
from pgmj.tasks.race import Race, race_track
from pgmj.tasks.paint import track_meshes
from pgmj.tasks.track import Track, racing_line

WIDTH, HEIGHT = 320, 240


def _project(model, data, camera: int, points) -> np.ndarray:
    """World points (N, 3) -> (col, row) pixels of a fovy camera at its pose in `data` (MuJoCo's camera looks along
    its -z, y up)."""
    rotation = data.cam_xmat[camera].reshape(3, 3)
    local = (np.asarray(points, dtype=np.float64) - data.cam_xpos[camera]) @ rotation
    focal = HEIGHT / 2 / math.tan(math.radians(model.cam_fovy[camera]) / 2)
    return np.stack((WIDTH / 2 + focal * local[:, 0] / -local[:, 2], HEIGHT / 2 - focal * local[:, 1] / -local[:, 2]), 1)


def _green(pixels):
    r, g, b = (pixels[..., k].astype(int) for k in range(3))
    return (g > 140) & (g > r + 60) & (g > b + 30)


def _white(pixels):
    return pixels.astype(int).min(axis=-1) > 170


def _marked(frame, pixels, colour) -> float:
    """The fraction of the (col, row) `pixels` (those 3 px or more inside the frame) with a pixel of `colour`
    within 2 px: where a mark should be, is it?"""
    inside = [(int(round(c)), int(round(r))) for c, r in pixels if 3 <= c < WIDTH - 3 and 3 <= r < HEIGHT - 3]
    assert len(inside) >= 10, f"only {len(inside)} of the points fall in the frame"
    hits = [colour(frame[r - 2:r + 3, c - 2:c + 3]).any() for c, r in inside]
    return float(np.mean(hits))


def _marks(frame, model, data, track) -> dict:
    """How much of the racing line and of the edges a frame shows where they are (the line under the car aside)."""
    camera = track_view.default_camera(model)
    line = racing_line(track).points
    body = data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")][:2]
    line = line[np.hypot(*(line - body).T) > 0.6]  # the car's own 0.58 m length hides what it drives over
    z = np.full((len(line), 1), track_view.LINE_HEIGHT)
    shown = {"racing line": _marked(frame, _project(model, data, camera, np.hstack((line, z))), _green)}
    for name, edge in zip(("left edge", "right edge"), track.edge_lines()):
        shown[name] = _marked(frame, _project(model, data, camera, np.hstack((edge, np.full((len(edge), 1), 0.003)))),
                              _white)
    return shown


def test_the_race_frame_shows_both_edges_and_the_racing_line_where_the_track_puts_them():
    env = gymnasium.make("pgmj/F1TenthRace-v0", render_mode="rgb_array", track="ginkgo")
    env.reset(seed=0)
    for _ in range(80):
        env.step(np.array([2.0, 0.1]))
    drawn = env.render()
    physics = env.unwrapped.physics
    bare = physics.render(HEIGHT, WIDTH, camera_id=track_view.FOLLOW_CAMERA)  # the model alone: no racing line
    model, data = physics.model.ptr, physics.data.ptr
    shown, without = _marks(drawn, model, data, race_track("ginkgo")), _marks(bare, model, data, race_track("ginkgo"))
    print(f"marked where the track puts them, of the points in the frame: {shown}; without the scene's line: {without}")
    assert min(shown.values()) > 0.9
    assert without["racing line"] < 0.1  # the green is the decoration's, not the floor's
    assert int(_green(drawn).sum()) > 100 and int(_green(bare).sum()) == 0


def test_pgmj_videos_frames_show_the_racing_line_of_the_episodes_train_track():
    env = f1tenth.SUITE["race"](random=3, track="train")
    episode = video.record_episode(env, "f1tenth", make_driver("baseline", env), max_steps=40)
    track = env.task.track
    model = env.physics.model.ptr
    renderer = video.StateRenderer(model, WIDTH, HEIGHT)
    try:
        camera = renderer.renderer.camera_id(track_view.FOLLOW_CAMERA)
        frame = renderer.frame(episode.qpos[-1], camera, decorate=episode.decoration)
        shown = _marks(frame, model, renderer.data, track)
    finally:
        renderer.close()
    print(f"train track {track.length:.1f} m long: marked {shown}")
    assert min(shown.values()) > 0.9  # the train track has no paint: its edges are drawn as scene lines too


def test_pgmj_video_films_the_race_with_its_racing_line(tmp_path):
    from pgmj.checks.video_measure import decode_frames

    out = tmp_path / "race.mp4"
    assert cli.main(["video", "--task", "f1tenth/race", "--policy", "scripted", "--width", str(WIDTH), "--height",
                     str(HEIGHT), "--max-steps", "20", "--no-overlay", "--no-ghost", "--out", str(out)]) == 0
    frames = decode_frames(out)
    green, white = int(_green(frames[-1]).sum()), int(_white(frames[-1]).sum())
    print(f"the MP4's last frame: {green} green (racing line) and {white} white (edge) pixels")
    assert green > 100 and white > 100


def _run(physics, track, steps: int, render_every: int | None) -> np.ndarray:
    task = Race(random=np.random.RandomState(5), track=track)
    env = pgmj_base.Environment(physics, task, time_limit=task.time_limit, control_timestep=task.control_timestep)
    driver = make_driver("baseline", env)
    timestep = env.reset()
    driver.reset()
    decoration = task.scene_decoration()
    states = []
    for step in range(steps):
        timestep = env.step(driver.act(timestep.observation, greedy=True))
        states.append(np.concatenate((physics.data.qpos, physics.data.qvel, physics.data.act, [physics.data.time])))
        if render_every and step % render_every == 0:
            physics.render(48, 64, camera_id=track_view.FOLLOW_CAMERA, scene_callback=decoration)
    return np.array(states)


def _without_paint(xml: str) -> str:
    return "\n".join(line for line in xml.splitlines() if 'geom name="track_' not in line)


@pytest.mark.parametrize("track", ["ginkgo", "train"])
def test_the_paint_and_the_racing_line_leave_the_physics_bit_for_bit_as_it_was(track):
    """ginkgo: the painted model, rendered with its racing line every 25 steps, against the same model without
    the paint's geoms, never rendered. train: the train tracks' model (follow camera and floor, no paint) against
    the car's bare MJCF file, which they were driven on before."""
    from pgmj.reference import vehicle
    from pgmj.tasks.models import model_path

    if track == "train":
        drawn = f1tenth.car_xml(race_track("alder"), paint=False)
        plain = model_path(vehicle.model_filename("slip")).read_text()
        assert "follow_car" in drawn and "follow_car" not in plain
    else:
        drawn = f1tenth.car_xml(race_track(track))
        plain = _without_paint(drawn)
        assert plain != drawn and 'geom name="track_edge"' in drawn
    steps = 300  # 6 s: through the first bends at racing speed
    a = _run(f1tenth.Physics.from_xml_string(drawn), track, steps, render_every=25)
    b = _run(f1tenth.Physics.from_xml_string(plain), track, steps, render_every=None)
    print(f"{track}: {steps} steps, the car at ({a[-1, 0]:.2f}, {a[-1, 1]:.2f}) m; drawn against plain: max "
          f"|difference| {np.abs(a - b).max():.1e}")
    assert np.array_equal(a, b)


def test_the_paint_follows_the_tracks_own_right_and_left_widths():
    circle = 4.0 * np.column_stack((np.cos(np.linspace(0, 2 * np.pi, 400, endpoint=False)),
                                    np.sin(np.linspace(0, 2 * np.pi, 400, endpoint=False))))
    track = Track(circle, 1.0, widths=np.column_stack((np.full(400, 0.6), np.full(400, 1.4))))
    assets, _ = track_meshes(track)
    edge = next(line for line in assets.splitlines() if 'name="track_edge"' in line)
    scale = np.array(edge.split('scale="')[1].split('"')[0].split(), dtype=float)
    vertices = np.array(edge.split('vertex="')[1].split('"')[0].split(), dtype=float).reshape(-1, 3) * scale
    radii = np.hypot(vertices[:, 0], vertices[:, 1])
    outer, inner = radii[radii > 4.0], radii[radii < 4.0]  # counter-clockwise: the left edge is the inner one
    print(f"edge paint radii: {inner.min():.3f}-{inner.max():.3f} m and {outer.min():.3f}-{outer.max():.3f} m")
    assert abs(np.median(inner) - 2.6) < 0.03 and abs(np.median(outer) - 4.6) < 0.03
    assert mujoco.MjModel.from_xml_string(f1tenth.car_xml(track)).geom("track_edge").contype[0] == 0


def test_the_track_map_draws_the_edges_at_their_widths_the_racing_line_and_each_lap():
    track = race_track("ginkgo")
    lap = track.points[::10] + 0.1
    figure = laps_on_track(track.points, track.widths, {"a lap": lap}, "t", racing_line=racing_line(track).points)
    ax = figure.axes[0]
    assert ax.get_legend_handles_labels()[1] == ["racing line", "a lap"]
    left, right = track.edge_lines()
    drawn = [np.asarray(line.get_xydata()) for line in ax.lines]
    # each edge drawn where the track has it (closed: the first point again at the end)
    assert any(len(d) == len(track.points) + 1 and np.allclose(d[:-1], right, atol=0.02) for d in drawn)
    assert any(len(d) == len(track.points) + 1 and np.allclose(d[:-1], left, atol=0.02) for d in drawn)


@pytest.fixture(scope="module")
def oval_csv(tmp_path_factory):
    """A short track (a 4 m circle, 1.1 m each side, 25 m round) in the f1tenth_racetracks CSV format."""
    angles = np.linspace(0, 2 * np.pi, 250, endpoint=False)
    path = tmp_path_factory.mktemp("tracks") / "oval.csv"
    path.write_text(Track(4.0 * np.column_stack((np.cos(angles), np.sin(angles))), 1.1).csv_text())
    return path


def test_one_lap_of_the_baseline_is_filmed_and_drawn_over_the_track_map(oval_csv, tmp_path):
    from pgmj.study.race_films import race_films, report_lines

    out = tmp_path / "report"
    made = race_films(out, out / "videos", str(oval_csv), {"baseline": "scripted"}, quick=True)
    (film,) = made["films"]
    print(made)
    assert film["finished"] and 2.0 < film["lap_time"] < 10.0 and film["left_track"] is None
    assert (out / film["link"]).stat().st_size > 0 and (out / film["gif"]).stat().st_size > 0
    assert (out / made["map"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    leftovers = [p.name for p in out.rglob("*") if p.name.startswith(".") or ".tmp" in p.name]
    assert leftovers == []
    lines = "\n".join(report_lines(made))
    ratio = film["lap_time"] / made["floor"]["from_rest"]
    print(lines)
    assert f"{ratio:.2f} × the floor" in lines and 1.0 < ratio < 1.5
    assert f"]({made['map']})" in lines and f"]({film['gif']})" in lines and f"]({film['link']})" in lines
    assert report_lines(None) == []


def test_film_lap_of_a_bad_track_is_one_sentence_and_writes_nothing(tmp_path):
    from pgmj.study.race_films import film_lap

    with pytest.raises(ValueError, match="track must be one of"):
        film_lap(tmp_path / "x.mp4", "scripted", "nowhere", width=64, height=48)
    assert list(tmp_path.iterdir()) == []


def test_pgmj_video_takes_the_races_track_and_laps_and_prints_the_lap_times(tmp_path, capsys):
    out = tmp_path / "lap.mp4"
    # a seed (101: alder's) as --track; --max-steps films 3 steps, the whole lap is replayed for its time
    assert cli.main(["video", "--task", "f1tenth/race", "--track", "101", "--laps", "1", "--max-steps", "3",
                     "--width", "64", "--height", "48", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    print(printed)
    assert "laps: " in printed and " s" in printed.split("laps: ")[1] and "unfinished" not in printed
    assert cli.main(["video", "--task", "f1tenth/race", "--laps", "0", "--out", str(tmp_path / "x.mp4")]) == 2
    assert "laps must be a positive integer" in capsys.readouterr().err and not (tmp_path / "x.mp4").exists()


def test_a_reference_worlds_train_track_race_poses_the_car_unpainted_as_the_mujoco_race_does():
    # track="train" changes the track at each reset: paint of the first would stand beside the scene lines' edges
    from pgmj import tasks

    drawn = tasks.load("bicycle", "race", task_kwargs={"track": "train", "random": 3})
    named = tasks.load("bicycle", "race", task_kwargs={"track": "alder"})
    drawn.reset(), named.reset()
    assert not drawn.physics.paint and named.physics.paint
    assert drawn.physics.posed().model.ngeom < named.physics.posed().model.ngeom
