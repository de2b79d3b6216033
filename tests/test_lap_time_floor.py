"""The lap-time floor (`pgmj.reference.lap_time`) and its racing line (`pgmj.reference.racing_line`)."""

import math

import numpy as np
import pytest

from pgmj.reference.bicycle import G
from pgmj.reference.lap_time import FLOOR_MARGIN, brake_limit, floor, lap_time, speed_profile, top_speed
from pgmj.reference.racing_line import minimum_curvature_line
from pgmj.reference.vehicle import F1TENTH

MU_G = F1TENTH.mu * G
KEEP_IN = F1TENTH.body_width / 2 + FLOOR_MARGIN


def circle(radius, samples=600):
    t = np.linspace(0.0, 2 * math.pi, samples, endpoint=False)
    return np.stack((radius * np.cos(t), radius * np.sin(t)), axis=1)


def test_speed_profile_on_a_circle_is_the_friction_limit_sqrt_mu_g_r():
    for radius in (1.0, 5.0, 20.0):
        speed = speed_profile(np.full(1000, 1.0 / radius), 2 * math.pi * radius / 1000)
        expected = min(math.sqrt(MU_G * radius), top_speed(F1TENTH))
        error = np.abs(speed / expected - 1).max()
        print(f"R = {radius} m: v = {speed.mean():.4f} m/s, √(μgR) = {expected:.4f}, error {error:.1e}")
        assert error < 1e-9


@pytest.mark.parametrize("radius", (3.0, 8.0))
def test_floor_of_a_circle_track_matches_two_pi_r_over_sqrt_mu_g_r_within_half_a_percent(radius):
    # a lane only as wide as the car and its margin: the line is the centreline itself
    result = floor(circle(radius), np.full((600, 2), KEEP_IN))
    expected = 2 * math.pi * radius / math.sqrt(MU_G * radius)
    error = result.flying / expected - 1
    print(f"R = {radius} m: flying {result.flying:.4f} s, analytic {expected:.4f} s ({100 * error:+.2f}%);"
          f" from rest {result.from_rest:.4f} s")
    assert abs(error) < 0.005
    assert result.from_rest > result.flying


def test_min_curvature_line_on_a_wide_circle_takes_the_outer_edge():
    radius, half = 6.0, 1.1
    line = minimum_curvature_line(circle(radius), np.full((600, 2), half), KEEP_IN)
    outer = radius + half - KEEP_IN  # the circle turns left: the outer edge is on the right
    radii = np.hypot(*line.points.T)
    print(f"line radius {radii.min():.3f}–{radii.max():.3f} m, outer limit {outer:.3f} m")
    assert np.abs(radii - outer).max() < 0.01
    result = floor(circle(radius), np.full((600, 2), half))
    expected = 2 * math.pi * outer / math.sqrt(MU_G * outer)
    print(f"flying {result.flying:.4f} s, on the outer circle {expected:.4f} s")
    assert abs(result.flying / expected - 1) < 0.005


def test_min_curvature_line_stays_inside_the_edges_and_cuts_the_bends():
    from pgmj.tasks.race import race_track

    track = race_track("ginkgo")
    line = minimum_curvature_line(track.points, track.widths, KEEP_IN)
    offsets = np.array([track.frenet(xy, (0.0, 0.0), 0.0, 0.0)[0][0] for xy in line.points])
    room = track.half_width - KEEP_IN
    print(f"|offset| max {np.abs(offsets).max():.3f} m of {room:.3f}; |κ| max line {np.abs(line.curvature).max():.3f},"
          f" centreline {np.abs(track.curvature).max():.3f} 1/m")
    assert np.abs(offsets).max() <= room + 0.01
    assert np.abs(line.curvature).max() < 0.5 * np.abs(track.curvature).max()


def test_a_straight_run_from_rest_obeys_the_drive_limit():
    # a long thin oval: its straights are long enough to reach v_switch; the lap from rest is slower by at least
    # the time the drive needs to reach the flying speed at the start
    t = np.linspace(0.0, 2 * math.pi, 4000, endpoint=False)
    oval = np.stack((60 * np.cos(t), 5 * np.sin(t)), axis=1)
    result = floor(oval, np.full((4000, 2), KEEP_IN))
    v0 = result.speed[int(np.argmin(np.hypot(*(result.line.points - oval[0]).T)))]
    print(f"oval: from rest {result.from_rest:.3f} s, flying {result.flying:.3f} s, start speed {v0:.2f} m/s")
    assert result.from_rest - result.flying >= 0.5 * v0 / F1TENTH.accel_max - 0.05
    assert result.speed.max() <= F1TENTH.speed_max + 1e-9


def test_braking_limit_is_the_car_limit_or_mu_g_whichever_is_lower():
    assert brake_limit() == min(F1TENTH.accel_max, MU_G)
    assert lap_time(np.full(10, 2.0), 0.5) == pytest.approx(2.5)
