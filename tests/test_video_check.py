"""The video check: poses measured in decoded MP4 frames against MuJoCo's truth and the kinematic bicycle."""

import json
import math

import mujoco
import numpy as np
import pytest

import pgmj  # noqa: F401
from pgmj import cli
from pgmj.rendering import renderer as render
from pgmj.checks import video as video_check
from pgmj.checks.car import KINEMATIC_REGIME_AY
from pgmj.checks.goals import exit_status, format_verdicts, judge


def test_pinhole_camera_round_trips_and_matches_mujoco_drawing():
    model, markers = video_check.marked_car_model()
    camera = video_check.PinholeCamera(model, "top_down", 320, 240)
    points = np.array([[0.0, 0.0, markers.height], [3.0, -2.0, markers.height], [-5.0, 4.0, markers.height]])
    pixels = camera.project(points)
    np.testing.assert_allclose(pixels[0], (160.0, 120.0), atol=1e-9)  # straight below the camera
    back = camera.to_plane(pixels[:, 0], pixels[:, 1], 2, markers.height)
    np.testing.assert_allclose(back, points, atol=1e-9)
    # +x is to the right and +y up in the image of this camera (xyaxes="1 0 0 0 1 0")
    assert pixels[1, 0] > 160 and pixels[1, 1] > 120


def test_marker_plates_add_no_mass_no_collision_and_no_degree_of_freedom():
    from pgmj import tasks
    model, markers = video_check.marked_car_model()
    plain = tasks.load("f1tenth", "drive").physics.model.ptr
    assert (model.nq, model.nv, model.nbody) == (plain.nq, plain.nv, plain.nbody)
    np.testing.assert_allclose(model.body_mass, plain.body_mass)
    np.testing.assert_allclose(model.body_inertia, plain.body_inertia)
    for name in ("marker_rear", "marker_front"):
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert model.geom_contype[geom] == 0 and model.geom_conaffinity[geom] == 0
    assert markers.rear_centre < 0.3302 / 2 < markers.front_centre


def test_extraction_finds_a_synthetic_pose_rendered_by_mujoco():
    # one frame drawn at a known pose, not encoded: the geometry alone
    model, markers = video_check.marked_car_model()
    data = mujoco.MjData(model)
    x, y, theta = 2.5, -1.2, 0.7
    data.qpos[0:3] = (x, y, 0.05)
    data.qpos[3:7] = (math.cos(theta / 2), 0, 0, math.sin(theta / 2))
    mujoco.mj_forward(model, data)
    with render.Renderer(model, 640, 480, "antialiased") as renderer:
        frame = renderer.render(data, "top_down")
    pose = video_check.extract_car_poses(frame[None], video_check.PinholeCamera(model, "top_down", 640, 480),
                                         markers)[0]
    assert math.hypot(pose[0] - x, pose[1] - y) < 0.005
    assert abs(math.degrees(pose[2] - theta)) < 0.5


def test_extraction_reports_nan_when_the_car_is_out_of_view():
    model, markers = video_check.marked_car_model()
    blank = np.full((1, 48, 64, 3), 80, dtype=np.uint8)
    pose = video_check.extract_car_poses(blank, video_check.PinholeCamera(model, "top_down", 64, 48), markers)
    assert np.isnan(pose).all()


def test_a_plate_cut_by_the_frame_edge_is_unseen_not_mismeasured():
    # the car on top_down_close at x = -2.5 m (where the 7.2 m/s² eight ran wide of a camera over the origin):
    # the frame's bottom edge cuts the plates, whose centroids would be pulled inward (1.20° heading RMS at d1a6abd)
    model, markers = video_check.marked_car_model()
    camera = video_check.PinholeCamera(model, video_check.CAR_CAMERA, 320, 240)
    data = mujoco.MjData(model)
    poses = []
    for x in (-1.8, -2.55):
        data.qpos[0:3] = (x, 0.0, 0.05)
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_forward(model, data)
        with render.Renderer(model, 320, 240, "antialiased") as renderer:
            poses.append(video_check.extract_car_poses(renderer.render(data, video_check.CAR_CAMERA)[None], camera,
                                                       markers)[0])
    inside, cut = poses
    print("inside:", inside, "cut by the edge:", cut)
    assert abs(inside[0] + 1.8) < 0.02 and np.isnan(cut).all()


def test_the_check_centres_its_camera_over_the_recorded_path():
    model, _ = video_check.marked_car_model()
    truth = np.array([[-2.5, -2.28, 0.0], [1.7, 2.71, 1.0]])
    video_check.centre_camera_over(model, video_check.CAR_CAMERA, truth)
    position = video_check.PinholeCamera(model, video_check.CAR_CAMERA, 64, 48).position
    assert np.allclose(position, (-0.4, 0.215, 6.2))


@pytest.mark.parametrize("tyre", ["rigid", "slip"])
def test_car_video_at_320x240_matches_truth_and_its_reference_model(tmp_path, tyre):
    result = video_check.check_car_video(320, 240, "antialiased", seconds=3.0, out_dir=tmp_path, tyre=tyre)
    assert result["lateral_accel"] <= KINEMATIC_REGIME_AY and result["peak_lateral_accel"] <= KINEMATIC_REGIME_AY
    truth = result["vs_truth"]
    assert truth["frames_seen"] == truth["frames"] == 301
    # about 2 cm a pixel here: the errors are a fraction of a pixel
    assert truth["position_rms_m"] < 0.01 and truth["heading_rms_deg"] < 1.0
    kinematic, single_track = result["vs_bicycle"], result["vs_single_track"]
    print(f"{tyre}: vs truth {100 * truth['position_rms_m']:.2f} cm; KS {100 * kinematic['position_rms_per_metre']:.3f} "
          f"cm/m; ST {100 * single_track['position_rms_per_metre']:.3f} cm/m")
    if tyre == "rigid":  # the rigid car is the kinematic bicycle
        assert kinematic["position_rms_per_metre"] < 0.005 and kinematic["heading_rms_deg"] < 2.0
    else:  # the slip car is the single-track model, and the kinematic one drifts (measured 0.70 cm/m and
        # 1.2° against ST: the eight steers φ = 0.22 rad, where ST's small-angle yaw rate is 1.6 % low)
        assert single_track["position_rms_per_metre"] < 0.01 and single_track["heading_rms_deg"] < 2.0
        assert kinematic["position_rms_per_metre"] > 2 * single_track["position_rms_per_metre"]
    assert (tmp_path / f"car_check_{tyre}_320x240_antialiased_1.5.mp4").stat().st_size > 10_000


def test_frames_shifted_by_3_pixels_fail_the_video_goals(tmp_path):
    goals = [g for g in video_check.GOALS if g.key.startswith("eight_1.5.")]
    verdicts = {}
    for shift in (0, 3):
        result = video_check.check_car_video(320, 240, "fast", seconds=1.0, out_dir=tmp_path, shift_px=shift)
        verdicts[shift] = judge(goals, video_check.figures([result], None))
        print(shift, format_verdicts(verdicts[shift]))
    assert exit_status(verdicts[0]) == 0, "the unshifted video must pass"
    assert exit_status(verdicts[3]) == 1, "a 3 px shift (6 cm here) must fail"


def test_cartpole_video_pole_angle_within_1_degree_at_320x240(tmp_path):
    result = video_check.check_cartpole_video(320, 240, "antialiased", steps=60, out_dir=tmp_path)
    assert result["frames_seen"] == result["frames"] == 61
    assert result["angle_range_deg"][1] > 10  # starts at 0.2 rad: the check covers a real swing
    assert result["angle_rms_deg"] < 1.0


def test_validate_video_command_prints_the_goals_and_writes_the_table_png_and_json(tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.main(["validate", "video", "--width", "320", "--height", "240", "--seconds", "0.5",
                     "--presets", "fast", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("| car pose, slip tyre") == len(video_check.EIGHTS) == 3 and "| cart-pole θ" in printed
    assert "10 of 10 goals PASS" in printed and "FAIL" not in printed
    assert (out / "car_paths_slip_320x240_fast_3.5.png").stat().st_size > 5_000
    summary = json.loads((out / "video_check.json").read_text())
    assert {"vs_truth", "vs_bicycle", "vs_single_track"} <= set(summary[0]) and "angle_rms_deg" in summary[-1]


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["antialiased", "quality"])
def test_must_show_640x480_three_figures_of_eight_within_1cm_1deg_of_truth(tmp_path, preset):
    results = [video_check.check_car_video(640, 480, preset, radius=radius, speed=speed, out_dir=tmp_path)
               for _, radius, speed in video_check.EIGHTS]
    goals = [g for g in video_check.GOALS if not g.key.startswith("cartpole")]
    verdicts = judge(goals, video_check.figures(results, None))
    print(format_verdicts(verdicts))
    assert exit_status(verdicts) == 0
    for r in results:  # the slip car follows ST; at 3.5 m/s² the kinematic model visibly drifts
        assert r["truth_vs_single_track"]["position_rms_per_metre"] < r["truth_vs_bicycle"]["position_rms_per_metre"]


@pytest.mark.slow
def test_must_show_640x480_cartpole_within_1_degree(tmp_path):
    result = video_check.check_cartpole_video(640, 480, "antialiased", out_dir=tmp_path)
    assert result["angle_rms_deg"] <= 1.0 and result["angle_max_deg"] <= 1.0
